"""Round trips and validation of the wire messages."""

import dataclasses
import math

import msgpack
import numpy as np
import pytest

from anicov.fields import InputError
from anicov.geometry import Sensor
from anicov.wire import (
    MAX_PAYLOAD_BYTES,
    MESSAGE_TYPES,
    WIRE_VERSION,
    Command,
    DensityFrame,
    Event,
    PoseFrame,
    SensorState,
    Status,
    TruthFrame,
    WireError,
    WorldStatus,
    decode_message,
)


def _examples():
    return [
        TruthFrame(
            stamp_s=1.25,
            seq=7,
            radius_m=0.05,
            ids=[0, 3, 9],
            x_m=[0.1, 2.0, 3.5],
            y_m=[1.0, -2.0, 0.0],
            theta_rad=[0.0, math.pi / 2, -3.0],
        ),
        TruthFrame(stamp_s=0.0, seq=0, radius_m=0.1, ids=[], x_m=[], y_m=[], theta_rad=[]),
        PoseFrame(stamp_s=2.0, seq=60, tile=(1, 2), ids=[4], x_m=[1.5], y_m=[2.5], theta_rad=[0.3]),
        PoseFrame(stamp_s=2.0, seq=60, tile=(0, 0), ids=[], x_m=[], y_m=[], theta_rad=[]),
        Command(
            robot=3,
            seq=11,
            stamp_s=1.0,
            pose_stamp_s=0.96,
            law="single_integrator",
            vx_m_s=0.1,
            vy_m_s=-0.2,
        ),
        Command(
            robot=0,
            seq=0,
            stamp_s=1.0,
            pose_stamp_s=0.9,
            law="unicycle",
            v_m_s=0.3,
            omega_rad_s=-1.5,
        ),
        Status(
            robot=2,
            seq=5,
            stamp_s=3.0,
            position=[1.0, 2.0],
            centroid=[1.1, 2.2],
            mass=4.0,
            cost=0.75,
            cell=[[0, 0], [2, 0], [2, 3], [0, 3]],
            neighbours=[1, 3],
            certified=True,
            converged=False,
            stale=False,
            drops={"bad_type": 2},
            rate_hz=29.5,
            rx_messages={"poses": 1200, "alive": 3},
            rx_bytes={"poses": 190_000, "alive": 0},
        ),
        Status(
            robot=2,
            seq=5,
            stamp_s=3.0,
            position=[1.0, 2.0],
            centroid=[1.0, 2.0],
            mass=0.0,
            cost=0.0,
            cell=[],
            neighbours=[],
            certified=False,
            converged=False,
            stale=True,
            drops={},
            rate_hz=0.0,
        ),
        Event(stamp_s=12.5, name="kill", robot=3, detail="scheduled kill"),
        Event(stamp_s=0.0, name="start"),
        WorldStatus(
            stamp_s=4.0,
            seq=8,
            halted=[1, 2],
            collisions=[[0, 1]],
            drops={"unknown_robot": 1},
            counters={"steps": 400},
        ),
        WorldStatus(stamp_s=0.5, seq=0, halted=[], collisions=[], drops={}, counters={}),
        # -- 12: wire version 2 --
        SensorState(
            robot=4,
            seq=9,
            stamp_s=2.5,
            a=0.6,
            b=0.2,
            c=1.5,
            theta_rad=-0.4,
            mount="turret",
            consensus=[0.3, -0.8],
        ),
        SensorState(robot=0, seq=0, stamp_s=0.0, a=1, b=1, c=1, theta_rad=0, mount="world"),
        TruthFrame(
            stamp_s=1.25,
            seq=7,
            radius_m=0.05,
            ids=[0, 3, 9],
            x_m=[0.1, 2.0, 3.5],
            y_m=[1.0, -2.0, 0.0],
            theta_rad=[0.0, math.pi / 2, -3.0],
            sensor_theta_rad=[0.5, math.pi / 2 + 0.25, 3.0],
        ),
        TruthFrame(
            stamp_s=0.0,
            seq=0,
            radius_m=0.1,
            ids=[],
            x_m=[],
            y_m=[],
            theta_rad=[],
            sensor_theta_rad=[],
        ),
        Command(
            robot=3,
            seq=12,
            stamp_s=1.0,
            pose_stamp_s=0.96,
            law="single_integrator",
            vx_m_s=0.1,
            vy_m_s=-0.2,
            sensor_theta_rad=1.25,
        ),
        Command(
            robot=0,
            seq=1,
            stamp_s=1.0,
            pose_stamp_s=0.9,
            law="unicycle",
            v_m_s=0.3,
            omega_rad_s=-1.5,
            sensor_theta_rad=-2.0,
        ),
        # -- 19: the density process --
        DensityFrame(
            seq=4,
            stamp_s=2.5,
            jump=False,
            base=0.1,
            weight=[1.0, 0.5],
            mean=[[1.0, 2.0], [3.0, -1.0]],
            cov=[[0.5, 0.1, 0.4], [1.0, 0.0, 1.0]],
            velocity_m_s=[[0.1, 0.0], [0.0, -0.2]],
            weight_rate_per_s=[0.0, -0.05],
        ),
        DensityFrame(
            seq=0,
            stamp_s=0.0,
            jump=True,
            base=1.0,
            weight=[],
            mean=[],
            cov=[],
            velocity_m_s=[],
            weight_rate_per_s=[],
        ),
        Status(
            robot=2,
            seq=6,
            stamp_s=3.0,
            position=[1.0, 2.0],
            centroid=[1.1, 2.2],
            mass=4.0,
            cost=0.75,
            cell=[],
            neighbours=[],
            certified=True,
            converged=False,
            stale=False,
            drops={},
            rate_hz=20.0,
            density_stale=True,
            density_stamp_s=2.5,
        ),
    ]


