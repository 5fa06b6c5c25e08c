"""``docs/`` keeps one source per schema: each table agrees with the code that defines it.

- The wire message tables of docs/wire.md are generated from the message classes'
  docstrings (``python -m anicov.docs``); the committed file must equal the output.
- The file-format tables (marked ``<!-- fields: NAME -->``) are written by hand. The
  validators are run on real inputs while every table they read is recorded (the
  ``Checks.keys`` calls and the scenario's ``Table.finish`` calls): every field a
  validator accepts must be in a table and every row must be a field it accepts, a row
  whose default is ``required`` must be required, and a default written as a lone
  literal must be the validator's.
- The process configs are documented in their modules' docstrings, which must name every
  field their validators accept.
"""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import re
import tomllib
from collections import defaultdict
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, ClassVar

import pytest

import agents.config
import anicov.cases
import anicov.docs
import anicov.wire.keys
import density.config
import sim_world.config
import tracker.config
from anicov.fields import PROSE, Checks
from anicov.ros2.face import Ros2Face
from anicov.study.config import builtin_studies, load_study, parse_study
from anicov.wire.messages import _Message
from deploy import process_configs
from deploy.scenario import load_scenario, parse_scenario, scenario_names, scenario_path
from deploy.scenario_fields import Table

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"


# -- the generated wire tables -------------------------------------------------------


def test_the_wire_message_tables_are_what_the_generator_makes():
    text = (DOCS / "wire.md").read_text(encoding="utf-8")
    assert anicov.docs.updated(text) == text, "docs/wire.md is out of date: python -m anicov.docs"


def test_a_wire_field_without_a_docstring_entry_cannot_be_generated():
    @dataclasses.dataclass(frozen=True)
    class Probe(_Message):
        """A message.

        Parameters
        ----------
        seq : int
            Sequence number.
        """

        KIND: ClassVar[str] = "probe"
        seq: int
        undocumented: float = 0.0

    with pytest.raises(ValueError, match="undocumented"):
        anicov.docs.message_table(Probe)


def test_every_key_of_the_contract_is_in_the_key_table():
    table = (DOCS / "wire.md").read_text(encoding="utf-8").split("## Messages")[0]
    for name, function in inspect.getmembers(anicov.wire.keys, inspect.isfunction):
        if name.endswith("_key") and "_of_" not in name and not name.startswith("_"):
            template = re.match(r"``([^`]+)``", inspect.getdoc(function)).group(1)
            assert f"| `{template}` |" in table, f"{name}: {template} is not in docs/wire.md"


# -- recording what the validators accept ---------------------------------------------


@dataclasses.dataclass
class Seen:
    """What the validators read: per normalised path, the allowed and required keys."""

    allowed: dict[str, set[str]] = dataclasses.field(default_factory=lambda: defaultdict(set))
    required: dict[str, set[frozenset[str]]] = dataclasses.field(
        default_factory=lambda: defaultdict(set)
    )
    tables: set[str] = dataclasses.field(default_factory=set)  # scenario Table paths


def _normal(path: str) -> str:
    """``events[0]`` -> ``events[]``; ``robots[0].mount (kind 'body')`` -> ``robots[].mount``."""
    return re.sub(r"\[\d+\]", "[]", path.split(" (", 1)[0])


@contextmanager
def recording(monkeypatch: pytest.MonkeyPatch) -> Iterator[Seen]:
    seen = Seen()
    keys, finish = Checks.keys, Table.finish

    def recorded_keys(self, source, path, required=(), optional=()):
        required, optional = tuple(required), tuple(optional)
        seen.allowed[_normal(path)].update(required, optional)
        seen.required[_normal(path)].add(frozenset(required))
        return keys(self, source, path, required, optional)

    def recorded_finish(self):
        path = _normal(self._path)
        seen.allowed[path].update(self._read)
        seen.tables.add(path)
        return finish(self)

    with monkeypatch.context() as patch:
        patch.setattr(Checks, "keys", recorded_keys)
        patch.setattr(Table, "finish", recorded_finish)
        yield seen


