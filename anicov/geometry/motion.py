"""Densities that move: paths of Gaussian components, weight pulses, moving mixtures.

Pure: time is an argument (seconds since the run's start, ``t = 0``), nothing is read
from a clock. A :class:`MovingMixture` gives, at any ``t``, a
:class:`~anicov.geometry.density.DensityState`: the static
:class:`~anicov.geometry.density.GaussianMixture` at ``t`` (whose exact polygon moments
apply unchanged) with each component's mean velocity and weight rate at ``t``, from which
``d phi / d t`` and the exact centroid rate ``dC/dt`` of a cell follow.

Paths (each gives ``position(t_s)`` (2,) in metres and ``velocity(t_s)`` (2,) in m/s):

- :class:`Stationary`: ``mu(t) = point``.
- :class:`Linear`: ``mu(t) = start + velocity_m_s t``.
- :class:`Circle`: ``mu(t) = center + radius_m (cos a, sin a)``, ``a = omega_rad_s t +
  phase_rad`` (counter-clockwise for ``omega_rad_s > 0``).
- :class:`Waypoints`: along the polyline ``points`` at ``speed_m_s`` from ``points[0]`` at
  ``t = 0``; with ``loop`` back to ``points[0]`` and round again, otherwise it stops at
  the last point. At a corner the velocity is the next segment's (right-continuous).

Weight modulation: :class:`Pulse` multiplies a component's peak height by
``floor + (1 - floor) sin^2(pi tau / width_s)`` while ``tau = (t - start_s) mod period_s``
is below ``width_s``, and by ``floor`` otherwise: a smooth (C^1) periodic pulse.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .density import DensityState, GaussianBump, GaussianMixture, _finite_array


def _finite(value, name: str, minimum: float | None = None, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"{name}: expected a finite number, got {value!r}")
    if positive and value <= 0:
        raise ValueError(f"{name}: expected a number > 0, got {value!r}")
    if minimum is not None and value < minimum:
        raise ValueError(f"{name}: expected a number >= {minimum}, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class Stationary:
    """A mean that stays at ``point`` (x, y), metres."""

    point: tuple[float, float]

    def __post_init__(self) -> None:
        object.__setattr__(self, "point", tuple(_finite_array(self.point, (2,), "mean").tolist()))

    def position(self, t_s: float) -> np.ndarray:
        """The mean at ``t_s``, shape (2,), metres."""
        return np.array(self.point)

    def velocity(self, t_s: float) -> np.ndarray:
        """Zero, shape (2,), m/s."""
        return np.zeros(2)


@dataclass(frozen=True)
class Linear:
    """``mu(t) = start + velocity_m_s t``: ``start`` (2,) m at ``t = 0``, velocity (2,) m/s."""

    start: tuple[float, float]
    velocity_m_s: tuple[float, float]

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", tuple(_finite_array(self.start, (2,), "mean").tolist()))
        velocity = _finite_array(self.velocity_m_s, (2,), "motion.velocity_m_s")
        object.__setattr__(self, "velocity_m_s", tuple(velocity.tolist()))

    def position(self, t_s: float) -> np.ndarray:
        """The mean at ``t_s``, shape (2,), metres."""
        return np.array(self.start) + t_s * np.array(self.velocity_m_s)

    def velocity(self, t_s: float) -> np.ndarray:
        """``velocity_m_s``, shape (2,), m/s."""
        return np.array(self.velocity_m_s)


@dataclass(frozen=True)
class Circle:
    """``mu(t) = center + radius_m (cos a, sin a)`` with ``a = omega_rad_s t + phase_rad``."""

    center: tuple[float, float]
    radius_m: float
    omega_rad_s: float
    phase_rad: float = 0.0

    def __post_init__(self) -> None:
        center = _finite_array(self.center, (2,), "motion.center")
        object.__setattr__(self, "center", tuple(center.tolist()))
        object.__setattr__(
            self, "radius_m", _finite(self.radius_m, "motion.radius_m", positive=True)
        )
        object.__setattr__(self, "omega_rad_s", _finite(self.omega_rad_s, "motion.omega_rad_s"))
        object.__setattr__(self, "phase_rad", _finite(self.phase_rad, "motion.phase_rad"))

    def position(self, t_s: float) -> np.ndarray:
        """The mean at ``t_s``, shape (2,), metres."""
        angle = self.omega_rad_s * t_s + self.phase_rad
        return np.array(self.center) + self.radius_m * np.array([math.cos(angle), math.sin(angle)])

    def velocity(self, t_s: float) -> np.ndarray:
        """``radius_m omega_rad_s (-sin a, cos a)``, shape (2,), m/s."""
        angle = self.omega_rad_s * t_s + self.phase_rad
        speed = self.radius_m * self.omega_rad_s
        return speed * np.array([-math.sin(angle), math.cos(angle)])


@dataclass(frozen=True)
class Waypoints:
    """Along the polyline ``points`` (m >= 2, 2) at ``speed_m_s`` from ``points[0]`` at t = 0.

    With ``loop`` the path closes (last point back to the first) and repeats; without, the
    mean stops at the last point (and before ``t = 0`` it waits at the first).
    """

    points: tuple[tuple[float, float], ...]
    speed_m_s: float
    loop: bool = False

    def __post_init__(self) -> None:
        try:
            points = np.array(self.points, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(
                f"motion.points: expected a list of [x, y], got {self.points!r}"
            ) from None
        if points.ndim != 2 or points.shape[1] != 2 or len(points) < 2:
            raise ValueError(f"motion.points: expected at least two [x, y], got {self.points!r}")
        if not np.all(np.isfinite(points)):
            raise ValueError("motion.points: expected finite numbers")
        closed = np.vstack([points, points[:1]]) if self.loop else points
        lengths = np.hypot(*np.diff(closed, axis=0).T)
        for i in np.flatnonzero(lengths == 0)[:1]:
            raise ValueError(
                f"motion.points[{(i + 1) % len(points)}]: expected a point other than the one "
                f"before it (a segment of length 0)"
            )
        object.__setattr__(self, "points", tuple(map(tuple, points.tolist())))
        object.__setattr__(
            self, "speed_m_s", _finite(self.speed_m_s, "motion.speed_m_s", positive=True)
        )
        if not isinstance(self.loop, bool):
            raise ValueError(f"motion.loop: expected true or false, got {self.loop!r}")
        object.__setattr__(self, "_path", closed)
        object.__setattr__(self, "_arc", np.concatenate([[0.0], np.cumsum(lengths)]))

    @property
    def length_m(self) -> float:
        """The path's length (closed when looping), metres."""
        return float(self._arc[-1])

    def _segment(self, t_s: float) -> tuple[int, float, bool]:
        """(segment index, distance along it, moving) at ``t_s``."""
        s = self.speed_m_s * t_s
        if self.loop:
            s = s % self.length_m
        elif s <= 0:
            return 0, 0.0, False
        elif s >= self.length_m:
            last = len(self._arc) - 2
            return last, float(self._arc[-1] - self._arc[-2]), False
        i = min(int(np.searchsorted(self._arc, s, side="right")) - 1, len(self._arc) - 2)
        return i, s - float(self._arc[i]), True

    def position(self, t_s: float) -> np.ndarray:
        """The mean at ``t_s``, shape (2,), metres."""
        i, along, _ = self._segment(t_s)
        start, end = self._path[i], self._path[i + 1]
        return start + along / float(self._arc[i + 1] - self._arc[i]) * (end - start)

    def velocity(self, t_s: float) -> np.ndarray:
        """``speed_m_s`` along the current segment (0 once stopped), shape (2,), m/s."""
        i, _, moving = self._segment(t_s)
        if not moving:
            return np.zeros(2)
        step = self._path[i + 1] - self._path[i]
        return self.speed_m_s * step / float(self._arc[i + 1] - self._arc[i])