def _assert_same(a, b):
    assert type(a) is type(b)
    for field in dataclasses.fields(a):
        x, y = getattr(a, field.name), getattr(b, field.name)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and x.shape == y.shape, field.name
            np.testing.assert_array_equal(x, y, err_msg=field.name)
        else:
            assert x == y and type(x) is type(y), field.name


@pytest.mark.parametrize("message", _examples(), ids=lambda m: type(m).__name__)
def test_round_trip(message):
    data = message.encode()
    _assert_same(type(message).decode(data), message)
    _assert_same(decode_message(data), message)


@pytest.mark.parametrize("message", _examples(), ids=lambda m: type(m).__name__)
def test_every_payload_carries_version_and_kind(message):
    body = msgpack.unpackb(message.encode())
    assert body["v"] == WIRE_VERSION == 2
    assert body["kind"] == message.KIND


def test_every_message_type_is_exercised():
    assert {type(m) for m in _examples()} == set(MESSAGE_TYPES.values())


def test_arrays_are_normalised_and_read_only():
    frame = _examples()[0]
    assert frame.ids.dtype == np.int64 and frame.x_m.dtype == np.float64
    with pytest.raises(ValueError):
        frame.x_m[0] = 5.0
    np.testing.assert_array_equal(frame.xy_m, [[0.1, 1.0], [2.0, -2.0], [3.5, 0.0]])
    assert len(frame) == 3


def test_command_controls_follow_the_law():
    single, unicycle = _examples()[4:6]
    assert single.controls == (0.1, -0.2)
    assert unicycle.controls == (0.3, -1.5)
    assert "v_m_s" not in msgpack.unpackb(single.encode())


def _body(message, **changes):
    body = msgpack.unpackb(message.encode())
    for key, value in changes.items():
        if value is ...:
            del body[key]
        else:
            body[key] = value
    return msgpack.packb(body)


