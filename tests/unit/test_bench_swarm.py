"""Smoke test of bench/bench_swarm.py's pure helpers, so the benchmark never rots.

Not a timed test and no processes: percentiles, /proc parsing, the generated scenario,
the figures computed from a synthetic capture (delivered and taken traffic), the
in-process replay of one agent (taking the newest frame per tile at each tick, as its
rings keep them), the demand estimate and the report.
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
import sys
from pathlib import Path

import msgpack
import numpy as np
import pytest

from anicov.wire import Command, PoseFrame, Status, TileGrid, pose_key
from deploy import process_configs
from deploy.scenario import parse_scenario

BENCH = Path(__file__).resolve().parents[2] / "bench" / "bench_swarm.py"


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("bench_swarm", BENCH)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    yield module
    sys.modules.pop(spec.name, None)


def make_scenario(bench, n=12, tile_size_m=1.5, control_rate_hz=12.0):
    text = bench.scenario_toml(n, density_per_m2=0.6, tile_size_m=tile_size_m, seed=3,
                               control_rate_hz=control_rate_hz, frame_rate_hz=30.0,
                               max_time_s=12.0, swarm="bench-test", startup_timeout_s=100.0)
    return parse_scenario(text)


def test_percentile_and_spread(bench):
    values = list(range(1, 101))
    assert bench.percentile(values, 50) == pytest.approx(50.5)
    assert bench.percentile(values, 99) == pytest.approx(99.01)
    assert math.isnan(bench.percentile([], 50))
    assert bench.spread([3.0, math.nan, 1.0, 2.0]) == {"median": 2.0, "min": 1.0, "max": 3.0}
    assert math.isnan(bench.spread([])["median"])


def test_fixed_density_scenario(bench):
    assert bench.region_side_m(60, 0.6) == pytest.approx(10.0)
    with pytest.raises(ValueError):
        bench.region_side_m(0, 0.6)
    scenario = make_scenario(bench, n=30)
    assert scenario.n == 30 and scenario.swarm == "bench-test"
    assert scenario.region.area == pytest.approx(30 / 0.6)
    assert all(scenario.region.contains(p) for p in scenario.robots.xy_m)
    assert scenario.camera.tile_size_m == 1.5 and scenario.camera.frame_rate_hz == 30.0
    assert not scenario.camera.noise and scenario.agent.control_rate_hz == 12.0
    assert scenario.run.time_scale == 1.0 and not scenario.run.stop_when_converged
    assert scenario.dynamics.model == "single_integrator"


def test_proc_parsing(bench):
    # a command name with spaces and parentheses, then fields 3..22
    fields = ["S", *map(str, range(4, 14)), "250", "150", *map(str, range(16, 20)), "7", "0",
              "99"]
    stat = bench.parse_proc_stat(f"4242 (odd (name) x) {' '.join(fields)}")
    assert stat == {"cpu_s": 400 / bench.CLOCK_TICKS_PER_S, "threads": 7}
    own = bench.parse_proc_stat(Path(f"/proc/{os.getpid()}/stat").read_text())
    assert own["cpu_s"] > 0 and own["threads"] >= 1
    status = bench.parse_proc_status("Name:\tpython\nVmHWM:\t  81000 kB\nVmRSS:\t   80000 kB\n"
                                     "RssAnon:\t   39000 kB\nThreads:\t12\n")
    assert status["VmRSS"] == pytest.approx(80000 * 1024 / 1e6)
    assert set(status) == {"VmHWM", "VmRSS", "RssAnon"}
    assert bench.parse_smaps_rollup("Rss:  80000 kB\nPss:   40000 kB\n") == \
        pytest.approx(40000 * 1024 / 1e6)
    assert math.isnan(bench.parse_smaps_rollup("Rss: 1 kB\n"))
    busy, total = bench.parse_cpu_line("cpu  100 5 50 800 20 1 4 0 0 0\ncpu0 1 2 3 4 5 6 7 8\n")
    assert (busy, total) == (160 / bench.CLOCK_TICKS_PER_S, 980 / bench.CLOCK_TICKS_PER_S)


def test_classify_and_thread_groups(bench):
    folder = "/tmp/run-7"
    agent = ["python", "-m", "agents", "--id", "12", "--agent-config",
             f"{folder}/config/agent-12.json", "--mode", "client"]
    assert bench.classify(agent, folder) == "agent-12"
    assert bench.classify(["python", "-m", "sim_world", "--world-config",
                           f"{folder}/config/world.json"], folder) == "world"
    assert bench.classify(["python", "-m", "deploy.recorder", "--out", f"{folder}/run.mcap"],
                          folder) == "recorder"
    assert bench.classify(["python", "bench_swarm.py", "--child-run", folder], folder) == \
        "launcher"
    assert bench.classify(agent, "/tmp/other") is None
    assert bench.thread_group("python3", "python3") == "main"
    assert bench.thread_group("rx-2", "python3") == "rx"
    assert bench.thread_group("net-0", "python3") == "net"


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
            frame = PoseFrame(stamp_s=seq / rate_hz, seq=seq, tile=tile, ids=mine.tolist(),
                              x_m=xy[mine, 0].tolist(), y_m=xy[mine, 1].tolist(),
                              theta_rad=[0.0] * len(mine))
            samples.append((t + 0.0001 * tile[0], pose_key(scenario.swarm, *tile),
                            frame.encode()))
    return samples


def test_agent_figures_from_a_capture(bench):
    scenario = make_scenario(bench, n=4, tile_size_m=10.0)
    capture = bench.Capture()
    capture.poses = frames_of(scenario, 100.0, 60)  # 2 s of frames, one tile
    for k in range(20):  # robot 1 at 10 Hz, 15 ms after frame 3k was received
        t = 100.0 + 3 * k / 30 + 0.015
        command = Command(robot=1, seq=k, stamp_s=0.0, pose_stamp_s=3 * k / 30,
                          law="single_integrator", vx_m_s=0.0, vy_m_s=0.0)
        capture.cmds.append((t, "anicov/bench-test/cmd/1", command.encode()))
    for k, t in enumerate((100.0, 101.0, 101.5)):
        grown = k * (k + 1)  # 0, 2, 6: 72 taken and 108 superseded over the window
        status = Status(robot=1, seq=k, stamp_s=0.0, position=[0, 0], centroid=[0, 0],
                        mass=1.0, cost=0.0, cell=[], neighbours=[], certified=True,
                        converged=False, stale=False, drops={}, rate_hz=10.0,
                        rx_messages={"poses": 12 * grown, "poses_superseded": 18 * grown,
                                     "alive": 4 + k},
                        rx_bytes={"poses": 1200 * grown, "poses_superseded": 1800 * grown,
                                  "alive": 40})
        capture.status.append((t, "anicov/bench-test/status/1", status.encode()))
    figures = bench.agent_figures(capture, 100.0, 102.0)
    entry = figures[1]
    assert entry["commands"] == 20 and entry["rate_hz"] == pytest.approx(10.0)
    assert entry["unmatched"] == 0
    np.testing.assert_allclose(entry["latency_ms"], 15.0, atol=1e-6)
    # delivered = taken + superseded + liveliness; pose samples delivered; taken alone
    assert entry["rx_msgs_per_s"] == pytest.approx((72 + 108 + 2) / 1.5)
    assert entry["rx_msgs_per_s_poses"] == pytest.approx((72 + 108) / 1.5)
    assert entry["rx_msgs_per_s_taken"] == pytest.approx(72 / 1.5)
    assert entry["rx_bytes_per_s"] == entry["rx_bytes_per_s_poses"] == pytest.approx(18000 / 1.5)
    assert entry["rx_bytes_per_s_taken"] == pytest.approx(7200 / 1.5)
    stream = bench.tracker_figures(capture, 100.0, 102.0)
    assert stream["frames_per_s"] == pytest.approx(30.0)
    assert stream["sim_per_wall"] == pytest.approx(1.0)
    assert stream["tiles"] == 1


def test_replay_of_one_agent(bench, tmp_path):
    scenario = make_scenario(bench, n=12)
    path = tmp_path / "agent-5.json"
    path.write_text(json.dumps(process_configs.agent_config(scenario, 5, scenario.swarm)))
    poses = frames_of(scenario, 50.0, 30)
    tiles = len(TileGrid.from_region(scenario.region, scenario.camera.tile_size_m).all_tiles())
    timed = bench.replay_agent(path, poses, scenario.n)
    assert timed["ticks_per_s"] == pytest.approx(12.0, rel=0.1)
    assert 0 < timed["delivered_per_s"] <= 30.0 * tiles * 1.05
    # at most one sample per tile per tick: about 12 of every 30 frames of a tile
    assert timed["taken_per_s"] <= timed["ticks_per_s"] * tiles
    assert timed["taken_per_s"] / timed["delivered_per_s"] == pytest.approx(12 / 30, abs=0.05)
    waiting_s = tiles / (poses[-1][0] - poses[0][0])  # what the rings hold at the end
    assert timed["taken_per_s"] + timed["superseded_per_s"] == pytest.approx(
        timed["delivered_per_s"], abs=waiting_s)
    assert timed["decode_us"] > 0 and timed["book_us"] > 0 and timed["decide_ms"] > 0
    assert timed["cpu_pct"]["taken"] > 0 and timed["cpu_pct"]["ticks"] > 0
    profiled = bench.replay_agent(path, poses, scenario.n, profile=True)
    assert profiled["top_own_time"] and all(
        row["own_pct"] >= 0 for row in profiled["top_own_time"])
    body = msgpack.unpackb(poses[0][2])
    assert body["kind"] == "poses"


def test_replay_decodes_only_the_newest_frame_of_a_tile_per_tick(bench, tmp_path,
                                                                 monkeypatch):
    """One tile at 30 frames/s, ticks at 10 Hz: three frames of the tile arrive between two
    ticks and the second tick decodes only the newest of them; commands go out every
    tick, statuses at the status rate (5 Hz)."""
    scenario = make_scenario(bench, n=4, tile_size_m=10.0, control_rate_hz=10.0)
    config = process_configs.agent_config(scenario, 1, scenario.swarm)
    assert config["pose_queue_frames"] == 1 and config["status_rate_hz"] == 5.0
    path = tmp_path / "agent-1.json"
    path.write_text(json.dumps(config))
    # frame k at k/30 s, delayed 10 ms after the first so none arrives on a tick (k/10 s)
    poses = [(t + (0.01 if seq else 0.0), key, payload)
             for seq, (t, key, payload) in enumerate(frames_of(scenario, 50.0, 90))]
    assert len({key for _, key, _ in poses}) == 1
    decoded, encoded = [], []
    decode = PoseFrame.decode

    def recording_decode(payload):
        frame = decode(payload)
        decoded.append(frame.seq)
        return frame

    def counting(cls):
        encode = cls.encode

        def counted(self):
            encoded.append(cls.__name__)
            return encode(self)
        return counted

    monkeypatch.setattr(PoseFrame, "decode", staticmethod(recording_decode))
    for cls in (Command, Status):
        monkeypatch.setattr(cls, "encode", counting(cls))
    timed = bench.replay_agent(path, poses, scenario.n)
    # tick j (at j/10 s, j = 1..29) takes frame 3j - 1: frames 3j - 3 and 3j - 2 were
    # overwritten in the one-frame ring; frames 87-89 arrive after the last tick
    assert decoded == list(range(2, 87, 3))
    duration_s = poses[-1][0] - poses[0][0]
    assert timed["delivered_per_s"] * duration_s == pytest.approx(90)
    assert timed["taken_per_s"] * duration_s == pytest.approx(29)
    assert timed["superseded_per_s"] * duration_s == pytest.approx(60)  # 89 still waits
    assert timed["ticks_per_s"] * duration_s == pytest.approx(30)  # 29 with a position
    assert encoded.count("Command") == 29
    statuses = encoded.count("Status")
    assert timed["statuses_per_s"] * duration_s == pytest.approx(statuses)
    assert 15 <= statuses <= 18  # every other tick, plus any change of neighbours or flags


def test_scoping_model_asks_fewer_tiles_than_exist_on_a_wide_region(bench):
    scenario = make_scenario(bench, n=40, tile_size_m=1.0)
    model = bench.scoping_model(scenario, lloyd_steps=5, max_agents=12)
    assert model["n"] == 40 and model["agents_asked"] == 12
    assert model["tiles"] == 9 * 9  # sqrt(40 / 0.6) = 8.2 m
    assert all(1 <= k < model["tiles"] for k in model["scoped_tiles"])
    assert all(0 < b < model["all_bytes_per_frame"] for b in model["scoped_bytes_per_frame"])
    rates = bench.model_rates(model | {"frames_per_s": 30.0})
    assert rates["all_msgs"] == 30.0 * 81
    assert rates["scoped_msgs"] <= rates["scoped_msgs_max"] < rates["all_msgs"]


def test_traffic_target_from_models(bench):
    def model(n, tiles, scoped):
        return {"n": n, "tiles": tiles, "scoped_tiles": [scoped], "frames_per_s": 30.0,
                "scoped_bytes_per_frame": [100 * scoped], "all_bytes_per_frame": 100 * tiles}

    flat = {60: model(60, 16, 6), 100: model(100, 36, 8), 400: model(400, 121, 9)}
    result = bench.traffic_target({}, flat)
    assert result["met"] and "+12 %" in result["detail"] and "x3.4" in result["detail"]
    growing = flat | {400: model(400, 121, 40)}
    assert not bench.traffic_target({}, growing)["met"]
    assert bench.healthy({"frames_per_s": 29.9, "sim_per_wall": 0.99}, 30.0)
    assert not bench.healthy({"frames_per_s": 12.0, "sim_per_wall": 0.4}, 30.0)


def test_demand_estimate_from_a_replayed_run(bench):
    replay = {"robot": 0, "decode_us": 100.0, "book_us": 100.0, "decide_ms": 1.0,
              "encode_ms": 0.5, "cpu_pct": {"taken": 2.4, "ticks": 3.0}}
    run = {"n": 10, "healthy": True, "replay": replay,
           "per_agent": [{"cpu_pct": 6.6, "rx_msgs_per_s_poses": 120.0}]}
    models = {60: {"n": 60, "tiles": 16, "scoped_tiles": [6, 6], "frames_per_s": 30.0,
                   "scoped_bytes_per_frame": [900, 900], "all_bytes_per_frame": 2800}}
    estimate = bench.demand([run], models, {"control_rate_hz": 12.0})
    assert estimate["reference_n"] == 10 and estimate["reference_healthy"]
    assert estimate["sample_us"] == pytest.approx(200.0)
    # the rest: 1.2 % of a core over 120 delivered samples/s
    assert estimate["rest_us"] == pytest.approx(1.2e-2 / 120 * 1e6)
    per = estimate["per_n"][60]
    # 6 tiles: 180 samples/s delivered, one per tile per tick taken (12 Hz < 30 frames/s)
    assert per["delivered_per_s"] == 180.0 and per["taken_per_s"] == pytest.approx(72.0)
    assert per["agent_pct"] == pytest.approx(100 * (72 * 200e-6 + 180 * 1e-4 + 12 * 1.5e-3))
    assert per["agents_pct"] == pytest.approx(60 * per["agent_pct"])
    # ticking faster than the camera, every delivered sample is taken
    fast = bench.demand([run], models, {"control_rate_hz": 40.0})["per_n"][60]
    assert fast["taken_per_s"] == pytest.approx(180.0)
    assert fast["agent_pct"] == pytest.approx(100 * (180 * (200e-6 + 1e-4) + 40 * 1.5e-3))
    assert bench.demand([], models, {"control_rate_hz": 12.0}) is None


def test_report_shows_delivered_and_taken(bench):
    """format_report on a synthetic one-run report: the new traffic and replay figures."""
    spread = {"median": 150.0, "min": 100.0, "max": 200.0}
    group = {"agents": 3, "rate_hz": spread, "cpu_pct": spread, "rss_mb": spread,
             "pss_mb": spread, "rx_msgs_per_s": spread, "rx_bytes_per_s": spread,
             "rx_msgs_per_s_taken": {"median": 72.0, "min": 60.0, "max": 80.0},
             "latency_ms": {"p50": 20.0, "p99": 50.0, "max": 60.0, "commands": 10},
             "threads_pct": {"main": 3.0}}
    replay = {"robot": 0, "delivered_per_s": 180.0, "taken_per_s": 72.0,
              "superseded_per_s": 108.0, "ticks_per_s": 12.0, "statuses_per_s": 5.0,
              "decode_us": 20.0, "book_us": 5.0, "decide_ms": 0.1, "encode_ms": 0.05,
              "cpu_pct": {"taken": 0.18, "ticks": 0.18},
              "top_own_time": [{"function": "f", "own_pct": 1.0, "calls": 3}]}
    model = {"n": 60, "tiles": 16, "scoped_tiles": [6, 6], "frames_per_s": 30.0,
             "scoped_bytes_per_frame": [900, 900], "all_bytes_per_frame": 2800}
    run = {"n": 60, "region_side_m": 10.0, "tiles": 16, "healthy": True,
           "groups": {"scoped": group, "listen_all": group}, "agent_cpu_total_pct": 90.0,
           "foreign_cpu_pct": 1.0, "startup_s": 3.0, "busy_before_pct": 2.0,
           "others": {k: {"cpu_pct": 1.0, "rss_mb": 40.0}
                      for k in ("world", "tracker", "recorder", "launcher", "bench")},
           "tracker_stream": {"frames_per_s": 30.0, "sim_per_wall": 1.0}, "replay": replay,
           "per_agent": [{"cpu_pct": 2.0, "threads_pct": {"main": 1.5},
                          "rx_msgs_per_s_poses": 180.0}]}
    settings = {"density_per_m2": 0.6, "tile_size_m": 2.5, "control_rate_hz": 12.0,
                "frame_rate_hz": 30.0, "warmup_s": 10.0, "window_s": 20.0, "listen_all": 2}
    versions = dict.fromkeys(("eclipse-zenoh", "numpy", "scipy", "shapely", "msgpack"), "1")
    report = {"command": "bench", "date_utc": "today", "git": {"commit": "abc", "uncommitted": []},
              "machine": {"cpu": "cpu", "logical_cpus": 2, "usable_cpus": 2, "memory_gb": 8.0,
                          "platform": "linux", "python": "3", "versions": versions},
              "settings": settings, "runs": [run, {"n": 100, "error": "boom"}],
              "models": [model], "demand": bench.demand([run], {60: model}, settings),
              "targets": [{"met": True, "target": "t", "detail": "d"}]}
    text = bench.format_report(report)
    assert "| rx msg/s med / max | taken msg/s med |" in text
    assert "| 150 / 200 | 72 |" in text  # delivered, then taken, of the scoped agents
    assert "72 taken/s x (20 us decode + 5 us pose book)" in text
    assert "108/s superseded unseen" in text
    assert "| 60 | 180 | 72 |" in text  # the estimate: delivered and taken per agent
