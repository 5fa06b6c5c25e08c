"""``anicov cells``: exact and grid paths with known answers, and field-naming errors."""

from __future__ import annotations

import copy
import json
import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from anicov.cases import cells_from_text, compute, decode_json, parse_case
from anicov.fields import InputError

# 4 x 2 rectangle, two agents on the midline. With a = 2, b = 1, theta = 0 the solution
# space is z = (x / 2, y); the bisector of z = (0.5, 1) and (1.5, 1) is x = 2, so each
# cell is a 2 x 2 square with mass 4, centroid at its middle and cost
# int ((x - 1) / 2)^2 + (y - 1)^2 = 4 (1/12 + 1/3) = 5/3.
BASE = {
    "region": [[0, 0], [4, 0], [4, 2], [0, 2]],
    "sensor": {"a": 2, "b": 1, "c": 1, "theta": 0.0},
    "positions": [[1, 1], [3, 1]],
    "density": {"kind": "uniform"},
}
CELL_COST = 5.0 / 3.0


def case(**changes) -> dict:
    out = copy.deepcopy(BASE)
    for key, value in changes.items():
        if value is None:
            out.pop(key, None)
        else:
            out[key] = value
    return out


def test_exact_two_squares():
    result = compute(parse_case(case()))
    assert result["method"] == "exact"
    assert len(result["agents"]) == 2
    for agent, centre in zip(result["agents"], ([1, 1], [3, 1]), strict=True):
        assert agent["mass"] == pytest.approx(4.0, rel=1e-12)
        assert agent["centroid"] == pytest.approx(centre, abs=1e-12)
        assert agent["cost"] == pytest.approx(CELL_COST, rel=1e-12)
        xs = sorted({round(x, 9) for x, _ in agent["cell"]})
        assert xs == ([0.0, 2.0] if centre[0] == 1 else [2.0, 4.0])
    assert result["total_cost"] == pytest.approx(2 * CELL_COST, rel=1e-12)


def test_uniform_value_scales_mass_and_cost():
    result = compute(parse_case(case(density={"kind": "uniform", "value": 2.5})))
    assert result["agents"][0]["mass"] == pytest.approx(10.0)
    assert result["total_cost"] == pytest.approx(5 * CELL_COST)


def test_equal_sensors_list_uses_exact_method():
    sensors = [BASE["sensor"], dict(BASE["sensor"])]
    result = compute(parse_case(case(sensor=None, sensors=sensors, resolution=0.1)))
    assert result["method"] == "exact"
    assert result["total_cost"] == pytest.approx(2 * CELL_COST)


def test_grid_method_within_its_error_bounds():
    # theta = 0 and theta = pi give the same metric L but unequal sensors: the general
    # (grid) method runs and must agree with the exact answer within its stated bounds.
    sensors = [{"a": 2, "b": 1, "theta": 0.0}, {"a": 2, "b": 1, "theta": math.pi}]
    result = compute(parse_case(case(sensor=None, sensors=sensors, resolution=0.01)))
    assert result["method"] == "grid"
    assert result["resolution"] == 0.01
    for agent, centre in zip(result["agents"], ([1, 1], [3, 1]), strict=True):
        assert abs(agent["mass"] - 4.0) <= agent["mass_error"]
        assert math.dist(agent["centroid"], centre) <= agent["centroid_error"] + 1e-12
        assert abs(agent["cost"] - CELL_COST) <= agent["cost_error"]
        assert agent["cost"] == pytest.approx(CELL_COST, rel=1e-3)
        assert "cell" not in agent


def test_grid_default_resolution_is_reported():
    sensors = [{"a": 2, "b": 1, "theta": 0.3}, {"a": 1, "b": 1}]
    result = compute(parse_case(case(sensor=None, sensors=sensors)))
    assert result["method"] == "grid"
    assert result["resolution"] == pytest.approx(4e-3)  # 1e-3 of the longest side
    assert sum(a["mass"] for a in result["agents"]) == pytest.approx(8.0, rel=1e-9)


