"""The swarm benchmark's package (``bench/swarm``), so the benchmark never rots.

Not a timed test and no processes: the generated scenario, ``/proc`` read from a fixture
tree, the figures computed from a synthetic capture, the tile model, the replay of one
agent (its real :class:`agents.node.AgentNode` on the fake session, taking the newest
frame per tile at each tick as its rings keep them), the demand estimate, the report and
the command line of ``bench/bench_swarm.py``.
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
import sys
from pathlib import Path

import numpy as np
import pytest

from agents.config import load_agent_config
from agents.node import AgentNode
from anicov.wire import Command, PoseFrame, Status, TileGrid, cmd_key, decode_message, pose_key
from bench.swarm import procfs
from bench.swarm.capture import Capture, TrackerStream, agent_figures, tracker_figures
from bench.swarm.model import TileModel, scoping_model
from bench.swarm.replay import (
    NodeReplay,
    ProfileRow,
    ReplayCost,
    ReplayCpu,
    profile_agent,
    replay_agent,
)
from bench.swarm.report import (
    AgentResult,
    FailedRun,
    Group,
    Latency,
    ProcessFigures,
    Report,
    RunResult,
    Spread,
    Target,
    demand,
    format_report,
    percentile,
    traffic_target,
)
from bench.swarm.scenario import RunSettings, region_side_m, scenario_toml
from deploy import process_configs
from deploy.scenario import parse_scenario

ROOT = Path(__file__).resolve().parents[2]


def make_scenario(n=12, tile_size_m=1.5, control_rate_hz=12.0, sensors="shared"):
    text = scenario_toml(
        n,
        density_per_m2=0.6,
        tile_size_m=tile_size_m,
        seed=3,
        control_rate_hz=control_rate_hz,
        frame_rate_hz=30.0,
        max_time_s=12.0,
        swarm="bench-test",
        startup_timeout_s=100.0,
        sensors=sensors,
    )
    return parse_scenario(text)


def agent_config(scenario, robot, tmp_path) -> Path:
    path = tmp_path / f"agent-{robot}.json"
    path.write_text(json.dumps(process_configs.agent_config(scenario, robot, scenario.swarm)))
    return path


def parse_agent(path: Path):
    return load_agent_config(path)


def frames_of(scenario, t0_s, count, rate_hz=30.0):
    """One camera frame per period: every tile of the scenario's initial poses."""
    grid = TileGrid.from_region(scenario.region, scenario.camera.tile_size_m)
    xy = scenario.robots.xy_m
    owner = grid.tiles_of(xy)
    samples = []
    for seq in range(count):
        t = t0_s + seq / rate_hz
        for tile in grid.all_tiles():
            mine = np.flatnonzero(np.all(owner == tile, axis=1))
            frame = PoseFrame(
                stamp_s=seq / rate_hz,
                seq=seq,
                tile=tile,
                ids=mine.tolist(),
                x_m=xy[mine, 0].tolist(),
                y_m=xy[mine, 1].tolist(),
                theta_rad=[0.0] * len(mine),
            )
            samples.append((t + 0.0001 * tile[0], pose_key(scenario.swarm, *tile), frame.encode()))
    return samples


# -- scenario ---------------------------------------------------------------------------------


def test_fixed_density_scenario():
    assert region_side_m(60, 0.6) == pytest.approx(10.0)
    with pytest.raises(ValueError):
        region_side_m(0, 0.6)
    scenario = make_scenario(n=30)
    assert scenario.n == 30 and scenario.swarm == "bench-test"
    assert scenario.region.area == pytest.approx(30 / 0.6)
    assert all(scenario.region.contains(p) for p in scenario.robots.xy_m)
    assert scenario.camera.tile_size_m == 1.5 and scenario.camera.frame_rate_hz == 30.0
    assert not scenario.camera.noise and scenario.agent.control_rate_hz == 12.0
    assert scenario.run.time_scale == 1.0 and not scenario.run.stop_when_converged
    assert scenario.dynamics.model == "single_integrator"


# -- /proc --------------------------------------------------------------------------------------


def stat_line(pid: int, comm: str, utime: int, stime: int, threads: int = 1) -> str:
    """A ``/proc/PID/stat`` line: fields 3 (state) to 25."""
    fields = ["S", *["0"] * 10, str(utime), str(stime), *["0"] * 4, str(threads), *["0"] * 5]
    return f"{pid} ({comm}) {' '.join(fields)}\n"


