"""The world's robots as ROS 2 robots: ``cmd_vel`` in, pose or odometry out.

With ``[world] interface = "ros2"`` every simulated robot behaves like a ROS 2 base under
a simulator's drive plugin (Gazebo's diff-drive, for one): it takes
``geometry_msgs/msg/Twist`` on its ``cmd_vel`` in its body frame and publishes its pose
(``geometry_msgs/msg/PoseStamped`` or ``nav_msgs/msg/Odometry``, :mod:`anicov.ros2.face`)
stamped with the simulated time (``use_sim_time``), at ``pose_rate_hz``. The world still
publishes its truth on anicov's wire, for the recorder and the report.

The Twists arrive on the transport's thread and wait in a queue; the physics loop takes
them at the start of each step, like the commands of anicov's wire
(:class:`sim_world.node._Inbox`), each turned into a :class:`~anicov.wire.Command` with
the robot's heading at that step. A payload that is not a Twist, or carries a
non-finite velocity, is counted and dropped. A robot halts ``command_timeout_s`` after its
last Twist, as a real base does.
"""

from __future__ import annotations

import collections
import math
from collections.abc import Iterator

import numpy as np

from anicov.fields import InputError
from anicov.ros2 import face as ros2_face
from anicov.ros2.messages import Twist
from anicov.ros2.transport import Transport
from anicov.wire import Command, DropCounter, TruthFrame
from sim_world.dynamics import WorldState

#: Twists held between two physics steps at most (about 4 s of 60 robots at 60 Hz).
TWIST_QUEUE = 1 << 14


class Ros2Robots:
    """The ROS 2 faces of the world's robots.

    Parameters
    ----------
    transport : Transport
    face : anicov.ros2.face.Ros2Face
    ids : array_like of int
        The world's robots.
    model : str
        The world's model: how a Twist becomes a command.
    pose_rate_hz : float
        Poses per robot per simulated second.
    drops : DropCounter
    """

    def __init__(
        self,
        transport: Transport,
        face,
        ids,
        model: str,
        pose_rate_hz: float,
        drops: DropCounter,
    ) -> None:
        self._face = face
        self._model = model
        self._drops = drops
        self._period_s = 1.0 / pose_rate_hz
        self._next_pose_s = 0.0
        self._ids = [int(i) for i in np.asarray(ids).reshape(-1)]
        self._twists: collections.deque[tuple[int, bytes]] = collections.deque(maxlen=TWIST_QUEUE)
        self._seq = dict.fromkeys(self._ids, 0)
        self._publish_pose = {}
        for robot in self._ids:
            transport.subscribe(
                face.cmd_fqn(robot),
                Twist,
                ros2_face.CMD_QOS,
                lambda payload, robot=robot: self._twists.append((robot, bytes(payload))),
            )
            self._publish_pose[robot] = transport.publisher(
                face.pose_fqn(robot), face.pose_class, ros2_face.POSE_QOS
            )

    def commands(self, state: WorldState, now_s: float) -> Iterator[Command]:
        """The Twists queued since the last step, as commands of world time ``now_s``.

        ``state``: the robots now; a body-frame velocity of a holonomic base is turned into
        the world frame by the robot's heading.
        """
        if not self._twists:
            return
        heading_rad = dict(zip(state.ids.tolist(), state.theta_rad.tolist(), strict=True))
        for _ in range(len(self._twists)):
            robot, payload = self._twists.popleft()
            try:
                twist = Twist.from_cdr(payload)
                controls = ros2_face.twist_to_command(self._model, twist, heading_rad[robot])
            except InputError as exc:
                self._drops.drop(exc.kind, f"{self._face.cmd_fqn(robot)}: {exc}")
                continue
            yield Command.of_controls(
                self._model,
                controls,
                robot=robot,
                seq=self._seq[robot],
                stamp_s=now_s,
                pose_stamp_s=now_s,
            )
            self._seq[robot] += 1

    def publish_poses(self, truth: TruthFrame) -> int:
        """Publish every robot's pose of ``truth`` if one is due; how many went out."""
        if truth.stamp_s < self._next_pose_s - 1e-9:
            return 0
        self._next_pose_s = (math.floor(truth.stamp_s / self._period_s + 1e-9) + 1) * self._period_s
        for robot, x, y, yaw in zip(
            truth.ids.tolist(),
            truth.x_m.tolist(),
            truth.y_m.tolist(),
            truth.theta_rad.tolist(),
            strict=True,
        ):
            message = ros2_face.pose_message(self._face, robot, x, y, yaw, truth.stamp_s)
            self._publish_pose[robot](message.to_cdr())
        return len(truth.ids)
