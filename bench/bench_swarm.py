"""Benchmark of the system: N agent processes, the tracker at 30 Hz, on this machine.

For each swarm size N the benchmark runs the real processes through the launcher's
Python API (:class:`deploy.launcher.Launcher`, exactly what ``anicov run`` does: recorder,
N agents, tracker, world, each a separate OS process, and the report at the end) on a
generated scenario at a FIXED robot density: the region is a square of area
``N / density`` (10 x 10 m for 60 robots at 0.6 robots/m^2), the pose tiles have a fixed
side, robots start at seeded uniform random positions over the whole region, single
integrators, uniform density, tracker noise off, ``time_scale = 1``, the agents at
``--control-rate`` (default 12 Hz: the target is >= 10 Hz, and at 20 Hz this 2-core
machine saturates at N = 60) with the status rate and pose queue of the scenario defaults
(statuses at 5 Hz and on every change of neighbours or flags; one pose frame kept per
tile).

An agent takes its poses at its control ticks (:mod:`agents.node`): each pose-tile
subscription is a Zenoh ring of ``pose_queue_frames`` samples (one by default), filled by
Zenoh's threads without Python; each tick takes what waits there (so at most one sample
per tile per tick), decodes it into the pose book and counts the frames the ring
overwrote unseen as superseded.

The benchmark process hosts the Zenoh router itself (a router-mode session on a free
loopback port, as the launcher would) and runs the launcher in a child process pointed at
it (``connect``), so the measuring process holds nothing but the router and three
subscribers, ``anicov/{swarm}/poses/*/*``, ``cmd/*`` and ``status/*``. Unlike the
system's processes these are callbacks, on purpose: each only stamps the sample's arrival
time and stores it, which a ring drained later could not do.

A few agents per run (``--listen-all``, robots 0, 1, ...) get ``listen_all_tiles = true``
in their config: they subscribe to every pose tile, the unscoped alternative, side by
side with the scoped agents of the same run. They are reported apart.

What is measured, over a fixed window of wall time after a warm-up (both counted from the
first pose frame the benchmark receives, i.e. from the world's start):

- control rate of an agent: its commands received on ``cmd/{i}`` in the window / window;
- frame-to-command latency: for each command of the window, ``t_cmd - t_frame``, where
  ``t_cmd`` is when the benchmark received the command and ``t_frame`` when it received
  the pose tile that carried that robot in the frame with exposure ``pose_stamp_s`` (the
  frame the command was computed from). Both are ``time.monotonic()`` in this process,
  taken first thing in the Zenoh callback, so no sim/wall clock mix: the latency is
  "tracker publish -> command delivered" up to the difference between the router's two
  deliveries of that tile (to the agent and to the benchmark, both via the same router on
  loopback). It includes the wait for the agent's next control tick (up to one period);
- CPU (% of one core, utime + stime from ``/proc/PID/stat`` over the window) and memory
  (``VmRSS`` from ``/proc/PID/status`` at the end of the window; also PSS from
  ``/proc/PID/smaps_rollup``, which shares the library pages among the processes that map
  them) of every agent process, found by its command line (its config file in the run
  folder); the same for the world, tracker, recorder, launcher and this process; the CPU of
  each agent's threads by thread name (where the time goes: main thread = control ticks,
  i.e. taking and decoding the poses, deciding, publishing; Zenoh threads = transport,
  filling the rings, the rare liveliness callbacks);
- inbound traffic of an agent: the difference of the cumulative ``rx_messages`` /
  ``rx_bytes`` of its first and last status in the window, divided by the time between
  those two statuses' arrivals. The agent counts by channel: ``poses`` (samples taken at
  its ticks), ``poses_superseded`` (overwritten in a ring before a tick, from the gaps in
  the frame numbers) and ``alive``. Their sum, ``rx_msgs_per_s``, is every sample Zenoh
  delivered to the agent; ``rx_msgs_per_s_poses`` the pose samples delivered (taken +
  superseded) and ``rx_msgs_per_s_taken`` those it decoded (:data:`RX_FIGURES`; the same
  for ``rx_bytes_per_s``).

Besides the processes, load-independent figures:

- the tile model (:func:`scoping_model`): each agent's own core asked which tiles it
  needs at the converged configuration, for the run sizes and larger ones no machine
  here can run as processes (``--model-sizes``); times the camera rate, that is the pose
  traffic delivered to it when the pipeline keeps up;
- the replay (:func:`replay_agent`): at ``--profile-sizes``, the median-CPU scoped agent's
  code is fed the pose samples of the window as its rings would hold them (the newest of
  each tile it listens to, taken at each control tick), timed in thread CPU time and
  under cProfile: cost per taken sample and per tick;
- the demand estimate (:func:`demand`): those costs times the model's taken samples
  (tiles x min(camera rate, control rate)) and ticks, plus the rest of the measured CPU
  per delivered sample: the CPU the agents would need at full rate.

The machine is shared: before each run the benchmark waits (``--quiet``) for the other
load to drop, and it reports the CPU used outside the run during every window. A run whose
tracker stream fell below 95 % of the camera rate (or whose world clock fell behind) is
marked as behind: its figures measure an overloaded machine.

Targets (issue 3): at N = 60 every agent >= 10 Hz, p99 latency <= 100 ms, RSS <= 60 MB per
agent, and inbound traffic per agent that does not grow with N at fixed density.

Run from the repository root (4 to 7 minutes)::

    .venv/bin/python bench/bench_swarm.py

It prints the machine and a table, and writes ``bench/results/swarm.json`` and
``bench/results/swarm.md``.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import importlib.metadata
import json
import math
import os
import platform
import re
import signal
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace

import msgpack
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # run as a script from anywhere
    sys.path.insert(0, str(ROOT))

SENSOR = {"a": 2.0, "b": 1.0, "c": 1.0, "theta": -math.pi / 6}  # paper Sec. 5.2
#: ``--sensors random``: the ranges every robot's sensor is drawn from (m, m, rad).
RANDOM_SENSORS = {"a": (1.0, 3.0), "b": (0.5, 1.5), "theta_rad": (-math.pi / 2, math.pi / 2)}
CLOCK_TICKS_PER_S = os.sysconf("SC_CLK_TCK")
TARGET_N = 60
TARGET_RATE_HZ = 10.0
TARGET_P99_MS = 100.0
TARGET_RSS_MB = 60.0
# Traffic "does not grow with N": the median scoped traffic at any larger N at most this
# much above...
TRAFFIC_GROWTH_TOLERANCE = 0.25
# ...from the first N whose region is wider than an agent's neighbourhood (smaller grids
# clip the neighbourhoods at their edges, so the scoped traffic still grows up to there).
TRAFFIC_REFERENCE_N = 100
STOP_GRACE_S = 10.0  # wall seconds the run may take to end by itself after the window
QUIET_BUSY_PCT = 25.0  # a run starts once the machine's other load is below this...
QUIET_TIMEOUT_S = 45.0  # ...or after this long
#: An agent's inbound traffic figures: suffix of ``rx_msgs_per_s`` / ``rx_bytes_per_s`` ->
#: the status channels summed (None: every channel). Every channel is what Zenoh
#: delivered to the agent: the pose samples it took at its ticks (``poses``), those its
#: rings overwrote before a tick (``poses_superseded``, bytes at the size of the frame then
#: taken) and liveliness (``alive``); ``_poses`` is the pose samples delivered, ``_taken``
#: those the agent decoded.
RX_FIGURES = {"": None, "_poses": ("poses", "poses_superseded"), "_taken": ("poses",)}


# -- pure helpers --------------------------------------------------------------------------


def percentile(values, q: float) -> float:
    """The ``q``-th percentile (0-100, linear interpolation) of ``values``; NaN if empty."""
    data = np.asarray(list(values), dtype=float)
    return float(np.percentile(data, q)) if data.size else math.nan


def region_side_m(n: int, density_per_m2: float) -> float:
    """Side of the square holding ``n`` robots at ``density_per_m2`` robots per m^2."""
    if n < 1 or not density_per_m2 > 0:
        raise ValueError(f"n >= 1 and density > 0 expected, got {n}, {density_per_m2}")
    return math.sqrt(n / density_per_m2)


def scenario_toml(n: int, *, density_per_m2: float, tile_size_m: float, seed: int,
                  control_rate_hz: float, frame_rate_hz: float, max_time_s: float,
                  swarm: str, startup_timeout_s: float, sensors: str = "shared",
                  orientation: str = "fixed", agent_nice: int | None = None) -> str:
    """The scenario of one run (see the module docstring) as TOML text.

    ``sensors = "random"`` draws every robot's sensor from :data:`RANDOM_SENSORS` (general
    cells); ``orientation = "optimise"`` puts the sensors on turrets that the agents steer
    by the discrete law. ``agent_nice``: ``[run] agent_nice`` (None: the scenario default).
    """
    side = region_side_m(n, density_per_m2)
    spacing = 1 / math.sqrt(density_per_m2)
    if sensors == "random":
        ranges = [f"{k} = {list(v)!r}" for k, v in RANDOM_SENSORS.items()]
        sensor = "\n".join(["[random_sensors]", *ranges, f"seed = {seed}", ""])
    else:
        sensor = f"sensor = {{ {', '.join(f'{k} = {v!r}' for k, v in SENSOR.items())} }}\n"
    steering = ""
    if orientation == "optimise":
        steering = '\n[mount]\nkind = "turret"\nmax_sensor_rate_rad_s = 1.0\n'
    agent_orientation = f'orientation = "{orientation}"\n' if orientation != "fixed" else ""
    nice = "" if agent_nice is None else f"agent_nice = {agent_nice}\n"
    return f"""\
