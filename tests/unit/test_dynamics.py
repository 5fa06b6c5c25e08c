"""Robot dynamics of the simulated world."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from anicov.geometry.region import ConvexRegion
from sim_world.dynamics import (
    Limits,
    WorldState,
    clip_controls,
    collisions,
    step,
    wrap_angle,
)

REGION = ConvexRegion.rectangle(10.0, 10.0)
LOOSE = Limits(max_speed_m_s=100.0, max_turn_rate_rad_s=100.0)


def _state(*poses):
    return WorldState(
        ids=list(range(len(poses))), xy_m=[p[:2] for p in poses], theta_rad=[p[2] for p in poses]
    )


def test_single_integrator_moves_by_u_dt_and_keeps_heading():
    state = _state((1.0, 2.0, 0.7), (5.0, 5.0, -1.0))
    new = step(state, [[0.3, -0.1], [0.0, 0.0]], 0.5, "single_integrator", LOOSE, REGION)
    np.testing.assert_allclose(new.xy_m, [[1.15, 1.95], [5.0, 5.0]])
    np.testing.assert_allclose(new.theta_rad, state.theta_rad)
    np.testing.assert_array_equal(new.ids, state.ids)


def test_unicycle_straight_line_and_pure_rotation():
    state = _state((1.0, 1.0, math.pi / 2), (5.0, 5.0, 0.0))
    new = step(state, [[0.4, 0.0], [0.0, 1.0]], 0.5, "unicycle", LOOSE, REGION)
    np.testing.assert_allclose(new.xy_m, [[1.0, 1.2], [5.0, 5.0]], atol=1e-12)
    np.testing.assert_allclose(new.theta_rad, [math.pi / 2, 0.5])


def test_unicycle_integrates_the_arc_exactly():
    """A quarter circle of radius v/omega in one step lands where the circle says."""
    v, omega = 0.5, 1.0
    dt = (math.pi / 2) / omega
    new = step(_state((5.0, 5.0, 0.0)), [[v, omega]], dt, "unicycle", LOOSE, REGION)
    np.testing.assert_allclose(new.xy_m, [[5.5, 5.5]], atol=1e-12)
    np.testing.assert_allclose(new.theta_rad, [math.pi / 2])


@settings(max_examples=100, deadline=None)
@given(
    st.floats(-1, 1),
    st.floats(-3, 3),
    st.floats(-math.pi, math.pi),
    st.floats(0.01, 1.0),
    st.integers(2, 8),
)
def test_unicycle_steps_compose(v, omega, theta, dt, parts):
    """Exact integration: one step of dt equals k steps of dt / k (Euler would not)."""
    start = _state((5.0, 5.0, theta))
    whole = step(start, [[v, omega]], dt, "unicycle", LOOSE, REGION)
    split = start
    for _ in range(parts):
        split = step(split, [[v, omega]], dt / parts, "unicycle", LOOSE, REGION)
    np.testing.assert_allclose(split.xy_m, whole.xy_m, atol=1e-9)
    assert abs(wrap_angle(split.theta_rad - whole.theta_rad)[0]) < 1e-9


def test_speed_and_turn_rate_limits():
    limits = Limits(max_speed_m_s=0.5, max_turn_rate_rad_s=1.0)
    clipped = clip_controls([[3.0, 4.0], [0.3, 0.0]], "single_integrator", limits)
    np.testing.assert_allclose(clipped, [[0.3, 0.4], [0.3, 0.0]])  # direction kept
    clipped = clip_controls([[-2.0, 5.0], [0.2, -0.5]], "unicycle", limits)
    np.testing.assert_allclose(clipped, [[-0.5, 1.0], [0.2, -0.5]])
    new = step(_state((5.0, 5.0, 0.0)), [[10.0, 0.0]], 1.0, "single_integrator", limits, REGION)
    np.testing.assert_allclose(new.xy_m, [[5.5, 5.0]])


def test_robots_are_kept_inside_the_region():
    triangle = ConvexRegion(np.array([[0.0, 0.0], [4.0, 0.0], [0.0, 4.0]]))
    state = _state((1.0, 1.0, 0.0), (0.5, 0.5, math.pi))
    new = step(state, [[5.0, 5.0], [-5.0, 0.0]], 1.0, "single_integrator", LOOSE, triangle)
    assert np.all(triangle.contains(new.xy_m))
    np.testing.assert_allclose(new.xy_m, [[2.0, 2.0], [0.0, 0.5]])


def test_collisions_are_pairs_closer_than_two_radii():
    state = WorldState(
        ids=[7, 3, 9, 4], xy_m=[[0, 0], [0.15, 0], [5, 5], [0.3, 0.0]], theta_rad=[0, 0, 0, 0]
    )
    np.testing.assert_array_equal(collisions(state, 0.1), [[3, 4], [3, 7]])
    assert collisions(state, 0.05).shape == (0, 2)
    assert collisions(_state((1.0, 1.0, 0.0)), 0.1).shape == (0, 2)
    touching = _state((1.0, 1.0, 0.0), (1.5, 1.0, 0.0))
    assert collisions(touching, 0.25).shape == (0, 2)  # exactly 2 r apart: touching, not closer


def test_wrap_angle_range():
    wrapped = wrap_angle(np.array([0.0, math.pi, -math.pi, 3 * math.pi, 7.0, -7.0]))
    assert np.all(wrapped > -math.pi) and np.all(wrapped <= math.pi)
    np.testing.assert_allclose(np.cos(wrapped), np.cos([0.0, math.pi, math.pi, math.pi, 7, -7]))


def test_bad_inputs_are_refused():
    state = _state((1.0, 1.0, 0.0))
    with pytest.raises(ValueError, match="controls"):
        step(state, [[1.0, 0.0], [0.0, 0.0]], 0.1, "unicycle", LOOSE, REGION)
    with pytest.raises(ValueError, match="model"):
        step(state, [[1.0, 0.0]], 0.1, "car", LOOSE, REGION)
    with pytest.raises(ValueError, match="dt_s"):
        step(state, [[1.0, 0.0]], -0.1, "unicycle", LOOSE, REGION)
    with pytest.raises(ValueError, match="max_speed_m_s"):
        Limits(0.0, 1.0)
    with pytest.raises(ValueError, match="unique"):
        WorldState([1, 1], [[0, 0], [1, 1]], [0, 0])
    with pytest.raises(ValueError, match="length"):
        WorldState([1, 2], [[0, 0]], [0, 0])
