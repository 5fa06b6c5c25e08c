"""The generated compose projects on a real Docker engine (``docker-compose`` 1.29).

Each test generates its scenario's folder with ``anicov compose`` (time scale > 1 only
where the laws run on simulated time and the result does not change) and its fresh
credentials (secured: the router admits only the project's services), brings it up under
a compose project name of its own, and watches the swarm with ``swarm_probe.py`` in a
container on the project's network. Everything (probe, containers, network, results
volume, generated folder) is removed after each test, also when it fails.

- paper-5.1 ends where the centralized descent from the same start ends (cost within
  1 %), every container stops with exit code 0, and ``docker-compose run --rm report``
  leaves the report in the results volume;
- ``docker-compose kill`` of the bottom agent (experiment 6.3): the world halts it, the
  survivors drop it and end within 2 % of the centralized optimum from where they were;
- ``docker network disconnect`` of an agent: its poses go stale (zero command), the world
  halts it and the others treat it as failed; after ``docker network connect`` it rejoins
  and the swarm converges again;
- a rogue container without credentials on the project's network, trying all along to
  publish ``cmd/0``, gets no session: the swarm converges as if it were not there and
  robot 0 stays where its agent put it.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

from anicov.geometry import partition
from anicov.study.simulate import Law, Problem, simulate
from deploy import compose
from deploy.scenario import Scenario, load_scenario
from deploy.waiting import wait_for
from tests.deploy.dockerkit import DOCKER_TEST_TIMEOUT_S, POLL_S, DockerScope, docker

pytestmark = [pytest.mark.docker, pytest.mark.timeout(DOCKER_TEST_TIMEOUT_S)]

PROBE = Path(__file__).with_name("swarm_probe.py")
ROGUE = Path(__file__).with_name("rogue_commander.py")
PROBE_CREDENTIALS = "/run/anicov/probe.json5"
ATTACKS = 3  # refused attempts of the rogue on the converged swarm
COMPOSE_TIMEOUT_S = 180.0
CONVERGE_TIMEOUT_S = 150.0
DETECT_TIMEOUT_S = 30.0
STALE_LOG_TIMEOUT_S = 30.0  # an agent logs its summary (with "stale") every 10 s
CENTRAL_DT_S = 0.02
CENTRAL_TOLERANCE_M = 1e-7


class ComposeProject:
    """One generated compose folder brought up as project ``name``.

    Parameters
    ----------
    scenario : Scenario
        With the time scale the folder was generated for.
    folder : Path
        The generated folder (``compose.yaml`` and ``config/``).
    name : str
        Compose project name, unique to the test.
    image : str
        Image tag passed as ``ANICOV_IMAGE``.
    """

    def __init__(self, scenario: Scenario, folder: Path, name: str, image: str) -> None:
        self.scenario = scenario
        self.folder = folder
        self.name = name
        self.image = image
        self.swarm = compose.swarm_name(scenario)
        self.network = f"{name}_{compose.NETWORK}"
        self.volume = f"{name}_{compose.RESULTS_VOLUME}"

    def __call__(self, *args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
        """``docker-compose -p NAME -f FOLDER/compose.yaml ARGS``."""
        done = subprocess.run(
            [
                "docker-compose",
                "--no-ansi",
                "-p",
                self.name,
                "-f",
                str(self.folder / compose.COMPOSE_FILE),
                *args,
            ],
            capture_output=True,
            text=True,
            timeout=COMPOSE_TIMEOUT_S,
            check=False,
            env={**os.environ, "ANICOV_IMAGE": self.image},
        )
        if check and done.returncode != 0:
            raise AssertionError(
                f"docker-compose {' '.join(args)} exited {done.returncode}\n"
                f"{done.stdout}\n{done.stderr}"
            )
        return done

    def container(self, service: str) -> str:
        """The container of ``service`` (compose 1.29 names it ``NAME_SERVICE_1``)."""
        return f"{self.name}_{service}_1"

    def exit_codes(self) -> dict[str, int]:
        """Exit code of every stopped container of the project, by service."""
        ids = docker("ps", "-aq", "--filter", f"label=com.docker.compose.project={self.name}")
        codes = {}
        for line in docker(
            "inspect",
            "--format",
            '{{index .Config.Labels "com.docker.compose.service"}} '
            "{{.State.Running}} {{.State.ExitCode}}",
            *ids.stdout.split(),
        ).stdout.splitlines():
            service, running, code = line.split()
            if running == "false":
                codes[service] = int(code)
        return codes

    def leftovers(self) -> dict[str, list[str]]:
        """The project's containers, networks and volumes that still exist."""
        label = f"label=com.docker.compose.project={self.name}"
        found = {
            "containers": docker("ps", "-aq", "--filter", label).stdout,
            "networks": docker("network", "ls", "-q", "--filter", label).stdout,
            "volumes": docker("volume", "ls", "-q", "--filter", label).stdout,
        }
        return {kind: out.split() for kind, out in found.items() if out.split()}

    def down(self) -> None:
        """``docker-compose down -v --remove-orphans``; fails if anything is left."""
        self("down", "-v", "--remove-orphans", "--timeout", "10", check=False)
        left = self.leftovers()
        assert not left, f"compose project {self.name} left {left}"


