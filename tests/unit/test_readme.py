"""The README's quick start is what CI runs."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    quick_start = text.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    return [block.strip() for block in re.findall(r"```sh\n(.*?)```", quick_start, re.S)]


def test_quick_start_is_two_commands_install_and_run_then_test():
    install_and_run, test = _readme_commands()
    assert "pip install" in install_and_run and "anicov run" in install_and_run
    assert "'.[test]'" in test and "pytest" in test


def test_ci_runs_the_readme_test_command_verbatim():
    _, test = _readme_commands()
    ci_lines = (ROOT / ".ci" / "run").read_text().splitlines()
    assert test in ci_lines


def test_the_quick_start_scenario_ships_with_the_package():
    install_and_run, _ = _readme_commands()
    scenario = install_and_run.split("anicov run", 1)[1].split()[0]
    assert (ROOT / "deploy" / "scenarios" / f"{scenario}.toml").is_file()
