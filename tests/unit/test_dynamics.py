"""Robot dynamics of the simulated world."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from anicov.geometry.region import ConvexRegion
from sim_world.dynamics import (
    Limits,
    SensorMounts,
    WorldState,
    clip_controls,
    collisions,
    step,
    step_mounts,
    wrap_angle,
    wrap_axis,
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


# -- sensor mounts ---------------------------------------------------------------------------

NAN = math.nan


def _turret(theta, set_point, rate=1.0, dt=0.1):
    return step_mounts(["turret"], [theta], [set_point], [0.0], [0.0], rate, dt)[0]


def test_wrapping_leaves_angles_in_range_exactly_as_they_are():
    inside = np.array([0.1, -3.0, math.pi, 1.0e-300, -math.pi + 1e-15])
    np.testing.assert_array_equal(wrap_angle(inside), inside)
    np.testing.assert_array_equal(wrap_axis(inside[[0, 3]]), inside[[0, 3]])
    assert wrap_angle(np.float64(-math.pi)) == math.pi


def test_wrap_axis_range():
    wrapped = wrap_axis(np.array([0.0, math.pi / 2, -math.pi / 2, math.pi, 2.0, -2.0, 7.0]))
    assert np.all(wrapped > -math.pi / 2) and np.all(wrapped <= math.pi / 2)
    np.testing.assert_allclose(wrapped[:4], [0.0, math.pi / 2, math.pi / 2, 0.0], atol=1e-15)
    # the same axis: doubled angles agree
    raw = np.array([2.0, -2.0, 7.0])
    np.testing.assert_allclose(np.exp(2j * wrapped[4:]), np.exp(2j * raw))


@settings(max_examples=300, deadline=None)
@given(
    st.floats(-math.pi, math.pi),
    st.floats(-10.0, 10.0),
    st.floats(0.01, 5.0),
    st.floats(0.0, 0.5),
)
def test_turret_rate_limit_is_respected_the_shorter_way_modulo_pi(theta, set_point, rate, dt):
    new = _turret(theta, set_point, rate, dt)
    assert -math.pi < new <= math.pi
    turned = wrap_angle(new - theta)  # the turret's actual motion, as an angle
    gap = wrap_axis(set_point - theta)
    assert abs(turned) <= rate * dt + 1e-12
    assert abs(turned) <= abs(gap) + 1e-12
    assert turned * gap >= -1e-15  # never the long way round
    assert abs(wrap_axis(set_point - new)) <= abs(gap) + 1e-12  # never farther


def test_turret_reaches_the_set_point_in_gap_over_rate_and_stays():
    theta, steps = 0.0, 0
    while abs(wrap_axis(1.2 - theta)) > 1e-12:
        theta = _turret(theta, 1.2, rate=0.5, dt=0.01)
        steps += 1
        assert steps < 1000
    assert steps == math.ceil(1.2 / (0.5 * 0.01) - 1e-9)
    assert abs(theta - 1.2) < 1e-12
    for _ in range(50):
        theta = _turret(theta, 1.2, rate=0.5, dt=0.01)
    assert abs(theta - 1.2) < 1e-12


def test_turret_turns_to_the_nearer_end_of_the_axis():
    # 3.0 rad is the axis of 3.0 - pi = -0.14 rad: turning clockwise by 0.14 rad gets there
    assert _turret(0.0, 3.0, rate=1.0, dt=0.1) == pytest.approx(-0.1)
    assert _turret(0.0, 3.0, rate=1.0, dt=1.0) == pytest.approx(3.0 - math.pi)
    # pi/2 + 0.1 is the axis of -pi/2 + 0.1: clockwise, not counter-clockwise
    assert _turret(0.0, math.pi / 2 + 0.1, rate=1.0, dt=0.1) == pytest.approx(-0.1)
    # across the +-pi seam, reported in (-pi, pi]
    new = _turret(3.1, -3.1, rate=1.0, dt=0.01)
    assert new == pytest.approx(3.11)
    new = _turret(3.1, -3.1, rate=1.0, dt=1.0)
    assert new == pytest.approx(-3.1) and -math.pi < new <= math.pi


def test_turret_without_a_set_point_holds():
    assert _turret(0.7, NAN) == 0.7


def test_body_mounts_follow_heading_plus_offset_and_world_mounts_never_move():
    kinds = ["world", "body", "body", "turret", "world"]
    theta = [0.4, 0.0, 0.0, -0.2, 3.0]
    set_points = [1.0, 1.0, NAN, NAN, NAN]  # set points for world and body mounts are ignored
    headings = [2.0, 1.0, 3.0, 2.5, -1.0]
    offsets = [0.0, 0.5, 0.5, 0.0, 0.0]
    new = theta
    for _ in range(20):
        new = step_mounts(kinds, new, set_points, headings, offsets, 1.0, 0.1)
    np.testing.assert_allclose(new, [0.4, 1.5, wrap_angle(3.5), -0.2, 3.0])
    assert new[0] == 0.4 and new[4] == 3.0  # exactly


def test_mounts_with_zero_dt_do_not_move_turrets():
    new = step_mounts(["turret", "turret"], [0.1, 0.2], [1.0, NAN], [0.0, 0.0], [0.0, 0.0], 1.0, 0)
    np.testing.assert_array_equal(new, [0.1, 0.2])


def test_mount_inputs_are_checked():
    ok = dict(
        kinds=["turret"],
        sensor_theta_rad=[0.0],
        set_point_rad=[NAN],
        heading_rad=[0.0],
        offset_rad=[0.0],
        max_rate_rad_s=1.0,
        dt_s=0.1,
    )
    for change, match in [
        ({"kinds": ["gimbal"]}, "kinds"),
        ({"sensor_theta_rad": [0.0, 1.0]}, "shape"),
        ({"sensor_theta_rad": [NAN]}, "finite"),
        ({"heading_rad": [math.inf]}, "finite"),
        ({"set_point_rad": [math.inf]}, "set_point_rad"),
        ({"set_point_rad": [0.0, 0.0]}, "set_point_rad"),
        ({"max_rate_rad_s": 0.0}, "max_rate_rad_s"),
        ({"dt_s": -0.1}, "dt_s"),
    ]:
        with pytest.raises(ValueError, match=match):
            step_mounts(**{**ok, **change})
    with pytest.raises(ValueError, match="kinds"):
        SensorMounts(["world", "car"], [0.0, 0.0], [0.0, 0.0])
    with pytest.raises(ValueError, match="shape"):
        SensorMounts(["world"], [0.0, 0.0], [0.0])
    mounts = SensorMounts(["world", "turret", "body"], [0.0, 0.0, 0.2], [0.0, 0.1, 0.3])
    np.testing.assert_array_equal(mounts.turret, [False, True, False])
    assert not mounts.theta_rad.flags.writeable


def test_sensor_rate_limit_default_and_check():
    assert Limits(0.5, 3.0).max_sensor_rate_rad_s == 1.0
    with pytest.raises(ValueError, match="max_sensor_rate_rad_s"):
        Limits(0.5, 3.0, 0.0)
