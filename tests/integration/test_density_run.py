"""``anicov run`` with a moving density: the density process, its outage, the laws, the report.

- ``moving-target`` with the density process SIGKILLed mid-run (``kill_density`` with
  ``duration_s``): the run goes on, the agents keep moving on their extrapolated copy and
  say ``density_stale`` while it is down, then take the restarted process's jump and are
  fresh again.
- Issue 22, must-show 2 (the run half): ``moving-target-5`` (five robots, one moving
  Gaussian) run with ``law = "tvd"`` and with Lloyd (``single_integrator``): tvd's
  ``tracking_error_m`` is at least 5 times smaller. Why this density and not a uniform
  floor: docs/scenarios.md (the report, a moving density).
- Must-show 4: the report's ``H(t)`` and tracking error at the run's truth frames are the
  centralized study's (:meth:`anicov.study.simulate.Problem.tracking`) for the same
  positions and times, to round-off, and an independent raster of the same frames
  (:func:`anicov.geometry.grid_partition`) agrees within its stated bound.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from anicov.geometry import grid_partition
from anicov.study.simulate import Problem
from deploy import report
from deploy.recording import read_recording
from deploy.run_child import start_run
from deploy.scenario import SCENARIO_DIR

from .launch import RUN_TIMEOUT_S, assert_no_orphans

pytestmark = pytest.mark.integration

KILL_AT_S = 6.0
DOWN_S = 5.0
OUTAGE_RUN_S = 18.0
DENSITY_TIMEOUT_S = 1.0  # [agent] density_timeout_s of moving-target
#: Statuses within this much simulated time of a change may still show the old state
#: (the status rate, the pose's age, the restarted process's start-up).
SETTLE_S = 1.5
IMPROVEMENT = 5.0  # issue 22: tvd at least 5 times smaller than Lloyd
CHECKED_FRAMES = 6
GRID_RESOLUTION_M = 0.05


def scenario_text(name: str, **replace: str) -> str:
    """A shipped scenario's text with whole ``key = value`` lines replaced."""
    text = (SCENARIO_DIR / f"{name}.toml").read_text()
    for key, value in replace.items():
        text, count = re.subn(rf"(?m)^{key} = .*$", f"{key} = {value}", text)
        assert count == 1, key
    return text


def finished(run, out_dir) -> tuple[dict, object]:
    """Wait for the launcher; its summary and recording (it ran to ``max_time_s``)."""
    code = run.wait(RUN_TIMEOUT_S)
    assert code == 0, run.output()[-4000:]
    assert_no_orphans(out_dir)
    summary = json.loads((out_dir / "summary.json").read_text())
    assert summary["stop_reason"] == "max_time", summary["stop_reason"]
    assert summary["recording_complete"]
    for name in ("trajectories.png", "cost.png", "tracking_error.png"):
        assert (out_dir / name).stat().st_size > 10_000, name
    return summary, read_recording(out_dir / "run.mcap")


