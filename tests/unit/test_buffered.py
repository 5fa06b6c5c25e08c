"""Buffered cells (anicov.geometry.buffered): separation, invariance, certificate, target.

Property-based over random convex regions, sensors and positions: the buffered cells of
one partition are pairwise at least ``2 r`` apart, inside Q shrunk by ``r`` and inside
their own cells, ``2 r`` clear of every obstacle; a robot lies in its buffered cell
exactly when it is ``2 r`` clear of everyone and ``r`` inside Q; the cell from the robots
within its required radius is the cell from all; the target is the metric projection
and descends H; and the synchronous law keeps every pair ``2 r`` apart step after step.
"""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from anicov.geometry import ConvexRegion, Sensor, UniformDensity, partition
from anicov.geometry.buffered import (
    buffered_cell,
    buffered_target,
    contains,
    project_in_metric,
)
from anicov.geometry.metrics import min_pairwise_distance

from .strategies import convex_regions, positions_in, sensors

PROPERTY = settings(max_examples=60, deadline=None)
UNIFORM = UniformDensity()
TOL = 1e-9


def _polygon(vertices) -> shapely.Polygon:
    return shapely.Polygon(np.asarray(vertices))


def _buffered_partition(sensor, region, positions, radius_m, obstacles=None):
    cells = partition(sensor, region, positions, UNIFORM)
    return cells, [
        buffered_cell(
            region,
            positions[i],
            np.delete(positions, i, axis=0),
            radius_m,
            obstacles,
            bound=cells.cells[i],
        )
        for i in range(len(positions))
    ]


@st.composite
def swarms(draw, min_count=2):
    region = draw(convex_regions())
    positions = draw(positions_in(region, min_count=min_count, max_count=10))
    sensor = draw(sensors())
    scale = region.diameter
    radius_m = draw(st.floats(1e-3, 0.05)) * scale
    return sensor, region, positions, radius_m


@PROPERTY
@given(swarms(), st.integers(0, 2))
def test_buffered_cells_are_2r_apart_inside_q_shrunk_and_their_own_cells(swarm, n_obstacles):
    sensor, region, positions, radius_m = swarm
    obstacles = positions[:n_obstacles]  # some robots' bodies as obstacles of the rest
    robots = positions[n_obstacles:]
    assume(len(robots) >= 2)
    cells, buffered = _buffered_partition(sensor, region, robots, radius_m, obstacles)
    scale = region.diameter
    for i, cell in enumerate(buffered):
        if cell.empty:
            continue
        # inside Q shrunk by r, and inside the robot's own anisotropic cell
        assert np.all(cell.polygon @ region.normals.T <= region.offsets - radius_m + TOL * scale)
        own = _polygon(cells.cells[i])
        assert own.buffer(TOL * scale).contains(_polygon(cell.polygon))
        for o in obstacles:
            assert _polygon(cell.polygon).distance(shapely.Point(o)) >= 2 * radius_m - TOL * scale
        for j in range(i + 1, len(buffered)):
            if not buffered[j].empty:
                gap = _polygon(cell.polygon).distance(_polygon(buffered[j].polygon))
                assert gap >= 2 * radius_m - TOL * scale, (i, j, gap)


@PROPERTY
@given(swarms(), st.floats(0.5, 1.5))
def test_a_robot_is_in_its_buffered_cell_iff_it_is_clear_of_everyone(swarm, stretch):
    sensor, region, positions, _ = swarm
    gaps = [min_pairwise_distance(positions)]
    radius_m = stretch * 0.5 * gaps[0]  # half the robots are just clear, half just not
    cells, buffered = _buffered_partition(sensor, region, positions, radius_m)
    for i, cell in enumerate(buffered):
        others = np.delete(positions, i, axis=0)
        clearance = min(
            float(np.min(np.hypot(*(others - positions[i]).T))) - 2 * radius_m,
            float(np.min(region.offsets - region.normals @ positions[i])) - radius_m,
        )
        assume(abs(clearance) > 1e-6 * region.diameter)  # not on the edge of K
        assert cell.contains_own == (clearance > 0), (i, clearance)
        if cell.contains_own:
            assert _polygon(cell.polygon).buffer(1e-9).contains(shapely.Point(positions[i]))


