"""The ROS 2 face of a robot (REP 103, REP 105), pure: names, frames, commands, poses.

One namespace per robot, from a pattern (default ``robot_{id}``: robot 1 is
``/robot_1``). Under it:

- ``cmd_vel``: ``geometry_msgs/msg/Twist`` in the body frame (x forward, y left, z up),
  QoS :data:`CMD_QOS` (reliable, volatile, depth 10). A unicycle uses ``linear.x`` and
  ``angular.z``; a single integrator (a holonomic base) ``linear.x`` and ``linear.y``,
  the world-frame velocity rotated into the body frame by the robot's yaw.
- ``pose`` (``geometry_msgs/msg/PoseStamped``, frame ``map``) or ``odom``
  (``nav_msgs/msg/Odometry``, pose in ``map``, twist in ``base_link``), QoS
  :data:`POSE_QOS` (best effort, depth 5: ROS 2's sensor-data profile).

Commands here are what :class:`agents.core.Decision` and
:class:`sim_world.commands.CommandTable` hold: a law (``"single_integrator"`` or
``"unicycle"``, :data:`anicov.wire.LAWS`) and its two controls, ``(vx_m_s, vy_m_s)`` in
the world frame or ``(v_m_s, omega_rad_s)``.

A scenario's ``[ros2]`` table (:meth:`Ros2Face.from_dict`)::

    [ros2]
    transport = "rclpy"             # or "rmw_zenoh"
    domain_id = 0                   # ROS_DOMAIN_ID, 0..232
    namespace = "robot_{id}"        # one {id}: the robot id
    cmd_topic = "cmd_vel"           # relative to the namespace
    pose_type = "pose_stamped"      # or "odometry"
    pose_topic = "pose"             # default "odom" with pose_type = "odometry"
    frame_id = "map"                # the poses' frame; may hold {id}
    child_frame_id = "base_link"    # odometry's body frame; may hold {id}
"""

from __future__ import annotations

import math
import re
from dataclasses import asdict, dataclass
from typing import Any

from anicov.fields import LITERAL, PROSE, InputError, child
from anicov.ros2.messages import Header, Odometry, Pose, PoseStamped, Time, Twist
from anicov.wire import LAW_SINGLE_INTEGRATOR, LAW_UNICYCLE, LAWS, MAX_ROBOT_ID

TRANSPORTS = ("rclpy", "rmw_zenoh")
POSE_TYPES = ("pose_stamped", "odometry")
DEFAULT_POSE_TOPICS = {"pose_stamped": "pose", "odometry": "odom"}
MAX_DOMAIN_ID = 232
"""The largest ``ROS_DOMAIN_ID`` DDS maps to ports (rmw_zenoh takes any)."""
QUATERNION_NORM_TOLERANCE = 1e-2
"""A pose's quaternion norm must be within this of 1 (float32 mocap data passes)."""
ID_FIELD = "{id}"
_TOKEN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


@dataclass(frozen=True)
class Qos:
    """The QoS of a face topic, as rclpy and rmw_zenoh both take it.

    Attributes
    ----------
    reliability : {"reliable", "best_effort"}
    durability : {"volatile", "transient_local"}
    history : {"keep_last", "keep_all"}
    depth : int
        Samples kept with ``keep_last``, >= 1.
    """

    reliability: str
    durability: str = "volatile"
    history: str = "keep_last"
    depth: int = 10


CMD_QOS = Qos("reliable", "volatile", "keep_last", 10)
"""``cmd_vel``: reliable, volatile, depth 10."""
POSE_QOS = Qos("best_effort", "volatile", "keep_last", 5)
"""``pose``/``odom``: ROS 2's sensor-data profile (best effort, volatile, depth 5)."""


