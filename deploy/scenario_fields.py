"""Path-aware reading of one TOML table of a scenario, checked by :mod:`anicov.fields`.

Every read names the field by its dotted path (``robots.n``), and :meth:`Table.finish`
refuses keys nobody read, so a misspelt field is an error instead of a silent default.
The checks are :data:`anicov.fields.PROSE`'s; a scenario words their errors its own way:
the field, all that it takes and the value as TOML gave it
(``"run.time_scale: expected a finite number > 0, got 0"``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from anicov.fields import PROSE as check
from anicov.fields import InputError, child, unknown_fields

REQUIRED: Any = object()
"""Sentinel default: the field must be present."""


def _kind(value: Any) -> str:
    return {
        bool: "a boolean",
        int: "an integer",
        float: "a number",
        str: "a string",
        list: "a list",
        dict: "a table",
    }.get(type(value), type(value).__name__)


class Table:
    """A TOML table being read field by field.

    Parameters
    ----------
    data : dict
        The parsed table.
    path : str
        Dotted path of the table in the scenario (``""`` for the top level).
    """

    def __init__(self, data: Any, path: str) -> None:
        if not isinstance(data, dict):
            raise InputError(
                f"{path or 'scenario'}: expected a table, got {_kind(data)}", kind="bad_type"
            )
        self._data = data
        self._path = path
        self._read: set[str] = set()

    def name(self, key: str) -> str:
        """Dotted path of ``key`` in this table."""
        return child(self._path, key)

    def has(self, key: str) -> bool:
        """Whether ``key`` is present; ``key`` becomes a known field of this table."""
        self._read.add(key)
        return key in self._data

    def raw(self, key: str, default: Any = REQUIRED) -> Any:
        """The value of ``key`` as parsed, or ``default``; a missing required field raises."""
        self._read.add(key)
        if key not in self._data and default is not REQUIRED:
            return default
        return check.require(self._data, key, self._path)

    def error(self, key: str, expected: str, value: Any, kind: str = "bad_value") -> InputError:
        """The error for ``key``: ``"<path>: expected <expected>, got <value>"``."""
        return InputError(f"{self.name(key)}: expected {expected}, got {value!r}", kind=kind)

    def _checked(
        self, key: str, expected: str, checker: Callable, value: Any, **options: Any
    ) -> Any:
        """``checker(value, <path of key>, **options)``, its error worded by :meth:`error`."""
        try:
            return checker(value, self.name(key), **options)
        except InputError as exc:
            raise self.error(key, expected, value, exc.kind) from None

    def number(
        self,
        key: str,
        default: Any = REQUIRED,
        *,
        minimum: float | None = None,
        positive: bool = False,
        maximum: float | None = None,
    ) -> float | None:
        """A finite float; ``positive`` means > 0, ``minimum``/``maximum`` are inclusive.

        With ``default=None`` an absent field gives ``None``.
        """
        value = self.raw(key, default)
        if value is None and default is None:
            return None
        bounds = [
            ("> 0" if positive else None),
            (f">= {minimum}" if minimum is not None else None),
            (f"<= {maximum}" if maximum is not None else None),
        ]
        return self._checked(
            key,
            _expected("a finite number", bounds),
            check.number,
            value,
            minimum=minimum,
            maximum=maximum,
            positive=positive,
        )

    def integer(
        self,
        key: str,
        default: Any = REQUIRED,
        *,
        minimum: int | None = None,
        maximum: int | None = None,
    ) -> int:
        """An int within the inclusive bounds."""
        value = self.raw(key, default)
        bounds = [
            (f">= {minimum}" if minimum is not None else None),
            (f"<= {maximum}" if maximum is not None else None),
        ]
        return self._checked(
            key,
            _expected("an integer", bounds),
            check.integer,
            value,
            minimum=-math.inf if minimum is None else minimum,
            maximum=math.inf if maximum is None else maximum,
        )

    def boolean(self, key: str, default: Any = REQUIRED) -> bool:
        """``true`` or ``false``."""
        return self._checked(key, "true or false", check.boolean, self.raw(key, default))

    def text(
        self, key: str, default: Any = REQUIRED, *, choices: tuple[str, ...] | None = None
    ) -> str | None:
        """A string, optionally one of ``choices``; ``default=None`` allows absence."""
        value = self.raw(key, default)
        if value is None and default is None:
            return None
        self._checked(key, "a string", check.text, value)
        if choices is not None:
            self._checked(key, f"one of {list(choices)}", check.text, value, choices=choices)
        return value

    def point(self, key: str, default: Any = REQUIRED) -> tuple[float, float]:
        """``[x, y]`` as a pair of floats."""
        x, y = self._checked(key, "[x, y] finite numbers", check.point, self.raw(key, default))
        return float(x), float(y)

    def points(
        self, key: str, *, min_count: int = 1, widths: tuple[int, ...] = (2,)
    ) -> list[tuple[float, ...]]:
        """A list of ``[x, y, ...]`` rows, each with one of ``widths`` finite numbers."""
        shape = " or ".join(f"[{', '.join(['n'] * w)}]" for w in widths)
        rows = self._checked(
            key,
            f"a list of at least {min_count} {shape} rows",
            check.sequence,
            self.raw(key),
            min_length=min_count,
        )
        return [
            tuple(
                map(
                    float,
                    self._checked(
                        f"{key}[{i}]", f"{shape} finite numbers", check.point, row, sizes=widths
                    ),
                )
            )
            for i, row in enumerate(rows)
        ]

    def table(self, key: str, *, optional: bool = True) -> Table:
        """The sub-table ``key`` (an empty one when absent and ``optional``)."""
        value = self.raw(key, {} if optional else REQUIRED)
        return Table(value, self.name(key))

    def tables(self, key: str) -> list[Table]:
        """An array of tables (``[[key]]``); empty when absent."""
        items = self._checked(
            key, "an array of tables ([[...]])", check.sequence, self.raw(key, [])
        )
        return [Table(item, child(self.name(key), i)) for i, item in enumerate(items)]

    def finish(self) -> None:
        """Refuse any key that no reader asked for (a misspelt or unsupported field)."""
        unknown = sorted(unknown_fields(self._data, self._read))
        if unknown:
            raise InputError(
                f"{self.name(unknown[0])}: unknown field; this table takes {sorted(self._read)}"
            )


def _expected(what: str, bounds: list[str | None]) -> str:
    """``"an integer >= 0 and <= 9"``."""
    given = [b for b in bounds if b]
    return f"{what} {' and '.join(given)}" if given else what
