"""Where an agent's time goes: its real node replayed on the pose samples it received.

:func:`replay_agent` runs :class:`agents.node.AgentNode`, the agent's own node (its pose
book, core and policies behind the Zenoh shell), on a fake session
(:mod:`anicov.wire.fake`) that replays the benchmark's capture of the pose tiles:

- each sample is delivered at its arrival time to the node's subscriptions whose key
  matches, as the router would; each subscription is a ring of the node's capacity
  (``pose_queue_frames`` samples for a tile's own subscription, that many times the
  number of tiles for the every-tile one), so a sample arriving at a full ring overwrites
  its oldest, which is superseded: never decoded;
- with general cells, the sensor states captured on ``sensor/*/*/*`` are delivered the
  same way, to the node's sensor rings (:data:`agents.node.SENSOR_RING_SAMPLES` per tile);
- the liveliness tokens of every robot are present from the start; with general cells,
  each robot's sensor (of the scenario) answers the node's query for it;
- the node's control ticks run at its control rate on the arrival clock, from the first
  arrival: each takes what waits in the rings, decides, re-scopes its subscriptions and
  puts its command and, on its schedule, its status (recorded by the session, delivered to
  no one: nothing in the replay subscribes to them).

Zenoh is left out: what is timed is the node's Python, in CPU time of this thread
(``time.thread_time``, so other load on the machine does not inflate it), split by the
node's own steps: per taken sample its decoding (``decode``) and the rest of taking it
into the pose book (``book``), per tick taking the sensor states (``sensors``: decoding
and the sensor book), the decision (:meth:`agents.core.AgentCore.decide`), the
publishing (the command, status and own sensor state, encoded and put) and the rest of
the tick (the pose view, re-scoping, the node's glue). :func:`profile_agent` runs the
same replay under cProfile, on during the ticks only.

:func:`save_window` keeps a run's replay inputs in its folder (the window's samples and
the replayed robot), so that ``bench/bench_tick.py`` can replay the same inputs on two
trees of the code side by side (:func:`replay_saved`).
"""

from __future__ import annotations

import cProfile
import logging
import pstats
import time
from collections import defaultdict
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import msgpack

#: The file in a run folder that holds its replay inputs (:func:`save_window`).
WINDOW_FILE = "replay-window.msgpack"
#: How many functions of largest own time :func:`profile_agent` returns.
PROFILE_ROWS = 15


@dataclass(frozen=True)
class ProfileRow:
    """A function under cProfile: its own time in % of the profiled total, its calls."""

    function: str
    own_pct: float
    calls: int


@dataclass(frozen=True)
class ReplayCpu:
    """The replayed costs in % of one core: taking the samples, the rest of the ticks."""

    taken: float
    ticks: float


@dataclass(frozen=True)
class ReplayCost:
    """What one agent's node did and cost, replayed (see the module docstring).

    Per second of arrival time (first to last sample): samples delivered to its rings,
    taken by its ticks and superseded (as the node counted them: the gaps in a tile's frame
    numbers), ticks, statuses put. ``decode_us`` and ``book_us`` per taken sample,
    microseconds; ``sensors_ms``, ``decide_ms``, ``publish_ms`` and ``other_ms`` per tick,
    milliseconds (``sensors_ms``: taking the sensor states, general cells only).
    ``robot`` and ``top_own_time`` are set by the caller (:func:`profile_agent`).
    """

    delivered_per_s: float
    taken_per_s: float
    superseded_per_s: float
    ticks_per_s: float
    statuses_per_s: float
    decode_us: float
    book_us: float
    decide_ms: float
    publish_ms: float
    other_ms: float
    cpu_pct: ReplayCpu
    sensors_ms: float = 0.0
    robot: int | None = None
    top_own_time: list[ProfileRow] = field(default_factory=list)

    @property
    def sample_us(self) -> float:
        """The cost of one taken pose sample, microseconds."""
        return self.decode_us + self.book_us

    @property
    def tick_ms(self) -> float:
        """The cost of one tick besides its pose samples, milliseconds."""
        return self.sensors_ms + self.decide_ms + self.publish_ms + self.other_ms

    @property
    def split_ms(self) -> dict[str, float]:
        """CPU per tick by where it goes, milliseconds: intake, decision, publish, rest.

        ``intake`` is the pose samples taken per tick (decode + pose book) and the sensor
        states taken.
        """
        per_tick = self.taken_per_s / self.ticks_per_s if self.ticks_per_s else 0.0
        intake = per_tick * self.sample_us / 1e3 + self.sensors_ms
        return {
            "intake": intake,
            "decision": self.decide_ms,
            "publish": self.publish_ms,
            "rest": self.other_ms,
        }


