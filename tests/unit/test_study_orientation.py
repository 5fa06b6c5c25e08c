"""Orientation as a study variable: the alternating Lloyd law, Euler descent in theta, the
quadtree for unequal metrics, the comparison mode, and the paper's results unchanged."""

from __future__ import annotations

import argparse
import json
import math

import numpy as np
import pytest

from anicov.geometry import ConvexRegion, Sensor, UniformDensity, general_partition, partition
from anicov.geometry.orientation import optimal_orientation, orientation_gradient
from anicov.study import cli
from anicov.study.config import load_study, parse_study, parse_study_text
from anicov.study.runner import (
    initial_positions,
    law_of,
    problem_of,
    results_document,
    run_study,
)
from anicov.study.simulate import Law, Problem, second_about, simulate

BOX = ConvexRegion.rectangle(2.0, 1.5)
HETERO = (Sensor(2.0, 1.0, 1.0, 0.3), Sensor(1.5, 1.0, 1.0, -0.9), Sensor(1.0, 2.0, 1.0, 1.2))
START = np.array([[0.3, 0.3], [0.7, 0.4], [0.4, 0.8]])
COARSE = 2.0 / 40  # finest quadtree box side: coarse, so the tests stay fast


def test_second_moment_moves_to_a_new_point_exactly():
    sensor = Sensor(3.0, 1.0, 1.0, 0.4)
    cells = partition(sensor, BOX, START, UniformDensity())
    about_p = UniformDensity().moments(cells.soup, origins=START)
    new = START + np.array([[0.1, -0.05], [0.0, 0.2], [-0.1, 0.1]])
    direct = UniformDensity().moments(cells.soup, origins=new).second
    moved = second_about(about_p.second, about_p.mass, cells.centroids, START, new)
    np.testing.assert_allclose(moved, direct, atol=1e-13)


def test_unequal_sensors_use_the_certified_quadtree():
    problem = Problem(BOX, UniformDensity(), sensors=HETERO, resolution=COARSE)
    snapshot = problem.evaluate(START)
    reference = general_partition(list(HETERO), BOX, START, UniformDensity(), COARSE)
    assert snapshot.method == "quadtree"
    assert snapshot.total_cost == reference.total_cost
    np.testing.assert_array_equal(snapshot.cost_error, reference.cost_error)
    assert snapshot.cost_bound == pytest.approx(float(np.sum(reference.cost_error)))
    np.testing.assert_array_equal(snapshot.second, reference.second)
    assert snapshot.mass.sum() == pytest.approx(BOX.area, rel=1e-12)


def test_alternating_lloyd_never_increases_h_within_the_stated_bounds():
    problem = Problem(BOX, UniformDensity(), sensors=HETERO, resolution=COARSE)
    run = simulate(problem, START, Law("lloyd", orientation="optimise"), 1e-4, 25)
    assert run.method == "quadtree" and run.orientations.shape == (run.steps + 1, 3)
    rise = np.diff(run.costs)
    assert np.all(rise <= run.cost_bounds[1:] + 1e-12 * run.costs[0]), rise.max()
    assert run.monotone
    assert np.all(run.cost_bounds > 0)
    assert run.final_cost < 0.5 * run.costs[0]
    # the first turn is to the best orientation for the first cell about its centroid
    first = problem.evaluate(START, HETERO)
    about_c = second_about(first.second, first.mass, first.centroids, START, first.centroids)
    expected = [optimal_orientation(s, m) for s, m in zip(HETERO, about_c, strict=True)]
    np.testing.assert_allclose(run.orientations[1], expected, atol=1e-15)
    np.testing.assert_array_equal(run.positions[1], first.centroids)
    # the sensors really turned, and turning beats holding them from the same start
    assert np.max(np.abs(run.final_orientations - run.initial_orientations)) > 0.1
    held = simulate(problem, START, Law("lloyd"), 1e-4, 25)
    assert held.orientations is None
    np.testing.assert_array_equal(held.final_orientations, [s.theta for s in HETERO])
    assert run.final_cost < held.final_cost


