"""The swarm on three routers under docker-compose (``anicov compose --routers 3``).

One router per simulated host, each host a Docker network of its own (``host-0`` ..
``host-2``), the routers linked over a shared ``backbone`` network, every client on its
own host's network only; secured as every compose project (router links authenticate
too: docs/routers.md). paper-5.1 puts agents 0 and 1, the world, the tracker and the
recorder on host 0, agent 2 on host 1 and agent 3 on host 2.

- The swarm converges within 1 % of the centralized descent from the same start. The
  routers' access-control trace (``ANICOV_ROUTER_LOG``, :mod:`deploy.traffic`) counts
  the messages on each link: what the clients published is what the recorder
  recorded, kind by kind (less what was sent before it had subscribed); a link carries
  only what a subscriber beyond it declared: the pose frames out to the agents' hosts,
  their robot's commands and statuses back to the world and the recorder on host 0,
  nothing between hosts 1 and 2; the truth never leaves host 0.
- ``docker kill`` of router-2's container (what ``docker-compose kill router-2`` does,
  without its seconds of start-up, so the timing is the network's): the world halts
  robot 3 (no command reaches it), the other robots drop it within the lease and
  re-deploy; ``docker start`` of it: robot 3 rejoins and the swarm converges again,
  within 2 % of the centralized optimum from where the robots were at the rejoin. The
  probe's timestamped lines give how long each step took.
"""

from __future__ import annotations

import json
import shutil
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

from anicov.study.simulate import Law
from deploy import compose, traffic
from deploy.scenario import load_scenario
from deploy.topology import router_name
from tests.deploy.dockerkit import DOCKER_TEST_TIMEOUT_S, DockerScope, docker
from tests.deploy.test_compose import (
    ComposeProject,
    Probe,
    centralized_final_cost,
    cost,
)

pytestmark = [pytest.mark.docker, pytest.mark.timeout(DOCKER_TEST_TIMEOUT_S)]

ROUTERS = 3
TIME_SCALE = 2.0
KILLED = 2  # router-2: host 2, robot 3
DETECT_TIMEOUT_S = 30.0
LEASE_S = 2.0  # anicov's Zenoh lease (docs/wire.md)
PROBE_SLACK_S = 1.0  # probe lines every 0.25 s, the agents' next status
ROUTER_LOG_ENV = "ANICOV_ROUTER_LOG"


class MultiRouterProject(ComposeProject):
    """A compose project on several routers: the probe joins host 0."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.network = f"{self.name}_{compose.host_network(0)}"

    def router_logs(self) -> dict[int, str]:
        """Each router's output so far (Zenoh's log is its stderr)."""
        return {k: DockerScope.logs(self.container(router_name(k))) for k in range(ROUTERS)}

    def zids(self) -> list[str]:
        """Each router's Zenoh id, from its generated config."""
        folder = self.folder / compose.SECURITY_DIR
        return [
            json.loads((folder / f"{router_name(k)}.json5").read_text())["id"]
            for k in range(ROUTERS)
        ]


@pytest.fixture
def bring_up(
    anicov_image: str, docker_scope: DockerScope, monkeypatch: pytest.MonkeyPatch
) -> Iterator[Callable[..., tuple[MultiRouterProject, Probe]]]:
    """``bring_up(trace=False)``: generate paper-5.1 on three routers, ``up -d``, probe.

    With ``trace`` the routers log every message their access control passes.
    """
    projects: list[MultiRouterProject] = []

    def start(trace: bool = False) -> tuple[MultiRouterProject, Probe]:
        if trace:
            monkeypatch.setenv(ROUTER_LOG_ENV, traffic.TRACE_ENV["RUST_LOG"])
        scenario = compose.with_time_scale(load_scenario("paper-5.1"), TIME_SCALE)
        folder = Path(tempfile.mkdtemp(prefix=f"{docker_scope.prefix}-"))
        compose.write(
            compose.project_files(
                scenario,
                f"paper-5.1 --time-scale {TIME_SCALE:g} --routers {ROUTERS}",
                routers=ROUTERS,
            ),
            folder,
        )
        compose.write_credentials(scenario, folder, ROUTERS)
        project = MultiRouterProject(
            scenario, folder, docker_scope.prefix.replace("-", ""), anicov_image
        )
        projects.append(project)
        project("up", "-d")
        return project, Probe(docker_scope, project, f"tls/{router_name(0)}:7447")

    yield start
    docker_scope.teardown()  # the probe holds host 0's network
    for project in projects:
        try:
            project.down()
        finally:
            shutil.rmtree(project.folder, ignore_errors=True)


def networks_of(container: str) -> set[str]:
    """The networks a container is attached to."""
    out = docker("inspect", "--format", "{{json .NetworkSettings.Networks}}", container).stdout
    return set(json.loads(out))


