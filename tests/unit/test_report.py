"""``anicov report`` on a synthetic recording written with the recorder's own MCAP writer.

Three robots move in straight lines; robot 2 is killed at t = 2 s, its token vanishes,
and the survivors drop it from their neighbours about 0.3 s later. Every figure the summary
states is checked against the geometry core.
"""

from __future__ import annotations

import argparse
import json
import sys

import msgpack
import numpy as np
import pytest

from anicov.geometry import grid_partition, partition
from anicov.wire import Command, Event, PoseFrame, Status, TruthFrame, WorldStatus
from deploy import report
from deploy.recorder import McapLog, Received, liveliness_payload
from deploy.recording import read_recording
from deploy.scenario import parse_scenario

SCENARIO = """
name = "synthetic"
region = [[0, 0], [2, 0], [2, 2], [0, 2]]
sensor = { a = 2.0, b = 1.0, theta = 0.3 }
[robots]
poses = [[0.2, 0.2], [0.4, 0.3], [0.3, 0.6]]
[agent]
gain_1_s = 1.0
"""
SWARM = "synth"
BASE_NS = 1_800_000_000 * 10**9
FRAME_S = 0.1
FRAMES = 51  # 0 .. 5 s
KILL_S = 2.0
DETECTED_S = 0.25  # the first status without robot 2 is the one of the frame at 2.3 s
START = np.array([[0.2, 0.2], [0.4, 0.3], [0.3, 0.6]])
END = np.array([[0.5, 1.5], [1.5, 0.5], [0.3, 0.6]])


def ns(sim_s: float) -> int:
    """Receive time of sim time ``sim_s`` (time scale 1)."""
    return BASE_NS + round(sim_s * 1e9)


def positions(sim_s: float) -> np.ndarray:
    """Robots 0, 1 move linearly over 4 s; robot 2 never moves."""
    return START + min(sim_s / 4.0, 1.0) * (END - START)


def write_recording(path, complete: bool = True) -> None:
    log = McapLog(path, {"swarm": SWARM}, SCENARIO)

    def put(key, message, sim_s):
        log.write(Received(f"anicov/{SWARM}/{key}", message.encode(), ns(sim_s)))

    def event(name, sim_s, robot=None, **detail):
        put("event", Event(stamp_s=sim_s, name=name, robot=robot, detail=json.dumps(detail)), sim_s)

    for robot in range(3):
        log.write(Received(f"anicov/{SWARM}/alive/{robot}", liveliness_payload(True), ns(-1)))
    event("run_start", 0.0)
    for k in range(FRAMES):
        t = k * FRAME_S
        xy = positions(t)
        put(
            "truth",
            TruthFrame(
                stamp_s=t,
                seq=k,
                radius_m=0.05,
                ids=[0, 1, 2],
                x_m=xy[:, 0],
                y_m=xy[:, 1],
                theta_rad=[0, 0, 0],
            ),
            t + 0.001,
        )
        for robot in (0, 1, 2) if t < KILL_S else (0, 1):
            knows_2 = t < KILL_S + DETECTED_S or robot == 2
            neighbours = [r for r in (0, 1, 2) if r != robot and (r != 2 or knows_2)]
            put(
                f"status/{robot}",
                Status(
                    robot=robot,
                    seq=k,
                    stamp_s=t,
                    position=xy[robot],
                    centroid=xy[robot],
                    mass=1.0,
                    cost=0.1,
                    cell=np.zeros((0, 2)),
                    neighbours=neighbours,
                    certified=True,
                    converged=t > 4.0,
                    stale=False,
                    drops={},
                    rate_hz=10.0,
                ),
                t + 0.002,
            )
        if k == 10:
            put(
                "world/status",
                WorldStatus(
                    stamp_s=t, seq=0, halted=[], collisions=[[0, 1]], drops={}, counters={}
                ),
                t,
            )
        if t == KILL_S:
            event("kill", t + 0.003, robot=2, trigger="at_s=2")
            log.write(Received(f"anicov/{SWARM}/alive/2", liveliness_payload(False), ns(t + 0.01)))
    log.flush()  # what a recorder has on disk when it dies here
    event("run_stop", 5.0, reason="converged")
    event("run_end", 5.1, exit_codes={"agent-0": 0, "agent-1": 0, "agent-2": -9})
    if complete:
        log.close()


