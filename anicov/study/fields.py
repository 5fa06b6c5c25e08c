"""Checkers for user configuration (cells JSON, study TOML) that name the bad field.

Every checker takes the raw value and its field path (``"density.components[0].cov"``)
and returns a normalised value (Python scalars, numpy arrays, geometry objects) or raises
:class:`~anicov.config_errors.ConfigError` whose message starts with that path and says
what was expected and what was found. Shared by :mod:`anicov.cases` and
:mod:`anicov.study.config`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from numbers import Integral, Real
from typing import Any

import numpy as np

from anicov.config_errors import ConfigError
from anicov.geometry import ConvexRegion, GaussianBump, GaussianMixture, Sensor, UniformDensity

DENSITY_KINDS = ("uniform", "gaussian_mixture")


def child(path: str, key: str | int) -> str:
    """Path of a member: ``child("a", "b") == "a.b"``, ``child("a", 0) == "a[0]"``."""
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else key


def describe(value: Any) -> str:
    """Short description of a found value for an error message."""
    if isinstance(value, Mapping):
        return "a table"
    if isinstance(value, list | tuple):
        return f"a list of {len(value)}"
    text = repr(value)
    return text if len(text) <= 40 else f"{text[:37]}..."


def table(value: Any, path: str) -> Mapping:
    """``value`` if it is a mapping (JSON object, TOML table)."""
    if not isinstance(value, Mapping):
        raise ConfigError(f"{path or 'input'}: expected a table/object, got {describe(value)}")
    return value


def check_keys(source: Mapping, path: str, required: Iterable[str] = (),
               optional: Iterable[str] = ()) -> None:
    """Refuse unknown keys (typos) and missing required keys of ``source``."""
    required, optional = tuple(required), tuple(optional)
    allowed = set(required) | set(optional)
    for key in source:
        if key not in allowed:
            raise ConfigError(f"{child(path, str(key))}: unknown field; expected one of "
                              f"{', '.join(sorted(allowed))}")
    for key in required:
        if key not in source:
            raise ConfigError(f"{child(path, key)}: required field is missing")


def number(value: Any, path: str, *, positive: bool = False,
           minimum: float | None = None, maximum: float | None = None) -> float:
    """A finite real number (not a boolean), optionally bounded."""
    if isinstance(value, bool) or not isinstance(value, Real):
        raise ConfigError(f"{path}: expected a number, got {describe(value)}")
    result = float(value)
    if not math.isfinite(result):
        raise ConfigError(f"{path}: expected a finite number, got {result!r}")
    if positive and result <= 0:
        raise ConfigError(f"{path}: expected a number > 0, got {result!r}")
    if minimum is not None and result < minimum:
        raise ConfigError(f"{path}: expected a number >= {minimum}, got {result!r}")
    if maximum is not None and result > maximum:
        raise ConfigError(f"{path}: expected a number <= {maximum}, got {result!r}")
    return result


def integer(value: Any, path: str, *, minimum: int | None = None,
            maximum: int | None = None) -> int:
    """An integer (not a boolean, not a float such as ``5.0``), optionally bounded."""
    if isinstance(value, bool) or not isinstance(value, Integral):
        raise ConfigError(f"{path}: expected an integer, got {describe(value)}")
    result = int(value)
    if minimum is not None and result < minimum:
        raise ConfigError(f"{path}: expected an integer >= {minimum}, got {result}")
    if maximum is not None and result > maximum:
        raise ConfigError(f"{path}: expected an integer <= {maximum}, got {result}")
    return result


def boolean(value: Any, path: str) -> bool:
    """``true`` or ``false``."""
    if not isinstance(value, bool):
        raise ConfigError(f"{path}: expected true or false, got {describe(value)}")
    return value


def string(value: Any, path: str, *, choices: Iterable[str] | None = None) -> str:
    """A string, optionally one of ``choices``."""
    if not isinstance(value, str):
        raise ConfigError(f"{path}: expected a string, got {describe(value)}")
    if choices is not None:
        choices = tuple(choices)
        if value not in choices:
            raise ConfigError(f"{path}: expected one of {', '.join(map(repr, choices))}, "
                              f"got {value!r}")
    return value


def sequence(value: Any, path: str, *, min_length: int = 0,
             length: int | None = None) -> list:
    """A list (JSON array, TOML array) with a length constraint."""
    if not isinstance(value, list | tuple):
        raise ConfigError(f"{path}: expected a list, got {describe(value)}")
    if length is not None and len(value) != length:
        raise ConfigError(f"{path}: expected a list of {length}, got {len(value)} entries")
    if len(value) < min_length:
        raise ConfigError(f"{path}: expected a list of at least {min_length}, "
                          f"got {len(value)} entries")
    return list(value)


def point(value: Any, path: str) -> np.ndarray:
    """An ``[x, y]`` pair of finite numbers -> shape (2,)."""
    if not isinstance(value, list | tuple) or len(value) != 2:
        raise ConfigError(f"{path}: expected [x, y] (two numbers), got {describe(value)}")
    return np.array([number(v, child(path, i)) for i, v in enumerate(value)])


def points(value: Any, path: str, *, min_length: int = 1) -> np.ndarray:
    """A list of ``[x, y]`` pairs -> shape (n, 2)."""
    items = sequence(value, path, min_length=min_length)
    return np.array([point(p, child(path, i)) for i, p in enumerate(items)]).reshape(-1, 2)


def matrix2(value: Any, path: str) -> np.ndarray:
    """A 2 x 2 matrix given as ``[[m00, m01], [m10, m11]]``."""
    if not isinstance(value, list | tuple) or len(value) != 2:
        raise ConfigError(f"{path}: expected a 2x2 list [[xx, xy], [yx, yy]], "
                          f"got {describe(value)}")
    rows = []
    for i, row in enumerate(value):
        if not isinstance(row, list | tuple) or len(row) != 2:
            raise ConfigError(f"{child(path, i)}: expected a row of two numbers, "
                              f"got {describe(row)}")
        rows.append([number(v, child(child(path, i), j)) for j, v in enumerate(row)])
    return np.array(rows)


def region(value: Any, path: str = "region") -> ConvexRegion:
    """A convex polygon from a list of at least three ``[x, y]`` vertices."""
    vertices = points(value, path, min_length=3)
    try:
        return ConvexRegion(vertices)
    except ValueError as exc:
        raise ConfigError(_reprefix(str(exc), "region", path)) from None


SENSOR_KEYS = ("a", "b", "c", "theta")


def sensor(value: Any, path: str = "sensor") -> Sensor:
    """``{a, b, c = 1, theta = 0}``: axes a, b > 0, scale c > 0, orientation in radians."""
    source = table(value, path)
    check_keys(source, path, required=("a", "b"), optional=("c", "theta"))
    a = number(source["a"], child(path, "a"), positive=True)
    b = number(source["b"], child(path, "b"), positive=True)
    c = number(source.get("c", 1.0), child(path, "c"), positive=True)
    theta = number(source.get("theta", 0.0), child(path, "theta"))
    return Sensor(a, b, c, theta)


def sensor_to_dict(s: Sensor) -> dict:
    return {"a": s.a, "b": s.b, "c": s.c, "theta": s.theta}


def density(value: Any, path: str = "density"):
    """``{kind = "uniform", value = 1}`` or ``{kind = "gaussian_mixture", base, components}``."""
    source = table(value, path)
    if "kind" not in source:
        raise ConfigError(f"{child(path, 'kind')}: required field is missing; expected one of "
                          f"{', '.join(map(repr, DENSITY_KINDS))}")
    kind = string(source["kind"], child(path, "kind"), choices=DENSITY_KINDS)
    if kind == "uniform":
        check_keys(source, path, required=("kind",), optional=("value",))
        return UniformDensity(number(source.get("value", 1.0), child(path, "value"),
                                     positive=True))
    check_keys(source, path, required=("kind", "base", "components"))
    base = number(source["base"], child(path, "base"), minimum=0.0)
    components_path = child(path, "components")
    bumps = []
    for i, raw in enumerate(sequence(source["components"], components_path)):
        bump_path = child(components_path, i)
        bump = table(raw, bump_path)
        check_keys(bump, bump_path, required=("weight", "mean", "cov"))
        weight = number(bump["weight"], child(bump_path, "weight"), minimum=0.0)
        mean = point(bump["mean"], child(bump_path, "mean"))
        cov = matrix2(bump["cov"], child(bump_path, "cov"))
        try:
            bumps.append(GaussianBump(weight, tuple(mean), tuple(map(tuple, cov))))
        except ValueError as exc:
            raise ConfigError(f"{bump_path}.{exc}") from None
    try:
        return GaussianMixture(base, tuple(bumps))
    except ValueError as exc:
        raise ConfigError(_reprefix(str(exc), "density", path)) from None


def density_to_dict(d) -> dict:
    if isinstance(d, UniformDensity):
        return {"kind": "uniform", "value": d.value}
    return {"kind": "gaussian_mixture", "base": d.base,
            "components": [{"weight": b.weight, "mean": list(b.mean),
                            "cov": [list(r) for r in b.cov]} for b in d.bumps]}


def agent_positions(value: Any, path: str, where: ConvexRegion) -> np.ndarray:
    """Distinct ``[x, y]`` positions inside the region -> shape (n, 2)."""
    result = points(value, path, min_length=1)
    tol = 1e-9 * max(where.diameter, 1.0)
    inside = where.contains(result, tol=tol)
    for i in np.flatnonzero(~inside)[:1]:
        raise ConfigError(f"{child(path, int(i))}: expected a point inside the region, got "
                          f"{result[i].tolist()}")
    for i in range(len(result)):
        same = np.flatnonzero(np.all(result[i + 1:] == result[i], axis=1))
        if len(same):
            raise ConfigError(f"{child(path, int(i + 1 + same[0]))}: expected distinct "
                              f"positions, but it equals {child(path, i)}")
    return result


def _reprefix(message: str, old: str, new: str) -> str:
    """Geometry errors start with ``old`` (e.g. ``"region: ..."``); put ``new`` there."""
    if message.startswith(old):
        return new + message[len(old):]
    return f"{new}: {message}"
