"""The ROS 2 messages of the robot face, as frozen dataclasses with their CDR (pure).

``geometry_msgs/msg/Twist`` (commands), ``geometry_msgs/msg/PoseStamped`` and
``nav_msgs/msg/Odometry`` (poses), and the parts they are built of. Each topic type
carries, as class constants, its ROS name (``ROS_NAME``), its DDS type name
(``DDS_NAME``: the one in rmw_zenoh's key expressions) and its RIHS01 type hash
(``TYPE_HASH``, REP 2011; the value the rclpy graph of ROS 2 Kilted reports, checked by
``tests/integration/test_ros2_golden.py``). ``to_cdr()`` gives the bytes of
``rclpy.serialization.serialize_message`` of the same message (up to alignment padding,
see :mod:`anicov.ros2.cdr`); ``from_cdr(data)`` reads them back.

Construction checks shapes and types (:class:`~anicov.fields.InputError`), not
finiteness: a decoded message may hold NaN or infinities, as CDR can carry them.
:func:`anicov.ros2.face.pose_from_message` and :func:`anicov.ros2.face.twist_to_command`
refuse non-finite values where they are used.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from numbers import Integral, Real
from typing import ClassVar, Self

from anicov.fields import InputError
from anicov.ros2.cdr import CdrReader, CdrWriter

COVARIANCE_SIZE = 36
"""Entries of a row-major 6x6 covariance (x, y, z, rotation about x, y, z)."""
INT32_MIN, INT32_MAX = -(2**31), 2**31 - 1
UINT32_MAX = 2**32 - 1
NANOSECONDS_PER_SECOND = 1_000_000_000


def _set(obj, name: str, value) -> None:
    object.__setattr__(obj, name, value)


def _floats(value, length: int, name: str) -> tuple[float, ...]:
    """``value`` as a tuple of ``length`` Python floats (NaN and infinities pass)."""
    try:
        items = tuple(value)
    except TypeError:
        raise InputError(
            f"{name}: expected {length} numbers, got {type(value).__name__}", kind="bad_type"
        ) from None
    if len(items) != length:
        raise InputError(f"{name}: expected {length} numbers, got {len(items)}", kind="bad_shape")
    for i, item in enumerate(items):
        if isinstance(item, bool) or not isinstance(item, Real):
            raise InputError(f"{name}[{i}]: expected a number, got {item!r}", kind="bad_type")
    return tuple(float(item) for item in items)


def _int(value, minimum: int, maximum: int, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, Integral):
        raise InputError(f"{name}: expected an integer, got {value!r}", kind="bad_type")
    if not minimum <= value <= maximum:
        raise InputError(f"{name}: expected an integer in [{minimum}, {maximum}], got {value}")
    return int(value)


def _text(value, name: str) -> str:
    if not isinstance(value, str):
        raise InputError(f"{name}: expected a string, got {type(value).__name__}", kind="bad_type")
    if "\x00" in value:
        raise InputError(f"{name}: expected a string without NUL characters")
    return value


class _Cdr:
    """``to_cdr``/``from_cdr`` from the ``write``/``read`` of a top-level message."""

    ROS_NAME: ClassVar[str]

    def to_cdr(self) -> bytes:
        """The CDR_LE payload of this message, header included."""
        writer = CdrWriter()
        self.write(writer)
        return writer.finish()

    @classmethod
    def from_cdr(cls, data) -> Self:
        """The message in payload ``data``; :class:`InputError` if it is not one."""
        reader = CdrReader(data, cls.ROS_NAME)
        message = cls.read(reader)
        reader.done()
        return message


@dataclass(frozen=True)
class Time:
    """``builtin_interfaces/msg/Time``: ``sec`` (int32) and ``nanosec`` (uint32)."""

    sec: int = 0
    nanosec: int = 0

    def __post_init__(self) -> None:
        _set(self, "sec", _int(self.sec, INT32_MIN, INT32_MAX, "stamp.sec"))
        _set(self, "nanosec", _int(self.nanosec, 0, UINT32_MAX, "stamp.nanosec"))

    @classmethod
    def from_seconds(cls, stamp_s: float) -> Time:
        """The time ``stamp_s`` seconds (finite, in int32 seconds), to the nanosecond."""
        if isinstance(stamp_s, bool) or not isinstance(stamp_s, Real) or not math.isfinite(stamp_s):
            raise InputError(f"stamp_s: expected a finite number, got {stamp_s!r}")
        total_ns = round(stamp_s * NANOSECONDS_PER_SECOND)
        sec, nanosec = divmod(total_ns, NANOSECONDS_PER_SECOND)
        return cls(_int(sec, INT32_MIN, INT32_MAX, "stamp_s (whole seconds)"), nanosec)

    @property
    def seconds(self) -> float:
        """``sec + nanosec / 1e9``, seconds."""
        return self.sec + self.nanosec / NANOSECONDS_PER_SECOND

    def write(self, writer: CdrWriter) -> None:
        """Append the fields to ``writer``."""
        writer.write_int32(self.sec)
        writer.write_uint32(self.nanosec)

    @classmethod
    def read(cls, reader: CdrReader) -> Time:
        """The next fields of ``reader`` as a time."""
        return cls(reader.read_int32("stamp.sec"), reader.read_uint32("stamp.nanosec"))


@dataclass(frozen=True)
class Header:
    """``std_msgs/msg/Header``: a stamp and the frame the data is expressed in."""

    stamp: Time = field(default_factory=Time)
    frame_id: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.stamp, Time):
            raise InputError(
                f"header.stamp: expected a Time, got {type(self.stamp).__name__}", kind="bad_type"
            )
        _set(self, "frame_id", _text(self.frame_id, "header.frame_id"))

    def write(self, writer: CdrWriter) -> None:
        """Append the fields to ``writer``."""
        self.stamp.write(writer)
        writer.write_string(self.frame_id)

    @classmethod
    def read(cls, reader: CdrReader) -> Header:
        """The next fields of ``reader`` as a header."""
        return cls(Time.read(reader), reader.read_string("header.frame_id"))


@dataclass(frozen=True)
class Pose:
    """``geometry_msgs/msg/Pose``: a position and an orientation.

    ``position`` is (x, y, z) in metres, ``orientation`` a quaternion (x, y, z, w).
    """

    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    orientation: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)

    def __post_init__(self) -> None:
        _set(self, "position", _floats(self.position, 3, "pose.position"))
        _set(self, "orientation", _floats(self.orientation, 4, "pose.orientation"))

    def write(self, writer: CdrWriter) -> None:
        """Append the fields to ``writer``."""
        writer.write_float64_array(self.position + self.orientation)

    @classmethod
    def read(cls, reader: CdrReader) -> Pose:
        """The next fields of ``reader`` as a pose."""
        values = reader.read_float64_array(7, "pose")
        return cls(values[:3], values[3:])


@dataclass(frozen=True)
class Twist(_Cdr):
    """``geometry_msgs/msg/Twist``: a velocity in the body frame.

    ``linear`` (x, y, z) in m/s and ``angular`` (x, y, z) in rad/s (REP 103: x forward,
    y left, z up).
    """

    ROS_NAME: ClassVar[str] = "geometry_msgs/msg/Twist"
    DDS_NAME: ClassVar[str] = "geometry_msgs::msg::dds_::Twist_"
    TYPE_HASH: ClassVar[str] = (
        "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a"
    )

    linear: tuple[float, float, float] = (0.0, 0.0, 0.0)
    angular: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        _set(self, "linear", _floats(self.linear, 3, "twist.linear"))
        _set(self, "angular", _floats(self.angular, 3, "twist.angular"))

    def write(self, writer: CdrWriter) -> None:
        """Append the fields to ``writer``."""
        writer.write_float64_array(self.linear + self.angular)

    @classmethod
    def read(cls, reader: CdrReader) -> Twist:
        """The next fields of ``reader`` as a twist."""
        values = reader.read_float64_array(6, "twist")
        return cls(values[:3], values[3:])


@dataclass(frozen=True)
class PoseStamped(_Cdr):
    """``geometry_msgs/msg/PoseStamped``: a pose in the frame ``header.frame_id``."""

    ROS_NAME: ClassVar[str] = "geometry_msgs/msg/PoseStamped"
    DDS_NAME: ClassVar[str] = "geometry_msgs::msg::dds_::PoseStamped_"
    TYPE_HASH: ClassVar[str] = (
        "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8"
    )

    header: Header = field(default_factory=Header)
    pose: Pose = field(default_factory=Pose)

    def __post_init__(self) -> None:
        _typed(self.header, Header, "header")
        _typed(self.pose, Pose, "pose")

    def write(self, writer: CdrWriter) -> None:
        """Append the fields to ``writer``."""
        self.header.write(writer)
        self.pose.write(writer)

    @classmethod
    def read(cls, reader: CdrReader) -> PoseStamped:
        """The next fields of ``reader`` as a stamped pose."""
        return cls(Header.read(reader), Pose.read(reader))


@dataclass(frozen=True)
class Odometry(_Cdr):
    """``nav_msgs/msg/Odometry``: a pose and a twist, each with its covariance.

    The pose is in ``header.frame_id``, the twist in ``child_frame_id``; covariances are
    row-major 6x6 (36 entries).
    """

    ROS_NAME: ClassVar[str] = "nav_msgs/msg/Odometry"
    DDS_NAME: ClassVar[str] = "nav_msgs::msg::dds_::Odometry_"
    TYPE_HASH: ClassVar[str] = (
        "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0"
    )

    header: Header = field(default_factory=Header)
    child_frame_id: str = ""
    pose: Pose = field(default_factory=Pose)
    pose_covariance: tuple[float, ...] = (0.0,) * COVARIANCE_SIZE
    twist: Twist = field(default_factory=Twist)
    twist_covariance: tuple[float, ...] = (0.0,) * COVARIANCE_SIZE

    def __post_init__(self) -> None:
        _typed(self.header, Header, "header")
        _set(self, "child_frame_id", _text(self.child_frame_id, "child_frame_id"))
        _typed(self.pose, Pose, "pose")
        _set(
            self,
            "pose_covariance",
            _floats(self.pose_covariance, COVARIANCE_SIZE, "pose.covariance"),
        )
        _typed(self.twist, Twist, "twist")
        _set(
            self,
            "twist_covariance",
            _floats(self.twist_covariance, COVARIANCE_SIZE, "twist.covariance"),
        )

    def write(self, writer: CdrWriter) -> None:
        """Append the fields to ``writer``."""
        self.header.write(writer)
        writer.write_string(self.child_frame_id)
        self.pose.write(writer)
        writer.write_float64_array(self.pose_covariance)
        self.twist.write(writer)
        writer.write_float64_array(self.twist_covariance)

    @classmethod
    def read(cls, reader: CdrReader) -> Odometry:
        """The next fields of ``reader`` as odometry."""
        header = Header.read(reader)
        child_frame_id = reader.read_string("child_frame_id")
        pose = Pose.read(reader)
        pose_covariance = reader.read_float64_array(COVARIANCE_SIZE, "pose.covariance")
        twist = Twist.read(reader)
        twist_covariance = reader.read_float64_array(COVARIANCE_SIZE, "twist.covariance")
        return cls(header, child_frame_id, pose, pose_covariance, twist, twist_covariance)


def _typed(value, cls: type, name: str) -> None:
    if not isinstance(value, cls):
        raise InputError(
            f"{name}: expected a {cls.__name__}, got {type(value).__name__}", kind="bad_type"
        )


TOPIC_TYPES = (Twist, PoseStamped, Odometry)
"""The message types that travel on topics of the face."""
