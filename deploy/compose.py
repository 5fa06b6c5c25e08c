"""``anicov compose SCENARIO --out DIR``: a scenario as a docker-compose project.

Writes ``DIR/compose.yaml`` and the files it mounts read-only into every container as
``/config``: ``config/scenario.toml`` (the recorder attaches it to the recording) and
one JSON config per process, made by :mod:`deploy.process_configs` exactly as
``anicov run`` makes them, so the compose files cannot drift from the scenario (the
committed folders under ``deploy/compose/`` are checked against this generator).

Services, all from one image (``${ANICOV_IMAGE:-anicov:latest}``) and all with
``init: true`` (Docker's tini as PID 1 forwards SIGTERM, so ``docker-compose down`` is
a clean stop and every process exits 0), and every networked one with
``net.ipv4.tcp_retries2`` set just past the Zenoh lease (:data:`SYSCTLS`):

- ``router``: ``anicov router --listen tls/0.0.0.0:7447 --config /security/router.json5``;
  every other process is a client of ``tls/router:7447`` (multicast scouting is off in
  every anicov process; ``tcp/`` when ``--insecure`` or ``[security] tls = false``);
- ``recorder``: every message into ``/results/run.mcap`` on the named volume
  ``results``, closed cleanly on SIGTERM;
- ``agent-0`` ... ``agent-{n-1}``: one service per robot, so a robot id is a service
  name (``docker-compose kill agent-2`` fails robot 2);
- ``tracker`` and ``world``;
- ``report`` (profile ``report``, no network): ``anicov report /results``, run after
  the swarm is stopped with ``docker-compose run --rm report``;
- ``view`` (profile ``view``): the live view, ``anicov view``, a read-only client serving
  Foxglove's WebSocket on port 8765, published on the host's loopback only
  (``127.0.0.1:8765``): ``docker-compose --profile view up -d``.

``depends_on`` chains the start order of ``anicov run`` (router, recorder, agents,
tracker, world), and compose stops in the reverse order: the world first, so the
recording ends with every robot still in the swarm, and the recorder last but one.

Several routers (``--routers K``, :mod:`deploy.topology`, docs/routers.md): one router
per simulated host, ``router-0`` .. ``router-{K-1}``, each on its own network ``host-<k>``
and on the shared network ``backbone``, over which router ``k`` dials every router before
it (a mesh). The world, the tracker, the recorder and the view are on ``host-0``, the
agents split evenly (agent ``i`` of ``n`` on ``host-<i*K//n>``); every client sits on its
host's network only and connects to ``tls/router-<k>:7447``. Each router gets its own
credentials (``security/router-<k>.json5``, ``users-<k>.txt``, mounted at the same
``/security/`` paths), and its Zenoh log level from ``ANICOV_ROUTER_LOG`` (as
``RUST_LOG``; default ``error``), which :mod:`deploy.traffic` uses to count the messages
on each link.

Secured by default (``--insecure`` opts out): the router requires a user and password
and applies the access control of :mod:`deploy.security`, and every link is ``tls/`` with
mutual TLS (unless the scenario says ``[security] tls = false``): the run CA, and a
certificate and key per process, the router's naming its service (``router``,
``router-<k>``). The credentials are never part of the generated (committed) files:
:func:`write_credentials` makes fresh ones in ``DIR/security/`` each time ``anicov
compose`` runs (the folder's ``.gitignore`` keeps them out of git). The router mounts
``router.json5`` and ``users.txt`` (and ``ca.pem``, its own ``.pem`` and ``.key``)
read-only in ``/security/``; every other service (but ``report``, which only reads the
volume) mounts only its own ``<user>.json5`` (and ``ca.pem``, ``<user>.pem``,
``<user>.key``), read-only, in ``/run/anicov/`` and gets ``/run/anicov/<user>.json5`` as
``--config``. The files stay 0600 in a 0700 folder and, when ``anicov compose`` runs as
root, are owned by the containers' uid 10001 (:data:`CONTAINER_UID`); otherwise it says
how to hand them over (docs/compose.md, *Secured by default*).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from pathlib import Path

from anicov.fields import PROSE as check
from anicov.fields import InputError
from anicov.wire.keys import validate_swarm
from anicov.wire.session import TCP_RETRIES2
from deploy import security
from deploy.graph import build
from deploy.scenario import Scenario, load_scenario
from deploy.topology import Topology, mesh, router_name

COMPOSE_FILE = "compose.yaml"
CONFIG_DIR = "config"
SCENARIO_FILE = "scenario.toml"
IMAGE = "${ANICOV_IMAGE:-anicov:latest}"
ROUTER_PORT = 7447
ROUTER = "router"
"""The router's service name with one router (the name its certificate carries)."""
ROUTER_ENDPOINT = f"tls/{ROUTER}:{ROUTER_PORT}"
"""Where a secured project's clients find the router (``tcp/`` when insecure)."""
NETWORK = "swarm"
RESULTS_VOLUME = "results"
RESULTS_DIR = "/results"
MOUNTED_CONFIG_DIR = "/config"
REPORT_PROFILE = "report"
#: Kernel settings of every networked service's own network namespace: a TCP connection to
#: a peer that is gone fails just past the Zenoh lease instead of after 15 minutes, so a
#: cut-off agent's link closes and its router drops its liveliness token
#: (:func:`anicov.wire.session.tcp_retries_beyond`).
SYSCTLS = {"net.ipv4.tcp_retries2": str(TCP_RETRIES2)}
VIEW_PROFILE = "view"
VIEW_PORT = 8765
VIEW_PUBLISHED = f"127.0.0.1:{VIEW_PORT}:{VIEW_PORT}"
"""The view's port on the host: loopback only (it shows the whole swarm to whoever
connects; publish it wider, e.g. ``8765:8765``, only on a trusted network)."""
SECURITY_DIR = "security"
ROUTER_SECURITY_DIR = "/security"
CLIENT_CONFIG_DIR = "/run/anicov"
CONTAINER_UID = 10001
GITIGNORE = ".gitignore"
SHIPPED = ("paper-5.1", "experiment-6.2", "experiment-6.3")
"""Scenarios whose folders are committed as ``deploy/compose/<name>/`` (regenerate with
``anicov compose NAME --out deploy/compose/NAME``)."""
SHIPPED_ROUTERS = {"multi-router": ("paper-5.1", 3)}
"""Committed folders on several routers: folder -> (scenario, routers) (regenerate with
``anicov compose paper-5.1 --routers 3 --out deploy/compose/multi-router``)."""
BACKBONE = "backbone"
ROUTER_LOG = "${ANICOV_ROUTER_LOG:-error}"
"""The routers' ``RUST_LOG`` with several routers: ``ANICOV_ROUTER_LOG`` from the
environment of ``docker-compose``, e.g. :data:`deploy.traffic.TRACE_ENV`'s filter."""


