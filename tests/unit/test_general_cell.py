"""The general (unequal metrics) cell against independent references, and its certificate.

The reference is a midpoint raster: :func:`grid_partition` labels pixel centres by the
plain argmin of ``||q - p_j||^2_{L_j}`` over every agent (no quadtree, no bound
arithmetic, no tangent cuts), with its own stated error bound; the second moments about
each agent come from the same labels. A comparison passes when the two differ by at most
the sum of both stated bounds.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from anicov.geometry import (
    ConvexRegion,
    PolygonSoup,
    Sensor,
    UniformDensity,
    general_cell,
    general_partition,
    grid_partition,
    local_cell,
    metric_floor,
)

from .strategies import convex_regions, mixtures, positions_in, sensors

PROPERTY = settings(max_examples=10, deadline=None)
UNIFORM = UniformDensity()


@st.composite
def heterogeneous_sensors(draw) -> Sensor:
    """An elliptic sensor with an aspect ratio of 1 to 4, either axis the long one."""
    short = draw(st.floats(0.4, 1.5))
    ratio = draw(st.floats(1.0, 4.0))
    a, b = (short * ratio, short) if draw(st.booleans()) else (short, short * ratio)
    return Sensor(a=a, b=b, c=draw(st.floats(0.5, 2.0)), theta=draw(st.floats(-np.pi, np.pi)))


@st.composite
def swarms(draw, min_count: int = 2, max_count: int = 6, mixture: bool | None = None):
    """(sensors, region, positions, density): everyone with a sensor of its own."""
    region = draw(convex_regions())
    positions = draw(positions_in(region, min_count=min_count, max_count=max_count, min_gap=0.05))
    own_sensors = [draw(heterogeneous_sensors()) for _ in positions]
    use_mixture = draw(st.booleans()) if mixture is None else mixture
    density = draw(mixtures(region)) if use_mixture else UNIFORM
    return own_sensors, region, positions, density


def _others(items, i):
    return [x for j, x in enumerate(items) if j != i]


def _cell(sensors_, region, positions, density, i, resolution_m, floor=None):
    floor = metric_floor(sensors_) if floor is None else floor
    return general_cell(
        sensors_[i],
        region,
        positions[i],
        np.delete(positions, i, axis=0),
        _others(sensors_, i),
        density,
        floor,
        resolution_m,
    )


def _raster_second_moments(grid, positions, density) -> np.ndarray:
    """``M_i = int_{V_i} (q - p_i)(q - p_i)^T phi`` from the grid's labels, (n, 2, 2).

    Midpoint rule with each pixel's exact ``h^2 / 12`` term, so it is exact for a uniform
    density on the labelled pixels.
    """
    h = grid.resolution
    ny, nx = grid.labels.shape
    owner = grid.labels.ravel()
    iy, ix = np.divmod(np.flatnonzero(owner >= 0), nx)
    centres = grid.origin + (np.column_stack([ix, iy]) + 0.5) * h
    owner = owner[owner >= 0]
    weight = density(centres) * h * h
    d = centres - positions[owner]
    second = np.zeros((len(positions), 2, 2))
    for k, m in ((0, 0), (0, 1), (1, 1)):
        second[:, k, m] = np.bincount(
            owner, weight * (d[:, k] * d[:, m] + (k == m) * h * h / 12), minlength=len(positions)
        )
    second[:, 1, 0] = second[:, 0, 1]
    return second


def _second_bound(cell, sensor: Sensor) -> float:
    """A bound on ``||M_i - M_i,true||`` (spectral) from the cell's stated cost bound.

    The misassigned set U carries mass at most ``delta = mass_error``, and
    ``|dM| <= delta max_U |x|^2 <= delta max_U x^T L x / lambda_min(L) = cost_error /
    lambda_min(L)``.
    """
    return cell.cost_error / float(np.linalg.eigvalsh(sensor.L)[0])


@PROPERTY
@given(swarms())
def test_general_cells_agree_with_a_fine_raster_within_both_stated_bounds(case):
    sensors_, region, positions, density = case
    resolution_m = region.diameter / 128
    grid = grid_partition(sensors_, region, positions, density, resolution=region.diameter / 500)
    grid_second = _raster_second_moments(grid, positions, density)
    scale = density.max_value * region.area  # rounding is relative to this
    for i, sensor in enumerate(sensors_):
        cell = _cell(sensors_, region, positions, density, i, resolution_m)
        assert cell.certified and cell.resolution_m <= resolution_m
        assert abs(cell.mass - grid.mass[i]) <= (
            cell.mass_error + grid.mass_error[i] + 1e-12 * scale
        )
        assert abs(cell.cost - grid.cost[i]) <= (
            cell.cost_error + grid.cost_error[i] + 1e-12 * scale * region.diameter**2
        )
        if grid.mass[i] > 0 and cell.mass > cell.mass_error:
            shift = float(np.linalg.norm(cell.centroid - grid.centroids[i]))
            assert shift <= cell.centroid_error + grid.centroid_error[i] + 1e-9
        # The raster's M: its misassigned mass times the largest |x|^2 there, which its
        # cost bound covers the same way as the cell's.
        gap = np.linalg.norm(cell.second - grid_second[i], ord=2)
        assert gap <= (
            _second_bound(cell, sensor)
            + _second_bound_grid(grid, i, sensor)
            + 1e-12 * scale * region.diameter**2
        )
        np.testing.assert_allclose(
            cell.cost, np.sum(sensor.L * cell.second), rtol=1e-12, atol=1e-15 * scale
        )


def _second_bound_grid(grid, i, sensor: Sensor) -> float:
    return float(grid.cost_error[i]) / float(np.linalg.eigvalsh(sensor.L)[0])


@PROPERTY
@given(swarms())
def test_general_masses_sum_to_the_mass_of_the_region(case):
    sensors_, region, positions, density = case
    cells = general_partition(
        sensors_, region, positions, density, resolution_m=region.diameter / 100
    )
    whole = density.moments(PolygonSoup(region.vertices, np.array([len(region.vertices)])))
    scale = density.max_value * region.area
    assert abs(cells.mass.sum() - whole.mass[0]) <= cells.mass_error.sum() + 1e-11 * scale
    assert cells.total_cost == pytest.approx(cells.cost.sum())


@PROPERTY
@given(swarms(mixture=False), st.integers(0, 2**32 - 1))
def test_the_pieces_are_disjoint_and_inside_the_region(case, seed):
    sensors_, region, positions, density = case
    i = int(np.random.default_rng(seed).integers(len(positions)))
    cell = _cell(sensors_, region, positions, density, i, region.diameter / 64)
    pieces = [shapely.Polygon(p) for p in cell.pieces.polygons()]
    assert all(p.is_valid and shapely.is_ccw(p.exterior) for p in pieces)
    union = shapely.union_all(pieces)
    assert union.area == pytest.approx(sum(p.area for p in pieces), rel=1e-9, abs=1e-12)
    assert union.area == pytest.approx(cell.mass / density.value, rel=1e-9, abs=1e-12)
    assert union.difference(shapely.Polygon(region.vertices).buffer(1e-9)).area <= 1e-12
    assert (
        cell.reach_m
        >= float(np.max(np.linalg.norm(cell.pieces.vertices - positions[i], axis=1))) - 1e-12
    )


# -- disconnected and non-convex cells ------------------------------------------------------

#: Agent 0 sees far along x and hardly at all along y, between two round sensors on its
#: long axis: on the line y = 2 it beats agent 1 beyond it (at q = (0, 2):
#: ||q - p_0||^2 = 0.25 < 1 = ||q - p_1||^2) but loses near p_1 itself, so its cell is a
#: thin band cut in three by small cells around agents 1 and 2.
BAND = (
    [Sensor(4.0, 0.25), Sensor(1.0, 1.0), Sensor(1.0, 1.0)],
    ConvexRegion.rectangle(4.0, 4.0),
    np.array([[2.0, 2.0], [1.0, 2.0], [3.0, 2.0]]),
)


def _union(cell) -> shapely.Geometry:
    return shapely.union_all([shapely.Polygon(p) for p in cell.pieces.polygons()]).buffer(0)


def _raster_components(grid, agent: int) -> int:
    """Connected components (4-neighbours) of an agent's pixels in a label image."""
    from scipy.ndimage import label

    return int(label(grid.labels == agent)[1])


