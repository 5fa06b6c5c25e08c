"""Agent processes over real Zenoh on loopback: commands, failure detection, bad input, stop.

The test is the tracker and the world: it opens a router-mode session on a free loopback
port, publishes fake pose frames for three robots on every tile at 30 frames/s, and
watches the agents' commands and status. Waits are conditions with deadlines.
"""

from __future__ import annotations

import json
import logging
import os
import signal
import threading
import time
from dataclasses import dataclass, field

import numpy as np
import pytest
import zenoh

from anicov.geometry import ConvexRegion, Sensor, UniformDensity, partition
from anicov.wire import (
    Command,
    PoseFrame,
    Status,
    TileGrid,
    alive_key,
    cmd_wildcard,
    pose_key,
    status_wildcard,
)
from deploy.waiting import wait_for

pytestmark = pytest.mark.integration

REGION = [[0.0, 0.0], [3.0, 0.0], [3.0, 2.0], [0.0, 2.0]]
SENSOR = {"a": 2.0, "b": 1.0, "c": 1.0, "theta": 0.0}
POSITIONS = np.array([[0.7, 0.6], [1.6, 1.3], [2.4, 0.5]])
GAIN_1_S = 0.5
TILE_M = 0.5
FRAME_RATE_HZ = 30.0
STARTUP_S = 30.0  # three Python processes importing numpy/scipy/zenoh on two cores


@dataclass
class Seen:
    """Latest commands and status per robot, with receive times (monotonic seconds)."""

    lock: threading.Lock = field(default_factory=threading.Lock)
    commands: dict[int, list[tuple[float, Command]]] = field(default_factory=dict)
    status: dict[int, list[tuple[float, Status]]] = field(default_factory=dict)

    def on_command(self, sample: zenoh.Sample) -> None:
        command = Command.decode(sample.payload.to_bytes())
        with self.lock:
            self.commands.setdefault(command.robot, []).append((time.monotonic(), command))

    def on_status(self, sample: zenoh.Sample) -> None:
        status = Status.decode(sample.payload.to_bytes())
        with self.lock:
            self.status.setdefault(status.robot, []).append((time.monotonic(), status))

    def last_command(self, robot: int) -> Command | None:
        with self.lock:
            history = self.commands.get(robot)
            return history[-1][1] if history else None

    def last_status(self, robot: int) -> Status | None:
        with self.lock:
            history = self.status.get(robot)
            return history[-1][1] if history else None

    def status_since(self, robot: int, since_s: float) -> list[tuple[float, Status]]:
        with self.lock:
            return [(t, s) for t, s in self.status.get(robot, []) if t >= since_s]


class FakeTracker:
    """Publishes one PoseFrame per tile per camera frame, like the tracker does."""

    def __init__(self, session: zenoh.Session, swarm: str, positions: np.ndarray) -> None:
        self._session = session
        self._swarm = swarm
        self._grid = TileGrid.from_region(ConvexRegion(np.array(REGION)), TILE_M)
        self.positions = positions
        self.extra: dict[tuple[int, int], bytes] = {}  # one-off payloads to send
        self.running = threading.Event()
        self.running.set()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        seq, start_s = 0, time.monotonic()
        while not self._stop.wait(max(0.0, start_s + seq / FRAME_RATE_HZ - time.monotonic())):
            if self.running.is_set():
                self.publish(seq)
            seq += 1

    def publish(self, seq: int) -> None:
        positions = np.asarray(self.positions)
        owner = self._grid.tiles_of(positions)
        for tile in self._grid.all_tiles():
            mine = np.flatnonzero(np.all(owner == tile, axis=1))
            frame = PoseFrame(
                stamp_s=seq / FRAME_RATE_HZ,
                seq=seq,
                tile=tile,
                ids=mine.tolist(),
                x_m=positions[mine, 0].tolist(),
                y_m=positions[mine, 1].tolist(),
                theta_rad=[0.0] * len(mine),
            )
            key = pose_key(self._swarm, *tile)
            self._session.put(key, frame.encode())
            extra = self.extra.pop(tile, None)
            if extra is not None:
                self._session.put(key, extra)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)


