"""The agent process: the pure core (:mod:`agents.core`) behind a Zenoh shell.

Inbound:

- ``anicov/{swarm}/poses/{tx}/{ty}``: every tile (one ``poses/*/*`` subscription) until
  the agent has seen itself and whenever its own pose is stale, or in the general mode;
  otherwise one subscription per tile within its listening radius, re-declared as that
  set changes. Each is a Zenoh ring channel (``pose_queue_frames`` samples per tile): no
  Python runs when a sample arrives; the control tick takes what is there, oldest
  first, decodes and validates it and stores it in the pose book. So the Python cost per
  second is bounded by the tick rate, and a slow agent acts on the newest frames instead
  of working through a backlog.
- ``anicov/{swarm}/sensor/{tx}/{ty}/*`` (general cells only): the sensor states of the
  robots in the same tiles as the pose subscriptions (``sensor/*/*/*`` with the every-tile
  one), each a ring of :data:`SENSOR_RING_SAMPLES`, taken at the tick into the
  :class:`~agents.sensors.SensorBook`. A robot the agent sees but whose sensor it lacks
  (``CellEstimate.missing_sensors``: they void its certificate) is asked directly: a
  query on ``anicov/{swarm}/sensor/*/*/{robot}``, answered by that robot's queryable
  with its newest state, at most one pending per robot. So a sensor is known a tick or
  two after its robot comes into view, whatever was lost while subscriptions changed.
- ``anicov/{swarm}/density`` (``density_source = "wire"`` only): the density process's
  frames, a ring of :data:`DENSITY_RING_SAMPLES` taken at the tick, oldest first, into
  the :class:`~agents.density_book.DensityBook`; the decision extrapolates the newest.
  An agent with a static density declares no such subscription.
- ``anicov/{swarm}/alive/*``: liveliness with history (a callback: rare). A robot's pose
  counts only while its token is present; a vanished token drops it from the partition
  (its body stays an obstacle of the buffered cells, :mod:`agents.poses`).

Every pose sample taken and every liveliness sample is counted, with its payload bytes,
by channel (``poses``, ``alive``); so are the frames a ring overwrote before the tick
could take them (``poses_superseded``: from the gaps in a tile's frame numbers, bytes at
the size of the frame taken). Delivered pose traffic is ``poses + poses_superseded``.
The status carries the cumulative counts (``rx_messages``, ``rx_bytes``).

Outbound, every control tick on a drift-free schedule (main thread), from the first own
pose on: ``anicov/{swarm}/cmd/{robot}`` (:class:`~anicov.wire.Command`); and
``anicov/{swarm}/status/{robot}`` (:class:`~anicov.wire.Status`) at ``status_rate_hz``
and on any tick where the neighbours, ``certified``, ``converged`` or ``stale`` changed.
The liveliness token ``anicov/{swarm}/alive/{robot}`` is held for the agent's life, and
so is the claim token ``anicov/{swarm}/claim/{robot}/{session}`` declared before it
(:func:`claim_robot`: two agents started at once with one id, exactly one runs).
With general cells the agent also publishes its own sensor
(``anicov/{swarm}/sensor/{tx}/{ty}/{robot}``, the tile it stands in) on every change and
every ``sensor_period_s``, and answers queries on that key (a queryable that follows it
from tile to tile); with a turret its command carries the mount's set point
``sensor_theta_rad``.
"""

from __future__ import annotations

import argparse
import logging
import os
import threading
import time
from collections import deque
from collections.abc import Callable

import numpy as np
import zenoh
from zenoh.handlers import Callback, FifoChannel, RingChannel

from agents.actuator import Ros2Actuator, WireActuator
from agents.config import AgentConfig, load_agent_config
from agents.core import AgentCore, Decision
from agents.density_book import DensityBook
from agents.policy import FrameGaps, Presence, SensorSchedule, StatusSchedule
from agents.poses import PoseBook, Tile
from agents.sensors import SensorBook
from anicov.ros2.transport import open_transport
from anicov.runtime import Ticker, add_logging_argument, run_node
from anicov.wire import (
    DensityFrame,
    DropCounter,
    PoseFrame,
    SensorState,
    Status,
    TileGrid,
    WireError,
    alive_key,
    alive_wildcard,
    claim_key,
    claim_wildcard,
    cmd_key,
    density_key,
    pose_key,
    pose_wildcard,
    robot_of_key,
    sensor_key,
    sensor_key_parts,
    sensor_robot_wildcard,
    sensor_tile_wildcard,
    sensor_wildcard,
    session_of_claim,
    status_key,
    tile_of_key,
)
from anicov.wire.qos import QOS
from anicov.wire.session import add_zenoh_arguments

