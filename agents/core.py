"""The onboard decision of one agent: cell, centroid, command. Pure: time is an argument.

Per control tick the node hands :meth:`AgentCore.decide` a :class:`~agents.poses.PoseView`
and the current time; it returns a :class:`Decision` holding the command, everything the
status reports and the tiles the agent must listen to next.

- Own pose older than ``pose_timeout_s`` (or never seen): zero command, ``stale``, listen
  to every tile (the agent may not know where it is any more).
- Equal orientations (the distributed mode of Remark 2): :func:`local_cell` from the
  neighbours in fresh tiles. The known radius is the distance from the agent to the
  nearest tile that is not fresh. The listening radius adapts like Cortes' limited range:
  when the cell needs a radius ``r`` (``required_radius_m``) with ``r (1 + margin)`` above
  the listening radius, it widens to ``r (1 + margin)``; it shrinks to that value once it
  exceeds it by ``radius_shrink_factor``. It listens to the tiles within that radius and
  keeps a tile until it is half a tile beyond it. An uncertified cell (``r`` above the
  known radius) is not trusted: the agent holds still until the tiles it needs arrive.
  With ``listen_all_tiles`` it listens to every tile regardless (the unscoped baseline).
- Unequal orientations (general mode, Remarks 1-2): :func:`grid_partition` of every alive
  robot, trusted only when every tile is fresh.
- Converged (Sec. 6.2): within ``converge_threshold_m`` of the centroid the agent commands
  zero; it restarts once the centroid is more than ``converge_release_factor`` times the
  threshold away.
- The law (eq. 20 or eqs. 24-25) is clipped to the speed and turn-rate limits.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from agents.config import AgentConfig
from agents.poses import PoseView, Tile
from anicov.geometry import grid_partition, local_cell, single_integrator, unicycle
from anicov.wire import LAW_SINGLE_INTEGRATOR, TileGrid, tiles_within

_ON_BISECTOR_REL = 1e-7


@dataclass(frozen=True, eq=False)
class CellEstimate:
    """The agent's cell from one pose view.

    Attributes
    ----------
    cell_m : ndarray, shape (k, 2)
        Cell polygon, metres (k = 0 in the general mode or when empty).
    centroid_m : ndarray, shape (2,)
        Centroid, metres (NaN if the cell is empty).
    mass : float
        Integral of the density over the cell.
    cost : float
        The agent's term of H: integral of ``||q - p||_L^2 phi`` over the cell.
    neighbours : ndarray of int, shape (m,)
        Ids of the robots whose cells touch this one.
    certified : bool
        Whether the cell is exact (every robot that could cut it was known).
    required_radius_m : float
        Euclidean radius within which every robot must be known (``inf`` in general mode).
    known_radius_m : float
        Radius around the agent fully covered by fresh tiles, metres.
    """

    cell_m: np.ndarray
    centroid_m: np.ndarray
    mass: float
    cost: float
    neighbours: np.ndarray
    certified: bool
    required_radius_m: float
    known_radius_m: float


@dataclass(frozen=True, eq=False)
class Decision:
    """The outcome of one control tick.

    Attributes
    ----------
    controls : tuple of float
        ``(vx_m_s, vy_m_s)`` for the single integrator, ``(v_m_s, omega_rad_s)`` for the
        unicycle; ``(0, 0)`` when stale, uncertified or converged.
    stale, certified, converged : bool
    position_m : ndarray, shape (2,), or None
        The own position used, metres (None before the agent has seen itself).
    heading_rad : float
        The own heading used, radians (0 before the agent has seen itself).
    pose_stamp_s : float
        ``stamp_s`` of the own pose used, simulation seconds (0 before it was seen).
    pose_age_s : float
        Time since that pose was received, simulated seconds.
    cell : CellEstimate or None
        The cell used (None before the first own pose).
    tiles : frozenset of (tx, ty), or None
        The tiles to listen to next; None means every tile.
    radius_m : float
        The listening radius, metres.
    """

    controls: tuple[float, float]
    stale: bool
    certified: bool
    converged: bool
    position_m: np.ndarray | None
    heading_rad: float
    pose_stamp_s: float
    pose_age_s: float
    cell: CellEstimate | None
    tiles: frozenset[Tile] | None
    radius_m: float


class AgentCore:
    """The decision state of one agent: listening radius, converged flag, cached cell.

    Parameters
    ----------
    config : AgentConfig
    grid : TileGrid
        The tracker's tiles.
    logger : logging.Logger
    """

    def __init__(self, config: AgentConfig, grid: TileGrid, logger: logging.Logger) -> None:
        self._config = config
        self._grid = grid
        self._logger = logger
        self._radius_m = config.initial_radius_m
        self._converged = False
        self._cache: tuple[int, CellEstimate] | None = None
        self._tiles: frozenset[Tile] = frozenset()
        tiles = grid.all_tiles()
        self._tile_index = {tile: i for i, tile in enumerate(tiles)}
        self._tile_bounds = np.array([grid.tile_bounds(*tile) for tile in tiles])
        # A listening radius this large covers every tile from anywhere in the grid.
        self._reach_all_m = grid.tile_size_m * math.hypot(grid.nx, grid.ny)

    def decide(self, view: PoseView, now_s: float) -> Decision:
        """The command, status and listening tiles for ``view`` at ``now_s``.

        Parameters
        ----------
        view : PoseView
            What the agent knows now.
        now_s : float
            The agent's monotonic clock, seconds (same clock as ``OwnPose.received_s``).
        """
        own = view.own
        if own is None:
            return Decision(
                (0.0, 0.0), True, False, False, None, 0.0, 0.0, math.inf, None, None, self._radius_m
            )
        cell = self._cell(view)
        age_s = (now_s - own.received_s) * self._config.time_scale
        stale = age_s > self._config.pose_timeout_s
        trusted = cell.certified and bool(np.all(np.isfinite(cell.centroid_m)))
        controls = (0.0, 0.0)
        if trusted and not stale:
            self._update_converged(own.xy_m, cell.centroid_m)
            if not self._converged:
                controls = self._law(own.xy_m, own.theta_rad, cell.centroid_m)
        tiles = None
        if not (stale or self._config.general or self._config.listen_all_tiles):
            tiles = self._scope(own.xy_m)
        return Decision(
            controls,
            stale,
            cell.certified,
            self._converged,
            own.xy_m,
            own.theta_rad,
            own.stamp_s,
            age_s,
            cell,
            tiles,
            self._radius_m,
        )

    def _scope(self, position_m: np.ndarray) -> frozenset[Tile]:
        """Tiles within the listening radius, keeping those still within half a tile more.

        The band keeps a subscription from flapping while a noisy position or radius
        wobbles across a tile's edge.
        """
        wanted = tiles_within(position_m, self._radius_m, self._grid)
        kept = tiles_within(position_m, self._radius_m + 0.5 * self._grid.tile_size_m, self._grid)
        self._tiles = frozenset(wanted) | (self._tiles & frozenset(kept))
        return self._tiles

    def _cell(self, view: PoseView) -> CellEstimate:
        if self._cache is not None and self._cache[0] == view.version:
            return self._cache[1]
        known_radius_m = self._known_radius(view)
        if self._config.general:
            cell = self._general_cell(view, known_radius_m)
        else:
            cell = self._local_cell(view, known_radius_m)
            self._adapt_radius(cell.required_radius_m)
        self._cache = (view.version, cell)
        return cell

    def _known_radius(self, view: PoseView) -> float:
        missing = np.ones(len(self._tile_index), dtype=bool)
        for tile in view.fresh_tiles:
            missing[self._tile_index[tile]] = False
        if not np.any(missing):
            return math.inf
        x, y = view.own.xy_m
        bounds = self._tile_bounds[missing]
        gap_x = np.maximum.reduce([bounds[:, 0] - x, np.zeros(len(bounds)), x - bounds[:, 2]])
        gap_y = np.maximum.reduce([bounds[:, 1] - y, np.zeros(len(bounds)), y - bounds[:, 3]])
        return float(np.min(np.hypot(gap_x, gap_y)))

    def _local_cell(self, view: PoseView, known_radius_m: float) -> CellEstimate:
        sensor = self._config.sensor
        own = view.own.xy_m
        local = local_cell(
            sensor, self._config.region, own, view.xy_m, self._config.density, known_radius_m
        )
        return CellEstimate(
            local.cell,
            local.centroid,
            local.mass,
            local.cost,
            _voronoi_neighbours(sensor.L, own, view.ids, view.xy_m, local.cell),
            local.certified,
            local.required_radius_m,
            known_radius_m,
        )

    def _general_cell(self, view: PoseView, known_radius_m: float) -> CellEstimate:
        config = self._config
        robots = [config.robot, *view.ids.tolist()]
        positions = np.vstack([view.own.xy_m[None, :], view.xy_m])
        grid = grid_partition(
            [config.sensor_of(r) for r in robots],
            config.region,
            positions,
            config.density,
            config.grid_resolution_m,
        )
        return CellEstimate(
            np.zeros((0, 2)),
            grid.centroids[0],
            float(grid.mass[0]),
            float(grid.cost[0]),
            np.array([robots[i] for i in _grid_neighbours(grid.labels)], dtype=np.int64),
            math.isinf(known_radius_m),
            math.inf,
            known_radius_m,
        )

    def _adapt_radius(self, required_radius_m: float) -> None:
        config = self._config
        target_m = min(required_radius_m * (1 + config.radius_margin), self._reach_all_m)
        if target_m > self._radius_m or target_m * config.radius_shrink_factor < self._radius_m:
            self._logger.debug("listening radius %.3f m -> %.3f m", self._radius_m, target_m)
            self._radius_m = target_m

    def _update_converged(self, position_m: np.ndarray, centroid_m: np.ndarray) -> None:
        threshold_m = self._config.converge_threshold_m
        distance_m = float(np.hypot(*(centroid_m - position_m)))
        if self._converged:
            self._converged = distance_m <= self._config.converge_release_factor * threshold_m
        else:
            self._converged = distance_m <= threshold_m

    def _law(
        self, position_m: np.ndarray, heading_rad: float, centroid_m: np.ndarray
    ) -> tuple[float, float]:
        config = self._config
        law = config.law
        if law.kind == LAW_SINGLE_INTEGRATOR:
            velocity = single_integrator(position_m[None, :], centroid_m[None, :], law.k)[0]
            speed = float(np.hypot(*velocity))
            if speed > config.max_speed_m_s:
                velocity = velocity * (config.max_speed_m_s / speed)
            return float(velocity[0]), float(velocity[1])
        v, omega = unicycle(
            position_m[None, :], np.array([heading_rad]), centroid_m[None, :], law.k_v, law.k_omega
        )
        return (
            float(np.clip(v[0], -config.max_speed_m_s, config.max_speed_m_s)),
            float(np.clip(omega[0], -config.max_turn_rate_rad_s, config.max_turn_rate_rad_s)),
        )


def _voronoi_neighbours(
    metric: np.ndarray, own_m: np.ndarray, ids: np.ndarray, others_m: np.ndarray, cell_m: np.ndarray
) -> np.ndarray:
    """Ids of the robots that share an edge of ``cell_m`` (k, 2) with the agent.

    A robot j is a neighbour when at least two cell vertices lie on the bisector
    ``||q - p_i||_L = ||q - p_j||_L`` (``metric`` is L, shape (2, 2)).
    """
    if len(cell_m) == 0 or len(ids) == 0:
        return np.zeros(0, dtype=np.int64)
    d_own = np.einsum("ki,ij,kj->k", cell_m - own_m, metric, cell_m - own_m)
    rel = cell_m[:, None, :] - others_m[None, :, :]
    d_other = np.einsum("kmi,ij,kmj->km", rel, metric, rel)
    tol = _ON_BISECTOR_REL * max(float(np.max(d_own)), np.finfo(float).tiny)
    on_bisector = np.abs(d_other - d_own[:, None]) <= tol
    return ids[np.sum(on_bisector, axis=0) >= 2]


def _grid_neighbours(labels: np.ndarray) -> list[int]:
    """Indices of the agents whose pixels touch agent 0's (4-neighbourhood), sorted."""
    pairs = [(labels[:, :-1], labels[:, 1:]), (labels[:-1, :], labels[1:, :])]
    touching: set[int] = set()
    for first, second in pairs:
        for mine, other in ((first, second), (second, first)):
            touching.update(np.unique(other[(mine == 0) & (other > 0)]).tolist())
    return sorted(touching)