def test_an_elongated_sensor_between_two_others_has_a_disconnected_cell():
    sensors_, region, positions = BAND
    resolution_m = 0.01
    band = _cell(sensors_, region, positions, UNIFORM, 0, resolution_m)
    middle = _cell(sensors_, region, positions, UNIFORM, 1, resolution_m)
    union = _union(band)
    assert isinstance(union, shapely.MultiPolygon) and len(union.geoms) == 3
    # Agent 1's cell wraps around the band's end: connected, not convex.
    round_cell = _union(middle)
    assert isinstance(round_cell, shapely.Polygon)
    assert round_cell.convex_hull.area > 1.05 * round_cell.area
    grid = grid_partition(sensors_, region, positions, UNIFORM, resolution=0.008)
    assert _raster_components(grid, 0) == 3 and _raster_components(grid, 1) == 1
    for i, cell in enumerate((band, middle)):
        assert abs(cell.mass - grid.mass[i]) <= cell.mass_error + grid.mass_error[i]
        assert abs(cell.cost - grid.cost[i]) <= cell.cost_error + grid.cost_error[i]
    assert band.neighbours.tolist() == [0, 1]  # indices into the known agents 1 and 2


# -- equal metrics: the exact case ----------------------------------------------------------
# (mass, centroid, M_i and cost as local_cell's to rounding; neighbours identical)