# Generated by bench/bench_swarm.py: {n} robots at {density_per_m2:g} robots/m^2.
name = "bench-swarm-{n}"
swarm = "{swarm}"
description = "swarm benchmark: {n} robots, fixed density, tiles of {tile_size_m:g} m"
region = [[0.0, 0.0], [{side!r}, 0.0], [{side!r}, {side!r}], [0.0, {side!r}]]
density = {{ kind = "uniform", value = 1.0 }}
{sensor}
[robots]
n = {n}
seed = {seed}
box_m = [[0.0, 0.0], [{side!r}, {side!r}]]
min_separation_m = {0.3 * spacing!r}

[dynamics]
model = "single_integrator"
radius_m = 0.05
{steering}
[agent]
law = "single_integrator"
gain_1_s = 1.0
control_rate_hz = {control_rate_hz!r}
pose_timeout_s = 0.5
converge_threshold_m = 0.01
{agent_orientation}
[tracker]
frame_rate_hz = {frame_rate_hz!r}
noise = false
tile_size_m = {tile_size_m!r}

[world]
physics_rate_hz = 100.0

[run]
time_scale = 1.0
max_time_s = {max_time_s!r}
stop_when_converged = false
startup_timeout_s = {startup_timeout_s!r}
{nice}"""


def parse_proc_stat(text: str) -> dict:
    """``/proc/PID/stat`` (or ``.../task/TID/stat``): CPU seconds and thread count.

    The command name (field 2) is in parentheses and may hold spaces or parentheses, so
    the fields are counted from the last ``)``.
    """
    rest = text[text.rindex(")") + 2:].split()
    # rest[0] is field 3 (state): utime is field 14, stime 15, num_threads 20.
    return {"cpu_s": (int(rest[11]) + int(rest[12])) / CLOCK_TICKS_PER_S,
            "threads": int(rest[17])}


def parse_proc_status(text: str) -> dict[str, float]:
    """The ``Vm*`` / ``Rss*`` lines of ``/proc/PID/status``, in MB (1e6 bytes)."""
    values = {}
    for line in text.splitlines():
        match = re.match(r"(Vm\w+|Rss\w+):\s+(\d+) kB", line)
        if match:
            values[match[1]] = int(match[2]) * 1024 / 1e6
    return values


def parse_smaps_rollup(text: str) -> float:
    """PSS of ``/proc/PID/smaps_rollup``, MB (1e6 bytes); NaN if absent."""
    match = re.search(r"^Pss:\s+(\d+) kB", text, re.MULTILINE)
    return int(match[1]) * 1024 / 1e6 if match else math.nan


def parse_cpu_line(text: str) -> tuple[float, float]:
    """``(busy, total)`` CPU seconds of all CPUs from ``/proc/stat`` (busy = not idle/iowait)."""
    for line in text.splitlines():
        if line.startswith("cpu "):
            ticks = [int(x) for x in line.split()[1:]]
            total = sum(ticks[:8])  # guest times are already in user / nice
            return (total - ticks[3] - ticks[4]) / CLOCK_TICKS_PER_S, total / CLOCK_TICKS_PER_S
    raise ValueError("no 'cpu' line in /proc/stat")


def classify(argv: list[str], folder: str) -> str | None:
    """Process name of a run (``agent-3``, ``world``, ...) from its command line, or None.

    Only processes whose command line names ``folder`` (the run folder) count.
    """
    if not any(folder in arg for arg in argv):
        return None
    if "--child-run" in argv:
        return "launcher"
    for module, name in (("sim_world", "world"), ("tracker", "tracker"),
                         ("deploy.recorder", "recorder"), ("viewer", "view")):
        if "-m" in argv and module in argv:
            return name
    if "agents" in argv and "--id" in argv:
        return f"agent-{int(argv[argv.index('--id') + 1])}"
    return None


def thread_group(comm: str, pid_comm: str) -> str:
    """Coarse thread class of an agent: ``main`` (control ticks: taking and decoding the
    poses, deciding, publishing) or the Zenoh pool name (transport, filling the rings).

    Zenoh names its runtime threads ``app-0``, ``rx-1``, ``net-0``... (digits stripped).
    """
    if comm == pid_comm:
        return "main"
    return re.sub(r"[-_]?\d+$", "", comm) or comm


def spread(values) -> dict:
    """Median, minimum and maximum of ``values`` (NaN when empty)."""
    data = [v for v in values if v is not None and not math.isnan(v)]
    if not data:
        return {"median": math.nan, "min": math.nan, "max": math.nan}
    return {"median": float(np.median(data)), "min": float(min(data)),
            "max": float(max(data))}


# -- what the benchmark process records ----------------------------------------------------


@dataclass
class Capture:
    """Samples of one run, each ``(receive time, key, payload)``; filled by Zenoh threads."""

    poses: list = field(default_factory=list)
    cmds: list = field(default_factory=list)
    status: list = field(default_factory=list)
    first_pose_s: float | None = None

    def subscribe(self, session, swarm: str) -> list:
        """Declare the three subscribers on ``session``; returns them."""
        from zenoh.handlers import Callback

        def store(into: list):
            def callback(sample) -> None:
                into.append((time.monotonic(), str(sample.key_expr), sample.payload.to_bytes()))
            return Callback(callback, indirect=False)

        def on_pose(sample) -> None:
            now = time.monotonic()
            if self.first_pose_s is None:
                self.first_pose_s = now
            self.poses.append((now, str(sample.key_expr), sample.payload.to_bytes()))

        return [
            session.declare_subscriber(f"anicov/{swarm}/poses/*/*",
                                       Callback(on_pose, indirect=False)),
            session.declare_subscriber(f"anicov/{swarm}/cmd/*", store(self.cmds)),
            session.declare_subscriber(f"anicov/{swarm}/status/*", store(self.status)),
        ]


def frame_times(poses: list) -> tuple[dict, dict]:
    """From the pose samples: ``(stamp, robot) -> receive time`` and ``stamp -> seq``."""
    seen: dict[tuple[float, int], float] = {}
    seqs: dict[float, int] = {}
    for t, _key, payload in poses:
        body = msgpack.unpackb(payload)
        stamp = body["stamp_s"]
        seqs[stamp] = body["seq"]
        for robot in body["ids"]:
            seen.setdefault((stamp, robot), t)
    return seen, seqs


def agent_figures(capture: Capture, start_s: float, end_s: float) -> dict[int, dict]:
    """Rate, latencies and inbound traffic of every robot over ``[start_s, end_s)``.

    The traffic is what the agent counted itself (its statuses' cumulative
    ``rx_messages`` / ``rx_bytes``), per second between its first and last status of the
    window: ``rx_msgs_per_s`` and ``rx_bytes_per_s`` and the same with the suffixes of
    :data:`RX_FIGURES` (messages/s, bytes/s).
    """
    seen, _ = frame_times(capture.poses)
    window_s = end_s - start_s
    out: dict[int, dict] = defaultdict(lambda: {"commands": 0, "latency_ms": [],
                                                 "unmatched": 0})
    for t, _key, payload in capture.cmds:
        if not start_s <= t < end_s:
            continue
        body = msgpack.unpackb(payload)
        robot = body["robot"]
        entry = out[robot]
        entry["commands"] += 1
        t_frame = seen.get((body["pose_stamp_s"], robot))
        if t_frame is None:
            entry["unmatched"] += 1
        else:
            entry["latency_ms"].append(1000 * (t - t_frame))
    statuses: dict[int, list] = defaultdict(list)
    for t, _key, payload in capture.status:
        if start_s <= t < end_s:
            body = msgpack.unpackb(payload)
            statuses[body["robot"]].append((t, body.get("rx_messages", {}),
                                            body.get("rx_bytes", {})))
    for robot, history in statuses.items():
        entry = out[robot]
        (t0, m0, b0), (t1, m1, b1) = history[0], history[-1]
        dt = t1 - t0
        for name, first, last in (("rx_msgs_per_s", m0, m1), ("rx_bytes_per_s", b0, b1)):
            for suffix, channels in RX_FIGURES.items():
                delta = sum(last.get(c, 0) - first.get(c, 0)
                            for c in (channels or first.keys() | last.keys()))
                entry[name + suffix] = delta / dt if dt > 0 else math.nan
    for entry in out.values():
        entry["rate_hz"] = entry["commands"] / window_s
    return dict(out)


def tracker_figures(capture: Capture, start_s: float, end_s: float) -> dict:
    """Frames per second received, and simulated seconds per wall second, in the window."""
    stamps = sorted({(t, msgpack.unpackb(p)["stamp_s"]) for t, _, p in capture.poses
                     if start_s <= t < end_s}, key=lambda x: x[1])
    by_stamp: dict[float, float] = {}
    for t, stamp in stamps:
        by_stamp.setdefault(stamp, t)
    if len(by_stamp) < 2:
        return {"frames_per_s": math.nan, "sim_per_wall": math.nan, "tiles": 0}
    pairs = sorted(by_stamp.items())
    (s0, t0), (s1, t1) = pairs[0], pairs[-1]
    tiles = {key for t, key, _ in capture.poses if start_s <= t < end_s}
    return {"frames_per_s": len(pairs) / (end_s - start_s),
            "sim_per_wall": (s1 - s0) / (t1 - t0) if t1 > t0 else math.nan,
            "tiles": len(tiles)}


def scoping_model(scenario, frames: int = 3, lloyd_steps: int = 30, max_agents: int = 60,
                  seed: int = 0) -> dict:
    """Which tiles the agents ask for, from their own cores fed whole camera frames (pure).

    The robots are first moved by ``lloyd_steps`` centralized Lloyd steps from their start
    (near the configuration the swarm converges to; with general cells, the exact Lloyd
    steps of robot 0's sensor stand in for that configuration, and every agent knows every
    sensor). Then each agent's
    :class:`~agents.core.AgentCore` (with the config the launcher writes for it) gets
    ``frames`` camera frames of every tile; after its radius has adapted, the tiles of its
    decision are what it subscribes to. At most ``max_agents`` agents (seeded choice) are
    asked. No processes and no clock: the traffic an agent needs at this density,
    whatever the load of the machine. Frames per second times these counts (and the
    tiles' payload sizes) is its inbound pose traffic.
    """
    import logging

    from agents.config import parse_agent_config
    from agents.core import AgentCore
    from agents.poses import PoseBook
    from agents.sensors import SensorBook
    from anicov.geometry import lloyd_step
    from anicov.wire import DropCounter, PoseFrame, SensorState, TileGrid
    from deploy import process_configs

    logger = logging.getLogger("bench.model")
    logger.setLevel(logging.ERROR)
    grid = TileGrid.from_region(scenario.region, process_configs.tile_size_m(scenario))
    xy = scenario.robots.xy_m
    for _ in range(lloyd_steps):
        xy, _ = lloyd_step(scenario.sensors[0], scenario.region, xy, scenario.density)
    owner = grid.tiles_of(xy)

    def frame(tile, seq):
        mine = np.flatnonzero(np.all(owner == tile, axis=1))
        return PoseFrame(stamp_s=seq / scenario.camera.frame_rate_hz, seq=seq, tile=tile,
                         ids=mine.tolist(), x_m=xy[mine, 0].tolist(),
                         y_m=xy[mine, 1].tolist(), theta_rad=[0.0] * len(mine))

    size = {tile: len(frame(tile, 0).encode()) for tile in grid.all_tiles()}
    counts, sizes = [], []
    robots = range(scenario.n) if scenario.n <= max_agents else sorted(
        np.random.default_rng(seed).choice(scenario.n, max_agents, replace=False).tolist())
    for robot in robots:
        config = parse_agent_config(process_configs.agent_config(scenario, robot, "model"))
        book = PoseBook(robot, config.region, grid, config.region_tolerance_m,
                        config.max_frame_lag, config.pose_timeout_s, DropCounter(logger), logger)
        core = AgentCore(config, grid, logger)
        sensors = SensorBook(robot)
        for other, sensor in enumerate(scenario.sensors):
            book.set_alive(other, True)
            sensors.add(SensorState(robot=other, seq=0, stamp_s=0.0, a=sensor.a, b=sensor.b,
                                    c=sensor.c, theta_rad=sensor.theta, mount="world"))
        for seq in range(frames):
            for tile in grid.all_tiles():
                book.add(tile, frame(tile, seq), 0.0)
            decision = core.decide(book.view(), 0.0, sensors)
        tiles = grid.all_tiles() if decision.tiles is None else sorted(decision.tiles)
        counts.append(len(tiles))
        sizes.append(sum(size[tile] for tile in tiles))
    return {"n": scenario.n, "tiles": len(size), "agents_asked": len(counts),
            "scoped_tiles": counts, "scoped_bytes_per_frame": sizes,
            "all_bytes_per_frame": sum(size.values())}


# -- where an agent's time goes: its own code replayed on what it received -----------------


def replay_agent(config_path: Path, poses: list, robots: int, profile: bool = False) -> dict:
    """Feed the pose samples of a run through one agent's own code, as its node takes them.

    ``poses`` are ``(arrival time s, key, payload)`` in arrival order (the benchmark's
    capture of every tile). As in :class:`agents.node.AgentNode`, a sample reaches the agent
    only if it is subscribed to its tile, and goes into that subscription's ring:
    ``pose_queue_frames`` samples for a tile's own subscription, that many times the
    number of tiles for the every-tile one (before the agent is scoped). A sample that
    arrives at a full ring overwrites its oldest one, which is superseded: never decoded.
    The control ticks run at the config's control rate on the arrival clock, from the
    first arrival. Each takes what waits in the rings, oldest first (with the default one
    frame per tile: the newest sample of each tile since the previous tick), decodes it and
    adds it to the pose book at the tick's time; then decides; then re-scopes (a new
    subscription starts empty, a dropped one loses what waited in it); then encodes the
    command and, on the node's schedule, the status: ``status_rate_hz`` and on every tick
    where the neighbours, ``certified``, ``converged`` or ``stale`` changed.

    Zenoh is left out: what is timed is the Python work per taken sample (decode + book)
    and per tick (view + decision, encoding), in CPU time of this thread
    (``time.thread_time``), so other load on the machine does not inflate it. With
    ``profile`` the replay runs under cProfile and the functions with the largest own time
    are returned instead.

    Returns
    -------
    dict
        Per second of arrival time (first to last sample): ``delivered_per_s`` (samples
        that reached a ring), ``taken_per_s``, ``superseded_per_s``, ``ticks_per_s`` and
        ``statuses_per_s``; ``decode_us`` and ``book_us`` per taken sample,
        microseconds; ``decide_ms`` and ``encode_ms`` per tick, milliseconds (encoding:
        the command every tick, the status when due); ``cpu_pct``: ``taken`` and
        ``ticks``, those costs in % of one core. With ``profile``: ``top_own_time``, the
        15 functions of largest own time (``function``, ``own_pct`` of the profiled
        total, ``calls``).
    """
    import cProfile
    import logging
    import pstats
    from collections import deque

    from agents.config import load_agent_config
    from agents.core import AgentCore
    from agents.poses import PoseBook
    from anicov.wire import (
        LAW_SINGLE_INTEGRATOR,
        Command,
        DropCounter,
        PoseFrame,
        Status,
        TileGrid,
        tile_of_key,
    )

    config = load_agent_config(config_path)
    logger = logging.getLogger("bench.replay")
    logger.setLevel(logging.ERROR)
    grid = TileGrid.from_region(config.region, config.tile_size_m)
    drops = DropCounter(logger)
    book = PoseBook(config.robot, config.region, grid, config.region_tolerance_m,
                    config.max_frame_lag, config.pose_timeout_s / config.time_scale, drops,
                    logger)
    core = AgentCore(config, grid, logger)
    for robot in range(robots):
        book.set_alive(robot, True)
    period_s = 1 / (config.control_rate_hz * config.time_scale)
    status_period_s = 1 / (config.status_rate_hz * config.time_scale)
    depth, every_tile = config.pose_queue_frames, config.pose_queue_frames * len(
        grid.all_tiles())
    pair = ("vx_m_s", "vy_m_s") if config.law.kind == LAW_SINGLE_INTEGRATOR \
        else ("v_m_s", "omega_rad_s")
    clock = time.thread_time
    spent = defaultdict(float)
    counts = defaultdict(int)  # samples and ticks; payload bytes as *_bytes
    # Subscription -> its ring of (tile, key, payload); key None: the every-tile one.
    rings: dict = {None: deque(maxlen=every_tile)}
    tile_of: dict[str, tuple[int, int]] = {}  # key -> tile: Zenoh's routing, not timed
    next_tick_s = next_status_s = poses[0][0]
    last_flags = None

    def scope(tiles) -> None:
        wanted = {None} if tiles is None else set(tiles)
        for tile in rings.keys() - wanted:
            del rings[tile]
        for tile in wanted - rings.keys():
            rings[tile] = deque(maxlen=every_tile if tile is None else depth)

    def publish(decision, now_s: float) -> None:
        nonlocal next_status_s, last_flags
        Command(robot=config.robot, seq=counts["tick"],
                stamp_s=decision.pose_stamp_s + decision.pose_age_s,
                pose_stamp_s=decision.pose_stamp_s, law=config.law.kind,
                **dict(zip(pair, decision.controls, strict=True))).encode()
        cell = decision.cell
        flags = (tuple(cell.neighbours.tolist()), decision.certified, decision.converged,
                 decision.stale)
        changed, last_flags = flags != last_flags, flags
        # The node's schedule: half a period of slack, restarted from now after a stall.
        due = now_s >= next_status_s - 0.5 * period_s
        if not (due or changed):
            return
        if due:
            next_status_s += status_period_s
            if next_status_s < now_s:
                next_status_s = now_s + status_period_s
        centroid = cell.centroid_m if np.all(np.isfinite(cell.centroid_m)) \
            else decision.position_m
        Status(robot=config.robot, seq=counts["status"], stamp_s=decision.pose_stamp_s,
               position=decision.position_m, centroid=centroid, mass=cell.mass,
               cost=cell.cost, cell=cell.cell_m, neighbours=cell.neighbours,
               certified=decision.certified, converged=decision.converged,
               stale=decision.stale, drops=drops.snapshot(), rate_hz=config.control_rate_hz,
               rx_messages={"poses": counts["taken"], "alive": robots,
                            "poses_superseded": counts["superseded"]},
               rx_bytes={"poses": counts["taken_bytes"], "alive": 0,
                         "poses_superseded": counts["superseded_bytes"]}).encode()
        counts["status"] += 1

    def tick(now_s: float) -> None:
        for ring in rings.values():
            while ring:
                tile, key, payload = ring.popleft()
                t0 = clock()
                frame = drops.decode(PoseFrame, payload, key)
                t1 = clock()
                if frame is not None:
                    book.add(tile, frame, now_s)
                spent["book"] += clock() - t1
                spent["decode"] += t1 - t0
                counts["taken"] += 1
                counts["taken_bytes"] += len(payload)
        t0 = clock()
        decision = core.decide(book.view(), now_s)
        t1 = clock()
        if decision.position_m is not None:
            publish(decision, now_s)
        spent["decide"] += t1 - t0
        spent["encode"] += clock() - t1
        counts["tick"] += 1
        scope(decision.tiles)

    profiler = cProfile.Profile() if profile else None
    if profiler is not None:
        profiler.enable()
    for t, key, payload in poses:
        while t >= next_tick_s:
            tick(next_tick_s)
            next_tick_s += period_s
        tile = tile_of.get(key)
        if tile is None:
            tile = tile_of[key] = tile_of_key(key, config.swarm)
        ring = rings.get(None if None in rings else tile)
        if ring is None:
            continue
        if len(ring) == ring.maxlen:
            counts["superseded"] += 1
            counts["superseded_bytes"] += len(ring[0][2])
        ring.append((tile, key, payload))
        counts["delivered"] += 1
    if profiler is not None:
        profiler.disable()
        stats = pstats.Stats(profiler)
        total = sum(row[2] for row in stats.stats.values())
        rows = sorted(stats.stats.items(), key=lambda kv: -kv[1][2])[:15]
        return {"top_own_time": [
            {"function": f"{Path(file).name}:{line}({name})", "own_pct": 100 * row[2] / total,
             "calls": row[1]} for (file, line, name), row in rows]}
    duration_s = poses[-1][0] - poses[0][0]
    taken, ticks = max(counts["taken"], 1), max(counts["tick"], 1)
    return {
        **{f"{name}_per_s": counts[count] / duration_s for name, count in (
            ("delivered", "delivered"), ("taken", "taken"), ("superseded", "superseded"),
            ("ticks", "tick"), ("statuses", "status"))},
        "decode_us": 1e6 * spent["decode"] / taken, "book_us": 1e6 * spent["book"] / taken,
        "decide_ms": 1e3 * spent["decide"] / ticks, "encode_ms": 1e3 * spent["encode"] / ticks,
        "cpu_pct": {
            "taken": 100 * (spent["decode"] + spent["book"]) / duration_s,
            "ticks": 100 * (spent["decide"] + spent["encode"]) / duration_s,
        },
    }


def healthy(stream: dict, frame_rate_hz: float) -> bool:
    """Whether the pose pipeline kept up: the camera rate and the world's clock within 5 %."""
    return stream["frames_per_s"] >= 0.95 * frame_rate_hz and stream["sim_per_wall"] >= 0.95


