"""``anicov compose SCENARIO --out DIR``: a scenario as a docker-compose project.

Writes ``DIR/compose.yaml`` and the files it mounts read-only into every container as
``/config``: ``config/scenario.toml`` (the recorder attaches it to the recording) and
one JSON config per process, made by :mod:`deploy.process_configs` exactly as
``anicov run`` makes them, so the compose files cannot drift from the scenario (the
committed folders under ``deploy/compose/`` are checked against this generator).

Services, all from one image (``${ANICOV_IMAGE:-anicov:latest}``) and all with
``init: true`` (Docker's tini as PID 1 forwards SIGTERM, so ``docker-compose down`` is
a clean stop and every process exits 0):

- ``router``: ``anicov router --listen tcp/0.0.0.0:7447 --config /security/router.json5``;
  every other process is a client of ``tcp/router:7447`` (multicast scouting is off in
  every anicov process);
- ``recorder``: every message into ``/results/run.mcap`` on the named volume
  ``results``, closed cleanly on SIGTERM;
- ``agent-0`` ... ``agent-{n-1}``: one service per robot, so a robot id is a service
  name (``docker-compose kill agent-2`` fails robot 2);
- ``tracker`` and ``world``;
- ``report`` (profile ``report``, no network): ``anicov report /results``, run after
  the swarm is stopped with ``docker-compose run --rm report``.

``depends_on`` chains the start order of ``anicov run`` (router, recorder, agents,
tracker, world), and compose stops in the reverse order: the world first, so the
recording ends with every robot still in the swarm, and the recorder last but one.

Secured by default (``--insecure`` opts out): the router requires a user and password
and applies the access control of :mod:`deploy.security`. The credentials are never part
of the generated (committed) files: :func:`write_credentials` makes fresh ones in
``DIR/security/`` each time ``anicov compose`` runs (the folder's ``.gitignore`` keeps
them out of git). The router mounts ``router.json5`` and ``users.txt`` read-only as
``/security/``; every other service (but ``report``, which only reads the volume) mounts
only its own ``<user>.json5``, read-only, as ``/run/anicov/<user>.json5`` and gets it as
``--config``. The files stay 0600 in a 0700 folder and, when ``anicov compose`` runs as
root, are owned by the containers' uid 10001 (:data:`CONTAINER_UID`); otherwise it says
how to hand them over (README.md, *The swarm on docker-compose*).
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
from deploy import process_configs, security
from deploy.run_folder import agent_name
from deploy.scenario import Scenario, load_scenario

COMPOSE_FILE = "compose.yaml"
CONFIG_DIR = "config"
SCENARIO_FILE = "scenario.toml"
IMAGE = "${ANICOV_IMAGE:-anicov:latest}"
ROUTER_PORT = 7447
ROUTER_ENDPOINT = f"tcp/router:{ROUTER_PORT}"
NETWORK = "swarm"
RESULTS_VOLUME = "results"
RESULTS_DIR = "/results"
MOUNTED_CONFIG_DIR = "/config"
REPORT_PROFILE = "report"
SECURITY_DIR = "security"
ROUTER_SECURITY_DIR = "/security"
CLIENT_CONFIG_DIR = "/run/anicov"
CONTAINER_UID = 10001
GITIGNORE = ".gitignore"
SHIPPED = ("paper-5.1", "experiment-6.2", "experiment-6.3")
"""Scenarios whose folders are committed as ``deploy/compose/<name>/`` (regenerate with
``anicov compose NAME --out deploy/compose/NAME``)."""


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


def _service(command: list[str], depends_on: list[str], user: str | None,
             *mounts: str) -> dict:
    """A client service; with ``user``, its own credentials mounted and given as --config."""
    if user is not None:
        client = f"{CLIENT_CONFIG_DIR}/{user}.json5"
        command = [*command, "--config", client]
        mounts = (f"./{SECURITY_DIR}/{user}.json5:{client}:ro", *mounts)
    return {
        "image": IMAGE,
        "init": True,
        "command": command,
        "volumes": [f"./{CONFIG_DIR}:{MOUNTED_CONFIG_DIR}:ro", *mounts],
        "networks": [NETWORK],
        **({"depends_on": depends_on} if depends_on else {}),
    }


def compose_document(scenario: Scenario, secure: bool = True) -> dict:
    """The compose file of ``scenario`` as plain data (see the module docstring)."""
    swarm = swarm_name(scenario)

    def user(name: str) -> str | None:
        return name if secure else None

    router = {
        "image": IMAGE,
        "init": True,
        "command": ["router", "--listen", f"tcp/0.0.0.0:{ROUTER_PORT}"],
        "networks": [NETWORK],
    }
    if secure:
        router["command"] += ["--config", f"{ROUTER_SECURITY_DIR}/{security.ROUTER_FILE}"]
        router["volumes"] = [
            f"./{SECURITY_DIR}/{name}:{ROUTER_SECURITY_DIR}/{name}:ro"
            for name in (security.ROUTER_FILE, security.DICTIONARY_FILE)]
    flags = ["--mode", "client", "--connect", ROUTER_ENDPOINT, "--swarm", swarm]
    results = f"{RESULTS_VOLUME}:{RESULTS_DIR}"
    agents = [agent_name(robot) for robot in range(scenario.n)]
    services = {
        "router": router,
        "recorder": _service(
            ["recorder", "--out", f"{RESULTS_DIR}/run.mcap",
             "--scenario", f"{MOUNTED_CONFIG_DIR}/{SCENARIO_FILE}", *flags],
            ["router"], user(security.RECORDER), results),
    }
    for robot, name in enumerate(agents):
        services[name] = _service(
            ["agent", "--id", str(robot), "--agent-config",
             f"{MOUNTED_CONFIG_DIR}/{name}.json", *flags], ["recorder"], user(name))
    services["tracker"] = _service(
        ["tracker", "--tracker-config", f"{MOUNTED_CONFIG_DIR}/tracker.json", *flags], agents,
        user(security.TRACKER))
    services["world"] = _service(
        ["world", "--world-config", f"{MOUNTED_CONFIG_DIR}/world.json", *flags], ["tracker"],
        user(security.WORLD))
    services["report"] = {
        "image": IMAGE,
        "init": True,
        "profiles": [REPORT_PROFILE],
        "command": ["report", RESULTS_DIR],
        "volumes": [results],
        "network_mode": "none",
    }
    return {"services": services, "networks": {NETWORK: {}}, "volumes": {RESULTS_VOLUME: {}}}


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
    return dataclasses.replace(scenario,
                               run=dataclasses.replace(scenario.run, time_scale=time_scale))


def project_files(scenario: Scenario, command: str, secure: bool = True) -> dict[str, str]:
    """Every file of the compose folder but the credentials: relative path -> text.

    Parameters
    ----------
    scenario : Scenario
    command : str
        The ``anicov compose`` arguments that made it, for the header comment.
    secure : bool
        Services authenticate with the credentials :func:`write_credentials` makes in
        ``security/`` (listed in the folder's ``.gitignore``).
    """
    swarm = swarm_name(scenario)
    configs = {"world": process_configs.world_config(scenario),
               "tracker": process_configs.tracker_config(scenario)}
    for robot in range(scenario.n):
        configs[agent_name(robot)] = process_configs.agent_config(scenario, robot, swarm)
    header = (
        f"# Generated by `anicov compose {command}` (deploy/compose.py): do not edit, "
        "regenerate.\n"
        f"# {scenario.description or scenario.name}: {scenario.n} robots, swarm {swarm!r}, "
        f"time scale {scenario.run.time_scale:g}.\n"
        + (f"#   anicov compose {command} --out DIR   # fresh credentials in DIR/"
           f"{SECURITY_DIR}/ (never committed)\n" if secure else
           "#   insecure: the router admits anyone who reaches it\n") +
        "#   docker-compose up -d            # the swarm runs until stopped\n"
        "#   docker-compose stop             # world first, recorder closes run.mcap\n"
        f"#   docker-compose run --rm {REPORT_PROFILE}   # summary.json + figures in the "
        f"'{RESULTS_VOLUME}' volume\n"
        "#   docker-compose down -v          # containers, network and volume\n"
    )
    files = {COMPOSE_FILE: header + to_yaml(
        compose_document(scenario, secure)) + "\n",
             f"{CONFIG_DIR}/{SCENARIO_FILE}": scenario.source}
    if secure:
        files[GITIGNORE] = f"{SECURITY_DIR}/\n"
    for name, config in configs.items():
        files[f"{CONFIG_DIR}/{name}.json"] = json.dumps(config, indent=1) + "\n"
    return files


def write(files: dict[str, str], out: Path) -> None:
    """Write ``files`` under ``out``, world-readable (the containers run as uid 10001)."""
    for relative, text in files.items():
        path = out / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        path.parent.chmod(0o755)
        path.write_text(text, encoding="utf-8")
        path.chmod(0o644)
    out.chmod(0o755)


def write_credentials(scenario: Scenario, out: Path) -> security.SecurityFiles:
    """Fresh credentials of the compose run in ``out/security/`` (0700 folder, 0600 files).

    The router's ``dictionary_file`` is where its service mounts ``users.txt``. As root,
    the folder and files are handed to the containers' uid :data:`CONTAINER_UID` (nobody
    else on the host but root can read them); otherwise they stay the caller's, which the
    containers can read only if the caller is uid 10001 (a warning says what to do).
    """
    files = security.generate(out / SECURITY_DIR, swarm_name(scenario), range(scenario.n),
                              dictionary_path=f"{ROUTER_SECURITY_DIR}/"
                                              f"{security.DICTIONARY_FILE}")
    paths = [files.folder, files.router, files.dictionary, *files.clients.values()]
    if os.geteuid() == 0:
        for path in paths:
            os.chown(path, CONTAINER_UID, CONTAINER_UID)
    elif os.geteuid() != CONTAINER_UID:
        print(f"anicov compose: {files.folder} is yours with mode 0600, unreadable by the "
              f"containers (uid {CONTAINER_UID}): run `sudo chown -R "
              f"{CONTAINER_UID}:{CONTAINER_UID} {files.folder}` (README: docker-compose)",
              file=sys.stderr)
    return files


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``anicov compose``."""
    parser.description = ("Write a scenario's docker-compose folder: compose.yaml and the "
                          "process configs it mounts.")
    parser.add_argument("scenario", metavar="SCENARIO",
                        help="a name under deploy/scenarios/ (e.g. paper-5.1) or a TOML path")
    parser.add_argument("--out", type=Path, metavar="DIR", required=True,
                        help="output folder, e.g. deploy/compose/paper-5.1")
    parser.add_argument("--time-scale", type=float, metavar="X",
                        help="override run.time_scale (simulated seconds per wall second)")
    parser.add_argument("--insecure", action="store_true",
                        help="no credentials and no access control: the router admits anyone "
                             "who reaches it (default: secured, fresh credentials in "
                             "DIR/security/)")


def run(args: argparse.Namespace) -> int:
    """Entry point of ``anicov compose``: 0, or 2 on bad input."""
    command = args.scenario
    if args.time_scale is not None:
        command += f" --time-scale {args.time_scale:g}"
    if args.insecure:
        command += " --insecure"
    try:
        scenario = with_time_scale(load_scenario(args.scenario), args.time_scale)
        files = project_files(scenario, command, secure=not args.insecure)
    except InputError as exc:
        print(f"anicov compose: {exc}", file=sys.stderr)
        return 2
    write(files, args.out)
    print(f"wrote {args.out / COMPOSE_FILE} and {len(files) - 1} more files")
    if not args.insecure:
        credentials = write_credentials(scenario, args.out)
        print(f"wrote fresh credentials in {credentials.folder} (never commit them)")
    return 0
