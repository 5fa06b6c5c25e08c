"""Property-based checks of the exact partition over random regions, sensors, densities."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import example, given, settings
from hypothesis import strategies as st

from anicov.geometry import (
    ConvexRegion,
    GaussianBump,
    GaussianMixture,
    PolygonSoup,
    Sensor,
    UniformDensity,
    grid_partition,
    lloyd_step,
    local_cell,
    partition,
)
from anicov.geometry.partition import clip_cell

from .strategies import convex_regions, mixtures, positions_in, sensors

PROPERTY = settings(max_examples=60, deadline=None)
UNIFORM = UniformDensity()

# Cases that random seeds found failing, kept as @example regressions (positions rounded
# as hypothesis printed them; each still failed before its fix). BENT_*: a vertex turning
# just above the 1e-8 rad collinearity cutoff, where the Qhull partition put the corner
# of a cell off by ~1e-8 (two almost coincident mirror sites) before it clipped those
# cells directly.
BENT_VORONOI = (
    Sensor(a=2.0, b=0.5, c=1.0, theta=1.0),
    ConvexRegion([[0, 0], [1, 0], [7, 1e-7], [0, 4]]),
    np.array(
        [
            [4.45873181, 1.07914686],
            [0.28681467, 0.06611054],
            [5.71097488, 0.010954],
            [6.00182994, 0.1343423],
        ]
    ),
    UNIFORM,
)
BENT_OUTSIDE = (
    Sensor(a=2.0, b=0.625, c=1.0, theta=0.375),  # a cell corner outside Q
    ConvexRegion([[0, 0], [4, 0], [9, 1e-7], [0, 4]]),
    np.array([[5.73265519, 1.07914686], [0.36876172, 0.06611054], [7.34268199, 0.010954]]),
    UNIFORM,
)
BENT_MASS = (
    Sensor(a=1.0, b=2.0, c=1.0, theta=0.0),
    ConvexRegion([[0, 1], [4, 1e-8], [4.5, 0], [5, 0], [0, 2]]),
    np.array([[3.18480844, 0.53957343], [4.07926777, 0.005477], [4.28702138, 0.06717115]]),
    UNIFORM,
)
BENT_MOVED = (
    Sensor(a=1.90625, b=2.8125, c=1.0, theta=3.0),
    ConvexRegion([[0, 9.75], [1, 0], [3.5625, 0], [5.6875, 5.96046448e-08]]),
    np.array(
        [
            [3.6227196, 2.63042046],
            [4.64016709, 0.02670038],
            [4.87648682, 0.32745936],
            [4.14991535, 1.7126423],
        ]
    ),
    UNIFORM,
)
# A Gaussian-mixture cell far in the tail: its mass is rounding noise, 0 or negative.
TAIL_TRIANGLE = ConvexRegion([[3, 0], [0, 2], [0, 0]])
TAIL_POSITIONS = np.array(
    [[1.91088506, 0.53957343], [0.12292057, 0.03305527], [2.44756066, 0.005477]]
)
#: Q wholly in a Gaussian's far tail (mass 6e-9): found by hypothesis, failed a tolerance
#: relative to the cell's mass instead of the bump's.
DEEP_TAIL = (
    Sensor(1.0, 1.0, 1.0, 1.0),
    ConvexRegion([[4, 3], [0, 6], [0, 5]]),
    np.array([[2.54784675, 3.80936014]]),
    GaussianMixture(0.0, (GaussianBump(1.0, (0.0, 3.0), ((0.25, 0.0), (0.0, 0.0625))),)),
)
TAIL_ZERO = (
    Sensor(1.0, 1.0),
    TAIL_TRIANGLE,
    TAIL_POSITIONS,
    GaussianMixture(0.0, (GaussianBump(1.0, (0.0, 0.0), ((0.0478515625, 0.0), (0.0, 1.0))),)),
)
TAIL_NEGATIVE = (
    Sensor(1.0, 1.0),
    TAIL_TRIANGLE,
    TAIL_POSITIONS,
    GaussianMixture(0.0, (GaussianBump(1.0, (0.0, 3.0), ((1.0, 0.0), (0.0, 0.0625))),)),
)
# Subnormal vertex coordinates: GEOS, the reference, lost a corner of a cell.
SUBNORMAL = (
    Sensor(1.0, 1.0),
    ConvexRegion([[0, 2], [0, 2.22507386e-311], [3, 2.22507386e-311]]),
    np.array(
        [
            [1.91088506, 0.53957343],
            [0.12292057, 0.03305527],
            [2.44756066, 0.005477],
            [2.57221283, 0.06717115],
            [2.18896634, 0.35131124],
        ]
    ),
    UNIFORM,
)


def _rotation(angle: float) -> np.ndarray:
    return np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])


@st.composite
def uniform_cases(draw):
    region = draw(convex_regions())
    return draw(sensors()), region, draw(positions_in(region)), UniformDensity()


@st.composite
def any_density_cases(draw):
    region = draw(convex_regions())
    density = draw(st.one_of(st.just(UniformDensity()), mixtures(region)))
    return draw(sensors()), region, draw(positions_in(region)), density


@PROPERTY
@given(any_density_cases())
@example(BENT_MASS)
def test_cell_masses_sum_to_the_mass_of_the_region(case):
    sensor, region, positions, density = case
    cells = partition(sensor, region, positions, density)
    whole = density.moments(PolygonSoup(region.vertices, np.array([len(region.vertices)])))
    scale = density.max_value * region.area  # absolute accuracy is relative to this
    np.testing.assert_allclose(cells.mass.sum(), whole.mass[0], rtol=1e-10, atol=1e-13 * scale)
    np.testing.assert_allclose(
        cells.mass @ cells.centroids,
        whole.first[0],
        rtol=1e-9,
        atol=1e-11 * scale * region.diameter,
    )


@PROPERTY
@given(any_density_cases())
def test_every_centroid_lies_in_its_cell(case):
    sensor, region, positions, density = case
    cells = partition(sensor, region, positions, density)
    for cell, centroid in zip(cells.cells, cells.centroids, strict=True):
        edges = np.roll(cell, -1, axis=0) - cell
        rel = centroid - cell
        cross = edges[:, 0] * rel[:, 1] - edges[:, 1] * rel[:, 0]
        assert np.all(cross >= -1e-9 * max(1.0, float(np.abs(cell).max())) ** 2)


@PROPERTY
@given(any_density_cases())
@example(BENT_VORONOI)
@example(BENT_OUTSIDE)
def test_cells_are_the_anisotropic_voronoi_cells(case):
    """Each cell's vertices are no farther, in the sensor metric, from its own agent."""
    sensor, region, positions, density = case
    cells = partition(sensor, region, positions, density)
    for i, cell in enumerate(cells.cells):
        own = sensor.distance_sq(cell, positions[i])
        others = sensor.distance_sq(cell[:, None, :], positions[None, :, :])
        assert np.all(own <= others.min(axis=1) + 1e-9 * (1 + own))
        assert np.all(region.contains(cell, tol=1e-9))


