"""``anicov run`` end to end: real processes on loopback, checked against the centralized math.

- paper-5.1 as processes (tracker noise off) ends where the centralized continuous Lloyd
  descent from the same start ends: final cost within 1 %.
- experiment-6.3: the SIGKILLed robot is dropped by the survivors within 1 s, the world
  halts its body, and the survivors end within 2 % of the centralized optimum from their
  positions at the kill; ``anicov report`` rebuilds the same summary from run.mcap alone.

Every run uses ``time_scale > 1`` only where it does not change the result (the laws run
on simulated time; failure detection is timed on the wall clock).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest
from mcap.reader import make_reader

from anicov.study.simulate import Law, Problem, simulate
from deploy.recording import read_recording
from deploy.run_child import start_run
from deploy.scenario import load_scenario

from .conftest import REPO_ROOT
from .launch import RUN_TIMEOUT_S, assert_no_orphans

pytestmark = pytest.mark.integration

CENTRAL_DT_S = 0.02
CENTRAL_TOLERANCE_M = 1e-7
FLIGHT_S = 0.1  # a message sent just before the SIGKILL may arrive just after the event


def centralized_final_cost(scenario, positions, law: Law) -> float:
    """Final H of the centralized simulation of ``law`` from ``positions`` (n, 2)."""
    problem = Problem(scenario.region, scenario.density, sensor=scenario.shared_sensor)
    result = simulate(problem, positions, law, CENTRAL_TOLERANCE_M, 100_000)
    assert result.converged
    return result.final_cost


def finished(run, out_dir) -> dict:
    """Wait for the launcher, check it stopped cleanly and converged; the summary."""
    code = run.wait(RUN_TIMEOUT_S)
    assert code == 0, run.output()[-4000:]
    assert_no_orphans(out_dir)
    summary = json.loads((out_dir / "summary.json").read_text())
    assert summary["converged"], summary
    assert summary["recording_complete"]
    for name in ("trajectories.png", "cost.png", "min_distance.png"):
        assert (out_dir / name).stat().st_size > 10_000, name
    return summary


def test_paper_5_1_reaches_the_centralized_configuration(tmp_path):
    out = tmp_path / "paper-5.1"
    summary = finished(start_run("paper-5.1", out, "--time-scale", "4"), out)
    scenario = load_scenario("paper-5.1")
    # the continuous descent of eq. 20 (Euler, k dt = 0.02), as the agents run it
    reference = centralized_final_cost(
        scenario, scenario.robots.xy_m, Law("euler", scenario.agent.gain_1_s, CENTRAL_DT_S)
    )
    assert abs(summary["final_cost"] - reference) <= 0.01 * reference, (summary, reference)
    assert summary["exit_codes"] == {
        **{f"agent-{i}": 0 for i in range(4)},
        "tracker": 0,
        "world": 0,
    }
    assert summary["min_distance_m"] > 2 * scenario.dynamics.radius_m
    assert summary["stop_reason"] == "converged"


@pytest.fixture(scope="module")
def failure_run(tmp_path_factory):
    """experiment-6.3 run once (time scale 2) for the tests below; its folder."""
    out = tmp_path_factory.mktemp("experiment-6.3") / "run"
    summary = finished(start_run("experiment-6.3", out, "--time-scale", "2"), out)
    return out, summary


def test_experiment_6_3_survivors_detect_the_failure_and_redeploy(failure_run):
    out, summary = failure_run
    (kill,) = summary["events"]
    assert kill["action"] == "kill" and kill["trigger"] == "converged"
    dead = kill["robot"]
    assert summary["failed_robots"] == [dead]
    assert summary["exit_codes"][f"agent-{dead}"] == -9  # SIGKILL
    assert kill["detection_s"] is not None and kill["detection_s"] < 1.0, kill

    recording = read_recording(out / "run.mcap")
    scenario = recording.scenario
    kill_ns = next(t for t, e in recording.events if e.name == "kill")
    truth = recording.truth
    at_kill = int(np.searchsorted(truth.log_ns, kill_ns))
    column = int(np.flatnonzero(truth.ids == dead)[0])
    # the bottom robot was the one killed
    assert truth.xy_m[at_kill, column, 1] == pytest.approx(truth.xy_m[at_kill, :, 1].min())

    survivors = np.delete(truth.xy_m[at_kill], column, axis=0)
    reference = centralized_final_cost(scenario, survivors, Law("lloyd"))
    assert abs(summary["final_cost"] - reference) <= 0.02 * reference, (summary, reference)

    # its controller is gone: nothing from it after the kill (but what it sent just before
    # and was still in flight, FLIGHT_S) ...
    swarm = recording.metadata["swarm"]
    with (out / "run.mcap").open("rb") as stream:
        late = [
            message.log_time
            for _, _, message in make_reader(stream).iter_messages(
                topics=[f"anicov/{swarm}/cmd/{dead}", f"anicov/{swarm}/status/{dead}"]
            )
            if message.log_time > kill_ns + FLIGHT_S * 1e9
        ]
    assert not late
    kill_s = float(recording.to_sim_s(kill_ns))
    # ... and the world halts its body once its last command times out
    halted_s = kill_s + scenario.world.command_timeout_s + 0.1
    after = truth.sim_s >= halted_s
    assert np.count_nonzero(after) > 10
    resting = truth.xy_m[after, column]
    assert np.ptp(resting, axis=0).max() < 1e-9, resting


def test_report_rebuilds_the_summary_from_the_mcap_alone(failure_run, tmp_path):
    out, summary = failure_run
    copy = tmp_path / "copy"
    copy.mkdir()
    shutil.copy(out / "run.mcap", copy / "run.mcap")  # nothing else of the run
    result = subprocess.run(
        [sys.executable, "-m", "deploy.cli", "report", str(copy)],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    assert json.loads((copy / "summary.json").read_text()) == summary
    for name in ("trajectories.png", "cost.png", "min_distance.png"):
        assert (copy / name).is_file()