def host_network(router: int) -> str:
    """The network of host ``router`` (its router and its clients): ``host-<k>``."""
    return f"host-{router}"


def swarm_name(scenario: Scenario) -> str:
    """The swarm of the compose run: the scenario's ``swarm``, else its name.

    Raises
    ------
    InputError
        If the name is not a valid swarm name (set ``swarm`` in the scenario).
    """
    swarm = scenario.swarm or scenario.name
    try:
        return validate_swarm(swarm)
    except ValueError as exc:
        raise InputError(f"{exc}; set 'swarm' in the scenario") from None


def _mounted(names: list[str], directory: str) -> list[str]:
    """Read-only mounts of ``security/<name>`` as ``<directory>/<name>``."""
    return [f"./{SECURITY_DIR}/{name}:{directory}/{name}:ro" for name in names]


def tls_names(name: str) -> list[str]:
    """The TLS files a process mounts: the CA certificate, its own certificate and key."""
    return [security.CA_FILE, security.certificate_file(name), security.key_file(name)]


def _service(
    command: list[str],
    depends_on: list[str],
    user: str | None,
    *mounts: str,
    networks: tuple[str, ...] = (NETWORK,),
    tls: bool = False,
) -> dict:
    """A client service, running ``command`` in the image.

    With ``user``, its own credentials (and with ``tls`` its certificate files) mounted
    and given as --config.
    """
    if user is not None:
        client = f"{CLIENT_CONFIG_DIR}/{user}.json5"
        command = [*command, "--config", client]
        mounts = (
            *_mounted([f"{user}.json5", *(tls_names(user) if tls else [])], CLIENT_CONFIG_DIR),
            *mounts,
        )
    return {
        "image": IMAGE,
        "init": True,
        "command": command,
        "volumes": [f"./{CONFIG_DIR}:{MOUNTED_CONFIG_DIR}:ro", *mounts],
        "networks": list(networks),
        "sysctls": dict(SYSCTLS),
        **({"depends_on": depends_on} if depends_on else {}),
    }