@pytest.fixture
def run_dir(tmp_path):
    write_recording(tmp_path / "run.mcap")
    return tmp_path


def test_the_summary_states_what_happened(run_dir):
    summary = report.build(run_dir)
    scenario = parse_scenario(SCENARIO)
    final = positions(5.0)
    expected = partition(
        scenario.shared_sensor, scenario.region, final[:2], scenario.density
    ).total_cost
    assert summary["final_cost"] == pytest.approx(expected, rel=1e-12)
    assert summary["final_positions"] == {"0": final[0].tolist(), "1": final[1].tolist()}
    assert summary["failed_robots"] == [2]
    assert summary["converged"] and summary["stop_reason"] == "converged"
    assert summary["exit_codes"]["agent-2"] == -9
    assert summary["collisions"] == [[0, 1]]
    assert summary["recording_complete"]
    (kill,) = summary["events"]
    assert (kill["action"], kill["robot"], kill["trigger"]) == ("kill", 2, "at_s=2")
    assert kill["t_s"] == pytest.approx(KILL_S + 0.002, abs=1e-6)
    assert kill["detection_s"] == pytest.approx(2.3 + 0.002 - (KILL_S + 0.003), abs=1e-6)
    distances = np.linalg.norm(positions(0.0)[:, None] - positions(0.0)[None], axis=-1)
    assert summary["min_distance_m"] <= distances[np.triu_indices(3, 1)].min() + 1e-12
    for name in ("summary.json", "trajectories.png", "cost.png", "min_distance.png"):
        assert (run_dir / name).stat().st_size > 0
    assert json.loads((run_dir / "summary.json").read_text()) == summary


def test_cost_is_the_exact_partition_of_the_robots_alive_at_each_instant(run_dir):
    recording = read_recording(run_dir / "run.mcap")
    run = report.series(recording)
    scenario = recording.scenario
    for index, cost in zip(run.cost_index, run.cost, strict=True):
        t = recording.truth.sim_s[index]
        alive = [0, 1] if recording.truth.log_ns[index] > ns(KILL_S + 0.01) else [0, 1, 2]
        assert run.alive[index].tolist() == [r in alive for r in range(3)]
        xy = positions(t)[alive]
        assert cost == pytest.approx(
            partition(scenario.shared_sensor, scenario.region, xy, scenario.density).total_cost,
            rel=1e-12,
        )


def test_settling_time_is_the_first_time_the_cost_stays_in_the_band():
    sim_s = np.arange(6.0)
    cost = np.array([10.0, 3.0, 1.2, 1.05, 1.09, 1.0])
    assert report.settling_time_s(sim_s, cost, 1.0) == 3.0
    assert report.settling_time_s(sim_s, np.ones(6), 1.0) == 0.0


def test_a_recording_cut_short_still_reads(tmp_path):
    write_recording(tmp_path / "run.mcap", complete=False)
    recording = read_recording(tmp_path / "run.mcap")
    assert not recording.complete
    assert len(recording.truth.sim_s) > 0


def test_payloads_are_filed_by_kind_and_bad_ones_are_counted_on_reading(tmp_path):
    log = McapLog(tmp_path / "run.mcap", {"swarm": SWARM}, SCENARIO)
    key = f"anicov/{SWARM}/status/0"
    status = Status(
        robot=0,
        seq=0,
        stamp_s=0.0,
        position=[0.2, 0.2],
        centroid=[0.2, 0.2],
        mass=1.0,
        cost=0.1,
        cell=np.zeros((0, 2)),
        neighbours=[1],
        certified=True,
        converged=False,
        stale=False,
        drops={},
        rate_hz=10.0,
    ).encode()
    filed = [
        log.write(Received(key, payload, ns(0.1 * k)))
        for k, payload in enumerate(
            [
                status,
                b"\x93garbage",  # not a wire message, on a key that carried statuses
                msgpack.packb({"kind": "status", "v": 1}),  # another layout: unpacked to find out
                status[:-1],  # the head of a status: filed under its kind without being unpacked
                status,
            ]
        )
    ]
    assert filed == ["status", "invalid", "status", "status", "status"]
    truth = TruthFrame(
        stamp_s=0.0,
        seq=0,
        radius_m=0.05,
        ids=[0, 1, 2],
        x_m=[0.2, 0.4, 0.3],
        y_m=[0.2, 0.3, 0.6],
        theta_rad=[0, 0, 0],
    )
    log.write(Received(f"anicov/{SWARM}/truth", truth.encode(), ns(0.0)))
    log.close()
    recording = read_recording(tmp_path / "run.mcap")
    assert recording.counts == {"status": 4, "invalid": 1, "truth": 1, "undecodable": 2}
    assert len(recording.statuses) == 2