def fake_proc(root: Path, utime: int) -> Path:
    """A /proc tree: an agent of run /tmp/run-7 (three threads), its world, an agent of
    another run, the machine's ``stat``."""
    proc = root / "proc"
    folder = "/tmp/run-7"

    def process(pid, argv, threads, status="", smaps=None):
        here = proc / str(pid)
        (here / "task").mkdir(parents=True)
        (here / "cmdline").write_bytes(b"\0".join(a.encode() for a in argv) + b"\0")
        (here / "comm").write_text(f"{threads[0][0]}\n")
        total = sum(t for _, t in threads)
        (here / "stat").write_text(stat_line(pid, threads[0][0], total, 0, len(threads)))
        (here / "status").write_text(status)
        if smaps is not None:
            (here / "smaps_rollup").write_text(smaps)
        for k, (comm, ticks) in enumerate(threads):
            task = here / "task" / str(pid + k)
            task.mkdir()
            (task / "comm").write_text(f"{comm}\n")
            (task / "stat").write_text(stat_line(pid + k, comm, ticks, 0))

    process(
        4242,
        [
            "python",
            "-m",
            "agents",
            "--id",
            "12",
            "--agent-config",
            f"{folder}/config/agent-12.json",
        ],
        [("python3", 2 * utime), ("rx-1", utime), ("net-0", utime)],
        "Name:\tpython3\nVmHWM:\t  81000 kB\nVmRSS:\t   80000 kB\nRssAnon:\t 39000 kB\n",
        "Rss:  80000 kB\nPss:   40000 kB\n",
    )
    process(
        4300,
        ["python", "-m", "sim_world", "--world-config", f"{folder}/config/w.json"],
        [("python3", utime)],
        "VmRSS:\t 50000 kB\n",
    )
    process(
        4400,
        ["python", "-m", "agents", "--id", "1", "--agent-config", "/tmp/run-8/config/agent-1.json"],
        [("python3", 1)],
    )
    (proc / "self").mkdir()
    (proc / "stat").write_text("cpu  100 5 50 800 20 1 4 0 0 0\ncpu0 1 2 3 4 5 6 7 8\n")
    return proc


def test_proc_parsing_of_text():
    stat = procfs.parse_proc_stat(
        "4242 (odd (name) x) " + stat_line(0, "x", 250, 150, 7).split(") ", 1)[1]
    )
    assert stat == procfs.ProcStat(400 / procfs.CLOCK_TICKS_PER_S, 7)
    own = procfs.parse_proc_stat(Path(f"/proc/{os.getpid()}/stat").read_text())
    assert own.cpu_s > 0 and own.threads >= 1
    status = procfs.parse_proc_status(
        "Name:\tpython\nVmHWM:\t  81000 kB\nVmRSS:\t 80000 kB\n"
        "RssAnon:\t   39000 kB\nThreads:\t12\n"
    )
    assert status["VmRSS"] == pytest.approx(80000 * 1024 / 1e6)
    assert set(status) == {"VmHWM", "VmRSS", "RssAnon"}
    assert procfs.parse_smaps_rollup("Rss:  80000 kB\nPss:   40000 kB\n") == pytest.approx(
        40000 * 1024 / 1e6
    )
    assert math.isnan(procfs.parse_smaps_rollup("Rss: 1 kB\n"))
    busy = procfs.parse_cpu_line("cpu  100 5 50 800 20 1 4 0 0 0\n")
    assert busy == 160 / procfs.CLOCK_TICKS_PER_S
    with pytest.raises(ValueError):
        procfs.parse_cpu_line("intr 1 2 3\n")


def test_classify_and_thread_groups():
    folder = "/tmp/run-7"
    agent = [
        "python",
        "-m",
        "agents",
        "--id",
        "12",
        "--agent-config",
        f"{folder}/config/agent-12.json",
        "--mode",
        "client",
    ]
    assert procfs.classify(agent, folder) == "agent-12"
    assert (
        procfs.classify(["python", "-m", "deploy.recorder", "--out", f"{folder}/run.mcap"], folder)
        == "recorder"
    )
    assert (
        procfs.classify(["python", "bench_swarm.py", "--child-run", folder], folder) == "launcher"
    )
    assert procfs.classify(agent, "/tmp/other") is None
    assert procfs.thread_group("python3", "python3") == "main"
    assert procfs.thread_group("rx-2", "python3") == "rx"