@pytest.mark.parametrize(
    ("changes", "kind", "field"),
    [
        ({"v": 1}, "version", "v"),
        ({"v": WIRE_VERSION + 1}, "version", "v"),
        ({"v": ...}, "version", "v"),
        ({"v": True}, "version", "v"),
        ({"kind": "cmd"}, "wrong_kind", "kind"),
        ({"seq": ...}, "missing_field", "truth.seq"),
        ({"seq": "7"}, "bad_type", "truth.seq"),
        ({"seq": -1}, "bad_value", "truth.seq"),
        ({"seq": 1.0}, "bad_type", "truth.seq"),
        ({"stamp_s": True}, "bad_type", "truth.stamp_s"),
        ({"stamp_s": math.nan}, "not_finite", "truth.stamp_s"),
        ({"x_m": [1.0, math.inf, 2.0]}, "not_finite", "truth.x_m"),
        ({"x_m": [1.0, 2.0]}, "bad_shape", "truth.x_m"),
        ({"x_m": [[1.0], [2.0], [3.0]]}, "bad_shape", "truth.x_m"),
        ({"x_m": [1.0, "a", 2.0]}, "bad_type", "truth.x_m"),
        ({"x_m": 1.0}, "bad_type", "truth.x_m"),
        ({"ids": [0, 0, 1]}, "bad_value", "truth.ids"),
        ({"ids": [0, -3, 1]}, "bad_value", "truth.ids"),
        ({"ids": [0, 2**31, 1]}, "bad_value", "truth.ids"),
        ({"ids": [0, 1.5, 1]}, "bad_type", "truth.ids"),
        ({"radius_m": 0.0}, "bad_value", "truth.radius_m"),
    ],
)
def test_decode_names_the_bad_field(changes, kind, field):
    with pytest.raises(WireError) as info:
        TruthFrame.decode(_body(_examples()[0], **changes))
    assert info.value.kind == kind
    assert field in str(info.value)


def test_decode_refuses_non_msgpack_oversized_and_non_maps():
    for data, kind in [
        (b"\xc1", "not_msgpack"),
        (b"\x93\x01\x02", "not_msgpack"),  # truncated array
        (msgpack.packb([1, 2]), "bad_type"),
        (b"\x00" * (MAX_PAYLOAD_BYTES + 1), "too_large"),
        ("not bytes", "bad_type"),
    ]:
        with pytest.raises(WireError) as info:
            Event.decode(data)
        assert info.value.kind == kind


def test_command_requires_exactly_the_pair_of_its_law():
    base = {"robot": 1, "seq": 0, "stamp_s": 0.0, "pose_stamp_s": 0.0}
    with pytest.raises(InputError, match="cmd.vy_m_s"):
        Command(**base, law="single_integrator", vx_m_s=1.0)
    with pytest.raises(InputError, match="cmd.v_m_s"):
        Command(**base, law="single_integrator", vx_m_s=1.0, vy_m_s=0.0, v_m_s=1.0)
    with pytest.raises(InputError, match="cmd.law"):
        Command(**base, law="car", vx_m_s=1.0, vy_m_s=0.0)
    data = _body(_examples()[4], vx_m_s=math.nan)
    with pytest.raises(WireError) as info:
        Command.decode(data)
    assert info.value.kind == "not_finite" and "cmd.vx_m_s" in str(info.value)


def test_status_shapes_are_checked():
    status = _examples()[6]
    for changes, field in [
        ({"position": [1.0]}, "status.position"),
        ({"cell": [[0.0, 1.0, 2.0]]}, "status.cell"),
        ({"drops": {"x": -1}}, "status.drops"),
        ({"drops": [1]}, "status.drops"),
        ({"certified": 1}, "status.certified"),
        ({"rx_messages": {"poses": -1}}, "status.rx_messages"),
        ({"rx_bytes": {"poses": 1.5}}, "status.rx_bytes"),
    ]:
        with pytest.raises(WireError, match=field):
            Status.decode(_body(status, **changes))