def test_a_folder_without_a_recording_is_a_clear_error(tmp_path, capsys):
    assert report.run(argparse.Namespace(run_dir=tmp_path)) == 2
    assert "run.mcap" in capsys.readouterr().err


@pytest.mark.parametrize("corner", [[0.0, 0.0], [2.0, 1.0], [0.7, 0.0]])
def test_robots_on_the_boundary_still_get_exact_cells(corner):
    scenario = parse_scenario(SCENARIO)
    xy = np.array([corner, [1.0, 1.2], [1.6, 0.4], [0.4, 1.7]])
    cells = partition(scenario.shared_sensor, scenario.region, xy, scenario.density)
    assert np.sum(cells.mass) == pytest.approx(scenario.region.area, rel=1e-12)
    for cell in cells.cells:
        assert np.all(scenario.region.contains(cell, tol=1e-9))
    grid = grid_partition(
        [scenario.shared_sensor] * 4, scenario.region, xy, scenario.density, 0.002
    )
    assert cells.total_cost == pytest.approx(grid.total_cost, abs=grid.cost_error.sum())


def test_the_report_survives_robots_pressed_onto_one_point(tmp_path, monkeypatch):
    """Two bodies on one spot have no partition; the figures say so instead of failing."""
    monkeypatch.setattr(
        sys.modules[__name__], "END", np.array([[1.0, 1.0], [1.0, 1.0], [0.3, 0.6]])
    )
    write_recording(tmp_path / "run.mcap")
    summary = report.build(tmp_path)
    assert (tmp_path / "trajectories.png").stat().st_size > 0
    assert summary["final_positions"]


# -- overlapping failures -----------------------------------------------------------------
# Six robots. Robots 3, 4, 5 are killed by hand together at t = 2 s: their tokens vanish
# 10 ms apart and the launcher announces each exit 50 ms later, in one loop pass (events
# 0.1 ms apart). Robot 5 sends one more status, still listing everyone, between the first
# and its own death. Survivors drop the dead at their own ticks (DROPS, frame numbers).
# Robot 2 drops them last and is then killed on schedule at t = 4 s; robots 0, 1 drop it.

SIX = """
name = "overlapping"
region = [[0, 0], [2, 0], [2, 2], [0, 2]]
sensor = { a = 2.0, b = 1.0, theta = 0.3 }
[robots]
poses = [[0.3, 0.3], [1.0, 0.3], [1.7, 0.3], [0.3, 1.7], [1.0, 1.7], [1.7, 1.7]]
[agent]
gain_1_s = 1.0
"""
SIX_XY = np.array([[0.3, 0.3], [1.0, 0.3], [1.7, 0.3], [0.3, 1.7], [1.0, 1.7], [1.7, 1.7]])
VANISH_S = {3: 2.001, 4: 2.011, 5: 2.021}
EXIT_S = 2.07
STATUS_LAG_S = 0.002  # a status of frame t is received at t + 2 ms
DROPS = {0: {3: 21, 4: 21, 5: 21, 2: 42}, 1: {3: 21, 4: 22, 5: 22, 2: 42}, 2: {3: 23, 4: 23, 5: 23}}
LATER_KILL_S = 4.0
RESTART_S = 4.5


