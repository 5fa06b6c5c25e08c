"""The world and the tracker as real processes over Zenoh on explicit loopback endpoints."""

from __future__ import annotations

import json
import math
import signal
import threading
from collections import defaultdict

import msgpack
import pytest

from anicov import wire
from anicov.wire import Command, PoseFrame, TileGrid, WorldStatus

from .conftest import wait_for

pytestmark = pytest.mark.integration

REGION = [[0.0, 0.0], [4.0, 0.0], [4.0, 3.0], [0.0, 3.0]]
TILE_SIZE_M = 1.0
GRID = TileGrid.from_bounds((0.0, 0.0, 4.0, 3.0), TILE_SIZE_M)
PIXEL_M = max(4.0 / 470, 3.0 / 570)  # the default camera over this region
START = {0: (1.5, 1.5), 1: (3.5, 2.5)}
STARTUP_S = 30.0  # interpreter start, imports and session set-up on a loaded machine


def _write_configs(tmp_path, model, theta_rad=0.0):
    world = {
        "region": REGION,
        "model": model,
        "robots": [
            {"id": robot, "x_m": x, "y_m": y, "theta_rad": theta_rad}
            for robot, (x, y) in START.items()
        ],
        "max_speed_m_s": 1.0,
        "command_timeout_s": 0.3,
        "status_period_s": 0.25,
    }
    tracker = {"region": REGION, "tile_size_m": TILE_SIZE_M, "camera": {"latency_s": 0.05}}
    (tmp_path / "world.json").write_text(json.dumps(world))
    (tmp_path / "tracker.json").write_text(json.dumps(tracker))
    return tmp_path / "world.json", tmp_path / "tracker.json"


class Poses:
    """Pose frames received by the test, grouped by camera frame."""

    def __init__(self, box, swarm):
        self._box = box
        self._swarm = swarm

    def frames(self) -> dict[int, dict[tuple[int, int], PoseFrame]]:
        frames = defaultdict(dict)
        for key, frame in self._box.snapshot():
            assert wire.tile_of_key(key, self._swarm) == frame.tile
            frames[frame.seq][frame.tile] = frame
        return frames

    def complete(self) -> list[dict[tuple[int, int], PoseFrame]]:
        """Frames of which every tile arrived, oldest first."""
        frames = self.frames()
        return [frames[seq] for seq in sorted(frames) if len(frames[seq]) == len(GRID.all_tiles())]

    def robot(self, robot: int):
        """``(stamp_s, tile, x, y, theta)`` of ``robot`` in the newest complete frame."""
        for frame in reversed(self.complete()):
            for tile, pose in frame.items():
                hits = [i for i, rid in enumerate(pose.ids) if rid == robot]
                if hits:
                    i = hits[0]
                    return pose.stamp_s, tile, pose.x_m[i], pose.y_m[i], pose.theta_rad[i]
        return None


class Commander:
    """Publishes a robot's command at 20 Hz from a background thread until stopped.

    ``sent`` counts the commands published (their ``seq`` runs 0, 1, ...).
    """

    def __init__(self, router, swarm, robot, **velocity):
        self.sent = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(
            target=self._run, args=(router.session, swarm, robot, velocity), daemon=True
        )

    def _run(self, session, swarm, robot, velocity):
        law = "unicycle" if "v_m_s" in velocity else "single_integrator"
        seq = 0
        while not self._stop.wait(0.05):
            command = Command(
                robot=robot, seq=seq, stamp_s=0.0, pose_stamp_s=0.0, law=law, **velocity
            )
            session.put(wire.cmd_key(swarm, robot), command.encode())
            seq += 1
            self.sent = seq

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *_):
        self._stop.set()
        self._thread.join(timeout=5.0)


def _start(spawn, zenoh_router, swarm, world_config, tracker_config, inbox):
    status = inbox(wire.world_status_key(swarm), WorldStatus.decode)
    poses = Poses(inbox(wire.pose_wildcard(swarm), PoseFrame.decode), swarm)
    flags = [*zenoh_router.client_args, "--swarm", swarm]
    world = spawn("sim_world", "--world-config", world_config, *flags, name="world")
    tracker = spawn("tracker", "--tracker-config", tracker_config, *flags, name="tracker")
    wait_for(lambda: poses.complete(), STARTUP_S, "a complete pose frame", abort=spawn.died)
    return world, tracker, status, poses


