"""``anicov run --routers 3``: three router processes on loopback in a chain, one per host.

- Secured paper-5.1 on three routers (agents 0 and 1 on router 0 with the world, the
  tracker and the recorder, agent 2 on router 1, agent 3 on router 2) ends within 1 % of
  the centralized descent from the same start. The routers' access-control trace counts
  every message (:mod:`deploy.traffic`): what the clients published equals, kind by kind,
  what the recorder recorded, and only what a subscriber beyond a link asked for crosses
  it: the truth and the world status never leave router 0, the poses go down the chain
  to the agents, the agents' commands and statuses come up it to the world and the
  recorder.
- Router 2 SIGKILLed while the robots move: robot 3's token vanishes for the others, the
  world halts its body, the survivors drop it; the launcher restarts the router on its
  port, robot 3 rejoins and the run converges with all four (summary.json says so).
"""

from __future__ import annotations

import json
import os
import re
import signal

import numpy as np
import pytest

from anicov.study.simulate import Law, Problem, simulate
from deploy import report, traffic
from deploy.recording import read_recording
from deploy.run_child import start_run
from deploy.scenario import load_scenario
from deploy.waiting import wait_for

from .conftest import REPO_ROOT
from .launch import RUN_TIMEOUT_S, assert_no_orphans

pytestmark = [pytest.mark.integration, pytest.mark.slow]

PAPER_5_1 = REPO_ROOT / "deploy" / "scenarios" / "paper-5.1.toml"
ROUTERS = 3
TIME_SCALE = "2"  # 4 starves the agents of CPU on two shared cores with three routers
KILL_AFTER_SIM_S = 4.0
START_TIMEOUT_S = 120.0
DETECTION_LIMIT_S = 2.0
FLIGHT_NS = 100e6  # a command already on its way when the router died
#: The world's command timeout in the router-kill test, simulated s (paper-5.1's is 0.5).
#: On a quiet machine the launcher respawns the router and robot 3 is back within 0.4 s
#: of wall time: with 0.5 s (0.25 s of wall at time scale 2) plus the flight, 8 truth
#: frames showed it halted; 0.2 s leaves the outage room to show it.
OUTAGE_COMMAND_TIMEOUT_S = 0.2


def secured_scenario(tmp_path, command_timeout_s: float | None = None):
    """paper-5.1 with ``[security] enabled = true`` (the routers' ACL counts the traffic).

    ``command_timeout_s`` replaces the world's (simulated seconds).
    """
    text = PAPER_5_1.read_text()
    if command_timeout_s is not None:
        text, replaced = re.subn(
            r"(?m)^command_timeout_s = .*$", f"command_timeout_s = {command_timeout_s}", text
        )
        assert replaced == 1
    path = tmp_path / "paper-5.1-secured.toml"
    path.write_text(f"{text}\n[security]\nenabled = true\n")
    return path


def finished(run, out) -> dict:
    code = run.wait(RUN_TIMEOUT_S)
    assert code == 0, run.output()[-4000:]
    assert_no_orphans(out)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["converged"] and summary["stop_reason"] == "converged", summary
    assert summary["failed_robots"] == [], summary
    return summary