def write_overlapping(path, drops=DROPS, restart: bool = False) -> None:
    """The run above; with ``restart`` robot 2 is restarted at 4.5 s and listed again."""
    log = McapLog(path, {"swarm": SWARM}, SIX)

    def put(key, message, at_s):
        log.write(Received(f"anicov/{SWARM}/{key}", message.encode(), ns(at_s)))

    def token(robot, alive, at_s):
        log.write(Received(f"anicov/{SWARM}/alive/{robot}", liveliness_payload(alive), ns(at_s)))

    def event(name, at_s, robot=None, **detail):
        put("event", Event(stamp_s=at_s, name=name, robot=robot, detail=json.dumps(detail)), at_s)

    def status(robot, k, at_s, neighbours):
        put(
            f"status/{robot}",
            Status(
                robot=robot,
                seq=k,
                stamp_s=k * FRAME_S,
                position=SIX_XY[robot],
                centroid=SIX_XY[robot],
                mass=1.0,
                cost=0.1,
                cell=np.zeros((0, 2)),
                neighbours=neighbours,
                certified=True,
                converged=False,
                stale=False,
                drops={},
                rate_hz=10.0,
            ),
            at_s,
        )

    def alive(robot, k):
        if robot in VANISH_S:
            return k * FRAME_S < 2.0
        if robot == 2:
            return k * FRAME_S < LATER_KILL_S or (restart and k * FRAME_S > RESTART_S + 0.1)
        return True

    def listed(robot, k):
        known = [r for r in range(6) if r != robot and k < drops.get(robot, {}).get(r, 10**9)]
        if restart and k * FRAME_S > RESTART_S + 0.2:  # robot 2 is back
            known = sorted({*known, 2} - {robot})
        return known

    for robot in range(6):
        token(robot, True, -1.0)
    event("run_start", 0.0)
    for k in range(FRAMES):
        t = round(k * FRAME_S, 9)
        put(
            "truth",
            TruthFrame(
                stamp_s=t,
                seq=k,
                radius_m=0.05,
                ids=list(range(6)),
                x_m=SIX_XY[:, 0],
                y_m=SIX_XY[:, 1],
                theta_rad=[0] * 6,
            ),
            t + 0.001,
        )
        for robot in range(6):
            if alive(robot, k):
                status(robot, k, t + STATUS_LAG_S, listed(robot, k))
        if k == 20:
            status(5, k, 2.015, [0, 1, 2, 3, 4])  # 5 had not noticed 3 before it died too
            for robot, at_s in VANISH_S.items():
                token(robot, False, at_s)
            for i, robot in enumerate(VANISH_S):
                event("exit", EXIT_S + 1e-4 * i, robot=robot, exit_code=-9)
        if t == LATER_KILL_S:
            event("kill", t + 0.003, robot=2, trigger="at_s=4")
            token(2, False, t + 0.01)
        if restart and t == RESTART_S:
            event("restart", t + 0.003, robot=2, trigger="at_s=4.5")
            token(2, True, t + 0.1)
    event("run_stop", 5.0, reason="max_time")
    event("run_end", 5.1, exit_codes={})
    log.close()


def detections(path) -> dict[int, float | None]:
    recording = read_recording(path)
    run = report.series(recording)
    entries = report.summarize(recording, run)["events"]
    return {e["robot"]: e["detection_s"] for e in entries if "detection_s" in e}


def test_robots_killed_together_get_one_detection_figure_each(tmp_path):
    write_overlapping(tmp_path / "run.mcap")
    found = detections(tmp_path / "run.mcap")
    last_drop_s = 2.3 + STATUS_LAG_S  # robot 2, the slowest survivor, which failed later
    # measured from each token's vanishing (the launcher noticed the exits 50 ms later);
    # robots 4 and 5 died before dropping 3 and are no survivors of it
    assert found[3] == pytest.approx(last_drop_s - VANISH_S[3], abs=1e-6)
    assert found[4] == pytest.approx(last_drop_s - VANISH_S[4], abs=1e-6)
    assert found[5] == pytest.approx(last_drop_s - VANISH_S[5], abs=1e-6)
    # a scheduled kill is announced before its token vanishes: measured from the event
    assert found[2] == pytest.approx(4.2 + STATUS_LAG_S - (LATER_KILL_S + 0.003), abs=1e-6)