# -- /proc ---------------------------------------------------------------------------------


def find_processes(folder: Path) -> dict[str, int]:
    """Name -> pid of the processes of the run in ``folder`` (by their command lines)."""
    found = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            argv = (entry / "cmdline").read_bytes().decode(errors="replace").split("\0")
        except OSError:
            continue
        name = classify([a for a in argv if a], str(folder))
        if name is not None:
            found[name] = int(entry.name)
    return found


def cpu_snapshot(pids: dict[str, int]) -> dict[str, dict]:
    """Per process: CPU seconds so far, and per thread group of its threads."""
    snap = {}
    for name, pid in pids.items():
        try:
            total = parse_proc_stat(Path(f"/proc/{pid}/stat").read_text())["cpu_s"]
            pid_comm = Path(f"/proc/{pid}/comm").read_text().strip()
            groups: dict[str, float] = defaultdict(float)
            for task in Path(f"/proc/{pid}/task").iterdir():
                try:
                    comm = (task / "comm").read_text().strip()
                    cpu = parse_proc_stat((task / "stat").read_text())["cpu_s"]
                except OSError:
                    continue
                groups[thread_group(comm, pid_comm) if task.name != str(pid) else "main"] += cpu
        except OSError:
            continue
        snap[name] = {"cpu_s": total, "threads": dict(groups), "t": time.monotonic()}
    return snap


