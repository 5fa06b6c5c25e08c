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
- General cells (unequal or changing metrics): :func:`general_cell` from the neighbours in
  fresh tiles with the sensors they published (:class:`~agents.sensors.SensorBook`),
  certified against the scenario's metric floor, and the same adaptive listening radius.
  A known robot whose sensor is unknown and lies within the required radius leaves the
  cell uncertified.
- Orientation (general cells, turret mount): on a trusted tick the agent turns its sensor
  toward ``theta*`` (discrete law), down ``dH/dtheta`` (gradient law) or toward the
  doubled-angle consensus of its neighbours, at most ``max_rate_rad_s`` times the time
  since the last tick (capped at one and a half control periods). On a body mount it is
  the heading plus the offset. ``converged`` also needs the orientation to have settled:
  within :data:`ORIENTATION_SETTLED_RAD` of ``theta*`` when optimising (either law), of
  the consensus orientation otherwise. When optimising, a settled orientation is held:
  no turn is made. Otherwise every turn changes the
  neighbours' cells, hence their optimal orientations, and the swarm keeps publishing
  ever smaller turns (each a sensor state to every neighbour and a new cell for each of
  them) long after H has stopped changing; the optimum is flat there (a residual of
  1e-3 rad changes H by a second-order amount). Consensus makes no such stop: the
  orientations must agree exactly for the equal-orientation cells to apply.
- The cell is recomputed only when its inputs change in value: the own position and
  sensor, the ids, positions and sensors of the known robots and the fresh tiles (which
  fix the known radius).
  A view that differs only in frame numbers (a converged swarm under a noise-free
  tracker) reuses the last cell, and the listening tiles are reused while the position
  and the radius stay put.
- Bodies (``AgentConfig.buffer_m`` > 0, the default for a robot with a radius): the
  agent drives toward its centroid pulled into its buffered cell
  (:mod:`anicov.geometry.buffered`; :func:`~anicov.geometry.buffered.buffered_target`
  with ``s = min(1, k buffer_horizon_s)``), cut from its exact cell (a square of the
  general cell's reach around it for general cells) by Q shrunk by the buffer, the
  buffered bisectors with the alive robots it knows and the dead robots' bodies
  (``PoseView.obstacles_xy_m``). The cell is certified only if the known radius also
  covers the buffered cell's required radius. An empty buffered cell holds the robot
  (zero command, not converged).
- Converged (Sec. 6.2): within ``converge_threshold_m`` of the target (the centroid, or
  the buffered target) the agent commands zero; it restarts once the target is more than
  ``converge_release_factor`` times the threshold away.
- Moving density (``density_source = "wire"``, :mod:`agents.density_book`): the density
  of the tick is the newest state extrapolated to the world's time ``t`` = own pose's
  stamp + its age (simulated); before the first state the agent holds still, weighing
  its cell with the config's density (its value at ``t = 0``). The cell is recomputed
  every tick while the density moves (a new density is a new input), and the converged
  stop does not zero the command then (the centroid moves on): ``converged`` is still
  reported.
- The law (eq. 20, eqs. 24-25, or tvd: ``p_dot = k (C - p) + dC/dt`` with ``dC/dt`` the
  own exact cell's centroid rate, and its unicycle version) is clipped to the speed and
  turn-rate limits. On a static density tvd computes no rate (it is 0).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field, replace

import numpy as np

from agents.config import AgentConfig
from agents.density_book import DensityReading
from agents.poses import PoseView, Tile
from agents.sensors import SensorBook
from anicov.geometry import (
    PolygonSoup,
    Sensor,
    general_cell,
    local_cell,
    single_integrator,
    tvd,
    tvd_unicycle,
    unicycle,
)
from anicov.geometry.buffered import buffered_cell, buffered_target
from anicov.geometry.orientation import (
    axis_difference,
    consensus_orientation,
    consensus_state,
    consensus_update,
    optimal_orientation,
    orientation_gradient,
    turn_toward,
)
from anicov.wire import LAW_SINGLE_INTEGRATOR, TileGrid, tiles_within

#: An orientation whose next turn is at most this has settled, radians.
ORIENTATION_SETTLED_RAD = 1e-3
_NO_ROBOTS = np.zeros(0, dtype=np.int64)
_NO_ROBOTS.setflags(write=False)
_NO_RATE = np.zeros(2)
_NO_RATE.setflags(write=False)
#: The square of half side 1 around the origin, counter-clockwise (general cells' bound).
_SQUARE = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])