def test_encode_refuses_payloads_the_readers_would_drop():
    huge = Event(stamp_s=0.0, name="x", detail="a" * 65536)
    assert len(huge.encode()) < MAX_PAYLOAD_BYTES
    n = MAX_PAYLOAD_BYTES // 27 + 1
    frame = TruthFrame(
        stamp_s=0.0,
        seq=0,
        radius_m=0.1,
        ids=np.arange(n),
        x_m=np.full(n, 0.1),
        y_m=np.full(n, 0.1),
        theta_rad=np.full(n, 0.1),
    )
    with pytest.raises(WireError) as info:
        frame.encode()
    assert info.value.kind == "too_large"


def test_unknown_fields_are_ignored():
    data = _body(_examples()[8], extra_field=[1, 2, 3])
    assert Event.decode(data).name == "kill"


def test_status_without_the_traffic_counters_still_decodes():
    data = _body(_examples()[6], rx_messages=..., rx_bytes=...)
    status = Status.decode(data)
    assert status.rx_messages == {} and status.rx_bytes == {}
    assert status.rate_hz == 29.5


def test_columns_are_normalised_alike_from_any_container():
    values = [0.5, 2, -1.25]  # an int among the floats
    ids = [4, 1, 7]
    for x, i in [
        (values, ids),
        (tuple(values), tuple(ids)),
        (np.array(values), np.array(ids, dtype=np.int32)),
        (np.array(values, dtype=np.float32), np.array(ids, dtype=np.uint16)),
        ([np.float64(v) for v in values], [np.int64(v) for v in ids]),
    ]:
        frame = TruthFrame(stamp_s=0, seq=0, radius_m=1, ids=i, x_m=x, y_m=x, theta_rad=x)
        assert type(frame.stamp_s) is float and type(frame.radius_m) is float
        for column, expected in [(frame.ids, ids), (frame.x_m, [0.5, 2.0, -1.25])]:
            assert column.dtype == (np.int64 if column is frame.ids else np.float64)
            assert column.tolist() == expected and not column.flags.writeable
        _assert_same(TruthFrame.decode(frame.encode()), frame)


@pytest.mark.parametrize(
    ("message", "changes", "kind", "field"),
    [
        (0, {"x_m": [1.0, True, 2.0]}, "bad_type", "truth.x_m"),
        (0, {"ids": [0, True, 2]}, "bad_type", "truth.ids"),
        (0, {"x_m": [[1.0], 2.0, 3.0]}, "bad_shape", "truth.x_m"),
        (0, {"x_m": [1.0, None, 2.0]}, "bad_type", "truth.x_m"),
        (0, {"theta_rad": [1.0, 2.0, -math.inf]}, "not_finite", "truth.theta_rad"),
        (2, {"tile": [1]}, "bad_shape", "poses.tile"),
        (2, {"tile": [1, 2.0]}, "bad_type", "poses.tile"),
        (2, {"tile": [1, 2**31]}, "bad_value", "poses.tile"),
        (6, {"cell": [[0.0, 0.0], [1.0]]}, "bad_shape", "status.cell"),
        (6, {"cell": [0.0, 1.0]}, "bad_shape", "status.cell"),
        (6, {"cell": [[0.0, 0.0], [1.0, math.nan]]}, "not_finite", "status.cell"),
        (10, {"collisions": [[0, 1.5]]}, "bad_type", "world_status.collisions"),
        (10, {"collisions": [[0, -1]]}, "bad_value", "world_status.collisions"),
    ],
)
def test_column_entries_are_checked_one_by_one(message, changes, kind, field):
    example = _examples()[message]
    with pytest.raises(WireError) as info:
        type(example).decode(_body(example, **changes))
    assert info.value.kind == kind
    assert field in str(info.value)


# -- wire version 2: sensor states, sensor set points, sensor truth -----------------------


