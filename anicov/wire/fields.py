"""Checkers for untrusted values: wire messages and process config files.

Each checker takes the value and its qualified field name (``"cmd.vx_m_s"``,
``"world-config.robots[2].x_m"``) and returns the value normalised (Python scalars,
read-only numpy arrays) or raises :class:`FieldError` whose ``kind`` says what was wrong
and whose message names the field and the expected value.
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


def number(
    value: Any,
    name: str,
    *,
    minimum: float | None = None,
    maximum: float | None = None,
    positive: bool = False,
) -> float:
    """A finite real number (not a bool), optionally bounded; returned as ``float``."""
    if isinstance(value, bool) or not isinstance(value, Real):
        raise FieldError("bad_type", f"{name}: expected a number, got {_describe(value)}")
    result = float(value)
    if not math.isfinite(result):
        raise FieldError("not_finite", f"{name}: expected a finite number, got {result!r}")
    if positive and result <= 0:
        raise FieldError("bad_value", f"{name}: expected a number > 0, got {result!r}")
    if minimum is not None and result < minimum:
        raise FieldError("bad_value", f"{name}: expected a number >= {minimum}, got {result!r}")
    if maximum is not None and result > maximum:
        raise FieldError("bad_value", f"{name}: expected a number <= {maximum}, got {result!r}")
    return result


def integer(value: Any, name: str, *, minimum: int = 0, maximum: int = INT64_MAX) -> int:
    """An integer (not a bool) in ``[minimum, maximum]``; returned as ``int``."""
    if isinstance(value, bool) or not isinstance(value, Integral):
        raise FieldError("bad_type", f"{name}: expected an integer, got {_describe(value)}")
    result = int(value)
    if not minimum <= result <= maximum:
        raise FieldError(
            "bad_value", f"{name}: expected an integer in [{minimum}, {maximum}], got {result}"
        )
    return result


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


def _array(value: Any, name: str, kinds: str, what: str) -> np.ndarray:
    if not isinstance(value, list | tuple | np.ndarray):
        raise FieldError("bad_type", f"{name}: expected a list of {what}, got {_describe(value)}")
    try:
        array = np.array(value)
    except (ValueError, OverflowError):
        raise FieldError("bad_shape", f"{name}: expected a regular list of {what}") from None
    if array.size == 0:
        return array
    if array.dtype.kind not in kinds:
        raise FieldError("bad_type", f"{name}: expected a list of {what}, got {_describe(value)}")
    return array


def _shaped(array: np.ndarray, name: str, columns: int | None, length: int | None) -> np.ndarray:
    want_ndim = 1 if columns is None else 2
    if array.size == 0:
        array = array.reshape((0,) if columns is None else (0, columns))
    if array.ndim != want_ndim or (columns is not None and array.shape[1] != columns):
        shape = "(n,)" if columns is None else f"(n, {columns})"
        raise FieldError("bad_shape", f"{name}: expected shape {shape}, got {array.shape}")
    if length is not None and array.shape[0] != length:
        raise FieldError("bad_shape", f"{name}: expected {length} entries, got {array.shape[0]}")
    return array


def float_array(
    value: Any, name: str, *, columns: int | None = None, length: int | None = None
) -> np.ndarray:
    """A read-only float64 array of finite numbers, shape (n,) or (n, columns).

    ``length`` fixes n when given.
    """
    array = _array(value, name, "iuf", "numbers")
    array = _shaped(array.astype(np.float64), name, columns, length)
    if not np.all(np.isfinite(array)):
        raise FieldError("not_finite", f"{name}: expected finite numbers")
    array.setflags(write=False)
    return array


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
    array = _array(value, name, "iu", "integers")
    if array.size and array.dtype.kind == "u" and int(array.max()) > INT64_MAX:
        raise FieldError("bad_value", f"{name}: integers must be <= {maximum}")
    array = _shaped(array.astype(np.int64), name, columns, length)
    if array.size and not (minimum <= int(array.min()) and int(array.max()) <= maximum):
        raise FieldError("bad_value", f"{name}: integers must be in [{minimum}, {maximum}]")
    array.setflags(write=False)
    return array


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