class NodeReplay:
    """One agent's node on a fake session (see the module docstring).

    Parameters
    ----------
    config : AgentConfig
    robots : int
        Robots 0 .. robots - 1 hold their liveliness token.
    sensors : sequence of Sensor, optional
        Robot -> its sensor, answered to the node's queries (general cells).
    start_s : float
        The node's clock at its creation (the first arrival).
    timed : bool
        Wrap the node's steps to time them (off under cProfile).

    Attributes: ``session`` (the fake session: ``puts`` holds what the node put) and
    ``node`` (the :class:`~agents.node.AgentNode`).
    """

    def __init__(
        self, config, robots: int, sensors: Sequence | None, start_s: float, timed: bool = True
    ) -> None:
        from agents.node import SENSOR_RING_SAMPLES, AgentNode
        from anicov.wire import (
            PoseFrame,
            SensorState,
            TileGrid,
            alive_key,
            pose_wildcard,
            sensor_key,
            sensor_robot_wildcard,
            sensor_wildcard,
            status_key,
        )
        from anicov.wire.fake import FakeSession

        class ReplaySession(FakeSession):
            def put(self, key: str, payload: bytes, **_options) -> None:
                self.puts.append((str(key), payload))  # no one here subscribes to it

        swarm, depth = config.swarm, config.pose_queue_frames
        every_sensor = sensor_wildcard(swarm)
        every_tile, tiles = (
            pose_wildcard(swarm),
            len(TileGrid.from_region(config.region, config.tile_size_m).all_tiles()),
        )

        def ring_capacity(key: str) -> int | None:  # agents.node.AgentNode._scope's rings
            if key == every_tile:
                return depth * tiles
            if "/poses/" in key:
                return depth
            if key == every_sensor:
                return SENSOR_RING_SAMPLES * tiles
            return SENSOR_RING_SAMPLES if "/sensor/" in key else None

        self.session = ReplaySession(ring_capacity=ring_capacity)
        for robot in range(robots):
            self.session.set_alive(alive_key(swarm, robot), True)
        for robot, sensor in enumerate(sensors or ()):
            state = SensorState(
                robot=robot,
                seq=0,
                stamp_s=0.0,
                a=sensor.a,
                b=sensor.b,
                c=sensor.c,
                theta_rad=sensor.theta,
                mount="world",
            )
            self.session.answer(
                sensor_robot_wildcard(swarm, robot), sensor_key(swarm, 0, 0, robot), state.encode()
            )
        self.status_key = status_key(swarm, config.robot)
        self.now_s = start_s
        logger = logging.getLogger("bench.replay")
        logger.setLevel(logging.ERROR)
        self.node = node = AgentNode(self.session, config, logger, clock=lambda: self.now_s)
        self.spent: dict[str, float] = defaultdict(float)
        if not timed:
            return
        self._time(node, "_take_poses", "take")
        self._time(node, "_take_sensors", "sensors")
        self._time(node._core, "decide", "decide")
        self._time(node, "_publish", "publish")
        self._time(node, "_publish_sensor", "publish")
        decode = node.drops.decode

        def timed_decode(message_type, payload, source):
            if message_type is not PoseFrame:
                return decode(message_type, payload, source)
            t0 = time.thread_time()
            try:
                return decode(message_type, payload, source)
            finally:
                self.spent["decode"] += time.thread_time() - t0

        node.drops.decode = timed_decode

    def _time(self, owner, name: str, part: str) -> None:
        """Count the thread CPU time of ``owner.name(...)`` as ``part``.

        The node's own method, wrapped on this instance (an AttributeError if the node has
        no such step).
        """
        inner = getattr(owner, name)

        def timed(*args, **kwargs):
            t0 = time.thread_time()
            try:
                return inner(*args, **kwargs)
            finally:
                self.spent[part] += time.thread_time() - t0

        setattr(owner, name, timed)

    def run(self, poses: list, around_tick: Callable | None = None) -> ReplayCost:
        """Deliver ``poses`` ``(arrival s, key, payload)`` in order, ticking on schedule.

        ``poses`` may hold sensor states too (delivered alike; not counted as delivered
        pose samples). ``around_tick(tick, now_s)``, if given, makes each tick call.
        """
        node, session = self.node, self.session
        period_s = node.control_period_s
        next_tick_s = poses[0][0]
        ticks = delivered = 0
        for t, key, payload in poses:
            while t >= next_tick_s:
                self.now_s = next_tick_s
                t0 = time.thread_time()
                if around_tick is None:
                    node.tick(next_tick_s)
                else:
                    around_tick(node.tick, next_tick_s)
                self.spent["tick"] += time.thread_time() - t0
                ticks += 1
                next_tick_s += period_s
            reached = session.deliver(key, payload)
            if "/poses/" in key:
                delivered += reached
        duration_s = poses[-1][0] - poses[0][0]
        received, _ = node.inbound.snapshot()
        taken = received.get("poses", 0)
        statuses = len(session.puts_on(self.status_key))
        spent = self.spent
        book_s = spent["take"] - spent["decode"]
        rest_s = (
            spent["tick"] - spent["take"] - spent["sensors"] - spent["decide"] - spent["publish"]
        )
        per_sample, per_tick = 1e6 / max(taken, 1), 1e3 / max(ticks, 1)
        return ReplayCost(
            delivered_per_s=delivered / duration_s,
            taken_per_s=taken / duration_s,
            superseded_per_s=received.get("poses_superseded", 0) / duration_s,
            ticks_per_s=ticks / duration_s,
            statuses_per_s=statuses / duration_s,
            decode_us=per_sample * spent["decode"],
            book_us=per_sample * book_s,
            decide_ms=per_tick * spent["decide"],
            publish_ms=per_tick * spent["publish"],
            other_ms=per_tick * rest_s,
            sensors_ms=per_tick * spent["sensors"],
            cpu_pct=ReplayCpu(
                100 * spent["take"] / duration_s, 100 * (spent["tick"] - spent["take"]) / duration_s
            ),
        )