def test_processes_cpu_and_memory_from_a_fixture_proc(tmp_path):
    proc = fake_proc(tmp_path / "before", utime=100)
    pids = procfs.find_processes(Path("/tmp/run-7"), proc)
    assert pids == {"agent-12": 4242, "world": 4300}  # not the other run's agent
    tick = 1 / procfs.CLOCK_TICKS_PER_S
    before = procfs.cpu_snapshot(pids, proc)
    assert before["agent-12"].cpu_s == pytest.approx(400 * tick)
    assert before["agent-12"].threads == pytest.approx(
        {"main": 200 * tick, "rx": 100 * tick, "net": 100 * tick}
    )
    after = procfs.cpu_snapshot(pids, fake_proc(tmp_path / "after", utime=150))
    after = {
        name: procfs.CpuSample(s.cpu_s, s.threads, before[name].t + 2.0)
        for name, s in after.items()
    }
    use = procfs.cpu_percent(before, after)
    # 200 more ticks over 2 s: 100 ticks per s
    assert use["agent-12"].cpu_pct == pytest.approx(100 * 100 * tick)
    assert use["agent-12"].threads_pct["rx"] == pytest.approx(100 * 25 * tick)
    memory = procfs.memory_snapshot(pids | {"gone": 9999}, proc)
    assert set(memory) == {"agent-12", "world"}
    assert memory["agent-12"] == procfs.Memory(
        80000 * 1.024e-3, 81000 * 1.024e-3, 39000 * 1.024e-3, 40000 * 1.024e-3, 3
    )
    assert memory["world"].rss_mb == pytest.approx(51.2) and math.isnan(memory["world"].pss_mb)
    no_cgroup = tmp_path / "no-cgroup"
    assert procfs.machine_cpu(proc, no_cgroup)[1] == 160 * tick  # /proc/stat's ticks
    assert procfs.busy_pct((0.0, 1.0), (2.0, 2.0)) == pytest.approx(50.0)


def test_the_machine_cpu_is_the_cgroup_s_precise_count_where_readable(tmp_path):
    proc = fake_proc(tmp_path / "proc", utime=100)  # /proc/stat: 160 ticks busy
    v1 = tmp_path / "v1"
    (v1 / "cpuacct").mkdir(parents=True)
    (v1 / "cpuacct" / "cpuacct.usage").write_text("2500000000\n")
    assert procfs.machine_cpu(proc, v1)[1] == 2.5
    v2 = tmp_path / "v2"
    v2.mkdir()
    (v2 / "cpu.stat").write_text("usage_usec 1500000\nuser_usec 1000000\n")
    assert procfs.machine_cpu(proc, v2)[1] == 1.5
    (v2 / "cpu.stat").write_text("nr_periods 0\n")  # no usage line: the ticks
    assert procfs.machine_cpu(proc, v2)[1] == 160 / procfs.CLOCK_TICKS_PER_S


# -- capture ------------------------------------------------------------------------------------


def test_agent_figures_from_a_capture():
    scenario = make_scenario(n=4, tile_size_m=10.0)
    capture = Capture()
    capture.poses = frames_of(scenario, 100.0, 60)  # 2 s of frames, one tile
    for k in range(20):  # robot 1 at 10 Hz, 15 ms after frame 3k was received
        t = 100.0 + 3 * k / 30 + 0.015
        command = Command(
            robot=1,
            seq=k,
            stamp_s=0.0,
            pose_stamp_s=3 * k / 30,
            law="single_integrator",
            vx_m_s=0.0,
            vy_m_s=0.0,
        )
        capture.cmds.append((t, "anicov/bench-test/cmd/1", command.encode()))
    for k, t in enumerate((100.0, 101.0, 101.5)):
        grown = k * (k + 1)  # 0, 2, 6: 72 taken and 108 superseded over the window
        status = Status(
            robot=1,
            seq=k,
            stamp_s=0.0,
            position=[0, 0],
            centroid=[0, 0],
            mass=1.0,
            cost=0.0,
            cell=[],
            neighbours=[],
            certified=True,
            converged=False,
            stale=False,
            drops={},
            rate_hz=10.0,
            rx_messages={"poses": 12 * grown, "poses_superseded": 18 * grown, "alive": 4 + k},
            rx_bytes={"poses": 1200 * grown, "poses_superseded": 1800 * grown, "alive": 40},
        )
        capture.status.append((t, "anicov/bench-test/status/1", status.encode()))
    entry = agent_figures(capture, 100.0, 102.0)[1]
    assert entry.commands == 20 and entry.rate_hz == pytest.approx(10.0)
    assert entry.unmatched == 0
    np.testing.assert_allclose(entry.latency_ms, 15.0, atol=1e-6)
    # delivered = taken + superseded + liveliness; pose samples delivered; taken alone
    assert entry.rx_msgs_per_s == pytest.approx((72 + 108 + 2) / 1.5)
    assert entry.rx_msgs_per_s_poses == pytest.approx((72 + 108) / 1.5)
    assert entry.rx_msgs_per_s_taken == pytest.approx(72 / 1.5)
    assert entry.rx_bytes_per_s == entry.rx_bytes_per_s_poses == pytest.approx(18000 / 1.5)
    assert entry.rx_bytes_per_s_taken == pytest.approx(7200 / 1.5)
    stream = tracker_figures(capture, 100.0, 102.0)
    assert stream == TrackerStream(pytest.approx(30.0), pytest.approx(1.0), 1)
    assert stream.healthy(30.0)
    assert not TrackerStream(12.0, 0.4, 1).healthy(30.0)
    assert len(capture.poses_within(100.0, 101.0)) == 30


