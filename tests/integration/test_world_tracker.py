"""The world and the tracker as real processes over Zenoh on explicit loopback endpoints."""

from __future__ import annotations

import json
import math
import signal
import threading
from collections import defaultdict
from itertools import pairwise

import msgpack
import numpy as np
import pytest

from anicov import wire
from anicov.wire import Command, PoseFrame, TileGrid, TruthFrame, WorldStatus
from deploy.waiting import wait_for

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

    ``fields`` are the command's velocity (and optional ``sensor_theta_rad``) fields;
    :meth:`update` changes them from the next command on. ``sent`` counts the commands
    published (their ``seq`` runs 0, 1, ...).
    """

    def __init__(self, router, swarm, robot, **fields):
        self.sent = 0
        self._fields = fields
        self._stop = threading.Event()
        self._thread = threading.Thread(
            target=self._run, args=(router.session, swarm, robot), daemon=True
        )

    def update(self, **changes):
        """Publish ``changes`` to the fields from the next command on."""
        self._fields = {**self._fields, **changes}

    def _run(self, session, swarm, robot):
        seq = 0
        while not self._stop.wait(0.05):
            fields = self._fields
            law = "unicycle" if "v_m_s" in fields else "single_integrator"
            command = Command(
                robot=robot, seq=seq, stamp_s=0.0, pose_stamp_s=0.0, law=law, **fields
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


def test_world_steps_the_sensor_mounts_and_reports_them_in_the_truth(
    tmp_path, spawn, zenoh_router, swarm, inbox
):
    """Robot 0 has a turret, 1 a body mount, 2 a world-fixed sensor; truth reports them all.

    The turret turns to the commanded angle at the rate limit, the shorter way modulo pi;
    a set point for a robot without a turret is counted as ``no_turret`` and moves nothing.
    """
    rate_rad_s, dt_s = 0.8, 0.01
    world = {
        "region": REGION,
        "model": "unicycle",
        "robots": [
            {"id": 0, "x_m": 1.5, "y_m": 1.5, "mount": {"kind": "turret", "theta_rad": 0.2}},
            {
                "id": 1,
                "x_m": 3.5,
                "y_m": 2.5,
                "theta_rad": 1.0,
                "mount": {"kind": "body", "offset_rad": 0.5},
            },
            {"id": 2, "x_m": 0.5, "y_m": 0.5, "mount": {"kind": "world", "theta_rad": -0.7}},
        ],
        "max_sensor_rate_rad_s": rate_rad_s,
        "physics_rate_hz": 1 / dt_s,
        "truth_rate_hz": 1 / dt_s,
        "command_timeout_s": 0.3,
        "status_period_s": 0.25,
    }
    (tmp_path / "world.json").write_text(json.dumps(world))
    truth = inbox(wire.truth_key(swarm), TruthFrame.decode)
    status = inbox(wire.world_status_key(swarm), WorldStatus.decode)
    flags = [*zenoh_router.client_args, "--swarm", swarm]
    spawn("sim_world", "--world-config", tmp_path / "world.json", *flags, name="world")
    wait_for(lambda: len(truth), STARTUP_S, "a truth frame", abort=spawn.died)

    def history(robot):
        """``[(stamp_s, heading, sensor_theta_rad)]`` of ``robot`` in the truth so far."""
        rows = []
        for frame in truth.messages():
            i = frame.ids.tolist().index(robot)
            rows.append((frame.stamp_s, frame.theta_rad[i], frame.sensor_theta_rad[i]))
        return sorted(rows)

    def turret_at(angle_rad):
        return lambda: next((row for row in history(0) if abs(row[2] - angle_rad) < 1e-9), None)

    def slewed(start_rad, end_rad):
        """Simulated seconds the turret took from ``start_rad`` to ``end_rad``."""
        rows = history(0)
        reached = next(t for t, _, a in rows if abs(a - end_rad) < 1e-9)
        left = max(t for t, _, a in rows if abs(a - start_rad) < 1e-9 and t < reached)
        return reached - left

    assert [history(robot)[0][2] for robot in (0, 1, 2)] == pytest.approx([0.2, 1.5, -0.7])
    wait_for(lambda: history(0)[-1][0] >= 0.3, 10.0, "0.3 s of truth", abort=spawn.died)
    assert {a for _, _, a in history(0)} == {0.2}  # no set point yet: the turret holds

    with (
        Commander(zenoh_router, swarm, 0, v_m_s=0.0, omega_rad_s=0.0, sensor_theta_rad=1.2) as aim,
        Commander(zenoh_router, swarm, 1, v_m_s=0.0, omega_rad_s=1.0, sensor_theta_rad=0.0) as spin,
    ):
        wait_for(turret_at(1.2), 10.0, "the turret to reach 1.2 rad", abort=spawn.died)
        # -1.2 rad is the axis of pi - 1.2 = 1.94 rad: the shorter way is +0.74 rad, not -2.4
        aim.update(sensor_theta_rad=-1.2)
        wait_for(
            turret_at(math.pi - 1.2), 10.0, "the turret to reach pi - 1.2 rad", abort=spawn.died
        )
    session = zenoh_router.session
    robot_2 = Command(
        robot=2,
        seq=0,
        stamp_s=0.0,
        pose_stamp_s=0.0,
        law="unicycle",
        v_m_s=0.0,
        omega_rad_s=0.0,
        sensor_theta_rad=1.0,
    )
    session.put(wire.cmd_key(swarm, 2), robot_2.encode())
    wait_for(
        lambda: status.latest().counters["commands"] == aim.sent + spin.sent + 1,
        5.0,
        "the world to count every command sent",
        abort=spawn.died,
    )

    # the turret: never faster than the limit; each slew took its gap over the rate
    rows = history(0)
    slopes = [abs(a1 - a0) / (t1 - t0) for (t0, _, a0), (t1, _, a1) in pairwise(rows)]
    assert max(slopes) == pytest.approx(rate_rad_s, rel=1e-6)
    for start, end in ((0.2, 1.2), (1.2, math.pi - 1.2)):
        assert abs(end - start) / rate_rad_s - 1e-6 <= slewed(start, end)
        assert slewed(start, end) <= abs(end - start) / rate_rad_s + 2 * dt_s
    assert all(0.2 <= a <= math.pi - 1.2 + 1e-9 for _, _, a in rows)  # never the long way
    # the body mount turned with the robot; the world mount never moved
    spun = history(1)
    headings = np.unwrap([heading for _, heading, _ in spun])
    assert headings[-1] - headings[0] > 1.0  # the robot turned by more than a radian
    for _, heading, sensor in spun:
        assert abs(math.remainder(sensor - heading - 0.5, 2 * math.pi)) < 1e-9
    assert {a for _, _, a in history(2)} == {-0.7}
    # set points for robots without a turret: counted, the rest of the command applied
    wait_for(
        lambda: status.latest().drops.get("no_turret") == spin.sent + 1,
        5.0,
        f"the world to count {spin.sent + 1} no_turret drops",
        abort=spawn.died,
    )
    assert set(status.latest().drops) == {"no_turret"}