log = logging.getLogger("agent")
EXIT_OK, EXIT_BAD_INPUT = 0, 2
LIVELINESS_QUERY_TIMEOUT_S = 2.0
#: Longest wait for the other claims seen at start-up to back off or start, seconds.
CLAIM_TIMEOUT_S = 30.0
RATE_WINDOW_TICKS = 40
SUMMARY_PERIOD_S = 10.0
#: Sensor states kept per tile between two ticks (a few robots, a few changes each).
SENSOR_RING_SAMPLES = 64
#: How long a query for a robot's sensor state waits for its reply, seconds.
SENSOR_QUERY_TIMEOUT_S = 1.0
#: Density frames kept between two ticks: a few, so a jump behind a newer frame is seen.
DENSITY_RING_SAMPLES = 4
#: Zenoh's runtime pools in an agent process (``ZENOH_RUNTIME``, RON): every pool handed
#: over to one ``app`` worker. Zenoh's defaults start five runtime threads in an agent
#: (app, net, tx and two rx), this one: 4 threads in all instead of 8. An agent's traffic
#: is a few hundred small samples a second; on one worker it spends less CPU on Zenoh and,
#: on a loaded machine, ticks more often (bench/README.md, "Zenoh's runtime pools";
#: docs/wire.md#session).
AGENT_ZENOH_RUNTIME = (
    "(app: (worker_threads: 1), rx: (handover: app), tx: (handover: app), "
    "acc: (handover: app), net: (handover: app))"
)