class Rig:
    """What one test runs against: fake tracker, observed output, the agents' config."""

    def __init__(self, router, name: str, spawn, tmp_path) -> None:
        self.session = router.session
        self.client_args = router.client_args
        self.name = name
        self.spawn = spawn
        self.seen = Seen()
        self._subs = [
            self.session.declare_subscriber(cmd_wildcard(name), self.seen.on_command),
            self.session.declare_subscriber(status_wildcard(name), self.seen.on_status),
        ]
        self.config_path = tmp_path / "agent.json"
        self.config_path.write_text(
            json.dumps(
                {
                    "swarm": name,
                    "region": REGION,
                    "density": {"kind": "uniform"},
                    "sensor": SENSOR,
                    "law": {"kind": "single_integrator", "k": GAIN_1_S},
                    "tile_size_m": TILE_M,
                    "initial_radius_m": 0.5,
                    "control_rate_hz": 20,
                    "pose_timeout_s": 0.3,
                    # every sample examined: a one-off bad payload must not be overwritten
                    # by the next frame before the agent's tick takes it
                    "pose_queue_frames": 8,
                }
            )
        )
        self.tracker = FakeTracker(self.session, name, POSITIONS.copy())

    def start(self, robot: int):
        """Spawn ``python -m agents --id robot ...`` as a client of the test's router."""
        return self.spawn(
            "agents",
            "--id",
            robot,
            "--agent-config",
            self.config_path,
            *self.client_args,
            name=f"agent-{robot}",
        )

    def close(self) -> None:
        self.tracker.close()
        for sub in self._subs:
            sub.undeclare()


@pytest.fixture
def rig(zenoh_router, swarm, spawn, tmp_path):
    result = Rig(zenoh_router, swarm, spawn, tmp_path)
    yield result
    result.close()


# -- expectations --------------------------------------------------------------------------


def centroids(positions: np.ndarray) -> np.ndarray:
    """The centralized partition's centroids (n, 2)."""
    return partition(
        Sensor(**SENSOR), ConvexRegion(np.array(REGION)), positions, UniformDensity()
    ).centroids


def commands_toward(seen: Seen, robots, positions, targets, tol=1e-9) -> bool:
    for robot, position, target in zip(robots, positions, targets, strict=True):
        command = seen.last_command(robot)
        if command is None:
            return False
        expected = -GAIN_1_S * (position - target)
        if not np.allclose(command.controls, expected, atol=tol):
            return False
    return True


# -- tests ---------------------------------------------------------------------------------


def test_commands_point_to_centroids_and_a_killed_agent_is_dropped_within_1_s(rig):
    agents = [rig.start(robot) for robot in range(3)]
    expected = centroids(POSITIONS)
    wait_for(
        lambda: commands_toward(rig.seen, range(3), POSITIONS, expected),
        STARTUP_S,
        "commands toward the centralized centroids",
        abort=rig.spawn.died,
    )
    wait_for(
        lambda: all(
            (s := rig.seen.last_status(r)) is not None
            and s.certified
            and s.rate_hz > 15
            and sorted(s.neighbours.tolist()) == [j for j in range(3) if j != r]
            for r in range(3)
        ),
        5.0,
        "every agent certified, at rate, the other two neighbours",
    )
    for robot in range(3):
        status = rig.seen.last_status(robot)
        np.testing.assert_allclose(status.centroid, expected[robot], atol=1e-9)
        assert not status.stale
        assert status.rx_messages["poses"] > 0 and status.rx_bytes["poses"] > 0
        assert status.rx_messages["alive"] >= 3 and status.rx_bytes["alive"] == 0

    os.killpg(agents[2].pid, signal.SIGKILL)
    killed_s = time.monotonic()
    assert agents[2].wait(timeout_s=5) == -signal.SIGKILL
    detected: dict[int, float] = {}

    def dropped() -> bool:
        for robot in (0, 1):
            for t, status in rig.seen.status_since(robot, killed_s):
                if robot not in detected and 2 not in status.neighbours.tolist():
                    detected[robot] = t - killed_s
        return len(detected) == 2

    wait_for(dropped, 5.0, "the survivors to drop robot 2", abort=rig.spawn.died)
    detection_s = max(detected.values())
    per_robot = {robot: f"{t * 1000:.0f} ms" for robot, t in detected.items()}
    print(f"\nfailure detection: {detection_s * 1000:.0f} ms (per survivor: {per_robot})")
    assert detection_s < 1.0
    # The dead robot's body is still reported by the tracker; the survivors ignore it.
    survivors = centroids(POSITIONS[:2])
    wait_for(
        lambda: commands_toward(rig.seen, (0, 1), POSITIONS[:2], survivors),
        2.0,
        "commands toward the survivors' centroids",
    )