class Probe:
    """``swarm_probe.py`` running in a container on the project's network."""

    def __init__(
        self, scope: DockerScope, project: ComposeProject, endpoint: str = compose.ROUTER_ENDPOINT
    ) -> None:
        # the recorder's credentials: subscribe to everything, publish nothing; and its
        # certificate files, where its config names them (mutual TLS)
        folder = project.folder / compose.SECURITY_DIR
        tls = [
            f"{folder / name}:{compose.CLIENT_CONFIG_DIR}/{name}:ro"
            for name in compose.tls_names("recorder")
        ]
        self.container = scope.start(
            project.image,
            "probe",
            "-c",
            PROBE.read_text(encoding="utf-8"),
            endpoint,
            project.swarm,
            PROBE_CREDENTIALS,
            network=project.network,
            volumes=[f"{folder / 'recorder.json5'}:{PROBE_CREDENTIALS}:ro", *tls],
            entrypoint="python",
        )
        self._scope = scope

    @staticmethod
    def _parse(line: str) -> dict | None:
        if not line.startswith("probe "):
            return None
        state = json.loads(line.removeprefix("probe "))
        for key in ("neighbours", "positions"):
            state[key] = {int(r): v for r, v in state[key].items()}
        return state

    def state(self) -> dict | None:
        """The newest ``probe`` line, parsed (robot keys as ints), or None."""
        return self._parse(
            docker("logs", "--tail", "1", self.container, check=False).stdout.strip()
        )

    def first(self, predicate: Callable[[dict], bool]) -> dict:
        """The earliest ``probe`` line so far for which ``predicate`` holds (fails if none)."""
        for line in docker("logs", self.container, check=False).stdout.splitlines():
            state = self._parse(line.strip())
            if state is not None and predicate(state):
                return state
        pytest.fail("no probe line matches")

    def wait(
        self, what: str, predicate: Callable[[dict], bool], timeout_s: float = CONVERGE_TIMEOUT_S
    ) -> dict:
        """The first state for which ``predicate`` holds, within ``timeout_s``."""

        def holds() -> dict | None:
            state = self.state()
            return state if state is not None and predicate(state) else None

        return wait_for(
            holds, timeout_s, what, interval_s=0.25, details=lambda: f"probe: {self.state()}"
        )

    def converged(self, robots: list[int], timeout_s: float = CONVERGE_TIMEOUT_S) -> dict:
        """Wait until exactly ``robots`` are alive and the swarm is converged."""
        return self.wait(
            f"robots {robots} alive and converged",
            lambda s: s["alive"] == robots and s["converged"],
            timeout_s,
        )


