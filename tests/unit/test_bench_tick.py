"""The side-by-side replay: kept inputs, sensor states in the replay, bench_tick's report."""

import json
import sys

import pytest

from anicov.wire import SensorState, TileGrid, decode_message, sensor_key
from bench.swarm.replay import (
    NodeReplay,
    load_window,
    replay_agent,
    replay_saved,
    save_window,
)
from deploy import process_configs
from deploy.graph import agent_name

from .test_bench_swarm import ROOT, agent_config, frames_of, make_scenario, parse_agent


def sensor_samples(scenario, t0_s, count, rate_hz=5.0):
    """Every robot's sensor state on its tile's key, ``count`` times at ``rate_hz``."""
    grid = TileGrid.from_region(scenario.region, scenario.camera.tile_size_m)
    tiles = grid.tiles_of(scenario.robots.xy_m).tolist()
    samples = []
    for seq in range(count):
        for robot, (sensor, tile) in enumerate(zip(scenario.sensors, tiles, strict=True)):
            state = SensorState(
                robot=robot,
                seq=seq,
                stamp_s=seq / rate_hz,
                a=sensor.a,
                b=sensor.b,
                c=sensor.c,
                theta_rad=sensor.theta,
                mount="world",
            )
            key = sensor_key(scenario.swarm, *tile, robot)
            samples.append((t0_s + seq / rate_hz + 1e-5 * robot, key, state.encode()))
    return samples


def test_replayed_sensor_states_are_taken_and_timed_apart(tmp_path):
    scenario = make_scenario(n=8, sensors="random")
    config = parse_agent(agent_config(scenario, 3, tmp_path))
    poses = frames_of(scenario, 10.0, 15)
    window = sorted(poses + sensor_samples(scenario, 10.0, 3), key=lambda s: s[0])
    replay = NodeReplay(config, scenario.n, None, window[0][0])  # no answers to queries
    cost = replay.run(window)
    # the sensors came from the samples, not from queries (none answers them here)
    assert all(replay.node._sensors.sensor(r) is not None for r in range(scenario.n) if r != 3)
    status = decode_message(replay.session.puts_on("anicov/*/status/3")[-1])
    assert status.certified and replay.node.drops.total == 0
    assert cost.sensors_ms > 0
    # the sensor states count as neither delivered nor taken pose samples
    assert cost.delivered_per_s == replay_agent_delivered(scenario, tmp_path, poses)
    split = cost.split_ms
    assert set(split) == {"intake", "decision", "publish", "rest"}
    per_tick = cost.taken_per_s / cost.ticks_per_s * cost.sample_us / 1e3
    assert split["intake"] == pytest.approx(per_tick + cost.sensors_ms)
    assert split["decision"] == cost.decide_ms and split["rest"] == cost.other_ms


def replay_agent_delivered(scenario, tmp_path, poses):
    """Pose samples delivered per second when the window holds only the poses."""
    return replay_agent(agent_config(scenario, 3, tmp_path), poses, scenario.n).delivered_per_s


def kept_run(tmp_path, robot=5):
    """A run folder as bench_swarm --keep-runs leaves it: configs and the kept window."""
    scenario = make_scenario(n=12)
    config = tmp_path / "config" / f"{agent_name(robot)}.json"
    config.parent.mkdir(parents=True)
    config.write_text(json.dumps(process_configs.agent_config(scenario, robot, scenario.swarm)))
    window = frames_of(scenario, 5.0, 30)
    save_window(tmp_path, robot, scenario.n, window, scenario.sensors)
    return scenario, config, window


def test_a_kept_window_replays_as_the_run_did(tmp_path):
    scenario, config, window = kept_run(tmp_path)
    robot, robots, kept, sensors = load_window(tmp_path)
    assert (robot, robots) == (5, scenario.n)
    assert kept == window and list(sensors) == list(scenario.sensors)
    again, first = replay_saved(tmp_path, config.name), replay_agent(config, window, scenario.n)
    assert again.robot == 5
    for name in ("delivered_per_s", "taken_per_s", "ticks_per_s", "statuses_per_s"):
        assert getattr(again, name) == getattr(first, name)


def test_bench_tick_reports_both_trees_side_by_side(tmp_path, capsys):
    kept_run(tmp_path / "run")
    sys.path.insert(0, str(ROOT / "bench"))
    try:
        import bench_tick
    finally:
        sys.path.remove(str(ROOT / "bench"))
    code = bench_tick.main(
        [
            "--runs",
            str(tmp_path / "run"),
            "--trees",
            str(ROOT),
            str(ROOT),
            "--repeats",
            "1",
            "--out-dir",
            str(tmp_path / "out"),
        ]
    )
    assert code == 0
    text = (tmp_path / "out" / "tick.md").read_text()
    for row in ("| before |", "| after |", "| before / after |", "PoseFrame", "Status"):
        assert row in text
    report = json.loads((tmp_path / "out" / "tick.json").read_text())
    (run,) = report["runs"]
    for side in ("before", "after"):
        assert run[side]["total_ms"]["median"] > 0
        assert run[side]["decode_us"]["PoseFrame"] > 0


def test_wake_ups_are_counted_per_thread_class(tmp_path):
    from bench.swarm.wakeups import switches

    here = tmp_path / "4242"
    for tid, comm, voluntary, involuntary in ((4242, "python", 12, 30), (4243, "app-0", 61, 6)):
        task = here / "task" / str(tid)
        task.mkdir(parents=True)
        (task / "comm").write_text(comm + "\n")
        (task / "status").write_text(
            f"Name:\t{comm}\nvoluntary_ctxt_switches:\t{voluntary}\n"
            f"nonvoluntary_ctxt_switches:\t{involuntary}\n"
        )
    (here / "comm").write_text("python\n")
    assert switches(4242, tmp_path) == {4242: ("main", 12, 30), 4243: ("app", 61, 6)}