def memory_snapshot(pids: dict[str, int]) -> dict[str, dict]:
    """Per process: RSS, peak RSS and PSS, MB."""
    snap = {}
    for name, pid in pids.items():
        try:
            status = parse_proc_status(Path(f"/proc/{pid}/status").read_text())
            try:
                pss = parse_smaps_rollup(Path(f"/proc/{pid}/smaps_rollup").read_text())
            except OSError:
                pss = math.nan
        except OSError:
            continue
        snap[name] = {"rss_mb": status.get("VmRSS", math.nan),
                      "peak_rss_mb": status.get("VmHWM", math.nan),
                      "anon_mb": status.get("RssAnon", math.nan), "pss_mb": pss}
    return snap


def cpu_percent(before: dict, after: dict) -> dict[str, dict]:
    """CPU % of one core per process, and per thread group, between two snapshots."""
    out = {}
    for name, first in before.items():
        last = after.get(name)
        if last is None:
            continue
        dt = last["t"] - first["t"]
        out[name] = {
            "cpu_pct": 100 * (last["cpu_s"] - first["cpu_s"]) / dt,
            "threads_pct": {g: 100 * (last["threads"].get(g, 0.0) - c) / dt
                            for g, c in first["threads"].items()},
        }
    return out


# -- one run -------------------------------------------------------------------------------


def launch_child(folder: Path, endpoint: str, listen_all: list[int], with_report: bool,
                 view_port: int | None = None) -> int:
    """The launcher half (runs in the child process): configs, then ``Launcher.execute``.

    Exactly ``anicov run SCENARIO --out FOLDER --connect ENDPOINT --no-progress``, except
    that agents ``listen_all`` get ``listen_all_tiles = true`` in their config and, unless
    ``with_report``, the report is not built at the end: its figures are not needed here,
    and building them from the recording takes up to a minute of CPU that the next run
    would compete with (``anicov report FOLDER`` builds them later from ``run.mcap``).
    ``view_port``: also the live view, as ``anicov run --view --view-port PORT``.
    """
    import logging

    from anicov.runtime import LOG_FORMAT
    from deploy import launcher as launcher_module
    from deploy.launcher import Launcher
    from deploy.progress import Progress
    from deploy.run_folder import RunFolder, agent_name
    from deploy.scenario import load_scenario

    try:  # die with the benchmark: SIGINT, so the launcher still stops its children
        import ctypes
        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGINT))
    except (AttributeError, OSError):
        pass
    scenario = load_scenario(folder / "bench-scenario.toml")
    run = RunFolder(folder)
    run.write_configs(scenario, scenario.swarm)
    for robot in listen_all:
        path = run.config(agent_name(robot))
        config = json.loads(path.read_text(encoding="utf-8"))
        config["listen_all_tiles"] = True
        path.write_text(json.dumps(config, indent=1) + "\n", encoding="utf-8")
    logging.basicConfig(level="INFO", format=LOG_FORMAT,
                        filename=str(run.log("launcher")))
    if not with_report:
        launcher_module.report = SimpleNamespace(
            build=lambda root: {"final_cost": math.nan, "converged": None})
    with run.log("progress").open("w", encoding="utf-8") as stream:
        return Launcher(scenario, run, scenario.swarm, [endpoint],
                        Progress(stream, False), view_port=view_port).execute()


@dataclass
class RunSettings:
    density_per_m2: float
    tile_size_m: float
    control_rate_hz: float
    frame_rate_hz: float
    warmup_s: float
    window_s: float
    listen_all: int
    seed: int
    startup_timeout_s: float
    report: bool = False
    profile_sizes: tuple[int, ...] = (10, TARGET_N)
    quiet_busy_pct: float = QUIET_BUSY_PCT
    quiet_timeout_s: float = QUIET_TIMEOUT_S
    agent_nice: int | None = None
    router_drop_wait_us: int | None = None
    router: str = "embedded"
    sensors: str = "shared"
    orientation: str = "fixed"
    view: bool = False


def wait_for_quiet(max_busy_pct: float, timeout_s: float, sample_s: float = 3.0) -> float:
    """Wait until the machine's CPU use (all processes) over ``sample_s`` is below
    ``max_busy_pct`` (% of one core), at most ``timeout_s``; returns the last sample."""
    deadline = time.monotonic() + timeout_s
    while True:
        first = parse_cpu_line(Path("/proc/stat").read_text())
        time.sleep(sample_s)
        last = parse_cpu_line(Path("/proc/stat").read_text())
        busy_pct = 100 * (last[0] - first[0]) / sample_s
        if busy_pct < max_busy_pct or time.monotonic() >= deadline:
            return busy_pct


def scenario_of(n: int, settings: RunSettings, swarm: str = "bench") -> str:
    """The scenario text of the run of ``n`` robots."""
    return scenario_toml(n, density_per_m2=settings.density_per_m2,
                         tile_size_m=settings.tile_size_m, seed=settings.seed + n,
                         control_rate_hz=settings.control_rate_hz,
                         frame_rate_hz=settings.frame_rate_hz,
                         max_time_s=settings.warmup_s + settings.window_s + 2.0,
                         swarm=swarm, startup_timeout_s=settings.startup_timeout_s,
                         sensors=settings.sensors, orientation=settings.orientation,
                         agent_nice=settings.agent_nice)