def test_version_1_payloads_are_dropped_as_version():
    for message in _examples():
        with pytest.raises(WireError) as info:
            type(message).decode(_body(message, v=1))
        assert info.value.kind == "version"


def test_sensor_state_gives_the_geometry_sensor():
    state = _examples()[12]
    assert state.to_sensor() == Sensor(a=0.6, b=0.2, c=1.5, theta=-0.4)
    assert type(state.a) is float and state.consensus.tolist() == [0.3, -0.8]
    assert not state.consensus.flags.writeable
    assert _examples()[13].consensus is None
    assert "consensus" not in msgpack.unpackb(_examples()[13].encode())


def test_sensor_truth_column_shares_the_one_allocation_of_the_columns():
    frame = _examples()[14]
    assert frame.sensor_theta_rad.dtype == np.float64 and not frame.sensor_theta_rad.flags.writeable
    assert frame.sensor_theta_rad.base is frame.x_m.base is not None
    np.testing.assert_array_equal(frame.theta_rad, [0.0, math.pi / 2, -3.0])
    np.testing.assert_array_equal(frame.sensor_theta_rad, [0.5, math.pi / 2 + 0.25, 3.0])
    # absent, or nil on the wire: unknown
    assert _examples()[0].sensor_theta_rad is None
    assert "sensor_theta_rad" not in msgpack.unpackb(_examples()[0].encode())
    assert TruthFrame.decode(_body(frame, sensor_theta_rad=None)).sensor_theta_rad is None


def test_a_sensor_set_point_goes_with_either_law_and_leaves_the_controls_alone():
    single, unicycle = _examples()[16:18]
    assert single.controls == (0.1, -0.2) and single.sensor_theta_rad == 1.25
    assert unicycle.controls == (0.3, -1.5) and unicycle.sensor_theta_rad == -2.0
    assert _examples()[4].sensor_theta_rad is None
    assert "sensor_theta_rad" not in msgpack.unpackb(_examples()[4].encode())
    assert Command.decode(_body(single, sensor_theta_rad=None)).sensor_theta_rad is None
    assert type(Command.decode(_body(single, sensor_theta_rad=2)).sensor_theta_rad) is float