def _router_service(
    secure: bool,
    config: str,
    dictionary: str,
    *,
    connect: list[str] = (),
    networks: tuple[str, ...] = (NETWORK,),
    depends_on: list[str] = (),
    environment: dict | None = None,
    tls: str | None = None,
) -> dict:
    """A router service listening on :data:`ROUTER_PORT`, dialling ``connect``.

    Secured, it mounts ``security/<config>`` and ``security/<dictionary>`` at the paths of
    :data:`ROUTER_SECURITY_DIR` that its config names, and with ``tls`` (its certificate's
    name) the CA certificate, its certificate and key, on ``tls/``.
    """
    scheme = "tls" if tls else "tcp"
    command = ["router", "--listen", f"{scheme}/0.0.0.0:{ROUTER_PORT}"]
    for endpoint in connect:
        command += ["--connect", endpoint]
    router = {
        "image": IMAGE,
        "init": True,
        "command": command,
        "networks": list(networks),
        "sysctls": dict(SYSCTLS),
    }
    if environment:
        router["environment"] = environment
    if depends_on:
        router["depends_on"] = list(depends_on)
    if secure:
        router["command"] += ["--config", f"{ROUTER_SECURITY_DIR}/{security.ROUTER_FILE}"]
        router["volumes"] = [
            f"./{SECURITY_DIR}/{name}:{ROUTER_SECURITY_DIR}/{mounted}:ro"
            for name, mounted in (
                (config, security.ROUTER_FILE),
                (dictionary, security.DICTIONARY_FILE),
            )
        ]
        if tls:
            router["volumes"] += _mounted(tls_names(tls), ROUTER_SECURITY_DIR)
    return router


def uses_tls(scenario: Scenario, secure: bool) -> bool:
    """Whether the project's links are ``tls/``: secured, unless ``[security] tls = false``."""
    return secure and scenario.security.tls


def topology_of(scenario: Scenario, routers: int | None) -> Topology | None:
    """The mesh of ``routers`` routers for ``scenario``; None for one router (or None).

    Raises
    ------
    InputError
        If ``routers`` is not between 1 and the number of robots.
    """
    if routers is None:
        return None
    topology = mesh(routers, scenario.n)
    return topology if routers > 1 else None


def compose_document(scenario: Scenario, secure: bool = True, routers: int | None = None) -> dict:
    """The compose file of ``scenario`` as plain data (see the module docstring).

    ``routers``: several routers, one per host (``None`` or 1: one router, ``router``).
    """
    swarm = swarm_name(scenario)
    topology = topology_of(scenario, routers)
    tls = uses_tls(scenario, secure)
    scheme = "tls" if tls else "tcp"

    def user(name: str) -> str | None:
        return name if secure else None

    def networks(robot: int | None) -> tuple[str, ...]:
        return (NETWORK,) if topology is None else (host_network(topology.host(robot)),)

    def flags(robot: int | None) -> list[str]:
        host = ROUTER if topology is None else router_name(topology.host(robot))
        return ["--mode", "client", "--connect", f"{scheme}/{host}:{ROUTER_PORT}", "--swarm", swarm]

    if topology is None:
        network_services = {
            ROUTER: _router_service(
                secure,
                security.ROUTER_FILE,
                security.DICTIONARY_FILE,
                tls=security.ROUTER if tls else None,
            )
        }
    else:
        network_services = {
            name: _router_service(
                secure,
                security.router_file(k),
                security.dictionary_file(k),
                connect=[f"{scheme}/{router_name(j)}:{ROUTER_PORT}" for j in topology.dials(k)],
                networks=(host_network(k), BACKBONE),
                depends_on=[router_name(j) for j in topology.dials(k)],
                environment={"RUST_LOG": ROUTER_LOG},
                tls=name if tls else None,
            )
            for k, name in enumerate(topology.names)
        }
    results = f"{RESULTS_VOLUME}:{RESULTS_DIR}"
    services = dict(network_services)
    graph = build(scenario, swarm)
    before: list[str] = list(network_services)  # the stage before: what a service waits for
    for stage in graph.stages():
        for node in stage:
            argv = node.argv(
                config=f"{MOUNTED_CONFIG_DIR}/{node.name}.json",
                scenario=f"{MOUNTED_CONFIG_DIR}/{SCENARIO_FILE}",
                results=RESULTS_DIR,
                view_host="0.0.0.0",
                view_port=str(VIEW_PORT),
            )
            services[node.name] = _service(
                [node.command, *argv, *flags(node.robot)],
                list(network_services)[:1] if node.optional else before,
                user(node.name),
                *([results] if "{results}" in " ".join(node.args) else []),
                networks=networks(node.robot),
                tls=tls,
            )
            if node.optional:  # the live view: a profile, published on the host's loopback
                services[node.name].update(profiles=[VIEW_PROFILE], ports=[VIEW_PUBLISHED])
        required = [node.name for node in stage if not node.optional]
        before = required or before
    services["report"] = {
        "image": IMAGE,
        "init": True,
        "profiles": [REPORT_PROFILE],
        "command": ["report", RESULTS_DIR],
        "volumes": [results],
        "network_mode": "none",
    }
    names = (
        [NETWORK] if topology is None else [*map(host_network, range(topology.routers)), BACKBONE]
    )
    return {
        "services": services,
        "networks": {name: {} for name in names},
        "volumes": {RESULTS_VOLUME: {}},
    }