def model_of(n: int, settings: RunSettings) -> dict:
    """:func:`scoping_model` of the scenario of ``n`` robots."""
    from deploy.scenario import parse_scenario

    model = scoping_model(parse_scenario(scenario_of(n, settings)), seed=settings.seed)
    return model | {"frames_per_s": settings.frame_rate_hz}


def open_bench_router(drop_wait_us: int | None):
    """The run's router in this process, on a free loopback port, as the launcher opens it;
    with ``drop_wait_us``, its congestion-control wait before dropping a sample for a
    subscriber whose queue is full is that many microseconds (Zenoh's default: 1000)."""
    import zenoh

    from anicov.wire.session import router_config
    from deploy.router import free_loopback_endpoint, open_router

    if drop_wait_us is None:
        return open_router()
    endpoint = free_loopback_endpoint()
    config = router_config([endpoint])
    config.insert_json5("transport/link/tx/queue/congestion_control/drop/wait_before_drop",
                        str(int(drop_wait_us)))
    return zenoh.open(config), [endpoint]


class RouterProcess:
    """``anicov router`` in a process of its own on a free loopback port (what
    ``anicov run --connect`` uses), and a client session of this process connected to it."""

    def __init__(self, log_path: Path) -> None:
        import zenoh

        from anicov.wire.session import make_config
        from deploy.router import free_loopback_endpoint

        self.endpoint = free_loopback_endpoint()
        self._log = log_path.open("w", encoding="utf-8")
        self.process = subprocess.Popen(
            [sys.executable, "-m", "deploy.cli", "router", "--listen", self.endpoint],
            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=self._log, text=True,
            cwd=ROOT)
        line = self.process.stdout.readline()  # "router listening on ..." once bound
        if "router listening on" not in line:
            self.close()
            raise RuntimeError(f"anicov router did not start (said {line!r}); see {log_path}")
        self.session = zenoh.open(make_config("client", connect=[self.endpoint]))

    def close(self) -> None:
        """Close the session, then stop the router (SIGINT, as its Ctrl-C)."""
        session = getattr(self, "session", None)
        if session is not None:
            session.close()
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self._log.close()


def run_once(n: int, settings: RunSettings, folder: Path, log) -> dict:
    """One swarm of ``n`` robots: launch, warm up, measure, stop; its figures."""
    swarm = f"bench-{n}-{os.getpid()}"
    text = scenario_of(n, settings, swarm)
    model = model_of(n, settings)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "bench-scenario.toml").write_text(text, encoding="utf-8")
    listen_all = list(range(min(settings.listen_all, n)))
    quiet_wait_s = time.monotonic()
    busy_before_pct = wait_for_quiet(settings.quiet_busy_pct, settings.quiet_timeout_s)
    quiet_wait_s = time.monotonic() - quiet_wait_s
    load_before = list(os.getloadavg())
    capture = Capture()
    router = None
    if settings.router == "process":
        router = RouterProcess(folder / "router.log")
        session, endpoints = router.session, [router.endpoint]
    else:
        session, endpoints = open_bench_router(settings.router_drop_wait_us)
    with contextlib.ExitStack() as stack:
        stack.callback(router.close if router is not None else session.close)
        subscriptions = capture.subscribe(session, swarm)
        view_flags = []
        if settings.view:  # the live view, watched by a Foxglove client of every channel
            from bench_view import ViewClient, free_port
            view_port = free_port()
            view_flags = ["--child-view-port", str(view_port)]
            stack.callback(ViewClient(f"ws://127.0.0.1:{view_port}").stop)
        launched_s = time.monotonic()
        with (folder / "child.log").open("wb") as child_log:
            child = subprocess.Popen(
                [sys.executable, str(Path(__file__).resolve()), "--child-run", str(folder),
                 "--child-connect", endpoints[0],
                 "--child-listen-all", ",".join(map(str, listen_all)),
                 *(["--child-report"] if settings.report else []), *view_flags],
                stdin=subprocess.DEVNULL, stdout=child_log, stderr=subprocess.STDOUT,
                cwd=ROOT)
        try:
            deadline = launched_s + settings.startup_timeout_s + 30
            while capture.first_pose_s is None and child.poll() is None \
                    and time.monotonic() < deadline:
                time.sleep(0.05)
            if capture.first_pose_s is None:
                raise RuntimeError(f"N = {n}: no pose frame within "
                                   f"{time.monotonic() - launched_s:.0f} s (child exit "
                                   f"{child.poll()}); see {folder}")
            startup_s = capture.first_pose_s - launched_s
            log(f"  N = {n}: world started {startup_s:.1f} s after launch; warm-up "
                f"{settings.warmup_s:g} s, window {settings.window_s:g} s")
            start_s = capture.first_pose_s + settings.warmup_s
            time.sleep(max(0.0, start_s - time.monotonic()))
            pids = find_processes(folder)
            pids["bench"] = os.getpid()
            if router is not None:
                pids["router"] = router.process.pid
            machine_before = (time.monotonic(), parse_cpu_line(Path("/proc/stat").read_text()))
            cpu_before = cpu_snapshot(pids)
            end_s = start_s + settings.window_s
            time.sleep(max(0.0, end_s - time.monotonic()))
            cpu_after = cpu_snapshot(pids)
            machine_after = (time.monotonic(), parse_cpu_line(Path("/proc/stat").read_text()))
            memory = memory_snapshot(pids)
            load_window = list(os.getloadavg())
            try:  # the run ends 2 simulated seconds later, unless the world fell behind
                code = child.wait(timeout=STOP_GRACE_S)
            except subprocess.TimeoutExpired:
                child.send_signal(signal.SIGINT)  # the launcher's Ctrl-C: a graceful stop
                code = child.wait(timeout=settings.startup_timeout_s)
        except BaseException:
            if child.poll() is None:
                child.send_signal(signal.SIGINT)
                child.wait(timeout=60)
            raise
        finally:
            for subscription in subscriptions:
                subscription.undeclare()
    total_s = time.monotonic() - launched_s
    cpu = cpu_percent(cpu_before, cpu_after)
    busy_pct = 100 * (machine_after[1][0] - machine_before[1][0]) / (
        machine_after[0] - machine_before[0])
    ours_pct = sum(c["cpu_pct"] for c in cpu.values())
    agents = agent_figures(capture, start_s, end_s)
    replay = None
    if n in settings.profile_sizes:
        # the scoped agent of median CPU: what one typical agent spends its time on
        scoped = sorted((cpu.get(f"agent-{r}", {}).get("cpu_pct", math.nan), r)
                        for r in range(len(listen_all), n))
        robot = scoped[len(scoped) // 2][1]
        window = [p for p in capture.poses if start_s <= p[0] < end_s]
        config_path = folder / "config" / f"agent-{robot}.json"
        replay = {"robot": robot, **replay_agent(config_path, window, n),
                  **replay_agent(config_path, window, n, profile=True)}
    per_agent = []
    for robot in range(n):
        name = f"agent-{robot}"
        figures = agents.get(robot, {"commands": 0, "latency_ms": [], "unmatched": 0,
                                     "rate_hz": 0.0})
        latencies = figures["latency_ms"]
        per_agent.append({
            "robot": robot, "listen_all": robot in listen_all,
            "rate_hz": figures["rate_hz"], "commands": figures["commands"],
            "unmatched_commands": figures["unmatched"],
            "latency_p50_ms": percentile(latencies, 50),
            "latency_p99_ms": percentile(latencies, 99),
            "cpu_pct": cpu.get(name, {}).get("cpu_pct", math.nan),
            "threads_pct": cpu.get(name, {}).get("threads_pct", {}),
            **{k: memory.get(name, {}).get(k, math.nan)
               for k in ("rss_mb", "peak_rss_mb", "anon_mb", "pss_mb")},
            **{f"{k}{suffix}": figures.get(f"{k}{suffix}", math.nan)
               for k in ("rx_msgs_per_s", "rx_bytes_per_s") for suffix in RX_FIGURES},
        })
    groups = {}
    for label, members in (("scoped", [a for a in per_agent if not a["listen_all"]]),
                           ("listen_all", [a for a in per_agent if a["listen_all"]])):
        robots = {a["robot"] for a in members}
        latencies = [x for r in robots for x in agents.get(r, {}).get("latency_ms", [])]
        groups[label] = {
            "agents": len(members),
            "rate_hz": spread(a["rate_hz"] for a in members),
            "latency_ms": {"p50": percentile(latencies, 50), "p99": percentile(latencies, 99),
                           "max": max(latencies, default=math.nan),
                           "commands": len(latencies)},
            "cpu_pct": spread(a["cpu_pct"] for a in members),
            "rss_mb": spread(a["rss_mb"] for a in members),
            "pss_mb": spread(a["pss_mb"] for a in members),
            "rx_msgs_per_s": spread(a["rx_msgs_per_s"] for a in members),
            "rx_msgs_per_s_taken": spread(a["rx_msgs_per_s_taken"] for a in members),
            "rx_bytes_per_s": spread(a["rx_bytes_per_s"] for a in members),
            "threads_pct": {g: float(np.median([a["threads_pct"].get(g, 0.0)
                                                 for a in members]))
                            for g in sorted({g for a in members for g in a["threads_pct"]})},
        } if members else {"agents": 0}
    others = {name: {"cpu_pct": cpu.get(name, {}).get("cpu_pct", math.nan),
                     "rss_mb": memory.get(name, {}).get("rss_mb", math.nan)}
              for name in ("world", "tracker", "recorder", "launcher", "bench", "router", "view")}
    stream = tracker_figures(capture, start_s, end_s)
    side = region_side_m(n, settings.density_per_m2)
    tiles_per_side = max(1, math.ceil(side / settings.tile_size_m - 1e-9))
    return {
        "n": n, "region_side_m": side, "tiles": tiles_per_side ** 2,
        "listen_all_robots": listen_all, "exit_code": code,
        "startup_s": startup_s, "total_wall_s": total_s,
        "busy_before_pct": busy_before_pct, "quiet_wait_s": quiet_wait_s,
        "load_average_before": load_before, "load_average_window_end": load_window,
        "machine_busy_pct": busy_pct, "run_cpu_pct": ours_pct,
        "foreign_cpu_pct": busy_pct - ours_pct,
        "agents_found": sum(name.startswith("agent-") for name in pids),
        "agent_cpu_total_pct": sum(a["cpu_pct"] for a in per_agent
                                   if not math.isnan(a["cpu_pct"])),
        "tracker_stream": stream,
        "unmatched_commands": sum(a["unmatched_commands"] for a in per_agent),
        "healthy": healthy(stream, settings.frame_rate_hz),
        "model": model,
        "groups": groups, "others": others, "replay": replay, "per_agent": per_agent,
    }


# -- report --------------------------------------------------------------------------------


def machine_info() -> dict:
    """CPU, cores, platform, Python and the versions of the libraries on the hot path."""
    cpu = "unknown"
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            cpu = line.split(":", 1)[1].strip()
            break
    versions = {}
    for package in ("eclipse-zenoh", "numpy", "scipy", "shapely", "msgpack"):
        try:
            versions[package] = importlib.metadata.version(package)
        except importlib.metadata.PackageNotFoundError:
            versions[package] = None
    memory_kb = int(re.search(r"MemTotal:\s+(\d+)", Path("/proc/meminfo").read_text())[1])
    return {"cpu": cpu, "logical_cpus": os.cpu_count(),
            "usable_cpus": len(os.sched_getaffinity(0)), "memory_gb": memory_kb / 1e6 * 1.024,
            "platform": platform.platform(), "python": platform.python_version(),
            "versions": versions}


def git_state() -> dict:
    """HEAD and the uncommitted changes of the measured code."""
    def git(*args: str) -> str | None:
        try:
            return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True,
                                  check=True).stdout
        except (OSError, subprocess.CalledProcessError):
            return None

    commit = git("rev-parse", "--short", "HEAD")
    paths = [":/agents", ":/anicov", ":/tracker", ":/sim_world", ":/deploy"]
    status = git("status", "--porcelain", "--", *paths) or ""
    return {"commit": commit.strip() if commit else None,
            "uncommitted": [line[3:] for line in status.splitlines()]}