def test_bad_payloads_are_counted_and_the_agent_keeps_running(rig):
    agent = rig.start(0)
    wait_for(
        lambda: (s := rig.seen.last_status(0)) is not None and s.certified,
        STARTUP_S,
        "agent 0 running",
        abort=rig.spawn.died,
    )
    grid = TileGrid.from_region(ConvexRegion(np.array(REGION)), TILE_M)
    own_tile = grid.tile_of(*POSITIONS[0])
    rig.tracker.extra[own_tile] = b"\xc1 not msgpack"
    wait_for(
        lambda: rig.seen.last_status(0).drops.get("not_msgpack", 0) >= 1,
        5.0,
        "the bad payload counted",
        abort=rig.spawn.died,
    )
    # A valid frame from the past (seq 0): dropped as out of order.
    rig.tracker.extra[own_tile] = PoseFrame(
        stamp_s=0.0, seq=0, tile=own_tile, ids=[], x_m=[], y_m=[], theta_rad=[]
    ).encode()
    wait_for(
        lambda: rig.seen.last_status(0).drops.get("out_of_order", 0) >= 1,
        5.0,
        "the old frame counted",
        abort=rig.spawn.died,
    )
    before = rig.seen.last_status(0).seq
    wait_for(
        lambda: rig.seen.last_status(0).seq > before + 5, 5.0, "more status", abort=rig.spawn.died
    )
    assert agent.alive and rig.seen.last_status(0).certified
    assert "dropped not_msgpack" in agent.stderr()


def test_silent_tracker_makes_the_pose_stale_and_the_command_zero(rig):
    rig.start(0)
    wait_for(
        lambda: (
            (c := rig.seen.last_command(0)) is not None
            and c.controls != (0, 0)
            and rig.seen.last_status(0) is not None
        ),
        STARTUP_S,
        "a moving command and a status",
        abort=rig.spawn.died,
    )
    rig.tracker.running.clear()
    wait_for(lambda: rig.seen.last_status(0).stale, 5.0, "a stale status")
    assert rig.seen.last_command(0).controls == (0.0, 0.0)
    rig.tracker.running.set()
    wait_for(
        lambda: (
            not rig.seen.last_status(0).stale and rig.seen.last_command(0).controls != (0.0, 0.0)
        ),
        5.0,
        "moving again",
    )


def test_sigint_stops_cleanly_with_a_zero_command(rig):
    agent = rig.start(0)
    wait_for(
        lambda: (c := rig.seen.last_command(0)) is not None and c.controls != (0, 0),
        STARTUP_S,
        "a moving command",
        abort=rig.spawn.died,
    )
    agent.send(signal.SIGINT)
    assert agent.wait(timeout_s=10) == 0, agent.tail()
    wait_for(lambda: rig.seen.last_command(0).controls == (0.0, 0.0), 2.0, "the last zero command")
    replies = rig.session.liveliness().get(alive_key(rig.name, 0), timeout=2.0)
    assert not [reply for reply in replies if reply.ok is not None]


