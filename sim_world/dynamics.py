"""Robot dynamics of the simulated world: pure functions of state, controls and time step.

Two models (paper eq. 5 and eq. 23):

- ``"single_integrator"``: ``p_dot = u`` with ``u = (vx, vy)`` in m/s; heading unchanged.
- ``"unicycle"``: ``x_dot = v cos theta, y_dot = v sin theta, theta_dot = omega``, integrated
  exactly for ``(v, omega)`` held constant over the step (an arc, not an Euler step).

Robots are discs of radius ``radius_m`` whose centres are kept inside the region Q by
projection; overlaps are detected (:func:`collisions`), not resolved.

Each robot carries an elliptic sensor on a mount (:func:`step_mounts`):

- ``"world"``: fixed in the world frame (the paper's case); it never turns.
- ``"turret"``: actuated; it turns toward the newest set point at most
  ``max_sensor_rate_rad_s``, and holds while it has none. An orientation is an axis
  (``theta`` and ``theta + pi`` give the same ellipse), so the turret takes the shorter
  way modulo pi: the signed gap to the set point wrapped into (-pi/2, pi/2]
  (:func:`wrap_axis`). It therefore reaches the set point modulo pi; the angle it reports
  is wrapped into (-pi, pi] like every other.
- ``"body"``: fixed on the robot, ``theta_sensor = heading + offset_rad``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from anicov.fields import LITERAL as fields
from anicov.wire import MOUNT_BODY, MOUNT_TURRET, MOUNT_WORLD, MOUNTS

SINGLE_INTEGRATOR = "single_integrator"
UNICYCLE = "unicycle"
MODELS = (SINGLE_INTEGRATOR, UNICYCLE)


@dataclass(frozen=True, eq=False)
class WorldState:
    """Poses of all robots at one instant.

    Parameters
    ----------
    ids : array_like of int, shape (n,)
        Robot ids, unique.
    xy_m : array_like of float, shape (n, 2)
        Positions, metres.
    theta_rad : array_like of float, shape (n,)
        Headings, radians in (-pi, pi], counter-clockwise from the x axis.
    """

    ids: np.ndarray
    xy_m: np.ndarray
    theta_rad: np.ndarray

    def __post_init__(self) -> None:
        ids = np.array(self.ids, dtype=np.int64).reshape(-1)
        xy = np.array(self.xy_m, dtype=float).reshape(-1, 2)
        theta = np.array(self.theta_rad, dtype=float).reshape(-1)
        if not len(ids) == len(xy) == len(theta):
            raise ValueError(
                f"state: ids, xy_m and theta_rad differ in length "
                f"({len(ids)}, {len(xy)}, {len(theta)})"
            )
        if len(np.unique(ids)) != len(ids):
            raise ValueError("state.ids: robot ids must be unique")
        if not (np.all(np.isfinite(xy)) and np.all(np.isfinite(theta))):
            raise ValueError("state: poses must be finite")
        for name, value in (("ids", ids), ("xy_m", xy), ("theta_rad", theta)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)


@dataclass(frozen=True)
class Limits:
    """Actuator limits.

    Parameters
    ----------
    max_speed_m_s : float
        Largest speed, m/s, > 0 (norm of ``(vx, vy)``, or ``|v|`` for the unicycle).
    max_turn_rate_rad_s : float
        Largest ``|omega|``, rad/s, > 0 (unicycle only).
    max_sensor_rate_rad_s : float
        Largest turn rate of a sensor turret, rad/s, > 0 (default 1.0).
    """

    max_speed_m_s: float
    max_turn_rate_rad_s: float
    max_sensor_rate_rad_s: float = 1.0

    def __post_init__(self) -> None:
        for name in ("max_speed_m_s", "max_turn_rate_rad_s", "max_sensor_rate_rad_s"):
            value = fields.number(getattr(self, name), f"limits.{name}", positive=True)
            object.__setattr__(self, name, value)


@dataclass(frozen=True, eq=False)
class SensorMounts:
    """How each robot's sensor is mounted (see the module docstring), in state order.

    Parameters
    ----------
    kinds : array_like of str, shape (n,)
        ``"world"``, ``"turret"`` or ``"body"``.
    offset_rad : array_like of float, shape (n,)
        Sensor orientation relative to the heading, radians (``"body"``; 0 for the others).
    theta_rad : array_like of float, shape (n,)
        Sensor orientations at time 0, radians in (-pi, pi], counter-clockwise from the
        world x axis.
    """

    kinds: np.ndarray
    offset_rad: np.ndarray
    theta_rad: np.ndarray

    def __post_init__(self) -> None:
        kinds = np.array(self.kinds, dtype=str).reshape(-1)
        offset = np.array(self.offset_rad, dtype=float).reshape(-1)
        theta = np.array(self.theta_rad, dtype=float).reshape(-1)
        _check_mounts(kinds, offset, theta)
        for name, value in (("kinds", kinds), ("offset_rad", offset), ("theta_rad", theta)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @property
    def turret(self) -> np.ndarray:
        """Which robots have a turret, bool, shape (n,)."""
        return self.kinds == MOUNT_TURRET


def _check_mounts(kinds: np.ndarray, *angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The turret and body masks of ``kinds``, shape (n,).

    Refuses unknown mount kinds and angle arrays not of shape ``kinds.shape`` or not finite.
    """
    turret, body = kinds == MOUNT_TURRET, kinds == MOUNT_BODY
    if not np.all(turret | body | (kinds == MOUNT_WORLD)):
        raise ValueError(f"mounts.kinds: expected entries of {list(MOUNTS)}, got {kinds.tolist()}")
    for angle in angles:
        if angle.shape != kinds.shape:
            raise ValueError(f"mounts: expected angles of shape {kinds.shape}, got {angle.shape}")
        if not np.all(np.isfinite(angle)):
            raise ValueError("mounts: angles must be finite")
    return turret, body


