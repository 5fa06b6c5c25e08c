"""Malformed payloads through a real Zenoh session into a running swarm (``anicov run``).

The test process hosts the router; ``anicov run --connect`` puts a 3-robot
single-integrator swarm (recorder, world, tracker, agents) on it. While the robots move,
the test publishes a few thousand seeded, malformed payloads on the agents' pose tiles
(``poses/*/*``), the world's command keys (``cmd/*``) and the tracker's ``truth``:
random bytes, truncated msgpack, wrong types, missing fields, NaN and infinities, a wrong
wire version, payloads over 1 MiB, bad keys, commands for the wrong robot or law,
out-of-region poses and duplicate or reordered sequence numbers.

Then: every process still publishes; the world counts each dropped command by the kind
predicted from the payload (exactly: one subscriber, publisher-side ``BLOCK``), the
tracker's log counts each dropped truth payload exactly, every agent's status counts the
pose kinds; nothing reached a handler as an exception; the run ends converged within 1 %
of the centralized optimum from the same start.
"""

from __future__ import annotations

import ast
import json
import random
import re
import time
from collections import Counter

import msgpack
import numpy as np
import pytest
import zenoh

from anicov.study.simulate import Law
from anicov.wire import (
    WIRE_VERSION,
    Command,
    PoseFrame,
    Status,
    TileGrid,
    TruthFrame,
    WireError,
    WorldStatus,
    cmd_key,
    pose_key,
    pose_wildcard,
    status_wildcard,
    truth_key,
    world_status_key,
)
from deploy import process_configs
from deploy.run_child import start_run
from deploy.scenario import load_scenario, scenario_path
from deploy.waiting import wait_for

from .launch import RUN_TIMEOUT_S, assert_no_orphans
from .test_run import CENTRAL_DT_S, centralized_final_cost

pytestmark = [pytest.mark.integration, pytest.mark.slow]

SEED = 20240605
PAYLOADS_PER_CHANNEL = 1500
HUGE_BYTES = (1 << 20) + 4096
STARTUP_S = 120.0
N = 3


def scenario_text(swarm: str) -> str:
    """paper-5.1 with three of its robots, on the test's swarm name.

    The agents keep every pose sample between two ticks (a deep ``pose_queue_frames``):
    by default they examine only the newest few per tile, and this test wants every
    malformed one examined and counted.
    """
    text = scenario_path("paper-5.1").read_text()
    text = text.replace('name = "paper-5.1"', f'name = "bad-input"\nswarm = "{swarm}"')
    text = text.replace("[agent]\n", "[agent]\npose_queue_frames = 5000\n")
    return text.replace(
        "poses = [[0.30, 0.20, 0.0], [0.80, 0.35, 0.0], [0.25, 0.70, 0.0], [0.65, 0.85, 0.0]]",
        "poses = [[0.30, 0.20, 0.0], [0.80, 0.35, 0.0], [0.25, 0.70, 0.0]]",
    )


# -- the malformed payloads ------------------------------------------------------------------