def test_three_routers_converge_and_only_what_is_subscribed_crosses_a_link(tmp_path, monkeypatch):
    monkeypatch.setenv(*next(iter(traffic.TRACE_ENV.items())))
    out = tmp_path / "run"
    summary = finished(
        start_run(
            secured_scenario(tmp_path), out, "--routers", str(ROUTERS), "--time-scale", TIME_SCALE
        ),
        out,
    )
    scenario = load_scenario("paper-5.1")
    problem = Problem(scenario.region, scenario.density, sensor=scenario.shared_sensor)
    reference = simulate(
        problem, scenario.robots.xy_m, Law("euler", scenario.agent.gain_1_s, 0.02), 1e-7, 100_000
    )
    assert reference.converged
    assert abs(summary["final_cost"] - reference.final_cost) <= 0.01 * reference.final_cost

    launcher = (out / "logs" / "launcher.log").read_text()
    for k in range(ROUTERS):
        assert f"started router-{k}" in launcher
    agents = {
        r: re.search(r"--connect (\S+)", (out / "logs" / f"agent-{r}.log").read_text())[1]
        for r in range(scenario.n)
    }
    assert agents[0] == agents[1] != agents[2] != agents[3] != agents[0]  # hosts 0, 0, 1, 2

    zids = [
        json.loads((out / "security" / f"router-{k}.json5").read_text())["id"]
        for k in range(ROUTERS)
    ]
    logs = {k: (out / "logs" / f"router-{k}.log").read_text() for k in range(ROUTERS)}
    counted = traffic.traffic(logs, zids, summary["swarm"])
    recorded = {k: v for k, v in summary["messages"].items() if k != "liveliness"}
    published = counted.total_published
    for kind, count in recorded.items():  # the recorder sees every message once
        assert abs(published[kind] - count) <= max(3, 0.01 * count), (kind, published, recorded)
    assert set(counted.links) == {(0, 1), (1, 0), (1, 2), (2, 1)}  # the chain
    down = {(0, 1), (1, 2)}  # away from router 0; the others lead up to it
    for link, kinds in counted.links.items():
        assert set(kinds) <= ({"poses"} if link in down else {"cmd", "status"}), (link, kinds)
    # every pose frame goes down to each agent's host, once per link
    for link in down:
        assert counted.links[link]["poses"] == pytest.approx(published["poses"], rel=0.05)
    # robot 2's and 3's commands reach the world on router 0, robot 3's over two links
    assert counted.links[(1, 0)]["cmd"] == pytest.approx(
        counted.published[1]["cmd"] + counted.published[2]["cmd"], rel=0.02
    )
    assert counted.links[(2, 1)]["cmd"] == pytest.approx(counted.published[2]["cmd"], rel=0.02)
    crossing = sum(counted.total_crossing.values())
    assert crossing < sum(published.values()), counted.table()  # the truth stays on host 0
    print(counted.table())


def test_a_killed_router_is_restarted_and_its_robot_rejoins(tmp_path):
    out = tmp_path / "run"
    scenario = secured_scenario(tmp_path, OUTAGE_COMMAND_TIMEOUT_S)
    run = start_run(scenario, out, "--routers", str(ROUTERS), "--time-scale", TIME_SCALE)
    launcher_log = out / "logs" / "launcher.log"

    def moving() -> bool:
        times = re.findall(r"\bt\s+([0-9.]+) s \|", run.output())
        return bool(times) and float(times[-1]) >= KILL_AFTER_SIM_S

    wait_for(
        moving,
        START_TIMEOUT_S,
        "the swarm moving",
        abort=lambda: None if run.popen.poll() is None else run.output()[-3000:],
    )
    pid = int(re.search(r"started router-2 \(pid (\d+)\)", launcher_log.read_text())[1])
    os.killpg(pid, signal.SIGKILL)
    summary = finished(run, out)
    log = launcher_log.read_text()
    assert "router-2 exited with code -9; respawned" in run.output(), run.output()[-3000:]
    assert len(re.findall(r"started router-2 \(pid", log)) == 2
    respawn = [e for e in summary["events"] if e["action"] == "respawn"]
    assert len(respawn) == 1 and respawn[0]["robot"] is None, summary["events"]
    assert set(summary["exit_codes"].values()) == {0}, summary["exit_codes"]

    recording = read_recording(out / "run.mcap")
    downs = [t for t, robot, alive in recording.liveliness if robot == 3 and not alive]
    ups = [t for t, robot, alive in recording.liveliness if robot == 3 and alive]
    assert downs and ups[-1] > downs[0], recording.liveliness  # gone, then back
    others = [
        t for t, robot, alive in recording.liveliness if robot != 3 and not alive and t < ups[-1]
    ]
    assert not others, others  # the other hosts' robots never left
    # the world halted robot 3 once its last command timed out, until the router was back
    truth = recording.truth
    timeout_ns = recording.scenario.world.command_timeout_s / float(TIME_SCALE) * 1e9
    cut = (truth.log_ns > downs[0] + timeout_ns + FLIGHT_NS) & (truth.log_ns < ups[-1])
    gone_ms, frames = (ups[-1] - downs[0]) / 1e6, np.count_nonzero(cut)
    print(f"robot 3 gone {gone_ms:.0f} ms, at rest in {frames} truth frames")
    assert frames > 10, (downs[0], ups[-1])
    resting = truth.xy_m[cut, int(np.flatnonzero(truth.ids == 3)[0])]
    assert np.ptp(resting, axis=0).max() < 1e-9, resting
    # ... and the survivors dropped it within the lease
    detection = report.detection_s(recording, downs[0], 3, ups[-1])
    assert detection is not None and detection < DETECTION_LIMIT_S, detection