def _f(value: float, digits: int = 1) -> str:
    return "-" if value is None or (isinstance(value, float) and math.isnan(value)) \
        else f"{value:.{digits}f}"


def model_rates(model: dict) -> dict:
    """Inbound pose traffic implied by a :func:`scoping_model`, per agent: the samples
    (``*_msgs``, per second) and payload bytes (``*_bytes``, per second) delivered, every
    frame of each tile listened to (what the agent takes of them: :func:`demand`)."""
    fps = model["frames_per_s"]
    return {"scoped_msgs": fps * float(np.median(model["scoped_tiles"])),
            "scoped_msgs_max": fps * max(model["scoped_tiles"]),
            "scoped_bytes": fps * float(np.median(model["scoped_bytes_per_frame"])),
            "all_msgs": fps * model["tiles"], "all_bytes": fps * model["all_bytes_per_frame"]}


def traffic_target(by_n: dict, models: dict) -> dict:
    """Scoped inbound traffic flat in N: judged on the model from N = 100 on (see below)."""
    sizes = sorted(models)
    rates = {n: model_rates(models[n]) for n in sizes}
    far = [n for n in sizes if n >= TRAFFIC_REFERENCE_N]
    growth = max(rates[n]["scoped_msgs"] for n in far) / rates[far[0]]["scoped_msgs"] - 1 \
        if len(far) > 1 else math.nan
    every = rates[far[-1]]["all_msgs"] / rates[far[0]]["all_msgs"] if len(far) > 1 \
        else math.nan
    def median_rx(run: dict, group: str) -> float:
        return run["groups"].get(group, {}).get("rx_msgs_per_s", {}).get("median", math.nan)

    measured = ", ".join(
        f"N={n}: {median_rx(run, 'scoped'):.0f} (all tiles {median_rx(run, 'listen_all'):.0f}"
        f"{'' if run['healthy'] else ', pipeline behind'})" for n, run in sorted(by_n.items()))
    model = ", ".join(f"N={n}: {rates[n]['scoped_msgs']:.0f} (all tiles "
                      f"{rates[n]['all_msgs']:.0f})" for n in sizes)
    return {"target": "inbound traffic per agent does not grow with N (fixed density)",
            "met": not math.isnan(growth) and growth <= TRAFFIC_GROWTH_TOLERANCE,
            "detail": f"model (each agent's own core at the converged configuration), median "
                      f"msg/s: {model}; from N = {far[0] if far else '-'} to "
                      f"{far[-1] if far else '-'} at most {100 * growth:+.0f} % scoped "
                      f"(tolerance +{100 * TRAFFIC_GROWTH_TOLERANCE:.0f} %) while every tile "
                      f"grows x{every:.1f}. Measured median rx msg/s: {measured}"}


def demand(runs: list[dict], models: dict, settings: dict) -> dict | None:
    """CPU the agents would need at full rate, from a reference run's costs and the model.

    The reference is the smallest healthy run with a replay (else the smallest run with
    one, flagged). Its replay gives the Python cost per taken pose sample (decode + pose
    book) and per control tick (decision + encoding: the command every tick, the status
    at the status rate), in thread CPU time. The rest of its replayed agent's measured CPU
    (measured minus both replayed parts: Zenoh's transport filling the rings, the calls
    that empty them, the GIL hand-overs) is charged per pose sample delivered, the agent's
    own ``rx_msgs_per_s_poses`` (taken + superseded): the transport handles every
    delivered sample whether or not a tick takes it.

    At size N an agent, taking at most one sample per tile per tick (one frame kept per
    tile), then needs, in % of one core::

        100 x (taken/s x per-taken + delivered/s x rest + ticks/s x per-tick)

    with delivered/s = the model's median tiles x the camera rate, taken/s = those tiles
    x min(camera rate, control rate) and ticks/s = the control rate (all per second).

    Returns
    -------
    dict or None
        None without a replayed run. Else ``reference_n``, ``reference_healthy``,
        ``robot``; ``sample_us`` (per taken sample) and ``rest_us`` (per delivered
        sample), microseconds; ``tick_ms``, milliseconds; ``per_n``: N ->
        ``delivered_per_s``, ``taken_per_s``, ``agent_pct`` (% of one core per agent) and
        ``agents_pct`` (N agents).
    """
    replayed = sorted((r for r in runs if r.get("replay")), key=lambda r: r["n"])
    reference = next((r for r in replayed if r["healthy"]), replayed[0] if replayed else None)
    if reference is None:
        return None
    replay = reference["replay"]
    agent = reference["per_agent"][replay["robot"]]
    sample_s = (replay["decode_us"] + replay["book_us"]) / 1e6
    tick_s = (replay["decide_ms"] + replay["encode_ms"]) / 1e3
    python_pct = replay["cpu_pct"]["taken"] + replay["cpu_pct"]["ticks"]
    rest_s = max(0.0, agent["cpu_pct"] - python_pct) / 100 / max(
        agent["rx_msgs_per_s_poses"], 1.0)
    control_hz = settings["control_rate_hz"]
    per_n = {}
    for n, model in sorted(models.items()):
        delivered = model_rates(model)["scoped_msgs"]
        taken = delivered * min(1.0, control_hz / model["frames_per_s"])
        agent_pct = 100 * (taken * sample_s + delivered * rest_s + control_hz * tick_s)
        per_n[n] = {"delivered_per_s": delivered, "taken_per_s": taken,
                    "agent_pct": agent_pct, "agents_pct": n * agent_pct}
    return {"reference_n": reference["n"], "reference_healthy": reference["healthy"],
            "robot": replay["robot"],
            "sample_us": 1e6 * sample_s, "rest_us": 1e6 * rest_s, "tick_ms": 1e3 * tick_s,
            "per_n": per_n}


def targets(runs: list[dict], models: dict) -> list[dict]:
    """The four targets of issue 3, each met or not with its figure."""
    by_n = {run["n"]: run for run in runs if "groups" in run}
    out = []
    at = by_n.get(TARGET_N)
    if at is None:
        return [{"target": f"N = {TARGET_N} ran", "met": False, "detail": "no run at N = 60"},
                traffic_target(by_n, models)]
    scoped = at["groups"]["scoped"]
    every = [a for a in at["per_agent"]]
    slow = [a["robot"] for a in every if a["rate_hz"] < TARGET_RATE_HZ]
    out.append({"target": f"N = {TARGET_N}: every agent >= {TARGET_RATE_HZ:g} Hz",
                "met": not slow,
                "detail": f"min {min(a['rate_hz'] for a in every):.2f} Hz over all {len(every)} "
                          f"agents (scoped: median {scoped['rate_hz']['median']:.2f}, min "
                          f"{scoped['rate_hz']['min']:.2f}); {len(slow)} below"})
    p99 = scoped["latency_ms"]["p99"]
    out.append({"target": f"N = {TARGET_N}: p99 latency <= {TARGET_P99_MS:g} ms",
                "met": p99 <= TARGET_P99_MS,
                "detail": f"p99 {p99:.1f} ms (p50 {scoped['latency_ms']['p50']:.1f} ms, "
                          f"{scoped['latency_ms']['commands']} commands of the scoped agents)"})
    rss = max(a["rss_mb"] for a in every)
    out.append({"target": f"N = {TARGET_N}: RSS <= {TARGET_RSS_MB:g} MB per agent",
                "met": rss <= TARGET_RSS_MB,
                "detail": f"max {rss:.1f} MB, median {scoped['rss_mb']['median']:.1f} MB "
                          f"(PSS median {scoped['pss_mb']['median']:.1f} MB)"})
    out.append(traffic_target(by_n, models))
    return out