def _mutations(rng: random.Random, body: dict) -> bytes:
    """One malformed variant of a valid message ``body`` (a msgpack map)."""
    body = dict(body)
    fields = [k for k in body if k not in ("v", "kind")]
    choice = rng.randrange(9)
    if choice == 0:  # random bytes
        return rng.randbytes(rng.randrange(1, 200))
    if choice == 1:  # truncated msgpack
        data = msgpack.packb(body, use_bin_type=True)
        return data[: rng.randrange(1, len(data))]
    if choice == 2:  # a wrong type in one field
        body[rng.choice(fields)] = rng.choice(["x", b"\x00", {"a": 1}, True, None, [[1], 2]])
    elif choice == 3:  # a missing field
        del body[rng.choice(fields)]
    elif choice == 4:  # NaN / infinities where numbers go
        numeric = [k for k in fields if isinstance(body[k], float)]
        body[rng.choice(numeric)] = rng.choice([float("nan"), float("inf"), -float("inf")])
    elif choice == 5:  # wrong wire version
        body["v"] = rng.choice([0, WIRE_VERSION - 1, WIRE_VERSION + 7, "1", None, True])
    elif choice == 6:  # wrong kind, or not a map at all
        wrong = [[1, 2], "poses", 3.5, {"v": WIRE_VERSION, "kind": "nope"}]
        return msgpack.packb(rng.choice(wrong))
    elif choice == 7:  # columns of inconsistent length
        arrays = [k for k in fields if isinstance(body[k], list)]
        if arrays:
            body[rng.choice(arrays)] = [0.0] * 7
        else:
            body[rng.choice(fields)] = [1.0, 2.0, 3.0]
    else:  # negative / out-of-range integers
        ints = [k for k in fields if isinstance(body[k], int) and not isinstance(body[k], bool)]
        body[rng.choice(ints) if ints else rng.choice(fields)] = rng.choice([-1, 2**40, 2**64 - 1])
    return msgpack.packb(body, use_bin_type=True)


def _huge(body: dict) -> bytes:
    return msgpack.packb({**body, "pad": b"\x00" * HUGE_BYTES}, use_bin_type=True)


def decode_kind(message_type, payload: bytes) -> str | None:
    """The drop kind the decoder gives ``payload`` (None: it decodes)."""
    try:
        message_type.decode(payload)
    except WireError as exc:
        return exc.kind
    return None


def command_body(
    robot: int, seq: int = 0, law: str = "single_integrator", sensor_theta_rad: float | None = None
) -> dict:
    pair = (
        {"vx_m_s": 0.0, "vy_m_s": 0.0}
        if law == "single_integrator"
        else {"v_m_s": 0.0, "omega_rad_s": 0.0}
    )
    return msgpack.unpackb(
        Command(
            robot=robot,
            seq=seq,
            stamp_s=0.5,
            pose_stamp_s=0.4,
            law=law,
            sensor_theta_rad=sensor_theta_rad,
            **pair,
        ).encode()
    )


def pose_body(tile, seq: int = 0, ids=(1,), xy=(0.5, 0.5)) -> dict:
    n = len(ids)
    return msgpack.unpackb(
        PoseFrame(
            stamp_s=0.25,
            seq=seq,
            tile=tile,
            ids=list(ids),
            x_m=[xy[0]] * n,
            y_m=[xy[1]] * n,
            theta_rad=[0.0] * n,
        ).encode()
    )


def truth_body() -> dict:
    return msgpack.unpackb(
        TruthFrame(
            stamp_s=0.1,
            seq=3,
            radius_m=0.05,
            ids=[0, 1],
            x_m=[0.1, 0.2],
            y_m=[0.3, 0.4],
            theta_rad=[0.0, 0.0],
            sensor_theta_rad=[0.5, -0.5],
        ).encode()
    )