@PROPERTY
@given(uniform_cases())
@example(BENT_VORONOI)
def test_partition_cells_are_the_one_cell_clips(case):
    """The Qhull partition against clip_cell, cell by cell (``local_cell`` with everyone).

    Both are exact to ~1e-14 of Q's size; 1e-11 leaves room for an ill-conditioned
    corner. On bent edges (see ``convex_regions``) the Qhull-only partition was off by up
    to ~1e-9 and failed this in most runs.
    """
    sensor, region, positions, density = case
    cells = partition(sensor, region, positions, density)
    for i in range(len(positions)):
        mine = local_cell(sensor, region, positions[i], np.delete(positions, i, axis=0), density)
        assert abs(mine.mass - cells.mass[i]) <= 1e-11 * region.area
        np.testing.assert_allclose(mine.centroid, cells.centroids[i], atol=1e-11 * region.diameter)


@PROPERTY
@given(any_density_cases())
def test_lloyd_never_increases_the_cost(case):
    sensor, region, positions, density = case
    costs = []
    for _ in range(4):
        positions, cells = lloyd_step(sensor, region, positions, density)
        costs.append(cells.total_cost)
    assert all(b <= a * (1 + 1e-12) + 1e-12 for a, b in zip(costs, costs[1:], strict=False))


@PROPERTY
@given(any_density_cases())
@example(DEEP_TAIL)
def test_anisotropic_equals_isotropic_in_solution_space_mapped_back(case):
    sensor, region, positions, density = case
    cells = partition(sensor, region, positions, density)
    F = sensor.F  # the paper's name
    if isinstance(density, GaussianMixture):
        solution_density = GaussianMixture(
            density.base,
            tuple(
                GaussianBump(
                    b.weight, tuple(F @ b.mean), tuple(map(tuple, F @ np.array(b.cov) @ F.T))
                )
                for b in density.bumps
            ),
        )
    else:
        solution_density = density
    iso = partition(
        Sensor(1.0, 1.0, 1.0, 0.0),
        region.transformed(F),
        sensor.to_solution(positions),
        solution_density,
    )
    # Rounding in the closed forms (erf, Owen's T) is relative to a bump's whole mass, its
    # weight, not to the part of it in Q: with Q deep in a tail (mass ~1e-9) that part
    # differs by ~1e-17 between the two frames, a relative 4e-9.
    scale = iso.mass.sum() + sum(b.weight for b in getattr(density, "bumps", ()))
    np.testing.assert_allclose(cells.mass * sensor.det_F, iso.mass, rtol=1e-9, atol=1e-12 * scale)
    # First moments, not centroids: a cell far in a Gaussian's tail (mass ~1e-12) has a
    # centroid that rounding in its edge terms moves by ~1e-4, whatever the method.
    np.testing.assert_allclose(
        iso.mass[:, None] * sensor.to_solution(cells.centroids),
        iso.mass[:, None] * iso.centroids,
        rtol=1e-8,
        atol=1e-8 * scale,
    )
    np.testing.assert_allclose(
        cells.total_cost * sensor.det_F, iso.total_cost, rtol=1e-9, atol=1e-12 * scale
    )


