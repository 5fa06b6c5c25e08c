"""Bad input files and flags through the real command lines: exit code 2, no traceback, and
a message that names the field, the value and what was expected.

The parsers' per-field messages are covered in ``test_scenario`` and ``test_agent_config``;
this runs the commands as subprocesses, one case per kind of mistake.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from deploy.scenario import scenario_path

REPO_ROOT = Path(__file__).resolve().parents[2]


def run_cli(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", *argv],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        stdin=subprocess.DEVNULL,
    )


def scenario_with(tmp_path: Path, old: str, new: str) -> Path:
    text = scenario_path("paper-5.1").read_text()
    assert old in text
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize(
    ("old", "new", "expected"),
    [
        ("gain_1_s = 1.0", "gain_1_s = -1.0", ["gain_1_s", "-1.0"]),  # number range
        ('model = "single_integrator"', 'model = "hovercraft"', ["model", "hovercraft"]),  # enum
        ("radius_m = 0.05", 'radius_m = "big"', ["radius_m", "big"]),  # type
        ("[world]", "[world]\nphysics_hz = 5", ["physics_hz"]),  # unknown key
        ("[[0.30, 0.20, 0.0]", "[[0.30]", ["poses"]),  # list shape
        ('name = "paper-5.1"', 'name = "paper-5.1', ["scenario", "line"]),  # TOML syntax
    ],
    ids=["range", "enum", "type", "unknown-key", "shape", "toml-syntax"],
)
def test_anicov_run_rejects_a_bad_scenario(tmp_path, old, new, expected):
    result = run_cli(
        "deploy.cli",
        "run",
        str(scenario_with(tmp_path, old, new)),
        "--out",
        str(tmp_path / "run"),
        "--no-progress",
    )
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    for word in expected:
        assert word in result.stderr, result.stderr
    assert not (tmp_path / "run" / "run.mcap").exists()


def test_anicov_run_rejects_a_missing_file_and_a_bad_flag(tmp_path):
    missing = run_cli("deploy.cli", "run", str(tmp_path / "nope.toml"), "--no-progress")
    assert missing.returncode == 2 and "Traceback" not in missing.stderr
    assert "nope.toml" in missing.stderr
    flag = run_cli(
        "deploy.cli", "run", "paper-5.1", "--time-scale", "-2", "--out", str(tmp_path / "run")
    )
    assert flag.returncode == 2 and "Traceback" not in flag.stderr
    assert "--time-scale" in flag.stderr and "-2" in flag.stderr and "> 0" in flag.stderr


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("{bad", ["not valid JSON", "line 1"]),
        (
            '{"region": [[0, 0], [1, 0], [1, 1]], "density": {"kind": "uniform"}, '
            '"sensor": {"a": 2, "b": 1}, "positions": "here"}',
            ["positions", "here"],
        ),
    ],
    ids=["json-syntax", "json-type"],
)
def test_anicov_cells_rejects_bad_json(tmp_path, text, expected):
    case = tmp_path / "case.json"
    case.write_text(text)
    result = run_cli("deploy.cli", "cells", str(case))
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    for word in expected:
        assert word in result.stderr, result.stderr


def test_process_commands_reject_bad_config_files_and_flags(tmp_path):
    bad = tmp_path / "agent.json"
    bad.write_text('{"region": "square"}')
    agent = run_cli(
        "agents",
        "--id",
        "0",
        "--agent-config",
        str(bad),
        "--mode",
        "client",
        "--connect",
        "tcp/127.0.0.1:1",
    )
    assert agent.returncode == 2 and "Traceback" not in agent.stderr, agent.stderr
    assert "density" in agent.stderr and "missing" in agent.stderr  # the first bad field
    world = run_cli(
        "sim_world",
        "--world-config",
        str(tmp_path / "missing.json"),
        "--mode",
        "client",
        "--connect",
        "tcp/127.0.0.1:1",
    )
    assert world.returncode == 2 and "Traceback" not in world.stderr, world.stderr
    assert "missing.json" in world.stderr
    swarm = run_cli("tracker", "--tracker-config", str(bad), "--swarm", "a/b")
    assert swarm.returncode == 2 and "Traceback" not in swarm.stderr, swarm.stderr
    assert "swarm" in swarm.stderr and "a/b" in swarm.stderr
