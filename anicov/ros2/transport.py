"""How a process carries ROS 2 messages: one interface, two transports.

A transport moves CDR payloads (:mod:`anicov.ros2.messages`) on ROS 2 topics, so the code
that builds and reads the messages never sees which one is in use:

- ``"rclpy"`` (:mod:`anicov.ros2.rclpy_transport`): a node of the real ROS 2 client
  library, for any RMW the robots use (Fast DDS, Cyclone, rmw_zenoh). Needs the
  ``ros2`` extra (``pip install '.[ros2]'``).
- ``"rmw_zenoh"`` (:mod:`anicov.ros2.zenoh_transport`): rmw_zenoh's own wire format
  (keys, attachments, liveliness tokens) written over the process's existing Zenoh
  session; no ROS 2 install.

Each topic is declared with a :class:`~anicov.ros2.face.Qos` (the face's ``CMD_QOS`` for
``cmd_vel``, ``POSE_QOS`` for poses).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

from anicov.ros2.face import TRANSPORTS, Qos

#: What to install when the ``rclpy`` transport is asked for and rclpy is missing.
RCLPY_MISSING = (
    "the rclpy transport needs ROS 2's Python client: pip install 'anicov[ros2]' "
    "(from a checkout: pip install '.[ros2]'), or set [ros2] transport = \"rmw_zenoh\""
)


class Ros2Unavailable(RuntimeError):
    """The transport asked for cannot be had here (rclpy is not installed)."""


class Transport(Protocol):
    """Publishes and subscribes CDR payloads on ROS 2 topics.

    ``message_type`` is a class of :mod:`anicov.ros2.messages` (its ROS name, DDS type name
    and type hash); ``topic`` a fully qualified name (``/robot_1/cmd_vel``).
    """

    def publisher(self, topic: str, message_type: type, qos: Qos) -> Callable[[bytes], None]:
        """A function that publishes one CDR payload on ``topic``."""

    def subscribe(
        self, topic: str, message_type: type, qos: Qos, callback: Callable[[bytes], None]
    ) -> None:
        """Call ``callback(payload)`` for every message on ``topic`` (transport's thread)."""

    def close(self) -> None:
        """Undeclare everything and stop the transport's threads."""


def open_transport(kind: str, node_name: str, domain_id: int, session=None) -> Transport:
    """The transport ``kind`` (:data:`TRANSPORTS`) for ROS 2 node ``node_name``.

    Parameters
    ----------
    kind : str
        ``"rclpy"`` or ``"rmw_zenoh"``.
    node_name : str
        The node's name in the ROS 2 graph (``anicov_agent_3``).
    domain_id : int
        ``ROS_DOMAIN_ID`` of the robots.
    session : zenoh.Session, optional
        The process's Zenoh session (``rmw_zenoh`` only).

    Raises
    ------
    Ros2Unavailable
        ``"rclpy"`` without rclpy installed (:data:`RCLPY_MISSING`).
    """
    if kind == "rmw_zenoh":
        from anicov.ros2.zenoh_transport import ZenohTransport

        return ZenohTransport(session, node_name, domain_id)
    if kind != "rclpy":
        raise ValueError(f"transport: expected one of {TRANSPORTS}, got {kind!r}")
    try:
        from anicov.ros2.rclpy_transport import RclpyTransport
    except ImportError:
        raise Ros2Unavailable(RCLPY_MISSING) from None
    return RclpyTransport(node_name, domain_id)


def rclpy_available() -> bool:
    """Whether rclpy and the message packages import here."""
    try:
        import geometry_msgs.msg  # noqa: F401
        import nav_msgs.msg  # noqa: F401
        import rclpy  # noqa: F401
    except ImportError:
        return False
    return True
