"""The ``rclpy`` transport: a node of ROS 2's own Python client, for any RMW.

Payloads cross as CDR bytes (``publish(bytes)``, ``raw=True`` subscriptions), so rclpy
carries exactly what :mod:`anicov.ros2.messages` writes and reads, and the robots see
ordinary typed topics. One private :class:`rclpy.context.Context` per transport, with
ROS 2's signal handlers off (the process keeps its own SIGINT/SIGTERM handling), and one
executor thread for the subscriptions' callbacks.

Importing this module imports rclpy: use :func:`anicov.ros2.transport.open_transport`,
which turns a missing install into :class:`~anicov.ros2.transport.Ros2Unavailable`.
"""

from __future__ import annotations

import importlib
import threading
from collections.abc import Callable

import rclpy
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from anicov.ros2.face import Qos


def _profile(qos: Qos) -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy[qos.history.upper()],
        depth=qos.depth,
        reliability=ReliabilityPolicy[qos.reliability.upper()],
        durability=DurabilityPolicy[qos.durability.upper()],
    )


def _python_class(message_type: type) -> type:
    """The rclpy message class of ``geometry_msgs/msg/Twist`` and the like."""
    package, _, name = message_type.ROS_NAME.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


class RclpyTransport:
    """ROS 2 node ``node_name`` on domain ``domain_id``, spun on a thread of its own.

    Parameters
    ----------
    node_name : str
    domain_id : int
    """

    def __init__(self, node_name: str, domain_id: int) -> None:
        self._context = Context()
        rclpy.init(
            context=self._context,
            domain_id=domain_id,
            signal_handler_options=SignalHandlerOptions.NO,
        )
        self._node = rclpy.create_node(node_name, context=self._context)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self._node)
        self._spinner = threading.Thread(target=self._spin, name="rclpy", daemon=True)
        self._spinner.start()

    def _spin(self) -> None:
        try:
            self._executor.spin()
        except ExternalShutdownException:
            pass

    def publisher(self, topic: str, message_type: type, qos: Qos) -> Callable[[bytes], None]:
        """A function publishing one CDR payload of ``message_type`` on ``topic``."""
        publisher = self._node.create_publisher(_python_class(message_type), topic, _profile(qos))
        return publisher.publish

    def subscribe(
        self, topic: str, message_type: type, qos: Qos, callback: Callable[[bytes], None]
    ) -> None:
        """Call ``callback(cdr_bytes)`` on the executor thread for every message."""
        self._node.create_subscription(
            _python_class(message_type), topic, callback, _profile(qos), raw=True
        )

    def close(self) -> None:
        """Stop the executor, destroy the node, shut the context down."""
        self._executor.shutdown()
        self._node.destroy_node()
        self._context.try_shutdown()
        self._spinner.join(timeout=5.0)
