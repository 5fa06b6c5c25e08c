"""Checkers for untrusted values: wire messages and process config files.

Each checker takes the value and its qualified field name (``"cmd.vx_m_s"``,
``"world-config.robots[2].x_m"``) and returns the value normalised (Python scalars and
lists, read-only numpy arrays) or raises :class:`FieldError` whose ``kind`` says what was
wrong and whose message names the field and the expected value. They are on the hot path
of every wire message, so they work on plain Python values and touch numpy only to build
the arrays they return.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping
from numbers import Integral, Real
from typing import Any

import numpy as np

from anicov.geometry.region import ConvexRegion

INT64_MAX = 2**63 - 1


class FieldError(ValueError):
    """A field that is missing or has the wrong type, shape or value.

    Attributes
    ----------
    kind : str
        One of ``"missing_field"``, ``"bad_type"``, ``"bad_shape"``, ``"not_finite"``,
        ``"bad_value"`` (or a wire-level kind, see :mod:`anicov.wire`).
    """

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(message)
        self.kind = kind


def _describe(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else f"{text[:57]}..."


def mapping(value: Any, name: str) -> Mapping:
    """``value`` itself if it is a mapping (msgpack map / JSON object)."""
    if not isinstance(value, Mapping):
        raise FieldError("bad_type", f"{name}: expected a map, got {type(value).__name__}")
    return value


def require(source: Mapping, key: str, name: str) -> Any:
    """``source[key]``, or a ``missing_field`` error naming ``name``."""
    if key not in source:
        raise FieldError("missing_field", f"{name}: required field is missing")
    return source[key]


def reject_unknown(source: Mapping, allowed: Iterable[str], name: str) -> None:
    """Refuse keys of ``source`` not in ``allowed`` (catches typos in config files)."""
    allowed = set(allowed)
    unknown = sorted(str(key) for key in source if key not in allowed)
    if unknown:
        raise FieldError(
            "bad_value", f"{name}: unknown field(s) {unknown}; allowed: {sorted(allowed)}"
        )


def _scalar(value: Any, name: str, integral: bool) -> int | float:
    """``value`` as a Python ``int`` (``integral``) or ``float``; bools are refused."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, Integral if integral else Real):
        what = "an integer" if integral else "a number"
        raise FieldError("bad_type", f"{name}: expected {what}, got {_describe(value)}")
    if integral:
        return int(value)
    try:
        return float(value)
    except OverflowError:
        raise FieldError("not_finite", f"{name}: expected a finite number") from None


def number(
    value: Any,
    name: str,
    *,
    minimum: float | None = None,
    maximum: float | None = None,
    positive: bool = False,
) -> float:
    """A finite real number (not a bool), optionally bounded; returned as ``float``."""
    if type(value) is not float:  # a Python float needs no conversion
        value = _scalar(value, name, False)
    if not math.isfinite(value):
        raise FieldError("not_finite", f"{name}: expected a finite number, got {value!r}")
    if positive and value <= 0:
        raise FieldError("bad_value", f"{name}: expected a number > 0, got {value!r}")
    if minimum is not None and value < minimum:
        raise FieldError("bad_value", f"{name}: expected a number >= {minimum}, got {value!r}")
    if maximum is not None and value > maximum:
        raise FieldError("bad_value", f"{name}: expected a number <= {maximum}, got {value!r}")
    return value


def integer(value: Any, name: str, *, minimum: int = 0, maximum: int = INT64_MAX) -> int:
    """An integer (not a bool) in ``[minimum, maximum]``; returned as ``int``."""
    if type(value) is not int:  # a Python int needs no conversion
        value = _scalar(value, name, True)
    if not minimum <= value <= maximum:
        raise FieldError(
            "bad_value", f"{name}: expected an integer in [{minimum}, {maximum}], got {value}"
        )
    return value


def boolean(value: Any, name: str) -> bool:
    """A bool (``true``/``false``, not 0/1)."""
    if not isinstance(value, bool | np.bool_):
        raise FieldError("bad_type", f"{name}: expected true or false, got {_describe(value)}")
    return bool(value)


def text(value: Any, name: str, *, max_length: int = 4096, choices: Iterable[str] = ()) -> str:
    """A string of at most ``max_length`` characters, one of ``choices`` if given."""
    if not isinstance(value, str):
        raise FieldError("bad_type", f"{name}: expected a string, got {_describe(value)}")
    if len(value) > max_length:
        raise FieldError("bad_value", f"{name}: longer than {max_length} characters")
    choices = tuple(choices)
    if choices and value not in choices:
        raise FieldError("bad_value", f"{name}: expected one of {list(choices)}, got {value!r}")
    return value


_FLOATS = frozenset({float})
_INTS = frozenset({int})


_LISTS = (list, tuple)  # isinstance with a tuple of types is faster than with a union


