"""Faults not covered elsewhere, with real processes over Zenoh on loopback.

- The world simulator SIGKILLed and restarted: no agent crashes, every agent goes stale
  (zero command) and resumes on the restarted world's poses; the swarm converges to the
  centralized optimum from the (same) start.
- A hung agent (SIGSTOP): the others drop it from their partition within the Zenoh lease
  (:data:`anicov.wire.session.LEASE_S`); after SIGCONT it rejoins and the swarm converges.
- The router SIGKILLed and restarted on the same port during ``anicov run --connect``:
  every client (launcher, recorder, world, tracker, agents) reconnects by itself and the
  run finishes converged; the recording holds truth from before and after the outage.
- Five agents of a 60-robot run SIGKILLed at once from outside the launcher (as a user
  does by hand): the report gives each its own detection figure, within the lease, and
  the run ends with exit code 3 and a last line that says so (``--allow-kills``: 0).

Already covered elsewhere (not repeated): an agent killed and restarted with the same id,
and a stopped and restarted tracker (``test_run_lifecycle``), a silent tracker and a
duplicate id (``test_agents``). Each test prints the measured detection and recovery
times that ``bench/faults.md`` quotes.
"""

from __future__ import annotations

import json
import os
import re
import signal
import time

import numpy as np
import pytest
import zenoh

from anicov.study.simulate import Law
from anicov.wire import Status, status_wildcard
from anicov.wire.session import LEASE_S, make_config
from deploy.graph import agent_name, build
from deploy.recording import read_recording
from deploy.router import free_loopback_port
from deploy.run_child import start_run
from deploy.run_folder import RunFolder
from deploy.scenario import load_scenario, scenario_path
from deploy.waiting import wait_for

from .launch import RUN_TIMEOUT_S, assert_no_orphans, processes_mentioning
from .test_run import CENTRAL_DT_S, centralized_final_cost

pytestmark = [pytest.mark.integration, pytest.mark.slow]

N = 3
STARTUP_S = 60.0


def three_robot_scenario(swarm: str, time_scale: float = 1.0) -> str:
    """paper-5.1 with three of its robots, on ``swarm``."""
    text = scenario_path("paper-5.1").read_text()
    text = text.replace('name = "paper-5.1"', f'name = "faults"\nswarm = "{swarm}"')
    text = text.replace("time_scale = 1.0", f"time_scale = {time_scale}")
    return text.replace(
        "poses = [[0.30, 0.20, 0.0], [0.80, 0.35, 0.0], [0.25, 0.70, 0.0], [0.65, 0.85, 0.0]]",
        "poses = [[0.30, 0.20, 0.0], [0.80, 0.35, 0.0], [0.25, 0.70, 0.0]]",
    )


class Statuses:
    """Every agent status received, with its receive time (monotonic seconds)."""

    def __init__(self) -> None:
        self.items: list[tuple[float, Status]] = []

    def on_sample(self, sample: zenoh.Sample) -> None:
        self.items.append((time.monotonic(), Status.decode(sample.payload.to_bytes())))

    def since(self, t_s: float, robot: int | None = None) -> list[tuple[float, Status]]:
        return [
            (t, s) for t, s in list(self.items) if t >= t_s and (robot is None or s.robot == robot)
        ]

    def latest(self) -> dict[int, Status]:
        return {s.robot: s for _, s in list(self.items)}

    def first_time(self, since_s: float, robot: int, condition) -> float | None:
        return next((t for t, s in self.since(since_s, robot) if condition(s)), None)