def _schema_of(path: str, file_schema: str) -> tuple[str, str]:
    """(schema, name prefix) of a recorded path: sensors and densities are their own."""
    if path in ("sensor", "sensors[]"):
        return "sensor", ""
    if path == "density" or path.startswith("density."):
        rest = path[len("density") :].lstrip(".")
        return "density", f"{rest}." if rest else ""
    return file_schema, f"{path}." if path else ""


@dataclasses.dataclass
class Fields:
    """One schema's accepted field names (dotted, ``[]`` for list items)."""

    all: set[str] = dataclasses.field(default_factory=set)
    tables: set[str] = dataclasses.field(default_factory=set)
    required: dict[str, bool] = dataclasses.field(default_factory=dict)  # where certain

    @property
    def leaves(self) -> set[str]:
        return {
            name for name in self.all if name not in self.tables and f"{name}[]" not in self.tables
        }


def schemas(seen: Seen, file_schema: str) -> dict[str, Fields]:
    result: dict[str, Fields] = defaultdict(Fields)
    for path, allowed in seen.allowed.items():
        schema, prefix = _schema_of(path, file_schema)
        fields = result[schema]
        fields.all.update(prefix + key for key in allowed)
        if path and schema == file_schema:
            fields.tables.add(path)
        elif path and prefix:
            fields.tables.add(prefix.rstrip("."))
        requireds = seen.required.get(path, set())
        if len(requireds) == 1 and path not in seen.tables:  # the same required set each time
            (required,) = requireds
            fields.required.update({prefix + key: key in required for key in allowed})
    return result


# -- the documented tables -------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Row:
    names: tuple[str, ...]
    default: str | None
    where: str


def doc_rows(marker: str) -> dict[str, list[Row]]:
    """Rows of every table that follows ``<!-- {marker}: NAME -->`` in docs/, by NAME.

    A row's names are the back-quoted names of its first cell, prefixed with the part of
    NAME after its first dot (``scenario.agent`` -> ``agent.gain_1_s``).
    """
    found: dict[str, list[Row]] = defaultdict(list)
    for path in sorted(DOCS.glob("*.md")):
        lines = path.read_text(encoding="utf-8").splitlines()
        for number, line in enumerate(lines):
            match = re.fullmatch(rf"<!-- {marker}: (\S+) -->", line.strip())
            if not match:
                continue
            name = match.group(1)
            schema, _, prefix = name.partition(".")
            header = [cell.strip() for cell in lines[number + 1].strip("|").split("|")]
            for row_number in range(number + 3, len(lines)):
                row = lines[row_number]
                if not row.startswith("|"):
                    break
                cells = [cell.strip() for cell in row.strip().strip("|").split("|")]
                names = tuple(
                    f"{prefix}.{n}" if prefix else n for n in re.findall(r"`([^`]+)`", cells[0])
                )
                assert names, f"{path.name}:{row_number + 1}: no `name` in the first cell"
                default = cells[header.index("default")] if "default" in header else None
                found[schema].append(Row(names, default, f"{path.name}:{row_number + 1}"))
    return found


FIELD_ROWS = doc_rows("fields")


def _literal(text: str | None) -> tuple[bool, Any]:
    """(True, value) when ``text`` is one back-quoted TOML literal, e.g. `0.5`, `"fixed"`."""
    match = re.fullmatch(r"`([^`]+)`", text or "")
    if not match:
        return False, None
    try:
        return True, tomllib.loads(f"value = {match.group(1)}")["value"]
    except tomllib.TOMLDecodeError:
        return False, None


def check_schema(schema: str, fields: Fields, resolve: Callable[[str], Any] | None) -> None:
    rows = FIELD_ROWS[schema]
    assert rows, f"no <!-- fields: {schema} --> table in docs/"
    documented = [name for row in rows for name in row.names]
    undocumented = sorted(fields.leaves - set(documented))
    assert not undocumented, f"{schema}: accepted but not in docs/: {undocumented}"
    unknown = sorted(set(documented) - fields.all)
    assert not unknown, f"{schema}: in docs/ but not accepted: {unknown}"
    for row in rows:
        for name in row.names:
            if name in fields.required:
                assert (row.default == "required") == fields.required[name], (
                    f"{row.where}: {name} is {'' if fields.required[name] else 'not '}required"
                )
            is_literal, value = _literal(row.default)
            if is_literal:
                assert resolve is not None, f"{row.where}: {schema} has no defaults to check"
                assert resolve(name) == value, (
                    f"{row.where}: {name} defaults to {resolve(name)!r}, docs say {value!r}"
                )