def test_agents_keep_going_on_a_stale_density_and_take_the_restarted_one(tmp_path):
    path = tmp_path / "outage.toml"
    path.write_text(
        # real time: at time scale 2 ten tvd agents at nice 19 outrun two cores, and one
        # may publish no status before the outage
        scenario_text("moving-target", max_time_s=str(OUTAGE_RUN_S), time_scale="1.0")
        + f'\n[[events]]\naction = "kill_density"\nat_s = {KILL_AT_S}\nduration_s = {DOWN_S}\n'
    )
    out = tmp_path / "run"
    summary, recording = finished(start_run(path, out), out)
    assert [e["action"] for e in summary["events"]] == ["kill_density", "start_density"]
    kill_s, start_s = (e["t_s"] for e in summary["events"])
    assert kill_s == pytest.approx(KILL_AT_S, abs=0.5)
    assert start_s - kill_s == pytest.approx(DOWN_S, abs=0.5)
    assert summary["exit_codes"]["density"] == 0  # the restarted one, stopped at the end
    assert all(code == 0 for name, code in summary["exit_codes"].items() if name != "density")

    # the wire: no density frame in the outage, then the new process's jump
    frames = [frame for _, frame in recording.densities]
    stamps = np.array([frame.stamp_s for frame in frames])
    assert not np.any((stamps > kill_s + 0.2) & (stamps < start_s - 0.2))
    restarted = [frame for frame in frames if frame.stamp_s >= start_s - 0.2]
    assert restarted and restarted[0].jump and restarted[0].seq == 0
    # each frame is the scenario's mixture at its stamp: what the report takes as truth
    for frame in frames[:: max(1, len(frames) // 20)]:
        truth = recording.scenario.density.at(frame.stamp_s)
        assert frame.mean == pytest.approx(np.array([b.mean for b in truth.bumps]), abs=1e-12)

    # every agent: fresh before, stale in the outage, fresh again on the new process
    by_robot: dict[int, list] = {}
    for _, status in recording.statuses:
        by_robot.setdefault(status.robot, []).append(status)
    assert sorted(by_robot) == list(range(recording.scenario.n))
    for robot, statuses in by_robot.items():
        before = [s for s in statuses if 2.0 < s.stamp_s < kill_s]
        during = [
            s for s in statuses if kill_s + DENSITY_TIMEOUT_S + SETTLE_S < s.stamp_s < start_s
        ]
        after = [s for s in statuses if s.stamp_s > start_s + SETTLE_S]
        assert before and during and after, robot
        assert not any(s.density_stale for s in before), robot
        assert all(s.density_stale for s in during), robot
        assert not any(s.density_stale for s in after), robot
        assert max(s.density_stamp_s for s in during) <= kill_s + 0.2  # the last old frame
        assert after[-1].density_stamp_s > start_s  # the new process's
    # the run went on: the robots kept moving through the outage
    truth = recording.truth
    inside = (truth.sim_s > kill_s + DENSITY_TIMEOUT_S) & (truth.sim_s < start_s)
    travelled = np.abs(np.diff(truth.xy_m[inside], axis=0)).sum(axis=(0, 2))
    assert np.all(travelled > 0.1), travelled


@pytest.fixture(scope="module")
def law_runs(tmp_path_factory):
    """moving-target-5 run with tvd and with Lloyd: {law: (summary, recording)}."""
    root = tmp_path_factory.mktemp("moving-target-5")
    runs = {}
    for law in ("tvd", "single_integrator"):
        path = root / f"{law}.toml"
        path.write_text(scenario_text("moving-target-5", law=f'"{law}"'))
        out = root / law
        runs[law] = finished(start_run(path, out), out)
    return runs


def test_tvd_tracks_five_times_closer_than_lloyd(law_runs):
    tvd = law_runs["tvd"][0]["tracking_error_m"]
    lloyd = law_runs["single_integrator"][0]["tracking_error_m"]
    print(f"tracking_error_m: tvd {tvd:.4f} m, Lloyd {lloyd:.4f} m, ratio {lloyd / tvd:.1f}")
    assert tvd * IMPROVEMENT <= lloyd, (tvd, lloyd)


def test_the_reports_cost_and_tracking_error_are_the_centralized_studys(law_runs):
    summary, recording = law_runs["tvd"]
    scenario, truth = recording.scenario, recording.truth
    run = report.series(recording)
    assert run.method == "exact"
    problem = Problem(scenario.region, scenario.density, sensor=scenario.shared_sensor)
    assert problem.moving
    samples = np.linspace(0, len(run.cost_index) - 1, CHECKED_FRAMES).round().astype(int)
    for k in samples:
        frame = run.cost_index[k]
        t_s, xy = float(truth.sim_s[frame]), truth.xy_m[frame]
        snapshot, _ = problem.tracking(xy, t_s)
        # the same exact partition of phi(., t): equal to round-off
        assert run.cost[k] == pytest.approx(snapshot.total_cost, rel=1e-12, abs=1e-15)
        gap = np.hypot(*(snapshot.centroids - xy).T)
        assert run.tracking_error_m[k] == pytest.approx(gap, rel=1e-9, abs=1e-12)
        assert summary["tracking_error"]["mean_m"][k] == pytest.approx(gap.mean(), rel=1e-9)
        # and an independent raster of the same frame within its stated bound
        grid = grid_partition(
            [scenario.shared_sensor] * len(xy),
            scenario.region,
            xy,
            scenario.density.at(t_s),
            GRID_RESOLUTION_M,
        )
        assert abs(grid.total_cost - run.cost[k]) <= float(np.sum(grid.cost_error))
    assert summary["final_cost"] == pytest.approx(run.cost[-1])
    assert summary["tracking_error"]["t_s"] == pytest.approx(truth.sim_s[run.cost_index])
