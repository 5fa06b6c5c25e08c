"""deploy.graph: one scenario rendered through every renderer, and they agree (no network).

The launcher's argv, the compose file, the ACL's users, the routers' placement and the
process configs all come from the one run graph.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from deploy import compose, security
from deploy.graph import ROLES, agent_name, build, minimal, robot_of
from deploy.launcher import Launcher
from deploy.progress import Progress
from deploy.run_folder import RunFolder
from deploy.scenario import load_scenario
from deploy.topology import chain

ROUTERS = 2
SCENARIOS = ("paper-5.1", "experiment-6.3", "ros2-6.2", "hetero-6")


@pytest.fixture(params=SCENARIOS)
def scenario(request):
    return load_scenario(request.param)


def test_names_of_agents_are_built_in_one_place():
    assert agent_name(7) == "agent-7" and robot_of("agent-7") == 7
    assert robot_of("tracker") is None and robot_of("agent-x") is None


def test_the_launcher_starts_exactly_the_graph_in_its_stages(scenario, tmp_path):
    graph = build(scenario, "probe")
    folder = RunFolder(tmp_path / "run")
    folder.write_configs(scenario, graph)
    launcher = Launcher(
        scenario, graph, folder, ["tcp/127.0.0.1:7447"], Progress(None, False), view_port=8765
    )
    launcher._endpoints = ["tcp/127.0.0.1:7447"]
    for node in graph.nodes:
        spec = launcher.spec(node.name)
        assert spec.argv[1:3] == ("-m", node.module)
        argv = list(spec.argv)
        if node.config is not None:  # the config the launcher points it to is the node's
            path = Path(argv[argv.index(node.args[node.args.index("{config}") - 1]) + 1])
            assert json.loads(path.read_text()) == node.config
        assert argv[argv.index("--swarm") + 1] == "probe"
        assert spec.nice == node.nice and spec.ready is None  # readiness: its token
    written = {p.stem for p in (folder.root / "config").iterdir()}
    assert written == set(graph.configs())
    stages = [[n.name for n in stage] for stage in graph.stages()]
    assert stages[0] == ["recorder"] and stages[-1] == (
        ["tracker"] if scenario.world.external else ["world"]
    )


@pytest.mark.parametrize("routers", [None, ROUTERS])
def test_compose_renders_the_same_nodes_commands_hosts_and_configs(scenario, routers):
    graph = build(scenario, compose.swarm_name(scenario))
    document = compose.compose_document(scenario, routers=routers)
    services = document["services"]
    topology = compose.topology_of(scenario, routers)
    nodes = {node.name: node for node in graph.nodes}
    assert [n for n in services if n in nodes] == list(nodes)  # the same processes, in order
    for name, node in nodes.items():
        command = services[name]["command"]
        assert command[0] == node.command
        expected = node.argv(
            config=f"{compose.MOUNTED_CONFIG_DIR}/{name}.json",
            scenario=f"{compose.MOUNTED_CONFIG_DIR}/{compose.SCENARIO_FILE}",
            results=compose.RESULTS_DIR,
            view_host="0.0.0.0",
            view_port=str(compose.VIEW_PORT),
        )
        assert tuple(command[1 : 1 + len(expected)]) == expected
        host = 0 if topology is None else topology.host(node.robot)
        expected = [compose.NETWORK] if topology is None else [compose.host_network(host)]
        assert services[name]["networks"] == expected
    files = compose.project_files(scenario, "probe", routers=routers)
    configs = {
        Path(path).stem: json.loads(text)
        for path, text in files.items()
        if path.startswith("config/") and path.endswith(".json")
    }
    assert configs == graph.configs()


def test_the_acl_has_one_user_per_node_and_the_launcher(scenario):
    graph = build(scenario, "probe")
    users = graph.users()
    assert list(users) == [*(n.name for n in graph.nodes), security.LAUNCHER]
    acl = security.access_control("probe", users)
    assert {s["id"] for s in acl["subjects"]} == set(users)


def test_the_routers_hold_every_user_on_its_host(tmp_path):
    graph = minimal("probe", 5)
    topology = chain(ROUTERS, 5)
    files = security.generate_routers(
        tmp_path, "probe", graph.users(), topology, graph.hosts(topology.host), tls=False
    )
    placed = {}
    for k, path in enumerate(files.dictionaries):
        for line in path.read_text().splitlines():
            user = line.partition(":")[0]
            if not user.startswith("router-"):
                placed[user] = k
    assert placed == graph.hosts(topology.host)
    assert placed["agent-4"] == topology.host(4) == 1 and placed["world"] == 0


def test_external_robots_have_no_world_and_rmw_zenoh_grants_the_ros2_domain():
    scenario = load_scenario("ros2-6.2")
    assert "world" in build(scenario, "probe")
    face = scenario.ros2.__class__.from_dict({"transport": "rmw_zenoh", "domain_id": 7})
    ros2 = build(dataclasses.replace(scenario, ros2=face), "probe")
    agent = ros2.node("agent-0").grant
    assert "7/**" in agent.publish and "@ros2_lv/7/**" in agent.tokens
    assert "7/**" in ros2.node("tracker").grant.subscribe
    assert "7/**" not in build(scenario, "probe").node("agent-0").grant.publish  # rclpy: DDS


def test_overrides_change_one_node_and_name_what_is_missing():
    scenario = load_scenario("paper-5.1")
    graph = build(scenario, "probe", {"agent-2": {"listen_all_tiles": True}})
    assert graph.node("agent-2").config["listen_all_tiles"] is True
    assert "listen_all_tiles" not in graph.node("agent-1").config
    with pytest.raises(KeyError, match="recorder"):
        build(scenario, "probe", {"recorder": {"x": 1}})


def test_every_role_builds_nodes_of_its_own_role():
    scenario = load_scenario("paper-5.1")
    for role in ROLES:
        nodes = role(scenario, "probe")
        assert len({n.role for n in nodes}) <= 1