def test_gaussian_mixture_moves_centroid_towards_bump():
    density = {
        "kind": "gaussian_mixture",
        "base": 0.1,
        "components": [{"weight": 1.0, "mean": [0.5, 1.0], "cov": [[0.2, 0.0], [0.0, 0.2]]}],
    }
    result = compute(parse_case(case(density=density)))
    left = result["agents"][0]
    assert left["centroid"][0] < 0.9  # pulled from 1.0 towards the bump at x = 0.5
    assert left["centroid"][1] == pytest.approx(1.0, abs=1e-9)  # symmetric in y
    assert left["mass"] > 4 * 0.1


BAD_CASES = [
    (case(region=None), "region: required field is missing"),
    (case(positions="abc"), "positions: expected a list"),
    (case(positions=[[1, 1], [3]]), "positions[1]: expected [x, y]"),
    (case(positions=[[1, 1], [5, 1]]), "positions[1]: expected a point inside the region"),
    (case(positions=[[1, 1], [1, 1]]), "positions[1]: expected distinct positions"),
    (case(extra=1), "extra: unknown field"),
    (case(region=[[0, 0], [4, 0], [1, 1], [0, 4]]), "region: the polygon is not convex"),
    (case(region=[[0, 0], [4, 0]]), "region: expected a list of at least 3"),
    (case(sensors=[BASE["sensor"]] * 2), "sensor: expected exactly one of"),
    (case(sensor=None), "sensor: expected exactly one of"),
    (case(sensor=None, sensors=[BASE["sensor"]]), "sensors: expected one per position (2)"),
    (case(sensor={"a": -1, "b": 1}), "sensor.a: expected a number > 0"),
    (case(sensor={"a": 2, "b": True}), "sensor.b: expected a number"),
    (case(sensor={"a": 2, "b": 1, "theta": "-pi/2"}), "sensor.theta: expected a number"),
    (case(sensor={"a": 2}), "sensor.b: required field is missing"),
    (
        case(sensor=None, sensors=[{"a": 1, "b": 1}, {"a": 1, "b": 1, "x": 0}]),
        "sensors[1].x: unknown field",
    ),
    (case(resolution=0.01), "resolution: only used with 'sensors'"),
    (
        case(sensor=None, sensors=[{"a": 1, "b": 1}, {"a": 2, "b": 1}], resolution=0),
        "resolution: expected a number > 0",
    ),
    (case(density={"kind": "gauss"}), "density.kind: expected one of 'uniform'"),
    (case(density={}), "density.kind: required field is missing"),
    (case(density={"kind": "uniform", "value": 0}), "density.value: expected a number > 0"),
    (
        case(density={"kind": "gaussian_mixture", "base": 0.1}),
        "density.components: required field is missing",
    ),
    (
        case(
            density={
                "kind": "gaussian_mixture",
                "base": 0.1,
                "components": [{"weight": 1, "mean": [1, 1], "cov": [[1, 0], [0]]}],
            }
        ),
        "density.components[0].cov[1]: expected a row of two numbers",
    ),
    (
        case(
            density={
                "kind": "gaussian_mixture",
                "base": 0.1,
                "components": [{"weight": 1, "mean": [1, 1], "cov": [[1, 2], [2, 1]]}],
            }
        ),
        "density.components[0].cov: expected a positive definite matrix",
    ),
    (
        case(
            density={
                "kind": "gaussian_mixture",
                "base": 0.1,
                "components": [{"weight": -1, "mean": [1, 1], "cov": [[1, 0], [0, 1]]}],
            }
        ),
        "density.components[0].weight: expected a number >= 0",
    ),
    (
        case(
            density={
                "kind": "gaussian_mixture",
                "base": 0,
                "components": [{"weight": 0, "mean": [1, 1], "cov": [[1, 0], [0, 1]]}],
            }
        ),
        "density: base and every weight are 0",
    ),
    ([1, 2], "input: expected a table/object"),
]


