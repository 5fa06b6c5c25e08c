"""``anicov compose``: the committed compose folders are what the generator makes now.

If a scenario, :mod:`deploy.process_configs` or the generator changes, regenerate with
``anicov compose NAME --out deploy/compose/NAME`` (the failure message says so). The YAML
is parsed with docker-compose's own ``config`` when it is installed.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest
from cryptography import x509

from anicov.fields import InputError
from deploy import compose, process_configs
from deploy.cli import main as cli
from deploy.graph import agent_name
from deploy.scenario import load_scenario

COMMITTED = Path(__file__).resolve().parents[2] / "deploy" / "compose"


def committed_files(name: str) -> dict[str, str]:
    folder = COMMITTED / name
    return {
        str(p.relative_to(folder)): p.read_text(encoding="utf-8")
        for p in sorted(folder.rglob("*"))
        if p.is_file() and p.relative_to(folder).parts[0] != compose.SECURITY_DIR
    }


@pytest.mark.parametrize("name", compose.SHIPPED)
def test_committed_folder_is_what_the_generator_makes(name):
    generated = compose.project_files(load_scenario(name), name)
    assert committed_files(name) == generated, (
        f"deploy/compose/{name} is out of date: run `anicov compose {name} --out "
        f"deploy/compose/{name}`"
    )


@pytest.mark.parametrize("name", compose.SHIPPED)
def test_every_service_runs_under_init_on_explicit_endpoints(name):
    scenario = load_scenario(name)
    services = compose.compose_document(scenario)["services"]
    agents = [agent_name(r) for r in range(scenario.n)]
    assert list(services) == ["router", "recorder", "view", *agents, "tracker", "world", "report"]
    for service, spec in services.items():
        assert spec["init"] is True, service
        assert spec["image"] == "${ANICOV_IMAGE:-anicov:latest}", service
        if service not in ("router", "report"):
            command = spec["command"]
            assert command[command.index("--connect") + 1] == "tls/router:7447", service
            assert command[command.index("--mode") + 1] == "client", service
            assert "./config:/config:ro" in spec["volumes"], service
    assert services["router"]["command"] == [
        "router",
        "--listen",
        "tls/0.0.0.0:7447",
        "--config",
        "/security/router.json5",
    ]
    for robot, agent in enumerate(agents):
        command = services[agent]["command"]
        assert command[command.index("--id") + 1] == str(robot)
    assert "results:/results" in services["recorder"]["volumes"]
    assert services["report"]["profiles"] == ["report"]
    assert services["report"]["volumes"] == ["results:/results"]
    # start order of `anicov run`; compose stops in reverse, the world first
    assert services["world"]["depends_on"] == ["tracker"]
    assert services["tracker"]["depends_on"] == agents


@pytest.mark.parametrize("name", compose.SHIPPED)
def test_the_view_is_a_profile_serving_foxglove_on_the_hosts_loopback(name):
    scenario = load_scenario(name)
    view = compose.compose_document(scenario)["services"]["view"]
    assert view["profiles"] == ["view"]
    assert view["ports"] == ["127.0.0.1:8765:8765"]
    command = view["command"]
    assert command[command.index("--host") + 1] == "0.0.0.0"
    assert command[command.index("--port") + 1] == "8765"
    assert command[command.index("--view-config") + 1] == "/config/view.json"
    assert command[command.index("--join-timeout") + 1] == "0"  # the swarm may start later
    files = compose.project_files(scenario, name)
    assert json.loads(files["config/view.json"]) == process_configs.view_config(scenario)


def test_agent_configs_are_the_launchers():
    scenario = load_scenario("experiment-6.3")
    files = compose.project_files(scenario, "experiment-6.3")
    for robot in range(scenario.n):
        assert json.loads(files[f"config/agent-{robot}.json"]) == process_configs.agent_config(
            scenario, robot, "experiment-6.3"
        )
    assert files["config/scenario.toml"] == scenario.source


def test_cli_writes_the_folder_with_a_time_scale(tmp_path, capsys):
    out = tmp_path / "p"
    assert cli(["compose", "paper-5.1", "--out", str(out), "--time-scale", "4"]) == 0
    world = json.loads((out / "config" / "world.json").read_text())
    agent = json.loads((out / "config" / "agent-0.json").read_text())
    assert world["time_scale"] == 4.0
    assert agent["control_rate_hz"] == 4 * load_scenario("paper-5.1").agent.control_rate_hz
    assert "--time-scale 4" in (out / "compose.yaml").read_text()
    assert (out / "config" / "agent-0.json").stat().st_mode & 0o777 == 0o644
    assert cli(["compose", "paper-5.1", "--out", str(out), "--time-scale", "0"]) == 2
    assert "--time-scale: expected a number > 0" in capsys.readouterr().err


def test_a_name_that_is_no_swarm_name_is_refused():
    bad = dataclasses.replace(load_scenario("paper-5.1"), name="has space", swarm=None)
    with pytest.raises(InputError, match="set 'swarm' in the scenario"):
        compose.swarm_name(bad)


@pytest.mark.skipif(shutil.which("docker-compose") is None, reason="docker-compose missing")
@pytest.mark.parametrize("name", compose.SHIPPED)
def test_docker_compose_accepts_the_file(name):
    done = subprocess.run(
        ["docker-compose", "-f", str(COMMITTED / name / "compose.yaml"), "config", "--services"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    services = done.stdout.split()
    assert "world" in services and "router" in services


@pytest.mark.parametrize("name", compose.SHIPPED)
def test_each_service_mounts_only_its_own_credentials_read_only(name):
    scenario = load_scenario(name)
    services = compose.compose_document(scenario)["services"]
    assert services["router"]["volumes"] == [
        "./security/router.json5:/security/router.json5:ro",
        "./security/users.txt:/security/users.txt:ro",
        "./security/ca.pem:/security/ca.pem:ro",
        "./security/router.pem:/security/router.pem:ro",
        "./security/router.key:/security/router.key:ro",
    ]
    for service, spec in services.items():
        if service in ("router", "report"):
            continue
        secrets = [v for v in spec["volumes"] if v.startswith("./security/")]
        assert secrets == [
            f"./security/{name}:/run/anicov/{name}:ro"
            for name in (f"{service}.json5", "ca.pem", f"{service}.pem", f"{service}.key")
        ]
        command = spec["command"]
        assert command[command.index("--config") + 1] == f"/run/anicov/{service}.json5"
    assert not any("security" in v for v in services["report"]["volumes"])
    files = compose.project_files(scenario, name)
    assert files[".gitignore"] == "security/\n"
    assert not any(path.startswith("security/") for path in files)


def test_insecure_has_no_credentials(tmp_path):
    scenario = load_scenario("paper-5.1")
    services = compose.compose_document(scenario, secure=False)["services"]
    assert services["router"]["command"] == ["router", "--listen", "tcp/0.0.0.0:7447"]
    assert "volumes" not in services["router"]
    assert all(
        "tcp/router:7447" in spec["command"]
        for name, spec in services.items()
        if name not in ("router", "report")
    )
    assert all("--config" not in spec["command"] for spec in services.values())
    out = tmp_path / "p"
    assert cli(["compose", "paper-5.1", "--out", str(out), "--insecure"]) == 0
    assert not (out / "security").exists() and not (out / ".gitignore").exists()
    assert "--insecure" in (out / "compose.yaml").read_text()


def test_a_scenario_may_keep_authentication_on_plain_tcp(tmp_path):
    scenario = load_scenario("paper-5.1")
    scenario = dataclasses.replace(
        scenario, security=dataclasses.replace(scenario.security, tls=False)
    )
    services = compose.compose_document(scenario)["services"]
    assert services["router"]["command"][:3] == ["router", "--listen", "tcp/0.0.0.0:7447"]
    assert not any(
        ".pem" in v or ".key" in v for spec in services.values() for v in spec.get("volumes", [])
    )
    files = compose.write_credentials(scenario, tmp_path)
    assert files.ca is None and not list(files.folder.glob("*.pem"))


def test_cli_writes_fresh_private_credentials_for_the_containers(tmp_path):
    out = tmp_path / "p"
    assert cli(["compose", "paper-5.1", "--out", str(out)]) == 0
    folder = out / "security"
    first = (folder / "agent-0.json5").read_text()
    router = json.loads((folder / "router.json5").read_text())
    assert router["transport"]["auth"]["usrpwd"]["dictionary_file"] == "/security/users.txt"
    # mutual TLS, the files where the containers mount them, the router named by its service
    assert router["transport"]["link"]["tls"]["listen_certificate"] == "/security/router.pem"
    agent = json.loads(first)["transport"]["link"]["tls"]
    assert agent["connect_private_key"] == "/run/anicov/agent-0.key"
    router_names = (
        x509.load_pem_x509_certificate((folder / "router.pem").read_bytes())
        .extensions.get_extension_for_class(x509.SubjectAlternativeName)
        .value
    )
    assert "router" in router_names.get_values_for_type(x509.DNSName)
    users = [line.partition(":")[0] for line in (folder / "users.txt").read_text().splitlines()]
    assert users == [
        "recorder",
        "view",
        *(agent_name(r) for r in range(4)),
        "tracker",
        "world",
        "launcher",
    ]
    owner = compose.CONTAINER_UID if os.geteuid() == 0 else os.geteuid()
    assert folder.stat().st_mode & 0o777 == 0o700 and folder.stat().st_uid == owner
    for path in folder.iterdir():
        assert path.stat().st_mode & 0o777 == 0o600, path
        assert path.stat().st_uid == owner, path
    assert cli(["compose", "paper-5.1", "--out", str(out)]) == 0
    assert (folder / "agent-0.json5").read_text() != first  # new every time


# -- several routers (anicov compose --routers K) --------------------------------------------


@pytest.mark.parametrize("folder", compose.SHIPPED_ROUTERS)
def test_committed_multi_router_folder_is_what_the_generator_makes(folder):
    name, routers = compose.SHIPPED_ROUTERS[folder]
    generated = compose.project_files(
        load_scenario(name), f"{name} --routers {routers}", routers=routers
    )
    assert committed_files(folder) == generated, (
        f"deploy/compose/{folder} is out of date: run `anicov compose {name} --routers "
        f"{routers} --out deploy/compose/{folder}`"
    )


def test_each_host_has_its_router_and_network_and_the_routers_meet_on_the_backbone():
    document = compose.compose_document(load_scenario("paper-5.1"), routers=3)
    services = document["services"]
    assert list(document["networks"]) == ["host-0", "host-1", "host-2", "backbone"]
    assert list(services)[:3] == ["router-0", "router-1", "router-2"]
    assert "router" not in services
    for k in range(3):
        router = services[f"router-{k}"]
        assert router["networks"] == [f"host-{k}", "backbone"]
        command = router["command"]
        assert command[:3] == ["router", "--listen", "tls/0.0.0.0:7447"]
        dialled = [command[i + 1] for i, flag in enumerate(command) if flag == "--connect"]
        assert dialled == [f"tls/router-{j}:7447" for j in range(k)]  # a mesh
        assert router["volumes"] == [
            f"./security/router-{k}.json5:/security/router.json5:ro",
            f"./security/users-{k}.txt:/security/users.txt:ro",
            "./security/ca.pem:/security/ca.pem:ro",
            f"./security/router-{k}.pem:/security/router-{k}.pem:ro",
            f"./security/router-{k}.key:/security/router-{k}.key:ro",
        ]
        assert router["environment"] == {"RUST_LOG": "${ANICOV_ROUTER_LOG:-error}"}
    hosts = {
        "recorder": 0,
        "tracker": 0,
        "world": 0,
        "view": 0,
        "agent-0": 0,
        "agent-1": 0,
        "agent-2": 1,
        "agent-3": 2,
    }
    for service, host in hosts.items():
        spec = services[service]
        assert spec["networks"] == [f"host-{host}"], service  # its own host's only
        command = spec["command"]
        assert command[command.index("--connect") + 1] == f"tls/router-{host}:7447", service
        assert command.count("--connect") == 1
    # every router is up before the recorder, so it stops after it
    assert services["recorder"]["depends_on"] == ["router-0", "router-1", "router-2"]
    assert services["report"]["network_mode"] == "none"


def test_the_multi_router_header_says_who_is_where():
    files = compose.project_files(load_scenario("paper-5.1"), "paper-5.1 --routers 3", routers=3)
    header = files["compose.yaml"].split("services:")[0]
    assert "#   host-0: router-0, world, tracker, recorder, view, agents 0, 1\n" in header
    assert "#   host-2: router-2, agent 3\n" in header
    assert files[".gitignore"] == "security/\n"
    one = compose.project_files(load_scenario("paper-5.1"), "paper-5.1")
    assert compose.project_files(load_scenario("paper-5.1"), "paper-5.1", routers=1) == one


def test_cli_writes_each_routers_credentials(tmp_path, capsys):
    out = tmp_path / "p"
    assert cli(["compose", "paper-5.1", "--out", str(out), "--routers", "3"]) == 0
    folder = out / "security"
    for k in range(3):
        router = json.loads((folder / f"router-{k}.json5").read_text())
        assert router["transport"]["auth"]["usrpwd"]["dictionary_file"] == "/security/users.txt"
        assert router["transport"]["auth"]["usrpwd"]["user"] == f"router-{k}"
        assert (
            router["transport"]["link"]["tls"]["connect_certificate"] == f"/security/router-{k}.pem"
        )
        assert (folder / f"users-{k}.txt").stat().st_mode & 0o777 == 0o600
    assert not (folder / "router.json5").exists()
    assert "--routers 3" in (out / "compose.yaml").read_text()
    assert cli(["compose", "paper-5.1", "--out", str(tmp_path / "q"), "--routers", "5"]) == 2
    assert (
        "--routers: expected an integer from 1 to the number of robots (4)"
        in capsys.readouterr().err
    )


@pytest.mark.skipif(shutil.which("docker-compose") is None, reason="docker-compose missing")
def test_docker_compose_accepts_the_multi_router_file():
    done = subprocess.run(
        [
            "docker-compose",
            "-f",
            str(COMMITTED / "multi-router" / "compose.yaml"),
            "config",
            "--services",
        ],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert {"router-0", "router-1", "router-2", "world"} <= set(done.stdout.split())
