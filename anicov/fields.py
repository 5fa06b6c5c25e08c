"""Checkers for every untrusted value, and the one error type they raise.

The untrusted values are wire messages, process configs, case, study and scenario files,
and TLS certificate and key files.

Each checker takes the value and its field path (``"cmd.vx_m_s"``,
``"density.components[0].cov"``) and returns the value normalised (Python scalars and
lists, numpy arrays, geometry objects) or raises :class:`InputError`, whose message starts
with that path and says what was expected and what was found, and whose ``kind`` says what
was wrong (``missing_field``, ``bad_type``, ``bad_shape``, ``not_finite``, ``bad_value``;
:mod:`anicov.wire` counts dropped messages by it).

The checks exist once; two wordings of their messages exist because users and tests
read both:

- :data:`LITERAL` shows what it lists as Python literals (``one of ['a', 'b']``,
  ``unknown field(s) ['x']; allowed: [...]``, ``an integer in [0, 9]``). Used by the wire
  messages and the world's and tracker's JSON configs.
- :data:`PROSE` words them for people (``one of 'a', 'b'``,
  ``x: unknown field; expected one of a, b``, ``an integer >= 1``, ``a list of 3``). Used by
  the agent config, case files (``anicov cells``), study files and scenario files.

The wire checkers are on the hot path of every message: they work on plain Python values
and touch numpy only to build the arrays they return.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping
from numbers import Integral, Real
from typing import Any

import numpy as np

from anicov.geometry import ConvexRegion, GaussianBump, GaussianMixture, Sensor, UniformDensity
from anicov.geometry.motion import (
    Circle,
    Linear,
    MovingBump,
    MovingMixture,
    Pulse,
    Stationary,
    Waypoints,
)

INT64_MAX = 2**63 - 1
DENSITY_KINDS = ("uniform", "gaussian_mixture")
MOTION_KINDS = ("linear", "circle", "waypoints")
MODULATION_KINDS = ("pulse",)
PEM_LABELS = {
    "certificate": ("CERTIFICATE",),
    "private key": ("PRIVATE KEY", "EC PRIVATE KEY", "RSA PRIVATE KEY"),
}
"""PEM block labels :meth:`Checks.pem_file` accepts for each kind of file (what Zenoh's
TLS reads: X.509 certificates; PKCS#8, SEC1 or PKCS#1 keys)."""


class InputError(ValueError):
    """A field of untrusted input (a file, a flag, a wire message) is missing or invalid.

    Parameters
    ----------
    message : str
        ``"<field path>: <expected ..., got ...>"``, e.g.
        ``"density.components[0].cov: expected a 2x2 list of numbers, got 3"``.
    kind : str
        What was wrong: ``"missing_field"``, ``"bad_type"``, ``"bad_shape"``,
        ``"not_finite"``, ``"bad_value"`` (the default), or a wire-level kind (see
        :class:`anicov.wire.WireError`).
    """

    def __init__(self, message: str, kind: str = "bad_value") -> None:
        super().__init__(message)
        self.kind = kind


def child(path: str, key: str | int) -> str:
    """Path of a member: ``child("a", "b") == "a.b"``, ``child("a", 0) == "a[0]"``."""
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else key


def unknown_fields(source: Mapping, allowed: Iterable[str]) -> list[str]:
    """The keys of ``source`` not in ``allowed``, as strings, in the order of ``source``."""
    allowed = set(allowed)
    return [str(key) for key in source if key not in allowed]


def frozen_array(items: list, dtype: type, columns: int | None = None) -> np.ndarray:
    """Read-only array of already validated entries, shape (n,) or (n, columns)."""
    array = np.array(items, dtype=dtype)
    if columns is not None:
        array = array.reshape(-1, columns)
    array.setflags(write=False)
    return array


def sensor_to_dict(s: Sensor) -> dict:
    """A sensor as the table :meth:`Checks.sensor` reads."""
    return {"a": s.a, "b": s.b, "c": s.c, "theta": s.theta}


def density_to_dict(d) -> dict:
    """A density as the table :meth:`Checks.density` reads (moving mixtures included)."""
    if isinstance(d, UniformDensity):
        return {"kind": "uniform", "value": d.value}
    if isinstance(d, MovingMixture):
        return {
            "kind": "gaussian_mixture",
            "base": d.base,
            "components": [_moving_bump_to_dict(b) for b in d.bumps],
        }
    return {
        "kind": "gaussian_mixture",
        "base": d.base,
        "components": [
            {"weight": b.weight, "mean": list(b.mean), "cov": [list(r) for r in b.cov]}
            for b in d.bumps
        ],
    }


def _moving_bump_to_dict(b: MovingBump) -> dict:
    out: dict[str, Any] = {"weight": b.weight, "cov": [list(r) for r in b.cov]}
    path = b.path
    if isinstance(path, Stationary):
        out["mean"] = list(path.point)
    elif isinstance(path, Linear):
        out["mean"] = list(path.start)
        out["motion"] = {"kind": "linear", "velocity_m_s": list(path.velocity_m_s)}
    elif isinstance(path, Circle):
        out["motion"] = {
            "kind": "circle",
            "center": list(path.center),
            "radius_m": path.radius_m,
            "omega_rad_s": path.omega_rad_s,
            "phase_rad": path.phase_rad,
        }
    else:
        out["motion"] = {
            "kind": "waypoints",
            "points": [list(p) for p in path.points],
            "speed_m_s": path.speed_m_s,
            "loop": path.loop,
        }
    if b.modulation is not None:
        m = b.modulation
        out["modulation"] = {
            "kind": "pulse",
            "period_s": m.period_s,
            "width_s": m.width_s,
            "start_s": m.start_s,
            "floor": m.floor,
        }
    return out


def _truncated(text: str, limit: int) -> str:
    return text if len(text) <= limit else f"{text[: limit - 3]}..."


_LISTS = (list, tuple)  # isinstance with a tuple of types is faster than with a union
_FLOATS = frozenset({float})
_INTS = frozenset({int})


class Checks:
    """The checkers, worded as :data:`LITERAL` (see the module docstring).

    A subclass changes the wording only: :meth:`found`, :meth:`one_of`,
    :meth:`not_a_map`, :meth:`unknown`, :meth:`out_of_range` and :attr:`text_limit`.
    """

    __slots__ = ()  # no instance dict: a method lookup on the hot path is one type lookup

    #: Longest string :meth:`text` accepts unless told (None: no limit).
    text_limit: int | None = 4096

    # -- wording ---------------------------------------------------------------------

    def found(self, value: Any) -> str:
        """A found value of the wrong type, for an error message."""
        return _truncated(repr(value), 60)

    def one_of(self, choices: tuple) -> str:
        """``"one of ..."`` for the allowed values ``choices``."""
        return f"one of {list(choices)}"

    def not_a_map(self, value: Any, name: str) -> str:
        """The message for a ``value`` at ``name`` that is not a mapping."""
        return f"{name}: expected a map, got {type(value).__name__}"

    def unknown(self, name: str, unknown: list[str], allowed: set[str]) -> str:
        """The message for the ``unknown`` keys (in the source's order) of ``name``."""
        return f"{name}: unknown field(s) {sorted(unknown)}; allowed: {sorted(allowed)}"

    def out_of_range(self, name: str, value: int, minimum: float, maximum: float) -> str:
        """The message for an integer outside ``[minimum, maximum]``."""
        return f"{name}: expected an integer in [{minimum}, {maximum}], got {value}"

    # -- maps and keys ---------------------------------------------------------------

    def mapping(self, value: Any, name: str) -> Mapping:
        """``value`` itself if it is a mapping (msgpack map, JSON object, TOML table)."""
        if not isinstance(value, Mapping):
            raise InputError(self.not_a_map(value, name), kind="bad_type")
        return value

    def require(self, source: Mapping, key: str, path: str) -> Any:
        """``source[key]``, or a ``missing_field`` error naming ``child(path, key)``."""
        if key not in source:
            raise InputError(f"{child(path, key)}: required field is missing", kind="missing_field")
        return source[key]

    def keys(
        self, source: Mapping, path: str, required: Iterable[str] = (), optional: Iterable[str] = ()
    ) -> None:
        """Refuse unknown keys of ``source`` (they are usually typos), then missing ones.

        The missing keys refused are those of ``required``; ``optional`` keys may be absent.
        """
        required = tuple(required)
        allowed = {*required, *optional}
        unknown = unknown_fields(source, allowed)
        if unknown:
            raise InputError(self.unknown(path, unknown, allowed))
        for key in required:
            self.require(source, key, path)

    # -- scalars ---------------------------------------------------------------------

    def number(
        self,
        value: Any,
        name: str,
        *,
        minimum: float | None = None,
        maximum: float | None = None,
        positive: bool = False,
    ) -> float:
        """A finite real number (not a bool), optionally bounded; returned as ``float``."""
        if type(value) is not float:  # a Python float needs no conversion
            value = self._scalar(value, name, False)
        if not math.isfinite(value):
            raise InputError(f"{name}: expected a finite number, got {value!r}", kind="not_finite")
        if positive and value <= 0:
            raise InputError(f"{name}: expected a number > 0, got {value!r}")
        if minimum is not None and value < minimum:
            raise InputError(f"{name}: expected a number >= {minimum}, got {value!r}")
        if maximum is not None and value > maximum:
            raise InputError(f"{name}: expected a number <= {maximum}, got {value!r}")
        return value

    def integer(
        self, value: Any, name: str, *, minimum: float = 0, maximum: float = INT64_MAX
    ) -> int:
        """An integer in ``[minimum, maximum]``, returned as ``int``.

        Not a bool, not a float such as ``5.0``. A bound of ``-math.inf`` / ``math.inf``
        leaves that side unbounded.
        """
        if type(value) is not int:  # a Python int needs no conversion
            value = self._scalar(value, name, True)
        if not minimum <= value <= maximum:
            raise InputError(self.out_of_range(name, value, minimum, maximum))
        return value

    def boolean(self, value: Any, name: str) -> bool:
        """A bool (``true``/``false``, not 0/1)."""
        if not isinstance(value, bool | np.bool_):
            raise InputError(
                f"{name}: expected true or false, got {self.found(value)}", kind="bad_type"
            )
        return bool(value)

    def text(
        self, value: Any, name: str, *, max_length: int | None = None, choices: Iterable[str] = ()
    ) -> str:
        """A string of at most ``max_length`` characters, one of ``choices`` if given.

        ``max_length`` defaults to :attr:`text_limit`.
        """
        if not isinstance(value, str):
            raise InputError(f"{name}: expected a string, got {self.found(value)}", kind="bad_type")
        limit = self.text_limit if max_length is None else max_length
        if limit is not None and len(value) > limit:
            raise InputError(f"{name}: longer than {limit} characters")
        choices = tuple(choices)
        if choices and value not in choices:
            raise InputError(f"{name}: expected {self.one_of(choices)}, got {value!r}")
        return value

    def _scalar(self, value: Any, name: str, integral: bool) -> int | float:
        """``value`` as a Python ``int`` (``integral``) or ``float``; bools are refused."""
        if isinstance(value, bool | np.bool_) or not isinstance(
            value, Integral if integral else Real
        ):
            what = "an integer" if integral else "a number"
            raise InputError(f"{name}: expected {what}, got {self.found(value)}", kind="bad_type")
        if integral:
            return int(value)
        try:
            return float(value)
        except OverflowError:
            raise InputError(f"{name}: expected a finite number", kind="not_finite") from None

    # -- columns of numbers (wire messages) ------------------------------------------

    def float_list(self, value: Any, name: str, *, length: int | None = None) -> list[float]:
        """A list of finite numbers, shape (n,), as Python floats; ``length`` fixes n."""
        return self._numbers(value, name, False, None, length)

    def int_list(
        self,
        value: Any,
        name: str,
        *,
        minimum: int = 0,
        maximum: int = INT64_MAX,
        length: int | None = None,
    ) -> list[int]:
        """A list of integers in ``[minimum, maximum]``, shape (n,), as Python ints."""
        return self._numbers(value, name, True, None, length, minimum, maximum)

    def float_array(
        self, value: Any, name: str, *, columns: int | None = None, length: int | None = None
    ) -> np.ndarray:
        """A read-only float64 array of finite numbers, shape (n,) or (n, columns).

        ``length`` fixes n when given.
        """
        items = self._numbers(value, name, False, columns, length)
        return frozen_array(items, np.float64, columns)

    def int_array(
        self,
        value: Any,
        name: str,
        *,
        minimum: int = 0,
        maximum: int = INT64_MAX,
        columns: int | None = None,
        length: int | None = None,
    ) -> np.ndarray:
        """A read-only int64 array with entries in ``[minimum, maximum]``.

        Shape (n,), or (n, columns) if ``columns`` is given.
        """
        items = self._numbers(value, name, True, columns, length, minimum, maximum)
        return frozen_array(items, np.int64, columns)

    def counts(self, value: Any, name: str) -> dict[str, int]:
        """A map of string keys to non-negative integer counts."""
        source = self.mapping(value, name)
        result = {}
        for key, count in source.items():
            key = self.text(key, f"{name} key", max_length=64)
            result[key] = self.integer(count, f"{name}[{key!r}]")
        return result

    def _as_list(self, value: Any, name: str, integral: bool) -> list:
        """A list, tuple or numpy array as a list (nested rows stay as they are)."""
        if isinstance(value, np.ndarray):
            value = value.tolist()  # a 0-d array gives a scalar, refused below
        if not isinstance(value, _LISTS):
            what = "integers" if integral else "numbers"
            raise InputError(
                f"{name}: expected a list of {what}, got {self.found(value)}", kind="bad_type"
            )
        return list(value)

    def _numbers(
        self,
        value: Any,
        name: str,
        integral: bool,
        columns: int | None,
        length: int | None,
        minimum: int = 0,
        maximum: int = INT64_MAX,
    ) -> list:
        """The validated entries of a list (or array) of shape (n,) or (n, columns).

        The one checker behind the column checkers: it works on plain Python values (cheap
        for the few entries of a wire message) and returns the entries flattened row by
        row, as ``int`` (``integral``, in ``[minimum, maximum]``) or finite ``float``; a
        list of shape (n,) that needs no conversion is returned itself.
        """
        if type(value) is not list:  # msgpack gives lists; the constructors may get more
            value = self._as_list(value, name, integral)
        count = len(value)
        if columns is None:
            items = value
        else:
            items = []
            for row in value:
                if isinstance(row, np.ndarray):
                    row = row.tolist()
                if not isinstance(row, _LISTS) or len(row) != columns:
                    raise InputError(
                        f"{name}: expected shape (n, {columns}), got row {self.found(row)}",
                        kind="bad_shape",
                    )
                items += row
        if not (_INTS if integral else _FLOATS).issuperset(map(type, items)):
            # Other entries (ints for floats, numpy scalars, bools, strings, lists) are rare:
            # convert or refuse them one by one.
            for item in items:
                if isinstance(item, list | tuple | np.ndarray):
                    raise InputError(
                        f"{name}: expected a flat list, got {self.found(item)}", kind="bad_shape"
                    )
            # (A loop, not a comprehension: its closure would cost every call cells.)
            converted = []
            for item in items:
                converted.append(self._scalar(item, name, integral))
            items = converted
        if length is not None and count != length:
            raise InputError(f"{name}: expected {length} entries, got {count}", kind="bad_shape")
        if integral:
            if items and not (minimum <= min(items) and max(items) <= maximum):
                raise InputError(f"{name}: integers must be in [{minimum}, {maximum}]")
        elif not all(map(math.isfinite, items)):
            raise InputError(f"{name}: expected finite numbers", kind="not_finite")
        return items

    # -- lists, points and matrices (files) ------------------------------------------

    def sequence(
        self, value: Any, name: str, *, min_length: int = 0, length: int | None = None
    ) -> list:
        """A list (JSON array, TOML array) with a length constraint."""
        if not isinstance(value, _LISTS):
            raise InputError(f"{name}: expected a list, got {self.found(value)}", kind="bad_type")
        if length is not None and len(value) != length:
            raise InputError(
                f"{name}: expected a list of {length}, got {len(value)} entries", kind="bad_shape"
            )
        if len(value) < min_length:
            raise InputError(
                f"{name}: expected a list of at least {min_length}, got {len(value)} entries",
                kind="bad_shape",
            )
        return list(value)

    def point(self, value: Any, name: str, *, sizes: tuple[int, ...] = (2,)) -> np.ndarray:
        """An ``[x, y]`` pair of finite numbers -> shape (2,), or a row of a length in ``sizes``.

        ``sizes`` gives the lengths allowed (e.g. ``(2, 3)`` for ``[x, y]`` or
        ``[x, y, theta]``).
        """
        if not isinstance(value, _LISTS) or len(value) not in sizes:
            shape = (
                "[x, y] (two numbers)"
                if sizes == (2,)
                else f"a row of {' or '.join(map(str, sizes))} numbers"
            )
            raise InputError(f"{name}: expected {shape}, got {self.found(value)}", kind="bad_shape")
        return np.array([self.number(v, child(name, i)) for i, v in enumerate(value)])

    def points(self, value: Any, name: str, *, min_length: int = 1) -> np.ndarray:
        """A list of ``[x, y]`` pairs -> shape (n, 2)."""
        items = self.sequence(value, name, min_length=min_length)
        return np.array([self.point(p, child(name, i)) for i, p in enumerate(items)]).reshape(-1, 2)

    def matrix2(self, value: Any, name: str) -> np.ndarray:
        """A 2 x 2 matrix given as ``[[m00, m01], [m10, m11]]``."""
        if not isinstance(value, _LISTS) or len(value) != 2:
            raise InputError(
                f"{name}: expected a 2x2 list [[xx, xy], [yx, yy]], got {self.found(value)}",
                kind="bad_shape",
            )
        rows = []
        for i, row in enumerate(value):
            if not isinstance(row, _LISTS) or len(row) != 2:
                raise InputError(
                    f"{child(name, i)}: expected a row of two numbers, got {self.found(row)}",
                    kind="bad_shape",
                )
            rows.append([self.number(v, child(child(name, i), j)) for j, v in enumerate(row)])
        return np.array(rows)

    # -- the model's objects ---------------------------------------------------------

    def region(self, value: Any, name: str = "region") -> ConvexRegion:
        """A convex polygon from a list of at least three ``[x, y]`` vertices."""
        vertices = self.points(value, name, min_length=3)
        try:
            return ConvexRegion(vertices)
        except ValueError as exc:
            raise InputError(_reprefix(str(exc), "region", name)) from None

    def sensor(self, value: Any, name: str = "sensor") -> Sensor:
        """``{a, b, c = 1, theta = 0}``: axes a, b > 0, scale c > 0, orientation in radians."""
        source = self.mapping(value, name)
        self.keys(source, name, required=("a", "b"), optional=("c", "theta"))
        a = self.number(source["a"], child(name, "a"), positive=True)
        b = self.number(source["b"], child(name, "b"), positive=True)
        c = self.number(source.get("c", 1.0), child(name, "c"), positive=True)
        theta = self.number(source.get("theta", 0.0), child(name, "theta"))
        return Sensor(a, b, c, theta)

    def density(self, value: Any, name: str = "density", *, moving: bool = False):
        """A density checked from its map; with ``moving`` it may be a moving mixture.

        It is a :class:`UniformDensity`, a :class:`GaussianMixture` or (``moving``) a
        :class:`~anicov.geometry.motion.MovingMixture`.

        The map is ``{kind = "uniform", value = 1}`` or
        ``{kind = "gaussian_mixture", base, components = [{weight, mean, cov}, ...]}``;
        with ``moving`` a component may also have a ``motion`` (``linear``: with
        ``mean`` and ``velocity_m_s``; ``circle``: ``center``, ``radius_m``,
        ``omega_rad_s``, ``phase_rad = 0``, no ``mean``; ``waypoints``: ``points``,
        ``speed_m_s``, ``loop = false``, no ``mean``) and a ``modulation`` (``pulse``:
        ``period_s``, ``width_s``, ``start_s = 0``, ``floor = 0``). A mixture with neither
        is a static :class:`GaussianMixture`; without ``moving`` both are refused.
        """
        source = self.mapping(value, name)
        if "kind" not in source:
            raise InputError(
                f"{child(name, 'kind')}: required field is missing; expected "
                f"{self.one_of(DENSITY_KINDS)}",
                kind="missing_field",
            )
        kind = self.text(source["kind"], child(name, "kind"), choices=DENSITY_KINDS)
        if kind == "uniform":
            self.keys(source, name, required=("kind",), optional=("value",))
            return UniformDensity(
                self.number(source.get("value", 1.0), child(name, "value"), positive=True)
            )
        self.keys(source, name, required=("kind", "base", "components"))
        base = self.number(source["base"], child(name, "base"), minimum=0.0)
        components = child(name, "components")
        bumps = []
        for i, raw in enumerate(self.sequence(source["components"], components)):
            bumps.append(self._component(raw, child(components, i), moving))
        try:
            if any(isinstance(b, MovingBump) for b in bumps):
                return MovingMixture(base, tuple(self._as_moving(b) for b in bumps))
            return GaussianMixture(base, tuple(bumps))
        except ValueError as exc:
            raise InputError(_reprefix(str(exc), "density", name)) from None

    def _component(self, raw: Any, where: str, moving: bool):
        """One mixture component: a :class:`GaussianBump`, or a :class:`MovingBump`."""
        bump = self.mapping(raw, where)
        dynamic = [key for key in ("motion", "modulation") if key in bump]
        if dynamic and not moving:
            raise InputError(
                f"{child(where, dynamic[0])}: a moving density is not accepted here "
                "(only in study files)"
            )
        motion = None
        if "motion" in bump:
            motion = self.mapping(bump["motion"], child(where, "motion"))
            if "kind" not in motion:
                raise InputError(
                    f"{child(where, 'motion.kind')}: required field is missing; expected "
                    f"{self.one_of(MOTION_KINDS)}",
                    kind="missing_field",
                )
            self.text(motion["kind"], child(where, "motion.kind"), choices=MOTION_KINDS)
        has_mean = motion is None or motion["kind"] == "linear"
        if not has_mean and "mean" in bump:
            raise InputError(
                f"{child(where, 'mean')}: not used with motion kind {motion['kind']!r} "
                "(the motion gives the mean); remove it"
            )
        required = ("weight", "mean", "cov") if has_mean else ("weight", "cov")
        self.keys(
            bump, where, required=required, optional=("motion", "modulation") if moving else ()
        )
        weight = self.number(bump["weight"], child(where, "weight"), minimum=0.0)
        cov = tuple(map(tuple, self.matrix2(bump["cov"], child(where, "cov"))))
        mean = tuple(self.point(bump["mean"], child(where, "mean"))) if has_mean else None
        try:
            if not dynamic:
                return GaussianBump(weight, mean, cov)
            path = self._path(motion, child(where, "motion"), mean)
            modulation = None
            if "modulation" in bump:
                modulation = self._modulation(bump["modulation"], child(where, "modulation"))
            return MovingBump(weight, cov, path, modulation)
        except InputError:
            raise
        except ValueError as exc:
            raise InputError(f"{where}.{exc}") from None

    def _path(self, motion: Mapping | None, name: str, mean):
        """The path of a component's mean: its ``motion`` table, or its fixed ``mean``."""
        if motion is None:
            return Stationary(mean)
        kind = motion["kind"]
        if kind == "linear":
            self.keys(motion, name, required=("kind", "velocity_m_s"))
            return Linear(
                mean, tuple(self.point(motion["velocity_m_s"], child(name, "velocity_m_s")))
            )
        if kind == "circle":
            self.keys(
                motion,
                name,
                required=("kind", "center", "radius_m", "omega_rad_s"),
                optional=("phase_rad",),
            )
            return Circle(
                tuple(self.point(motion["center"], child(name, "center"))),
                self.number(motion["radius_m"], child(name, "radius_m"), positive=True),
                self.number(motion["omega_rad_s"], child(name, "omega_rad_s")),
                self.number(motion.get("phase_rad", 0.0), child(name, "phase_rad")),
            )
        self.keys(motion, name, required=("kind", "points", "speed_m_s"), optional=("loop",))
        points = self.points(motion["points"], child(name, "points"), min_length=2)
        return Waypoints(
            tuple(map(tuple, points.tolist())),
            self.number(motion["speed_m_s"], child(name, "speed_m_s"), positive=True),
            self.boolean(motion.get("loop", False), child(name, "loop")),
        )

    def _modulation(self, value: Any, name: str) -> Pulse:
        """A component's weight modulation (a :class:`Pulse`)."""
        source = self.mapping(value, name)
        if "kind" not in source:
            raise InputError(
                f"{child(name, 'kind')}: required field is missing; expected "
                f"{self.one_of(MODULATION_KINDS)}",
                kind="missing_field",
            )
        self.text(source["kind"], child(name, "kind"), choices=MODULATION_KINDS)
        self.keys(
            source, name, required=("kind", "period_s", "width_s"), optional=("start_s", "floor")
        )
        return Pulse(
            self.number(source["period_s"], child(name, "period_s"), positive=True),
            self.number(source["width_s"], child(name, "width_s"), positive=True),
            self.number(source.get("start_s", 0.0), child(name, "start_s")),
            self.number(source.get("floor", 0.0), child(name, "floor"), minimum=0.0),
        )

    @staticmethod
    def _as_moving(bump) -> MovingBump:
        if isinstance(bump, MovingBump):
            return bump
        return MovingBump(bump.weight, bump.cov, Stationary(bump.mean))

    def positions(self, value: Any, name: str, where: ConvexRegion) -> np.ndarray:
        """Distinct ``[x, y]`` positions inside the region ``where`` -> shape (n, 2)."""
        result = self.points(value, name, min_length=1)
        tol = 1e-9 * max(where.diameter, 1.0)
        inside = where.contains(result, tol=tol)
        for i in np.flatnonzero(~inside)[:1]:
            raise InputError(
                f"{child(name, int(i))}: expected a point inside the region, "
                f"got {result[i].tolist()}"
            )
        for i in range(len(result)):
            same = np.flatnonzero(np.all(result[i + 1 :] == result[i], axis=1))
            if len(same):
                raise InputError(
                    f"{child(name, int(i + 1 + same[0]))}: expected distinct "
                    f"positions, but it equals {child(name, i)}"
                )
        return result

    # -- files -----------------------------------------------------------------------

    def load_json(self, path, name: str) -> Mapping:
        """The JSON object in file ``path``; errors name ``name`` and the file."""
        try:
            with open(path, encoding="utf-8") as stream:
                data = json.load(stream)
        except OSError as exc:
            raise InputError(f"{name}: cannot read {path}: {exc.strerror}") from None
        except json.JSONDecodeError as exc:
            raise InputError(f"{name}: {path} is not valid JSON ({exc})") from None
        return self.mapping(data, name)

    def pem_file(self, value: Any, name: str, what: str = "certificate") -> bytes:
        """The bytes of PEM file ``value`` holding a ``what`` (:data:`PEM_LABELS`).

        Checks only that the file is readable and has a ``-----BEGIN <label>-----`` line
        of that kind; whether the certificate or key inside is valid is for the parser
        (:mod:`deploy.tls`) or for the TLS handshake to say.
        """
        path = self.text(value, name)
        expected = f"a PEM {what} file"
        try:
            with open(path, "rb") as stream:
                data = stream.read()
        except OSError as exc:
            raise InputError(
                f"{name}: expected {expected}, cannot read {path!r}: {exc.strerror}"
            ) from None
        labels = PEM_LABELS[what]
        if not any(f"-----BEGIN {label}-----".encode() in data for label in labels):
            raise InputError(
                f"{name}: expected {expected} (a '-----BEGIN {labels[0]}-----' "
                f"block), got {path!r} without one"
            )
        return data


class ProseChecks(Checks):
    """The checkers, worded as :data:`PROSE` (see the module docstring)."""

    __slots__ = ()
    text_limit = None

    def found(self, value: Any) -> str:
        """A found value for people: ``a table``, ``a list of 3``, or a short repr."""
        if isinstance(value, Mapping):
            return "a table"
        if isinstance(value, _LISTS):
            return f"a list of {len(value)}"
        return _truncated(repr(value), 40)

    def one_of(self, choices: tuple) -> str:
        """``"one of 'a', 'b'"`` for the allowed values ``choices``."""
        return f"one of {', '.join(map(repr, choices))}"

    def not_a_map(self, value: Any, name: str) -> str:
        """The message for a ``value`` at ``name`` (or the whole input) that is not a table."""
        return f"{name or 'input'}: expected a table/object, got {self.found(value)}"

    def unknown(self, name: str, unknown: list[str], allowed: set[str]) -> str:
        """The message for the first of the ``unknown`` keys of ``name``, listing ``allowed``."""
        return (
            f"{child(name, unknown[0])}: unknown field; expected one of "
            f"{', '.join(sorted(allowed))}"
        )

    def out_of_range(self, name: str, value: int, minimum: float, maximum: float) -> str:
        """The message for an integer outside ``[minimum, maximum]``, naming the bound broken."""
        if value < minimum:
            return f"{name}: expected an integer >= {minimum}, got {value}"
        return f"{name}: expected an integer <= {maximum}, got {value}"


LITERAL = Checks()
"""The checkers for wire messages and the world's and tracker's configs."""
PROSE = ProseChecks()
"""The checkers for the agent config and case, study and scenario files."""


def _reprefix(message: str, old: str, new: str) -> str:
    """Geometry errors start with ``old`` (e.g. ``"region: ..."``); put ``new`` there."""
    if message.startswith(old):
        return new + message[len(old) :]
    return f"{new}: {message}"
