"""Data flows one way: the import rules of the layout (README.md, *Layout*).

``anicov.geometry`` imports nothing of ours; ``anicov.wire`` may use geometry types;
``anicov.swarm`` (the swarm model) only geometry and the wire; the process packages
import ``anicov`` but never each other; nothing imports ``deploy``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
OURS = ("anicov", "agents", "tracker", "sim_world", "deploy", "viewer", "density")


def imports(package: str) -> dict[str, set[str]]:
    """Every module of ours imported by a file of ``package`` (a folder under the root)."""
    found: dict[str, set[str]] = {}
    for path in sorted((ROOT / package).rglob("*.py")):
        names = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                names.update(alias.name for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module)
        found[str(path.relative_to(ROOT))] = {n for n in names if n.split(".")[0] in OURS}
    return found


def offending(package: str, forbidden: tuple[str, ...]) -> list[str]:
    return [
        f"{path} imports {name}"
        for path, names in imports(package).items()
        for name in sorted(names)
        if name == forbidden or name.startswith(forbidden)
    ]


def test_geometry_imports_nothing_of_ours():
    assert [
        f"{p} imports {n}"
        for p, names in imports("anicov/geometry").items()
        for n in sorted(names)
        if not n.startswith("anicov.geometry")
    ] == []


PROCESSES = ("agents", "tracker", "sim_world", "viewer", "density")


@pytest.mark.parametrize("package", PROCESSES)
def test_processes_import_neither_each_other_nor_the_study_nor_deploy(package):
    others = tuple(p for p in PROCESSES if p != package)
    assert offending(package, (*others, "anicov.study", "deploy")) == []


def test_the_checkers_import_only_geometry():
    names = imports("anicov")["anicov/fields.py"]
    assert {n for n in names if not n.startswith("anicov.geometry")} == set()


def test_the_wire_imports_no_study_and_no_process():
    assert offending("anicov/wire", ("anicov.study", *PROCESSES)) == []


def test_the_swarm_model_imports_only_geometry_and_the_wire():
    assert [
        f"{p} imports {n}"
        for p, names in imports("anicov/swarm").items()
        for n in sorted(names)
        if not n.startswith(("anicov.swarm", "anicov.geometry", "anicov.wire"))
    ] == []


def test_nothing_imports_deploy_but_deploy():
    for package in ("anicov", *PROCESSES):
        assert offending(package, ("deploy",)) == []