@pytest.fixture
def bring_up(
    anicov_image: str, docker_scope: DockerScope
) -> Iterator[Callable[[str, float], tuple[ComposeProject, Probe]]]:
    """``bring_up(scenario, time_scale)``: generate, ``up -d``, start the probe.

    Teardown (also on failure): the probe (the scope), then ``down -v --remove-orphans``
    and the generated folder.
    """
    projects: list[ComposeProject] = []

    def start(name: str, time_scale: float) -> tuple[ComposeProject, Probe]:
        scenario = compose.with_time_scale(load_scenario(name), time_scale)
        folder = Path(tempfile.mkdtemp(prefix=f"{docker_scope.prefix}-"))
        compose.write(
            compose.project_files(scenario, f"{name} --time-scale {time_scale:g}"), folder
        )
        compose.write_credentials(scenario, folder)
        project = ComposeProject(
            scenario, folder, docker_scope.prefix.replace("-", ""), anicov_image
        )
        projects.append(project)
        project("up", "-d")
        return project, Probe(docker_scope, project)

    yield start
    docker_scope.teardown()  # the probe holds the project's network
    for project in projects:
        try:
            project.down()
        finally:
            shutil.rmtree(project.folder, ignore_errors=True)


def centralized_final_cost(scenario: Scenario, xy_m: np.ndarray, law: Law) -> float:
    """Final ``H`` of the centralized simulation of ``law`` from ``xy_m`` (n, 2)."""
    problem = Problem(scenario.region, scenario.density, sensor=scenario.shared_sensor)
    result = simulate(problem, xy_m, law, CENTRAL_TOLERANCE_M, 100_000)
    assert result.converged
    return result.final_cost


def cost(scenario: Scenario, positions: dict[int, list[float]], robots: list[int]) -> float:
    """Exact ``H`` of ``robots`` at their ``positions`` (metres)."""
    xy_m = np.array([positions[r] for r in robots])
    return partition(scenario.shared_sensor, scenario.region, xy_m, scenario.density).total_cost


def test_paper_5_1_under_compose_reaches_the_centralized_configuration_and_reports(
    bring_up, docker_scope: DockerScope
) -> None:
    project, probe = bring_up("paper-5.1", 4.0)
    scenario = project.scenario
    robots = list(range(scenario.n))
    probe.converged(robots)
    project("stop", "--timeout", "10")
    services = ["router", "recorder", "tracker", "world", *(f"agent-{r}" for r in robots)]
    assert project.exit_codes() == dict.fromkeys(services, 0)

    report = project("run", "--rm", compose.REPORT_PROFILE)
    assert report.returncode == 0, report.stderr
    listing = docker_scope.run(
        project.image,
        "ls",
        "-c",
        "ls -l /results; cat /results/summary.json",
        volumes=[f"{project.volume}:/results:ro"],
        entrypoint="sh",
    )
    assert listing.returncode == 0, listing.stderr
    for name in ("run.mcap", "trajectories.png", "cost.png", "min_distance.png"):
        assert name in listing.stdout, listing.stdout
    summary = json.loads(listing.stdout[listing.stdout.index("{") :])
    assert summary["converged"] and summary["recording_complete"], summary
    assert summary["failed_robots"] == [], summary
    # the continuous descent of eq. 20 (Euler, k dt = 0.02) from the scenario's start
    reference = centralized_final_cost(
        scenario, scenario.robots.xy_m, Law("euler", scenario.agent.gain_1_s, CENTRAL_DT_S)
    )
    assert abs(summary["final_cost"] - reference) <= 0.01 * reference, (summary, reference)


def test_compose_kill_of_one_agent_the_survivors_redeploy(bring_up) -> None:
    project, probe = bring_up("experiment-6.3", 2.0)
    scenario = project.scenario
    state = probe.converged([0, 1, 2])
    dead = min(state["alive"], key=lambda r: state["positions"][r][1])  # the bottom robot
    survivors = [r for r in state["alive"] if r != dead]
    project("kill", f"agent-{dead}")
    at_kill = probe.state()["positions"]
    final = probe.wait(
        f"robot {dead} dropped by the survivors {survivors}, halted, and them converged",
        lambda s: (
            s["alive"] == survivors
            and s["converged"]
            and dead in s["halted"]
            and not any(dead in s["neighbours"].get(r, [dead]) for r in survivors)
        ),
    )
    reference = centralized_final_cost(
        scenario, np.array([at_kill[r] for r in survivors]), Law("lloyd")
    )
    reached = cost(scenario, final["positions"], survivors)
    assert abs(reached - reference) <= 0.02 * reference, (reached, reference)
    assert project.exit_codes() == {f"agent-{dead}": 137}  # SIGKILL; the others still run