def test_a_second_agent_with_the_same_id_refuses_to_start(rig):
    first = rig.start(1)
    wait_for(
        lambda: rig.seen.last_status(1) is not None,
        STARTUP_S,
        "agent 1 running",
        abort=rig.spawn.died,
    )
    twin = rig.start(1)
    assert twin.wait(timeout_s=STARTUP_S) == 2, twin.tail()
    assert "refusing to start" in twin.stderr()
    assert first.alive


# -- one agent per robot id, however they are started ----------------------------------------

CLAIM_ROUNDS = 20
PROCESS_ROUNDS = 3


def _token_held(session: zenoh.Session, key: str) -> bool:
    return any(reply.ok is not None for reply in session.liveliness().get(key, timeout=2.0))


def _race(endpoint: str, swarm: str, robot: int) -> dict[int, int]:
    """Start two agents with id ``robot`` in the same instant (two Zenoh sessions in
    threads of this process, released by a barrier); once one has given up and the
    other holds ``alive/{robot}``, stop it. The exit code of each."""
    from agents.config import parse_agent_config
    from agents.node import main
    from anicov.wire.session import make_config

    config = parse_agent_config(
        {
            "swarm": swarm,
            "region": REGION,
            "density": {"kind": "uniform"},
            "sensor": SENSOR,
            "law": {"kind": "single_integrator", "k": GAIN_1_S},
            "tile_size_m": TILE_M,
        },
        robot=robot,
    )
    barrier = threading.Barrier(2)
    stop = threading.Event()
    codes: dict[int, int] = {}

    def start(index: int) -> None:
        zenoh_config = make_config("client", [endpoint])
        barrier.wait(timeout=10)
        codes[index] = main(config, zenoh_config, stop)

    threads = [threading.Thread(target=start, args=(i,), daemon=True) for i in (0, 1)]
    for thread in threads:
        thread.start()
    observer = zenoh.open(make_config("client", [endpoint]))
    try:
        wait_for(lambda: codes, STARTUP_S, f"robot {robot}: one agent to give up")
        wait_for(
            lambda: _token_held(observer, alive_key(swarm, robot)),
            10.0,
            f"robot {robot}: the other's alive token",
        )
        running = [thread.is_alive() for thread in threads]
        assert running.count(True) == 1 and len(codes) == 1, (running, codes)
    finally:
        stop.set()
        for thread in threads:
            thread.join(timeout=10)
        observer.close()
    return codes


def test_agents_started_in_the_same_instant_with_one_id_leave_exactly_one(
    zenoh_router, swarm, caplog
):
    """The duplicate-id race, round after round: exactly one of two agents started in
    the same instant with one id runs (and holds ``alive/{robot}``); the other exits
    with 2 and logs why. (Checking ``alive/{robot}`` before declaring it let both run.)"""
    caplog.set_level(logging.ERROR)
    for robot in range(CLAIM_ROUNDS):  # a fresh id each round: no token of the last one
        codes = _race(zenoh_router.endpoint, swarm, robot)
        assert sorted(codes.values()) == [0, 2], (robot, codes)
    refusals = [r.getMessage() for r in caplog.records if "refusing to start" in r.getMessage()]
    assert len(refusals) == CLAIM_ROUNDS, refusals


def _first_to_exit(children):
    return next((child for child in children if not child.alive), None)


def test_two_agent_processes_started_at_once_with_one_id_leave_one(rig):
    for robot in range(PROCESS_ROUNDS):
        twins = [rig.start(robot), rig.start(robot)]
        loser = wait_for(
            lambda twins=twins: _first_to_exit(twins),
            STARTUP_S,
            f"robot {robot}: one process to give up",
        )
        assert loser.wait(timeout_s=1) == 2, loser.tail()
        assert "refusing to start" in loser.stderr()
        winner = twins[1 - twins.index(loser)]
        wait_for(
            lambda robot=robot: rig.seen.last_status(robot) is not None,
            STARTUP_S,
            f"robot {robot}: the other one running",
            abort=rig.spawn.died,
        )
        assert winner.alive, winner.tail()
        assert winner.stop() == 0, winner.tail()
