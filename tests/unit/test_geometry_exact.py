"""Analytic cases of the geometry core, to 1e-12, and its refusals of bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from anicov.geometry import (
    ConvexRegion,
    GaussianBump,
    GaussianMixture,
    PolygonSoup,
    Sensor,
    UniformDensity,
    euler_step,
    grid_partition,
    lloyd_step,
    local_cell,
    min_pairwise_distance,
    partition,
    settling_step,
    single_integrator,
    unicycle,
)
from anicov.geometry.moments import polygon_moments
from anicov.geometry.partition import clip_cell


def test_sensor_matrices_follow_eq_2():
    sensor = Sensor(a=3, b=1, c=2, theta=0.3)
    rotation = np.array([[math.cos(0.3), math.sin(0.3)], [-math.sin(0.3), math.cos(0.3)]])
    np.testing.assert_allclose(sensor.F, np.diag([2 / 3, 2.0]) @ rotation, atol=1e-15)
    np.testing.assert_allclose(sensor.F @ sensor.F_inv, np.eye(2), atol=1e-15)
    np.testing.assert_allclose(sensor.L, sensor.F.T @ sensor.F, atol=1e-15)
    assert sensor.det_F == pytest.approx(abs(np.linalg.det(sensor.F)), rel=1e-14)


@pytest.mark.parametrize(
    "field,value",
    [("a", 0), ("b", -1), ("c", 0.0), ("a", math.nan), ("theta", math.inf), ("a", "3")],
)
def test_sensor_refuses_bad_parameters_naming_the_field(field, value):
    kwargs = dict(a=3.0, b=1.0, c=1.0, theta=0.0) | {field: value}
    with pytest.raises(ValueError, match=f"sensor.{field}"):
        Sensor(**kwargs)


@pytest.mark.parametrize(
    "vertices,reason",
    [
        ([[0, 0], [1, 1]], "at least 3"),
        ([[0, 0], [1, 1], [2, 2]], "collinear"),
        ([[0, 0], [2, 0], [1, 0.2], [1, 2]], "not convex"),
        ([[0, 0], [2, 0], [0, 2], [2, 2]], "not convex"),
        (
            [[math.cos(4 * math.pi * k / 5), math.sin(4 * math.pi * k / 5)] for k in range(5)],
            "self-intersecting",
        ),
        ([[0, 0], [1, math.nan], [0, 1]], "finite"),
        ("square", "vertices"),
    ],
)
def test_region_refuses_bad_polygons(vertices, reason):
    with pytest.raises(ValueError, match=reason):
        ConvexRegion(vertices)


def test_region_normalises_orientation_and_drops_collinear_vertices():
    region = ConvexRegion([[0, 0], [0, 4], [5, 4], [5, 2], [5, 0], [0, 0]])
    assert len(region.vertices) == 4
    assert region.area == pytest.approx(20.0, rel=1e-15)
    np.testing.assert_allclose(region.project([[7, 5], [1, 1], [-1, 2]]), [[5, 4], [1, 1], [0, 2]])


def test_single_agent_owns_the_rectangle_with_exact_moments():
    width, height = 5.0, 4.0
    sensor = Sensor(3, 1, 1, -math.pi / 2)
    p = np.array([1.0, 0.5])
    cells = partition(sensor, ConvexRegion.rectangle(width, height), [p], UniformDensity())
    assert cells.mass[0] == pytest.approx(20.0, rel=1e-13)
    np.testing.assert_allclose(cells.centroids[0], [2.5, 2.0], rtol=1e-13)
    spread = np.diag([width**3 * height / 12, height**3 * width / 12])
    assert cells.polar[0] == pytest.approx(np.trace(sensor.L @ spread), rel=1e-12)
    offset = p - [2.5, 2.0]
    assert cells.cost[0] == pytest.approx(
        cells.polar[0] + 20.0 * offset @ sensor.L @ offset, rel=1e-12
    )


def test_two_isotropic_agents_split_a_rectangle_in_halves():
    cells = partition(
        Sensor(1, 1), ConvexRegion.rectangle(4, 2), [[1, 1], [3, 1]], UniformDensity(2.0)
    )
    np.testing.assert_allclose(cells.mass, [8.0, 8.0], rtol=1e-13)
    np.testing.assert_allclose(cells.centroids, [[1, 1], [3, 1]], atol=1e-13)
    assert cells.total_cost == pytest.approx(2 * 2.0 * (2**3 * 2 / 12 + 2**3 * 2 / 12), rel=1e-12)


def test_anisotropic_split_follows_the_metric():
    """With a = 2 b along x, the bisector of two agents on a diagonal tilts (Fig. 3)."""
    sensor = Sensor(2, 1, 1, 0.0)
    cells = partition(sensor, ConvexRegion.rectangle(4, 4), [[1, 1], [3, 3]], UniformDensity())
    for cell in cells.cells:
        own = sensor.distance_sq(cell, [1, 1])
        other = sensor.distance_sq(cell, [3, 3])
        assert np.all((own <= other + 1e-12) | (other <= own + 1e-12))
    np.testing.assert_allclose(cells.mass.sum(), 16.0, rtol=1e-14)


def test_triangle_moments_are_exact():
    tri = np.array([[1.0, 1.0], [4.0, 0.5], [2.0, 3.5]])
    moments = UniformDensity().moments(PolygonSoup(tri, np.array([3])))
    (ux, uy), (vx, vy) = tri[1] - tri[0], tri[2] - tri[0]
    area = 0.5 * abs(ux * vy - uy * vx)
    assert moments.mass[0] == pytest.approx(area, rel=1e-14)
    np.testing.assert_allclose(moments.centroids()[0], tri.mean(axis=0), rtol=1e-14)
    second = area / 12 * (tri.T @ tri + np.outer(tri.sum(0), tri.sum(0)))
    np.testing.assert_allclose(moments.second[0], second, rtol=1e-13)


def test_gaussian_bump_far_inside_has_its_closed_form_moments():
    cov = np.array([[0.04, 0.01], [0.01, 0.02]])
    bump = GaussianBump(2.5, (5.0, 4.0), tuple(map(tuple, cov)))
    moments = GaussianMixture(0.0, (bump,)).moments(
        PolygonSoup(ConvexRegion.rectangle(10, 8).vertices, np.array([4]))
    )
    mass = 2.5 * 2 * math.pi * math.sqrt(np.linalg.det(cov))
    assert moments.mass[0] == pytest.approx(mass, rel=1e-13)
    np.testing.assert_allclose(moments.centroids()[0], [5.0, 4.0], rtol=1e-13)
    np.testing.assert_allclose(
        moments.second[0] / mass - np.outer([5, 4], [5, 4]), cov, rtol=1e-11, atol=1e-13
    )


@pytest.mark.parametrize(
    "polygon",
    [
        [[0.0, 0.0], [5.0, 0.0], [5.0, 4.0], [0.0, 4.0]],
        [[1.0, 1.0], [4.0, 0.5], [2.0, 3.5]],
        [[2.6, 0.2], [4.9, 0.4], [4.5, 2.5], [3.1, 1.9]],
    ],
)
def test_gaussian_mixture_moments_match_independent_quadrature_to_1e9(polygon):
    mix = GaussianMixture(
        0.1,
        (
            GaussianBump(2.0, (1.0, 1.2), ((0.3, 0.1), (0.1, 0.2))),
            GaussianBump(0.7, (4.0, 3.0), ((1.5, -0.4), (-0.4, 0.6))),
        ),
    )
    poly = np.array(polygon)
    moments = mix.moments(PolygonSoup(poly, np.array([len(poly)])))
    got = [
        moments.mass[0],
        *moments.first[0],
        moments.second[0, 0, 0],
        moments.second[0, 0, 1],
        moments.second[0, 1, 1],
    ]
    weights = [
        lambda x, y: np.ones_like(x),
        lambda x, y: x,
        lambda x, y: y,
        lambda x, y: x * x,
        lambda x, y: x * y,
        lambda x, y: y * y,
    ]
    for value, weight in zip(got, weights, strict=True):
        reference = _polygon_quadrature(
            poly, lambda x, y, w=weight: w(x, y) * mix(np.stack([x, y], axis=-1))
        )
        assert value == pytest.approx(reference, rel=1e-9)


def _polygon_quadrature(poly: np.ndarray, f, order: int = 120) -> float:
    """int_P f over a convex polygon: Gauss-Legendre on each fan triangle (Duffy map).

    Independent of the closed form under test; for a smooth f it converges
    exponentially in ``order`` (checked against an order of 160 in development).
    """
    nodes, weights = np.polynomial.legendre.leggauss(order)
    s, ws = (nodes + 1) / 2, weights / 2
    u, v = np.meshgrid(s, s, indexing="ij")
    w = np.outer(ws, ws) * u  # Duffy: (u, v) -> (u, u v), Jacobian u
    total = 0.0
    for b, c in zip(poly[1:-1], poly[2:], strict=True):
        a = poly[0]
        x = a[0] + u * (b[0] - a[0]) + u * v * (c[0] - b[0])
        y = a[1] + u * (b[1] - a[1]) + u * v * (c[1] - b[1])
        jac = abs((b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0]))
        total += jac * float(np.sum(w * f(x, y)))
    return total


@pytest.mark.parametrize(
    "bad,field",
    [
        (dict(weight=-1.0), "weight"),
        (dict(mean=(0.0,)), "mean"),
        (dict(cov=((1.0, 2.0), (2.0, 1.0))), "cov"),
        (dict(cov=((1.0, 0.1), (0.0, 1.0))), "cov"),
    ],
)
def test_gaussian_bump_refuses_bad_parameters(bad, field):
    kwargs = dict(weight=1.0, mean=(0.0, 0.0), cov=((1.0, 0.0), (0.0, 1.0))) | bad
    with pytest.raises(ValueError, match=field):
        GaussianBump(**kwargs)


def test_partition_refuses_positions_outside_or_coincident():
    region = ConvexRegion.rectangle(1, 1)
    with pytest.raises(ValueError, match=r"positions\[1\]"):
        partition(Sensor(1, 1), region, [[0.5, 0.5], [2, 2]], UniformDensity())
    with pytest.raises(ValueError, match="share one position"):
        partition(Sensor(1, 1), region, [[0.5, 0.5], [0.5, 0.5]], UniformDensity())


def test_collinear_agents_get_exact_strips():
    cells = partition(
        Sensor(1, 1),
        ConvexRegion.rectangle(3, 1),
        [[0.5, 0.5], [1.5, 0.5], [2.5, 0.5]],
        UniformDensity(),
    )
    np.testing.assert_allclose(cells.mass, [1, 1, 1], rtol=1e-14)


@pytest.mark.parametrize("count", [3, 12, 60])
@pytest.mark.parametrize("drop", [5e-8, 1e-7, 1e-6])
def test_cells_are_exact_at_a_vertex_that_barely_turns(count, drop):
    # The bottom edge bends by ~4 drop / 10 rad at (5, -drop), just above the 1e-8 rad under
    # which a vertex is dropped as collinear. A cell clipped by one almost parallel half and
    # then the other got its corner at the bend ~2e-8 off; such cells clip the region.
    region = ConvexRegion([[0, 0], [5, -drop], [10, 0], [10, 6], [0, 6]])
    rng = np.random.default_rng(7)
    near = [5, 0] + rng.uniform([-2, 1e-3], [2, 0.5], (count // 2, 2))  # cells at the bend
    spread = rng.uniform([0.5, 0.5], [9.5, 5.5], (count - count // 2, 2))
    positions = np.concatenate([near, spread])
    sensor = Sensor(2.0, 0.5, 1.0, 0.3)
    cells = partition(sensor, region, positions, UniformDensity())
    z, solution_region = sensor.to_solution(positions), region.transformed(sensor.F)
    for i, cell in enumerate(cells.cells):
        exact = (
            np.array(
                clip_cell(
                    (solution_region.vertices - z[i]).tolist(), np.delete(z, i, axis=0) - z[i]
                )
            )
            + z[i]
        )
        gap = np.linalg.norm(sensor.to_solution(cell)[:, None] - exact[None], axis=2)
        assert gap.shape[0] == gap.shape[1]
        assert max(gap.min(axis=0).max(), gap.min(axis=1).max()) <= 1e-12 * region.diameter
    assert cells.mass.sum() == pytest.approx(region.area, rel=1e-13)


def test_local_cell_needs_the_neighbours_that_cut_it():
    sensor, region = Sensor(2, 1, 1, 0.3), ConvexRegion.rectangle(10, 10)
    rng = np.random.default_rng(7)
    positions = rng.uniform(0.5, 9.5, size=(40, 2))
    full = partition(sensor, region, positions, UniformDensity())
    alone = local_cell(
        sensor, region, positions[0], np.zeros((0, 2)), UniformDensity(), known_radius_m=0.0
    )
    assert not alone.certified and alone.mass == pytest.approx(100.0)
    everyone_near = positions[1:][
        np.linalg.norm(positions[1:] - positions[0], axis=1) <= alone.required_radius_m
    ]
    mine = local_cell(
        sensor,
        region,
        positions[0],
        everyone_near,
        UniformDensity(),
        known_radius_m=alone.required_radius_m,
    )
    assert mine.certified
    assert mine.mass == pytest.approx(full.mass[0], rel=1e-12)
    assert mine.required_radius_m < alone.required_radius_m


def test_local_cell_is_exact_far_from_the_origin():
    """Moved 1e4 m away, the cells keep their moments: clipping and moments are relative
    to the agent (the shifted inputs themselves are rounded to ~2e-12 m)."""
    sensor, region = Sensor(2, 1, 1, 0.3), ConvexRegion.rectangle(10, 10)
    shift = np.array([1e4, -1e4])
    positions = np.random.default_rng(3).uniform(0.5, 9.5, size=(30, 2))
    far = ConvexRegion.rectangle(10, 10, origin=shift)
    for i in range(len(positions)):
        others = np.delete(positions, i, axis=0)
        near_cell = local_cell(sensor, region, positions[i], others, UniformDensity())
        far_cell = local_cell(sensor, far, positions[i] + shift, others + shift, UniformDensity())
        for name in ("mass", "cost", "polar"):
            assert getattr(far_cell, name) == pytest.approx(getattr(near_cell, name), rel=1e-9)
        np.testing.assert_allclose(far_cell.centroid - shift, near_cell.centroid, atol=1e-9)
        np.testing.assert_array_equal(far_cell.neighbours, near_cell.neighbours)


def test_polygon_moments_of_a_rectangle():
    x0, y0, x1, y1 = -0.7, 0.4, 1.9, 2.5
    moments = polygon_moments([(x0, y0), (x1, y0), (x1, y1), (x0, y1)])
    expected = (
        (x1 - x0) * (y1 - y0),
        (x1**2 - x0**2) / 2 * (y1 - y0),
        (x1 - x0) * (y1**2 - y0**2) / 2,
        (x1**3 - x0**3) / 3 * (y1 - y0),
        (x1**2 - x0**2) * (y1**2 - y0**2) / 4,
        (x1 - x0) * (y1**3 - y0**3) / 3,
    )
    assert moments == pytest.approx(expected, rel=1e-14)


def test_clip_cell_keeps_an_uncut_polygon_and_empties_a_cut_away_one():
    square = [(1.0, 1.0), (2.0, 1.0), (2.0, 2.0), (1.0, 2.0)]
    assert clip_cell(square, np.zeros((0, 2))) is square
    assert clip_cell(square, np.array([[10.0, 0.0], [0.0, -5.0]])) is square  # bisectors miss
    assert clip_cell(square, np.array([[0.5, 0.5]])) == []  # all of it is nearer (0.5, 0.5)
    assert clip_cell(square, np.array([[3.0, 0.0]])) == [
        (1.0, 1.0),
        (1.5, 1.0),
        (1.5, 2.0),
        (1.0, 2.0),
    ]


def test_lloyd_converges_to_a_centroidal_configuration():
    sensor, region = Sensor(3, 1, 1, -math.pi / 2), ConvexRegion.rectangle(5, 4)
    positions = np.array([[0.2, 0.2], [0.6, 0.3], [0.3, 0.7], [0.9, 0.8]])
    for _ in range(400):
        positions, cells = lloyd_step(sensor, region, positions, UniformDensity())
    final = partition(sensor, region, positions, UniformDensity())
    assert np.max(np.linalg.norm(final.positions - final.centroids, axis=1)) < 1e-6


def test_euler_step_moves_along_eq_20():
    sensor, region = Sensor(2, 1), ConvexRegion.rectangle(4, 4)
    start = np.array([[1.0, 1.0], [3.0, 2.5]])
    moved, cells = euler_step(sensor, region, start, UniformDensity(), gain=0.5, dt_s=0.2)
    np.testing.assert_allclose(moved, start + 0.2 * 0.5 * (cells.centroids - start), atol=1e-15)
    np.testing.assert_allclose(
        single_integrator(start, cells.centroids, 0.5), -0.5 * (start - cells.centroids)
    )


@pytest.mark.parametrize("heading", np.linspace(-math.pi, math.pi, 13))
def test_unicycle_law_drives_the_robot_to_the_centroid(heading):
    """Integrate eq. 23 under eqs. 24-25 toward a fixed C: the distance shrinks to ~0."""
    p, theta, target = np.array([0.0, 0.0]), heading, np.array([[1.0, 0.6]])
    for _ in range(4000):
        v, omega = unicycle(p[None, :], np.array([theta]), target, gain_v=1.0, gain_omega=2.0)
        theta += 0.005 * omega[0]
        p = p + 0.005 * v[0] * np.array([math.cos(theta), math.sin(theta)])
    assert np.linalg.norm(p - target[0]) < 1e-2


def test_unicycle_sign_convention():
    v, omega = unicycle([[0, 0], [0, 0]], [0.0, 0.0], [[1, 0.5], [-1, 0.5]], 1.0, 1.0)
    assert v[0] > 0 and omega[0] > 0  # ahead and to the left: forward, turn left
    assert v[1] < 0 and omega[1] < 0  # behind and to the left: reverse, tail swings left
    v, omega = unicycle([[1, 1]], [0.4], [[1, 1]], 1.0, 1.0)
    assert v[0] == 0 and omega[0] == 0


def test_settling_step_and_distances():
    assert settling_step([10.0, 5.0, 2.0, 1.2, 1.05, 1.0]) == 4
    assert settling_step([1.0, 1.0]) == 0
    assert settling_step([5.0, 1.0, 2.0, 1.0]) == 3  # leaves the band again at step 2
    assert min_pairwise_distance([[0, 0], [3, 4], [0, 1]]) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="costs"):
        settling_step([])


def test_grid_partition_handles_unequal_orientations():
    region = ConvexRegion.rectangle(6, 4)
    sensors = [Sensor(3, 1, 1, 0.0), Sensor(3, 1, 1, math.pi / 2), Sensor(1, 1, 1, 0.0)]
    positions = [[1.5, 2.0], [4.5, 2.0], [3.0, 1.0]]
    grid = grid_partition(sensors, region, positions, UniformDensity(), resolution=0.01)
    assert grid.mass.sum() == pytest.approx(24.0, abs=grid.mass_error.sum())
    labels = grid.labels
    ys, xs = np.nonzero(labels >= 0)
    q = grid.origin + (np.column_stack([xs, ys]) + 0.5) * grid.resolution
    dist = np.stack([s.distance_sq(q, p) for s, p in zip(sensors, positions, strict=True)])
    np.testing.assert_array_equal(labels[ys, xs], np.argmin(dist, axis=0))
    with pytest.raises(ValueError, match="sensors"):
        grid_partition(sensors[:2], region, positions, UniformDensity(), 0.1)


@pytest.mark.parametrize("count", [3, 60])
def test_agents_on_the_boundary_of_the_region_get_exact_cells(count):
    """The world clips bodies onto the walls: a site on an edge must not break the cells."""
    region, sensor = ConvexRegion.rectangle(2, 2), Sensor(2, 1, 1, 0.4)
    rng = np.random.default_rng(count)
    positions = rng.uniform(0.1, 1.9, size=(count, 2))
    positions[0] = [0.0, 0.7]
    positions[1] = [2.0, 2.0]
    positions[2] = [1.3, 0.0]
    cells = partition(sensor, region, positions, UniformDensity())
    assert cells.mass.sum() == pytest.approx(4.0, rel=1e-12)
    for i in range(count):
        mine = local_cell(
            sensor, region, positions[i], np.delete(positions, i, axis=0), UniformDensity()
        )
        assert mine.mass == pytest.approx(cells.mass[i], rel=1e-9, abs=1e-14)
