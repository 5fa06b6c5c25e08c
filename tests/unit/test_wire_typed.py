"""The typed pass of decoding gives what the general way gives, or leaves it to it.

For pose frames, sensor states and statuses :meth:`decode` first tries one typed pass
(``msgspec``); the general way (``msgpack`` and the field checkers) decides everything
that pass does not accept. So every payload must meet one of: the typed pass defers
(None), or it gives a message equal in every field (value, dtype, shape, read-only) to
the general way's, which then accepts it too.
"""

import math

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from anicov.wire import WIRE_VERSION, PoseFrame, SensorState, Status, WireError
from anicov.wire import messages as wire_messages

TYPED = (PoseFrame, SensorState, Status)


def general(cls, data):
    """The general way's message of ``data``, or the WireError it raises."""
    try:
        return wire_messages._from_body(cls, wire_messages._open(data, cls.KIND))
    except WireError as exc:
        return exc


def typed(cls, data):
    """The typed pass's message of ``data``, or None where it defers."""
    return wire_messages._TYPED[cls].decode(data)


def assert_same(cls, a, b):
    assert type(a) is type(b) is cls
    for name in cls.__dataclass_fields__:
        x, y = getattr(a, name), getattr(b, name)
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            assert isinstance(x, np.ndarray) and isinstance(y, np.ndarray), name
            assert x.dtype == y.dtype and x.shape == y.shape, name
            assert x.flags.writeable == y.flags.writeable is False, name
            np.testing.assert_array_equal(x, y, err_msg=name)
        else:
            assert type(x) is type(y), name
            assert x == y or (x != x and y != y), name


def check(cls, body_or_bytes):
    data = (
        body_or_bytes
        if isinstance(body_or_bytes, bytes)
        else msgpack.packb(body_or_bytes, use_bin_type=True)
    )
    fast, slow = typed(cls, data), general(cls, data)
    if fast is not None:
        assert not isinstance(slow, WireError), (
            f"typed accepted what the general way refused: {slow}"
        )
        assert_same(cls, fast, slow)
    decoded = None
    try:
        decoded = cls.decode(data)
    except WireError as exc:
        assert isinstance(slow, WireError) and (exc.kind, str(exc)) == (slow.kind, str(slow))
    if decoded is not None:
        assert_same(cls, decoded, slow)
    return fast


_floats = (
    st.floats(allow_nan=True, allow_infinity=True)
    | st.floats(-1e6, 1e6)
    | st.integers(-(2**63), 2**64 - 1)
    | st.booleans()
    | st.none()
    | st.text(max_size=3)
)
_good_floats = st.floats(-1e3, 1e3) | st.integers(-1000, 1000)
_ints = (
    st.integers(-5, 2**64 - 1)
    | st.integers(0, 100)
    | st.just(2**31 - 1)
    | st.just(2**31)
    | st.floats(0, 10)
    | st.booleans()
    | st.none()
)
_good_ints = st.integers(0, 50)


def _maybe(good, bad):
    """Mostly good values, sometimes anything."""
    return st.integers(0, 7).flatmap(lambda i: bad if i == 7 else good)


def _columns(n_max=4):
    return st.lists(_maybe(_good_floats, _floats), max_size=n_max)


def _body(kind, fields):
    """A map of the common header and ``fields``, sometimes one left out, sometimes more."""
    header = {
        "v": _maybe(st.just(WIRE_VERSION), st.just(1) | st.just(True) | st.just(2.0)),
        "kind": _maybe(st.just(kind), st.just("status") | st.just(b"poses") | st.none()),
    }
    strategies = {**header, **fields}
    names = sorted(strategies)

    def mangled(draw_body):
        body, left_out, extra = draw_body
        for name in left_out:
            body.pop(name)
        body.update(extra)
        return body

    return st.tuples(
        st.fixed_dictionaries(strategies),
        st.integers(0, 7).flatmap(
            lambda i: st.lists(st.sampled_from(names), max_size=1) if i == 7 else st.just([])
        ),
        st.dictionaries(
            st.sampled_from(["extra", "note"]),
            st.integers(-(2**63), 2**64 - 1) | st.text(max_size=3),
            max_size=1,
        ),
    ).map(mangled)


def _pose_fields(n):
    """Pose frame fields for ``n`` robots, each column sometimes of another length."""
    return {
        "stamp_s": _maybe(_good_floats, _floats),
        "seq": _maybe(_good_ints, _ints),
        "tile": _maybe(st.lists(_good_ints, min_size=2, max_size=2), st.lists(_ints, max_size=3)),
        "ids": _maybe(
            st.lists(_good_ints, min_size=n, max_size=n, unique=True), st.lists(_ints, max_size=4)
        ),
        **{
            name: _maybe(st.lists(_good_floats, min_size=n, max_size=n), _columns())
            for name in ("x_m", "y_m", "theta_rad")
        },
    }