def test_euler_with_orientation_optimised_decreases_h():
    sensor = Sensor(3.0, 1.0, 1.0, 0.0)
    problem = Problem(BOX, UniformDensity(), sensor=sensor, resolution=COARSE)
    law = Law("euler", 1.0, 0.2, "optimise", gain_theta_1_s=0.3)
    run = simulate(problem, START, law, 1e-3, 30)
    # step 0: all sensors equal, so the exact partition, and eq. 20 plus the theta descent
    cells = partition(sensor, BOX, START, UniformDensity())
    second = UniformDensity().moments(cells.soup, origins=START).second
    gradient = [orientation_gradient(sensor, m) for m in second]
    np.testing.assert_allclose(run.orientations[1], -0.2 * 0.3 * np.array(gradient), atol=1e-14)
    np.testing.assert_allclose(
        run.positions[1], START - 0.2 * (START - cells.centroids), atol=1e-14
    )
    assert run.costs[0] == cells.total_cost
    assert run.methods == ("exact", "quadtree")  # the orientations diverge after step 0
    assert np.all(np.diff(run.costs) < 0)
    assert run.monotone and run.final_cost < 0.5 * run.costs[0]
    assert len(set(np.round(run.final_orientations, 6))) > 1


def test_law_arguments_are_checked():
    with pytest.raises(ValueError, match="gain_theta_1_s > 0"):
        Law("euler", 1.0, 0.1, "optimise")
    with pytest.raises(ValueError, match="only used by euler"):
        Law("lloyd", orientation="optimise", gain_theta_1_s=1.0)
    with pytest.raises(ValueError, match="orientation"):
        Law("lloyd", orientation="free")
    problem = Problem(BOX, UniformDensity(), sensor=Sensor(2.0, 1.0))
    with pytest.raises(ValueError, match="resolution"):
        simulate(problem, START, Law("lloyd", orientation="optimise"), 1e-3, 5)


COMPARISON_TOML = """
name = "tiny-orientation"
region = [[0, 0], [2, 0], [2, 1.5], [0, 1.5]]
density = { kind = "uniform" }
sensor = { a = 3, b = 1, theta = 0.0 }
resolution = 0.05
law = "lloyd"
tolerance = 1e-3
max_steps = 15
orientation_comparison = true
common_orientations = 3

[agents]
initial_positions = [[0.3, 0.3], [0.7, 0.4], [0.4, 0.8]]
"""


@pytest.fixture(scope="module")
def comparison():
    return run_study(parse_study_text(COMPARISON_TOML, "tiny.toml"))


def test_comparison_runs_fixed_optimised_and_common_orientations(comparison):
    result = comparison
    labels = [r.label for r in result.runs]
    assert labels == ["fixed", "optimised", "common", "common", "common"]
    fixed, optimised, *common = result.runs
    assert [r.common_theta for r in common] == pytest.approx([0.0, math.pi / 3, 2 * math.pi / 3])
    assert common[0].run is fixed.run  # theta = 0 is the fixed run: not simulated twice
    assert all(r.run.method == "exact" for r in [fixed, *common])
    assert optimised.run.method == "quadtree"
    for r in common:
        np.testing.assert_array_equal(r.run.final_orientations, [r.common_theta] * 3)
    assert result.best_common is min(common, key=lambda r: r.run.final_cost)
    doc = results_document(result)
    verdict = doc["orientation_comparison"]
    assert verdict["fixed"]["final_cost"] == fixed.run.final_cost
    assert verdict["optimised"]["final_cost"] == optimised.run.final_cost
    assert [c["theta"] for c in verdict["common"]] == [r.common_theta for r in common]
    assert verdict["best_common"]["theta"] == result.best_common.common_theta
    finals = {
        "fixed": fixed.run.final_cost,
        "optimised": optimised.run.final_cost,
        "best_common": result.best_common.run.final_cost,
    }
    assert verdict["best"] == min(finals, key=finals.get)
    assert isinstance(verdict["best_is_certain"], bool)


def test_hetero_comparison_has_no_common_runs():
    raw = {
        "name": "h",
        "region": [[0, 0], [2, 0], [2, 1.5], [0, 1.5]],
        "density": {"kind": "uniform"},
        "sensors": [{"a": s.a, "b": s.b, "theta": s.theta} for s in HETERO],
        "resolution": COARSE,
        "law": "lloyd",
        "tolerance": 1e-3,
        "max_steps": 5,
        "orientation_comparison": True,
        "agents": {"initial_positions": START.tolist()},
    }
    result = run_study(parse_study(raw))
    assert [r.label for r in result.runs] == ["fixed", "optimised"]
    assert "common" not in results_document(result)["orientation_comparison"]