def _attribute(obj: Any, dotted: str, renames: dict[str, str] | None = None) -> Any:
    for part in dotted.split("."):
        obj = getattr(obj, (renames or {}).get(part, part))
    return obj


# -- cells, studies, sensors and densities ----------------------------------------------

CASE = {
    "region": [[0, 0], [4, 0], [4, 3], [0, 3]],
    "positions": [[1, 1], [3, 2]],
    "sensors": [{"a": 2, "b": 1}, {"a": 1, "b": 1, "c": 1, "theta": 0.5}],
    "density": {
        "kind": "gaussian_mixture",
        "base": 0.1,
        "components": [{"weight": 1, "mean": [2, 1], "cov": [[1, 0], [0, 1]]}],
    },
    "resolution": 0.1,
}
MINIMAL_STUDY = {
    "name": "probe",
    "region": [[0, 0], [4, 0], [4, 3], [0, 3]],
    "density": {"kind": "uniform"},
    "sensor": {"a": 2, "b": 1},
    "agents": {"initial_positions": [[1, 1], [3, 2]]},
    "law": "lloyd",
    "tolerance": 1e-3,
    "max_steps": 10,
}


def test_the_case_file_table_lists_what_anicov_cells_accepts(monkeypatch):
    with recording(monkeypatch) as seen:
        anicov.cases.parse_case(CASE)
        shared = {key: value for key, value in CASE.items() if key not in ("sensors", "resolution")}
        anicov.cases.parse_case({**shared, "sensor": {"a": 2, "b": 1}})
    found = schemas(seen, "cells")
    check_schema("cells", found["cells"], lambda name: getattr(anicov.cases.parse_case(CASE), name))


def test_the_study_file_table_lists_what_anicov_study_accepts(monkeypatch):
    with recording(monkeypatch) as seen:
        for name in builtin_studies():
            load_study(name)
        parse_study(MINIMAL_STUDY)
    found = schemas(seen, "study")
    check_schema("study", found["study"], lambda name: _attribute(parse_study(MINIMAL_STUDY), name))


MOVING_DENSITY = {
    "kind": "gaussian_mixture",
    "base": 0.0,
    "components": [
        {
            "weight": 1.0,
            "mean": [1, 1],
            "cov": [[1, 0], [0, 1]],
            "motion": {"kind": "linear", "velocity_m_s": [0.1, 0.0]},
            "modulation": {
                "kind": "pulse",
                "period_s": 4,
                "width_s": 2,
                "start_s": 1,
                "floor": 0.5,
            },
        },
        {
            "weight": 1.0,
            "cov": [[1, 0], [0, 1]],
            "motion": {
                "kind": "waypoints",
                "points": [[0, 0], [2, 0]],
                "speed_m_s": 1,
                "loop": True,
            },
        },
    ],
}


def test_the_sensor_and_density_tables_list_what_every_file_accepts(monkeypatch):
    with recording(monkeypatch) as seen:
        anicov.cases.parse_case(CASE)
        parse_study(MINIMAL_STUDY)
        for name in builtin_studies():
            load_study(name)
        PROSE.density(MOVING_DENSITY, "density", moving=True)
        for name in scenario_names():
            load_scenario(name)
    found = schemas(seen, "other")
    check_schema(
        "sensor", found["sensor"], lambda name: getattr(PROSE.sensor({"a": 2, "b": 1}), name)
    )
    check_schema("density", found["density"], None)


# -- scenario files --------------------------------------------------------------------