@PROPERTY
@given(st.data())
def test_equal_metrics_give_the_exact_local_cell(data):
    region = data.draw(convex_regions())
    positions = data.draw(positions_in(region, min_count=1, max_count=10))
    sensor = data.draw(sensors())
    density = data.draw(st.one_of(st.just(UNIFORM), mixtures(region)))
    resolution_m = region.diameter / data.draw(st.sampled_from([8, 40, 200]))
    scale = density.max_value * region.area
    for i in range(len(positions)):
        others = np.delete(positions, i, axis=0)
        exact = local_cell(sensor, region, positions[i], others, density)
        cell = general_cell(
            sensor,
            region,
            positions[i],
            others,
            [sensor] * len(others),
            density,
            metric_floor([sensor]),
            resolution_m,
        )
        assert cell.mass_error == cell.centroid_error == cell.cost_error == 0.0
        assert cell.mass == pytest.approx(exact.mass, rel=1e-12, abs=1e-13 * scale)
        assert cell.cost == pytest.approx(
            exact.cost, rel=1e-12, abs=1e-13 * scale * region.diameter**2
        )
        np.testing.assert_allclose(
            cell.second, exact.second, rtol=1e-11, atol=1e-13 * scale * region.diameter**2
        )
        if exact.mass > 1e-9 * scale:
            np.testing.assert_allclose(
                cell.centroid,
                exact.centroid,
                rtol=0,
                atol=1e-12 * region.diameter * scale / exact.mass,
            )
        np.testing.assert_array_equal(cell.neighbours, exact.neighbours)


# -- certificate ----------------------------------------------------------------------------


@PROPERTY
@given(swarms(mixture=False), st.integers(0, 2**32 - 1))
def test_no_agent_beyond_the_required_radius_changes_the_cell(case, seed):
    """Intruders of any sensor whose metric respects the floor, anywhere beyond rho_i."""
    sensors_, region, positions, density = case
    rng = np.random.default_rng(seed)
    floor = metric_floor(sensors_)
    i = int(rng.integers(len(positions)))
    resolution_m = region.diameter / 100
    cell = _cell(sensors_, region, positions, density, i, resolution_m, floor)
    intruders, intruder_sensors = [], []
    for _ in range(6):
        angle = rng.uniform(-np.pi, np.pi)
        distance = cell.required_radius_m * (1 + 1e-9 + rng.exponential(0.05))
        intruders.append(positions[i] + distance * np.array([np.cos(angle), np.sin(angle)]))
        # Long axes up to the floor's 1 / sqrt(lambda): the weakest metric allowed.
        longest = 1 / math.sqrt(floor)
        intruder_sensors.append(
            Sensor(longest * rng.uniform(0.3, 1.0), longest, 1.0, rng.uniform(-np.pi, np.pi))
        )
    known = np.concatenate([np.delete(positions, i, axis=0), intruders])
    crowded = general_cell(
        sensors_[i],
        region,
        positions[i],
        known,
        _others(sensors_, i) + intruder_sensors,
        density,
        floor,
        resolution_m,
    )
    scale = density.max_value * region.area
    tolerance = 1e-12 * scale
    assert abs(crowded.mass - cell.mass) <= tolerance
    assert abs(crowded.cost - cell.cost) <= tolerance * region.diameter**2
    np.testing.assert_allclose(crowded.second, cell.second, atol=tolerance * region.diameter**2)
    assert crowded.mass_error <= cell.mass_error + tolerance
    assert np.all(crowded.neighbours < len(positions) - 1)


