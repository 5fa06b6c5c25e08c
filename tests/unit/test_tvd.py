"""The tracking law ``tvd`` (p_dot = k (C - p) + dC/dt) and its unicycle version.

Must-show 1 of issue 22: one robot, one small Gaussian on a circle of radius R at angular
rate w, k = 1. Q is the robot's only cell, so C is the Gaussian's mean (to exp(-26^2/2):
the circle stays 26 sigma inside Q) and its rate the mean's velocity. Lloyd's descent
``p_dot = k (C - p)`` then settles at ``|C - p| = R w / sqrt(k^2 + w^2)``, lagging by
``atan(w / k)``; ``tvd`` cancels the error like ``exp(-k t)``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from anicov.geometry import (
    Circle,
    ConvexRegion,
    MovingBump,
    MovingMixture,
    Sensor,
    single_integrator,
    tvd,
    tvd_unicycle,
    unicycle,
)
from anicov.study.simulate import Law, Problem, track

GAIN = 1.0
DT_S = 0.05
STEPS = 300  # t = 15 s: the start's transient exp(-k t) is 3e-7 of it by then

finite = dict(allow_nan=False, allow_infinity=False)
rows = st.lists(
    st.tuples(st.floats(-10, 10, **finite), st.floats(-10, 10, **finite)), min_size=1, max_size=6
)


def _circle_problem(radius_m: float, omega_rad_s: float) -> tuple[Problem, Circle]:
    circle = Circle((0.0, 0.0), radius_m, omega_rad_s, 0.0)
    sigma_m = 0.3
    density = MovingMixture(0.0, (MovingBump(1.0, ((sigma_m**2, 0.0), (0.0, sigma_m**2)), circle),))
    region = ConvexRegion.rectangle(20.0, 20.0, origin=(-10.0, -10.0))
    return Problem(region, density, sensor=Sensor(1.0, 1.0)), circle


@pytest.mark.parametrize("radius_m, omega_rad_s", [(2.0, 0.5), (1.5, 2.0)])
def test_lloyd_lags_a_target_on_a_circle_by_the_analytic_error_and_phase(radius_m, omega_rad_s):
    problem, circle = _circle_problem(radius_m, omega_rad_s)
    run = track(problem, [[0.0, 0.0]], Law("euler", GAIN, DT_S, integrator="rk4"), 1e-12, STEPS)
    error = run.tracking_errors[-1, 0]
    expected = radius_m * omega_rad_s / math.hypot(GAIN, omega_rad_s)
    assert error == pytest.approx(expected, rel=0.01)
    mean = circle.position(run.times_s[-1])
    p = run.final_positions[0]
    lag = math.atan2(mean[1], mean[0]) - math.atan2(p[1], p[0])
    lag = (lag + math.pi) % (2 * math.pi) - math.pi
    assert math.degrees(abs(lag - math.atan(omega_rad_s / GAIN))) < 0.5


@pytest.mark.parametrize("radius_m, omega_rad_s", [(2.0, 0.5), (1.5, 2.0)])
def test_tvd_cancels_the_tracking_error_like_exp_minus_k_t(radius_m, omega_rad_s):
    problem, _ = _circle_problem(radius_m, omega_rad_s)
    run = track(problem, [[0.0, 0.0]], Law("tvd", GAIN, DT_S, integrator="rk4"), 1e-12, STEPS)
    errors = run.tracking_errors[:, 0]
    decay = errors[0] * np.exp(-GAIN * run.times_s)
    middle = run.times_s <= 8.0  # while the error is well above the integrator's floor
    np.testing.assert_allclose(errors[middle], decay[middle], rtol=1e-3)
    lloyd = radius_m * omega_rad_s / math.hypot(GAIN, omega_rad_s)
    assert errors[-1] < 0.01 * lloyd


@settings(max_examples=50, deadline=None)
@given(positions=rows, data=st.data())
def test_tvd_is_lloyd_s_descent_plus_the_centroid_rate(positions, data):
    n = len(positions)
    centroids = np.array(data.draw(rows.filter(lambda r: len(r) == n)))
    rates = np.array(data.draw(rows.filter(lambda r: len(r) == n)))
    gain = data.draw(st.floats(0.1, 5.0))
    expected = single_integrator(positions, centroids, gain) + rates
    np.testing.assert_array_equal(tvd(positions, centroids, rates, gain), expected)


@settings(max_examples=50, deadline=None)
@given(positions=rows, data=st.data())
def test_the_tvd_unicycle_is_eqs_24_25_when_the_centroid_is_still(positions, data):
    n = len(positions)
    centroids = np.array(data.draw(rows.filter(lambda r: len(r) == n)))
    headings = np.array(data.draw(st.lists(st.floats(-4, 4), min_size=n, max_size=n)))
    gain_v, gain_omega = data.draw(st.floats(0.1, 5.0)), data.draw(st.floats(0.1, 5.0))
    v, omega = tvd_unicycle(positions, headings, centroids, np.zeros((n, 2)), gain_v, gain_omega)
    v0, omega0 = unicycle(positions, headings, centroids, gain_v, gain_omega)
    np.testing.assert_allclose(v, v0, rtol=1e-12, atol=1e-12)
    # omega is gain_omega times a heading error in (-pi, pi]: a robot facing straight away
    # may turn either way (+pi and -pi), so compare the error as an angle
    np.testing.assert_allclose(
        np.exp(1j * omega / gain_omega), np.exp(1j * omega0 / gain_omega), rtol=0, atol=1e-12
    )


def test_the_tvd_unicycle_drives_along_the_desired_velocity():
    # centroid ahead and moving ahead: full speed, no turn; moving to the left (and a
    # little ahead): turn left
    v, omega = tvd_unicycle([[0.0, 0.0]], [0.0], [[1.0, 0.0]], [[0.5, 0.0]], 2.0, 1.0)
    assert v[0] == pytest.approx(2.5) and omega[0] == 0.0
    v, omega = tvd_unicycle([[0.0, 0.0]], [0.0], [[0.0, 0.0]], [[0.01, 0.3]], 2.0, 1.0)
    assert v[0] == pytest.approx(0.01) and omega[0] == pytest.approx(2 * math.atan(30.0))


def test_a_tvd_unicycle_follows_a_moving_target_closer_than_eqs_24_25():
    circle = Circle((0.0, 0.0), 2.0, 0.4, 0.0)
    dt_s, steps = 1e-3, 30_000

    def settled_error(rate_factor: float) -> float:
        p, heading, errors = np.array([[2.5, -0.5]]), np.array([1.2]), []
        for k in range(steps):
            t = k * dt_s
            target = circle.position(t)[None]
            rate = rate_factor * circle.velocity(t)[None]
            v, omega = tvd_unicycle(p, heading, target, rate, 1.0, 2.0)
            p = p + dt_s * v[:, None] * np.column_stack([np.cos(heading), np.sin(heading)])
            heading = heading + dt_s * omega
            errors.append(float(np.linalg.norm(target - p)))
        return float(np.mean(errors[steps // 2 :]))

    lloyd, tracking = settled_error(0.0), settled_error(1.0)
    assert tracking < 0.2 * lloyd