@PROPERTY
@given(any_density_cases(), st.floats(-np.pi, np.pi), st.floats(-5, 5), st.floats(-5, 5))
@example(BENT_MOVED, 0.0, 0.0, 1.0)
def test_invariant_under_a_rigid_motion_of_everything(case, angle, dx, dy):
    sensor, region, positions, density = case
    rot, shift = _rotation(angle), np.array([dx, dy])
    if isinstance(density, GaussianMixture):
        moved_density = GaussianMixture(
            density.base,
            tuple(
                GaussianBump(
                    b.weight,
                    tuple(rot @ b.mean + shift),
                    tuple(map(tuple, rot @ np.array(b.cov) @ rot.T)),
                )
                for b in density.bumps
            ),
        )
    else:
        moved_density = density
    before = partition(sensor, region, positions, density)
    after = partition(
        sensor.rotated(angle),
        region.transformed(rot).translated(shift),
        positions @ rot.T + shift,
        moved_density,
    )
    scale = density.max_value * region.area  # moments are accurate relative to this
    np.testing.assert_allclose(after.mass, before.mass, rtol=1e-9, atol=1e-13 * scale)
    np.testing.assert_allclose(after.cost, before.cost, rtol=1e-8, atol=1e-12 * scale)
    moved_first = (before.mass[:, None] * before.centroids) @ rot.T + before.mass[:, None] * shift
    np.testing.assert_allclose(
        after.mass[:, None] * after.centroids,
        moved_first,
        rtol=1e-8,
        atol=1e-11 * scale * (region.diameter + np.hypot(dx, dy)),
    )


@PROPERTY
@given(any_density_cases(), st.integers(0, 2**32 - 1))
@example(TAIL_ZERO, 2)
@example(TAIL_NEGATIVE, 2)
def test_certified_neighbour_cell_equals_the_all_agent_cell(case, seed):
    sensor, region, positions, density = case
    full = partition(sensor, region, positions, density)
    rng = np.random.default_rng(seed)
    # Moments are accurate to ~1e-13 of this absolutely, so a centroid to that over the mass
    # (a Gaussian-mixture cell far in a tail holds almost nothing: see density.py).
    scale = density.max_value * region.area * region.diameter
    areas = full.soup.signed_areas()
    for i in range(len(positions)):
        others = np.delete(positions, i, axis=0)
        distance = np.linalg.norm(others - positions[i], axis=1)
        radius = float(rng.uniform(0, region.diameter))
        mine = local_cell(
            sensor, region, positions[i], others[distance <= radius], density, known_radius_m=radius
        )
        if mine.certified:
            np.testing.assert_allclose(mine.mass, full.mass[i], rtol=1e-9, atol=1e-12)
            # Below 1e-13 of max_value x its area a cell's mass is noise (it may be 0 or
            # negative) and its centroid the area centroid; where the two computations
            # fall on either side of that, the bound is the cell's size, as here.
            negligible = 1e-13 * density.max_value * areas[i]
            np.testing.assert_allclose(
                mine.centroid,
                full.centroids[i],
                atol=1e-9 + 1e-13 * scale / max(abs(mine.mass), negligible),
            )
            np.testing.assert_allclose(mine.cost, full.cost[i], rtol=1e-9, atol=1e-12)
        everyone = local_cell(sensor, region, positions[i], others, density)
        assert everyone.certified
        np.testing.assert_allclose(everyone.mass, full.mass[i], rtol=1e-9, atol=1e-12)


@settings(max_examples=15, deadline=None)
@given(any_density_cases())
def test_grid_method_agrees_with_exact_within_its_stated_bound(case):
    sensor, region, positions, density = case
    exact = partition(sensor, region, positions, density)
    grid = grid_partition(
        [sensor] * len(positions), region, positions, density, resolution=region.diameter / 150
    )
    assert np.all(np.abs(grid.mass - exact.mass) <= grid.mass_error)
    big = grid.mass > 0
    err = np.linalg.norm(grid.centroids[big] - exact.centroids[big], axis=1)
    assert np.all(err <= grid.centroid_error[big])
    assert np.all(np.abs(grid.cost - exact.cost) <= grid.cost_error)