MINIMAL_SCENARIO = """
region = [[0.0, 0.0], [4.0, 0.0], [4.0, 3.0], [0.0, 3.0]]
sensor = { a = 2.0, b = 1.0 }
[robots]
poses = [[1.0, 1.0], [3.0, 2.0]]
[agent]
gain_1_s = 1.0
"""
RANDOM_SCENARIO = """
region = [[0.0, 0.0], [4.0, 0.0], [4.0, 3.0], [0.0, 3.0]]
[random_sensors]
a = [1.0, 2.0]
b = [1.0, 1.5]
[robots]
n = 3
seed = 1
box_m = [[0.5, 0.5], [3.5, 2.5]]
[agent]
gain_1_s = 1.0
[[events]]
at_s = 1.0
action = "stop_tracker"
duration_s = 1.0
[[events]]
at = "converged"
action = "kill"
robot = "bottom"
[[events]]
at_s = 5.0
action = "restart"
robot = 0
[[events]]
at_s = 6.0
action = "hang"
robot = 1
duration_s = 1.0
[chaos]
period_s = 10.0
start_s = 12.0
until_s = 50.0
seed = 3
faults = ["kill", "hang"]
down_s = 4.0
tracker_restarts = 1
tracker_down_s = 2.0
"""


def test_the_scenario_tables_list_what_anicov_run_accepts(monkeypatch):
    with recording(monkeypatch) as seen:
        for name in scenario_names():
            load_scenario(name)
        for text in (MINIMAL_SCENARIO, RANDOM_SCENARIO):
            parse_scenario(text)
    found = schemas(seen, "scenario")
    scenario = parse_scenario(MINIMAL_SCENARIO)

    def default(name: str) -> Any:  # [ros2] is None unless a process speaks ROS 2
        if name.startswith("ros2."):
            return _attribute(Ros2Face(), name.removeprefix("ros2."))
        return _attribute(scenario, name, {"tracker": "camera"})

    check_schema("scenario", found["scenario"], default)


# -- the options of anicov run -----------------------------------------------------------


def test_the_run_options_table_lists_the_options_of_anicov_run():
    from deploy import launcher  # (imports Zenoh: only for this test)

    parser = argparse.ArgumentParser()
    launcher.add_arguments(parser)
    options = set()
    for action in parser._actions:
        if isinstance(action, argparse._HelpAction):
            continue
        long = [o for o in action.option_strings if o.startswith("--")]
        options.add(long[0] if long else action.metavar or action.dest)
    rows = doc_rows("options")["run"]
    assert {row.names[0].split()[0] for row in rows} == options


# -- process configs: documented in their modules' docstrings ---------------------------

PROCESS_MODULES = {
    "agent": agents.config,
    "world": sim_world.config,
    "tracker": tracker.config,
    "density": density.config,
}


def _process_configs() -> Iterator[tuple[str, Callable[[], Any]]]:
    body_mount = scenario_path("experiment-6.2").read_text() + '\n[mount]\nkind = "body"\n'
    scenarios = [load_scenario(name) for name in scenario_names()]
    scenarios.append(parse_scenario(body_mount))
    for scenario in scenarios:
        world = process_configs.world_config(scenario)
        tracker_config = process_configs.tracker_config(scenario)
        yield "world", lambda world=world: sim_world.config.world_config_from_dict(world)
        yield "tracker", lambda c=tracker_config: tracker.config.tracker_config_from_dict(c)
        if scenario.density_moves:
            config = process_configs.density_config(scenario)
            yield "density", lambda c=config: density.config.density_config_from_dict(c)
        for robot in range(min(scenario.n, 2)):
            config = process_configs.agent_config(scenario, robot, "probe")
            yield "agent", lambda c=config: agents.config.parse_agent_config(c)


def test_the_process_config_docstrings_name_every_field_their_validators_accept(monkeypatch):
    accepted: dict[str, set[str]] = defaultdict(set)
    for process, validate in _process_configs():
        with recording(monkeypatch) as seen:
            validate()
        for keys in seen.allowed.values():
            accepted[process].update(keys)
    assert set(accepted) == set(PROCESS_MODULES)
    for process, module in PROCESS_MODULES.items():
        doc = module.__doc__
        missing = sorted(key for key in accepted[process] if f'"{key}"' not in doc)
        assert not missing, f"{module.__name__}: its docstring does not name {missing}"


def test_the_world_config_docstring_gives_the_defaults_of_the_validator():
    for line in sim_world.config.__doc__.splitlines():
        match = re.search(r'"(\w+)": [^/]*//.*\bdefault ([-\d.]+)', line)
        if match:
            name, default = match.groups()
            assert sim_world.config._DEFAULTS[name] == float(default), line
