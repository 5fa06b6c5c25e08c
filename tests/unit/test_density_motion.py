"""Densities that move: paths, pulses, d phi / d t and the exact centroid rate dC/dt."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from anicov.fields import LITERAL, PROSE, InputError, density_to_dict
from anicov.geometry import (
    Circle,
    ConvexRegion,
    DensityState,
    GaussianBump,
    GaussianMixture,
    Linear,
    MovingBump,
    MovingMixture,
    PolygonSoup,
    Pulse,
    Sensor,
    Stationary,
    Waypoints,
    partition,
)
from anicov.geometry.moments import cell_centroids

from .strategies import convex_regions, positions_in

STEP_S = 1e-3  # finite-difference step in time


def _centroids(density: MovingMixture, soup: PolygonSoup, t_s: float) -> np.ndarray:
    state = density.state(t_s)
    about = np.array([p.mean(axis=0) for p in soup.polygons()])
    moments = state.moments(soup, origins=about)
    return about + cell_centroids(moments, soup, state.max_value, about)


def _richardson(f, t_s: float, h: float = STEP_S):
    """Central difference of ``f`` at ``t_s`` with one Richardson step: O(h^4)."""
    coarse = (f(t_s + h) - f(t_s - h)) / (2 * h)
    fine = (f(t_s + h / 2) - f(t_s - h / 2)) / h
    return (4 * fine - coarse) / 3


@st.composite
def paths(draw, region: ConvexRegion):
    xmin, ymin, xmax, ymax = region.bounds
    point = (draw(st.floats(xmin - 1, xmax + 1)), draw(st.floats(ymin - 1, ymax + 1)))
    kind = draw(st.sampled_from(["stationary", "linear", "circle", "waypoints"]))
    speed = st.floats(-2.0, 2.0)
    if kind == "stationary":
        return Stationary(point)
    if kind == "linear":
        return Linear(point, (draw(speed), draw(speed)))
    if kind == "circle":
        return Circle(
            point, draw(st.floats(0.2, 4.0)), draw(speed), draw(st.floats(-math.pi, math.pi))
        )
    count = draw(st.integers(2, 4))
    points = [(draw(st.floats(xmin, xmax)), draw(st.floats(ymin, ymax))) for _ in range(count)]
    loop = draw(st.booleans())
    closed = points + points[:1] if loop else points
    assume(all(math.dist(a, b) > 0.1 for a, b in zip(closed, closed[1:], strict=False)))
    return Waypoints(tuple(points), draw(st.floats(0.1, 2.0)), loop)


@st.composite
def moving_mixtures(draw, region: ConvexRegion) -> MovingMixture:
    bumps = []
    for _ in range(draw(st.integers(1, 3))):
        sx, sy = draw(st.floats(0.3, 3.0)), draw(st.floats(0.3, 3.0))
        rho = draw(st.floats(-0.8, 0.8))
        cov = ((sx * sx, rho * sx * sy), (rho * sx * sy, sy * sy))
        pulse = None
        if draw(st.booleans()):
            period = draw(st.floats(1.0, 10.0))
            pulse = Pulse(
                period,
                period * draw(st.floats(0.2, 1.0)),
                draw(st.floats(-5.0, 5.0)),
                draw(st.floats(0.0, 1.0)),
            )
        bumps.append(MovingBump(draw(st.floats(0.1, 5.0)), cov, draw(paths(region)), pulse))
    return MovingMixture(draw(st.floats(0.05, 1.0)), tuple(bumps))


def _smooth_at(density: MovingMixture, t_s: float, margin_s: float) -> bool:
    """Whether no waypoint corner and no pulse edge is within ``margin_s`` of ``t_s``."""
    for bump in density.bumps:
        path = bump.path
        if isinstance(path, Waypoints):
            for t in (t_s - margin_s, t_s + margin_s):
                if path._segment(t)[0] != path._segment(t_s)[0]:
                    return False
            s = path.speed_m_s * t_s
            if not path.loop and not (margin_s * path.speed_m_s < s < path.length_m - margin_s):
                return False
        pulse = bump.modulation
        if pulse is not None:
            tau = (t_s - pulse.start_s) % pulse.period_s
            edges = (0.0, pulse.width_s, pulse.period_s)
            if min(abs(tau - e) for e in edges) < margin_s:
                return False
    return True


# -- the exact centroid rate against finite differences of the exact centroid -----------


@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_centroid_rate_matches_a_finite_difference_of_the_exact_centroid(data):
    region = data.draw(convex_regions())
    density = data.draw(moving_mixtures(region))
    t_s = data.draw(st.floats(0.0, 20.0))
    assume(_smooth_at(density, t_s, 2 * STEP_S))
    positions = data.draw(positions_in(region, min_count=1, max_count=6, min_gap=0.1))
    soup = partition(Sensor(2.0, 1.0, 1.0, 0.4), region, positions, density.at(t_s)).soup
    exact = density.state(t_s).centroid_rates(soup)
    numeric = _richardson(lambda t: _centroids(density, soup, t), t_s)
    scale = float(np.max(np.abs(exact)))
    # Below ~1e-4 m/s (a cell in a bump's far tail) the difference quotient's own round-off
    # (~1e-11 m/s) is no longer a millionth of the rate.
    assume(scale > 1e-4)
    assert np.max(np.abs(numeric - exact)) <= 1e-6 * scale


def test_centroid_rate_of_a_small_bump_far_inside_is_its_mean_velocity():
    region = ConvexRegion.rectangle(20.0, 20.0, origin=(-10.0, -10.0))
    circle = Circle((0.0, 0.0), 3.0, 0.8, 0.2)
    density = MovingMixture(0.0, (MovingBump(1.0, ((0.09, 0.0), (0.0, 0.09)), circle),))
    soup = PolygonSoup.from_polygons([region.vertices])
    for t_s in (0.0, 1.0, 2.5):
        rate = density.state(t_s).centroid_rates(soup)[0]
        np.testing.assert_allclose(rate, circle.velocity(t_s), rtol=1e-12, atol=1e-12)


def test_the_one_pass_moments_equal_the_mixture_s():
    region = ConvexRegion.rectangle(6.0, 4.0)
    density = MovingMixture(
        0.2,
        (
            MovingBump(2.0, ((0.5, 0.1), (0.1, 0.4)), Linear((1.0, 1.0), (0.5, 0.2))),
            MovingBump(0.0, ((1.0, 0.0), (0.0, 1.0)), Stationary((4.0, 3.0)), Pulse(4.0, 2.0)),
        ),
    )
    cells = partition(
        Sensor(1.0, 1.0), region, [[1.0, 1.0], [3.0, 2.0], [5.0, 3.0]], density.at(0.5)
    )
    state = density.state(0.5)
    moments, rates = state.moments_and_centroid_rates(cells.soup, cells.positions)
    static = state.mixture.moments(cells.soup, cells.positions)
    np.testing.assert_allclose(moments.mass, static.mass, rtol=1e-14)
    np.testing.assert_allclose(moments.first, static.first, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(moments.second, static.second, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(rates, state.centroid_rates(cells.soup), rtol=1e-9, atol=1e-14)


def test_a_cell_without_mass_and_an_empty_cell_have_a_zero_centroid_rate():
    density = MovingMixture(
        0.0, (MovingBump(1.0, ((0.01, 0.0), (0.0, 0.01)), Linear((0.0, 0.0), (1.0, 0.0))),)
    )
    far = np.array([[50.0, 50.0], [51.0, 50.0], [51.0, 51.0], [50.0, 51.0]])
    soup = PolygonSoup.from_polygons([far, np.zeros((0, 2))])
    assert np.all(density.state(0.0).centroid_rates(soup) == 0.0)


# -- phi(q, t) and d phi / d t ---------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_phi_and_its_time_derivative_match_finite_differences(data):
    region = data.draw(convex_regions())
    density = data.draw(moving_mixtures(region))
    t_s = data.draw(st.floats(0.0, 20.0))
    assume(_smooth_at(density, t_s, 2 * STEP_S))
    points = data.draw(positions_in(region, min_count=1, max_count=8))
    exact = density.rate(points, t_s)
    numeric = _richardson(lambda t: density(points, t), t_s)
    assert np.max(np.abs(numeric - exact)) <= 1e-6 * max(density.max_value, 1e-300)
    # the snapshot is the static mixture of the parameters at t
    np.testing.assert_allclose(density(points, t_s), density.at(t_s)(points), rtol=1e-15)


def test_paths_are_where_they_say_at_their_landmarks():
    circle = Circle((1.0, 2.0), 2.0, math.pi / 2, 0.0)
    np.testing.assert_allclose(circle.position(1.0), [1.0, 4.0], atol=1e-15)
    np.testing.assert_allclose(circle.velocity(0.0), [0.0, math.pi], atol=1e-15)
    line = Linear((1.0, 1.0), (0.5, -1.0))
    np.testing.assert_allclose(line.position(2.0), [2.0, -1.0])
    square = Waypoints(((0.0, 0.0), (2.0, 0.0), (2.0, 2.0), (0.0, 2.0)), 1.0, loop=True)
    assert square.length_m == 8.0
    np.testing.assert_allclose(square.position(3.0), [2.0, 1.0])
    np.testing.assert_allclose(square.velocity(3.0), [0.0, 1.0])
    np.testing.assert_allclose(square.position(11.0), [2.0, 1.0])  # once round, and on
    np.testing.assert_allclose(square.velocity(2.0), [0.0, 1.0])  # the next segment's
    open_path = Waypoints(((0.0, 0.0), (3.0, 4.0)), 1.0, loop=False)
    np.testing.assert_allclose(open_path.position(10.0), [3.0, 4.0])
    np.testing.assert_allclose(open_path.velocity(10.0), [0.0, 0.0])
    np.testing.assert_allclose(open_path.position(-1.0), [0.0, 0.0])


def test_a_pulse_rises_to_one_and_falls_to_its_floor():
    pulse = Pulse(period_s=10.0, width_s=4.0, start_s=1.0, floor=0.25)
    assert pulse.factor(1.0) == pytest.approx(0.25)
    assert pulse.factor(3.0) == pytest.approx(1.0)
    assert pulse.factor(8.0) == 0.25 and pulse.rate(8.0) == 0.0
    assert pulse.factor(13.0) == pytest.approx(1.0)
    numeric = (pulse.factor(2.0 + 1e-6) - pulse.factor(2.0 - 1e-6)) / 2e-6
    assert pulse.rate(2.0) == pytest.approx(numeric, rel=1e-7)


# -- extrapolation: what a reader of a published density does -------------------------


def test_extrapolation_is_exact_for_linear_motion_and_second_order_on_a_circle():
    linear = MovingMixture(
        0.1, (MovingBump(1.0, ((0.5, 0.0), (0.0, 0.5)), Linear((0.0, 0.0), (1.0, 2.0))),)
    )
    ahead = linear.state(1.0).extrapolated(3.5)
    assert ahead.time_s == 3.5
    np.testing.assert_allclose(ahead.mixture.bumps[0].mean, linear.at(3.5).bumps[0].mean)
    circle = Circle((0.0, 0.0), 2.0, 0.5)
    moving = MovingMixture(0.1, (MovingBump(1.0, ((0.5, 0.0), (0.0, 0.5)), circle),))
    for dt in (0.1, 0.05):
        guess = np.array(moving.state(1.0).extrapolated(1.0 + dt).mixture.bumps[0].mean)
        error = np.linalg.norm(guess - circle.position(1.0 + dt))
        # |mu(t + dt) - mu(t) - mu_dot dt| = 2 R sin(w dt / 2)^2 to first order in dt
        assert error == pytest.approx(circle.radius_m * (0.5 * dt) ** 2 / 2, rel=0.02)


def test_extrapolated_weights_stop_at_zero_and_never_leave_phi_zero_everywhere():
    mixture = GaussianMixture(0.0, (GaussianBump(1.0, (0.0, 0.0), ((1.0, 0.0), (0.0, 1.0))),))
    state = DensityState(mixture, [[0.0, 0.0]], [-0.5], 10.0)
    assert state.extrapolated(11.0).mixture.bumps[0].weight == pytest.approx(0.5)
    gone = state.extrapolated(14.0)  # would be -1: phi would vanish, so it is held
    assert gone.mixture.bumps[0].weight == 1.0 and gone.weight_rates_per_s[0] == 0.0
    floor = GaussianMixture(0.1, mixture.bumps)
    clipped = DensityState(floor, [[0.0, 0.0]], [-0.5], 10.0).extrapolated(14.0)
    assert clipped.mixture.bumps[0].weight == 0.0 and clipped.weight_rates_per_s[0] == 0.0


def test_a_still_state_does_not_move_and_is_the_mixture_as_a_density():
    mixture = GaussianMixture(0.5, (GaussianBump(1.0, (1.0, 1.0), ((1.0, 0.0), (0.0, 1.0))),))
    state = DensityState.still(mixture, 2.0)
    assert not state.moving
    points = np.array([[0.0, 0.0], [1.0, 1.5]])
    np.testing.assert_array_equal(state(points), mixture(points))
    assert np.all(state.rate(points) == 0.0)
    assert state.max_value == mixture.max_value
    cells = partition(Sensor(1.0, 1.0), ConvexRegion.rectangle(3.0, 3.0), [[1, 1], [2, 2]], state)
    np.testing.assert_array_equal(
        cells.mass,
        partition(
            Sensor(1.0, 1.0), ConvexRegion.rectangle(3.0, 3.0), [[1, 1], [2, 2]], mixture
        ).mass,
    )


# -- validation -------------------------------------------------------------------------


@pytest.mark.parametrize(
    "build, field",
    [
        (lambda: Pulse(2.0, 3.0), "modulation.width_s"),
        (lambda: Pulse(2.0, 1.0, floor=1.5), "modulation.floor"),
        (lambda: Circle((0.0, 0.0), 0.0, 1.0), "motion.radius_m"),
        (lambda: Waypoints(((0.0, 0.0), (0.0, 0.0)), 1.0), "motion.points[1]"),
        (lambda: Waypoints(((0.0, 0.0), (1.0, 0.0)), -1.0), "motion.speed_m_s"),
        (lambda: Linear((0.0, 0.0), (math.nan, 0.0)), "motion.velocity_m_s"),
        (lambda: DensityState.still(GaussianMixture(1.0, ()), math.inf), "time_s"),
        (
            lambda: MovingMixture(
                0.0, (MovingBump(1.0, ((1.0, 0.0), (0.0, 1.0)), Stationary((0, 0)), Pulse(1, 1)),)
            ),
            "density",
        ),
    ],
)
def test_bad_motions_are_refused_naming_the_field(build, field):
    with pytest.raises(ValueError, match=f"^{re.escape(field)}"):
        build()


MOVING_TABLE = {
    "kind": "gaussian_mixture",
    "base": 0.1,
    "components": [
        {"weight": 1.0, "mean": [1.0, 1.0], "cov": [[0.5, 0.0], [0.0, 0.5]]},
        {
            "weight": 2.0,
            "mean": [1.0, 2.0],
            "cov": [[0.5, 0.1], [0.1, 0.5]],
            "motion": {"kind": "linear", "velocity_m_s": [0.1, -0.2]},
        },
        {
            "weight": 2.0,
            "cov": [[0.3, 0.0], [0.0, 0.3]],
            "motion": {
                "kind": "circle",
                "center": [2.0, 2.0],
                "radius_m": 1.0,
                "omega_rad_s": 0.5,
                "phase_rad": 0.25,
            },
            "modulation": {
                "kind": "pulse",
                "period_s": 6.0,
                "width_s": 3.0,
                "start_s": 0.5,
                "floor": 0.2,
            },
        },
        {
            "weight": 1.0,
            "cov": [[0.3, 0.0], [0.0, 0.3]],
            "motion": {
                "kind": "waypoints",
                "points": [[0.0, 0.0], [3.0, 0.0], [3.0, 3.0]],
                "speed_m_s": 0.5,
                "loop": True,
            },
        },
    ],
}


def test_a_moving_density_table_round_trips_through_density_to_dict():
    density = PROSE.density(MOVING_TABLE, "density", moving=True)
    assert isinstance(density, MovingMixture)
    assert density_to_dict(density) == MOVING_TABLE
    assert LITERAL.density(density_to_dict(density), moving=True) == density


def test_a_mixture_without_motion_stays_static_and_motion_needs_moving():
    static = {key: value for key, value in MOVING_TABLE.items() if key != "components"}
    static["components"] = MOVING_TABLE["components"][:1]
    assert isinstance(PROSE.density(static, moving=True), GaussianMixture)
    with pytest.raises(InputError, match=r"^density\.components\[1\]\.motion: a moving density"):
        PROSE.density(MOVING_TABLE)


@pytest.mark.parametrize(
    "component, message",
    [
        (
            {"weight": 1.0, "mean": [0, 0], "cov": [[1, 0], [0, 1]], "motion": {"kind": "spin"}},
            r"^density\.components\[0\]\.motion\.kind: expected one of 'linear'",
        ),
        (
            {
                "weight": 1.0,
                "mean": [0, 0],
                "cov": [[1, 0], [0, 1]],
                "motion": {"kind": "circle", "center": [0, 0], "radius_m": 1, "omega_rad_s": 1},
            },
            r"^density\.components\[0\]\.mean: not used with motion kind 'circle'",
        ),
        (
            {"weight": 1.0, "cov": [[1, 0], [0, 1]], "motion": {"kind": "linear"}},
            r"^density\.components\[0\]\.mean: required field is missing",
        ),
        (
            {
                "weight": 1.0,
                "cov": [[1, 0], [0, 1]],
                "motion": {"kind": "waypoints", "points": [[0, 0], [0, 0]], "speed_m_s": 1},
            },
            r"^density\.components\[0\]\.motion\.points\[1\]: expected a point other",
        ),
        (
            {
                "weight": 1.0,
                "mean": [0, 0],
                "cov": [[1, 0], [0, 1]],
                "modulation": {"kind": "pulse", "period_s": 1.0, "width_s": 2.0},
            },
            r"^density\.components\[0\]\.modulation\.width_s: expected a number <= period_s",
        ),
        (
            {
                "weight": 1.0,
                "mean": [0, 0],
                "cov": [[1, 0], [0, 1]],
                "modulation": {"kind": "pulse", "period_s": 1.0, "width_s": 1.0, "floor": -1},
            },
            r"^density\.components\[0\]\.modulation\.floor: expected a number >= 0",
        ),
    ],
)
def test_bad_motion_tables_are_refused_naming_the_field(component, message):
    table = {"kind": "gaussian_mixture", "base": 0.1, "components": [component]}
    with pytest.raises(InputError, match=message):
        PROSE.density(table, "density", moving=True)


def test_a_moved_bump_shares_its_covariance_factors_and_equals_a_new_one():
    from anicov.geometry.density import GaussianBump

    bump = GaussianBump(1.5, (1.0, 2.0), ((0.5, 0.1), (0.1, 0.3)))
    factor = bump.chol_inv
    moved = bump.moved(0.7, (3.0, -1.0))
    fresh = GaussianBump(0.7, (3.0, -1.0), ((0.5, 0.1), (0.1, 0.3)))
    assert moved.chol_inv is factor
    assert (moved.weight, moved.mean, moved.cov) == (fresh.weight, fresh.mean, fresh.cov)
    np.testing.assert_array_equal(moved.chol, fresh.chol)
    with pytest.raises(ValueError, match="moved"):
        bump.moved(float("nan"), (0.0, 0.0))