@dataclass(frozen=True, eq=False)
class CellEstimate:
    """The agent's cell from one pose view.

    Attributes
    ----------
    cell_m : ndarray, shape (k, 2)
        Cell polygon, metres (k = 0 for general cells, which may be curved, or when empty).
    centroid_m : ndarray, shape (2,)
        Centroid, metres (NaN if the cell is empty).
    mass : float
        Integral of the density over the cell.
    cost : float
        The agent's term of H: integral of ``||q - p||_L^2 phi`` over the cell.
    second : ndarray, shape (2, 2)
        Second moment of the cell about the own position, ``int (q - p)(q - p)^T phi``.
    cost_error : float
        Stated bound on the error of ``cost`` (0 for exact cells).
    neighbours : ndarray of int, shape (m,)
        Ids of the robots whose cells touch this one.
    certified : bool
        Whether the cell is exact (every robot that could cut it was known).
    required_radius_m : float
        Euclidean radius within which every robot must be known.
    known_radius_m : float
        Radius around the agent fully covered by fresh tiles, metres.
    missing_sensors : ndarray of int, shape (u,)
        Known robots within the required radius whose sensor is unknown (general cells):
        they void the certificate until their sensor arrives.
    buffered_m : ndarray, shape (k, 2), or None
        The buffered cell, metres (k = 0 when empty); None for the unbuffered law.
    target_m : ndarray, shape (2,), or None
        Where the agent drives: the buffered target (NaN when the buffered cell is
        empty); None for the unbuffered law (the centroid).
    """

    cell_m: np.ndarray
    centroid_m: np.ndarray
    mass: float
    cost: float
    second: np.ndarray
    cost_error: float
    neighbours: np.ndarray
    certified: bool
    required_radius_m: float
    known_radius_m: float
    missing_sensors: np.ndarray
    buffered_m: np.ndarray | None = None
    target_m: np.ndarray | None = None

    @property
    def goal_m(self) -> np.ndarray:
        """The point the agent drives to, metres: the target, else the centroid."""
        return self.centroid_m if self.target_m is None else self.target_m