@pytest.mark.parametrize(
    ("data", "message"),
    BAD_CASES,
    ids=[m.split(":")[0] + f"-{i}" for i, (_, m) in enumerate(BAD_CASES)],
)
def test_bad_input_names_the_field(data, message):
    with pytest.raises(InputError) as info:
        compute(parse_case(data))
    assert str(info.value).startswith(message), str(info.value)
    assert "\n" not in str(info.value)


def test_not_json_and_duplicate_keys():
    with pytest.raises(InputError, match=r"^input: not valid JSON \(.*line 1, column"):
        decode_json('{"region": ')
    with pytest.raises(InputError, match="^region: the key appears twice"):
        decode_json('{"region": 1, "region": 2}')
    with pytest.raises(InputError, match="^positions: expected a list"):
        cells_from_text(json.dumps(case(positions={"x": 1})))


def _cli(*args, stdin: str | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "deploy.cli", "cells", *args],
        input=stdin,
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_cli_exact_from_file(tmp_path):
    path = tmp_path / "case.json"
    path.write_text(json.dumps(case()))
    done = _cli(str(path))
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    assert out["method"] == "exact"
    assert out["total_cost"] == pytest.approx(2 * CELL_COST, rel=1e-12)
    centroids = np.array([a["centroid"] for a in out["agents"]])
    np.testing.assert_allclose(centroids, [[1, 1], [3, 1]], atol=1e-12)


def test_cli_grid_from_stdin():
    sensors = [{"a": 2, "b": 1, "theta": 0.0}, {"a": 2, "b": 1, "theta": math.pi}]
    done = _cli("-", stdin=json.dumps(case(sensor=None, sensors=sensors, resolution=0.02)))
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    assert out["method"] == "grid" and out["resolution"] == 0.02
    assert out["total_cost"] == pytest.approx(2 * CELL_COST, rel=1e-2)


@pytest.mark.parametrize(
    ("stdin", "message"),
    [
        ("{not json", "anicov cells: input: not valid JSON"),
        (
            json.dumps(
                case(
                    density={
                        "kind": "gaussian_mixture",
                        "base": 0.1,
                        "components": [{"weight": 1, "mean": [1, 1], "cov": "big"}],
                    }
                )
            ),
            "anicov cells: density.components[0].cov: expected a 2x2 list",
        ),
    ],
)
def test_cli_bad_input_exits_2_with_one_line(stdin, message):
    done = _cli("-", stdin=stdin)
    assert done.returncode == 2
    assert done.stdout == ""
    assert done.stderr.startswith(message), done.stderr
    assert done.stderr.count("\n") == 1 and "Traceback" not in done.stderr


def test_cli_missing_file_exits_2(tmp_path):
    done = _cli(str(tmp_path / "nope.json"))
    assert done.returncode == 2
    assert done.stderr.startswith("anicov cells: CASE: cannot read")


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 8),
    a=st.floats(0.3, 4.0),
    b=st.floats(0.3, 4.0),
    theta=st.floats(-3.2, 3.2),
)
def test_cells_tile_the_region(seed, n, a, b, theta):
    # whatever the sensor, the cells partition Q: masses add up to phi * area and the
    # mass-weighted centroids to the region's first moment
    rng = np.random.default_rng(seed)
    positions = rng.uniform([0.05, 0.05], [3.95, 1.95], size=(n, 2)).tolist()
    data = case(
        positions=positions,
        sensor={"a": a, "b": b, "theta": theta},
        density={"kind": "uniform", "value": 0.5},
    )
    result = compute(parse_case(data))
    mass = np.array([agent["mass"] for agent in result["agents"]])
    centroids = np.array([agent["centroid"] for agent in result["agents"]])
    assert mass.sum() == pytest.approx(0.5 * 8.0, rel=1e-9)
    np.testing.assert_allclose(mass @ centroids, 0.5 * 8.0 * np.array([2.0, 1.0]), rtol=1e-9)
    assert result["total_cost"] == pytest.approx(sum(a["cost"] for a in result["agents"]))