def _nearer_halfplane(sensor: Sensor, own: np.ndarray, other: np.ndarray) -> shapely.Polygon:
    """``{q : ||q - own||_L <= ||q - other||_L}`` within 100 of the bisector's foot point."""
    normal = 2 * sensor.L @ (other - own)  # the half-plane is normal . q <= offset
    offset = other @ sensor.L @ other - own @ sensor.L @ own
    unit = normal / np.linalg.norm(normal)
    foot = unit * offset / np.linalg.norm(normal)
    along, back = 100 * np.array([-unit[1], unit[0]]), 200 * unit
    return shapely.Polygon([foot - along, foot + along, foot + along - back, foot - along - back])


def _reference_cell(sensor, region, own, known) -> shapely.Polygon:
    """The cell as shapely's intersection of Q with every bisector half-plane.

    Subnormal coordinates (hypothesis draws 2.2e-311) are flushed to 0 first: GEOS
    overlays mishandle them (a whole corner of the cell went missing), and the shift is
    far below every tolerance.
    """
    vertices = np.where(np.abs(region.vertices) < np.finfo(float).tiny, 0.0, region.vertices)
    cell = shapely.Polygon(vertices)
    for other in known:
        cell = cell.intersection(_nearer_halfplane(sensor, own, other))
    return cell


def _local_cells_of_random_subsets(case, seed):
    """``(own, known, local_cell)`` for every agent of ``case``, each knowing a seeded
    random ~70 % of the others."""
    sensor, region, positions, density = case
    rng = np.random.default_rng(seed)
    for i in range(len(positions)):
        others = np.delete(positions, i, axis=0)
        known = others[rng.random(len(others)) < 0.7]
        yield positions[i], known, local_cell(sensor, region, positions[i], known, density)


@PROPERTY
@given(uniform_cases(), st.integers(0, 2**32 - 1))
@example(SUBNORMAL, 0)
def test_local_cell_is_the_intersection_of_the_bisector_halfplanes(case, seed):
    """The one-cell clip against an independent reference: shapely, in physical space."""
    sensor, region, _, density = case
    for own, known, mine in _local_cells_of_random_subsets(case, seed):
        reference = _reference_cell(sensor, region, own, known)
        cell = shapely.Polygon(mine.cell)
        assert cell.is_valid and shapely.is_ccw(cell.exterior)
        # Hausdorff, not an overlay: GEOS overlays of two near-identical polygons can fail.
        assert cell.hausdorff_distance(reference) <= 1e-9 * region.diameter
        assert abs(cell.area - reference.area) <= 1e-10 * region.area
        assert mine.mass == pytest.approx(density.value * reference.area, rel=1e-9)
        np.testing.assert_allclose(
            mine.centroid, np.array(reference.centroid.coords[0]), atol=1e-9 * region.diameter
        )


@PROPERTY
@given(uniform_cases(), st.integers(0, 2**32 - 1))
def test_clip_cell_in_the_site_frame_is_the_isotropic_intersection(case, seed):
    """clip_cell itself (site at the origin, plain Euclidean bisectors) against shapely."""
    _, region, positions, _ = case
    rng = np.random.default_rng(seed)
    i = int(rng.integers(len(positions)))
    others = np.delete(positions, i, axis=0) - positions[i]
    cell = clip_cell((region.vertices - positions[i]).tolist(), others)
    reference = _reference_cell(
        Sensor(1.0, 1.0), region.translated(-positions[i]), np.zeros(2), others
    )
    polygon = shapely.Polygon(cell)
    assert shapely.is_ccw(polygon.exterior)
    assert polygon.hausdorff_distance(reference) <= 1e-9 * region.diameter
    assert abs(polygon.area - reference.area) <= 1e-10 * region.area


@PROPERTY
@given(any_density_cases(), st.integers(0, 2**32 - 1))
def test_local_neighbours_have_two_cell_vertices_on_their_bisector(case, seed):
    """Against the rule evaluated on every known agent, in physical space and metric L."""
    sensor = case[0]
    for own, known, mine in _local_cells_of_random_subsets(case, seed):
        own_sq = sensor.distance_sq(mine.cell, own)
        other_sq = sensor.distance_sq(mine.cell[:, None, :], known[None, :, :])
        on_bisector = np.abs(other_sq - own_sq[:, None]) <= 1e-7 * own_sq.max()
        np.testing.assert_array_equal(mine.neighbours, np.flatnonzero(on_bisector.sum(axis=0) >= 2))
