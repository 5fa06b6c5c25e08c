"""The run graph: the one place that knows which processes a run has (``Scenario -> RunGraph``).

A scenario becomes a :class:`RunGraph`: a list of :class:`Node`, one per process, each with
its role, how to start it (``python -m MODULE`` or ``anicov COMMAND`` and its arguments),
its config, its access-control grant, its robot (agents), its start stage, and whether
the run needs it (essential), restarts it (respawn) or may leave it out (optional). Every
view of a run is rendered from it:

- the launcher's argv and start order (:meth:`deploy.launcher.Launcher.spec`,
  :meth:`~deploy.launcher.Launcher.start_all`);
- the compose file (:func:`deploy.compose.compose_document`);
- the ACL (:meth:`RunGraph.users` into :func:`deploy.security.generate`);
- the routers' topology (which node sits on which host: :meth:`RunGraph.hosts`);
- the process configs (:meth:`RunGraph.configs`, written by the run folder and compose).

A role is one builder in :data:`ROLES`: a function of the scenario and the swarm giving
its nodes. Arguments may hold the placeholders ``{config}`` (the node's config file),
``{scenario}`` (the scenario file), ``{results}`` (the folder of ``run.mcap``),
``{view_host}`` and ``{view_port}``, which each renderer fills with its own paths.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any

from deploy import process_configs, security
from deploy.scenario import Scenario, parse_scenario

AGENT_PREFIX = "agent-"
VIEW_NICE = 19
"""The live view is an observer: the lowest CPU priority, so it never slows the swarm."""


def agent_name(robot: int) -> str:
    """Process, service, user, log and config name of agent ``robot``: ``agent-<robot>``."""
    return f"{AGENT_PREFIX}{robot}"


def robot_of(name: str) -> int | None:
    """The robot of agent process ``name`` (``agent-3`` -> 3), None for any other name."""
    rest = name.removeprefix(AGENT_PREFIX)
    return int(rest) if name.startswith(AGENT_PREFIX) and rest.isdigit() else None


@dataclass(frozen=True)
class Node:
    """One process of a run.

    Attributes
    ----------
    name : str
        Unique in the run: its process, service, user, log and config name.
    role : str
        ``"recorder"``, ``"view"``, ``"agent"``, ``"tracker"``, ``"world"``...
    module : str
        ``python -m MODULE`` starts it (the launcher).
    command : str
        ``anicov COMMAND`` starts it (the compose image's entry point).
    args : tuple of str
        Its arguments before the Zenoh flags, with the module docstring's placeholders.
    config : dict or None
        Its JSON config (``{config}``), None if it takes none.
    grant : security.Grant
        What it may do on the network (a secured run).
    stage : int
        Start order: every node of a stage is started, and waited for, before the next.
    robot : int or None
        The robot of an agent.
    ready : bool
        It declares ``anicov/<swarm>/ready/<name>`` once ready (:func:`anicov.wire.ready_key`),
        and the launcher waits for that token (otherwise on what the role publishes: the
        agents' ``alive`` tokens, the world's first status and frames).
    essential : bool
        The run stops if it exits by itself (and is not respawned).
    respawn : bool
        Restarted if it exits by itself (at most :data:`deploy.launcher.MAX_RESPAWNS`).
    optional : bool
        Started only when asked (the live view: ``--view``, a compose profile).
    nice : int
        How much lower its CPU priority is (Linux nice).
    """

    name: str
    role: str
    module: str
    command: str
    args: tuple[str, ...]
    config: dict | None
    grant: security.Grant
    stage: int
    robot: int | None = None
    ready: bool = False
    essential: bool = False
    respawn: bool = False
    optional: bool = False
    nice: int = 0

    def argv(self, **paths: str) -> tuple[str, ...]:
        """:attr:`args` with the placeholders filled from ``paths``."""
        return tuple(arg.format(**paths) for arg in self.args)


@dataclass(frozen=True)
class RunGraph:
    """The processes of one run (module docstring), in start order.

    Attributes
    ----------
    swarm : str
    nodes : tuple of Node
    """

    swarm: str
    nodes: tuple[Node, ...]

    def __post_init__(self) -> None:
        names = [node.name for node in self.nodes]
        if len(set(names)) != len(names):
            raise ValueError(f"nodes: expected unique names, got {names}")

    def node(self, name: str) -> Node:
        """The node called ``name`` (KeyError if the run has none)."""
        for node in self.nodes:
            if node.name == name:
                return node
        raise KeyError(name)

    def __contains__(self, name: str) -> bool:
        return any(node.name == name for node in self.nodes)

    def role(self, role: str) -> list[Node]:
        """The nodes of ``role``, in order."""
        return [node for node in self.nodes if node.role == role]

    def stages(self, optional: bool = True) -> Iterator[list[Node]]:
        """The nodes stage by stage, in start order (without the optional ones if asked)."""
        for stage in sorted({node.stage for node in self.nodes}):
            nodes = [n for n in self.nodes if n.stage == stage and (optional or not n.optional)]
            if nodes:
                yield nodes

    def configs(self) -> dict[str, dict]:
        """Every node's config, by node name."""
        return {node.name: node.config for node in self.nodes if node.config is not None}

    def users(self) -> dict[str, security.Grant]:
        """Every network user of the run and its grant: the nodes and the launcher."""
        return {
            **{node.name: node.grant for node in self.nodes},
            security.LAUNCHER: security.launcher_grant(self.swarm),
        }

    def hosts(self, host_of_robot: Callable[[int], int]) -> dict[str, int]:
        """The host of every user: an agent's is its robot's, everyone else's host 0."""
        hosts = {name: 0 for name in self.users()}
        for node in self.nodes:
            if node.robot is not None:
                hosts[node.name] = host_of_robot(node.robot)
        return hosts


def _recorder(scenario: Scenario, swarm: str) -> list[Node]:
    return [
        Node(
            "recorder",
            "recorder",
            "deploy.recorder",
            "recorder",
            ("--out", "{results}/run.mcap", "--scenario", "{scenario}"),
            None,
            security.observer_grant(swarm, "recorder"),
            stage=0,
            ready=True,
            essential=True,
        )
    ]


def _view(scenario: Scenario, swarm: str) -> list[Node]:
    return [
        Node(
            "view",
            "view",
            "viewer",
            "view",
            (
                "--view-config",
                "{config}",
                "--host",
                "{view_host}",
                "--port",
                "{view_port}",
                "--join-timeout",
                "0",
            ),
            process_configs.view_config(scenario),
            security.observer_grant(swarm, "view"),
            stage=1,  # joins before the agents, so it sees the run from its start
            ready=True,
            optional=True,
            nice=VIEW_NICE,
        )
    ]


def _agents(scenario: Scenario, swarm: str) -> list[Node]:
    return [
        Node(
            agent_name(robot),
            "agent",
            "agents",
            "agent",
            ("--id", str(robot), "--agent-config", "{config}"),
            process_configs.agent_config(scenario, robot, swarm),
            security.agent_grant(
                swarm, robot, ros2=_ros2_keys(scenario, "agent"), density=scenario.density_moves
            ),
            stage=2,
            robot=robot,
            respawn=scenario.agent.respawn,
            nice=scenario.run.agent_nice,
        )
        for robot in range(scenario.n)
    ]


def _tracker(scenario: Scenario, swarm: str) -> list[Node]:
    return [
        Node(
            "tracker",
            "tracker",
            "tracker",
            "tracker",
            ("--tracker-config", "{config}"),
            process_configs.tracker_config(scenario),
            security.tracker_grant(swarm, ros2=_ros2_keys(scenario, "tracker")),
            stage=3,
            ready=True,
            essential=True,
            respawn=scenario.camera.respawn,
        )
    ]


def _world(scenario: Scenario, swarm: str) -> list[Node]:
    if scenario.world.external:  # the robots are outside: no simulator
        return []
    return [
        Node(
            "world",
            "world",
            "sim_world",
            "world",
            ("--world-config", "{config}"),
            process_configs.world_config(scenario),
            security.world_grant(swarm, ros2=_ros2_keys(scenario, "world")),
            stage=4,  # last: simulated time 0 is when everyone listens (the start gate)
            essential=True,
        )
    ]


def _density(scenario: Scenario, swarm: str) -> list[Node]:
    if not scenario.density_moves:  # a static density is every agent's own config
        return []
    return [
        Node(
            "density",
            "density",
            "density",
            "density",
            ("--density-config", "{config}"),
            process_configs.density_config(scenario),
            security.density_grant(swarm),
            stage=3,  # before the world: it is clocked by the world's truth from t = 0
            ready=True,
            respawn=scenario.density_process.respawn,
        )
    ]


def _ros2_keys(scenario: Scenario, role: str) -> security.Ros2Keys | None:
    """The rmw_zenoh keys of ``role`` when it speaks ROS 2 over the swarm's Zenoh."""
    face = scenario.ros2
    speaks = {
        "agent": scenario.agent.actuator == "ros2",
        "tracker": scenario.camera.source == "ros2",
        "world": scenario.world.interface == "ros2",
    }[role]
    if face is None or not speaks or face.transport != "rmw_zenoh":
        return None
    return security.Ros2Keys(face.domain_id)


ROLES: tuple[Callable[[Scenario, str], list[Node]], ...] = (
    _recorder,
    _view,
    _agents,
    _tracker,
    _density,
    _world,
)
"""Every role's builder, in start order: a new role is one entry here."""


def build(
    scenario: Scenario, swarm: str, overrides: Mapping[str, Mapping[str, Any]] | None = None
) -> RunGraph:
    """The run graph of ``scenario`` on swarm ``swarm``.

    ``overrides``: node name -> config fields to set on top of the scenario's (a
    benchmark's what-if, e.g. ``{"agent-3": {"listen_all_tiles": True}}``).
    """
    nodes = [node for role in ROLES for node in role(scenario, swarm)]
    for name, fields in (overrides or {}).items():
        index = next((i for i, n in enumerate(nodes) if n.name == name), None)
        if index is None or nodes[index].config is None:
            raise KeyError(f"overrides: no node {name!r} with a config")
        nodes[index] = dataclasses.replace(nodes[index], config={**nodes[index].config, **fields})
    return RunGraph(swarm, tuple(nodes))


def minimal(swarm: str, n: int) -> RunGraph:
    """The run graph of ``n`` single-integrator robots in a 4 x 3 m box, ids ``0 .. n-1``.

    For the tools that need a run's users and grants without a scenario of their own
    (security tests and benchmarks): exactly what ``anicov run`` would make of it.
    """
    poses = [[0.2 + 3.6 * (i + 0.5) / n, 1.5] for i in range(n)]
    text = (
        "region = [[0.0, 0.0], [4.0, 0.0], [4.0, 3.0], [0.0, 3.0]]\n"
        "sensor = { a = 2.0, b = 1.0 }\n"
        f"[robots]\nposes = {poses}\n[agent]\ngain_1_s = 1.0\n"
    )
    return build(parse_scenario(text), swarm)