class InboundCounter:
    """Samples and payload bytes received so far, by channel (thread-safe)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._messages: dict[str, int] = {}
        self._bytes: dict[str, int] = {}

    def count(self, channel: str, size_bytes: int, messages: int = 1) -> None:
        """Count ``messages`` samples of ``size_bytes`` payload bytes in all on ``channel``."""
        with self._lock:
            self._messages[channel] = self._messages.get(channel, 0) + messages
            self._bytes[channel] = self._bytes.get(channel, 0) + size_bytes

    def snapshot(self) -> tuple[dict[str, int], dict[str, int]]:
        """Copies of the counts: ``(messages, bytes)``, each channel -> total so far."""
        with self._lock:
            return dict(self._messages), dict(self._bytes)


class AgentNode:
    """Subscriptions, publishers and the per-tick glue of one agent.

    Parameters
    ----------
    session : zenoh.Session
    config : AgentConfig
    logger : logging.Logger
    clock : callable
        Monotonic clock, seconds (the same one the caller passes to :meth:`tick`).
    actuator : WireActuator or Ros2Actuator, optional
        Where the commands go (:mod:`agents.actuator`); default: ``cmd/{robot}`` on
        ``session``, to the world.
    """

    def __init__(
        self,
        session: zenoh.Session,
        config: AgentConfig,
        logger: logging.Logger,
        clock: Callable[[], float] = time.monotonic,
        actuator: WireActuator | Ros2Actuator | None = None,
    ) -> None:
        self._session = session
        self._config = config
        self._logger = logger
        self._clock = clock
        self._lock = threading.Lock()
        self.drops = DropCounter(logger)
        self.inbound = InboundCounter()
        grid = TileGrid.from_region(config.region, config.tile_size_m)
        self._book = PoseBook(
            config.robot,
            config.region,
            grid,
            config.region_tolerance_m,
            config.max_frame_lag,
            config.pose_timeout_s / config.time_scale,
            self.drops,
            logger,
        )
        self._core = AgentCore(config, grid, logger)
        self._grid = grid
        self._sensors = SensorBook(config.robot)
        self._sensor_schedule = SensorSchedule(config.sensor_period_s / config.time_scale)
        self._sensor_seq = 0
        # Sensor-state subscriptions by tile (None: every tile), general cells only.
        self._sensor_subs: dict[Tile | None, zenoh.Subscriber] = {}
        # Pending queries for a robot's sensor: robot -> (replies, give up at), clock s.
        self._sensor_queries: dict[int, tuple[zenoh.Handler, float]] = {}
        # The newest own state (key, payload) and the queryable that serves it.
        self._own_sensor: tuple[str, bytes] | None = None
        self._sensor_queryable: zenoh.Queryable | None = None
        # Wire QoS (anicov.wire.qos): a command is superseded at the next tick, so DROP,
        # express, above the status; a status is monitoring only, DROP, lowest priority.
        self._actuator = actuator or WireActuator(
            session.declare_publisher(
                cmd_key(config.swarm, config.robot), **QOS["cmd"].publisher()
            ).put,
            config.robot,
            config.law.model,
            sends_sensor=config.mount.kind == "turret",
        )
        self._status = session.declare_publisher(
            status_key(config.swarm, config.robot), **QOS["status"].publisher()
        )
        # The moving density's frames (wire density only): the newest few, taken at the tick.
        self._density_book: DensityBook | None = None
        self._density_sub: zenoh.Subscriber | None = None
        if config.density_source == "wire":
            self._density_book = DensityBook(
                config.density_timeout_s / config.time_scale, self.drops, logger
            )
            self._density_key = density_key(config.swarm)
            self._density_sub = session.declare_subscriber(
                self._density_key, RingChannel(DENSITY_RING_SAMPLES)
            )
        self._alive = session.liveliness().declare_subscriber(
            alive_wildcard(config.swarm),
            self._counted_callback("alive", self._on_alive),
            history=True,
        )
        self._all_tiles = len(grid.all_tiles())
        # Key: a tile, or None for the every-tile subscription; at most one kind at a time.
        self._pose_subs: dict[Tile | None, zenoh.Subscriber] = {}
        self._tile_keys = {tile: pose_key(config.swarm, *tile) for tile in grid.all_tiles()}
        self._gaps = FrameGaps()  # per tile, since its subscription was declared
        self._scope(None)
        self._take_pose = self.drops.guarded(self._take_pose_unguarded)
        self._take_sensor = self.drops.guarded(self._take_sensor_unguarded)
        self._take_density = self.drops.guarded(self._take_density_unguarded)
        self._control_period_s = 1.0 / (config.control_rate_hz * config.time_scale)
        self._status_schedule = StatusSchedule(
            1.0 / (config.status_rate_hz * config.time_scale), self._control_period_s, clock()
        )
        self._status_seq = 0
        self._last: Decision | None = None
        self._tick_times_s: deque[float] = deque(maxlen=RATE_WINDOW_TICKS)
        self._next_summary_s = clock() + SUMMARY_PERIOD_S

    # -- inbound ----------------------------------------------------------------------

    def _counted_callback(self, channel: str, handler: Callable[[zenoh.Sample], None]) -> Callback:
        """A Zenoh callback counting each sample on ``channel``, then running ``handler``.

        ``handler(sample)`` runs on the Zenoh thread that received the sample, never raising,
        after the sample is counted on ``channel``.

        Not ``indirect`` (a Python thread of its own per subscriber): not needed for the
        rare liveliness samples.
        """

        def counted(sample: zenoh.Sample) -> None:
            self.inbound.count(channel, len(sample.payload.to_bytes()))
            handler(sample)

        return Callback(self.drops.guarded(counted), indirect=False)

    def _take_poses(self, now_s: float) -> None:
        """Take every pose sample waiting in the rings, oldest first, into the book.

        ``now_s`` (the tick's time) stands for their receive time: a sample waited at most
        one control period, far below ``pose_timeout_s``.
        """
        for tile, subscriber in self._pose_subs.items():
            while (sample := subscriber.try_recv()) is not None:
                self._take_pose(tile, sample, now_s)

    def _take_pose_unguarded(self, tile: Tile | None, sample: zenoh.Sample, now_s: float) -> None:
        """Decode and store one sample of ``tile``'s subscription (None: the wildcard's)."""
        payload = sample.payload.to_bytes()
        self.inbound.count("poses", len(payload))
        if tile is not None:
            key = self._tile_keys[tile]
        else:
            key = str(sample.key_expr)
            try:
                tile = tile_of_key(key, self._config.swarm)
            except WireError as exc:
                self.drops.drop(exc.kind, str(exc))
                return
        frame = self.drops.decode(PoseFrame, payload, key)
        if frame is None:
            return
        superseded = self._gaps.taken(tile, frame.seq)  # frames the ring overwrote unseen
        if superseded:
            self.inbound.count("poses_superseded", superseded * len(payload), superseded)
        with self._lock:
            self._book.add(tile, frame, now_s)

    def _take_densities(self, now_s: float) -> None:
        """Take the density frames waiting in the ring, oldest first, into the book."""
        while (sample := self._density_sub.try_recv()) is not None:
            self._take_density(sample, now_s)

    def _take_density_unguarded(self, sample: zenoh.Sample, now_s: float) -> None:
        payload = sample.payload.to_bytes()
        self.inbound.count("density", len(payload))
        frame = self.drops.decode(DensityFrame, payload, self._density_key)
        if frame is not None:
            self._density_book.add(frame, now_s)

    def _take_sensors(self, now_s: float) -> None:
        """Take every sensor state waiting in the rings and query replies into the book."""
        for subscriber in self._sensor_subs.values():
            while (sample := subscriber.try_recv()) is not None:
                self._take_sensor(sample)
        self._sensor_queries = {
            robot: (replies, until)
            for robot, (replies, until) in self._sensor_queries.items()
            if self._take_replies(replies) and until > now_s
        }

    def _ask_sensors(self, robots: np.ndarray, now_s: float) -> None:
        """Query the sensor state of each of ``robots`` not asked already."""
        swarm = self._config.swarm
        for robot in robots.tolist():
            if robot not in self._sensor_queries:
                # A FIFO: a ring channel drops its replies once the query completes.
                replies = self._session.get(
                    sensor_robot_wildcard(swarm, robot),
                    FifoChannel(4),
                    timeout=SENSOR_QUERY_TIMEOUT_S,
                )
                self._sensor_queries[robot] = (replies, now_s + SENSOR_QUERY_TIMEOUT_S)

    def _take_replies(self, replies: zenoh.Handler) -> bool:
        """Take the replies waiting on a query's channel; whether more may come."""
        try:
            while (reply := replies.try_recv()) is not None:
                if reply.ok is not None:
                    self._take_sensor(reply.ok)
        except zenoh.ZError:  # the query is complete: its channel is gone
            return False
        return True

    def _answer_sensor_query(self, query: zenoh.Query) -> None:
        """Reply with the newest own sensor state (Zenoh thread)."""
        own = self._own_sensor
        if own is not None:
            query.reply(own[0], own[1])

    def _take_sensor_unguarded(self, sample: zenoh.Sample) -> None:
        payload = sample.payload.to_bytes()
        self.inbound.count("sensors", len(payload))
        key = str(sample.key_expr)
        try:
            _, _, robot = sensor_key_parts(key, self._config.swarm)
        except WireError as exc:
            self.drops.drop(exc.kind, str(exc))
            return
        state = self.drops.decode(SensorState, payload, key)
        if state is None:
            return
        if state.robot != robot:
            self.drops.drop("bad_key", f"key {key!r}: carries robot {state.robot}'s sensor")
            return
        with self._lock:
            self._sensors.add(state)

    def _on_alive(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        try:
            robot = robot_of_key(key, self._config.swarm, "alive")
        except WireError as exc:
            self.drops.drop(exc.kind, str(exc))
            return
        alive = sample.kind == zenoh.SampleKind.PUT
        with self._lock:
            self._book.set_alive(robot, alive)
            if not alive:
                self._sensors.forget(robot)

    # -- control tick (main thread) ------------------------------------------------------

    def tick(self, now_s: float) -> Decision:
        """Take the poses, decide, re-scope the subscriptions, publish command and status."""
        self._take_poses(now_s)
        self._take_sensors(now_s)
        density = None
        if self._density_book is not None:
            self._take_densities(now_s)
            density = self._density_book.reading(now_s)
        with self._lock:
            view = self._book.view()
        # Outside the lock, so a liveliness callback never waits for a cell: the sensor
        # book is read here by single lookups, which a concurrent forget() cannot tear.
        decision = self._core.decide(view, now_s, self._sensors, density)
        self._tick_times_s.append(now_s)
        self._scope(decision.tiles)
        if decision.position_m is not None:
            self._publish(decision, now_s)
            if self._config.general:
                self._publish_sensor(decision, now_s)
                self._ask_sensors(decision.cell.missing_sensors, now_s)
        if now_s >= self._next_summary_s:
            self._next_summary_s = now_s + SUMMARY_PERIOD_S
            self._log_summary(decision)
        self._last = decision
        return decision

    @property
    def control_period_s(self) -> float:
        """Control period on the agent's clock, seconds."""
        return self._control_period_s

    @property
    def rate_hz(self) -> float:
        """Achieved control rate over the last ticks, simulated hertz (0 until two ticks)."""
        times = self._tick_times_s
        if len(times) < 2 or times[-1] <= times[0]:
            return 0.0
        return (len(times) - 1) / (times[-1] - times[0]) / self._config.time_scale

    def _scope(self, tiles: frozenset[Tile] | None) -> None:
        """Listen to ``tiles`` (None: every tile), declaring before undeclaring.

        Samples still waiting in an undeclared ring are dropped with it: the tiles kept
        lose nothing, and the poses of the others are no longer needed.
        """
        swarm, depth = self._config.swarm, self._config.pose_queue_frames
        wanted: set[Tile | None] = {None} if tiles is None else set(tiles)
        added, removed = wanted - self._pose_subs.keys(), self._pose_subs.keys() - wanted
        if not (added or removed):
            return
        for tile in added:
            if tile is None:
                key, ring = pose_wildcard(swarm), RingChannel(depth * self._all_tiles)
                self._gaps.forget()
            else:
                key, ring = self._tile_keys[tile], RingChannel(depth)
                self._gaps.forget(tile)
            self._pose_subs[tile] = self._session.declare_subscriber(key, ring)
            if self._config.general:
                key = sensor_wildcard(swarm) if tile is None else sensor_tile_wildcard(swarm, *tile)
                ring = SENSOR_RING_SAMPLES * (1 if tile else self._all_tiles)
                self._sensor_subs[tile] = self._session.declare_subscriber(key, RingChannel(ring))
        for tile in removed:
            self._pose_subs.pop(tile).undeclare()
            if tile in self._sensor_subs:
                self._sensor_subs.pop(tile).undeclare()
        if tiles is None:
            self._logger.info("listening to every pose tile")
        elif None in removed:
            self._logger.info("scoped to %d of the %d pose tiles", len(tiles), self._all_tiles)
        else:
            self._logger.debug("pose tiles: +%s -%s", sorted(added), sorted(removed))

    def _publish(self, decision: Decision, now_s: float) -> None:
        config = self._config
        self._send(
            decision.controls, decision.heading_rad, decision.pose_stamp_s, decision.pose_age_s
        )
        cell = decision.cell
        flags = (
            tuple(cell.neighbours.tolist()),
            decision.certified,
            decision.converged,
            decision.stale,
            decision.density_stale,
        )
        if not self._status_schedule.due(flags, now_s):
            return
        centroid = cell.centroid_m if np.all(np.isfinite(cell.centroid_m)) else decision.position_m
        rx_messages, rx_bytes = self.inbound.snapshot()
        status = Status(
            robot=config.robot,
            seq=self._status_seq,
            stamp_s=decision.pose_stamp_s,
            position=decision.position_m,
            centroid=centroid,
            mass=cell.mass,
            cost=cell.cost,
            cell=cell.cell_m,
            neighbours=cell.neighbours,
            certified=decision.certified,
            converged=decision.converged,
            stale=decision.stale,
            drops=self.drops.snapshot(),
            rate_hz=self.rate_hz,
            rx_messages=rx_messages,
            rx_bytes=rx_bytes,
            density_stale=decision.density_stale,
            density_stamp_s=decision.density_stamp_s,
        )
        self._status.put(status.encode())
        self._status_seq += 1

    def _publish_sensor(self, decision: Decision, now_s: float) -> None:
        """The own sensor state, on the own tile, if it changed or is due."""
        sensor = decision.sensor
        tile = self._grid.tile_of(*decision.position_m.tolist())
        if not self._sensor_schedule.due(sensor, tile, now_s):
            return
        state = SensorState(
            robot=self._config.robot,
            seq=self._sensor_seq,
            stamp_s=decision.pose_stamp_s + decision.pose_age_s,
            a=sensor.a,
            b=sensor.b,
            c=sensor.c,
            theta_rad=sensor.theta,
            mount=self._config.mount.kind,
            consensus=decision.consensus,
        )
        key = sensor_key(self._config.swarm, *tile, self._config.robot)
        payload = state.encode()
        if self._own_sensor is None or self._own_sensor[0] != key:
            if self._sensor_queryable is not None:
                self._sensor_queryable.undeclare()
            self._sensor_queryable = self._session.declare_queryable(
                key, Callback(self.drops.guarded(self._answer_sensor_query), indirect=False)
            )
        self._own_sensor = (key, payload)
        self._session.put(key, payload, **QOS["sensor"].put())  # DROP: re-sent, and queried
        self._sensor_seq += 1

    def _send(
        self,
        controls: tuple[float, float],
        heading_rad: float,
        pose_stamp_s: float,
        pose_age_s: float,
    ) -> None:
        turret = self._config.mount.kind == "turret"
        self._actuator.send(
            controls,
            heading_rad,
            pose_stamp_s,
            pose_stamp_s + pose_age_s,
            self._core.sensor.theta if turret else None,
        )

    def _log_summary(self, decision: Decision) -> None:
        cell = decision.cell
        self._logger.info(
            "rate %.1f Hz, radius %.3f m, tiles %s, neighbours %s, certified %s, converged %s, "
            "stale %s, drops %s",
            self.rate_hz,
            decision.radius_m,
            "all" if decision.tiles is None else len(decision.tiles),
            [] if cell is None else cell.neighbours.tolist(),
            decision.certified,
            decision.converged,
            decision.stale,
            self.drops.snapshot(),
        )

    @property
    def published(self) -> dict[str, int]:
        """Messages this node has published so far, by kind (each kind's next ``seq``)."""
        return {
            "cmd": self._actuator.sent,
            "status": self._status_seq,
            "sensor": self._sensor_seq,
        }

    def close(self) -> None:
        """Publish a last zero command and undeclare everything this node declared."""
        last = self._last
        seen = last is not None and last.position_m is not None
        self._send(
            (0.0, 0.0), last.heading_rad if seen else 0.0, last.pose_stamp_s if seen else 0.0, 0.0
        )
        self._actuator.close()
        for subscriber in (*self._pose_subs.values(), *self._sensor_subs.values(), self._alive):
            subscriber.undeclare()
        if self._density_sub is not None:
            self._density_sub.undeclare()
        self._pose_subs.clear()
        self._sensor_subs.clear()
        if self._sensor_queryable is not None:
            self._sensor_queryable.undeclare()
        self._status.undeclare()


class _Claims:
    """What a starting agent sees of the claims on its robot id and of its ``alive`` token.

    Fed by liveliness subscribers (Zenoh threads) and query replies (the caller's);
    :meth:`verdict` waits on it. A session whose claim was seen to vanish never counts
    again (session ids are not reused), so a late query reply cannot bring it back.
    """

    def __init__(self, swarm: str, robot: int, own: str) -> None:
        self._swarm, self._robot, self._own = swarm, robot, own
        self._changed = threading.Condition()
        self._claims: set[str] = set()
        self._gone: set[str] = set()
        self._alive = False

    def on_claim(self, sample: zenoh.Sample) -> None:
        try:
            session = session_of_claim(str(sample.key_expr), self._swarm, self._robot)
        except WireError:
            return
        with self._changed:
            if sample.kind == zenoh.SampleKind.DELETE:
                self._gone.add(session)
                self._claims.discard(session)
            elif session not in self._gone:
                self._claims.add(session)
            self._changed.notify_all()

    def on_alive(self, sample: zenoh.Sample) -> None:
        with self._changed:
            self._alive = sample.kind == zenoh.SampleKind.PUT
            self._changed.notify_all()

    def verdict(self, timeout_s: float) -> str | None:
        """None once this session may start; otherwise why it must not.

        Refuses if ``alive/{robot}`` is held, or a claim with a smaller session id is
        seen; starts once no other claim is left; refuses after ``timeout_s`` seconds.
        """
        own = int(self._own, 16)
        deadline = time.monotonic() + timeout_s
        with self._changed:
            while True:
                if self._alive:
                    return "its liveliness token exists"
                others = self._claims - {self._own}
                smaller = sorted(s for s in others if int(s, 16) < own)
                if smaller:
                    return f"agent session {smaller[0]} claims it too, with a smaller session id"
                if not others:
                    return None
                left_s = deadline - time.monotonic()
                if left_s <= 0:
                    return f"agent sessions {sorted(others)} claim it too and did not back off"
                self._changed.wait(left_s)


def claim_robot(
    session: zenoh.Session, swarm: str, robot: int, timeout_s: float = CLAIM_TIMEOUT_S
) -> tuple[zenoh.LivelinessToken | None, str]:
    """Claim robot id ``robot`` for this session: ``(claim token, "")`` or ``(None, why not)``.

    The claim fails if another agent runs the robot or wins the claim.

    A liveliness reply carries neither the holder's session id nor a count (a session's
    own token answers its own query, the router answers once per key), so two agents
    started in the same instant would both find ``alive/{robot}`` free. So each first
    declares ``claim/{robot}/{session}`` (its Zenoh session id), then subscribes to
    ``claim/{robot}/*`` and ``alive/{robot}`` and queries both:

    - ``alive/{robot}`` is held: an agent runs already; refuse.
    - A claim with a smaller session id: refuse (and drop the own claim).
    - Otherwise wait until every other claim is gone (refuse if ``alive/{robot}``
      appears meanwhile, or a smaller claim, or after ``timeout_s``), then start.

    Declaring before reading makes it sound through one router: of two concurrent
    starters, at least one sees the other's claim (the later query comes after the
    earlier declaration). If both see each other the larger backs off and the smaller
    then starts; if only the larger sees the smaller, it backs off; if only the smaller
    sees the larger, the larger starts (it saw nothing) and its ``alive`` token makes
    the smaller back off. So exactly one of any number of starters runs, and one that
    comes later finds ``alive/{robot}`` held. The caller declares ``alive/{robot}`` on
    success and keeps the claim token for the agent's life.
    """
    own = str(session.zid())
    liveliness = session.liveliness()
    token = liveliness.declare_token(claim_key(swarm, robot, own))
    claims = _Claims(swarm, robot, own)
    subscribers = [
        liveliness.declare_subscriber(
            claim_wildcard(swarm, robot), Callback(claims.on_claim, indirect=False)
        ),
        liveliness.declare_subscriber(
            alive_key(swarm, robot), Callback(claims.on_alive, indirect=False)
        ),
    ]
    try:
        for key, take in (
            (claim_wildcard(swarm, robot), claims.on_claim),
            (alive_key(swarm, robot), claims.on_alive),
        ):
            for reply in liveliness.get(key, timeout=LIVELINESS_QUERY_TIMEOUT_S):
                if reply.ok is not None:
                    take(reply.ok)
        refused = claims.verdict(timeout_s)
    finally:
        for subscriber in subscribers:
            subscriber.undeclare()
    if refused is not None:
        token.undeclare()
        return None, refused
    return token, ""


def main(
    config: AgentConfig,
    zenoh_config: zenoh.Config,
    stop: threading.Event,
    clock: Callable[[], float] = time.monotonic,
) -> int:
    """Run one agent until ``stop`` is set; returns the process exit code.

    Parameters
    ----------
    config : AgentConfig
    zenoh_config : zenoh.Config
    stop : threading.Event
        Set (e.g. by SIGINT/SIGTERM) to stop cleanly.
    clock : callable
        Monotonic clock, seconds.

    Returns
    -------
    int
        0 after a clean stop, 2 if another live agent already holds this robot id.
    """
    logger = logging.getLogger(f"agent[{config.robot}]")
    token_key = alive_key(config.swarm, config.robot)
    with zenoh.open(zenoh_config) as session:
        claim, refused = claim_robot(session, config.swarm, config.robot)
        if claim is None:
            logger.error(
                "robot %d is already run by a live agent (%s: %s); refusing to start",
                config.robot,
                token_key,
                refused,
            )
            return EXIT_BAD_INPUT
        actuator = _ros2_actuator(config, session)  # Ros2Unavailable: exit 2 (run_node)
        token = session.liveliness().declare_token(token_key)
        node = AgentNode(session, config, logger, clock, actuator)
        logger.info(
            "started: swarm %r, law %s, %.1f Hz",
            config.swarm,
            config.law.kind,
            config.control_rate_hz,
        )
        presence = Presence(config.leave_when_lost)
        try:
            ticker = Ticker(node.control_period_s, clock=clock)
            while ticker.wait(stop):
                decision = node.tick(clock())
                holds = presence.holds(decision.position_m is not None, decision.stale)
                if holds != (token is not None):
                    token = _change_presence(session, token, token_key, logger, decision)
        finally:
            node.close()
            if token is not None:
                token.undeclare()
            claim.undeclare()
        logger.info("stopped; published %s", node.published)
    return EXIT_OK


def _change_presence(
    session: zenoh.Session,
    token: zenoh.LivelinessToken | None,
    key: str,
    logger: logging.Logger,
    decision: Decision,
) -> zenoh.LivelinessToken | None:
    """Drop the held token (the robot is lost), or declare it again (it is back)."""
    if token is not None:
        logger.warning(
            "robot lost: no own pose for %.2f s; leaving the swarm until it is back",
            decision.pose_age_s,
        )
        token.undeclare()
        return None
    logger.info("robot back: a fresh own pose; rejoining the swarm")
    return session.liveliness().declare_token(key)


def _ros2_actuator(config: AgentConfig, session: zenoh.Session) -> Ros2Actuator | None:
    """The robot's ROS 2 actuator with ``actuator = "ros2"``, else None (the wire's)."""
    if config.actuator != "ros2":
        return None
    face = config.ros2
    transport = open_transport(
        face.transport, f"anicov_agent_{config.robot}", face.domain_id, session
    )
    return Ros2Actuator(transport, face, config.robot, config.law.model)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``anicov agent`` / ``python -m agents``."""
    parser.description = (
        "One robot's onboard coverage controller: subscribes to nearby "
        "poses, computes its cell, publishes its velocity command."
    )
    parser.add_argument(
        "--id",
        type=int,
        default=None,
        metavar="ROBOT",
        help="robot id (default: the config file's 'robot')",
    )
    parser.add_argument(
        "--agent-config",
        required=True,
        metavar="FILE.json",
        help="agent configuration (JSON, see agents.config)",
    )
    add_zenoh_arguments(parser)
    parser.set_defaults(swarm=None)  # so the config file's swarm applies unless given
    add_logging_argument(parser)


def use_agent_runtime(environ=os.environ) -> str:
    """Give this process an agent's Zenoh runtime pools unless ``ZENOH_RUNTIME`` is set.

    Sets ``ZENOH_RUNTIME`` to :data:`AGENT_ZENOH_RUNTIME` in ``environ`` if absent and
    returns the spec in force. Zenoh reads the variable once, when the process's first
    session opens: call it before.
    """
    return environ.setdefault("ZENOH_RUNTIME", AGENT_ZENOH_RUNTIME)


def run(args: argparse.Namespace) -> int:
    """Entry point of ``anicov agent``: runs until SIGINT/SIGTERM (:func:`run_node`).

    Exit code 0, 1 (a Zenoh failure) or 2 (bad input, or the robot id is taken). The
    process's Zenoh runtime pools are :data:`AGENT_ZENOH_RUNTIME` (:func:`use_agent_runtime`).
    """
    use_agent_runtime()
    return run_node(
        args,
        lambda: load_agent_config(args.agent_config, robot=args.id, swarm=args.swarm),
        main,
        log,
    )