_pose_bodies = st.integers(0, 4).flatmap(lambda n: _body("poses", _pose_fields(n)))
_sensor_bodies = _body(
    "sensor",
    {
        "robot": _maybe(_good_ints, _ints),
        "seq": _maybe(_good_ints, _ints),
        "stamp_s": _maybe(_good_floats, _floats),
        "a": _maybe(st.floats(0.1, 3), _floats),
        "b": _maybe(st.floats(0.1, 3), _floats),
        "c": _maybe(st.just(1.0), _floats),
        "theta_rad": _maybe(_good_floats, _floats),
        "mount": _maybe(st.sampled_from(["world", "turret", "body"]), st.text(max_size=3)),
        "consensus": _maybe(
            st.lists(_good_floats, min_size=2, max_size=2) | st.none(), _columns(3)
        ),
    },
)
_counts = st.dictionaries(
    _maybe(st.text(max_size=8), st.text(min_size=60, max_size=70)), _maybe(_good_ints, _ints)
)
_status_bodies = _body(
    "status",
    {
        "robot": _maybe(_good_ints, _ints),
        "seq": _maybe(_good_ints, _ints),
        "stamp_s": _maybe(_good_floats, _floats),
        "position": _maybe(st.lists(_good_floats, min_size=2, max_size=2), _columns(3)),
        "centroid": _maybe(st.lists(_good_floats, min_size=2, max_size=2), _columns(3)),
        "mass": _maybe(st.floats(0, 10), _floats),
        "cost": _maybe(_good_floats, _floats),
        "cell": _maybe(
            st.lists(st.lists(_good_floats, min_size=2, max_size=2), max_size=4),
            st.lists(_columns(3), max_size=3),
        ),
        "neighbours": _maybe(st.lists(_good_ints, max_size=4), st.lists(_ints, max_size=3)),
        "certified": _maybe(st.booleans(), st.integers(0, 1)),
        "converged": _maybe(st.booleans(), st.none()),
        "stale": st.booleans(),
        "drops": _maybe(_counts, st.none() | st.lists(_good_ints)),
        "rate_hz": _maybe(st.floats(0, 20), _floats),
        "rx_messages": _counts,
        "rx_bytes": _maybe(_counts, st.none()),
        "density_stale": _maybe(st.booleans() | st.none(), st.integers(0, 1)),
        "density_stamp_s": _maybe(_good_floats | st.none(), _floats),
    },
)


@settings(max_examples=400, deadline=None)
@given(_pose_bodies)
def test_pose_frames_typed_or_deferred(body):
    check(PoseFrame, body)


@settings(max_examples=300, deadline=None)
@given(_sensor_bodies)
def test_sensor_states_typed_or_deferred(body):
    check(SensorState, body)


@settings(max_examples=300, deadline=None)
@given(_status_bodies)
def test_statuses_typed_or_deferred(body):
    check(Status, body)


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(TYPED), st.binary(max_size=64))
def test_random_bytes_typed_or_deferred(cls, data):
    check(cls, data)


def _valid(cls):
    if cls is PoseFrame:
        return PoseFrame(
            stamp_s=1.5, seq=7, tile=(1, 2), ids=[3, 9], x_m=[1, 2.5], y_m=[0, 1], theta_rad=[0, 3]
        )
    if cls is SensorState:
        return SensorState(
            robot=4, seq=1, stamp_s=2.0, a=2, b=1, c=1, theta_rad=0.5, mount="turret",
            consensus=[0.1, 0.2],
        )  # fmt: skip
    return Status(
        robot=2, seq=0, stamp_s=1.0, position=[1, 2], centroid=[1.5, 2], mass=0.5, cost=0.1,
        cell=[[0, 0], [1, 0], [1, 1]], neighbours=[1, 3], certified=True, converged=False,
        stale=False, drops={"duplicate": 2}, rate_hz=12.0, rx_messages={"poses": 9},
        rx_bytes={"poses": 900}, density_stale=False, density_stamp_s=0.5,
    )  # fmt: skip


@pytest.mark.parametrize("cls", TYPED)
def test_valid_messages_take_the_typed_pass(cls):
    """The hot path is the typed pass: a valid message never falls back."""
    data = _valid(cls).encode()
    assert check(cls, data) is not None
    assert check(cls, bytearray(data)) is None  # (not bytes: the general way, same result)


@pytest.mark.parametrize("cls", TYPED)
def test_a_repeated_key_counts_its_last_value_both_ways(cls):
    body = msgpack.unpackb(_valid(cls).encode())
    data = msgpack.packb(body)
    # The map with one more entry, "seq": 99, after the others: the last one counts.
    if data[0] == 0xDE:  # a map16
        head, rest = b"\xde" + (int.from_bytes(data[1:3]) + 1).to_bytes(2), data[3:]
    else:
        assert 0x80 <= data[0] <= 0x8E  # a fixmap
        head, rest = bytes([data[0] + 1]), data[1:]
    repeated = head + rest + msgpack.packb("seq") + msgpack.packb(99)
    fast = check(cls, repeated)
    assert fast is not None and fast.seq == 99


@pytest.mark.parametrize(
    ("cls", "name", "value"),
    [
        (PoseFrame, "x_m", [math.inf, 1.0]),
        (PoseFrame, "ids", [3, 3]),
        (PoseFrame, "y_m", [1.0]),
        (PoseFrame, "x_m", [1e308, 1e308]),  # finite, but their sum overflows: deferred
        (SensorState, "a", math.nan),
        (SensorState, "consensus", [math.inf, 0.0]),
        (Status, "cell", [[0.0, math.nan]]),
        (Status, "density_stamp_s", -math.inf),
    ],
)
def test_what_the_typed_pass_leaves_to_the_general_way(cls, name, value):
    body = msgpack.unpackb(_valid(cls).encode())
    body[name] = value
    assert check(cls, body) is None
