"""One agent's own cell from the agents it knows, with a certificate (Remark 2).

A robot never knows everyone. It knows the agents within some distance of itself; from
those it clips its cell in solution space. The cell is exact, identical to the one from
all agents, as soon as every agent that could cut it is known: an agent j cuts the cell
of i only if ``||z_j - z_i|| <= 2 R_i`` where ``R_i`` is the largest solution-space
distance from ``z_i`` to a vertex of its cell (the bisector is ``||z_j - z_i|| / 2``
away). That is the classic limited-range Voronoi test of Cortes et al., here in the
sensor metric: ``||z_j - z_i|| = ||p_j - p_i||_L``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .density import Density
from .moments import PolygonSoup, cell_centroids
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
    polar: float
    cost: float
    required_range: float
    required_radius_m: float
    certified: bool


def local_cell(sensor: Sensor, region: ConvexRegion, own, known, density: Density,
               known_radius_m: float = np.inf) -> LocalCell:
    """Agent's own cell from ``known`` other positions (m, 2).

    Parameters
    ----------
    own : array_like, shape (2,)
        The agent's position p_i, metres.
    known : array_like, shape (m, 2)
        Positions of the other agents it knows (any subset; m may be 0).
    known_radius_m : float
        The caller's promise: every agent within this Euclidean distance of ``own`` is in
        ``known``. ``inf`` means ``known`` is everyone.
    """
    own = np.asarray(own, dtype=float)
    known = np.asarray(known, dtype=float).reshape(-1, 2)
    z_own = sensor.to_solution(own)
    cell_z = clip_cell(region.transformed(sensor.F), z_own, sensor.to_solution(known))
    if len(cell_z) == 0:
        return LocalCell(cell_z, 0.0, np.full(2, np.nan), 0.0, 0.0, 0.0, 0.0, True)
    reach = float(np.max(np.linalg.norm(cell_z - z_own, axis=1)))
    cell = sensor.to_physical(cell_z)
    soup = PolygonSoup(cell, np.array([len(cell)]))
    origin = own[None, :]
    about_own = density.moments(soup, origins=origin)
    offset = cell_centroids(about_own, soup, density.max_value, origin)[0]
    cost = float(about_own.metric_trace(sensor.L)[0])
    mass = float(about_own.mass[0])
    required_radius_m = 2 * reach / sensor.min_stretch
    return LocalCell(
        cell=cell,
        mass=mass,
        centroid=own + offset,
        polar=cost - mass * float(offset @ sensor.L @ offset),
        cost=cost,
        required_range=2 * reach,
        required_radius_m=required_radius_m,
        certified=bool(known_radius_m >= required_radius_m),
    )