class Fuzzer:
    """Seeded malformed traffic, with the drop kinds the receivers must count."""

    def __init__(self, session: zenoh.Session, swarm: str, grid: TileGrid) -> None:
        self.session = session
        self.swarm = swarm
        self.rng = random.Random(SEED)
        self.tiles = list(grid.all_tiles())
        self.world_expected: Counter[str] = Counter()
        self.tracker_expected: Counter[str] = Counter()
        self.pose_kinds: Counter[str] = Counter()
        self.sent = 0

    def put(self, key: str, payload: bytes) -> None:
        self.session.put(key, payload, congestion_control=zenoh.CongestionControl.BLOCK)
        self.sent += 1

    def commands(self) -> None:
        rng = self.rng
        for i in range(PAYLOADS_PER_CHANNEL):
            robot = rng.randrange(N)
            key = cmd_key(self.swarm, robot)
            r = i % 10
            if r == 0:  # a valid command for the wrong robot of its key
                other = (robot + 1) % N
                payload, kind = msgpack.packb(command_body(other)), "key_mismatch"
            elif r == 1:  # a valid command for a robot that does not exist
                key = cmd_key(self.swarm, 97)
                payload, kind = msgpack.packb(command_body(97)), "unknown_robot"
            elif r == 2:  # the other law
                payload, kind = msgpack.packb(command_body(robot, law="unicycle")), "wrong_law"
            elif r == 3:  # a replayed (old) sequence number
                payload, kind = msgpack.packb(command_body(robot, seq=0)), "out_of_order"
            elif r == 4:  # not a robot id in the key
                key = f"anicov/{self.swarm}/cmd/{rng.choice(['x', '-1', '1.5', '99999999999'])}"
                payload, kind = msgpack.packb(command_body(robot)), "bad_key"
            elif i < 4:
                payload = _huge(command_body(robot))
                kind = decode_kind(Command, payload)
            else:  # (the sensor set point too is a field to spoil)
                payload = _mutations(rng, command_body(robot, sensor_theta_rad=0.25))
                kind = decode_kind(Command, payload)
            if kind is None:
                continue  # a mutation that happens to be valid: not sent (it would steer)
            self.world_expected[kind] += 1
            self.put(key, payload)

    def truth(self) -> None:
        key = truth_key(self.swarm)
        for i in range(PAYLOADS_PER_CHANNEL):
            payload = _huge(truth_body()) if i < 4 else _mutations(self.rng, truth_body())
            kind = decode_kind(TruthFrame, payload)
            if kind is None:
                continue
            self.tracker_expected[kind] += 1
            self.put(key, payload)

    def poses(self, latest_seq) -> None:
        rng = self.rng
        for tile in self.tiles:  # one huge payload on every tile, so every agent gets one
            payload = _huge(pose_body(tile))
            self.pose_kinds[decode_kind(PoseFrame, payload)] += 1
            self.put(pose_key(self.swarm, *tile), payload)
        for i in range(PAYLOADS_PER_CHANNEL):
            tile = rng.choice(self.tiles)
            key = pose_key(self.swarm, *tile)
            r = i % 25
            if r == 0:  # a replayed frame (seq 0) of the tile: out of order
                payload, kind = msgpack.packb(pose_body(tile, ids=())), "out_of_order"
            elif r == 1:  # a frame on another tile's key
                other = (tile[0] + 1, tile[1])
                payload, kind = msgpack.packb(pose_body(other, ids=())), "tile_mismatch"
            elif r == 2:  # a tile outside the tracker's grid
                key = pose_key(self.swarm, 50, 50)
                payload, kind = msgpack.packb(pose_body((50, 50))), "tile_outside_grid"
            elif r == 3 and i % 100 == 3:  # the next frame, with a robot far outside Q
                seq = latest_seq() + 1
                payload = msgpack.packb(pose_body(tile, seq=seq, ids=(2,), xy=(50.0, -50.0)))
                kind = "out_of_region"
            else:
                payload = _mutations(rng, pose_body(tile))
                kind = decode_kind(PoseFrame, payload)
            if kind is None:
                continue
            self.pose_kinds[kind] += 1
            self.put(key, payload)


# -- the test --------------------------------------------------------------------------------