def replay_agent(
    config_path: Path, poses: list, robots: int, sensors: Sequence | None = None
) -> ReplayCost:
    """The agent of ``config_path`` (its launcher-written config) replayed on ``poses``.

    ``poses``: ``(arrival time s, key, payload)`` in arrival order, the capture of every
    tile. Replayed with ``robots`` alive and, for general cells, ``sensors`` (robot -> its
    :class:`~anicov.geometry.Sensor`) known on request; see the module docstring.
    """
    from agents.config import load_agent_config

    config = load_agent_config(config_path)
    return NodeReplay(config, robots, sensors if config.general else None, poses[0][0]).run(poses)


def profile_agent(
    config_path: Path, poses: list, robots: int, sensors: Sequence | None = None
) -> list[ProfileRow]:
    """:func:`replay_agent` under cProfile (on during the ticks).

    Returns the :data:`PROFILE_ROWS` functions of largest own time.
    """
    from agents.config import load_agent_config

    config = load_agent_config(config_path)
    profiler = cProfile.Profile()

    def profiled(tick, now_s):
        profiler.enable()
        try:
            tick(now_s)
        finally:
            profiler.disable()

    NodeReplay(config, robots, sensors if config.general else None, poses[0][0], timed=False).run(
        poses, profiled
    )
    stats = pstats.Stats(profiler)
    total = sum(row[2] for row in stats.stats.values()) or 1.0
    rows = sorted(stats.stats.items(), key=lambda kv: -kv[1][2])[:PROFILE_ROWS]
    return [
        ProfileRow(f"{Path(file).name}:{line}({name})", 100 * row[2] / total, row[1])
        for (file, line, name), row in rows
    ]


def save_window(folder: Path, robot: int, robots: int, window: list, sensors: Sequence) -> Path:
    """Keep the replay inputs of robot ``robot`` of a run in ``folder`` / :data:`WINDOW_FILE`.

    ``window``: the samples :func:`replay_agent` is given, ``(arrival s, key, payload)``;
    ``robots`` alive; ``sensors``: the scenario's sensor of each robot (general cells).
    The agent's config stays where the launcher wrote it (``config/``). Returns the path.
    """
    body = {
        "robot": robot,
        "robots": robots,
        "sensors": [[s.a, s.b, s.c, s.theta] for s in sensors],
        "samples": [list(sample) for sample in window],
    }
    path = folder / WINDOW_FILE
    path.write_bytes(msgpack.packb(body, use_bin_type=True))
    return path


def load_window(folder: Path) -> tuple[int, int, list, list]:
    """What :func:`save_window` kept: ``(robot, robots, window, sensors)``."""
    from anicov.geometry import Sensor

    body = msgpack.unpackb((folder / WINDOW_FILE).read_bytes(), raw=False)
    window = [(t, key, payload) for t, key, payload in body["samples"]]
    return body["robot"], body["robots"], window, [Sensor(*s) for s in body["sensors"]]


def replay_saved(folder: Path, config_name: str) -> ReplayCost:
    """:func:`replay_agent` on the inputs :func:`save_window` kept in the run ``folder``.

    ``config_name``: the file name of the replayed agent's config in ``folder / "config"``.
    """
    robot, robots, window, sensors = load_window(folder)
    cost = replay_agent(folder / "config" / config_name, window, robots, sensors)
    return replace(cost, robot=robot)