# -- the tile model -----------------------------------------------------------------------------


def test_scoping_model_asks_fewer_tiles_than_exist_on_a_wide_region():
    scenario = make_scenario(n=40, tile_size_m=1.0)
    model = scoping_model(scenario, lloyd_steps=5, max_agents=12)
    assert model.n == 40 and model.agents_asked == 12 and model.frames_per_s == 30.0
    assert model.tiles == 9 * 9  # sqrt(40 / 0.6) = 8.2 m
    assert all(1 <= k < model.tiles for k in model.scoped_tiles)
    assert all(0 < b < model.all_bytes_per_frame for b in model.scoped_bytes_per_frame)
    rates = model.rates()
    assert rates.all_msgs == 30.0 * 81
    assert rates.scoped_msgs <= rates.scoped_msgs_max < rates.all_msgs


# -- the replay: the real node on the fake session ----------------------------------------------


def test_replay_runs_the_real_agent_node(tmp_path, monkeypatch):
    """Every tick is AgentNode.tick, and what goes out is what the node put."""
    scenario = make_scenario(n=12)
    path = agent_config(scenario, 5, tmp_path)
    poses = frames_of(scenario, 50.0, 30)
    ticked = []
    tick = AgentNode.tick

    def spied(node, now_s):
        ticked.append(now_s)
        return tick(node, now_s)

    monkeypatch.setattr(AgentNode, "tick", spied)
    timed = replay_agent(path, poses, scenario.n)
    duration_s = poses[-1][0] - poses[0][0]
    assert len(ticked) == round(timed.ticks_per_s * duration_s) == 12  # 0 to 11/12 s
    assert ticked == pytest.approx([50.0 + k / 12 for k in range(12)])
    tiles = len(TileGrid.from_region(scenario.region, scenario.camera.tile_size_m).all_tiles())
    assert 0 < timed.delivered_per_s <= 30.0 * tiles * 1.05
    assert timed.taken_per_s <= timed.ticks_per_s * tiles  # at most one per tile per tick
    assert timed.decode_us > 0 and timed.book_us > 0
    assert timed.decide_ms > 0 and timed.publish_ms > 0 and timed.other_ms >= 0
    assert timed.cpu_pct.taken > 0 and timed.cpu_pct.ticks > 0
    assert timed.sample_us == timed.decode_us + timed.book_us

    replay = NodeReplay(parse_agent(path), scenario.n, None, poses[0][0])
    replay.run(poses)
    commands = [decode_message(p) for p in replay.session.puts_on(cmd_key(scenario.swarm, 5))]
    assert len(commands) == 11 and all(c.robot == 5 for c in commands)  # from its 1st pose
    assert replay.node.drops.total == 0


