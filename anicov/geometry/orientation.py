"""Sensor orientation as a control variable (beyond the paper's Remark 4).

With ``L(theta) = d_a e_a e_a^T + d_b e_b e_b^T``, ``d_a = (c/a)^2``, ``d_b = (c/b)^2``,
``e_a = (cos theta, sin theta)`` (the sensor's ``a`` axis) and
``e_b = (-sin theta, cos theta)``: ``de_a/dtheta = e_b``, ``de_b/dtheta = -e_a``, so

    ``dL/dtheta = (d_a - d_b) (e_a e_b^T + e_b e_a^T)``.

Gradient. ``H = int_Q min_j ||q - p_j||^2_{L_j} phi dq``. The integrand is continuous
across cell boundaries, so moving a boundary changes H only at second order (the same
envelope argument as for positions): with the partition optimal,

    ``dH/dtheta_i = int_{V_i} (q - p_i)^T dL_i/dtheta (q - p_i) phi = trace(dL_i/dtheta M_i)
    = 2 (d_a - d_b) e_a^T M_i e_b``,

``M_i = int_{V_i} (q - p_i)(q - p_i)^T phi``. The other agents' cells contribute nothing.

Best orientation for a fixed cell. ``trace(L M) = d_a e_a^T M e_a + d_b e_b^T M e_b`` is
least, for ``a >= b`` (``d_a <= d_b``), when ``e_a`` is the principal eigenvector of ``M``:
``theta* = atan2(2 M_xy, M_xx - M_yy) / 2``.

The discrete law alternates ``p_i <- C_i`` and ``theta_i <- theta_i*`` (of ``M_i`` about
the new ``p_i``), then re-partitions. H never increases: with the partition V held fixed,
the centroid minimises ``int_{V_i} ||q - p||^2_{L_i} phi`` over p (``L_i`` is positive
definite, the integral convex in p), ``theta*`` minimises it over theta, and the optimal
partition of the new ``(p, theta)`` costs at most V does. (A property test checks it.)

An ellipse's orientation is an axis: ``theta`` and ``theta + pi`` give the same metric,
so angles are compared modulo pi, and orientation consensus averages the doubled angle:
agent i keeps ``s_i`` (2,), starts at ``(cos 2 theta_i, sin 2 theta_i)``, replaces it by
the mean of its own and its neighbours' states, and points at ``atan2(s_y, s_x) / 2``.
On a connected neighbour graph the states agree (linear consensus).
"""

from __future__ import annotations

import math

import numpy as np

from .sensor import Sensor

_CANCELLED = 1e-12  # a consensus state this short has no direction (see consensus_orientation)


def metric_derivative(sensor: Sensor) -> np.ndarray:
    """``dL/dtheta`` at the sensor's orientation, shape (2, 2), 1/(m^2 rad)."""
    d_a, d_b = (sensor.c / sensor.a) ** 2, (sensor.c / sensor.b) ** 2
    cos, sin = math.cos(sensor.theta), math.sin(sensor.theta)
    e_a, e_b = np.array([cos, sin]), np.array([-sin, cos])
    return (d_a - d_b) * (np.outer(e_a, e_b) + np.outer(e_b, e_a))


def orientation_gradient(sensor: Sensor, second: np.ndarray) -> float:
    """``dH/dtheta_i = trace(dL_i/dtheta M_i)``, cost per radian.

    Parameters
    ----------
    second : array_like, shape (2, 2)
        ``M_i``: the cell's second moment about the agent's position.
    """
    return float(np.sum(metric_derivative(sensor) * np.asarray(second, dtype=float)))


def optimal_orientation(sensor: Sensor, second: np.ndarray) -> float:
    """``theta*`` minimising ``trace(L(theta) M)``, radians.

    The representative modulo pi nearest the sensor's own orientation (the sensor keeps it
    if ``a == b`` or M is isotropic).

    Parameters
    ----------
    second : array_like, shape (2, 2)
        ``M``: second moment of the cell about the point the sensor will sit at.
    """
    (m_xx, m_xy), (_, m_yy) = np.asarray(second, dtype=float).tolist()
    if sensor.a == sensor.b or (m_xy == 0 and m_xx == m_yy):
        return sensor.theta
    principal = 0.5 * math.atan2(2 * m_xy, m_xx - m_yy)
    if sensor.a < sensor.b:  # the long axis is b: a goes across the principal direction
        principal += math.pi / 2
    return sensor.theta + axis_difference(principal, sensor.theta)


def axis_difference(target_rad: float, current_rad: float) -> float:
    """``target - current`` wrapped into ``[-pi/2, pi/2)``: the shortest turn between axes."""
    turn = (target_rad - current_rad + math.pi / 2) % math.pi - math.pi / 2
    # ``x % pi`` of a tiny negative x rounds to pi itself (``-1e-17 % pi == pi``): that is
    # the turn -pi/2, not +pi/2.
    return turn - math.pi if turn >= math.pi / 2 else turn


def turn_toward(current_rad: float, target_rad: float, max_step_rad: float) -> float:
    """One rate-limited step from ``current`` toward the axis ``target``, radians.

    ``max_step_rad`` >= 0 is the largest turn allowed.
    """
    if not max_step_rad >= 0:
        raise ValueError(f"max_step_rad: expected a number >= 0, got {max_step_rad!r}")
    step = axis_difference(target_rad, current_rad)
    return current_rad + min(max(step, -max_step_rad), max_step_rad)


def consensus_state(theta_rad: float) -> np.ndarray:
    """The doubled-angle state ``(cos 2 theta, sin 2 theta)`` of an orientation, (2,)."""
    return np.array([math.cos(2 * theta_rad), math.sin(2 * theta_rad)])


def consensus_update(own: np.ndarray, neighbours: np.ndarray) -> np.ndarray:
    """The mean of ``own`` (2,) and the neighbours' states (m, 2): the new own state."""
    states = np.vstack(
        [np.asarray(own, dtype=float), np.asarray(neighbours, dtype=float).reshape(-1, 2)]
    )
    return states.mean(axis=0)


def consensus_orientation(state: np.ndarray, fallback_rad: float) -> float:
    """The orientation a consensus state points at, radians (``fallback`` if it is 0).

    A state is a mean of unit vectors, so one of norm below ``1e-12`` is 0 but for
    rounding (two perpendicular axes give ``(0, 6e-17)``): it points nowhere.
    """
    x, y = np.asarray(state, dtype=float).tolist()
    if math.hypot(x, y) <= _CANCELLED:
        return fallback_rad
    return 0.5 * math.atan2(y, x)