def to_yaml(value: object, indent: int = 0) -> str:
    """Block YAML of nested dicts whose leaves are scalars or lists of scalars.

    Strings are written as JSON strings and lists as JSON arrays (both valid YAML), so
    nothing needs YAML quoting rules; an empty dict is ``{}``.
    """
    pad = "  " * indent
    lines = []
    for key, item in value.items():
        if isinstance(item, dict) and item:
            lines.append(f"{pad}{key}:\n{to_yaml(item, indent + 1)}")
        else:
            lines.append(f"{pad}{key}: {json.dumps(item)}")
    return "\n".join(lines)


def with_time_scale(scenario: Scenario, time_scale: float | None) -> Scenario:
    """``scenario`` with ``run.time_scale`` replaced (unchanged for None)."""
    if time_scale is None:
        return scenario
    time_scale = check.number(time_scale, "--time-scale", positive=True)
    return dataclasses.replace(
        scenario, run=dataclasses.replace(scenario.run, time_scale=time_scale)
    )


def project_files(
    scenario: Scenario, command: str, secure: bool = True, routers: int | None = None
) -> dict[str, str]:
    """Every file of the compose folder but the credentials: relative path -> text.

    Parameters
    ----------
    scenario : Scenario
    command : str
        The ``anicov compose`` arguments that made it, for the header comment.
    secure : bool
        Services authenticate with the credentials :func:`write_credentials` makes in
        ``security/`` (listed in the folder's ``.gitignore``).
    routers : int, optional
        Several routers, one per host (module docstring).
    """
    swarm = swarm_name(scenario)
    topology = topology_of(scenario, routers)
    configs = build(scenario, swarm).configs()
    header = (
        f"# Generated by `anicov compose {command}` (deploy/compose.py): do not edit, "
        "regenerate.\n"
        f"# {scenario.description or scenario.name}: {scenario.n} robots, swarm {swarm!r}, "
        f"time scale {scenario.run.time_scale:g}.\n"
        + ("" if topology is None else _topology_comment(topology))
        + (
            f"#   anicov compose {command} --out DIR   # fresh credentials in DIR/"
            f"{SECURITY_DIR}/ (never committed)\n"
            if secure
            else "#   insecure: the router admits anyone who reaches it\n"
        )
        + "#   docker-compose up -d            # the swarm runs until stopped\n"
        "#   docker-compose stop             # world first, recorder closes run.mcap\n"
        f"#   docker-compose run --rm {REPORT_PROFILE}   # summary.json + figures in the "
        f"'{RESULTS_VOLUME}' volume\n"
        f"#   docker-compose --profile {VIEW_PROFILE} up -d view   # live view: Foxglove on "
        f"ws://127.0.0.1:{VIEW_PORT}\n"
        "#   docker-compose down -v          # containers, network and volume\n"
    )
    files = {
        COMPOSE_FILE: header + to_yaml(compose_document(scenario, secure, routers)) + "\n",
        f"{CONFIG_DIR}/{SCENARIO_FILE}": scenario.source,
    }
    if secure:
        files[GITIGNORE] = f"{SECURITY_DIR}/\n"
    for name, config in configs.items():
        files[f"{CONFIG_DIR}/{name}.json"] = json.dumps(config, indent=1) + "\n"
    return files


def _topology_comment(topology: Topology) -> str:
    """Header lines of a project on several routers: who is on which host."""
    lines = [
        f"# {topology.routers} routers, one per host network, linked over "
        f"'{BACKBONE}' (router k dials every router before it):\n"
    ]
    for k in range(topology.routers):
        robots = topology.robots_of(k)
        others = "world, tracker, recorder, view, " if k == 0 else ""
        lines.append(
            f"#   {host_network(k)}: {router_name(k)}, {others}"
            f"agent{'s' if len(robots) > 1 else ''} "
            f"{', '.join(map(str, robots))}\n"
        )
    lines.append("#   ANICOV_ROUTER_LOG=... sets the routers' RUST_LOG (default error)\n")
    return "".join(lines)