def test_replay_takes_only_the_newest_frame_of_a_tile_per_tick(tmp_path, monkeypatch):
    """One tile at 30 frames/s, ticks at 10 Hz: three frames of the tile arrive between two
    ticks and the node's one-frame ring keeps only the newest; commands go out every tick
    with a position, statuses at the status rate (5 Hz)."""
    scenario = make_scenario(n=4, tile_size_m=10.0, control_rate_hz=10.0)
    config = process_configs.agent_config(scenario, 1, scenario.swarm)
    assert config["pose_queue_frames"] == 1 and config["status_rate_hz"] == 5.0
    path = agent_config(scenario, 1, tmp_path)
    # frame k at k/30 s, delayed 10 ms after the first so none arrives on a tick (k/10 s)
    poses = [
        (t + (0.01 if seq else 0.0), key, payload)
        for seq, (t, key, payload) in enumerate(frames_of(scenario, 50.0, 90))
    ]
    assert len({key for _, key, _ in poses}) == 1
    decoded = []
    decode = PoseFrame.decode

    def recording_decode(payload):
        frame = decode(payload)
        decoded.append(frame.seq)
        return frame

    monkeypatch.setattr(PoseFrame, "decode", staticmethod(recording_decode))
    replay = NodeReplay(parse_agent(path), scenario.n, None, poses[0][0])
    timed = replay.run(poses)
    # tick j (at j/10 s, j = 1..29) takes frame 3j - 1: frames 3j - 3 and 3j - 2 were
    # overwritten in the one-frame ring; frames 87-89 arrive after the last tick
    assert decoded == list(range(2, 87, 3))
    duration_s = poses[-1][0] - poses[0][0]
    assert timed.delivered_per_s * duration_s == pytest.approx(90)
    assert timed.taken_per_s * duration_s == pytest.approx(29)
    # the node counts the gaps in the frame numbers, from its second tile subscription's
    # second frame on (tick 1 listens to every tile, then it scopes to its own)
    assert timed.superseded_per_s * duration_s == pytest.approx(2 * 27)
    assert timed.ticks_per_s * duration_s == pytest.approx(30)
    assert len(replay.session.puts_on(cmd_key(scenario.swarm, 1))) == 29
    statuses = [decode_message(p) for p in replay.session.puts_on("anicov/*/status/1")]
    assert timed.statuses_per_s * duration_s == pytest.approx(len(statuses))
    assert 15 <= len(statuses) <= 18  # every other tick, plus any change of neighbours or flags
    assert statuses[-1].rx_messages["poses"] == 28  # the node's own count, before tick 29


def test_replay_with_general_cells_answers_the_sensor_queries(tmp_path):
    scenario = make_scenario(n=8, sensors="random")
    path = agent_config(scenario, 3, tmp_path)
    config = parse_agent(path)
    assert config.general
    poses = frames_of(scenario, 10.0, 15)
    replay = NodeReplay(config, scenario.n, scenario.sensors, poses[0][0])
    timed = replay.run(poses)
    # the node asked for its neighbours' sensors, took the answers, and its cell holds
    assert replay.session.queries and all("/sensor/" in q for q in replay.session.queries)
    assert timed.ticks_per_s > 0 and replay.node.drops.total == 0
    status = decode_message(replay.session.puts_on("anicov/*/status/3")[-1])
    assert status.certified and not status.stale


def test_profile_rows_are_the_node_s_code(tmp_path):
    scenario = make_scenario(n=12)
    rows = profile_agent(
        agent_config(scenario, 5, tmp_path), frames_of(scenario, 5.0, 15), scenario.n
    )
    assert 0 < len(rows) <= 15 and all(row.own_pct >= 0 for row in rows)
    assert any(row.function.startswith(("node.py:", "poses.py:")) for row in rows)
    assert not any(row.function.startswith("replay.py:") for row in rows)


# -- targets, the estimate, the report ----------------------------------------------------------


def model(n, tiles, scoped):
    return TileModel(n, tiles, 1, [scoped], [100 * scoped], 100 * tiles, 30.0)


def test_percentile_spread_and_the_traffic_target():
    values = list(range(1, 101))
    assert percentile(values, 50) == pytest.approx(50.5)
    assert percentile(values, 99) == pytest.approx(99.01)
    assert math.isnan(percentile([], 50))
    assert Spread.of([3.0, math.nan, 1.0, 2.0]) == Spread(2.0, 1.0, 3.0)
    assert math.isnan(Spread.of([]).median)
    flat = {60: model(60, 16, 6), 100: model(100, 36, 8), 400: model(400, 121, 9)}
    result = traffic_target({}, flat)
    assert result.met and "+12 %" in result.detail and "x3.4" in result.detail
    assert not traffic_target({}, flat | {400: model(400, 121, 40)}).met