@dataclass(frozen=True, eq=False)
class Decision:
    """The outcome of one control tick.

    Attributes
    ----------
    controls : tuple of float
        ``(vx_m_s, vy_m_s)`` for the single integrator, ``(v_m_s, omega_rad_s)`` for the
        unicycle; ``(0, 0)`` when stale, uncertified, converged or without room (an
        empty buffered cell).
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
    sensor : Sensor
        The own sensor after this tick: its ``theta`` is the mount's set point.
    consensus : ndarray, shape (2,), or None
        The own orientation-consensus state (None unless orientation is "consensus").
    density_stale : bool or None
        Whether the density in use is stale (no frame yet, or none for its timeout);
        None with a static density.
    density_stamp_s : float or None
        Reference time of the density state in use, simulated s (None: static, or none).
    centroid_rate_m_s : ndarray, shape (2,)
        ``dC/dt`` of the own cell used by the law (0 unless tvd on a moving density).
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
    sensor: Sensor
    consensus: np.ndarray | None
    density_stale: bool | None = None
    density_stamp_s: float | None = None
    centroid_rate_m_s: np.ndarray = field(default_factory=lambda: _NO_RATE)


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
        self._sensor = config.sensor
        self._consensus = (
            consensus_state(config.sensor.theta) if config.orientation.mode == "consensus" else None
        )
        self._last_tick_s: float | None = None
        # The last cell and the inputs it came from (see _cell_inputs).
        self._cache: tuple[tuple, CellEstimate] | None = None
        self._tiles: frozenset[Tile] = frozenset()
        # The (x, y, radius) the tiles were last scoped for, metres.
        self._scoped_for: tuple[float, float, float] | None = None
        tiles = grid.all_tiles()
        self._tile_index = {tile: i for i, tile in enumerate(tiles)}
        # (xmin, ymin, xmax, ymax) rows of every tile's bounds, shape (4, nx * ny), metres.
        self._tile_bounds = np.array([grid.tile_bounds(*tile) for tile in tiles]).T
        # A listening radius this large covers every tile from anywhere in the grid.
        self._reach_all_m = grid.tile_size_m * math.hypot(grid.nx, grid.ny)
        law = config.law
        gain = law.k if law.model == LAW_SINGLE_INTEGRATOR else law.k_v
        # s of buffered_target: the command keeps the robot in its buffered cell this long.
        self._step_fraction = min(1.0, gain * config.buffer_horizon_s)

    @property
    def sensor(self) -> Sensor:
        """The own sensor as last decided."""
        return self._sensor

    def decide(
        self,
        view: PoseView,
        now_s: float,
        sensors: SensorBook | None = None,
        density: DensityReading | None = None,
    ) -> Decision:
        """The command, status and listening tiles for ``view`` at ``now_s``.

        Parameters
        ----------
        view : PoseView
            What the agent knows now.
        now_s : float
            The agent's monotonic clock, seconds (same clock as ``OwnPose.received_s``).
        sensors : SensorBook, optional
            The neighbours' sensors (general cells; None counts as none known).
        density : DensityReading, optional
            The density book's reading (``density_source = "wire"``; None counts as no
            frame yet). Unused with a static density.
        """
        own = view.own
        elapsed_s = 0.0 if self._last_tick_s is None else now_s - self._last_tick_s
        self._last_tick_s = now_s
        wire = self._config.density_source == "wire"
        if wire and density is None:
            density = DensityReading(None, True, 0)
        if own is None:
            return Decision(
                (0.0, 0.0),
                True,
                False,
                False,
                None,
                0.0,
                0.0,
                math.inf,
                None,
                None,
                self._radius_m,
                self._sensor,
                self._consensus,
                None if density is None else density.stale,
                _stamp(density),
            )
        if self._config.mount.kind == "body":
            self._sensor = _turned(self._sensor, own.theta_rad + self._config.mount.offset_rad)
        age_s = (now_s - own.received_s) * self._config.time_scale
        phi, phi_key = self._density(density, own.stamp_s + age_s)
        moving = getattr(phi, "moving", False)
        if moving and self._config.law.tracking:
            phi = _RatesInPassing(phi)  # dC/dt from the cell's one pass over the moments
        cell = self._cell(view, sensors or SensorBook(self._config.robot), phi, phi_key)
        stale = age_s > self._config.pose_timeout_s
        x_m, y_m = own.xy_m.tolist()
        cx_m, cy_m = cell.goal_m.tolist()
        trusted = cell.certified and math.isfinite(cx_m) and math.isfinite(cy_m)
        controls = (0.0, 0.0)
        rate = _NO_RATE
        settled = True
        if cell.buffered_m is not None and not len(cell.buffered_m):
            self._converged = False  # blocked: no room to move to
        if trusted and not stale and not (wire and density.state is None):
            self._update_converged(math.hypot(cx_m - x_m, cy_m - y_m))
            if isinstance(phi, _RatesInPassing):
                rate = phi.centroid_rate(cell.cell_m, own.xy_m)
            if moving or not self._converged:
                controls = self._law(x_m, y_m, own.theta_rad, cx_m, cy_m, rate)
            settled = self._steer(cell, view, sensors, elapsed_s * self._config.time_scale)
        tiles = None
        if not (stale or self._config.listen_all_tiles):
            tiles = self._scope(x_m, y_m)
        return Decision(
            controls,
            stale,
            cell.certified,
            self._converged and settled,
            own.xy_m,
            own.theta_rad,
            own.stamp_s,
            age_s,
            cell,
            tiles,
            self._radius_m,
            self._sensor,
            self._consensus,
            None if density is None else density.stale,
            _stamp(density),
            rate,
        )

    def _density(self, reading: DensityReading | None, t_s: float):
        """The density of this tick at the world's time ``t_s``, and its cache key.

        The config's (static) density without a reading or before its first state; the
        reading's state extrapolated to ``t_s`` otherwise (itself if it does not move).
        """
        if reading is None or reading.state is None:
            return self._config.density, None
        state = reading.state
        if not state.moving:
            return state, (reading.version, None)
        return state.extrapolated(t_s), (reading.version, t_s)

    def _steer(
        self, cell: CellEstimate, view: PoseView, sensors: SensorBook | None, elapsed_s: float
    ) -> bool:
        """Turn the own sensor by this tick's law; whether its orientation has settled.

        ``elapsed_s``: simulated time since the last tick.
        """
        control, mount = self._config.orientation, self._config.mount
        if control.mode == "fixed":
            return True
        dt_s = min(elapsed_s, 1.5 * self._config.time_scale * self._control_period_s())
        sensor = self._sensor
        max_step = mount.max_rate_rad_s * dt_s
        if control.mode == "consensus":
            self._consensus = consensus_update(
                self._consensus,
                np.array(
                    [
                        state.consensus
                        for robot in cell.neighbours.tolist()
                        if sensors is not None
                        and (state := sensors.state(robot)) is not None
                        and state.consensus is not None
                    ]
                ),
            )
            target = consensus_orientation(self._consensus, sensor.theta)
            self._sensor = _turned(sensor, turn_toward(sensor.theta, target, max_step))
            return abs(axis_difference(target, sensor.theta)) <= ORIENTATION_SETTLED_RAD
        target = optimal_orientation(sensor, cell.second)
        if abs(axis_difference(target, sensor.theta)) <= ORIENTATION_SETTLED_RAD:
            return True  # held: a dead band (see the module docstring)
        if control.law == "gradient":
            turn = -dt_s * control.gain_theta_1_s * orientation_gradient(sensor, cell.second)
            theta = sensor.theta + min(max(turn, -max_step), max_step)
        else:
            theta = turn_toward(sensor.theta, target, max_step)
        self._sensor = _turned(sensor, theta)
        return False

    def _control_period_s(self) -> float:
        """Control period on the agent's clock, seconds."""
        return 1.0 / self._config.control_rate_hz

    def _scope(self, x_m: float, y_m: float) -> frozenset[Tile]:
        """Tiles within the listening radius of ``(x_m, y_m)``, with a half-tile hold band.

        Tiles already scoped are kept while still within half a tile more. The band keeps a
        subscription from flapping while a noisy position or radius wobbles across a tile's
        edge. Scoping twice for the same position and radius gives the same tiles, so that
        case returns the last ones.
        """
        scoped_for = (x_m, y_m, self._radius_m)
        if scoped_for == self._scoped_for:
            return self._tiles
        center = (x_m, y_m)
        wanted = tiles_within(center, self._radius_m, self._grid)
        kept = tiles_within(center, self._radius_m + 0.5 * self._grid.tile_size_m, self._grid)
        self._tiles = frozenset(wanted) | (self._tiles & frozenset(kept))
        self._scoped_for = scoped_for
        return self._tiles

    def _cell(
        self, view: PoseView, sensors: SensorBook, phi, phi_key: tuple | None
    ) -> CellEstimate:
        """The cell of ``view`` weighed by ``phi``; ``phi_key`` identifies ``phi`` by value.

        ``phi_key`` is None for the config's density.
        """
        known_sensors = (
            [sensors.sensor(robot) for robot in view.ids.tolist()] if self._config.general else None
        )
        inputs = (*_cell_inputs(view, self._sensor, known_sensors), phi_key)
        if self._cache is not None and self._cache[0] == inputs:
            return self._cache[1]  # the radius already adapted to this very cell
        known_radius_m = self._known_radius(view)
        if known_sensors is None:
            cell = self._local_cell(view, known_radius_m, phi)
            bound = cell.cell_m
        else:
            cell, reach_m = self._general_cell(view, known_sensors, known_radius_m, phi)
            bound = view.own.xy_m + reach_m * _SQUARE
        if self._config.buffer_m > 0:
            cell = self._buffered(cell, bound, view, known_radius_m)
        self._adapt_radius(cell.required_radius_m)
        self._cache = (inputs, cell)
        return cell

    def _known_radius(self, view: PoseView) -> float:
        """Distance from the agent to the nearest tile that is not fresh, metres."""
        fresh = view.fresh_tiles  # tiles of the grid (the book drops any other)
        if len(fresh) == len(self._tile_index):
            return math.inf
        missing = np.ones(len(self._tile_index), dtype=bool)
        missing[[self._tile_index[tile] for tile in fresh]] = False
        x_m, y_m = view.own.xy_m.tolist()
        x0, y0, x1, y1 = self._tile_bounds[:, missing]
        gap_x = np.maximum(np.maximum(x0 - x_m, x_m - x1), 0.0)
        gap_y = np.maximum(np.maximum(y0 - y_m, y_m - y1), 0.0)
        return float(np.hypot(gap_x, gap_y).min())

    def _local_cell(self, view: PoseView, known_radius_m: float, phi) -> CellEstimate:
        config = self._config
        local = local_cell(
            config.sensor, config.region, view.own.xy_m, view.xy_m, phi, known_radius_m
        )
        return CellEstimate(
            local.cell,
            local.centroid,
            local.mass,
            local.cost,
            local.second,
            0.0,
            view.ids[local.neighbours],
            local.certified,
            local.required_radius_m,
            known_radius_m,
            _NO_ROBOTS,
        )

    def _buffered(
        self, cell: CellEstimate, bound: np.ndarray, view: PoseView, known_radius_m: float
    ) -> CellEstimate:
        """``cell`` with its buffered cell (inside ``bound``, (k, 2)) and target.

        Certified only if ``known_radius_m`` also covers the buffered cell's required radius.
        """
        own = view.own.xy_m
        if len(bound) == 0 or not np.all(np.isfinite(cell.centroid_m)):
            return cell  # no cell, no centroid: the agent holds as without a body
        config = self._config
        buffered = buffered_cell(
            config.region, own, view.xy_m, config.buffer_m, view.obstacles_xy_m, bound
        )
        if buffered.empty:
            target = np.full(2, np.nan)
        else:
            target = buffered_target(
                buffered.polygon, own, cell.centroid_m, self._sensor, self._step_fraction
            )
        return replace(
            cell,
            certified=cell.certified and known_radius_m >= buffered.required_radius_m,
            required_radius_m=max(cell.required_radius_m, buffered.required_radius_m),
            buffered_m=buffered.polygon,
            target_m=target,
        )

    def _general_cell(
        self, view: PoseView, known_sensors: list[Sensor | None], known_radius_m: float, phi
    ) -> tuple[CellEstimate, float]:
        """The general cell from the known robots whose sensor is known, and its reach (m).

        A robot without a known sensor within the required radius voids the certificate.
        """
        config = self._config
        have = np.array([s is not None for s in known_sensors], dtype=bool)
        own_xy = view.own.xy_m
        cell = general_cell(
            self._sensor,
            config.region,
            own_xy,
            view.xy_m[have],
            [s for s in known_sensors if s is not None],
            phi,
            config.metric_floor,
            config.cell_resolution_m,
            known_radius_m,
        )
        unknown = view.xy_m[~have]
        blind = view.ids[~have][np.hypot(*(unknown - own_xy).T) <= cell.required_radius_m]
        return CellEstimate(
            np.zeros((0, 2)),
            cell.centroid,
            cell.mass,
            cell.cost,
            cell.second,
            cell.cost_error,
            view.ids[have][cell.neighbours],
            cell.certified and not len(blind),
            cell.required_radius_m,
            known_radius_m,
            blind,
        ), cell.reach_m

    def _adapt_radius(self, required_radius_m: float) -> None:
        config = self._config
        target_m = min(required_radius_m * (1 + config.radius_margin), self._reach_all_m)
        if target_m > self._radius_m or target_m * config.radius_shrink_factor < self._radius_m:
            self._logger.debug("listening radius %.3f m -> %.3f m", self._radius_m, target_m)
            self._radius_m = target_m

    def _update_converged(self, distance_m: float) -> None:
        """Update the converged flag from the distance to the centroid, metres."""
        threshold_m = self._config.converge_threshold_m
        if self._converged:
            self._converged = distance_m <= self._config.converge_release_factor * threshold_m
        else:
            self._converged = distance_m <= threshold_m

    def _law(
        self,
        x_m: float,
        y_m: float,
        heading_rad: float,
        cx_m: float,
        cy_m: float,
        rate: np.ndarray = _NO_RATE,
    ) -> tuple[float, float]:
        """The clipped command at position ``(x_m, y_m)`` toward the centroid ``(cx_m, cy_m)``.

        ``rate``: the centroid's rate ``dC/dt`` (m/s) that tvd feeds forward.
        """
        config = self._config
        law = config.law
        if law.model == LAW_SINGLE_INTEGRATOR:
            if law.tracking:
                vx, vy = tvd((x_m, y_m), (cx_m, cy_m), rate, law.k).tolist()
            else:
                vx, vy = single_integrator((x_m, y_m), (cx_m, cy_m), law.k).tolist()
            speed = math.hypot(vx, vy)
            if speed > config.max_speed_m_s:
                scale = config.max_speed_m_s / speed
                vx, vy = vx * scale, vy * scale
            return vx, vy
        position, heading = np.array([[x_m, y_m]]), np.array([heading_rad])
        centroid = np.array([[cx_m, cy_m]])
        if law.tracking:
            v, omega = tvd_unicycle(
                position, heading, centroid, rate.reshape(1, 2), law.k_v, law.k_omega
            )
        else:
            v, omega = unicycle(position, heading, centroid, law.k_v, law.k_omega)
        return (
            _limited(float(v[0]), config.max_speed_m_s),
            _limited(float(omega[0]), config.max_turn_rate_rad_s),
        )