class SpawnedSwarm:
    """World, tracker and three agents, spawned by the test on its router."""

    def __init__(self, tmp_path, router, swarm: str, spawn) -> None:
        path = tmp_path / "faults.toml"
        path.write_text(three_robot_scenario(swarm))
        self.scenario = load_scenario(path)
        self.folder = RunFolder(tmp_path / "run")
        self.folder.write_configs(self.scenario, build(self.scenario, swarm))
        self.flags = [*router.client_args, "--swarm", swarm]
        self.spawn = spawn
        self.statuses = Statuses()
        self._sub = router.session.declare_subscriber(
            status_wildcard(swarm), self.statuses.on_sample
        )
        self.agents = [self.agent(robot) for robot in range(N)]
        self.tracker = spawn(
            "tracker", "--tracker-config", self.folder.config("tracker"), *self.flags
        )
        self.world = None

    def agent(self, robot: int):
        return self.spawn(
            "agents",
            "--id",
            robot,
            "--agent-config",
            self.folder.config(agent_name(robot)),
            *self.flags,
            name=agent_name(robot),
        )

    def start_world(self):
        self.world = self.spawn(
            "sim_world", "--world-config", self.folder.config("world"), *self.flags, name="world"
        )
        return self.world

    def all_publishing(self, since_s: float, condition=lambda s: True) -> bool:
        return all(self.statuses.first_time(since_s, r, condition) is not None for r in range(N))

    def converged(self) -> bool:
        latest = self.statuses.latest()
        return len(latest) == N and all(
            s.converged and s.certified and not s.stale and len(s.neighbours) > 0
            for s in latest.values()
        )

    def describe(self) -> str:
        return "; ".join(
            f"{r}: conv {s.converged} cert {s.certified} stale {s.stale} "
            f"nb {s.neighbours.tolist()} pos {np.round(s.position, 3).tolist()}"
            for r, s in sorted(self.statuses.latest().items())
        )

    def cost(self) -> float:
        return sum(s.cost for s in self.statuses.latest().values())

    def reference_cost(self) -> float:
        scenario = self.scenario
        return centralized_final_cost(
            scenario, scenario.robots.xy_m, Law("euler", scenario.agent.gain_1_s, CENTRAL_DT_S)
        )

    def close(self) -> None:
        self._sub.undeclare()


@pytest.fixture
def spawned(tmp_path, zenoh_router, swarm, spawn):
    rig = SpawnedSwarm(tmp_path, zenoh_router, swarm, spawn)
    yield rig
    rig.close()


def test_world_killed_and_restarted_the_agents_hold_then_resume(spawned):
    rig = spawned
    t0 = time.monotonic()
    wait_for(
        lambda: "tracker '" in rig.tracker.stderr() + rig.tracker.stdout(),
        STARTUP_S,
        "the tracker",
        abort=rig.spawn.died,
    )
    rig.start_world()
    wait_for(
        lambda: rig.all_publishing(t0, lambda s: not s.stale),
        STARTUP_S,
        "every agent on the world's poses",
        abort=rig.spawn.died,
    )
    os.killpg(rig.world.pid, signal.SIGKILL)
    killed_s = time.monotonic()
    assert rig.world.wait(10) == -signal.SIGKILL
    rig.world.stopped_by = "SIGKILL"
    # without truth, no camera frames: every agent goes stale and commands zero
    wait_for(
        lambda: rig.all_publishing(killed_s, lambda s: s.stale),
        10,
        "every agent stale",
        abort=rig.spawn.died,
    )
    detection_s = max(
        rig.statuses.first_time(killed_s, r, lambda s: s.stale) - killed_s for r in range(N)
    )
    restarted_s = time.monotonic()
    rig.start_world()  # a new simulator: the robots start again from the scenario's poses
    wait_for(
        lambda: rig.all_publishing(restarted_s, lambda s: not s.stale),
        30,
        "every agent on the restarted world's poses",
        abort=rig.spawn.died,
    )
    recovery_s = max(
        rig.statuses.first_time(restarted_s, r, lambda s: not s.stale) - restarted_s
        for r in range(N)
    )
    try:
        wait_for(rig.converged, 60, "the swarm converged again", abort=rig.spawn.died)
    except AssertionError as exc:
        raise AssertionError(f"{exc}: {rig.describe()}") from None
    converged_s = time.monotonic() - restarted_s
    print(
        f"\nworld SIGKILL: agents stale after {detection_s * 1000:.0f} ms; restarted world "
        f"-> every agent fresh in {recovery_s * 1000:.0f} ms, converged in "
        f"{converged_s:.1f} s"
    )
    assert all(agent.alive for agent in rig.agents)
    reference = rig.reference_cost()
    assert abs(rig.cost() - reference) <= 0.01 * reference, (rig.cost(), reference)


