"""Finite-size robots as real processes: crowded-start, buffered and unbuffered.

The first seconds of ``crowded-start`` (30 discs of radius 0.1 m three radii apart in a
corner), when the bodies are closest (measured: the unbuffered law's closest pair at
t = 4.3 s, contacts from t = 0.6 s on):

- the default buffered law: no contact at all and every pair at least ``2 r`` apart,
  also around a robot SIGKILLed at t = 2 s in the middle of the crowd, whose body the
  survivors keep clear of as an obstacle;
- the paper's unbuffered law (``[agent] buffered = false``) from the same start: bodies
  overlap.

The whole runs (to convergence, with the final costs) are in docs/benchmarks.md.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from deploy.recording import read_recording
from deploy.run_child import start_run
from deploy.scenario import load_scenario, scenario_path

from .launch import RUN_TIMEOUT_S, assert_no_orphans

pytestmark = [pytest.mark.integration, pytest.mark.slow]

DEAD = 14  # the middle of the 10 x 3 grid
STOP_TIMEOUT_S = 20.0
KILL = f"""
[[events]]
at_s = 2.0
action = "kill"
robot = {DEAD}
"""


def _ran(tmp_path, text: str, max_time_s: float) -> tuple[dict, object]:
    scenario = tmp_path / "scenario.toml"
    # 30 agents at nice 19 on 2 cores: give a busy machine time for the graceful stop.
    scenario.write_text(text.replace("[run]\n", f"[run]\nstop_timeout_s = {STOP_TIMEOUT_S}\n", 1))
    out = tmp_path / "run"
    run = start_run(scenario, out, "--max-time", str(max_time_s))
    assert run.wait(RUN_TIMEOUT_S) == 0, run.output()[-4000:]
    assert_no_orphans(out)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["recording_complete"] and summary["stop_reason"] == "max_time", summary
    return summary, read_recording(out / "run.mcap")


def test_buffered_bodies_never_touch_even_around_a_dead_robot(tmp_path):
    radius_m = load_scenario("crowded-start").dynamics.radius_m
    summary, recording = _ran(tmp_path, scenario_path("crowded-start").read_text() + KILL, 12.0)
    assert summary["collisions"] == [], summary["collisions"]
    assert summary["min_distance_m"] >= 2 * radius_m, summary["min_distance_m"]
    assert summary["failed_robots"] == [DEAD]
    # every body, the dead one included (the world halts it where it stands), 2 r apart
    truth = recording.truth
    gaps = truth.xy_m[:, :, None, :] - truth.xy_m[:, None, :, :]
    distance = np.hypot(gaps[..., 0], gaps[..., 1])
    n = distance.shape[1]
    distance[:, np.arange(n), np.arange(n)] = np.inf
    dead = int(np.flatnonzero(truth.ids == DEAD)[0])
    assert distance.min() >= 2 * radius_m, distance.min()
    assert distance[:, dead].min() >= 2 * radius_m
    assert truth.sim_s[-1] >= 10.0


def test_the_unbuffered_law_of_the_paper_collides_from_the_same_start(tmp_path):
    radius_m = load_scenario("crowded-start").dynamics.radius_m
    text = scenario_path("crowded-start").read_text()
    assert "\nbuffered = true" in text
    summary, _ = _ran(tmp_path, text.replace("\nbuffered = true", "\nbuffered = false"), 6.0)
    assert summary["collisions"], summary
    assert summary["min_distance_m"] < 2 * radius_m, summary["min_distance_m"]