def check_name(value: Any, name: str, *, absolute: bool) -> str:
    """A ROS 2 name: ``/``-separated tokens ``[A-Za-z_][A-Za-z0-9_]*``.

    ``absolute`` names start with ``/`` (fully qualified), relative ones must not; no
    empty token, no trailing ``/``.
    """
    text = PROSE.text(value, name)
    body = text[1:] if absolute and text.startswith("/") else text
    if absolute != text.startswith("/") or not all(map(_TOKEN.fullmatch, body.split("/"))):
        kind = "an absolute" if absolute else "a relative"
        raise InputError(
            f"{name}: expected {kind} ROS 2 name (tokens of letters, digits and '_', not "
            f"starting with a digit, separated by '/'), got {text!r}"
        )
    return text


def _pattern(value: Any, name: str) -> str:
    text = PROSE.text(value, name)
    if text.count(ID_FIELD) != 1 or text.replace(ID_FIELD, "").count("{") + text.replace(
        ID_FIELD, ""
    ).count("}"):
        raise InputError(
            f"{name}: expected exactly one {ID_FIELD} and no other braces, got {text!r}"
        )
    check_name("/" + text.lstrip("/").replace(ID_FIELD, "0"), name, absolute=True)
    return text


def _frame(value: Any, name: str) -> str:
    text = PROSE.text(value, name)
    bare = text.replace(ID_FIELD, "0")
    if not bare or "{" in bare or "}" in bare or any(c.isspace() for c in bare):
        raise InputError(
            f"{name}: expected a non-empty frame name without spaces (braces only in "
            f"{ID_FIELD}), got {text!r}"
        )
    return text


@dataclass(frozen=True)
class Ros2Face:
    """The ROS 2 names of a fleet's robots (see the module docstring for the fields).

    Construct it with :meth:`from_dict` (which checks every field); :meth:`to_dict`
    gives the table back, for the process configs.
    """

    transport: str = "rclpy"
    domain_id: int = 0
    namespace: str = "robot_{id}"
    cmd_topic: str = "cmd_vel"
    pose_type: str = "pose_stamped"
    pose_topic: str = "pose"
    frame_id: str = "map"
    child_frame_id: str = "base_link"

    @classmethod
    def from_dict(cls, table: Any, where: str = "ros2") -> Ros2Face:
        """The face of a ``[ros2]`` table; :class:`InputError` names the bad field.

        Parameters
        ----------
        table : mapping
            The table (every field optional).
        where : str
            Its path in the file, the prefix of error messages.
        """
        source = PROSE.mapping(table, where)
        PROSE.keys(source, where, optional=tuple(cls.__dataclass_fields__))
        defaults = cls()

        def text(key: str, **kwargs) -> str:
            return PROSE.text(source.get(key, getattr(defaults, key)), child(where, key), **kwargs)

        pose_type = text("pose_type", choices=POSE_TYPES)
        pose_topic = source.get("pose_topic", DEFAULT_POSE_TOPICS[pose_type])
        return cls(
            transport=text("transport", choices=TRANSPORTS),
            domain_id=PROSE.integer(
                source.get("domain_id", defaults.domain_id),
                child(where, "domain_id"),
                maximum=MAX_DOMAIN_ID,
            ),
            namespace=_pattern(
                source.get("namespace", defaults.namespace), child(where, "namespace")
            ),
            cmd_topic=check_name(
                source.get("cmd_topic", defaults.cmd_topic),
                child(where, "cmd_topic"),
                absolute=False,
            ),
            pose_type=pose_type,
            pose_topic=check_name(pose_topic, child(where, "pose_topic"), absolute=False),
            frame_id=_frame(source.get("frame_id", defaults.frame_id), child(where, "frame_id")),
            child_frame_id=_frame(
                source.get("child_frame_id", defaults.child_frame_id),
                child(where, "child_frame_id"),
            ),
        )

    def to_dict(self) -> dict[str, Any]:
        """The fields as a table :meth:`from_dict` reads back."""
        return asdict(self)

    @property
    def pose_class(self) -> type[PoseStamped] | type[Odometry]:
        """:class:`PoseStamped` or :class:`Odometry`, as ``pose_type`` says."""
        return PoseStamped if self.pose_type == "pose_stamped" else Odometry

    def node_namespace(self, robot: int) -> str:
        """Robot ``robot``'s namespace, absolute: ``"/robot_1"``."""
        robot = LITERAL.integer(robot, "robot", maximum=MAX_ROBOT_ID)
        return "/" + self.namespace.lstrip("/").replace(ID_FIELD, str(robot))

    def cmd_fqn(self, robot: int) -> str:
        """Fully qualified command topic of ``robot``: ``"/robot_1/cmd_vel"``."""
        return f"{self.node_namespace(robot)}/{self.cmd_topic}"

    def pose_fqn(self, robot: int) -> str:
        """Fully qualified pose topic of ``robot``: ``"/robot_1/pose"``."""
        return f"{self.node_namespace(robot)}/{self.pose_topic}"

    def frame(self, robot: int) -> str:
        """The poses' frame for ``robot`` (``{id}`` filled in)."""
        return self.frame_id.replace(ID_FIELD, str(robot))

    def child_frame(self, robot: int) -> str:
        """Odometry's body frame for ``robot`` (``{id}`` filled in)."""
        return self.child_frame_id.replace(ID_FIELD, str(robot))

    def robot_of_cmd_topic(self, fqn: str) -> int | None:
        """The robot whose command topic is ``fqn``, or None (another topic)."""
        return self._robot_of(fqn, self.cmd_topic)

    def robot_of_pose_topic(self, fqn: str) -> int | None:
        """The robot whose pose topic is ``fqn``, or None (another topic)."""
        return self._robot_of(fqn, self.pose_topic)

    def _robot_of(self, fqn: str, topic: str) -> int | None:
        head, tail = ("/" + self.namespace.lstrip("/")).split(ID_FIELD)
        pattern = f"{re.escape(head)}(0|[1-9][0-9]*){re.escape(tail)}/{re.escape(topic)}"
        match = re.fullmatch(pattern, fqn) if isinstance(fqn, str) else None
        if match is None or int(match.group(1)) > MAX_ROBOT_ID:
            return None
        return int(match.group(1))