def write(files: dict[str, str], out: Path) -> None:
    """Write ``files`` under ``out``, world-readable (the containers run as uid 10001)."""
    for relative, text in files.items():
        path = out / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        path.parent.chmod(0o755)
        path.write_text(text, encoding="utf-8")
        path.chmod(0o644)
    out.chmod(0o755)


def write_credentials(
    scenario: Scenario, out: Path, routers: int | None = None
) -> security.SecurityFiles:
    """Fresh credentials of the compose run in ``out/security/`` (0700 folder, 0600 files).

    The router's ``dictionary_file`` is where its service mounts ``users.txt``; with
    several routers (``routers``), each router's own (:func:`security.generate_routers`). As
    root,
    the folder and files are handed to the containers' uid :data:`CONTAINER_UID` (nobody
    else on the host but root can read them); otherwise they stay the caller's, which the
    containers can read only if the caller is uid 10001 (a warning says what to do).
    """
    dictionary = f"{ROUTER_SECURITY_DIR}/{security.DICTIONARY_FILE}"
    topology = topology_of(scenario, routers)
    graph = build(scenario, swarm_name(scenario))
    tls = {
        "tls": uses_tls(scenario, True),
        "router_dir": ROUTER_SECURITY_DIR,
        "client_dir": CLIENT_CONFIG_DIR,
    }
    if topology is None:
        files = security.generate(
            out / SECURITY_DIR,
            graph.swarm,
            graph.users(),
            dictionary_path=dictionary,
            hosts=(ROUTER,),
            **tls,
        )
    else:
        files = security.generate_routers(
            out / SECURITY_DIR,
            graph.swarm,
            graph.users(),
            topology,
            graph.hosts(topology.host),
            dictionary_path=dictionary,
            **tls,
        )
    paths = [files.folder, *sorted(files.folder.iterdir())]  # only what generate wrote
    if os.geteuid() == 0:
        for path in paths:
            os.chown(path, CONTAINER_UID, CONTAINER_UID)
    elif os.geteuid() != CONTAINER_UID:
        print(
            f"anicov compose: {files.folder} is yours with mode 0600, unreadable by the "
            f"containers (uid {CONTAINER_UID}): run `sudo chown -R "
            f"{CONTAINER_UID}:{CONTAINER_UID} {files.folder}` (docs/compose.md)",
            file=sys.stderr,
        )
    return files


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``anicov compose``."""
    parser.description = (
        "Write a scenario's docker-compose folder: compose.yaml and the process configs it mounts."
    )
    parser.add_argument(
        "scenario",
        metavar="SCENARIO",
        help="a name under deploy/scenarios/ (e.g. paper-5.1) or a TOML path",
    )
    parser.add_argument(
        "--out",
        type=Path,
        metavar="DIR",
        required=True,
        help="output folder, e.g. deploy/compose/paper-5.1",
    )
    parser.add_argument(
        "--time-scale",
        type=float,
        metavar="X",
        help="override run.time_scale (simulated seconds per wall second)",
    )
    parser.add_argument(
        "--routers",
        type=int,
        metavar="K",
        help="one router per host on K hosts, each with its own network, linked "
        "over a 'backbone' network; world, tracker and recorder on host 0, "
        "the agents split evenly (docs/routers.md)",
    )
    parser.add_argument(
        "--insecure",
        action="store_true",
        help="no credentials and no access control: the router admits anyone "
        "who reaches it (default: secured, fresh credentials in "
        "DIR/security/)",
    )


def run(args: argparse.Namespace) -> int:
    """Entry point of ``anicov compose``: 0, or 2 on bad input."""
    command = args.scenario
    if args.time_scale is not None:
        command += f" --time-scale {args.time_scale:g}"
    if args.routers is not None:
        command += f" --routers {args.routers}"
    if args.insecure:
        command += " --insecure"
    try:
        scenario = with_time_scale(load_scenario(args.scenario), args.time_scale)
        files = project_files(scenario, command, secure=not args.insecure, routers=args.routers)
    except InputError as exc:
        print(f"anicov compose: {exc}", file=sys.stderr)
        return 2
    write(files, args.out)
    print(f"wrote {args.out / COMPOSE_FILE} and {len(files) - 1} more files")
    if not args.insecure:
        credentials = write_credentials(scenario, args.out, args.routers)
        print(f"wrote fresh credentials in {credentials.folder} (never commit them)")
    return 0