@pytest.mark.parametrize(
    ("message", "changes", "kind", "field"),
    [
        (12, {"a": 0.0}, "bad_value", "sensor.a"),
        (12, {"b": -0.5}, "bad_value", "sensor.b"),
        (12, {"c": 0}, "bad_value", "sensor.c"),
        (12, {"a": "1"}, "bad_type", "sensor.a"),
        (12, {"b": True}, "bad_type", "sensor.b"),
        (12, {"c": [1.0]}, "bad_type", "sensor.c"),
        (12, {"a": math.inf}, "not_finite", "sensor.a"),
        (12, {"c": math.nan}, "not_finite", "sensor.c"),
        (12, {"theta_rad": math.nan}, "not_finite", "sensor.theta_rad"),
        (12, {"theta_rad": -math.inf}, "not_finite", "sensor.theta_rad"),
        (12, {"theta_rad": "north"}, "bad_type", "sensor.theta_rad"),
        (12, {"theta_rad": ...}, "missing_field", "sensor.theta_rad"),
        (12, {"mount": "gimbal"}, "bad_value", "sensor.mount"),
        (12, {"mount": "World"}, "bad_value", "sensor.mount"),
        (12, {"mount": 1}, "bad_type", "sensor.mount"),
        (12, {"mount": ...}, "missing_field", "sensor.mount"),
        (12, {"consensus": [1.0]}, "bad_shape", "sensor.consensus"),
        (12, {"consensus": [1.0, 2.0, 3.0]}, "bad_shape", "sensor.consensus"),
        (12, {"consensus": [[1.0, 2.0]]}, "bad_shape", "sensor.consensus"),
        (12, {"consensus": [1.0, math.nan]}, "not_finite", "sensor.consensus"),
        (12, {"consensus": [math.inf, 0.0]}, "not_finite", "sensor.consensus"),
        (12, {"consensus": [1.0, "x"]}, "bad_type", "sensor.consensus"),
        (12, {"consensus": [1.0, False]}, "bad_type", "sensor.consensus"),
        (12, {"consensus": 1.0}, "bad_type", "sensor.consensus"),
        (12, {"consensus": {"x": 1}}, "bad_type", "sensor.consensus"),
        (12, {"robot": -1}, "bad_value", "sensor.robot"),
        (12, {"robot": 2**31}, "bad_value", "sensor.robot"),
        (12, {"seq": -1}, "bad_value", "sensor.seq"),
        (12, {"stamp_s": math.nan}, "not_finite", "sensor.stamp_s"),
        (14, {"sensor_theta_rad": [0.0, 1.0]}, "bad_shape", "truth.sensor_theta_rad"),
        (14, {"sensor_theta_rad": [0.0] * 4}, "bad_shape", "truth.sensor_theta_rad"),
        (14, {"sensor_theta_rad": [[0.0], [1.0], [2.0]]}, "bad_shape", "truth.sensor_theta_rad"),
        (14, {"sensor_theta_rad": [0.0, math.nan, 1.0]}, "not_finite", "truth.sensor_theta_rad"),
        (14, {"sensor_theta_rad": [0.0, 1.0, math.inf]}, "not_finite", "truth.sensor_theta_rad"),
        (14, {"sensor_theta_rad": [0.0, "a", 1.0]}, "bad_type", "truth.sensor_theta_rad"),
        (14, {"sensor_theta_rad": [0.0, True, 1.0]}, "bad_type", "truth.sensor_theta_rad"),
        (14, {"sensor_theta_rad": 0.5}, "bad_type", "truth.sensor_theta_rad"),
        (14, {"sensor_theta_rad": "abc"}, "bad_type", "truth.sensor_theta_rad"),
        (16, {"sensor_theta_rad": math.nan}, "not_finite", "cmd.sensor_theta_rad"),
        (16, {"sensor_theta_rad": math.inf}, "not_finite", "cmd.sensor_theta_rad"),
        (16, {"sensor_theta_rad": "1.0"}, "bad_type", "cmd.sensor_theta_rad"),
        (16, {"sensor_theta_rad": True}, "bad_type", "cmd.sensor_theta_rad"),
        (17, {"sensor_theta_rad": [1.0]}, "bad_type", "cmd.sensor_theta_rad"),
        (17, {"sensor_theta_rad": {"set": 1.0}}, "bad_type", "cmd.sensor_theta_rad"),
    ],
)
def test_sensor_fields_are_checked(message, changes, kind, field):
    example = _examples()[message]
    with pytest.raises(WireError) as info:
        type(example).decode(_body(example, **changes))
    assert info.value.kind == kind
    assert field in str(info.value)
    with pytest.raises(WireError) as info:
        decode_message(_body(example, **changes))
    assert info.value.kind == kind


def test_sensor_state_constructor_refuses_bad_values():
    base = dict(robot=1, seq=0, stamp_s=0.0, a=1.0, b=0.5, c=1.0, theta_rad=0.0, mount="body")
    with pytest.raises(InputError, match="sensor.a"):
        SensorState(**{**base, "a": -1.0})
    with pytest.raises(InputError, match="sensor.mount"):
        SensorState(**{**base, "mount": "gimbal"})
    with pytest.raises(InputError, match="sensor.consensus"):
        SensorState(**base, consensus=np.zeros(3))
    with pytest.raises(InputError, match="truth.sensor_theta_rad"):
        TruthFrame(
            stamp_s=0,
            seq=0,
            radius_m=1,
            ids=[1],
            x_m=[0],
            y_m=[0],
            theta_rad=[0],
            sensor_theta_rad=[0.0, 1.0],
        )