@PROPERTY
@given(swarms(min_count=3), st.floats(0.05, 1.0))
def test_the_cell_from_the_robots_within_its_required_radius_is_the_cell_from_all(swarm, fraction):
    sensor, region, positions, radius_m = swarm
    own, others = positions[0], positions[1:]
    full = buffered_cell(region, own, others[1:], radius_m, obstacles=others[:1])
    known_radius_m = fraction * region.diameter
    near = np.hypot(*(others - own).T) <= known_radius_m
    partial = buffered_cell(
        region, own, others[1:][near[1:]], radius_m, obstacles=others[:1][near[:1]]
    )
    assert partial.required_radius_m >= 2 * radius_m
    if partial.required_radius_m <= known_radius_m:  # certified: exact
        if full.empty:
            assert partial.empty
        else:
            difference = _polygon(full.polygon).symmetric_difference(_polygon(partial.polygon))
            assert difference.area <= 1e-9 * region.area
    # fewer robots never give a smaller cell
    if not full.empty:
        assert (
            _polygon(partial.polygon)
            .buffer(1e-9 * region.diameter)
            .contains(_polygon(full.polygon))
        )


@PROPERTY
@given(convex_regions(), sensors(), st.integers(0, 2**32 - 1))
def test_projection_is_the_nearest_point_in_the_metric(region, sensor, seed):
    rng = np.random.default_rng(seed)
    xmin, ymin, xmax, ymax = region.bounds
    lo, hi = np.array([xmin, ymin]), np.array([xmax, ymax])
    point = lo - (hi - lo) + 3 * (hi - lo) * rng.random(2)
    projected = project_in_metric(region.vertices, point, sensor)
    assert region.contains(projected, tol=1e-9 * region.diameter)
    if region.contains(point, tol=0.0):
        assert np.array_equal(projected, point)
    # no point of Q (vertices, random points, edge points) is nearer in the metric
    samples = np.concatenate([region.vertices, _inside(region, rng, 200)])
    best = sensor.distance_sq(projected, point)
    assert np.all(sensor.distance_sq(samples, point) >= best * (1 - 1e-9) - 1e-12)


def _inside(region: ConvexRegion, rng, count: int) -> np.ndarray:
    """Random points of the region: convex combinations of its vertices."""
    weights = rng.dirichlet(np.ones(len(region.vertices)) * 0.3, size=count)
    return weights @ region.vertices


@PROPERTY
@given(swarms(), st.floats(0.01, 1.0))
def test_the_target_descends_h_and_is_the_centroid_when_the_way_is_clear(swarm, fraction):
    sensor, region, positions, radius_m = swarm
    cells, buffered = _buffered_partition(sensor, region, positions, radius_m)
    for i, cell in enumerate(buffered):
        if not cell.contains_own or cells.mass[i] <= 0:
            continue
        own, centroid = positions[i], cells.centroids[i]
        target = buffered_target(cell.polygon, own, centroid, sensor, fraction)
        ahead = own + fraction * (target - own)  # the first fraction s of the way
        assert contains(cell.polygon.tolist(), ahead, tol=1e-9 * region.diameter)
        # dH/dp_i . u <= 0: (p - C)^T L (g - p) <= 0
        assert (own - centroid) @ sensor.L @ (target - own) <= 1e-12 * region.diameter**2
        if contains(cell.polygon.tolist(), own + fraction * (centroid - own)):
            np.testing.assert_array_equal(target, centroid)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), sensors(), st.floats(0.1, 1.0), st.floats(0.2, 1.0))