class _RatesInPassing:
    """A moving density for :func:`local_cell` that keeps the centroid rates of its moments.

    Its :meth:`moments` are :meth:`DensityState.moments_and_centroid_rates`, so the own
    cell's ``dC/dt`` comes out of the one pass :func:`local_cell` makes over the cell's
    moments (the closed forms are shared) instead of a second one.

    Parameters
    ----------
    state : DensityState
        The tick's density.
    """

    def __init__(self, state) -> None:
        self._state = state
        self._seen: tuple[PolygonSoup, np.ndarray, np.ndarray] | None = None

    def moments(self, soup: PolygonSoup, origins: np.ndarray | None = None):
        moments, rates = self._state.moments_and_centroid_rates(soup, origins)
        self._seen = (soup, origins, rates)
        return moments

    @property
    def max_value(self) -> float:
        return self._state.max_value

    @property
    def curvature_bound(self) -> float:
        return self._state.curvature_bound

    def __call__(self, points) -> np.ndarray:
        return self._state(points)

    def centroid_rate(self, cell_m: np.ndarray, own_xy_m: np.ndarray) -> np.ndarray:
        """``dC/dt`` of the fixed cell ``cell_m`` (k, 2), shape (2,), m/s (0 if it is empty).

        From the moments already taken over exactly that cell, else (a cell from the cache)
        computed here.
        """
        if not len(cell_m):
            return _NO_RATE
        seen = self._seen
        if seen is not None and seen[0].count == 1 and np.array_equal(seen[0].vertices, cell_m):
            return seen[2][0]
        soup = PolygonSoup.from_polygons([cell_m])
        return self._state.moments_and_centroid_rates(soup, own_xy_m.reshape(1, 2))[1][0]


def _stamp(reading: DensityReading | None) -> float | None:
    """The reference time of the reading's state, or None."""
    return None if reading is None or reading.state is None else reading.state.time_s


def _limited(value: float, limit: float) -> float:
    """``value`` clipped to ``[-limit, limit]``."""
    return min(max(value, -limit), limit)


def _cell_inputs(view: PoseView, sensor: Sensor, known_sensors: list | None) -> tuple:
    """What the cell depends on, by value, as a tuple to compare.

    That is: own position and sensor, known robots and their sensors, fresh tiles, obstacles.

    The fresh tiles and the own position fix the known radius; the mode is fixed by the
    config. Exact bytes compare equal floats as equal (a -0.0 would only cost a recompute).
    """
    return (
        view.own.xy_m.tobytes(),
        view.ids.tobytes(),
        view.xy_m.tobytes(),
        view.fresh_tiles,
        sensor,
        None if known_sensors is None else tuple(known_sensors),
        view.obstacles_xy_m.tobytes(),
    )


def _turned(sensor: Sensor, theta_rad: float) -> Sensor:
    """``sensor`` pointed at ``theta_rad``."""
    return Sensor(sensor.a, sensor.b, sensor.c, theta_rad)