def test_thousands_of_malformed_payloads_are_counted_and_the_swarm_still_converges(
    tmp_path, zenoh_router, swarm, inbox
):
    scenario_file = tmp_path / "bad-input.toml"
    scenario_file.write_text(scenario_text(swarm))
    scenario = load_scenario(scenario_file)
    grid = TileGrid.from_region(scenario.region, process_configs.tile_size_m(scenario))
    statuses = inbox(status_wildcard(swarm), Status.decode)
    world = inbox(world_status_key(swarm), WorldStatus.decode)
    seqs: list[int] = [0]

    def on_pose(sample: zenoh.Sample) -> None:
        try:
            seqs.append(max(seqs[-1], PoseFrame.decode(sample.payload.to_bytes()).seq))
        except WireError:
            pass

    poses_sub = zenoh_router.session.declare_subscriber(pose_wildcard(swarm), on_pose)
    out = tmp_path / "run"
    run = start_run(scenario_file, out, "--connect", zenoh_router.endpoint)
    try:

        def running() -> bool:
            return {s.robot for s in statuses.messages()} == set(range(N)) and len(world) > 0

        wait_for(
            running,
            STARTUP_S,
            "three agents' status and the world's",
            abort=lambda: (
                f"launcher exited: {run.output()[-3000:]}" if run.popen.poll() is not None else None
            ),
        )
        assert world.latest().drops == {}
        fuzzer = Fuzzer(zenoh_router.session, swarm, grid)
        started = time.monotonic()
        fuzzer.commands()
        fuzzer.truth()
        fuzzer.poses(lambda: seqs[-1])
        fuzz_s = time.monotonic() - started
        print(
            f"\nsent {fuzzer.sent} malformed payloads in {fuzz_s:.2f} s; world "
            f"{dict(fuzzer.world_expected)}; tracker {dict(fuzzer.tracker_expected)}; "
            f"poses {dict(fuzzer.pose_kinds)}"
        )
        assert fuzzer.sent > 4000

        # the world counts every dropped command, by kind, and keeps publishing
        wait_for(
            lambda: world.latest().drops == dict(fuzzer.world_expected),
            30,
            "the world's drop counts to match what was sent",
            abort=lambda: None if run.popen.poll() is None else "launcher exited",
        )
        # every agent still publishes and counts the malformed pose frames it received
        after = {r: max(s.seq for s in statuses.messages() if s.robot == r) for r in range(N)}
        wait_for(
            lambda: all(
                any(s.robot == r and s.seq > after[r] + 5 for s in statuses.messages())
                for r in range(N)
            ),
            30,
            "more status from every agent after the fuzz",
        )
        last = {s.robot: s for s in statuses.messages()}
        for robot, status in last.items():
            assert "handler_error" not in status.drops, (robot, status.drops)
            assert status.drops.get("not_msgpack", 0) > 0, (robot, status.drops)
            assert status.drops.get("too_large", 0) > 0, (robot, status.drops)
            assert sum(status.drops.values()) > 50, (robot, status.drops)
        union = Counter()
        for status in last.values():
            union.update(status.drops)
        for kind in (
            "not_msgpack",
            "bad_type",
            "missing_field",
            "not_finite",
            "version",
            "wrong_kind",
            "bad_shape",
            "too_large",
            "out_of_order",
            "tile_mismatch",
            "out_of_region",
        ):  # (tile_outside_grid: only a wildcard subscriber hears
            # it, and these agents are scoped to their tiles by then)
            assert union[kind] > 0, (kind, dict(union))
        assert "handler_error" not in world.latest().drops

        code = run.wait(RUN_TIMEOUT_S)
        assert code == 0, run.output()[-4000:]
    finally:
        poses_sub.undeclare()
        if run.popen.poll() is None:
            run.popen.kill()
            run.popen.wait()
    assert_no_orphans(out)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["converged"] and summary["recording_complete"], summary
    assert set(summary["exit_codes"].values()) == {0}, summary["exit_codes"]
    reference = centralized_final_cost(
        scenario, scenario.robots.xy_m, Law("euler", scenario.agent.gain_1_s, CENTRAL_DT_S)
    )
    assert abs(summary["final_cost"] - reference) <= 0.01 * reference, (summary, reference)

    # the tracker counted every dropped truth payload, by kind (its last log line)
    log_text = (out / "logs" / "tracker.log").read_text()
    match = re.search(r"tracker stopped after .*; drops (\{.*\})", log_text)
    assert match, log_text[-2000:]
    tracker_drops = ast.literal_eval(match.group(1))
    assert tracker_drops == dict(fuzzer.tracker_expected)
    assert "dropped not_msgpack" in log_text  # logged once per kind
    assert log_text.count("dropped not_msgpack") == 1
    # nothing else went wrong in any process
    for path in (out / "logs").glob("*.log"):
        assert "Traceback" not in path.read_text(), path
    assert np.isfinite(summary["final_cost"])