def _wrap(theta_rad: np.ndarray, half_period: float) -> np.ndarray:
    """Angles wrapped into (-half_period, half_period].

    Those already there unchanged (so wrapping is exact where it has nothing to do).
    """
    theta = np.asarray(theta_rad, dtype=float)
    wrapped = half_period - np.mod(half_period - theta, 2 * half_period)
    # mod rounds to the full period for a tiny negative argument, which lands on -half.
    wrapped = np.where(wrapped <= -half_period, wrapped + 2 * half_period, wrapped)
    return np.where((theta > -half_period) & (theta <= half_period), theta, wrapped)


def wrap_angle(theta_rad: np.ndarray) -> np.ndarray:
    """Angles wrapped into (-pi, pi], same shape; angles already there are unchanged."""
    return _wrap(theta_rad, math.pi)


def wrap_axis(theta_rad: np.ndarray) -> np.ndarray:
    """Axis angles (orientations modulo pi) wrapped into (-pi/2, pi/2], same shape.

    Angles already there are unchanged.
    """
    return _wrap(theta_rad, 0.5 * math.pi)


def step_mounts(
    kinds: np.ndarray,
    sensor_theta_rad: np.ndarray,
    set_point_rad: np.ndarray,
    heading_rad: np.ndarray,
    offset_rad: np.ndarray,
    max_rate_rad_s: float,
    dt_s: float,
) -> np.ndarray:
    """Advance every robot's sensor mount by ``dt_s`` (see the module docstring).

    Parameters
    ----------
    kinds : array_like of str, shape (n,)
        Mount of each robot: ``"world"``, ``"turret"`` or ``"body"``.
    sensor_theta_rad : array_like of float, shape (n,)
        Sensor orientations at time t, radians.
    set_point_rad : array_like of float, shape (n,)
        Turret set points, radians; NaN where there is none (the turret holds). Ignored
        for the other mounts.
    heading_rad : array_like of float, shape (n,)
        Robot headings at time ``t + dt_s``, radians (used by ``"body"`` mounts).
    offset_rad : array_like of float, shape (n,)
        Sensor orientation relative to the heading, radians (used by ``"body"`` mounts).
    max_rate_rad_s : float
        Largest turret turn rate, rad/s, > 0.
    dt_s : float
        Time step, seconds, >= 0.

    Returns
    -------
    ndarray of float, shape (n,)
        Sensor orientations at time ``t + dt_s``, radians in (-pi, pi] (``"world"`` mounts
        keep theirs as given).
    """
    kinds = np.asarray(kinds).reshape(-1)
    theta = np.asarray(sensor_theta_rad, dtype=float)
    set_point = np.asarray(set_point_rad, dtype=float)
    heading = np.asarray(heading_rad, dtype=float)
    offset = np.asarray(offset_rad, dtype=float)
    turret, body = _check_mounts(kinds, theta, heading, offset)
    if set_point.shape != kinds.shape or np.any(np.isinf(set_point)):
        raise ValueError(f"set_point_rad: expected shape {kinds.shape}, finite or NaN")
    if not (math.isfinite(max_rate_rad_s) and max_rate_rad_s > 0):
        raise ValueError(f"max_rate_rad_s: expected a finite number > 0, got {max_rate_rad_s!r}")
    if not (math.isfinite(dt_s) and dt_s >= 0):
        raise ValueError(f"dt_s: expected a finite number >= 0, got {dt_s!r}")
    aiming = turret & ~np.isnan(set_point)
    gap = wrap_axis(np.where(aiming, set_point, theta) - theta)  # 0 where not aiming
    turn = np.clip(gap, -max_rate_rad_s * dt_s, max_rate_rad_s * dt_s)
    theta = np.where(aiming, wrap_angle(theta + turn), theta)
    return np.where(body, wrap_angle(heading + offset), theta)