def test_three_hosts_converge_and_a_router_link_carries_only_what_is_subscribed(
    bring_up, docker_scope: DockerScope
) -> None:
    project, probe = bring_up(trace=True)
    scenario = project.scenario
    robots = list(range(scenario.n))
    for k in range(ROUTERS):
        assert networks_of(project.container(router_name(k))) == {
            f"{project.name}_{compose.host_network(k)}",
            f"{project.name}_{compose.BACKBONE}",
        }
    for robot, host in enumerate((0, 0, 1, 2)):
        assert networks_of(project.container(f"agent-{robot}")) == {
            f"{project.name}_{compose.host_network(host)}"
        }

    probe.converged(robots)
    project("stop", "--timeout", "10")
    services = [
        *map(router_name, range(ROUTERS)),
        "recorder",
        "tracker",
        "world",
        *(f"agent-{r}" for r in robots),
    ]
    assert project.exit_codes() == dict.fromkeys(services, 0)

    report = project("run", "--rm", compose.REPORT_PROFILE)
    assert report.returncode == 0, report.stderr
    listing = docker_scope.run(
        project.image,
        "cat",
        "-c",
        "cat /results/summary.json",
        volumes=[f"{project.volume}:/results:ro"],
        entrypoint="sh",
    )
    summary = json.loads(listing.stdout)
    assert summary["recording_complete"] and summary["failed_robots"] == [], summary
    reference = centralized_final_cost(
        scenario, scenario.robots.xy_m, Law("euler", scenario.agent.gain_1_s, 0.02)
    )
    assert abs(summary["final_cost"] - reference) <= 0.01 * reference, (summary, reference)

    counted = traffic.traffic(project.router_logs(), project.zids(), project.swarm)
    print(f"\n{counted.table()}")
    published = counted.total_published
    for kind, count in summary["messages"].items():
        if kind != "liveliness":  # the recorder got each once (but for those sent before
            # compose had it subscribed: compose does not wait for it, anicov run does)
            assert 0 <= published[kind] - count <= max(3, 0.02 * count), (kind, counted.table())
    links = {link for link, kinds in counted.links.items() if kinds}
    assert links == {(0, 1), (1, 0), (0, 2), (2, 0)}, counted.table()  # none between 1 and 2
    for host in (1, 2):
        out, back = counted.links[(0, host)], counted.links[(host, 0)]
        assert set(out) == {"poses"}, counted.table()
        assert out["poses"] == pytest.approx(published["poses"], rel=0.05)  # one pose tile
        assert set(back) == {"cmd", "status"}, counted.table()
        assert back == counted.published[host], counted.table()  # its agent's, all of them
    assert published["truth"] > 0 and "truth" not in counted.total_crossing  # stays on host 0
    assert sum(counted.total_crossing.values()) < sum(published.values())


def test_a_killed_router_cuts_off_its_robot_and_the_restarted_one_brings_it_back(bring_up) -> None:
    project, probe = bring_up()
    scenario = project.scenario
    everyone = list(range(scenario.n))
    probe.converged(everyone)
    cut_off = [r for r in everyone if r * ROUTERS // scenario.n == KILLED]
    survivors = [r for r in everyone if r not in cut_off]
    assert cut_off == [3]
    container = project.container(router_name(KILLED))
    killed_at = time.time()
    docker("kill", container)  # SIGKILL, without docker-compose's seconds of start-up
    # no command reaches robot 3 (the world halts it) and its token is gone for the others
    dropped = probe.wait(
        f"robot 3 halted by the world and dropped by {survivors}",
        lambda s: (
            s["alive"] == survivors
            and 3 in s["halted"]
            and not any(3 in s["neighbours"].get(r, [3]) for r in survivors)
        ),
        DETECT_TIMEOUT_S,
    )
    first = probe.first(
        lambda s: (
            s["t_s"] > killed_at
            and s["alive"] == survivors
            and not any(3 in s["neighbours"].get(r, [3]) for r in survivors)
        )
    )
    halted_at = probe.first(lambda s: s["t_s"] > killed_at and 3 in s["halted"])["t_s"]
    print(
        f"\nrouter-{KILLED} killed: robot 3 gone and dropped by every survivor after "
        f"{first['t_s'] - killed_at:.2f} s, halted by the world after "
        f"{halted_at - killed_at:.2f} s (probe lines every 0.25 s)"
    )
    assert first["t_s"] - killed_at < LEASE_S + PROBE_SLACK_S
    halted = probe.converged(survivors)
    assert halted["positions"][3] == dropped["positions"][3]  # it stands where it was halted
    assert project.exit_codes() == {router_name(KILLED): 137}  # SIGKILL; the agent still runs

    started_at = time.time()
    docker("start", container)
    rejoined = probe.wait(
        "robot 3 back and commanding", lambda s: s["alive"] == everyone and 3 not in s["halted"]
    )
    back = probe.first(lambda s: s["t_s"] > started_at and s["alive"] == everyone)
    print(f"router-{KILLED} started again: robot 3 back after {back['t_s'] - started_at:.2f} s")
    final = probe.converged(everyone)
    assert all(final["neighbours"].get(r) for r in everyone), final
    reference = centralized_final_cost(
        scenario, np.array([rejoined["positions"][r] for r in everyone]), Law("lloyd")
    )
    reached = cost(scenario, final["positions"], everyone)
    assert abs(reached - reference) <= 0.02 * reference, (reached, reference)