# -- commands --------------------------------------------------------------------------


def zero_twist() -> Twist:
    """The stop command: every component 0."""
    return Twist()


def command_to_twist(law: str, controls, yaw_rad: float) -> Twist:
    """The body-frame Twist of a command.

    Parameters
    ----------
    law : {"single_integrator", "unicycle"}
    controls : pair of float
        ``(vx_m_s, vy_m_s)``, world frame, for the single integrator;
        ``(v_m_s, omega_rad_s)`` for the unicycle.
    yaw_rad : float
        The robot's heading, radians counter-clockwise from the world x axis (used by
        the single integrator only).

    Returns
    -------
    Twist
        Unicycle: ``linear.x = v``, ``angular.z = omega``. Single integrator:
        ``linear.x, linear.y`` = the velocity rotated by ``-yaw_rad``.
    """
    law = LITERAL.text(law, "law", choices=LAWS)
    first, second = LITERAL.float_list(controls, "controls", length=2)
    if law == LAW_UNICYCLE:
        return Twist((first, 0.0, 0.0), (0.0, 0.0, second))
    yaw_rad = LITERAL.number(yaw_rad, "yaw_rad")
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return Twist((c * first + s * second, -s * first + c * second, 0.0))


def twist_to_command(law: str, twist: Twist, yaw_rad: float) -> tuple[float, float]:
    """The controls of a received Twist: the inverse of :func:`command_to_twist`.

    A unicycle takes ``linear.x`` and ``angular.z`` and ignores the rest, as a
    differential-drive base does; a single integrator takes ``linear.x, linear.y``
    rotated by ``yaw_rad`` into the world frame and ignores the rest.

    Raises
    ------
    InputError
        If a used component is NaN or infinite (``twist.linear.x`` ...).
    """
    law = LITERAL.text(law, "law", choices=LAWS)
    if not isinstance(twist, Twist):
        raise InputError(f"twist: expected a Twist, got {type(twist).__name__}", kind="bad_type")
    vx_body = LITERAL.number(twist.linear[0], "twist.linear.x")
    if law == LAW_UNICYCLE:
        return vx_body, LITERAL.number(twist.angular[2], "twist.angular.z")
    assert law == LAW_SINGLE_INTEGRATOR
    vy_body = LITERAL.number(twist.linear[1], "twist.linear.y")
    yaw_rad = LITERAL.number(yaw_rad, "yaw_rad")
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return c * vx_body - s * vy_body, s * vx_body + c * vy_body