Path = Stationary | Linear | Circle | Waypoints


@dataclass(frozen=True)
class Pulse:
    """A smooth periodic pulse of a component's weight (a factor in ``[floor, 1]``).

    Parameters
    ----------
    period_s : float
        > 0, seconds between pulse starts.
    width_s : float
        Pulse length, ``0 < width_s <= period_s``, seconds.
    start_s : float
        When a pulse starts (and every ``period_s`` before and after), seconds.
    floor : float
        The factor between pulses, in ``[0, 1]``.
    """

    period_s: float
    width_s: float
    start_s: float = 0.0
    floor: float = 0.0

    def __post_init__(self) -> None:
        period = _finite(self.period_s, "modulation.period_s", positive=True)
        width = _finite(self.width_s, "modulation.width_s", positive=True)
        if width > period:
            raise ValueError(
                f"modulation.width_s: expected a number <= period_s ({period}), got {width}"
            )
        floor = _finite(self.floor, "modulation.floor", minimum=0.0)
        if floor > 1:
            raise ValueError(f"modulation.floor: expected a number <= 1, got {floor}")
        object.__setattr__(self, "period_s", period)
        object.__setattr__(self, "width_s", width)
        object.__setattr__(self, "start_s", _finite(self.start_s, "modulation.start_s"))
        object.__setattr__(self, "floor", floor)

    def _phase(self, t_s: float) -> float | None:
        tau = (t_s - self.start_s) % self.period_s
        return math.pi * tau / self.width_s if tau < self.width_s else None

    def factor(self, t_s: float) -> float:
        """The weight's factor at ``t_s``, in ``[floor, 1]``."""
        phase = self._phase(t_s)
        rise = 0.0 if phase is None else math.sin(phase) ** 2
        return self.floor + (1.0 - self.floor) * rise

    def rate(self, t_s: float) -> float:
        """``d factor / dt`` at ``t_s``, 1/s."""
        phase = self._phase(t_s)
        if phase is None:
            return 0.0
        return (1.0 - self.floor) * math.pi / self.width_s * math.sin(2 * phase)


