"""Typed, path-aware reading of one TOML table, for the scenario schema.

Every read names the field by its dotted path (``robots.n``), and :meth:`Table.finish`
refuses keys nobody read, so a misspelt field is an error instead of a silent default.
"""

from __future__ import annotations

import math
from typing import Any

from anicov.config_errors import ConfigError

REQUIRED: Any = object()
"""Sentinel default: the field must be present."""


def _kind(value: Any) -> str:
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string",
            list: "a list", dict: "a table"}.get(type(value), type(value).__name__)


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
            raise ConfigError(f"{path or 'scenario'}: expected a table, got {_kind(data)}")
        self._data = data
        self._path = path
        self._read: set[str] = set()

    def name(self, key: str) -> str:
        """Dotted path of ``key`` in this table."""
        return f"{self._path}.{key}" if self._path else key

    def has(self, key: str) -> bool:
        """Whether ``key`` is present; ``key`` becomes a known field of this table."""
        self._read.add(key)
        return key in self._data

    def raw(self, key: str, default: Any = REQUIRED) -> Any:
        """The value of ``key`` as parsed, or ``default``; a missing required field raises."""
        self._read.add(key)
        if key in self._data:
            return self._data[key]
        if default is REQUIRED:
            raise ConfigError(f"{self.name(key)}: required field is missing")
        return default

    def error(self, key: str, expected: str, value: Any) -> ConfigError:
        """The error for ``key``: ``"<path>: expected <expected>, got <value>"``."""
        return ConfigError(f"{self.name(key)}: expected {expected}, got {value!r}")

    def number(self, key: str, default: Any = REQUIRED, *, minimum: float | None = None,
               positive: bool = False, maximum: float | None = None) -> float | None:
        """A finite float; ``positive`` means > 0, ``minimum``/``maximum`` are inclusive.

        With ``default=None`` an absent field gives ``None``.
        """
        value = self.raw(key, default)
        if value is None and default is None:
            return None
        bounds = [("> 0" if positive else None), (f">= {minimum}" if minimum is not None else None),
                  (f"<= {maximum}" if maximum is not None else None)]
        expected = _expected("a finite number", bounds)
        if isinstance(value, bool) or not isinstance(value, int | float) \
                or not math.isfinite(value):
            raise self.error(key, expected, value)
        if (positive and value <= 0) or (minimum is not None and value < minimum) \
                or (maximum is not None and value > maximum):
            raise self.error(key, expected, value)
        return float(value)

    def integer(self, key: str, default: Any = REQUIRED, *, minimum: int | None = None,
                maximum: int | None = None) -> int:
        """An int within the inclusive bounds."""
        value = self.raw(key, default)
        bounds = [(f">= {minimum}" if minimum is not None else None),
                  (f"<= {maximum}" if maximum is not None else None)]
        expected = _expected("an integer", bounds)
        if isinstance(value, bool) or not isinstance(value, int) \
                or (minimum is not None and value < minimum) \
                or (maximum is not None and value > maximum):
            raise self.error(key, expected, value)
        return value

    def boolean(self, key: str, default: Any = REQUIRED) -> bool:
        """``true`` or ``false``."""
        value = self.raw(key, default)
        if not isinstance(value, bool):
            raise self.error(key, "true or false", value)
        return value

    def text(self, key: str, default: Any = REQUIRED, *,
             choices: tuple[str, ...] | None = None) -> str | None:
        """A string, optionally one of ``choices``; ``default=None`` allows absence."""
        value = self.raw(key, default)
        if value is None and default is None:
            return None
        if not isinstance(value, str):
            raise self.error(key, "a string", value)
        if choices is not None and value not in choices:
            raise self.error(key, f"one of {list(choices)}", value)
        return value

    def point(self, key: str, default: Any = REQUIRED) -> tuple[float, float]:
        """``[x, y]`` as a pair of floats."""
        value = self.raw(key, default)
        return _pair(value, self.name(key))

    def points(self, key: str, *, min_count: int = 1,
               widths: tuple[int, ...] = (2,)) -> list[tuple[float, ...]]:
        """A list of ``[x, y, ...]`` rows, each with one of ``widths`` finite numbers."""
        value = self.raw(key)
        shape = " or ".join(f"[{', '.join(['n'] * w)}]" for w in widths)
        if not isinstance(value, list) or len(value) < min_count:
            raise self.error(key, f"a list of at least {min_count} {shape} rows", value)
        rows = []
        for index, row in enumerate(value):
            if not isinstance(row, list) or len(row) not in widths or not all(
                    _is_number(v) for v in row):
                raise ConfigError(f"{self.name(key)}[{index}]: expected {shape} finite numbers, "
                                  f"got {row!r}")
            rows.append(tuple(float(v) for v in row))
        return rows

    def table(self, key: str, *, optional: bool = True) -> Table:
        """The sub-table ``key`` (an empty one when absent and ``optional``)."""
        value = self.raw(key, {} if optional else REQUIRED)
        return Table(value, self.name(key))

    def tables(self, key: str) -> list[Table]:
        """An array of tables (``[[key]]``); empty when absent."""
        value = self.raw(key, [])
        if not isinstance(value, list):
            raise self.error(key, "an array of tables ([[...]])", value)
        return [Table(item, f"{self.name(key)}[{i}]") for i, item in enumerate(value)]

    def finish(self) -> None:
        """Refuse any key that no reader asked for (a misspelt or unsupported field)."""
        unknown = sorted(set(self._data) - self._read)
        if unknown:
            raise ConfigError(f"{self.name(unknown[0])}: unknown field; this table takes "
                              f"{sorted(self._read)}")


def _expected(what: str, bounds: list[str | None]) -> str:
    """``"an integer >= 0 and <= 9"``."""
    given = [b for b in bounds if b]
    return f"{what} {' and '.join(given)}" if given else what


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) \
        and math.isfinite(value)


def _pair(value: Any, name: str) -> tuple[float, float]:
    if not isinstance(value, list | tuple) or len(value) != 2 \
            or not all(_is_number(v) for v in value):
        raise ConfigError(f"{name}: expected [x, y] finite numbers, got {value!r}")
    return float(value[0]), float(value[1])