@PROPERTY
@given(swarms(mixture=False), st.integers(0, 2**32 - 1))
def test_a_certified_cell_from_the_agents_within_its_radius_is_the_full_cell(case, seed):
    sensors_, region, positions, density = case
    rng = np.random.default_rng(seed)
    floor = metric_floor(sensors_)
    resolution_m = region.diameter / 100
    for i in range(len(positions)):
        full = _cell(sensors_, region, positions, density, i, resolution_m, floor)
        others = np.delete(positions, i, axis=0)
        distance = np.linalg.norm(others - positions[i], axis=1)
        radius = float(rng.uniform(0, 1.2 * full.required_radius_m))
        near = distance <= radius
        mine = general_cell(
            sensors_[i],
            region,
            positions[i],
            others[near],
            [s for s, k in zip(_others(sensors_, i), near, strict=True) if k],
            density,
            floor,
            resolution_m,
            known_radius_m=radius,
        )
        assert mine.certified == (radius >= mine.required_radius_m)
        assert mine.required_radius_m >= full.required_radius_m - 1e-12
        if mine.certified:
            assert mine.mass == pytest.approx(full.mass, rel=1e-12, abs=1e-12)
            np.testing.assert_allclose(mine.second, full.second, rtol=1e-11, atol=1e-12)
            np.testing.assert_array_equal(np.flatnonzero(near)[mine.neighbours], full.neighbours)


def test_general_cell_refuses_bad_input_naming_the_field():
    sensors_, region, positions = BAND
    args = (sensors_[0], region, positions[0], positions[1:], sensors_[1:], UNIFORM)
    with pytest.raises(ValueError, match="known_sensors"):
        general_cell(*args[:4], sensors_[1:2], UNIFORM, 0.1, 0.01)
    with pytest.raises(ValueError, match="floor"):
        general_cell(*args, 0.0, 0.01)
    with pytest.raises(ValueError, match="resolution_m"):
        general_cell(*args, 0.1, 0.0)
    with pytest.raises(ValueError, match="sensors"):
        general_partition(sensors_[:2], region, positions, UNIFORM, 0.01)


# -- the benchmark keeps working ------------------------------------------------------------


def test_bench_general_writes_a_complete_report(tmp_path):
    """Smoke test of bench/bench_general.py on a tiny case: structure, never speed."""
    import importlib.util
    import json
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "bench" / "bench_general.py"
    spec = importlib.util.spec_from_file_location("bench_general", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    assert (
        bench.main(
            [
                "--scenarios",
                "6:3",
                "--resolutions",
                "0.2",
                "--fractions",
                "0.1",
                "--grid-resolutions",
                "0.05",
                "--grid-agents",
                "2",
                "--repeats",
                "1",
                "--reference-resolution",
                "0.05",
                "--out-dir",
                str(tmp_path),
            ]
        )
        == 0
    )
    report = json.loads((tmp_path / "general.json").read_text())
    assert "| method |" in (tmp_path / "general.md").read_text()
    (case,) = report["scenarios"]
    assert [r["method"] for r in case["rows"]] == ["general", "general", "grid"]
    for row in case["rows"]:
        assert row["timing"]["median_ms"] > 0 and row["mass_error"]["max"] >= 0
    assert case["certificate"]["known_agents"]["max"] <= 5
    assert {"cpu", "load_start", "load_end", "numpy_call_us_start"} <= set(report["machine"])