def test_a_hung_agent_is_dropped_within_the_lease_and_rejoins_after_sigcont(spawned):
    rig = spawned
    t0 = time.monotonic()
    wait_for(
        lambda: "tracker '" in rig.tracker.stderr() + rig.tracker.stdout(),
        STARTUP_S,
        "the tracker",
        abort=rig.spawn.died,
    )
    rig.start_world()
    wait_for(
        lambda: rig.all_publishing(t0, lambda s: len(s.neighbours) == N - 1),
        STARTUP_S,
        "every agent with both neighbours",
        abort=rig.spawn.died,
    )
    hung = rig.agents[2]
    watchers = [r for r, s in rig.statuses.latest().items() if 2 in s.neighbours.tolist()]
    assert watchers, rig.describe()
    os.kill(hung.pid, signal.SIGSTOP)
    stopped_s = time.monotonic()
    try:

        def dropped(s: Status) -> bool:
            return 2 not in s.neighbours.tolist()

        wait_for(
            lambda: all(rig.statuses.first_time(stopped_s, r, dropped) for r in watchers),
            LEASE_S + 5,
            "the others to drop the hung agent",
            abort=rig.spawn.died,
        )
        detection_s = max(
            rig.statuses.first_time(stopped_s, r, dropped) - stopped_s for r in watchers
        )
    finally:
        os.kill(hung.pid, signal.SIGCONT)
    resumed_s = time.monotonic()

    def rejoined(s: Status) -> bool:
        return 2 in s.neighbours.tolist()

    def seen_again() -> float | None:  # (the partition may have changed meanwhile)
        times = [t for r in (0, 1) if (t := rig.statuses.first_time(resumed_s, r, rejoined))]
        return min(times) if times and rig.statuses.since(resumed_s, 2) else None

    wait_for(seen_again, 30, "another agent to see agent 2 again", abort=rig.spawn.died)
    recovery_s = seen_again() - resumed_s
    wait_for(rig.converged, 60, "the swarm converged with three agents", abort=rig.spawn.died)
    print(
        f"\nSIGSTOP agent 2: dropped by the others after {detection_s * 1000:.0f} ms "
        f"(lease {LEASE_S:g} s); after SIGCONT seen again in {recovery_s * 1000:.0f} ms"
    )
    assert detection_s <= LEASE_S + 0.5
    assert all(agent.alive for agent in rig.agents)


def test_router_killed_and_restarted_the_run_reconnects_and_finishes(tmp_path, spawn, swarm):
    endpoint = f"tcp/127.0.0.1:{free_loopback_port()}"

    def start_router():
        router = spawn("deploy.cli", "router", "--listen", endpoint, name="router")
        wait_for(
            lambda: "router listening on" in router.stdout(), 30, "the router", abort=spawn.died
        )
        return router

    router = start_router()
    scenario_file = tmp_path / "router.toml"
    scenario_file.write_text(three_robot_scenario(swarm))
    statuses = Statuses()
    with zenoh.open(make_config("client", connect=[endpoint])) as observer:
        observer.declare_subscriber(status_wildcard(swarm), statuses.on_sample)
        out = tmp_path / "run"
        run = start_run(scenario_file, out, "--connect", endpoint, "--max-time", "120")
        wait_for(lambda: "alive 3/3" in run.output(), STARTUP_S, "three agents alive")
        t0 = time.monotonic()
        wait_for(
            lambda: all(statuses.first_time(t0, r, lambda s: True) for r in range(N)),
            30,
            "status from every agent",
        )
        os.killpg(router.pid, signal.SIGKILL)
        router.wait(10)
        router.stopped_by = "SIGKILL"
        down_s = time.monotonic()
        router = start_router()  # same port
        up_s = time.monotonic()
        wait_for(
            lambda: all(statuses.first_time(up_s, r, lambda s: not s.stale) for r in range(N)),
            60,
            "fresh status from every agent again",
            abort=lambda: None if run.popen.poll() is None else run.output()[-3000:],
        )
        recovery_s = max(
            statuses.first_time(up_s, r, lambda s: not s.stale) - up_s for r in range(N)
        )
        code = run.wait(RUN_TIMEOUT_S)
    print(
        f"\nrouter SIGKILL: down {up_s - down_s:.2f} s; restarted router -> fresh status "
        f"from every agent in {recovery_s * 1000:.0f} ms"
    )
    assert code == 0, run.output()[-4000:]
    assert_no_orphans(out)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["converged"] and summary["recording_complete"], summary
    assert set(summary["exit_codes"].values()) == {0}, summary["exit_codes"]
    recording = read_recording(out / "run.mcap")
    wall_ns = recording.truth.log_ns
    down_ns = time.time_ns() - int((time.monotonic() - down_s) * 1e9)
    assert np.count_nonzero(wall_ns < down_ns) > 10 and np.count_nonzero(wall_ns > down_ns) > 10


