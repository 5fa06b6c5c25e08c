"""The density process's pure parts: its config, its clock from the truth, its schedule."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from anicov.fields import InputError
from anicov.geometry import (
    Circle,
    GaussianBump,
    GaussianMixture,
    MovingBump,
    MovingMixture,
    UniformDensity,
)
from density.config import as_moving, density_config_from_dict
from density.schedule import DensitySchedule

CIRCLE = MovingMixture(
    0.1, (MovingBump(1.0, ((0.2, 0.0), (0.0, 0.2)), Circle((5.0, 5.0), 3.0, 0.5)),)
)
MOVING = {
    "kind": "gaussian_mixture",
    "base": 0.1,
    "components": [
        {
            "weight": 1.0,
            "cov": [[0.2, 0.0], [0.0, 0.2]],
            "motion": {"kind": "circle", "center": [5, 5], "radius_m": 3, "omega_rad_s": 0.5},
        }
    ],
}


def test_the_config_reads_a_moving_density_and_its_defaults():
    config = density_config_from_dict({"density": MOVING})
    assert (config.publish_rate_hz, config.time_scale, config.truth_timeout_s) == (10.0, 1.0, 1.0)
    assert (
        config.mixture.state(2.0).mixture.bumps[0].mean == CIRCLE.state(2.0).mixture.bumps[0].mean
    )
    config = density_config_from_dict(
        {"density": MOVING, "publish_rate_hz": 4, "time_scale": 2, "truth_timeout_s": 0.5}
    )
    assert (config.publish_rate_hz, config.time_scale, config.truth_timeout_s) == (4.0, 2.0, 0.5)


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({}, "density-config.density: required field is missing"),
        ({"density": MOVING, "rate_hz": 1}, "unknown field(s) ['rate_hz']"),
        ({"density": MOVING, "publish_rate_hz": 0}, "density-config.publish_rate_hz: expected"),
        ({"density": MOVING, "time_scale": -1}, "density-config.time_scale: expected"),
        ({"density": MOVING, "truth_timeout_s": math.nan}, "density-config.truth_timeout_s"),
        ({"density": {"kind": "gaussian_mixture", "base": 0, "components": []}}, "phi"),
        (
            {
                "density": {
                    **MOVING,
                    "components": [{**MOVING["components"][0], "cov": [[1, 2], [2, 1]]}],
                }
            },
            "density-config.density.components[0]",
        ),
    ],
)
def test_a_bad_config_names_the_field(data, message):
    with pytest.raises(InputError, match=None) as info:
        density_config_from_dict(data)
    assert message in str(info.value)


def test_a_static_density_stands_still():
    mixture = as_moving(GaussianMixture(0.5, (GaussianBump(2.0, (1.0, 2.0), ((1, 0), (0, 1))),)))
    state = mixture.state(7.0)
    assert not state.moving and state.mixture.bumps[0].mean == (1.0, 2.0)
    uniform = as_moving(UniformDensity(3.0)).state(1.0)
    assert uniform.mixture.base == 3.0 and not uniform.mixture.bumps


def _schedule(rate_hz=10.0, scale=1.0, timeout_s=1.0):
    return DensitySchedule(CIRCLE, rate_hz, scale, timeout_s)


def test_nothing_is_published_before_the_first_truth():
    schedule = _schedule()
    assert schedule.world_time(5.0) is None
    assert schedule.due(5.0) is None and schedule.next_s(5.0) == math.inf


def test_the_first_truth_is_a_jump_published_at_once_then_every_period():
    schedule = _schedule(rate_hz=10.0)
    schedule.on_truth(0.0, 100.0)
    assert schedule.jump_pending and schedule.next_s(100.0) == 100.0
    first = schedule.due(100.0)
    assert first.jump and first.state.time_s == 0.0
    assert schedule.due(100.05) is None
    assert schedule.next_s(100.05) == pytest.approx(100.1)
    schedule.on_truth(0.09, 100.09)
    second = schedule.due(100.1)
    assert not second.jump and second.state.time_s == pytest.approx(0.1)
    np.testing.assert_allclose(
        second.state.mixture.bumps[0].mean, CIRCLE.state(0.1).mixture.bumps[0].mean
    )


def test_the_time_is_the_worlds_extrapolated_by_the_time_scale():
    schedule = _schedule(rate_hz=2.0, scale=4.0)
    schedule.on_truth(10.0, 50.0)
    assert schedule.world_time(50.1) == pytest.approx(10.4)
    schedule.due(50.0)
    assert schedule.next_s(50.0) == pytest.approx(50.125)  # 0.5 simulated s = 0.125 wall s


def test_a_stamp_that_goes_back_is_a_restarted_world_announced_at_once():
    schedule = _schedule()
    schedule.on_truth(0.0, 0.0)
    schedule.due(0.0)
    schedule.on_truth(5.0, 5.0)
    assert schedule.due(5.0).state.time_s == 5.0
    schedule.on_truth(0.0, 5.02)
    assert schedule.jump_pending and schedule.restarts == 1
    again = schedule.due(5.02)
    assert again.jump and again.state.time_s == 0.0


def test_a_silent_world_pauses_publishing_and_resumes_without_a_jump():
    schedule = _schedule(timeout_s=0.5)
    schedule.on_truth(0.0, 0.0)
    schedule.due(0.0)
    assert schedule.due(0.6) is None and schedule.world_time(0.6) is None
    schedule.on_truth(0.7, 0.7)
    resumed = schedule.due(0.7)
    assert not resumed.jump and resumed.state.time_s == pytest.approx(0.7)
    assert schedule.next_s(0.7) == pytest.approx(0.8)  # from now, no burst to catch up


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.floats(0.0, 0.05), st.floats(-0.004, 0.004)), min_size=2, max_size=60))
def test_stamps_never_go_back_between_jumps_and_frames_keep_the_rate(steps):
    """Truth every 10-ish ms with jittered receipts; due asked every 1 ms of wall time."""
    schedule = _schedule(rate_hz=20.0)
    stamps, now, stamp = [], 0.0, 0.0
    schedule.on_truth(0.0, 0.0)
    for gap, jitter in steps:
        for _ in range(10):
            now += 0.001
            publication = schedule.due(now)
            if publication is not None:
                stamps.append((now, publication.state.time_s))
        stamp += 0.01 + gap
        schedule.on_truth(stamp, max(now, stamp + jitter))
        now = max(now, stamp + jitter)
    times = [t for _, t in stamps]
    assert times == sorted(times)
    walls = [w for w, _ in stamps]
    # Drift-free: a late frame does not shift the later ones, and there is no burst.
    assert len(walls) <= (walls[-1] - walls[0]) / 0.05 + 2
    assert all(b > a for a, b in zip(walls, walls[1:], strict=False))
