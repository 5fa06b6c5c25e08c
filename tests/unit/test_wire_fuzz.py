"""Decoders raise nothing but WireError, whatever the bytes; column checkers agree with numpy."""

import math

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from anicov.fields import LITERAL as fields
from anicov.fields import InputError
from anicov.wire import (
    MESSAGE_TYPES,
    WIRE_VERSION,
    Command,
    DensityFrame,
    PoseFrame,
    SensorState,
    Status,
    TruthFrame,
    WireError,
    WorldStatus,
    decode_message,
)

DECODERS = [decode_message, *(cls.decode for cls in MESSAGE_TYPES.values())]

_scalars = (
    st.none()
    | st.booleans()
    | st.integers(min_value=-(2**63), max_value=2**64 - 1)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=8)
    | st.binary(max_size=8)
)
_objects = st.recursive(
    _scalars,
    lambda inner: (
        st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=8), inner, max_size=5)
    ),
    max_leaves=30,
)
_field_names = sorted(
    {"v", "kind", "tile"}
    | {name for cls in MESSAGE_TYPES.values() for name in cls.__dataclass_fields__}
)


def _decodes_or_wire_error(data):
    for decode in DECODERS:
        try:
            decode(data)
        except WireError as exc:
            assert exc.kind and str(exc)


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=256))
def test_random_bytes(data):
    _decodes_or_wire_error(data)


@settings(max_examples=300, deadline=None)
@given(_objects)
def test_random_msgpack_objects(obj):
    _decodes_or_wire_error(msgpack.packb(obj, use_bin_type=True))


@settings(max_examples=300, deadline=None)
@given(
    st.sampled_from(sorted(MESSAGE_TYPES)),
    st.dictionaries(st.sampled_from(_field_names), _objects, max_size=len(_field_names)),
)
def test_random_maps_with_plausible_fields(kind, body):
    """Maps that pass the version and kind checks reach the field validation."""
    body = {**body, "v": WIRE_VERSION, "kind": kind}
    _decodes_or_wire_error(msgpack.packb(body, use_bin_type=True))


_VALID = [
    Command(
        robot=1, seq=2, stamp_s=0.5, pose_stamp_s=0.4, law="unicycle", v_m_s=0.1, omega_rad_s=0.0
    ),
    PoseFrame(stamp_s=1.0, seq=3, tile=(1, 0), ids=[2], x_m=[0.5], y_m=[0.5], theta_rad=[0.0]),
    Status(
        robot=2,
        seq=5,
        stamp_s=3.0,
        position=[1.0, 2.0],
        centroid=[1.1, 2.2],
        mass=4.0,
        cost=0.75,
        cell=[[0, 0], [2, 0], [2, 3]],
        neighbours=[1, 3],
        certified=True,
        converged=False,
        stale=False,
        drops={"bad_type": 2},
        rate_hz=29.5,
    ),
    WorldStatus(stamp_s=4.0, seq=8, halted=[1], collisions=[[0, 1]], drops={}, counters={}),
    SensorState(
        robot=3,
        seq=1,
        stamp_s=0.5,
        a=0.4,
        b=0.1,
        c=1.0,
        theta_rad=0.2,
        mount="turret",
        consensus=[0.5, 0.5],
    ),
    TruthFrame(
        stamp_s=0.5,
        seq=1,
        radius_m=0.05,
        ids=[0, 1],
        x_m=[0.1, 0.2],
        y_m=[0.3, 0.4],
        theta_rad=[0.0, 1.0],
        sensor_theta_rad=[0.5, -0.5],
    ),
    Command(
        robot=1,
        seq=3,
        stamp_s=0.5,
        pose_stamp_s=0.4,
        law="single_integrator",
        vx_m_s=0.1,
        vy_m_s=0.0,
        sensor_theta_rad=0.7,
    ),
    DensityFrame(
        seq=3,
        stamp_s=1.5,
        jump=True,
        base=0.0,
        weight=[1.0, 0.2],
        mean=[[1.0, 1.0], [2.0, 0.0]],
        cov=[[0.5, 0.0, 0.5], [0.3, 0.1, 0.2]],
        velocity_m_s=[[0.3, -0.1], [0.0, 0.0]],
        weight_rate_per_s=[0.0, 0.1],
    ),
]


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(_VALID), st.data())
def test_one_field_of_a_valid_message_replaced(message, data):
    body = msgpack.unpackb(message.encode())
    field = data.draw(st.sampled_from(sorted(body)))
    body[field] = data.draw(_objects)
    _decodes_or_wire_error(msgpack.packb(body, use_bin_type=True))


