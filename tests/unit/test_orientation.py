"""Orientation as a control variable: dH/dtheta, the best orientation, axis turns, consensus,
and the discrete alternating law (centroid, then best orientation) against the general cost."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

from anicov.geometry import ConvexRegion, Sensor, UniformDensity, general_partition
from anicov.geometry.orientation import (
    axis_difference,
    consensus_orientation,
    consensus_state,
    consensus_update,
    metric_derivative,
    optimal_orientation,
    orientation_gradient,
    turn_toward,
)

from .strategies import convex_regions, positions_in

PROPERTY = settings(max_examples=40, deadline=None)
SLOW = settings(max_examples=8, deadline=None)
UNIFORM = UniformDensity()
angles = st.floats(-10.0, 10.0, allow_nan=False)


@st.composite
def elongated_sensors(draw, min_ratio: float = 1.0) -> Sensor:
    short = draw(st.floats(0.4, 1.5))
    ratio = draw(st.floats(min_ratio, 4.0))
    a, b = (short * ratio, short) if draw(st.booleans()) else (short, short * ratio)
    return Sensor(a=a, b=b, c=draw(st.floats(0.5, 2.0)), theta=draw(st.floats(-np.pi, np.pi)))


@st.composite
def second_moments(draw) -> np.ndarray:
    """A symmetric positive semi-definite 2 x 2 matrix (a cell's M), m^2 per mass."""
    major, minor = draw(st.floats(1e-3, 10.0)), draw(st.floats(0.0, 1.0))
    angle = draw(st.floats(-np.pi, np.pi))
    axis = np.array([math.cos(angle), math.sin(angle)])
    across = np.array([-axis[1], axis[0]])
    return major * np.outer(axis, axis) + major * minor * np.outer(across, across)


def _cost(sensor: Sensor, theta: float, second: np.ndarray) -> float:
    turned = Sensor(sensor.a, sensor.b, sensor.c, theta)
    return float(np.sum(turned.L * second))


# -- the metric's derivative and the best orientation ----------------------------------------


@PROPERTY
@given(elongated_sensors(), second_moments())
def test_metric_derivative_and_gradient_match_finite_differences(sensor, second):
    step = 1e-6
    ahead, behind = sensor.rotated(step), sensor.rotated(-step)
    np.testing.assert_allclose(
        metric_derivative(sensor),
        (ahead.L - behind.L) / (2 * step),
        atol=1e-7 * np.abs(sensor.L).max(),
    )
    numeric = (
        _cost(sensor, sensor.theta + step, second) - _cost(sensor, sensor.theta - step, second)
    ) / (2 * step)
    scale = np.abs(sensor.L).max() * np.abs(second).max()
    assert orientation_gradient(sensor, second) == pytest.approx(numeric, abs=1e-7 * scale)


@PROPERTY
@given(elongated_sensors(min_ratio=1.01), second_moments())
def test_optimal_orientation_minimises_the_cell_cost_over_a_dense_sweep(sensor, second):
    best = optimal_orientation(sensor, second)
    assert abs(best - sensor.theta) <= math.pi / 2 + 1e-12  # the nearest representative
    sweep = np.linspace(-math.pi / 2, math.pi / 2, 3601)
    # trace(L(theta) M) = d_a e_a^T M e_a + d_b e_b^T M e_b, e_a = (cos, sin), e_b = (-sin, cos).
    d_a, d_b = (sensor.c / sensor.a) ** 2, (sensor.c / sensor.b) ** 2
    cos, sin = np.cos(sweep), np.sin(sweep)
    along = cos * cos * second[0, 0] + 2 * cos * sin * second[0, 1] + sin * sin * second[1, 1]
    costs = d_a * along + d_b * (np.trace(second) - along)
    at_best = _cost(sensor, best, second)
    scale = np.abs(sensor.L).max() * np.abs(second).max()
    assert at_best <= min(costs) + 1e-12 * scale
    turned = Sensor(sensor.a, sensor.b, sensor.c, best)
    assert orientation_gradient(turned, second) == pytest.approx(0.0, abs=1e-9 * scale)


def test_optimal_orientation_keeps_the_sensor_where_nothing_is_preferred():
    sensor = Sensor(2.0, 1.0, theta=0.7)
    assert optimal_orientation(sensor, np.eye(2)) == 0.7
    assert optimal_orientation(Sensor(1.0, 1.0, theta=0.3), np.diag([3.0, 1.0])) == 0.3
    # The long axis follows the cell's long axis, whichever of a, b is the long one.
    assert optimal_orientation(Sensor(2.0, 1.0, theta=0.1), np.diag([3.0, 1.0])) == pytest.approx(
        0.0, abs=1e-15
    )
    assert optimal_orientation(Sensor(1.0, 2.0, theta=0.1), np.diag([3.0, 1.0])) == pytest.approx(
        math.pi / 2
    )


# -- axis turns --------------------------------------------------------------------------------


@PROPERTY
@given(angles, angles)
@example(-math.pi / 2 - 2.3e-16, 0.0)  # the wrap once returned +pi/2 (see orientation.py)
@example(math.pi / 2, 0.0)
@example(-math.pi / 2, 0.0)
def test_axis_difference_is_the_shortest_turn_modulo_pi(target, current):
    turn = axis_difference(target, current)
    assert -math.pi / 2 <= turn < math.pi / 2
    laps = (target - current - turn) / math.pi
    assert laps == pytest.approx(round(laps), abs=1e-9)
    assert axis_difference(target + math.pi, current) == pytest.approx(turn, abs=1e-9) or (
        abs(abs(turn) - math.pi / 2) < 1e-9
    )


@PROPERTY
@given(angles, angles, st.floats(0.0, 2.0))
def test_turn_toward_respects_the_rate_limit_and_the_axis_period(current, target, limit):
    turned = turn_toward(current, target, limit)
    assert abs(turned - current) <= limit + 1e-12
    before = abs(axis_difference(target, current))
    after = abs(axis_difference(target, turned))
    assert after <= before + 1e-12
    if before <= limit and before < math.pi / 2 - 1e-9:
        assert after == pytest.approx(0.0, abs=1e-9)  # arrived (modulo pi)
    if abs(abs(axis_difference(target, current)) - math.pi / 2) > 1e-6:
        assert turn_toward(current, target + math.pi, limit) == pytest.approx(turned, abs=1e-9)


def test_turn_toward_refuses_a_negative_rate_limit():
    with pytest.raises(ValueError, match="max_step_rad"):
        turn_toward(0.0, 1.0, -0.1)


# -- consensus ---------------------------------------------------------------------------------


@st.composite
def connected_graphs(draw) -> list[list[int]]:
    """Neighbour lists of a connected undirected graph on 2 to 8 nodes."""
    count = draw(st.integers(2, 8))
    edges = {(draw(st.integers(0, k - 1)), k) for k in range(1, count)}  # a spanning tree
    for _ in range(draw(st.integers(0, count))):
        i, j = draw(st.integers(0, count - 1)), draw(st.integers(0, count - 1))
        if i != j:
            edges.add((min(i, j), max(i, j)))
    neighbours = [[] for _ in range(count)]
    for i, j in edges:
        neighbours[i].append(j)
        neighbours[j].append(i)
    return neighbours


@PROPERTY
@given(connected_graphs(), st.data())
def test_orientation_consensus_agrees_on_a_connected_graph(graph, data):
    thetas = [data.draw(st.floats(-np.pi, np.pi)) for _ in graph]
    states = [consensus_state(t) for t in thetas]
    np.testing.assert_allclose(consensus_state(thetas[0] + math.pi), states[0], atol=1e-12)
    for _ in range(400):
        states = [
            consensus_update(states[i], np.array([states[j] for j in graph[i]]))
            for i in range(len(graph))
        ]
    states = np.array(states)
    # Each step shrinks the disagreement by the second eigenvalue of the averaging matrix,
    # at most ~0.95 on these graphs (a path of 8): 0.95^400 ~ 1e-9 of the start's.
    np.testing.assert_allclose(
        states, np.broadcast_to(states.mean(axis=0), states.shape), atol=1e-7
    )
    assume(np.linalg.norm(states[0]) > 1e-3)  # opposite axes can cancel: no common axis
    headings = [consensus_orientation(s, 0.0) for s in states]
    assert all(abs(axis_difference(h, headings[0])) <= 1e-6 for h in headings)


def test_consensus_orientation_halves_the_doubled_angle_and_falls_back_at_zero():
    assert consensus_orientation(consensus_state(0.4), 0.0) == pytest.approx(0.4)
    assert consensus_orientation(consensus_state(0.4 + math.pi), 0.0) == pytest.approx(0.4)
    assert consensus_orientation(np.zeros(2), 1.25) == 1.25
    two = consensus_update(consensus_state(0.0), consensus_state(math.pi / 2)[None])
    assert consensus_orientation(two, 0.3) == 0.3  # perpendicular axes cancel


# -- against the general cost H ----------------------------------------------------------------


@st.composite
def heterogeneous_swarms(draw, min_count: int, max_count: int):
    """(sensors, region, positions): a small swarm of elongated sensors of its own."""
    region = draw(convex_regions())
    positions = draw(positions_in(region, min_count=min_count, max_count=max_count, min_gap=0.1))
    return [draw(elongated_sensors(min_ratio=1.5)) for _ in positions], region, positions


def _turned(sensors, i, theta):
    s = sensors[i]
    return [*sensors[:i], Sensor(s.a, s.b, s.c, theta), *sensors[i + 1 :]]


@SLOW
@given(heterogeneous_swarms(2, 4))
def test_orientation_gradient_matches_finite_differences_of_the_total_cost(case):
    """dH/dtheta_i = trace(dL_i/dtheta M_i): the other agents' cells contribute nothing.

    ``(H(theta + d) - H(theta - d)) / 2d`` is the mean of dH/dtheta over the interval, so
    it lies between its values at the two ends wherever dH/dtheta is monotone there (H is
    only C^1: its second derivative jumps where a cell gains or loses a piece, which a
    higher-order difference would straddle). Every H is repartitioned with all cells, at a
    resolution whose stated bounds are below a tenth of the gradient's scale; the agent
    turned is the one whose gradient can be largest (a tiny cell in a corner has a
    gradient below every other cell's bound).
    """
    sensors, region, positions = case
    coarse = general_partition(sensors, region, positions, UNIFORM, region.diameter / 50)
    i = int(
        np.argmax(
            [
                abs(s.c**2 / s.a**2 - s.c**2 / s.b**2) * np.linalg.norm(m, ord=2)
                for s, m in zip(sensors, coarse.second, strict=True)
            ]
        )
    )
    sensor, step = sensors[i], 0.01
    d_a, d_b = (sensor.c / sensor.a) ** 2, (sensor.c / sensor.b) ** 2
    for parts in (200, 400, 800, 1600):
        resolution_m = region.diameter / parts
        at = {
            k: general_partition(
                _turned(sensors, i, sensor.theta + k * step),
                region,
                positions,
                UNIFORM,
                resolution_m,
            )
            for k in (-1, 0, 1)
        }
        gradient = {
            k: orientation_gradient(_turned(sensors, i, sensor.theta + k * step)[i], p.second[i])
            for k, p in at.items()
        }
        # Each H is within the sum of its cells' stated cost bounds; M_i within
        # cost_error_i / lambda_min(L_i) (test_general_cell._second_bound), and
        # |dL/dtheta| = |d_a - d_b| (spectral): the computed gradient within this.
        slack = {k: 2 * abs(d_a - d_b) * p.cost_error[i] / min(d_a, d_b) for k, p in at.items()}
        difference_bound = (at[1].cost_error.sum() + at[-1].cost_error.sum()) / (2 * step)
        scale = 2 * abs(d_a - d_b) * np.linalg.norm(at[0].second[i], ord=2)  # |dH/dtheta|
        if difference_bound + max(slack.values()) <= 0.1 * scale:
            break
    assert difference_bound + max(slack.values()) <= 0.1 * scale  # a meaningful comparison
    numeric = (at[1].total_cost - at[-1].total_cost) / (2 * step)
    low = min(gradient[-1] - slack[-1], gradient[1] - slack[1])
    high = max(gradient[-1] + slack[-1], gradient[1] + slack[1])
    rounding = 1e-9 * at[0].total_cost / step
    assert low - difference_bound - rounding <= numeric <= high + difference_bound + rounding
    assert abs(gradient[0] - numeric) <= (high - low) + difference_bound + rounding


@SLOW
@given(heterogeneous_swarms(4, 7))
def test_the_alternating_law_never_increases_the_cost(case):
    """p <- C, theta <- theta*(M about the new p), repartition: H_{k+1} <= H_k + bounds."""
    sensors, region, positions = case
    resolution_m = region.diameter / 100
    cells = general_partition(sensors, region, positions, UNIFORM, resolution_m)
    costs, bounds = [cells.total_cost], [cells.cost_error.sum()]
    for _ in range(3):
        moved, turned = positions.copy(), list(sensors)
        for i, cell in enumerate(cells.cells):
            if cell.mass <= 0:
                continue
            offset = cell.centroid - positions[i]
            # M about u = C: int (q - C)(q - C)^T phi = M_p - m (C - p)(C - p)^T.
            about_centroid = cell.second - cell.mass * np.outer(offset, offset)
            moved[i] = cell.centroid
            turned[i] = Sensor(
                sensors[i].a,
                sensors[i].b,
                sensors[i].c,
                optimal_orientation(sensors[i], about_centroid),
            )
        positions, sensors = moved, turned
        cells = general_partition(sensors, region, positions, UNIFORM, resolution_m)
        costs.append(cells.total_cost)
        bounds.append(cells.cost_error.sum())
    for k in range(len(costs) - 1):
        assert costs[k + 1] <= costs[k] + bounds[k] + bounds[k + 1] + 1e-12 * costs[0]
    assert costs[-1] < costs[0]


def test_the_second_moment_about_the_centroid_is_the_smallest():
    """The parallel-axis shift used by the law, against the cell's own pieces."""
    sensors = [Sensor(2.0, 1.0, theta=0.3), Sensor(1.0, 1.5, theta=-1.0), Sensor(1.2, 0.6)]
    region = ConvexRegion.rectangle(4.0, 3.0)
    positions = np.array([[1.0, 1.0], [3.0, 1.2], [2.0, 2.4]])
    cell = general_partition(sensors, region, positions, UNIFORM, 0.01).cells[0]
    offset = cell.centroid - positions[0]
    about_centroid = cell.second - cell.mass * np.outer(offset, offset)
    moments = UNIFORM.moments(
        cell.pieces, origins=np.broadcast_to(cell.centroid, (cell.pieces.count, 2))
    )
    np.testing.assert_allclose(about_centroid, moments.second.sum(axis=0), rtol=1e-10, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(cell.second - about_centroid) >= -1e-12)
