"""Where an agent's velocity command goes: the world over anicov's wire, or a ROS 2 robot.

``[agent] actuator = "anicov"`` (:class:`WireActuator`): a :class:`~anicov.wire.Command`
on ``anicov/{swarm}/cmd/{robot}``, to the world simulator. ``"ros2"``
(:class:`Ros2Actuator`): a ``geometry_msgs/msg/Twist`` on the robot's ``cmd_vel``
(:mod:`anicov.ros2.face`), in its body frame, through the scenario's transport
(:mod:`anicov.ros2.transport`). The decision code does not know which one it feeds:
:meth:`send` takes the law's two controls and the pose they were computed from.

A ROS 2 base keeps driving on its last ``cmd_vel`` until its own timeout, so the agent
never leaves one standing: the controls are zero when the own pose is stale (a robot
that lost the tracker, or an agent that lost the swarm: its poses stop), and the agent's last
command, when it stops, is zero (:meth:`agents.node.AgentNode.close`).
"""

from __future__ import annotations

from collections.abc import Callable

from anicov.ros2 import face as ros2_face
from anicov.ros2.messages import Twist
from anicov.ros2.transport import Transport
from anicov.wire import Command


class WireActuator:
    """Commands to the world on ``cmd/{robot}`` (:class:`~anicov.wire.Command`).

    Parameters
    ----------
    put : callable
        Publishes one encoded command (a Zenoh publisher's ``put``).
    robot : int
    law : str
        The law's name, as the world expects it.
    sends_sensor : bool
        Whether commands carry the turret's set point.
    """

    def __init__(self, put: Callable[[bytes], None], robot: int, law: str, sends_sensor: bool):
        self._put = put
        self._robot = robot
        self._law = law
        self._sends_sensor = sends_sensor
        self.sent = 0

    def send(
        self,
        controls: tuple[float, float],
        heading_rad: float,
        pose_stamp_s: float,
        stamp_s: float,
        sensor_theta_rad: float | None,
    ) -> None:
        """Publish one command; ``heading_rad`` is unused (the world takes world frame)."""
        command = Command.of_controls(
            self._law,
            controls,
            robot=self._robot,
            seq=self.sent,
            stamp_s=stamp_s,
            pose_stamp_s=pose_stamp_s,
            sensor_theta_rad=sensor_theta_rad if self._sends_sensor else None,
        )
        self._put(command.encode())
        self.sent += 1

    def close(self) -> None:
        """Nothing to release: the publisher belongs to the agent's session."""


class Ros2Actuator:
    """``cmd_vel`` Twists of one ROS 2 robot, in its body frame (REP 103).

    Parameters
    ----------
    transport : Transport
        Carries the Twist (rclpy or rmw_zenoh).
    face : anicov.ros2.face.Ros2Face
        Topic names of the robots.
    robot : int
    law : str
        ``"single_integrator"`` (world-frame velocity, rotated into the body frame by the
        heading) or ``"unicycle"`` (``linear.x`` and ``angular.z``).
    """

    def __init__(self, transport: Transport, face, robot: int, law: str) -> None:
        self._transport = transport
        self._law = law
        self._publish = transport.publisher(face.cmd_fqn(robot), Twist, ros2_face.CMD_QOS)
        self.sent = 0

    def send(
        self,
        controls: tuple[float, float],
        heading_rad: float,
        pose_stamp_s: float,
        stamp_s: float,
        sensor_theta_rad: float | None,
    ) -> None:
        """Publish the Twist of ``controls`` at heading ``heading_rad`` (radians).

        A turret's set point has no place in a Twist: a ROS 2 robot's sensor mount is
        its own driver's business.
        """
        twist = ros2_face.command_to_twist(self._law, controls, heading_rad)
        self._publish(twist.to_cdr())
        self.sent += 1

    def close(self) -> None:
        """Close the transport (the agent has sent its last, zero, command)."""
        self._transport.close()