def agent(robot, cpu_pct=2.0, listen_all=False, rx=180.0):
    return AgentResult(
        robot,
        listen_all,
        12.0,
        240,
        0,
        20.0,
        50.0,
        cpu_pct,
        {"main": 1.5},
        46.0,
        47.0,
        20.0,
        20.0,
        rx,
        rx,
        72.0,
        30e3,
        30e3,
        12e3,
    )


def replay_cost(robot=0, **changes):
    figures = (
        dict(
            delivered_per_s=180.0,
            taken_per_s=72.0,
            superseded_per_s=108.0,
            ticks_per_s=12.0,
            statuses_per_s=5.0,
            decode_us=20.0,
            book_us=5.0,
            decide_ms=0.1,
            publish_ms=0.05,
            other_ms=0.02,
            cpu_pct=ReplayCpu(0.18, 0.2),
            robot=robot,
            top_own_time=[ProfileRow("node.py:300(tick)", 1.0, 3)],
        )
        | changes
    )
    return ReplayCost(**figures)


def run_result(n=60, healthy=True, replay=None, per_agent=None):
    per_agent = per_agent or [agent(0, listen_all=True), agent(1), agent(2)]
    scoped = [a for a in per_agent if not a.listen_all]
    listen_all = [a for a in per_agent if a.listen_all]
    return RunResult(
        n=n,
        region_side_m=10.0,
        tiles=16,
        listen_all_robots=[a.robot for a in listen_all],
        exit_code=0,
        startup_s=3.0,
        total_wall_s=40.0,
        busy_before_pct=2.0,
        quiet_wait_s=3.0,
        load_average_before=[1.0, 1.0, 1.0],
        load_average_window_end=[2.0, 1.0, 1.0],
        machine_busy_pct=150.0,
        run_cpu_pct=149.0,
        foreign_cpu_pct=1.0,
        agents_found=3,
        agent_cpu_total_pct=90.0,
        tracker_stream=TrackerStream(30.0, 1.0, 16),
        unmatched_commands=0,
        healthy=healthy,
        model=model(n, 16, 6),
        groups={
            "scoped": Group.of(scoped, [20.0, 50.0]),
            "listen_all": Group.of(listen_all, [30.0] if listen_all else []),
        },
        others={
            k: ProcessFigures(1.0, 40.0)
            for k in ("world", "tracker", "recorder", "launcher", "bench", "router", "view")
        },
        replay=replay,
        per_agent=per_agent,
    )


def test_demand_estimate_from_a_replayed_run():
    replay = replay_cost(
        decode_us=100.0,
        book_us=100.0,
        decide_ms=1.0,
        publish_ms=0.4,
        other_ms=0.1,
        cpu_pct=ReplayCpu(2.4, 3.0),
    )
    run = run_result(n=10, replay=replay, per_agent=[agent(0, cpu_pct=6.6, rx=120.0)])
    models = {60: TileModel(60, 16, 2, [6, 6], [900, 900], 2800, 30.0)}
    estimate = demand([run], models, 12.0)
    assert estimate.reference_n == 10 and estimate.reference_healthy and estimate.robot == 0
    assert estimate.sample_us == pytest.approx(200.0)
    assert estimate.tick_ms == pytest.approx(1.5)
    # the rest: 1.2 % of a core over 120 delivered samples/s
    assert estimate.rest_us == pytest.approx(1.2e-2 / 120 * 1e6)
    per = estimate.per_n[60]
    # 6 tiles: 180 samples/s delivered, one per tile per tick taken (12 Hz < 30 frames/s)
    assert per.delivered_per_s == 180.0 and per.taken_per_s == pytest.approx(72.0)
    assert per.agent_pct == pytest.approx(100 * (72 * 200e-6 + 180 * 1e-4 + 12 * 1.5e-3))
    assert per.agents_pct == pytest.approx(60 * per.agent_pct)
    # ticking faster than the camera, every delivered sample is taken
    fast = demand([run], models, 40.0).per_n[60]
    assert fast.taken_per_s == pytest.approx(180.0)
    assert fast.agent_pct == pytest.approx(100 * (180 * (200e-6 + 1e-4) + 40 * 1.5e-3))
    assert demand([FailedRun(10, "boom")], models, 12.0) is None
    behind = run_result(n=10, healthy=False, replay=replay, per_agent=run.per_agent)
    assert not demand([behind], models, 12.0).reference_healthy


