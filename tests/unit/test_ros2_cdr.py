"""anicov.ros2's CDR against rclpy's: the same bytes, read back, and garbage refused.

rclpy's serializer (Fast CDR) leaves alignment padding as it found its buffer, so the
comparison masks the bytes :attr:`anicov.ros2.cdr.CdrWriter.padding` lists, and only them.
"""

from __future__ import annotations

import math
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from anicov.fields import InputError
from anicov.ros2.cdr import CdrReader, CdrWriter
from anicov.ros2.messages import (
    COVARIANCE_SIZE,
    TOPIC_TYPES,
    Header,
    Odometry,
    Pose,
    PoseStamped,
    Time,
    Twist,
)

pytest.importorskip("rclpy")
from geometry_msgs import msg as geometry_msgs
from nav_msgs import msg as nav_msgs
from rclpy.serialization import deserialize_message, serialize_message

pytestmark = pytest.mark.ros2

any_float = st.floats(allow_nan=True, allow_infinity=True)
finite = st.floats(allow_nan=False, allow_infinity=False)
frame_ids = st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"))
times = st.builds(Time, st.integers(-(2**31), 2**31 - 1), st.integers(0, 2**32 - 1))


def ours(floats):
    vectors3 = st.tuples(floats, floats, floats)
    twists = st.builds(Twist, vectors3, vectors3)
    poses = st.builds(Pose, vectors3, st.tuples(floats, floats, floats, floats))
    headers = st.builds(Header, times, frame_ids)
    covariances = st.lists(floats, min_size=COVARIANCE_SIZE, max_size=COVARIANCE_SIZE)
    return st.one_of(
        twists,
        st.builds(PoseStamped, headers, poses),
        st.builds(Odometry, headers, frame_ids, poses, covariances, twists, covariances),
    )


def _vector(target, values) -> None:
    target.x, target.y, target.z = values


def _pose(target, pose: Pose) -> None:
    _vector(target.position, pose.position)
    o = target.orientation
    o.x, o.y, o.z, o.w = pose.orientation


def _header(target, header: Header) -> None:
    target.stamp.sec, target.stamp.nanosec = header.stamp.sec, header.stamp.nanosec
    target.frame_id = header.frame_id


def real(message):
    """The rclpy message equal to one of ours."""
    if isinstance(message, Twist):
        result = geometry_msgs.Twist()
        _vector(result.linear, message.linear)
        _vector(result.angular, message.angular)
    elif isinstance(message, PoseStamped):
        result = geometry_msgs.PoseStamped()
        _header(result.header, message.header)
        _pose(result.pose, message.pose)
    else:
        result = nav_msgs.Odometry()
        _header(result.header, message.header)
        result.child_frame_id = message.child_frame_id
        _pose(result.pose.pose, message.pose)
        result.pose.covariance = list(message.pose_covariance)
        _vector(result.twist.twist.linear, message.twist.linear)
        _vector(result.twist.twist.angular, message.twist.angular)
        result.twist.covariance = list(message.twist_covariance)
    return result


def masked(data: bytes, padding) -> bytes:
    out = bytearray(data)
    for offset, length in padding:
        out[offset : offset + length] = bytes(length)
    return bytes(out)


@settings(max_examples=300, deadline=None)
@given(ours(any_float))
def test_to_cdr_is_rclpys_serialization(message):
    writer = CdrWriter()
    message.write(writer)
    data = writer.finish()
    assert data == message.to_cdr()
    reference = serialize_message(real(message))
    assert len(reference) == len(data)
    assert masked(reference, writer.padding) == data
    # Alignment pads by 1 to 7 bytes.
    assert all(0 < length < 8 for _, length in writer.padding)


@settings(max_examples=300, deadline=None)
@given(ours(finite))
def test_from_cdr_reads_rclpys_bytes_and_rclpy_reads_ours(message):
    reference = real(message)
    assert type(message).from_cdr(serialize_message(reference)) == message
    assert deserialize_message(message.to_cdr(), type(reference)) == reference


def test_nan_and_infinity_survive_the_round_trip():
    twist = Twist((math.nan, math.inf, -math.inf), (0.0, -0.0, 1e-310))
    back = Twist.from_cdr(serialize_message(real(twist)))
    assert struct.pack("<6d", *back.linear, *back.angular) == struct.pack(
        "<6d", *twist.linear, *twist.angular
    )


def test_the_known_bytes_of_a_twist():
    # 4-byte header, then six doubles with no padding (the header is not counted).
    data = Twist((1.0, 0, 0), (0, 0, -0.5)).to_cdr()
    assert data[:4] == bytes.fromhex("00010000")
    assert struct.unpack("<6d", data[4:]) == (1.0, 0.0, 0.0, 0.0, 0.0, -0.5)


@settings(max_examples=500, deadline=None)
@given(st.binary(max_size=800), st.sampled_from(TOPIC_TYPES))
def test_random_bytes_give_only_input_errors(data, cls):
    try:
        message = cls.from_cdr(data)
    except InputError:
        return
    assert isinstance(message, cls)


@settings(max_examples=300, deadline=None)
@given(ours(finite), st.data())
def test_damaged_payloads_give_only_input_errors(message, draw):
    data = bytearray(message.to_cdr())
    cut = draw.draw(st.integers(0, len(data) - 1))
    with pytest.raises(InputError):
        type(message).from_cdr(bytes(data[:cut]))
    with pytest.raises(InputError):
        type(message).from_cdr(bytes(data) + b"\x00")
    position = draw.draw(st.integers(0, len(data) - 1))
    data[position] = draw.draw(st.integers(0, 255))
    try:
        type(message).from_cdr(bytes(data))
    except InputError:
        pass


@pytest.mark.parametrize(
    "header, why",
    [
        (b"\x00\x00\x00\x00", "CDR_LE"),  # big endian
        (b"\x00\x07\x00\x00", "CDR_LE"),  # XCDR2 delimited, little endian
        (b"\x00\x01\x01\x00", "CDR_LE"),  # an option bit
    ],
)
def test_other_encapsulations_are_refused(header, why):
    with pytest.raises(InputError, match=why):
        Twist.from_cdr(header + bytes(48))


def test_declared_end_padding_is_accepted_and_other_trailing_bytes_are_not():
    body = PoseStamped(Header(frame_id="ab")).to_cdr()[4:]
    assert PoseStamped.from_cdr(b"\x00\x01\x00\x02" + body + b"\x00\x00") == PoseStamped(
        Header(frame_id="ab")
    )
    with pytest.raises(InputError, match="unexpected byte"):
        PoseStamped.from_cdr(b"\x00\x01\x00\x00" + body + b"\x00\x00")


@pytest.mark.parametrize(
    "string, why",
    [
        (b"\x00\x00\x00\x00", "length 0"),
        (b"\x02\x00\x00\x00ab", "terminating NUL"),
        (b"\x03\x00\x00\x00\xff\xfe\x00", "UTF-8"),
        (b"\x03\x00\x00\x00a\x00\x00", "NUL inside"),
        (b"\xff\xff\xff\xff", "truncated"),
    ],
)
def test_bad_strings_are_refused(string, why):
    reader = CdrReader(b"\x00\x01\x00\x00" + string, "test")
    with pytest.raises(InputError, match=why):
        reader.read_string("s")


def test_non_bytes_are_refused():
    with pytest.raises(InputError, match="expected CDR bytes"):
        Twist.from_cdr("0001")
