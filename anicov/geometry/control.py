"""Control laws as pure functions on arrays (paper eqs. 20, 24, 25), and Lloyd steps.

For a density that moves, :func:`tvd` is the feed-forward tracking law of Lee,
Diaz-Mercado and Egerstedt (IEEE T-RO 2015): ``p_dot = k (C - p) + dC/dt``, with
``dC/dt`` the rate of the agent's own (fixed) cell's centroid
(:meth:`~anicov.geometry.density.DensityState.moments_and_centroid_rates`), so it needs
nothing beyond that cell. Along the cell's motion the error ``e = C - p`` then obeys
``e_dot = -k e + (dC/dp) p_dot``: it decays like ``exp(-k t)`` when the centroid does not
depend on the positions (one agent in Q). :func:`tvd_unicycle` is its unicycle version,
built from the same desired velocity as eqs. 24-25 are from eq. 20.
"""

from __future__ import annotations

import numpy as np

from .density import Density
from .partition import Partition, partition
from .region import ConvexRegion
from .sensor import Sensor


def single_integrator(positions, centroids, gain: float) -> np.ndarray:
    """Eq. 20: ``u_i = -k (p_i - C_i)``; (n, 2) positions and centroids -> (n, 2) velocity."""
    return -gain * (np.asarray(positions, dtype=float) - np.asarray(centroids, dtype=float))


def unicycle(positions, headings, centroids, gain_v: float, gain_omega: float):
    """Eqs. 24-25 for ``theta_dot = omega, x_dot = v cos theta, y_dot = v sin theta``.

    ``omega = 2 k_w arctan(((-sin, cos) . (p - C)) / ((cos, sin) . (p - C)))`` and
    ``v = -k_v (cos, sin) . (p - C)``, with ``p - C`` exactly as printed in the paper.

    Sign convention (checked in the tests): ``v`` is positive when the centroid lies
    ahead of the robot, so it drives toward C. The ratio inside ``arctan`` has ``p - C`` in
    numerator and denominator, so its sign is that of ``(n . e) / (h . e)`` with
    ``e = C - p``: the robot turns its *axis* (not necessarily its nose) toward C, and
    ``arctan`` (not ``atan2``) keeps ``|omega| <= pi k_w``. A robot facing away from C
    reverses toward it instead of turning around. Where the denominator vanishes (C
    straight to one side) ``omega = +-pi k_w``; at ``p = C`` both inputs are 0.

    Parameters
    ----------
    positions : (n, 2) metres; headings : (n,) radians; centroids : (n, 2) metres.
    gain_v : 1/s; gain_omega : 1/s.

    Returns
    -------
    v : (n,) m/s, omega : (n,) rad/s
    """
    d = np.asarray(positions, dtype=float) - np.asarray(centroids, dtype=float)
    along, angle = _heading_terms(headings, d)
    return -gain_v * along, 2 * gain_omega * angle


def _heading_terms(headings, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(cos, sin) . d`` and ``arctan(((-sin, cos) . d) / ((cos, sin) . d))`` per robot.

    ``d`` (n, 2) plays the part of ``p - C`` of eqs. 24-25.
    """
    headings = np.asarray(headings, dtype=float)
    cos, sin = np.cos(headings), np.sin(headings)
    along = cos * d[:, 0] + sin * d[:, 1]
    across = -sin * d[:, 0] + cos * d[:, 1]
    # arctan(across / along) with along == 0 giving +-pi/2; the sign of along flips both.
    sign = np.where(along < 0, -1.0, 1.0)
    return along, np.arctan2(sign * across, np.abs(along))


def tvd(positions, centroids, centroid_rates, gain: float) -> np.ndarray:
    """The tracking law ``u_i = k (C_i - p_i) + dC_i/dt``, (n, 2) each -> (n, 2) m/s.

    Parameters
    ----------
    positions, centroids : (n, 2) metres.
    centroid_rates : (n, 2) m/s
        ``dC_i/dt`` of each agent's cell held fixed (0: eq. 20, Lloyd's descent).
    gain : 1/s
    """
    return single_integrator(positions, centroids, gain) + np.asarray(centroid_rates, dtype=float)


def tvd_unicycle(positions, headings, centroids, centroid_rates, gain_v: float, gain_omega: float):
    """The unicycle version of :func:`tvd`, as eqs. 24-25 are of eq. 20.

    With the desired velocity ``u = k_v (C - p) + dC/dt``, ``v = (cos, sin) . u`` and
    ``omega = 2 k_w arctan(((-sin, cos) . u) / ((cos, sin) . u))``: eqs. 24-25 with
    ``-u`` in the place of ``k_v (p - C)`` (the same equations when ``dC/dt = 0``, and the
    same sign conventions, see :func:`unicycle`).

    Parameters
    ----------
    positions : (n, 2) metres; headings : (n,) radians; centroids : (n, 2) metres;
    centroid_rates : (n, 2) m/s; gain_v : 1/s; gain_omega : 1/s.

    Returns
    -------
    v : (n,) m/s, omega : (n,) rad/s
    """
    desired = tvd(positions, centroids, centroid_rates, gain_v)
    along, angle = _heading_terms(headings, -desired)
    return -along, 2 * gain_omega * angle


def lloyd_step(
    sensor: Sensor, region: ConvexRegion, positions, density: Density
) -> tuple[np.ndarray, Partition]:
    """One discrete Lloyd step: every agent jumps to its centroid. Returns (new, partition)."""
    cells = partition(sensor, region, positions, density)
    return cells.centroids.copy(), cells


def euler_step(
    sensor: Sensor, region: ConvexRegion, positions, density: Density, gain: float, dt_s: float
) -> tuple[np.ndarray, Partition]:
    """One explicit Euler step of eq. 20: ``p + dt u`` (``k dt <= 1`` keeps p in Q)."""
    cells = partition(sensor, region, positions, density)
    velocity = single_integrator(cells.positions, cells.centroids, gain)
    return cells.positions + dt_s * velocity, cells