def make_report(runs, models):
    settings = RunSettings(0.6, 2.5, 12.0, 30.0, 10.0, 20.0, 1, 1, 300.0)
    versions = dict.fromkeys(("eclipse-zenoh", "numpy", "scipy", "shapely", "msgpack"), "1")
    machine = {
        "cpu": "cpu",
        "logical_cpus": 2,
        "usable_cpus": 2,
        "memory_gb": 8.0,
        "platform": "linux",
        "python": "3",
        "versions": versions,
    }
    return Report(
        command="bench",
        date_utc="today",
        git={"commit": "abc", "uncommitted": []},
        machine=machine,
        settings=settings,
        sensor={"a": 2.0},
        wall_s=60.0,
        runs=runs,
        models=list(models.values()),
        targets=[Target("t", True, "d")],
        demand=demand(runs, models, settings.control_rate_hz),
    )


def test_report_renders_the_tables_and_keeps_the_json_shape():
    run = run_result(replay=replay_cost(robot=1))
    models = {60: run.model, 200: model(200, 64, 9)}
    report = make_report([run, FailedRun(100, "boom")], models)
    text = format_report(report)
    assert "| rx msg/s med / max | taken msg/s med |" in text
    assert "| 60 | 10.00 x 10.00 m | 16 | 12.00 / 12.00 | 35.0 / 49.7 |" in text
    assert "| 180 / 180 | 72 |" in text  # delivered, then taken, of the scoped agents
    assert "| 100 | failed: boom |" in text
    assert "| 60 | 1 | 12.00 / 12.00 | 30.0 / 30.0 |" in text  # the all-tiles agent
    assert "| 200 | 64 | 9 / 9 | 270 |" in text and "| - | - |" in text  # model only
    assert "| 60 | 1 / 40 | 1 / 40 | 1 / 40 | 1 / 40 | 1 / 40 | 30.0 | 1.000 |" in text
    assert "72 taken/s x (20 us decode + 5 us pose book)" in text
    assert "(0.10 ms decision + 0.05 ms publishing the command" in text
    assert "108/s superseded unseen" in text and "| `node.py:300(tick)` | 1.0 | 3 |" in text
    assert "| 60 | 180 | 72 |" in text  # the estimate: delivered and taken per agent
    assert "- **Met**: t: d" in text
    data = json.loads(json.dumps(report.to_dict()))
    assert data["benchmark"] == "swarm" and data["settings"]["control_rate_hz"] == 12.0
    assert data["settings"]["sensor"] == {"a": 2.0} and data["settings"]["noise"] is False
    first = data["runs"][0]
    scoped = first["groups"]["scoped"]
    assert scoped["rate_hz"] == {"median": 12.0, "min": 12.0, "max": 12.0}
    assert scoped["latency_ms"]["p99"] == pytest.approx(49.7)
    assert first["tracker_stream"]["frames_per_s"] == 30.0
    assert first["others"]["view"] == {"cpu_pct": 1.0, "rss_mb": 40.0}
    assert first["replay"]["cpu_pct"] == {"taken": 0.18, "ticks": 0.2}
    assert first["replay"]["top_own_time"][0]["function"] == "node.py:300(tick)"
    assert first["per_agent"][1]["rx_msgs_per_s_taken"] == 72.0
    assert data["runs"][1] == {"n": 100, "error": "boom"}
    assert data["models"][1]["scoped_tiles"] == [9]
    assert data["demand"]["per_n"]["60"]["taken_per_s"] == pytest.approx(72.0)


def test_a_group_without_agents_renders_as_dashes():
    run = run_result(per_agent=[agent(1), agent(2)])
    assert run.listen_all.agents == 0 and math.isnan(run.listen_all.rx_msgs_per_s.median)
    latency = run.listen_all.latency_ms
    assert isinstance(latency, Latency) and latency.commands == 0 and math.isnan(latency.p99)
    text = format_report(make_report([run], {60: run.model}))
    assert "The all-tiles agents" in text and "| 60 | 0 |" not in text