@settings(max_examples=200, deadline=None)
@given(st.binary(min_size=1, max_size=64), st.integers(min_value=0, max_value=63))
def test_truncated_and_corrupted_valid_payloads(noise, cut):
    data = _VALID[0].encode()
    _decodes_or_wire_error(data[: cut % len(data)])
    _decodes_or_wire_error(data[:cut] + noise + data[cut:])


_finite_numbers = st.floats(allow_nan=False, allow_infinity=False) | st.integers(-(2**53), 2**53)


@settings(max_examples=300, deadline=None)
@given(st.lists(_finite_numbers, max_size=12), st.sampled_from([list, tuple, np.array]))
def test_float_columns_hold_what_numpy_would(values, container):
    array = fields.float_array(container(values), "x")
    expected = np.array(values, dtype=np.float64).reshape(-1)
    assert array.dtype == np.float64 and not array.flags.writeable
    np.testing.assert_array_equal(array, expected)
    floats = fields.float_list(container(values), "x")
    assert floats == expected.tolist() and all(type(v) is float for v in floats)
    for bad in (math.nan, math.inf, -math.inf):
        with pytest.raises(InputError) as info:
            fields.float_array(container([*values, bad]), "x")
        assert info.value.kind == "not_finite"


@settings(max_examples=300, deadline=None)
@given(
    st.lists(st.integers(-(2**63), 2**63 - 1), max_size=12),
    st.integers(-(2**63), 0),
    st.integers(0, 2**63 - 1),
)
def test_int_columns_are_bounded_like_numpy_would(values, minimum, maximum):
    within = all(minimum <= v <= maximum for v in values)
    try:
        array = fields.int_array(values, "ids", minimum=minimum, maximum=maximum)
    except InputError as exc:
        assert not within and exc.kind == "bad_value"
    else:
        assert within and array.dtype == np.int64 and not array.flags.writeable
        np.testing.assert_array_equal(array, np.array(values, dtype=np.int64).reshape(-1))


_angles = st.floats(-10.0, 10.0)
_lengths = st.floats(1e-3, 1e3)


@settings(max_examples=200, deadline=None)
@given(
    st.integers(0, 2**31 - 1),
    st.integers(0, 2**63 - 1),
    _finite_numbers,
    _lengths,
    _lengths,
    _lengths,
    _angles,
    st.sampled_from(["world", "turret", "body"]),
    st.none() | st.tuples(_finite_numbers, _finite_numbers),
)
def test_sensor_states_round_trip(robot, seq, stamp_s, a, b, c, theta_rad, mount, consensus):
    state = SensorState(
        robot=robot,
        seq=seq,
        stamp_s=stamp_s,
        a=a,
        b=b,
        c=c,
        theta_rad=theta_rad,
        mount=mount,
        consensus=consensus,
    )
    back = decode_message(state.encode())
    assert type(back) is SensorState and back.to_sensor() == state.to_sensor()
    assert (back.robot, back.seq, back.stamp_s, back.mount) == (robot, seq, float(stamp_s), mount)
    if consensus is None:
        assert back.consensus is None
    else:
        np.testing.assert_array_equal(back.consensus, np.array(consensus, dtype=np.float64))


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(_angles, _angles), max_size=12))
def test_truth_sensor_columns_round_trip(rows):
    n = len(rows)
    frame = TruthFrame(
        stamp_s=0.0,
        seq=0,
        radius_m=0.1,
        ids=list(range(n)),
        x_m=[0.0] * n,
        y_m=[0.0] * n,
        theta_rad=[heading for heading, _ in rows],
        sensor_theta_rad=[sensor for _, sensor in rows],
    )
    back = TruthFrame.decode(frame.encode())
    np.testing.assert_array_equal(back.theta_rad, frame.theta_rad)
    np.testing.assert_array_equal(back.sensor_theta_rad, [sensor for _, sensor in rows])