@dataclass(frozen=True)
class MovingBump:
    """One Gaussian component whose mean follows ``path`` and whose weight may pulse.

    Parameters
    ----------
    weight : float
        Peak height (>= 0) when the modulation's factor is 1, density units.
    cov : array_like, shape (2, 2)
        Symmetric positive definite covariance, square metres (constant in time).
    path : Stationary, Linear, Circle or Waypoints
    modulation : Pulse or None
        None: a constant weight.
    """

    weight: float
    cov: tuple[tuple[float, float], tuple[float, float]]
    path: Path
    modulation: Pulse | None = None

    def __post_init__(self) -> None:
        # Validated once, as the static bump at the path's start.
        bump = GaussianBump(self.weight, tuple(self.path.position(0.0)), self.cov)
        object.__setattr__(self, "weight", bump.weight)
        object.__setattr__(self, "cov", bump.cov)

    @property
    def min_weight(self) -> float:
        """The smallest weight over all time."""
        return self.weight * (1.0 if self.modulation is None else self.modulation.floor)

    def weight_at(self, t_s: float) -> float:
        """The peak height at ``t_s``."""
        return self.weight * (1.0 if self.modulation is None else self.modulation.factor(t_s))

    def weight_rate(self, t_s: float) -> float:
        """``d weight / dt`` at ``t_s``, density units per second."""
        return 0.0 if self.modulation is None else self.weight * self.modulation.rate(t_s)


@dataclass(frozen=True)
class MovingMixture:
    """``phi(q, t) = base + sum_k w_k(t) exp(-1/2 (q - mu_k(t))^T S_k^-1 (q - mu_k(t)))``.

    ``phi(., t)`` must not be 0 everywhere at any ``t``: ``base > 0`` or some component's
    weight never falls to 0.
    """

    base: float
    bumps: tuple[MovingBump, ...]

    def __post_init__(self) -> None:
        if not (isinstance(self.base, int | float) and math.isfinite(self.base) and self.base >= 0):
            raise ValueError(f"density.base: expected a finite number >= 0, got {self.base!r}")
        object.__setattr__(self, "base", float(self.base))
        object.__setattr__(self, "bumps", tuple(self.bumps))
        if self.base == 0 and not any(b.min_weight > 0 for b in self.bumps):
            raise ValueError(
                "density: base is 0 and every weight falls to 0 at some time, so phi would be "
                "0 everywhere then"
            )

    def state(self, t_s: float) -> DensityState:
        """The mixture at ``t_s`` (seconds) with its means' velocities and weights' rates."""
        mixture = GaussianMixture(
            self.base,
            tuple(
                GaussianBump(b.weight_at(t_s), tuple(b.path.position(t_s)), b.cov)
                for b in self.bumps
            ),
        )
        velocities = np.array([b.path.velocity(t_s) for b in self.bumps]).reshape(-1, 2)
        rates = np.array([b.weight_rate(t_s) for b in self.bumps])
        return DensityState(mixture, velocities, rates, float(t_s))

    def at(self, t_s: float) -> GaussianMixture:
        """The static mixture ``phi(., t_s)``."""
        return self.state(t_s).mixture

    def __call__(self, points, t_s: float) -> np.ndarray:
        """``phi(q, t_s)`` at ``points`` (..., 2), shape (...)."""
        return self.at(t_s)(points)

    def rate(self, points, t_s: float) -> np.ndarray:
        """``d phi / d t (q, t_s)`` at ``points`` (..., 2), shape (...), per second."""
        return self.state(t_s).rate(points)

    @property
    def max_value(self) -> float:
        """An upper bound on phi over all q and t: ``base + sum_k w_k``."""
        return self.base + sum(b.weight for b in self.bumps)

    @property
    def curvature_bound(self) -> float:
        """Bound on the Hessian's spectral norm over all t: ``sum_k w_k / lambda_min(S_k)``."""
        return sum(b.weight / float(np.linalg.eigvalsh(np.array(b.cov))[0]) for b in self.bumps)
