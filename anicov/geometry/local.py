"""One agent's own cell from the agents it knows, with a certificate (Remark 2).

A robot never knows everyone. It knows the agents within some distance of itself; from
those it clips its cell in solution space. The cell is exact, identical to the one from
all agents, as soon as every agent that could cut it is known: an agent j cuts the cell
of i only if ``||z_j - z_i|| <= 2 R_i`` where ``R_i`` is the largest solution-space
distance from ``z_i`` to a vertex of its cell (the bisector is ``||z_j - z_i|| / 2``
away). That is the classic limited-range Voronoi test of Cortes et al., here in the
sensor metric: ``||z_j - z_i|| = ||p_j - p_i||_L``.

A robot computes its cell every control tick, so the one-cell path (clipping, uniform
moments, neighbours) runs on plain floats, where numpy's per-call overhead would cost
more than the arithmetic on a handful of vertices.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .density import Density, UniformDensity
from .moments import PolygonSoup, Vertices, cell_centroids, polygon_moments
from .partition import clip_cell
from .region import ConvexRegion
from .sensor import Sensor


@dataclass(frozen=True, eq=False)
class LocalCell:
    """Agent i's cell computed from a subset of agents.

    Attributes
    ----------
    cell : ndarray, shape (k, 2)
        Counter-clockwise physical cell polygon (k = 0 if it is empty).
    mass, polar, cost : float
        As in :class:`~anicov.geometry.partition.Partition`, for this agent.
    centroid : ndarray, shape (2,)
    second : ndarray, shape (2, 2)
        ``int (q - p_i)(q - p_i)^T phi`` over the cell: its second moment about ``own``.
    neighbours : ndarray of int, shape (r,)
        Indices into ``known``, ascending, of the agents that share an edge with the
        cell: at least two of its vertices lie on their bisector
        ``||q - p_i||_L = ||q - p_j||_L`` (to ``1e-7 R_i^2``).
    required_range : float
        Sensor-metric radius ``2 R_i``: every agent j with ``||p_j - p_i||_L`` up to this
        must be among the known agents for the cell to be exact.
    required_radius_m : float
        The same as a plain Euclidean radius: ``required_range / min_stretch(F)``, the
        disk an agent must watch when it scopes its subscriptions by physical distance.
    certified : bool
        Whether the caller's ``known_radius_m`` covers ``required_radius_m``.
    """

    cell: np.ndarray
    mass: float
    centroid: np.ndarray
    second: np.ndarray
    neighbours: np.ndarray
    polar: float
    cost: float
    required_range: float
    required_radius_m: float
    certified: bool


_ON_BISECTOR_REL = 1e-7  # a vertex this close (relative to R_i^2) to a bisector is on it
_TINY = float(np.finfo(float).tiny)


def local_cell(
    sensor: Sensor,
    region: ConvexRegion,
    own,
    known,
    density: Density,
    known_radius_m: float = np.inf,
) -> LocalCell:
    """Agent's own cell from ``known`` other positions (m, 2).

    The cell is clipped in solution space (:func:`~anicov.geometry.partition.clip_cell`);
    its moments are taken about ``own``: in plain floats for a uniform density, by the
    density's closed form otherwise.

    Parameters
    ----------
    own : array_like, shape (2,)
        The agent's position p_i, metres.
    known : array_like, shape (m, 2)
        Positions of the other agents it knows (any subset; m may be 0), metres.
    known_radius_m : float
        The caller's promise: every agent within this Euclidean distance of ``own`` is in
        ``known``. ``inf`` means ``known`` is everyone.
    """
    own = np.asarray(own, dtype=float)
    # Solution space relative to z_i = F p_i: z - z_i = F (q - p_i).
    known_z = sensor.to_solution(np.asarray(known, dtype=float).reshape(-1, 2) - own)
    cell_z = clip_cell(sensor.to_solution(region.vertices - own).tolist(), known_z)
    if not cell_z:
        return LocalCell(
            np.zeros((0, 2)),
            0.0,
            np.full(2, np.nan),
            np.zeros((2, 2)),
            np.zeros(0, dtype=np.intp),
            0.0,
            0.0,
            0.0,
            0.0,
            True,
        )
    reach_sq = max([x * x + y * y for x, y in cell_z])
    about_own = sensor.to_physical(np.array(cell_z))  # q - p_i, (k, 2)
    cell = own + about_own
    mass, (dx, dy), (s_xx, s_xy, s_yy) = _moments_about_own(density, own, cell, about_own)
    (l_xx, l_xy), (l_yx, l_yy) = sensor.L.tolist()
    cost = l_xx * s_xx + (l_xy + l_yx) * s_xy + l_yy * s_yy
    own_x, own_y = own.tolist()
    reach = math.sqrt(reach_sq)
    required_radius_m = 2 * reach / sensor.min_stretch
    return LocalCell(
        cell=cell,
        mass=mass,
        centroid=np.array([own_x + dx, own_y + dy]),
        second=np.array([[s_xx, s_xy], [s_xy, s_yy]]),
        neighbours=_bisector_neighbours(cell_z, reach_sq, known_z),
        polar=cost - mass * ((dx * l_xx + dy * l_yx) * dx + (dx * l_xy + dy * l_yy) * dy),
        cost=cost,
        required_range=2 * reach,
        required_radius_m=required_radius_m,
        certified=bool(known_radius_m >= required_radius_m),
    )


def _moments_about_own(density: Density, own: np.ndarray, cell: np.ndarray, about_own: np.ndarray):
    """Moments of ``density`` over the polygon ``cell`` (k, 2) about the point ``own`` (2,).

    ``about_own`` is ``cell - own``. Returns ``mass``, the centroid's offset
    ``(dx, dy) = C - own`` and the second moments ``(s_xx, s_xy, s_yy)`` of ``q - own``,
    plain floats.
    """
    if isinstance(density, UniformDensity):
        mass, first_x, first_y, s_xx, s_xy, s_yy = (
            density.value * m for m in polygon_moments(about_own.tolist())
        )
        offset = (first_x / mass, first_y / mass) if mass != 0 else (math.nan, math.nan)
        return mass, offset, (s_xx, s_xy, s_yy)
    soup = PolygonSoup(cell, np.array([len(cell)]))
    origin = own[None, :]
    moments = density.moments(soup, origins=origin)
    dx, dy = cell_centroids(moments, soup, density.max_value, origin)[0].tolist()
    (s_xx, s_xy), (_, s_yy) = moments.second[0].tolist()
    return float(moments.mass[0]), (dx, dy), (s_xx, s_xy, s_yy)


def _bisector_neighbours(cell_z: Vertices, reach_sq: float, known_z: np.ndarray) -> np.ndarray:
    """Indices of the rows of ``known_z`` (m, 2) with two vertices of ``cell_z`` on their bisector.

    In solution space relative to ``z_i``; ``reach_sq = R_i^2``.

    For a vertex u and ``n = z_j - z_i``, ``|u - n|^2 - |u|^2 = |n|^2 - 2 u . n`` must be
    within the tolerance of 0. That is at least ``|n| (|n| - 2 R_i)``, above the
    tolerance once ``|n| > 2 R_i (1 + 2.5e-8)``: only the agents within ``2 R_i`` (with a
    wider margin) are candidates.
    """
    gap_sq = np.einsum("ij,ij->i", known_z, known_z)
    near = np.flatnonzero(gap_sq <= 4 * (1 + 1e-6) * reach_sq)
    tol = _ON_BISECTOR_REL * max(reach_sq, _TINY)
    normals = iter(known_z.take(near, axis=0).ravel().tolist())  # nx0, ny0, nx1, ny1, ...
    candidates = zip(near.tolist(), gap_sq.take(near).tolist(), normals, normals, strict=True)
    return np.array(
        [
            j
            for j, n_sq, nx, ny in candidates
            if sum(abs(n_sq - 2 * (ux * nx + uy * ny)) <= tol for ux, uy in cell_z) >= 2
        ],
        dtype=np.intp,
    )