def test_the_synchronous_law_keeps_every_pair_2r_apart(seed, sensor, fraction, gain_dt):
    """The guarantee of docs/scenarios.md: from a start 2 r clear (and r inside Q), every
    robot steps ``p <- p + alpha (g - p)`` with ``alpha <= s`` from the shared positions,
    and no pair ever comes closer than ``2 r``."""
    rng = np.random.default_rng(seed)
    region = ConvexRegion.rectangle(3.0, 2.0)
    radius_m = 0.1
    positions = _packed(rng, 12, [0.1, 0.1], [1.2, 1.0], 2.05 * radius_m)
    alpha = gain_dt * fraction  # k dt, at most the fraction s the target was made for
    for _ in range(25):
        cells, buffered = _buffered_partition(sensor, region, positions, radius_m)
        targets = np.array(
            [
                positions[i]
                if cell.empty
                else buffered_target(
                    cell.polygon, positions[i], cells.centroids[i], sensor, fraction
                )
                for i, cell in enumerate(buffered)
            ]
        )
        positions = positions + alpha * (targets - positions)
        assert min_pairwise_distance(positions) >= 2 * radius_m * (1 - 1e-9)
        assert np.all(positions @ region.normals.T <= region.offsets - radius_m + 1e-9)


def _packed(rng, count, lo, hi, gap):
    lo, hi = np.asarray(lo), np.asarray(hi)
    chosen = []
    while len(chosen) < count:
        point = lo + (hi - lo) * rng.random(2)
        if all(np.hypot(*(point - p)) >= gap for p in chosen):
            chosen.append(point)
    return np.array(chosen)


def test_the_unbuffered_law_of_that_start_collides():
    """The same crowded start under the paper's law: its bodies overlap (why the buffer)."""
    sensor = Sensor(3.0, 1.0, 1.0, -np.pi / 8)
    region = ConvexRegion.rectangle(6.0, 6.0)
    radius_m = 0.1
    grid = np.stack(np.meshgrid(np.arange(10), np.arange(3)), -1).reshape(-1, 2)
    positions = 0.3 + 3 * radius_m * grid.astype(float)
    plain = buffered = positions
    closest = {"plain": np.inf, "buffered": np.inf}
    for _ in range(120):
        cells = partition(sensor, region, plain, UNIFORM)
        plain = plain + 0.1 * (cells.centroids - plain)
        closest["plain"] = min(closest["plain"], min_pairwise_distance(plain))
        cells, cut = _buffered_partition(sensor, region, buffered, radius_m)
        targets = np.array(
            [
                buffered_target(c.polygon, buffered[i], cells.centroids[i], sensor, 0.5)
                for i, c in enumerate(cut)
            ]
        )
        buffered = buffered + 0.1 * (targets - buffered)
        closest["buffered"] = min(closest["buffered"], min_pairwise_distance(buffered))
    assert closest["plain"] < 1.9 * radius_m, closest
    assert closest["buffered"] >= 2 * radius_m * (1 - 1e-9), closest


def test_obstacles_take_the_whole_gap_and_coincident_robots_are_skipped():
    region = ConvexRegion.rectangle(4.0, 4.0)
    cell = buffered_cell(region, [1.0, 1.0], [[1.0, 1.0], [3.0, 1.0]], 0.1, obstacles=[[1.0, 2.0]])
    ys = cell.polygon[:, 1]
    xs = cell.polygon[:, 0]
    assert ys.max() == pytest.approx(2.0 - 0.2)  # 2 r below the obstacle
    assert xs.max() == pytest.approx(2.0 - 0.1)  # r from the bisector with the robot at x = 3
    assert xs.min() == pytest.approx(0.1) and ys.min() == pytest.approx(0.1)  # Q shrunk
    assert cell.contains_own and cell.reach_m == pytest.approx(np.hypot(0.9, 0.9))
    assert cell.required_radius_m == pytest.approx(2 * (cell.reach_m + 0.1))


def test_a_squeezed_robot_has_an_empty_cell_and_bad_input_is_refused():
    region = ConvexRegion.rectangle(1.0, 1.0)
    squeezed = buffered_cell(
        region, [0.5, 0.5], [[0.5, 0.6], [0.5, 0.4], [0.4, 0.5], [0.6, 0.5]], 0.2
    )
    assert squeezed.empty and not squeezed.contains_own
    with pytest.raises(ValueError, match="radius_m"):
        buffered_cell(region, [0.5, 0.5], [], -0.1)
    with pytest.raises(ValueError, match="polygon"):
        project_in_metric(np.zeros((0, 2)), [0.0, 0.0])
    with pytest.raises(ValueError, match="step_fraction"):
        buffered_target(region.vertices, [0.5, 0.5], [0.6, 0.6], step_fraction=0.0)