def _as_list(value: Any, name: str, integral: bool) -> list:
    """A list, tuple or numpy array as a list (nested rows stay as they are)."""
    if isinstance(value, np.ndarray):
        value = value.tolist()  # a 0-d array gives a scalar, refused below
    if not isinstance(value, _LISTS):
        what = "integers" if integral else "numbers"
        raise FieldError("bad_type", f"{name}: expected a list of {what}, got {_describe(value)}")
    return list(value)


def _numbers(
    value: Any,
    name: str,
    integral: bool,
    columns: int | None,
    length: int | None,
    minimum: int = 0,
    maximum: int = INT64_MAX,
) -> list:
    """The validated entries of a list (or array) of shape (n,) or (n, columns).

    The one checker behind the list and array checkers below: it works on plain Python
    values (cheap for the few entries of a wire message) and returns the entries
    flattened row by row, as ``int`` (``integral``, in ``[minimum, maximum]``) or finite
    ``float``; a list of shape (n,) that needs no conversion is returned itself.
    """
    if type(value) is not list:  # msgpack gives lists; the constructors may get more
        value = _as_list(value, name, integral)
    count = len(value)
    if columns is None:
        items = value
    else:
        items = []
        for row in value:
            if isinstance(row, np.ndarray):
                row = row.tolist()
            if not isinstance(row, _LISTS) or len(row) != columns:
                raise FieldError(
                    "bad_shape", f"{name}: expected shape (n, {columns}), got row {_describe(row)}"
                )
            items += row
    if not (_INTS if integral else _FLOATS).issuperset(map(type, items)):
        # Other entries (ints for floats, numpy scalars, bools, strings, lists) are rare:
        # convert or refuse them one by one.
        for item in items:
            if isinstance(item, list | tuple | np.ndarray):
                raise FieldError(
                    "bad_shape", f"{name}: expected a flat list, got {_describe(item)}"
                )
        items = [_scalar(item, name, integral) for item in items]
    if length is not None and count != length:
        raise FieldError("bad_shape", f"{name}: expected {length} entries, got {count}")
    if integral:
        if items and not (minimum <= min(items) and max(items) <= maximum):
            raise FieldError("bad_value", f"{name}: integers must be in [{minimum}, {maximum}]")
    elif not all(map(math.isfinite, items)):
        raise FieldError("not_finite", f"{name}: expected finite numbers")
    return items


def float_list(value: Any, name: str, *, length: int | None = None) -> list[float]:
    """A list of finite numbers, shape (n,), as Python floats; ``length`` fixes n when given."""
    return _numbers(value, name, False, None, length)


def int_list(
    value: Any,
    name: str,
    *,
    minimum: int = 0,
    maximum: int = INT64_MAX,
    length: int | None = None,
) -> list[int]:
    """A list of integers in ``[minimum, maximum]``, shape (n,), as Python ints."""
    return _numbers(value, name, True, None, length, minimum, maximum)


def frozen_array(items: list, dtype: type, columns: int | None = None) -> np.ndarray:
    """Read-only array of already validated entries, shape (n,) or (n, columns)."""
    array = np.array(items, dtype=dtype)
    if columns is not None:
        array = array.reshape(-1, columns)
    array.setflags(write=False)
    return array


def float_array(
    value: Any, name: str, *, columns: int | None = None, length: int | None = None
) -> np.ndarray:
    """A read-only float64 array of finite numbers, shape (n,) or (n, columns).

    ``length`` fixes n when given.
    """
    return frozen_array(_numbers(value, name, False, columns, length), np.float64, columns)


def int_array(
    value: Any,
    name: str,
    *,
    minimum: int = 0,
    maximum: int = INT64_MAX,
    columns: int | None = None,
    length: int | None = None,
) -> np.ndarray:
    """A read-only int64 array with entries in ``[minimum, maximum]``, shape (n,) or (n, c)."""
    items = _numbers(value, name, True, columns, length, minimum, maximum)
    return frozen_array(items, np.int64, columns)


def counts(value: Any, name: str) -> dict[str, int]:
    """A map of string keys to non-negative integer counts."""
    source = mapping(value, name)
    result = {}
    for key, count in source.items():
        key = text(key, f"{name} key", max_length=64)
        result[key] = integer(count, f"{name}[{key!r}]")
    return result


def load_json(path, name: str) -> Mapping:
    """The JSON object in file ``path``; errors name ``name`` and the file."""
    try:
        with open(path, encoding="utf-8") as stream:
            data = json.load(stream)
    except OSError as exc:
        raise FieldError("bad_value", f"{name}: cannot read {path}: {exc.strerror}") from None
    except json.JSONDecodeError as exc:
        raise FieldError("bad_value", f"{name}: {path} is not valid JSON ({exc})") from None
    return mapping(data, name)


def region(value: Any, name: str) -> ConvexRegion:
    """A convex polygon from a list of [x, y] vertices (see :class:`ConvexRegion`)."""
    vertices = float_array(value, name, columns=2)
    try:
        return ConvexRegion(vertices)
    except ValueError as exc:
        raise FieldError("bad_value", f"{name}: {exc}") from None