HAND_KILLED = (3, 17, 29, 41, 58)


def longest_status_gap_s(mcap) -> float:
    """Longest wall time between two statuses of one survivor, seconds."""
    times: dict[int, list[int]] = {}
    for log_ns, status in read_recording(mcap).statuses:
        if status.robot not in HAND_KILLED:
            times.setdefault(status.robot, []).append(log_ns)
    return max(np.diff(t).max(initial=0) for t in times.values()) * 1e-9


PROGRESS = re.compile(r"t +([0-9.]+) s \| H ([0-9.]+) \| alive 60/60 ")


def test_five_agents_sigkilled_at_once_each_get_a_detection_figure(tmp_path):
    """paper-5.2 (60 robots) for 4 simulated seconds at time scale 0.5, which 60 agents keep
    up with on 2 cores; the kills come once every agent has published its cell."""
    scenario = tmp_path / "hand-kills.toml"
    scenario.write_text(
        scenario_path("paper-5.2")
        .read_text()
        .replace('name = "paper-5.2"', 'name = "hand-kills"')  # 55 agents stop at once, on 2 shared
        + "stop_timeout_s = 20.0\n"
    )  # cores: room before SIGTERM (which would fail the run)
    out = tmp_path / "run"
    started = time.monotonic()
    run = start_run(scenario, out, "--time-scale", "0.5", "--max-time", "4")

    def going() -> bool:  # every agent alive, with a cost term, 1 s into the run
        found = PROGRESS.findall(run.output())
        return bool(found) and float(found[-1][0]) >= 1.0

    wait_for(
        going,
        180,
        "60 agents publishing their cells",
        abort=lambda: None if run.popen.poll() is None else run.output()[-3000:],
    )
    pids = {
        robot: processes_mentioning(str(out / "config" / f"agent-{robot}.json"))
        for robot in HAND_KILLED
    }
    assert all(len(p) == 1 for p in pids.values()), pids
    for (pid,) in pids.values():  # as fast as a shell's kill -9 PID PID ...
        os.kill(pid, signal.SIGKILL)
    code = run.wait(RUN_TIMEOUT_S)
    wall_s = time.monotonic() - started
    output = run.output()
    assert code == 3, output[-4000:]
    assert_no_orphans(out)
    last = output.strip().splitlines()[-1]
    assert (
        "run ended: max_time; 5 agents killed from outside by a signal, not by the "
        "schedule ("
        + ", ".join(f"agent-{r} SIGKILL" for r in HAND_KILLED)
        + "); the survivors went on without them; exit code 3"
        in last
    ), last
    summary = json.loads((out / "summary.json").read_text())
    exits = {e["robot"]: e["detection_s"] for e in summary["events"] if e["action"] == "exit"}
    print(
        f"\nfive agents SIGKILLed at once: detection_s {exits} (lease {LEASE_S:g} s); "
        f"{wall_s:.0f} s wall"
    )
    assert sorted(exits) == sorted(HAND_KILLED), summary["events"]
    assert all(d is not None and 0 < d <= LEASE_S for d in exits.values()), (
        f"{exits}; longest gap between two statuses of a survivor: "
        f"{longest_status_gap_s(out / 'run.mcap'):.2f} s (status period 0.4 s; more: the "
        "agents, at nice 19, did not get the CPU to keep up)"
    )
    assert summary["failed_robots"] == sorted(HAND_KILLED)
    assert {summary["exit_codes"][f"agent-{r}"] for r in HAND_KILLED} == {-9}
    assert summary["recording_complete"]
