"""``anicov run`` life cycle: Ctrl-C, a SIGKILLed launcher, an existing router, events.

Real processes on loopback; every wait is a condition with a deadline, and every test
checks that no process of the run is left behind.
"""

from __future__ import annotations

import json
import os
import signal

import numpy as np
import pytest

from deploy.recording import read_recording
from deploy.router import free_loopback_port
from deploy.run_child import start_run
from deploy.scenario import scenario_path
from deploy.waiting import wait_for

from .launch import RUN_TIMEOUT_S, assert_no_orphans, processes_mentioning

pytestmark = pytest.mark.integration

STARTUP_S = 120.0
TIME_SCALE = 4
COMMAND_FLIGHT_NS = 50e6  # an agent's last command, sent before its status said stale


def test_ctrl_c_stops_a_run_on_an_existing_router(tmp_path, spawn):
    endpoint = f"tcp/127.0.0.1:{free_loopback_port()}"
    router = spawn("deploy.cli", "router", "--listen", endpoint, name="router")
    wait_for(lambda: "router listening on" in router.stdout(), 30, "the router", abort=spawn.died)
    out = tmp_path / "run"
    run = start_run("paper-5.1", out, "--connect", endpoint, "--max-time", "600")
    wait_for(lambda: "alive 4/4" in run.output(), STARTUP_S, "all four agents alive")
    run.signal(signal.SIGINT)
    assert run.wait(120) == 130, run.output()[-3000:]
    assert_no_orphans(out)
    assert router.alive  # the launcher used the router, it did not own it
    summary = json.loads((out / "summary.json").read_text())
    assert summary["stop_reason"] == "interrupted"
    assert summary["recording_complete"]
    assert set(summary["exit_codes"].values()) == {0}, summary["exit_codes"]


def test_a_sigkilled_launcher_takes_its_children_along(tmp_path):
    out = tmp_path / "run"
    run = start_run("paper-5.1", out, "--max-time", "600")
    wait_for(lambda: "alive 4/4" in run.output(), STARTUP_S, "all four agents alive")
    run.signal(signal.SIGKILL)
    run.wait(30)
    assert_no_orphans(out)  # PR_SET_PDEATHSIG, set by the exec stub of every child


@pytest.mark.slow
def test_scheduled_kill_restart_and_silent_tracker(tmp_path):
    scenario = tmp_path / "events.toml"
    scenario.write_text(
        scenario_path("paper-5.1").read_text()
        + """
[[events]]
at_s = 3.0
action = "kill"
robot = 3
duration_s = 3.0   # restarted at 6 s

[[events]]
at_s = 8.0
action = "stop_tracker"
duration_s = 2.0   # started again at 10 s
"""
    )
    out = tmp_path / "run"
    run = start_run(scenario, out, "--time-scale", str(TIME_SCALE))
    assert run.wait(RUN_TIMEOUT_S) == 0, run.output()[-4000:]
    assert_no_orphans(out)
    summary = json.loads((out / "summary.json").read_text())
    actions = [(e["action"], e["robot"]) for e in summary["events"]]
    assert actions == [("kill", 3), ("restart", 3), ("stop_tracker", None), ("start_tracker", None)]
    times = [e["t_s"] for e in summary["events"]]
    # 1 simulated s is 0.25 s of wall at time scale 4: the launcher's loop, at nice 0 beside
    # the agents, was seen 0.16 s late on this 2-core machine (0.5 s failed 1 run in 3)
    assert times == pytest.approx([3.0, 6.0, 8.0, 10.0], abs=1.0)
    detection_s = summary["events"][0]["detection_s"]
    assert detection_s is not None and detection_s < 1.0, summary["events"]
    assert summary["failed_robots"] == [] and summary["converged"]
    assert summary["exit_codes"]["agent-3"] == 0  # the restarted instance, stopped cleanly

    # without camera frames every agent's pose goes stale, and from the moment the last
    # of them says so (its status, published on the change) every robot holds still; the
    # moment, not a fixed delay after the event: a starved agent at nice 19 notices late.
    # A restarted agent still starting up commands nothing: the world's command timeout
    # holds its robot.
    recording = read_recording(out / "run.mcap")
    dark_ns, back_ns = (
        t for t, e in recording.events if e.name in ("stop_tracker", "start_tracker")
    )
    reporting, went_stale = set(), {}
    for log_ns, status in recording.statuses:
        if dark_ns < log_ns < back_ns:
            reporting.add(status.robot)
            if status.stale:
                went_stale.setdefault(status.robot, log_ns)
    assert {0, 1, 2} <= reporting and set(went_stale) == reporting, (reporting, went_stale)
    timeout_ns = recording.scenario.world.command_timeout_s / TIME_SCALE * 1e9
    still_ns = max(max(went_stale.values()), dark_ns + timeout_ns) + COMMAND_FLIGHT_NS
    quiet = (recording.truth.log_ns > still_ns) & (recording.truth.log_ns < back_ns)
    assert np.count_nonzero(quiet) > 10, (still_ns, times)
    assert np.ptp(recording.truth.xy_m[quiet], axis=0).max() < 1e-9


@pytest.mark.slow
def test_an_agent_that_exits_by_itself_is_respawned_when_declared(tmp_path):
    scenario = tmp_path / "respawn.toml"
    scenario.write_text(
        scenario_path("paper-5.1").read_text().replace("[agent]\n", "[agent]\nrespawn = true\n")
    )
    out = tmp_path / "run"
    run = start_run(scenario, out, "--time-scale", "4", "--max-time", "600")
    wait_for(lambda: "alive 4/4" in run.output(), STARTUP_S, "all four agents alive")
    (agent,) = processes_mentioning(str(out / "config" / "agent-1.json"))
    os.kill(agent, signal.SIGTERM)  # from outside the launcher: a clean exit it did not ask for
    wait_for(lambda: "agent-1 exited with code 0; respawned" in run.output(), 60, "the respawn")
    assert run.wait(RUN_TIMEOUT_S) == 0, run.output()[-4000:]  # and the run still converges
    assert_no_orphans(out)
    summary = json.loads((out / "summary.json").read_text())
    assert [(e["action"], e["robot"]) for e in summary["events"]] == [("respawn", 1)]
    assert summary["converged"] and summary["failed_robots"] == []