def test_world_and_tracker_single_integrator(tmp_path, spawn, zenoh_router, swarm, inbox):
    world_config, tracker_config = _write_configs(tmp_path, "single_integrator")
    world, tracker, status, poses = _start(
        spawn, zenoh_router, swarm, world_config, tracker_config, inbox
    )

    # Every tile is published, empty ones included; robots appear in their own tile only.
    frame = poses.complete()[-1]
    assert set(frame) == set(GRID.all_tiles())
    occupied = {tile: pose.ids.tolist() for tile, pose in frame.items() if len(pose)}
    assert occupied == {(1, 1): [0], (3, 2): [1]}
    for robot, (x, y) in START.items():
        _, _, mx, my, _ = poses.robot(robot)
        assert abs(mx - x) <= PIXEL_M and abs(my - y) <= PIXEL_M

    # A commanded robot moves in the commanded direction, into the next tile.
    with Commander(zenoh_router, swarm, 0, vx_m_s=0.4, vy_m_s=0.0) as commander:
        wait_for(
            lambda: poses.robot(0)[1] == (2, 1) and poses.robot(0)[2] > 2.3,
            15.0,
            "robot 0 to drive +x into tile (2, 1)",
            abort=spawn.died,
        )
    # Every command was taken from the world's channel and accepted; none went missing.
    wait_for(
        lambda: status.latest().counters["commands"] == commander.sent,
        5.0,
        f"the world to count the {commander.sent} commands sent",
        abort=spawn.died,
    )
    counters = status.latest().counters
    assert counters["commands_lost"] == 0 and counters["command_ring_full"] == 0, counters
    _, _, x, y, _ = poses.robot(0)
    assert abs(y - 1.5) <= PIXEL_M
    _, _, x1, y1, _ = poses.robot(1)
    assert abs(x1 - 3.5) <= PIXEL_M and abs(y1 - 2.5) <= PIXEL_M  # never commanded

    # Once its commands stop, the robot is halted: reported by the world, and it stays put.
    before = len(status)

    def halted_report():
        return next((s for s in status.messages()[before:] if 0 in s.halted.tolist()), None)

    report = wait_for(halted_report, 5.0, "the world to report robot 0 halted", abort=spawn.died)
    wait_for(
        lambda: poses.robot(0)[0] >= report.stamp_s, 5.0, "a frame after the halt", abort=spawn.died
    )
    halted_stamp, _, halted_x, _, _ = poses.robot(0)
    wait_for(
        lambda: poses.robot(0)[0] >= halted_stamp + 0.5,
        10.0,
        "half a second more",
        abort=spawn.died,
    )
    assert poses.robot(0)[2] == halted_x
    # Stopped about command_timeout_s (0.3 s at 0.4 m/s) after the last command, not at the wall.
    assert halted_x - x < 0.25

    # Bad commands are counted and dropped; the world keeps running.
    session = zenoh_router.session
    good = dict(robot=0, seq=10**6, stamp_s=0.0, pose_stamp_s=0.0)
    nan_body = msgpack.unpackb(
        Command(**good, law="single_integrator", vx_m_s=0.0, vy_m_s=0.0).encode()
    )
    nan_body["vx_m_s"] = math.nan
    session.put(wire.cmd_key(swarm, 0), b"\x93garbage")
    session.put(wire.cmd_key(swarm, 0), msgpack.packb(nan_body))
    session.put(
        wire.cmd_key(swarm, 0), Command(**good, law="unicycle", v_m_s=1.0, omega_rad_s=0.0).encode()
    )
    session.put(
        wire.cmd_key(swarm, 1),
        Command(**good, law="single_integrator", vx_m_s=1.0, vy_m_s=0.0).encode(),
    )
    session.put(
        wire.cmd_key(swarm, 99),
        Command(**{**good, "robot": 99}, law="single_integrator", vx_m_s=1.0, vy_m_s=0.0).encode(),
    )
    session.put(f"anicov/{swarm}/cmd/zero", b"\x80")
    expected = {
        "not_msgpack",
        "not_finite",
        "wrong_law",
        "key_mismatch",
        "unknown_robot",
        "bad_key",
    }
    wait_for(
        lambda: expected <= set(status.latest().drops),
        5.0,
        f"the world to count drops {sorted(expected)}",
        abort=spawn.died,
    )
    assert all(status.latest().drops[kind] == 1 for kind in expected)
    assert world.alive

    # A bad truth payload is dropped by the tracker, which keeps publishing.
    session.put(wire.truth_key(swarm), b"\xc1")
    wait_for(
        lambda: "dropped not_msgpack" in tracker.stderr(),
        5.0,
        "the tracker's drop log",
        abort=spawn.died,
    )
    seen = max(poses.frames())
    wait_for(
        lambda: max(poses.complete()[-1].values(), key=lambda p: p.seq).seq > seen + 3,
        5.0,
        "more pose frames after the bad payloads",
        abort=spawn.died,
    )
    assert poses.robot(0)[2] == halted_x  # the bad commands moved nothing

    # SIGINT stops each process cleanly.
    assert tracker.stop() == 0 and tracker.stopped_by == "SIGINT", tracker.tail()
    assert world.stop() == 0 and world.stopped_by == "SIGINT", world.tail()
    assert "world stopped" in world.stderr() and "tracker stopped" in tracker.stderr()


def test_world_and_tracker_unicycle(tmp_path, spawn, zenoh_router, swarm, inbox):
    world_config, tracker_config = _write_configs(tmp_path, "unicycle", theta_rad=math.pi / 2)
    world, tracker, status, poses = _start(
        spawn, zenoh_router, swarm, world_config, tracker_config, inbox
    )
    with Commander(zenoh_router, swarm, 0, v_m_s=0.4, omega_rad_s=0.0):
        wait_for(
            lambda: poses.robot(0)[3] > 2.2,
            15.0,
            "robot 0 to drive along its heading +y",
            abort=spawn.died,
        )
    _, tile, x, _, theta = poses.robot(0)
    assert tile == (1, 2) and abs(x - 1.5) <= PIXEL_M and abs(theta - math.pi / 2) < 1e-9
    world.send(signal.SIGTERM)
    assert world.wait(10.0) == 0, world.tail()
    assert tracker.stop() == 0 and tracker.stopped_by == "SIGINT"