def test_network_partition_of_one_agent_and_its_return(bring_up, docker_scope: DockerScope) -> None:
    project, probe = bring_up("experiment-6.2", 2.0)
    scenario = project.scenario
    everyone = [0, 1, 2]
    probe.converged(everyone)
    cut, others = 1, [0, 2]
    agent = project.container(f"agent-{cut}")
    logged = len(docker_scope.logs(agent))
    docker("network", "disconnect", project.network, agent)
    # the world halts its body (no command within command_timeout_s); the others lose its
    # liveliness token once its Zenoh lease expires and partition Q without it
    probe.wait(
        f"robot {cut} halted by the world and dropped by {others}",
        lambda s: (
            s["alive"] == others
            and cut in s["halted"]
            and not any(cut in s["neighbours"].get(r, [cut]) for r in others)
        ),
        DETECT_TIMEOUT_S,
    )
    # cut off, its own pose goes stale, so it commands zero (its periodic log says so)
    wait_for(
        lambda: "stale True" in docker_scope.logs(agent)[logged:],
        STALE_LOG_TIMEOUT_S,
        f"agent {cut} logging that its pose is stale",
        interval_s=POLL_S,
        details=lambda: docker_scope.logs(agent)[logged:],
    )
    probe.converged(others)
    docker("network", "connect", project.network, agent)
    rejoined = probe.wait(
        f"robot {cut} back and commanding",
        lambda s: s["alive"] == everyone and cut not in s["halted"],
    )
    final = probe.converged(everyone)
    assert all(final["neighbours"].get(r) for r in everyone), final
    reference = centralized_final_cost(
        scenario, np.array([rejoined["positions"][r] for r in everyone]), Law("lloyd")
    )
    reached = cost(scenario, final["positions"], everyone)
    assert abs(reached - reference) <= 0.02 * reference, (reached, reference)


def test_a_rogue_without_credentials_cannot_steer_a_robot_while_the_swarm_converges(
    bring_up, docker_scope: DockerScope
) -> None:
    project, probe = bring_up("paper-5.1", 4.0)
    scenario = project.scenario
    robots = list(range(scenario.n))
    rogue = docker_scope.start(
        project.image,
        "rogue",
        "-c",
        ROGUE.read_text(encoding="utf-8"),
        compose.ROUTER_ENDPOINT,
        project.swarm,
        scenario.agent.law,
        network=project.network,
        entrypoint="python",
    )
    docker_scope.wait_log(rogue, r"rogue refused", DETECT_TIMEOUT_S)
    converged = probe.converged(robots)
    # the rogue keeps trying on the converged swarm: wait for more of its attempts
    tried = docker_scope.logs(rogue).count("rogue refused")
    wait_for(
        lambda: docker_scope.logs(rogue).count("rogue refused") >= tried + ATTACKS,
        DETECT_TIMEOUT_S,
        f"{ATTACKS} more refused rogue attempts after convergence",
        interval_s=POLL_S,
        details=lambda: docker_scope.logs(rogue),
    )
    after = probe.wait("a state after the attack", lambda s: s["converged"], DETECT_TIMEOUT_S)
    log = docker_scope.logs(rogue)
    assert "rogue published" not in log, log
    assert log.count("rogue refused") >= 2, log
    assert after["alive"] == robots and 0 not in after["halted"], after
    # 1 m/s for 50 x 20 ms would move robot 0 by a metre; it stays put
    moved = math.dist(converged["positions"][0], after["positions"][0])
    assert moved < 0.02, (converged["positions"][0], after["positions"][0])