def test_the_zenoh_runtime_what_if_compares_the_two_halves():
    from dataclasses import replace

    per_agent = [
        replace(
            agent(robot, cpu_pct=1.5 if robot % 2 == 0 else 2.0),
            threads=t,
            tokens_lost=int(robot == 3),
            what_if=robot % 2 == 0,
        )
        for robot, t in enumerate((4, 8, 4, 8))
    ]
    run = run_result(per_agent=per_agent)
    for label, odd in (("runtime_what_if", 0), ("runtime_as_is", 1)):
        run.groups[label] = Group.of([a for a in per_agent if a.robot % 2 == odd], [20.0])
    report = make_report([run], {60: run.model})
    report.settings = replace(report.settings, zenoh_runtime="(rx: (handover: app))")
    text = format_report(report)
    assert "the even-numbered agents run with `ZENOH_RUNTIME=(rx: (handover: app))`" in text
    # 1.5 % of a core at 12 Hz is 1.25 ms per tick, all in the main thread; the odd
    # agents 2 % and 1.667 ms, 0.5 % outside the main thread
    assert (
        "| 60 | what-if | 2 | 12.00 / 12.00 | 20.0 / 20.0 | 1.50 | 1.250 | main 1.5 "
        "| 0.00 | 46.0 | 20.0 | 4 | 180 | 0 |" in text
    )
    assert "| 60 | as is | 2 | 12.00 / 12.00 | 20.0 / 20.0 | 2.00 | 1.667 |" in text
    assert "| 0.50 | 46.0 | 20.0 | 8 | 180 | 1 |" in text  # robot 3 lost its token once
    assert "| 60 | difference | | | | -0.50 | -0.417 | | -0.50 | +0.0 | +0.0 | -4 | | |" in text
    assert "What-if `ZENOH_RUNTIME" not in format_report(make_report([run_result()], {}))


def test_the_what_if_half_is_the_even_or_odd_ids_or_a_seeded_draw():
    from dataclasses import replace

    from bench.swarm.scenario import what_if_robots

    settings = RunSettings(0.6, 2.5, 12.0, 30.0, 10.0, 20.0, 0, 1, 300.0)
    assert what_if_robots(5, settings) == [0, 2, 4]
    assert what_if_robots(5, replace(settings, what_if_half="odd")) == [1, 3]
    drawn = what_if_robots(60, replace(settings, what_if_half="random"))
    assert len(drawn) == 30 == len(set(drawn)) and drawn != list(range(0, 60, 2))
    assert drawn == what_if_robots(60, replace(settings, what_if_half="random"))


# -- the command line ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def cli():
    path = ROOT / "bench" / "bench_swarm.py"
    spec = importlib.util.spec_from_file_location("bench_swarm", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    yield module
    sys.modules.pop(spec.name, None)


@pytest.mark.parametrize(
    "argv",
    [
        [],  # bench/README.md
        [
            "--sizes",
            "60",
            "--profile-sizes",
            "--model-sizes",
            "--results-name",
            "view-swarm-on",
            "--view",
        ],  # bench/bench_view.py
        [
            "--sizes",
            "10",
            "30",
            "60",
            "--control-rate",
            "20",
            "--model-sizes",
            "--results-name",
            "swarm-20hz",
        ],
        [
            "--sizes",
            "30",
            "60",
            "--sensors",
            "random",
            "--orientation",
            "optimise",
            "--control-rate",
            "10",
            "--listen-all",
            "2",
            "--profile-sizes",
            "--model-sizes",
            "100",
            "200",
            "--results-name",
            "swarm-hetero",
            "--quiet",
            "60",
            "20",
        ],
        [
            "--sizes",
            "10",
            "--warmup",
            "5",
            "--window",
            "10",
            "--listen-all",
            "0",
            "--agent-nice",
            "5",
            "--router",
            "process",
            "--router-drop-wait-us",
            "500",
            "--keep-runs",
            "/tmp/x",
            "--report",
        ],
        [
            "--sizes",
            "60",
            "--listen-all",
            "0",
            "--profile-sizes",
            "--model-sizes",
            "--what-if-zenoh-runtime",
            "()",
            "--what-if-half",
            "random",
            "--results-name",
            "zenoh-runtime-60",
        ],
    ],
)
def test_the_documented_invocations_parse(cli, argv):
    settings = cli.settings_of(cli.parse_args(argv))
    assert isinstance(settings, RunSettings)
    assert settings.view == ("--view" in argv)
    if "--profile-sizes" in argv:
        assert settings.profile_sizes == ()
    if "--quiet" in argv:
        assert (settings.quiet_busy_pct, settings.quiet_timeout_s) == (60.0, 20.0)
    assert settings.zenoh_runtime == ("()" if "--what-if-zenoh-runtime" in argv else None)