def test_the_failure_window_starts_at_the_failure_and_ends_when_the_robot_is_back(tmp_path):
    write_overlapping(tmp_path / "run.mcap", restart=True)
    recording = read_recording(tmp_path / "run.mcap")
    stop_ns = report.end_ns(recording)
    assert report.failure_window(recording, ns(EXIT_S), 3, stop_ns) == (ns(VANISH_S[3]), stop_ns)
    kill_ns = ns(LATER_KILL_S + 0.003)
    assert report.failure_window(recording, kill_ns, 2, stop_ns) == (kill_ns, ns(RESTART_S + 0.003))
    # listed again after its restart: still detected, on the window before it
    assert detections(tmp_path / "run.mcap")[2] == pytest.approx(0.199, abs=1e-6)


def test_a_survivor_that_never_drops_a_robot_leaves_only_that_figure_undefined(tmp_path):
    drops = {**DROPS, 1: {3: 21, 5: 22, 2: 42}}  # robot 1 keeps listing robot 4
    write_overlapping(tmp_path / "run.mcap", drops=drops)
    found = detections(tmp_path / "run.mcap")
    assert found[4] is None
    assert all(found[r] is not None for r in (2, 3, 5)), found


def test_frame_to_command_latency_runs_from_the_first_tile_of_the_frame_to_the_command(tmp_path):
    log = McapLog(tmp_path / "run.mcap", {"swarm": SWARM}, SCENARIO)
    truth = TruthFrame(
        stamp_s=0.0,
        seq=0,
        radius_m=0.05,
        ids=[0, 1, 2],
        x_m=[0.2, 0.4, 0.3],
        y_m=[0.2, 0.3, 0.6],
        theta_rad=[0, 0, 0],
    )
    log.write(Received(f"anicov/{SWARM}/truth", truth.encode(), ns(0.0)))
    expected_s = []
    for k in range(20):
        stamp_s, published_s = k / 30, 0.01 + k / 30
        for tile, delay_s in (((1, 0), 0.002), ((0, 0), 0.0)):  # written out of order
            frame = PoseFrame(
                stamp_s=stamp_s, seq=k, tile=tile, ids=[0], x_m=[0.2], y_m=[0.2], theta_rad=[0.0]
            )
            log.write(
                Received(
                    f"anicov/{SWARM}/poses/{tile[0]}/{tile[1]}",
                    frame.encode(),
                    ns(published_s + delay_s),
                )
            )
        latency_s = 0.005 + 0.004 * k
        command = Command(
            robot=0,
            seq=k,
            stamp_s=stamp_s,
            pose_stamp_s=stamp_s,
            law="single_integrator",
            vx_m_s=0.0,
            vy_m_s=0.0,
        )
        log.write(Received(f"anicov/{SWARM}/cmd/0", command.encode(), ns(published_s + latency_s)))
        expected_s.append(latency_s)
    stray = Command(
        robot=0,
        seq=99,
        stamp_s=9.0,
        pose_stamp_s=9.0,
        law="single_integrator",
        vx_m_s=0.0,
        vy_m_s=0.0,
    )  # its frame was never recorded: not counted
    log.write(Received(f"anicov/{SWARM}/cmd/0", stray.encode(), ns(9.5)))
    log.close()
    recording = read_recording(tmp_path / "run.mcap")
    np.testing.assert_allclose(recording.frame_to_command_ns / 1e9, expected_s, atol=2e-9)
    figures = report.frame_to_command_s(recording.frame_to_command_ns)
    assert figures["commands"] == 20
    assert figures["p50"] == pytest.approx(np.percentile(expected_s, 50), abs=2e-9)
    assert figures["p99"] == pytest.approx(np.percentile(expected_s, 99), abs=2e-9)
    assert figures["max"] == pytest.approx(max(expected_s), abs=2e-9)
    assert report.frame_to_command_s(np.zeros(0, dtype=np.int64)) == {
        "p50": None,
        "p99": None,
        "max": None,
        "commands": 0,
    }
