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

from anicov.fields import InputError
from deploy import compose, process_configs
from deploy.cli import main as cli
from deploy.scenario import load_scenario

COMMITTED = Path(__file__).resolve().parents[2] / "deploy" / "compose"


def committed_files(name: str) -> dict[str, str]:
    folder = COMMITTED / name
    return {str(p.relative_to(folder)): p.read_text(encoding="utf-8")
            for p in sorted(folder.rglob("*"))
            if p.is_file() and p.relative_to(folder).parts[0] != compose.SECURITY_DIR}


@pytest.mark.parametrize("name", compose.SHIPPED)
def test_committed_folder_is_what_the_generator_makes(name):
    generated = compose.project_files(load_scenario(name), name)
    assert committed_files(name) == generated, (
        f"deploy/compose/{name} is out of date: run `anicov compose {name} --out "
        f"deploy/compose/{name}`")


@pytest.mark.parametrize("name", compose.SHIPPED)
def test_every_service_runs_under_init_on_explicit_endpoints(name):
    scenario = load_scenario(name)
    services = compose.compose_document(scenario)["services"]
    agents = [f"agent-{r}" for r in range(scenario.n)]
    assert list(services) == ["router", "recorder", *agents, "tracker", "world", "report"]
    for service, spec in services.items():
        assert spec["init"] is True, service
        assert spec["image"] == "${ANICOV_IMAGE:-anicov:latest}", service
        if service not in ("router", "report"):
            command = spec["command"]
            assert command[command.index("--connect") + 1] == "tcp/router:7447", service
            assert command[command.index("--mode") + 1] == "client", service
            assert "./config:/config:ro" in spec["volumes"], service
    assert services["router"]["command"] == ["router", "--listen", "tcp/0.0.0.0:7447",
                                             "--config", "/security/router.json5"]
    for robot, agent in enumerate(agents):
        command = services[agent]["command"]
        assert command[command.index("--id") + 1] == str(robot)
    assert "results:/results" in services["recorder"]["volumes"]
    assert services["report"]["profiles"] == ["report"]
    assert services["report"]["volumes"] == ["results:/results"]
    # start order of `anicov run`; compose stops in reverse, the world first
    assert services["world"]["depends_on"] == ["tracker"]
    assert services["tracker"]["depends_on"] == agents


def test_agent_configs_are_the_launchers():
    scenario = load_scenario("experiment-6.3")
    files = compose.project_files(scenario, "experiment-6.3")
    for robot in range(scenario.n):
        assert json.loads(files[f"config/agent-{robot}.json"]) == \
            process_configs.agent_config(scenario, robot, "experiment-6.3")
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
    done = subprocess.run(["docker-compose", "-f", str(COMMITTED / name / "compose.yaml"),
                           "config", "--services"], capture_output=True, text=True,
                          timeout=60, check=False)
    assert done.returncode == 0, done.stderr
    services = done.stdout.split()
    assert "world" in services and "router" in services


@pytest.mark.parametrize("name", compose.SHIPPED)
def test_each_service_mounts_only_its_own_credentials_read_only(name):
    scenario = load_scenario(name)
    services = compose.compose_document(scenario)["services"]
    assert services["router"]["volumes"] == [
        "./security/router.json5:/security/router.json5:ro",
        "./security/users.txt:/security/users.txt:ro"]
    for service, spec in services.items():
        if service in ("router", "report"):
            continue
        secrets = [v for v in spec["volumes"] if v.startswith("./security/")]
        assert secrets == [f"./security/{service}.json5:/run/anicov/{service}.json5:ro"]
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
    assert all("--config" not in spec["command"] for spec in services.values())
    out = tmp_path / "p"
    assert cli(["compose", "paper-5.1", "--out", str(out), "--insecure"]) == 0
    assert not (out / "security").exists() and not (out / ".gitignore").exists()
    assert "--insecure" in (out / "compose.yaml").read_text()


def test_cli_writes_fresh_private_credentials_for_the_containers(tmp_path):
    out = tmp_path / "p"
    assert cli(["compose", "paper-5.1", "--out", str(out)]) == 0
    folder = out / "security"
    first = (folder / "agent-0.json5").read_text()
    router = json.loads((folder / "router.json5").read_text())
    assert router["transport"]["auth"]["usrpwd"]["dictionary_file"] == "/security/users.txt"
    users = [line.partition(":")[0] for line in (folder / "users.txt").read_text().splitlines()]
    assert users == ["world", "tracker", "launcher", "recorder", *(f"agent-{r}" for r in range(4))]
    owner = compose.CONTAINER_UID if os.geteuid() == 0 else os.geteuid()
    assert folder.stat().st_mode & 0o777 == 0o700 and folder.stat().st_uid == owner
    for path in folder.iterdir():
        assert path.stat().st_mode & 0o777 == 0o600, path
        assert path.stat().st_uid == owner, path
    assert cli(["compose", "paper-5.1", "--out", str(out)]) == 0
    assert (folder / "agent-0.json5").read_text() != first  # new every time
