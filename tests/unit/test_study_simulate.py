"""The pure simulation: monotone cost, convergence to a centroidal configuration, seeds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from anicov.geometry import ConvexRegion, Sensor, UniformDensity, partition, settling_step
from anicov.study.simulate import Law, Problem, derive_seed, random_start, simulate

STRIP = ConvexRegion.rectangle(4.0, 1.0)
ROUND = Sensor(1.0, 1.0)


def test_lloyd_two_agents_reach_the_known_centroidal_configuration():
    # In a 4 x 1 strip two isotropic agents end at (1, .5) and (3, .5): cost
    # 2 * int over 2 x 1 of |q - c|^2 = 2 * 2 * (4 + 1) / 12.
    problem = Problem(STRIP, UniformDensity(), sensor=ROUND)
    run = simulate(problem, [[0.5, 0.5], [1.0, 0.5]], Law("lloyd"), 1e-10, 500)
    assert run.converged
    # one Lloyd step lands exactly on the centroids of the start's cells
    first = partition(ROUND, STRIP, [[0.5, 0.5], [1.0, 0.5]], UniformDensity())
    np.testing.assert_allclose(run.positions[1], first.centroids, atol=1e-14)
    np.testing.assert_allclose(run.positions[1], [[0.375, 0.5], [2.375, 0.5]], atol=1e-12)
    assert run.costs[0] == pytest.approx(first.total_cost, rel=1e-14)
    np.testing.assert_allclose(np.sort(run.final_positions[:, 0]), [1.0, 3.0], atol=1e-8)
    np.testing.assert_allclose(run.final_positions[:, 1], [0.5, 0.5], atol=1e-12)
    assert run.final_cost == pytest.approx(2 * 2 * 5 / 12, rel=1e-9)
    assert run.centroid_gap < 1e-8
    assert run.monotone
    assert run.costs.shape == (run.steps + 1,)
    assert run.positions.shape == (run.steps + 1, 2, 2)


def test_lloyd_cost_is_monotone_and_ends_centroidal_anisotropic():
    sensor = Sensor(3.0, 1.0, 1.0, -math.pi / 2)
    region = ConvexRegion.rectangle(5.0, 4.0)
    problem = Problem(region, UniformDensity(), sensor=sensor)
    start = [[0.3, 0.25], [1.1, 0.35], [0.45, 0.9], [0.95, 0.75]]
    run = simulate(problem, start, Law("lloyd"), 1e-7, 3000)
    assert run.converged
    assert np.all(np.diff(run.costs) <= 1e-12 * run.costs[0])
    assert run.costs[-1] < 0.2 * run.costs[0]
    # the final configuration is centroidal: p_i = C_i of its own anisotropic cell
    cells = partition(sensor, region, run.final_positions, UniformDensity())
    assert np.max(np.linalg.norm(cells.centroids - run.final_positions, axis=1)) < 1e-6
    assert run.centroid_gap < 1e-6
    assert run.min_distance > 0.1
    assert run.settling_step == settling_step(run.costs)


def test_euler_tracks_eq_20_and_stays_in_the_region():
    problem = Problem(STRIP, UniformDensity(), sensor=ROUND)
    law = Law("euler", gain=2.0, dt_s=0.1)
    start = np.array([[0.5, 0.5], [1.0, 0.5]])
    run = simulate(problem, start, law, 1e-9, 2000)
    first = partition(ROUND, STRIP, start, UniformDensity())
    expected = start - 0.2 * (start - first.centroids)
    np.testing.assert_allclose(run.positions[1], expected, atol=1e-14)
    assert run.converged and run.monotone
    np.testing.assert_allclose(np.sort(run.final_positions[:, 0]), [1.0, 3.0], atol=1e-6)
    assert np.all(STRIP.contains(run.positions.reshape(-1, 2)))


def test_stops_at_max_steps_without_converging():
    problem = Problem(STRIP, UniformDensity(), sensor=ROUND)
    run = simulate(problem, [[0.5, 0.5], [1.0, 0.5]], Law("lloyd"), 1e-12, 3)
    assert run.steps == 3 and not run.converged
    assert len(run.costs) == 4


def test_progress_callback_sees_every_step():
    seen = []
    problem = Problem(STRIP, UniformDensity(), sensor=ROUND)
    run = simulate(
        problem,
        [[0.5, 0.5], [1.0, 0.5]],
        Law("lloyd"),
        1e-6,
        200,
        on_step=lambda step, cost: seen.append((step, cost)),
    )
    assert [s for s, _ in seen] == list(range(1, run.steps + 1))
    assert [c for _, c in seen] == pytest.approx(run.costs[:-1].tolist())


def test_seeded_runs_are_deterministic_and_seeds_depend_on_n():
    box = [[1.0, 1.0], [3.0, 3.0]]
    region = ConvexRegion.rectangle(4.0, 4.0)
    problem = Problem(region, UniformDensity(), sensor=Sensor(2.0, 1.0, 1.0, -math.pi / 6))
    runs = []
    for _ in range(2):
        start = random_start(np.random.default_rng(derive_seed(11, 6)), box, 6)
        runs.append(simulate(problem, start, Law("lloyd"), 1e-5, 300))
    np.testing.assert_array_equal(runs[0].positions, runs[1].positions)
    np.testing.assert_array_equal(runs[0].costs, runs[1].costs)
    assert derive_seed(11, 6) == derive_seed(11, 6)
    assert len({derive_seed(11, n) for n in range(1, 50)}) == 49
    assert derive_seed(11, 6) != derive_seed(12, 6)
    start = random_start(np.random.default_rng(0), box, 50)
    assert np.all((start >= 1.0) & (start <= 3.0))


def test_general_sensors_use_the_quadtree_and_agree_with_exact():
    # theta = 0 and pi: the same metric, unequal sensors -> the quadtree path, which is
    # exact for equal metrics (straight bisectors), so it agrees to round-off.
    sensors = (Sensor(2.0, 1.0, 1.0, 0.0), Sensor(2.0, 1.0, 1.0, math.pi))
    general = Problem(STRIP, UniformDensity(), sensors=sensors, resolution=0.05)
    exact = Problem(STRIP, UniformDensity(), sensor=sensors[0])
    assert not general.exact and exact.exact
    start = [[0.5, 0.5], [1.0, 0.5]]
    a = simulate(general, start, Law("lloyd"), 1e-6, 300)
    b = simulate(exact, start, Law("lloyd"), 1e-6, 300)
    assert a.method == "quadtree" and b.method == "exact"
    np.testing.assert_allclose(a.final_positions, b.final_positions, atol=1e-9)
    assert a.final_cost == pytest.approx(b.final_cost, rel=1e-9)
    assert a.final_cost_bound < 1e-12 and b.final_cost_bound == 0.0


def test_equal_sensors_list_is_exact():
    problem = Problem(STRIP, UniformDensity(), sensors=(ROUND, Sensor(1.0, 1.0)))
    assert problem.exact and problem.sensor == ROUND


def test_bad_arguments():
    problem = Problem(STRIP, UniformDensity(), sensor=ROUND)
    with pytest.raises(ValueError, match="tolerance"):
        simulate(problem, [[1, 0.5]], Law("lloyd"), 0.0, 10)
    with pytest.raises(ValueError, match="law"):
        Law("newton")
    with pytest.raises(ValueError, match="problem"):
        Problem(STRIP, UniformDensity())
