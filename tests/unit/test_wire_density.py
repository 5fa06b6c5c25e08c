"""The density frame: round trips with its DensityState, refusals that never reach a cell."""

import logging
import math

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from anicov.geometry import Circle, DensityState, MovingBump, MovingMixture, Pulse
from anicov.wire import DropCounter, WireError
from anicov.wire.keys import density_key
from anicov.wire.messages import MAX_DENSITY_COMPONENTS, DensityFrame


def _frame(**changes) -> bytes:
    body = msgpack.unpackb(
        DensityFrame(
            seq=2,
            stamp_s=1.0,
            jump=False,
            base=0.0,
            weight=[1.0, 0.5],
            mean=[[1.0, 2.0], [0.0, 0.0]],
            cov=[[0.5, 0.1, 0.4], [1.0, 0.0, 2.0]],
            velocity_m_s=[[0.1, 0.0], [0.0, 0.2]],
            weight_rate_per_s=[0.0, 0.1],
        ).encode()
    )
    for key, value in changes.items():
        if value is ...:
            del body[key]
        else:
            body[key] = value
    return msgpack.packb(body)


def test_the_key_is_one_per_swarm():
    assert density_key("demo") == "anicov/demo/density"


def test_a_frame_carries_its_state_and_gives_it_back():
    mixture = MovingMixture(
        0.1,
        (
            MovingBump(
                2.0,
                ((0.3, 0.05), (0.05, 0.2)),
                Circle((5.0, 5.0), 3.0, 0.4, 0.5),
                Pulse(10.0, 4.0, floor=0.2),
            ),
        ),
    )
    state = mixture.state(1.7)
    frame = DensityFrame.decode(DensityFrame.from_state(state, seq=9, jump=True).encode())
    assert (frame.seq, frame.jump, frame.stamp_s) == (9, True, 1.7)
    back = frame.state
    assert isinstance(back, DensityState) and back.time_s == 1.7
    (bump,) = back.mixture.bumps
    (original,) = state.mixture.bumps
    assert bump.mean == original.mean and bump.cov == original.cov
    assert bump.weight == original.weight and back.mixture.base == 0.1
    np.testing.assert_array_equal(back.velocities_m_s, state.velocities_m_s)
    np.testing.assert_array_equal(back.weight_rates_per_s, state.weight_rates_per_s)


@settings(max_examples=100, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(0.0, 10.0),
            st.floats(-10.0, 10.0),
            st.floats(0.05, 4.0),
            st.floats(-0.9, 0.9),
            st.floats(-2.0, 2.0),
        ),
        min_size=1,
        max_size=5,
    ),
    st.floats(-100.0, 100.0),
)
def test_any_valid_state_round_trips_exactly(rows, stamp_s):
    weights = [max(w, 0.1) for w, *_ in rows]
    means = [[x, -x] for _, x, *_ in rows]
    covs = [[s, r * s, s] for _, _, s, r, _ in rows]
    velocities = [[v, 0.5 * v] for *_, v in rows]
    rates = [-0.5 * v for *_, v in rows]
    frame = DensityFrame(3, stamp_s, False, 0.0, weights, means, covs, velocities, rates)
    again = DensityFrame.decode(frame.encode())
    for name in ("weight", "mean", "cov", "velocity_m_s", "weight_rate_per_s"):
        np.testing.assert_array_equal(getattr(again, name), getattr(frame, name))
    probe = np.array([[0.5, 0.5], [3.0, -1.0]])
    np.testing.assert_array_equal(again.state(probe), frame.state(probe))
    np.testing.assert_array_equal(again.state.rate(probe), frame.state.rate(probe))


@pytest.mark.parametrize(
    ("changes", "kind", "field"),
    [
        ({"stamp_s": math.nan}, "not_finite", "density.stamp_s"),
        ({"seq": -1}, "bad_value", "density.seq"),
        ({"jump": 1}, "bad_type", "density.jump"),
        ({"jump": ...}, "missing_field", "density.jump"),
        ({"base": -0.1}, "bad_value", "density.base"),
        ({"weight": [1.0, -0.5]}, "bad_value", "density.weight"),
        ({"weight": [1.0, math.nan]}, "not_finite", "density.weight"),
        ({"weight": [0.0, 0.0]}, "bad_value", "density.weight"),
        ({"weight": 1.0}, "bad_type", "density.weight"),
        ({"mean": [[1.0, 2.0]]}, "bad_shape", "density.mean"),
        ({"mean": [[1.0, math.inf], [0.0, 0.0]]}, "not_finite", "density.mean"),
        ({"cov": [[-0.5, 0.0, 0.4], [1.0, 0.0, 2.0]]}, "bad_value", "density.cov[0]"),
        ({"cov": [[1.0, 2.0, 1.0], [1.0, 0.0, 2.0]]}, "bad_value", "density.cov[0]"),
        ({"cov": [[0.5, 0.0, 0.4], [1.0, 0.0, 0.0]]}, "bad_value", "density.cov[1]"),
        ({"cov": [[0.5, 0.0], [1.0, 0.0]]}, "bad_shape", "density.cov"),
        ({"cov": [[0.5, 0.0, math.nan], [1.0, 0.0, 2.0]]}, "not_finite", "density.cov"),
        ({"velocity_m_s": [[0.1, 0.0]]}, "bad_shape", "density.velocity_m_s"),
        ({"velocity_m_s": ...}, "missing_field", "density.velocity_m_s"),
        ({"weight_rate_per_s": [0.0]}, "bad_shape", "density.weight_rate_per_s"),
        ({"weight_rate_per_s": [0.0, "x"]}, "bad_type", "density.weight_rate_per_s"),
        (
            {"weight": [1.0] * (MAX_DENSITY_COMPONENTS + 1)},
            "bad_shape",
            "density.weight",
        ),
    ],
)
def test_a_bad_frame_is_refused_naming_the_field(changes, kind, field):
    with pytest.raises(WireError) as info:
        DensityFrame.decode(_frame(**changes))
    assert info.value.kind == kind
    assert str(info.value).startswith(field)


def test_a_bad_frame_is_counted_by_kind_and_never_decoded(caplog):
    drops = DropCounter(logging.getLogger("probe"))
    bad = [_frame(cov=[[1.0, 2.0, 1.0], [1.0, 0.0, 2.0]]), _frame(stamp_s=math.nan), b"\x01"]
    with caplog.at_level(logging.WARNING, logger="probe"):
        decoded = [drops.decode(DensityFrame, payload, "anicov/x/density") for payload in bad]
    assert decoded == [None, None, None]
    assert drops.snapshot() == {"bad_value": 1, "not_finite": 1, "bad_type": 1}
    assert drops.decode(DensityFrame, _frame(), "anicov/x/density").seq == 2