def test_results_json_records_method_orientations_and_bounds(tmp_path):
    study = tmp_path / "o.toml"
    study.write_text(COMPARISON_TOML.replace("common_orientations = 3", "common_orientations = 2"))
    parser = argparse.ArgumentParser()
    cli.add_arguments(parser)
    out = tmp_path / "out"
    assert (
        cli.run(parser.parse_args([str(study), "--out", str(out), "--no-progress", "--no-figures"]))
        == 0
    )
    doc = json.loads((out / "results.json").read_text())
    assert doc["study"]["orientation_comparison"] is True
    assert doc["study"]["common_orientations"] == 2
    fixed, optimised = doc["runs"][:2]
    assert fixed["method"] == "exact" and optimised["method"] == "quadtree"
    assert (fixed["orientation"], optimised["orientation"]) == ("fixed", "optimise")
    assert fixed["initial_orientations"] == fixed["final_orientations"] == [0.0] * 3
    assert optimised["initial_orientations"] == [0.0] * 3
    assert optimised["final_orientations"] != [0.0] * 3
    assert fixed["final_cost_error_bound"] == 0.0 and fixed["final_cell_cost_error_max"] == 0.0
    assert 0 < optimised["final_cell_cost_error_max"] <= optimised["final_cost_error_bound"]
    assert optimised["final_cost_error_bound"] == optimised["cost_error_bounds"][-1]
    assert len(optimised["cost_error_bounds"]) == len(optimised["costs"])
    assert len(optimised["orientation_trajectory"]) == optimised["steps"] + 1
    assert optimised["cost_monotone"] is True
    assert doc["orientation_comparison"]["best"] in ("fixed", "optimised", "best_common")


def test_orientation_figures_are_written(comparison, tmp_path, monkeypatch):
    from anicov.study import figures

    monkeypatch.setattr(figures, "DPI", 60)  # the same drawing, a smaller raster: faster
    monkeypatch.setattr(figures, "PLOT_PIXELS", 120)
    for plot, name in (
        (figures.plot_orientation_cost, "orientation_cost"),
        (figures.plot_orientation_partitions, "orientation_partitions"),
        (figures.plot_common_orientations, "orientation_common"),
    ):
        data = plot(comparison, tmp_path / f"{name}.png").read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000, name


def _steps(name: str, n: int, steps: int):
    config = load_study(name)
    start, _ = initial_positions(config, n)
    return simulate(problem_of(config), start, law_of(config), config.tolerance, steps)


def test_paper_results_are_unchanged():
    # Values from the exact partition before orientation control existed (commit 1e2438f).
    run = _steps("paper-5.1", 4, 60)
    assert run.method == "exact" and run.cost_bounds is None and run.orientations is None
    assert run.costs[[0, 10, 60]].tolist() == pytest.approx(
        [87.41536713754351, 24.935303952638677, 7.3736590022300135], rel=1e-13
    )
    np.testing.assert_allclose(
        run.final_positions,
        [
            [0.6594195507022895, 0.9184351666347146],
            [3.939774491234831, 1.9967517458613202],
            [0.6583167729746893, 2.9581464918284825],
            [2.1006919395801633, 1.9987904709968467],
        ],
        rtol=1e-13,
    )
    run = _steps("paper-5.2", 5, 3000)
    assert run.steps == 52 and run.final_cost == pytest.approx(183.01221325145985, rel=1e-13)
    np.testing.assert_allclose(
        run.final_positions[:2],
        [[2.2001128145891014, 2.176781988878561], [7.184608358029391, 8.43164058214453]],
        rtol=1e-13,
    )
    run = _steps("paper-5.2", 60, 15)
    assert run.final_cost == pytest.approx(17.587455699362696, rel=1e-13)
    np.testing.assert_allclose(
        run.final_positions[:2],
        [[0.6001512412262925, 6.3605735424138015], [7.183152467301147, 1.4496488845062594]],
        rtol=1e-13,
    )
