"""Study TOML validation: the built-in studies, and one clear error per kind of bad field."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from anicov.fields import InputError
from anicov.study.config import builtin_studies, load_study, parse_study, parse_study_text

SINGLE = {
    "name": "tiny",
    "region": [[0, 0], [2, 0], [2, 1], [0, 1]],
    "density": {"kind": "uniform"},
    "sensor": {"a": 2, "b": 1, "c": 1, "theta": -math.pi / 2},
    "law": "euler",
    "gain": 1.0,
    "dt_s": 0.5,
    "tolerance": 1e-6,
    "max_steps": 100,
    "agents": {"initial_positions": [[0.2, 0.2], [0.4, 0.3]]},
}
HETERO = {
    "name": "tiny-hetero",
    "region": [[0, 0], [2, 0], [2, 1], [0, 1]],
    "density": {"kind": "uniform"},
    "sensors": [{"a": 2, "b": 1}, {"a": 1, "b": 2, "theta": 0.5}],
    "law": "lloyd",
    "tolerance": 1e-4,
    "max_steps": 50,
    "agents": {"initial_positions": [[0.2, 0.2], [0.4, 0.3]]},
}
SWEEP = {
    "name": "tiny-sweep",
    "region": [[0, 0], [2, 0], [2, 2], [0, 2]],
    "density": {"kind": "uniform"},
    "sensor": {"a": 2, "b": 1},
    "law": "lloyd",
    "tolerance": 1e-4,
    "max_steps": 100,
    "sweep": [2, 3],
    "agents": {"seed": 7, "start_box": [[0.5, 0.5], [1.5, 1.5]]},
}


def edit(base: dict, path: str, value=...) -> dict:
    """A copy of ``base`` with ``path`` ("agents.seed") set, or removed if value is ...."""
    out = copy.deepcopy(base)
    *parents, last = path.split(".")
    node = out
    for key in parents:
        node = node[key]
    if value is ...:
        del node[last]
    else:
        node[last] = value
    return out


def test_builtin_studies_listed():
    assert {"paper-5.1", "paper-5.2", "remark-4", "remark-4-hetero"} <= set(builtin_studies())


def test_remark_4_is_the_paper_51_set_up_from_theta_0():
    paper, remark = load_study("paper-5.1"), load_study("remark-4")
    s = remark.sensor
    assert (s.a, s.b, s.c, s.theta) == (3.0, 1.0, 1.0, 0.0)
    assert remark.region.bounds == paper.region.bounds
    np.testing.assert_array_equal(remark.agents.initial_positions, paper.agents.initial_positions)
    assert (remark.law, remark.gain, remark.dt_s) == (paper.law, paper.gain, paper.dt_s)
    assert (remark.tolerance, remark.max_steps) == (paper.tolerance, paper.max_steps)
    assert remark.orientation_comparison and remark.common_orientations == 12
    assert remark.gain_theta_1_s == 0.2
    hetero = load_study("remark-4-hetero")
    assert hetero.agents.n == 6 and len({(s.a, s.b, s.theta) for s in hetero.sensors}) == 6
    assert hetero.law == "lloyd" and hetero.orientation_comparison


def test_paper_51_matches_the_paper():
    config = load_study("paper-5.1")
    assert config.name == "paper-5.1"
    s = config.sensor
    assert (s.a, s.b, s.c) == (3.0, 1.0, 1.0)
    assert s.theta == pytest.approx(-math.pi / 2, abs=1e-15)
    assert config.region.area == pytest.approx(20.0)
    assert config.law == "euler" and config.gain == 1.0 and config.dt_s == 0.1
    assert config.tolerance == 1e-6 and config.max_steps == 2000
    assert config.isotropic_comparison is True
    start = config.agents.initial_positions
    assert start.shape == (4, 2)
    assert np.all((start >= 0.2) & (start <= 1.2))
    assert config.agent_counts == (4,)


def test_paper_52_matches_the_paper():
    config = load_study("paper-5.2")
    s = config.sensor
    assert (s.a, s.b, s.c) == (2.0, 1.0, 1.0)
    assert s.theta == pytest.approx(-math.pi / 6, abs=1e-15)
    assert config.region.bounds == (0.0, 0.0, 10.0, 10.0)
    assert config.sweep == tuple(range(5, 61, 5))
    box = config.agents.start_box
    np.testing.assert_allclose(box[1] - box[0], [3.5, 3.5])
    np.testing.assert_allclose(box.mean(axis=0), [5.0, 5.0])
    assert config.law == "lloyd" and config.gain is None


TURNING = edit(edit(SINGLE, "orientation", "optimise"), "gain_theta_1_s", 0.2)
COMPARISON = edit(edit(SINGLE, "orientation_comparison", True), "gain_theta_1_s", 0.2)


def test_round_trip_through_to_dict():
    for raw in (
        SINGLE,
        SWEEP,
        HETERO,
        TURNING,
        COMPARISON,
        edit(HETERO, "orientation_comparison", True),
        edit(edit(COMPARISON, "common_orientations", 4), "tolerance_theta_rad", 1e-3),
    ):
        config = parse_study(raw)
        again = parse_study(config.to_dict())
        assert again.to_dict() == config.to_dict()
    assert parse_study(SWEEP).to_dict()["agents"] == {
        "seed": 7,
        "start_box": [[0.5, 0.5], [1.5, 1.5]],
    }


def test_defaults():
    config = parse_study(SWEEP)
    assert config.sensor.c == 1.0 and config.sensor.theta == 0.0
    assert config.isotropic_comparison is False
    general = parse_study(
        edit(edit(SINGLE, "sensor"), "sensors", [{"a": 1, "b": 1}, {"a": 2, "b": 1, "theta": 0.5}])
    )
    assert general.sensor is None and len(general.sensors) == 2
    assert general.resolution == pytest.approx(2 / 250)


def test_orientation_defaults():
    fixed = parse_study(SINGLE)
    assert fixed.orientation == "fixed" and not fixed.orientation_comparison
    assert fixed.gain_theta_1_s is None and fixed.tolerance_theta_rad is None
    assert fixed.common_orientations is None and fixed.resolution is None
    assert not fixed.turning
    turning = parse_study(TURNING)
    assert turning.orientation == "optimise" and turning.turning
    assert turning.gain_theta_1_s == 0.2
    # a shared sensor whose orientations diverge needs the quadtree: default resolution
    assert turning.resolution == pytest.approx(2 / 250)
    assert turning.tolerance_theta_rad == pytest.approx(1e-6 / math.sqrt(5))
    assert parse_study(edit(TURNING, "resolution", 0.05)).resolution == 0.05
    comparison = parse_study(COMPARISON)
    assert comparison.orientation_comparison and comparison.common_orientations == 12
    assert parse_study(edit(COMPARISON, "common_orientations", 3)).common_orientations == 3
    hetero = parse_study(edit(HETERO, "orientation_comparison", True))
    assert hetero.common_orientations is None and hetero.gain_theta_1_s is None
    lloyd = parse_study(edit(HETERO, "orientation", "optimise"))
    assert lloyd.gain_theta_1_s is None and lloyd.turning
    optimised_sweep = parse_study(edit(SWEEP, "orientation", "optimise"))
    assert optimised_sweep.resolution == pytest.approx(2 / 250)


BAD = [
    (edit(SINGLE, "name"), "name: required field is missing"),
    (edit(SINGLE, "name", "a b/c"), "name: expected letters, digits"),
    (edit(SINGLE, "name", 3), "name: expected a string"),
    (edit(SINGLE, "colour", "red"), "colour: unknown field"),
    (
        edit(SINGLE, "region", [[0, 0], [2, 0], [1, 0.2], [2, 1], [0, 1]]),
        "region: the polygon is not convex",
    ),
    (edit(SINGLE, "region", [[0, 0], [2, "x"], [2, 1]]), "region[1][1]: expected a number"),
    (edit(SINGLE, "density.kind", "normal"), "density.kind: expected one of"),
    (edit(SINGLE, "density", {"kind": "uniform", "base": 1}), "density.base: unknown field"),
    (edit(SINGLE, "sensor.a", 0), "sensor.a: expected a number > 0"),
    (edit(SINGLE, "sensor.theta", "-pi/2"), "sensor.theta: expected a number"),
    (edit(SINGLE, "sensor.theta", math.inf), "sensor.theta: expected a finite number"),
    (edit(SINGLE, "sensors", [{"a": 1, "b": 1}] * 2), "sensor: expected exactly one of"),
    (
        edit(edit(SINGLE, "sensor"), "sensors", [{"a": 1, "b": 1}]),
        "sensors: expected one per agent (2)",
    ),
    (edit(SINGLE, "resolution", 0.01), "resolution: only used with 'sensors'"),
    (edit(SINGLE, "law", "newton"), "law: expected one of 'lloyd', 'euler'"),
    (edit(SINGLE, "dt_s"), "dt_s: required field is missing"),
    (edit(SINGLE, "gain", -1.0), "gain: expected a number > 0"),
    (edit(SINGLE, "dt_s", 2.0), "dt_s: expected gain * dt_s <= 1"),
    (edit(SWEEP, "gain", 1.0), 'gain: only used with law = "euler"'),
    (edit(SINGLE, "tolerance", 0), "tolerance: expected a number > 0"),
    (edit(SINGLE, "max_steps", 10.0), "max_steps: expected an integer"),
    (edit(SINGLE, "max_steps", 0), "max_steps: expected an integer >= 1"),
    (edit(SINGLE, "isotropic_comparison", "yes"), "isotropic_comparison: expected true or"),
    (edit(SINGLE, "agents", [1]), "agents: expected a table"),
    (edit(SINGLE, "agents.count", 2), "agents.count: unknown field"),
    (
        edit(SINGLE, "agents.initial_positions", [[0.2, 0.2], [3, 0.5]]),
        "agents.initial_positions[1]: expected a point inside the region",
    ),
    (
        edit(SINGLE, "agents.initial_positions", [[0.2, 0.2], [0.2, 0.2]]),
        "agents.initial_positions[1]: expected distinct positions",
    ),
    (edit(SINGLE, "agents.n", 3), "agents.n: expected 2 (the number of initial_positions)"),
    (edit(SINGLE, "agents.seed", 1), "agents.seed: only used with 'start_box'"),
    (edit(SWEEP, "agents.initial_positions", [[1, 1]]), "agents.start_box: expected exactly"),
    (edit(SWEEP, "agents.start_box"), "agents.start_box: expected exactly one of"),
    (edit(SWEEP, "agents.seed"), "agents.seed: required field is missing"),
    (edit(SWEEP, "agents.seed", -1), "agents.seed: expected an integer >= 0"),
    (
        edit(SWEEP, "agents.start_box", [[0.5, 0.5], [2.5, 1.5]]),
        "agents.start_box: expected a box inside the region",
    ),
    (
        edit(SWEEP, "agents.start_box", [[1.5, 0.5], [0.5, 1.5]]),
        "agents.start_box: expected xmin < xmax",
    ),
    (edit(SWEEP, "agents.start_box", [[0.5, 0.5]]), "agents.start_box: expected a list of at"),
    (edit(SWEEP, "agents.n", 4), "agents.n: not used with 'sweep'"),
    (edit(edit(SWEEP, "sweep"), "agents.seed", 7), "agents.n: required field is missing"),
    (edit(SWEEP, "sweep", [2, 2]), "sweep: expected distinct numbers"),
    (edit(SWEEP, "sweep", [2, 0]), "sweep[1]: expected an integer >= 1"),
    (edit(SWEEP, "sweep", []), "sweep: expected a list of at least 1"),
    (
        edit(edit(SWEEP, "sensor"), "sensors", [{"a": 1, "b": 1}] * 2),
        "sensors: one sensor per agent cannot go with 'sweep'",
    ),
    # orientation as a study variable
    (edit(SINGLE, "orientation", "free"), "orientation: expected one of 'fixed', 'optimise'"),
    (edit(SINGLE, "orientation", True), "orientation: expected a string"),
    (
        edit(SINGLE, "orientation", "optimise"),
        'gain_theta_1_s: required field is missing (law = "euler" with orientation = "optimise"',
    ),
    (
        edit(SINGLE, "orientation_comparison", True),
        "gain_theta_1_s: required field is "
        'missing (law = "euler" with orientation_comparison = true',
    ),
    (
        edit(SINGLE, "gain_theta_1_s", 0.2),
        'gain_theta_1_s: only used with orientation = "optimise" or orientation_comparison = true',
    ),
    (edit(HETERO, "gain_theta_1_s", 0.2), 'gain_theta_1_s: only used with law = "euler"'),
    (
        edit(edit(HETERO, "orientation", "optimise"), "gain_theta_1_s", 0.2),
        'gain_theta_1_s: only used with law = "euler"',
    ),
    (edit(TURNING, "gain_theta_1_s", 0), "gain_theta_1_s: expected a number > 0"),
    (edit(TURNING, "gain_theta_1_s", "fast"), "gain_theta_1_s: expected a number"),
    (edit(TURNING, "resolution", -1), "resolution: expected a number > 0"),
    (
        edit(SINGLE, "tolerance_theta_rad", 1e-3),
        'tolerance_theta_rad: only used with orientation = "optimise"',
    ),
    (edit(TURNING, "tolerance_theta_rad", 0), "tolerance_theta_rad: expected a number > 0"),
    (edit(SINGLE, "orientation_comparison", "yes"), "orientation_comparison: expected true or"),
    (
        edit(COMPARISON, "orientation", "fixed"),
        "orientation: not used with orientation_comparison = true",
    ),
    (
        edit(edit(SWEEP, "orientation_comparison", True), "agents.seed", 7),
        "orientation_comparison: cannot go with 'sweep'",
    ),
    (
        edit(SINGLE, "common_orientations", 12),
        "common_orientations: only used with orientation_comparison = true",
    ),
    (
        edit(edit(HETERO, "orientation_comparison", True), "common_orientations", 12),
        "common_orientations: only used with a shared 'sensor'",
    ),
    (edit(COMPARISON, "common_orientations", 0), "common_orientations: expected an integer >= 1"),
    (edit(COMPARISON, "common_orientations", 2.0), "common_orientations: expected an integer"),
    (
        edit(COMPARISON, "common_orientations", 1000),
        "common_orientations: expected an integer <= 360",
    ),
]


@pytest.mark.parametrize(
    ("data", "message"), BAD, ids=[f"{i}-{m.split(':')[0]}" for i, (_, m) in enumerate(BAD)]
)
def test_bad_field_is_named(data, message):
    with pytest.raises(InputError) as info:
        parse_study(data)
    assert str(info.value).startswith(message), str(info.value)


def test_bad_toml_and_unknown_study(tmp_path):
    with pytest.raises(InputError, match=r"^broken\.toml: not valid TOML"):
        parse_study_text("name = ", "broken.toml")
    with pytest.raises(InputError, match="^study: expected a built-in study"):
        load_study("paper-9.9")
    with pytest.raises(InputError, match="^study: cannot read"):
        load_study(tmp_path / "missing.toml")


def test_toml_file_loads(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(
        'name = "t"\nregion = [[0, 0], [1, 0], [0, 1]]\n'
        'density = {kind = "uniform", value = 2}\nsensor = {a = 1, b = 1}\n'
        'law = "lloyd"\ntolerance = 1e-3\nmax_steps = 5\n'
        "[agents]\ninitial_positions = [[0.1, 0.1], [0.2, 0.5]]\n"
    )
    config = load_study(path)
    assert config.density.value == 2.0
    assert config.agents.n == 2