def clip_controls(controls: np.ndarray, model: str, limits: Limits) -> np.ndarray:
    """Controls (n, 2) within the limits: the speed norm is clipped keeping the direction.

    ``controls`` rows are ``(vx_m_s, vy_m_s)`` for the single integrator and
    ``(v_m_s, omega_rad_s)`` for the unicycle.
    """
    controls = np.asarray(controls, dtype=float).reshape(-1, 2)
    if model == SINGLE_INTEGRATOR:
        speed = np.hypot(controls[:, 0], controls[:, 1])
        scale = np.minimum(1.0, limits.max_speed_m_s / np.maximum(speed, 1e-300))
        return controls * scale[:, None]
    if model == UNICYCLE:
        return np.column_stack(
            [
                np.clip(controls[:, 0], -limits.max_speed_m_s, limits.max_speed_m_s),
                np.clip(controls[:, 1], -limits.max_turn_rate_rad_s, limits.max_turn_rate_rad_s),
            ]
        )
    raise ValueError(f"model: expected one of {list(MODELS)}, got {model!r}")


def step(
    state: WorldState,
    controls: np.ndarray,
    dt_s: float,
    model: str,
    limits: Limits,
    region,
) -> WorldState:
    """Advance every robot by ``dt_s`` under controls held constant over the step.

    Parameters
    ----------
    state : WorldState
        Poses at time t.
    controls : array_like, shape (n, 2)
        One row per robot of ``state``, in its order (see :func:`clip_controls`); zeros
        halt a robot. Clipped to ``limits`` first.
    dt_s : float
        Time step, seconds, >= 0.
    model : {"single_integrator", "unicycle"}
    limits : Limits
    region : ConvexRegion
        Q; positions leaving it are projected back onto it.

    Returns
    -------
    WorldState
        Poses at time ``t + dt_s``.
    """
    if not (math.isfinite(dt_s) and dt_s >= 0):
        raise ValueError(f"dt_s: expected a finite number >= 0, got {dt_s!r}")
    controls = np.asarray(controls, dtype=float)
    if controls.shape != (len(state.ids), 2):
        raise ValueError(f"controls: expected shape ({len(state.ids)}, 2), got {controls.shape}")
    controls = clip_controls(controls, model, limits)
    theta = state.theta_rad
    if model == SINGLE_INTEGRATOR:
        xy = state.xy_m + controls * dt_s
    else:
        v, omega = controls[:, 0], controls[:, 1]
        half_turn = 0.5 * omega * dt_s
        # Exact arc: chord of length v dt sinc(omega dt / 2) along theta + omega dt / 2.
        chord = v * dt_s * np.sinc(half_turn / math.pi)
        heading = theta + half_turn
        xy = state.xy_m + np.column_stack([chord * np.cos(heading), chord * np.sin(heading)])
        theta = wrap_angle(theta + omega * dt_s)
    return WorldState(state.ids, region.project(xy), theta)


def collisions(state: WorldState, radius_m: float) -> np.ndarray:
    """Pairs of robots whose discs of radius ``radius_m`` overlap (centres < 2 radius apart).

    Returns
    -------
    ndarray of int, shape (m, 2)
        Robot ids ``(a, b)`` with ``a < b``, rows sorted.
    """
    if len(state.ids) < 2:
        return np.zeros((0, 2), dtype=np.int64)
    pairs = cKDTree(state.xy_m).query_pairs(2.0 * radius_m, output_type="ndarray")
    if len(pairs):
        gaps = np.linalg.norm(state.xy_m[pairs[:, 0]] - state.xy_m[pairs[:, 1]], axis=1)
        pairs = pairs[gaps < 2.0 * radius_m]
    ids = np.sort(state.ids[pairs.reshape(-1, 2)], axis=1)
    return ids[np.lexsort((ids[:, 1], ids[:, 0]))] if len(ids) else ids.reshape(0, 2)