# -- poses -----------------------------------------------------------------------------


def yaw_to_quaternion(yaw_rad: float) -> tuple[float, float, float, float]:
    """The unit quaternion ``(x, y, z, w)`` of a rotation by ``yaw_rad`` about z."""
    half = 0.5 * LITERAL.number(yaw_rad, "yaw_rad")
    return (0.0, 0.0, math.sin(half), math.cos(half))


def quaternion_to_yaw(quaternion) -> float:
    """The yaw of quaternion ``(x, y, z, w)``, radians in ``[-pi, pi]``.

    The rotation about z of the ZYX (yaw, pitch, roll) decomposition; the quaternion's
    scale does not matter.
    """
    x, y, z, w = quaternion
    return math.atan2(2.0 * (w * z + x * y), w * w + x * x - y * y - z * z)


def pose_from_message(
    message: PoseStamped | Odometry, frame_id: str | None = None
) -> tuple[float, float, float, float]:
    """``(x_m, y_m, yaw_rad, stamp_s)`` of a received pose.

    Parameters
    ----------
    message : PoseStamped or Odometry
    frame_id : str, optional
        If given, the frame ``message.header.frame_id`` must be.

    Raises
    ------
    InputError
        A non-finite position x, y or orientation (``pose.position.x`` ...), a quaternion
        whose norm is farther than :data:`QUATERNION_NORM_TOLERANCE` from 1, a
        ``nanosec`` of 1e9 or more, or another frame.
    """
    if not isinstance(message, PoseStamped | Odometry):
        raise InputError(
            f"pose: expected a PoseStamped or Odometry, got {type(message).__name__}",
            kind="bad_type",
        )
    header: Header = message.header
    if frame_id is not None and header.frame_id != frame_id:
        raise InputError(f"header.frame_id: expected {frame_id!r}, got {header.frame_id!r}")
    if header.stamp.nanosec >= 1_000_000_000:
        raise InputError(f"header.stamp.nanosec: expected < 1e9, got {header.stamp.nanosec}")
    pose: Pose = message.pose
    x_m = LITERAL.number(pose.position[0], "pose.position.x")
    y_m = LITERAL.number(pose.position[1], "pose.position.y")
    quaternion = [
        LITERAL.number(value, f"pose.orientation.{axis}")
        for value, axis in zip(pose.orientation, "xyzw", strict=True)
    ]
    norm = math.sqrt(sum(q * q for q in quaternion))
    if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        raise InputError(f"pose.orientation: expected a unit quaternion, got norm {norm:.6g}")
    return x_m, y_m, quaternion_to_yaw(quaternion), header.stamp.seconds


def pose_message(
    face: Ros2Face,
    robot: int,
    x_m: float,
    y_m: float,
    yaw_rad: float,
    stamp_s: float,
    twist: Twist | None = None,
) -> PoseStamped | Odometry:
    """The pose message of ``face``'s type for robot ``robot`` at ``(x_m, y_m, yaw_rad)``.

    Parameters
    ----------
    face : Ros2Face
    robot : int
    x_m, y_m : float
        Position in ``face.frame(robot)``, metres.
    yaw_rad : float
        Heading, radians.
    stamp_s : float
        Time of the pose, seconds (the header stamp).
    twist : Twist, optional
        Odometry only: the body-frame velocity (default zero); covariances are zero.
    """
    position = (LITERAL.number(x_m, "x_m"), LITERAL.number(y_m, "y_m"), 0.0)
    header = Header(Time.from_seconds(stamp_s), face.frame(robot))
    pose = Pose(position, yaw_to_quaternion(yaw_rad))
    if face.pose_type == "pose_stamped":
        return PoseStamped(header, pose)
    return Odometry(header, face.child_frame(robot), pose, twist=twist or zero_twist())