def format_report(report: dict) -> str:
    """Markdown: machine, settings, the table, other processes, targets."""
    m, s = report["machine"], report["settings"]
    v = m["versions"]
    nice = (f"; what-if: the agents run at nice +{s['agent_nice']} instead of the scenario "
            "default") if s.get("agent_nice") is not None else ""
    if s.get("router_drop_wait_us") is not None:
        nice += (f"; what-if: the router drops a sample for a congested subscriber after "
                 f"{s['router_drop_wait_us']} us (Zenoh default 1000 us)")
    lines = [
        "# Swarm benchmark: N agent processes, tracker at 30 Hz", "",
        f"Command: `{report['command']}`  ",
        f"Date (UTC): {report['date_utc']}; commit {report['git']['commit']}; uncommitted "
        f"changes: {', '.join(report['git']['uncommitted']) or 'none'}  ",
        f"Machine: {m['cpu']}, {m['logical_cpus']} logical CPUs ({m['usable_cpus']} usable), "
        f"{m['memory_gb']:.0f} GB, {m['platform']}, Python {m['python']}, "
        f"eclipse-zenoh {v['eclipse-zenoh']}, numpy {v['numpy']}, scipy {v['scipy']}, "
        f"shapely {v['shapely']}, msgpack {v['msgpack']}  ",
        f"Setup: {s['density_per_m2']:g} robots/m^2 (square of area N / density), tiles of "
        f"{s['tile_size_m']:g} m, sensor (2, 1, 1, -pi/6), uniform density, single "
        f"integrators, control {s['control_rate_hz']:g} Hz, camera {s['frame_rate_hz']:g} "
        f"frames/s, noise off; warm-up {s['warmup_s']:g} s then a {s['window_s']:g} s "
        f"window (wall); {s['listen_all']} agents per run listen to every tile{nice}.", "",
        "Scoped agents (the system as designed); rate and CPU/RSS/traffic are median / min or "
        "max over agents, latency p50 / p99 over all their commands. CPU is % of one core "
        f"(the machine has {100 * m['usable_cpus']} %); *other CPU* is what processes "
        "outside the run used meanwhile (the machine is shared). Inbound traffic as the "
        "agents counted it: *rx* is every sample Zenoh delivered (pose samples taken at a "
        "tick + those a one-frame ring overwrote first + liveliness), *taken* the pose "
        "samples decoded (at most one per tile per tick):", "",
        "| N | region | tiles | rate Hz med / min | latency ms p50 / p99 | CPU % med / max "
        "| RSS MB med / max | PSS MB med | rx msg/s med / max | taken msg/s med "
        "| rx kB/s med / max | all-tiles rx msg/s med | all-tiles rx kB/s med "
        "| all agents CPU % | other CPU % |",
        "|---:|---|---:|---|---|---|---|---:|---|---:|---|---:|---:|---:|---:|",
    ]
    for run in report["runs"]:
        if "groups" not in run:
            lines.append(f"| {run['n']} | failed: {run['error']} |" + " |" * 13)
            continue
        g, a = run["groups"]["scoped"], run["groups"].get("listen_all", {})
        side = run["region_side_m"]
        lines.append(
            f"| {run['n']} | {side:.2f} x {side:.2f} m | {run['tiles']} "
            f"| {_f(g['rate_hz']['median'], 2)} / {_f(g['rate_hz']['min'], 2)} "
            f"| {_f(g['latency_ms']['p50'])} / {_f(g['latency_ms']['p99'])} "
            f"| {_f(g['cpu_pct']['median'])} / {_f(g['cpu_pct']['max'])} "
            f"| {_f(g['rss_mb']['median'])} / {_f(g['rss_mb']['max'])} "
            f"| {_f(g['pss_mb']['median'])} "
            f"| {_f(g['rx_msgs_per_s']['median'], 0)} / {_f(g['rx_msgs_per_s']['max'], 0)} "
            f"| {_f(g['rx_msgs_per_s_taken']['median'], 0)} "
            f"| {_f(g['rx_bytes_per_s']['median'] / 1e3)} / "
            f"{_f(g['rx_bytes_per_s']['max'] / 1e3)} "
            f"| {_f(a.get('rx_msgs_per_s', {}).get('median', math.nan), 0)} "
            f"| {_f(a.get('rx_bytes_per_s', {}).get('median', math.nan) / 1e3)} "
            f"| {_f(run['agent_cpu_total_pct'], 0)} "
            f"| {_f(run['foreign_cpu_pct'], 0)} |")
    lines += ["", "The all-tiles agents (`listen_all_tiles = true`) of the same runs:", "",
              "| N | agents | rate Hz med / min | latency ms p50 / p99 | CPU % med | "
              "rx msg/s med | taken msg/s med | rx kB/s med |",
              "|---:|---:|---|---|---:|---:|---:|---:|"]
    for run in report["runs"]:
        a = run.get("groups", {}).get("listen_all", {})
        if not a.get("agents"):
            continue
        lines.append(
            f"| {run['n']} | {a['agents']} "
            f"| {_f(a['rate_hz']['median'], 2)} / {_f(a['rate_hz']['min'], 2)} "
            f"| {_f(a['latency_ms']['p50'])} / {_f(a['latency_ms']['p99'])} "
            f"| {_f(a['cpu_pct']['median'])} | {_f(a['rx_msgs_per_s']['median'], 0)} "
            f"| {_f(a['rx_msgs_per_s_taken']['median'], 0)} "
            f"| {_f(a['rx_bytes_per_s']['median'] / 1e3)} |")
    measured = {run["n"]: run for run in report["runs"] if "groups" in run}
    lines += ["", "Inbound pose traffic delivered per agent: the model (each agent's own "
              "core asked which tiles it needs at the converged configuration, times the "
              "camera rate; no processes) beside what the agents counted in the runs (rx: "
              "every sample delivered):", "",
              "| N | tiles | scoped tiles med / max | scoped msg/s | scoped kB/s "
              "| every tile msg/s | every tile kB/s | measured scoped rx msg/s "
              "| measured all-tiles rx msg/s |",
              "|---:|---:|---|---:|---:|---:|---:|---:|---:|"]
    for model in report["models"]:
        rates, run = model_rates(model), measured.get(model["n"])
        if run is None:
            seen = "| - | - |"
        else:
            g, a = run["groups"]["scoped"], run["groups"].get("listen_all", {})
            behind = "" if run["healthy"] else " (behind)"
            seen = (f"| {_f(g['rx_msgs_per_s']['median'], 0)}{behind} "
                    f"| {_f(a.get('rx_msgs_per_s', {}).get('median', math.nan), 0)}{behind} |")
        lines.append(
            f"| {model['n']} | {model['tiles']} | {np.median(model['scoped_tiles']):g} / "
            f"{max(model['scoped_tiles'])} | {rates['scoped_msgs']:.0f} "
            f"| {rates['scoped_bytes'] / 1e3:.1f} | {rates['all_msgs']:.0f} "
            f"| {rates['all_bytes'] / 1e3:.1f} {seen}")
    lines += ["", "Other processes (CPU % of one core over the window / RSS MB), tracker "
              "stream as received, where a scoped agent's CPU goes (median % by thread):", "",
              "| N | world | tracker | recorder | launcher | bench + router | frames/s "
              "| sim s per wall s | startup s | machine busy before % | agent threads % |",
              "|---:|---|---|---|---|---|---:|---:|---:|---:|---|"]
    for run in report["runs"]:
        if "groups" not in run:
            continue
        o = run["others"]
        cells = " | ".join(f"{_f(o[k]['cpu_pct'], 0)} / {_f(o[k]['rss_mb'], 0)}"
                           for k in ("world", "tracker", "recorder", "launcher", "bench"))
        threads = ", ".join(f"{k} {v:.1f}" for k, v in
                            sorted(run["groups"]["scoped"]["threads_pct"].items(),
                                   key=lambda kv: -kv[1]) if v >= 0.05)
        stream = run["tracker_stream"]
        lines.append(f"| {run['n']} | {cells} | {_f(stream['frames_per_s'])} "
                     f"| {_f(stream['sim_per_wall'], 3)} | {_f(run['startup_s'])} "
                     f"| {_f(run['busy_before_pct'], 0)} | {threads} |")
    for run in report["runs"]:
        replay = run.get("replay")
        if not replay:
            continue
        agent = run["per_agent"][replay["robot"]]
        threads = ", ".join(f"{k} {v:.1f}" for k, v in sorted(
            agent["threads_pct"].items(), key=lambda kv: -kv[1]) if v >= 0.05)
        lines += [
            "", f"Where the time of a scoped agent goes at N = {run['n']} (robot "
            f"{replay['robot']}, the median CPU): its measured CPU {agent['cpu_pct']:.1f} % "
            f"(by thread: {threads}). Its own code replayed in-process (no Zenoh) on the "
            f"{replay['delivered_per_s']:.0f} pose samples/s delivered to the tiles it "
            f"subscribed to, each tick taking what its rings kept (the newest per tile; "
            f"{replay['superseded_per_s']:.0f}/s superseded unseen): "
            f"{replay['taken_per_s']:.0f} taken/s x ({replay['decode_us']:.0f} us decode + "
            f"{replay['book_us']:.0f} us pose book) = {replay['cpu_pct']['taken']:.1f} %, and "
            f"{replay['ticks_per_s']:.1f} ticks/s x ({replay['decide_ms']:.2f} ms decision + "
            f"{replay['encode_ms']:.2f} ms encoding the command, and the status "
            f"{replay['statuses_per_s']:.1f} times/s) = {replay['cpu_pct']['ticks']:.1f} %. "
            "Largest own time under cProfile:", "",
            "| function | own time % | calls |", "|---|---:|---:|"]
        lines += [f"| `{row['function']}` | {row['own_pct']:.1f} | {row['calls']} |"
                  for row in replay["top_own_time"][:10]]
    estimate = report.get("demand")
    if estimate:
        cores = 100 * m["usable_cpus"]
        lines += [
            "", f"CPU the agents need at full rate (estimate): from the "
            f"{'healthy' if estimate['reference_healthy'] else '(behind!)'} N = "
            f"{estimate['reference_n']} run, a pose sample taken costs an agent "
            f"{estimate['sample_us']:.0f} us of Python (decode + pose book, replayed), a "
            f"pose sample delivered {estimate['rest_us']:.0f} us of the rest of its measured "
            f"CPU (Zenoh transport and rings, GIL), a control tick "
            f"{estimate['tick_ms']:.2f} ms; with the model's tiles x {s['frame_rate_hz']:g} "
            f"frames/s delivered, tiles x {min(s['frame_rate_hz'], s['control_rate_hz']):g}/s "
            f"taken (one per tile per tick at most) and {s['control_rate_hz']:g} ticks/s:", "",
            "| N | delivered/s per agent | taken/s per agent | CPU % per agent "
            "| all agents CPU % | x the machine |",
            "|---:|---:|---:|---:|---:|---:|"]
        lines += [f"| {n} | {e['delivered_per_s']:.0f} | {e['taken_per_s']:.0f} "
                  f"| {e['agent_pct']:.1f} "
                  f"| {e['agents_pct']:.0f} | {e['agents_pct'] / cores:.1f} |"
                  for n, e in sorted(estimate["per_n"].items(), key=lambda kv: int(kv[0]))]
    lines += ["", "Targets:", ""]
    for t in report["targets"]:
        lines.append(f"- **{'Met' if t['met'] else 'Missed'}**: {t['target']}: {t['detail']}")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[10, 30, 60, 100])
    parser.add_argument("--density", type=float, default=0.6, help="robots per m^2")
    parser.add_argument("--tile-size", type=float, default=2.5, help="pose tile side, m")
    parser.add_argument("--control-rate", type=float, default=12.0,
                        help="agent control rate, Hz (default %(default)s: the target is "
                             ">= 10 Hz; at 20 Hz this 2-core machine saturates at N = 60)")
    parser.add_argument("--frame-rate", type=float, default=30.0, help="camera frames/s")
    parser.add_argument("--warmup", type=float, default=10.0, help="wall s before the window")
    parser.add_argument("--window", type=float, default=20.0, help="measurement window, s")
    parser.add_argument("--listen-all", type=int, default=2,
                        help="agents per run that listen to every tile (robots 0, 1, ...)")
    parser.add_argument("--model-sizes", type=int, nargs="*", default=[200, 400],
                        help="further sizes for the tile model only (no processes)")
    parser.add_argument("--profile-sizes", type=int, nargs="*", default=[10, TARGET_N],
                        help="sizes at which a median agent's code is replayed and profiled")
    parser.add_argument("--quiet", type=float, nargs=2, default=[QUIET_BUSY_PCT,
                        QUIET_TIMEOUT_S], metavar=("PCT", "SECONDS"),
                        help="before each run, wait until the machine uses less than PCT %% "
                             "of one core, at most SECONDS (default %(default)s)")
    parser.add_argument("--agent-nice", type=int, default=None, metavar="K",
                        help="what-if: the scenario's [run] agent_nice (how many nice levels "
                             "the agents run below the world, tracker and router; default: "
                             "the scenario default)")
    parser.add_argument("--router", choices=("embedded", "process"), default="embedded",
                        help="embedded: this process hosts the router, as anicov run does by "
                             "default; process: anicov router in a process of its own, as "
                             "with anicov run --connect (default %(default)s)")
    parser.add_argument("--router-drop-wait-us", type=int, metavar="US",
                        help="what-if: the router waits this long (Zenoh default 1000 us) "
                             "before dropping a sample for a subscriber that does not keep up")
    parser.add_argument("--sensors", choices=("shared", "random"), default="shared",
                        help="shared: every robot the paper's Sec. 5.2 sensor (exact cells); "
                             "random: a, b, theta drawn per robot (general cells)")
    parser.add_argument("--orientation", choices=("fixed", "optimise"), default="fixed",
                        help="optimise: turret sensors the agents steer (discrete law)")
    parser.add_argument("--results-name", default="swarm",
                        help="stem of the result files in --out-dir (default %(default)s)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--startup-timeout", type=float, default=300.0)
    parser.add_argument("--report", action="store_true",
                        help="build each run's report (figures) as anicov run does")
    parser.add_argument("--keep-runs", type=Path, metavar="DIR",
                        help="keep the run folders (logs, recordings, reports) under DIR")
    parser.add_argument("--out-dir", type=Path, default=ROOT / "bench" / "results")
    parser.add_argument("--child-run", type=Path, help=argparse.SUPPRESS)
    parser.add_argument("--child-connect", help=argparse.SUPPRESS)
    parser.add_argument("--child-listen-all", default="", help=argparse.SUPPRESS)
    parser.add_argument("--view", action="store_true",
                        help="also run the live view (anicov run --view) with a Foxglove client "
                             "subscribed to every channel (bench/bench_view.py)")
    parser.add_argument("--child-report", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--child-view-port", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child_run is not None:
        listen_all = [int(x) for x in args.child_listen_all.split(",") if x]
        return launch_child(args.child_run, args.child_connect, listen_all, args.child_report,
                            args.child_view_port)

    settings = RunSettings(args.density, args.tile_size, args.control_rate, args.frame_rate,
                           args.warmup, args.window, args.listen_all, args.seed,
                           args.startup_timeout, args.report, tuple(args.profile_sizes),
                           *args.quiet, args.agent_nice, args.router_drop_wait_us,
                           args.router, args.sensors, args.orientation, args.view)
    command = " ".join([".venv/bin/python", "bench/bench_swarm.py", *(argv or sys.argv[1:])])
    machine = machine_info()
    v = machine["versions"]
    print(f"machine: {machine['cpu']}, {machine['logical_cpus']} logical CPUs, "
          f"{machine['platform']}, Python {machine['python']}, eclipse-zenoh "
          f"{v['eclipse-zenoh']}, numpy {v['numpy']}; load {os.getloadavg()[0]:.2f}", flush=True)
    started = time.monotonic()
    runs = []
    with tempfile.TemporaryDirectory(prefix="bench-swarm-") as scratch:
        root = args.keep_runs or Path(scratch)
        for n in args.sizes:
            folder = root / f"n{n}-{time.strftime('%H%M%S')}"
            try:
                run = run_once(n, settings, folder, lambda text: print(text, flush=True))
                runs.append(run)
                g = run["groups"]["scoped"]
                print(f"  N = {n}: rate {g['rate_hz']['median']:.1f} / {g['rate_hz']['min']:.1f}"
                      f" Hz, latency p50 {g['latency_ms']['p50']:.0f} / p99 "
                      f"{g['latency_ms']['p99']:.0f} ms, CPU {g['cpu_pct']['median']:.1f} %, "
                      f"RSS {g['rss_mb']['median']:.0f} MB, rx {g['rx_msgs_per_s']['median']:.0f}"
                      f" msg/s (taken {g['rx_msgs_per_s_taken']['median']:.0f}), frames "
                      f"{run['tracker_stream']['frames_per_s']:.1f}/s, other CPU "
                      f"{run['foreign_cpu_pct']:.0f} %", flush=True)
            except (RuntimeError, subprocess.TimeoutExpired) as exc:
                print(f"  N = {n}: failed: {exc}", flush=True)
                runs.append({"n": n, "error": str(exc)})
    report = {
        "benchmark": "swarm", "command": command,
        "date_utc": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "git": git_state(), "machine": machine, "settings": vars(settings) | {
            "sensor": SENSOR if args.sensors == "shared" else RANDOM_SENSORS,
            "time_scale": 1.0, "noise": False},
        "wall_s": time.monotonic() - started, "runs": runs,
    }
    models = {run["n"]: run["model"] for run in runs if "model" in run}
    for n in args.model_sizes:
        if n not in models:
            models[n] = model_of(n, settings)
    report["models"] = [models[n] for n in sorted(models)]
    report["targets"] = targets(runs, models)
    report["demand"] = demand(runs, models, report["settings"])
    text = format_report(report)
    print(text)
    args.out_dir.mkdir(parents=True, exist_ok=True)
    (args.out_dir / f"{args.results_name}.json").write_text(json.dumps(report, indent=1) + "\n",
                                             encoding="utf-8")
    (args.out_dir / f"{args.results_name}.md").write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
