"""A fleet of static ROS 2 robots that time how fast the swarm answers a pose, robot side.

Every robot publishes its pose (``PoseStamped`` on ``/robot_<i>/pose``, frame ``map``) at
``--pose-rate-hz`` and takes ``Twist`` on ``/robot_<i>/cmd_vel``, but never moves: the
whole fleet jumps between two configurations, A and B, every ``--period-s``. The swarm's
Twists are then constant within a half period (the same poses give the same commands),
so the first Twist a robot receives after a jump that differs from its last one before
it answers the new pose. Its latency is that Twist's arrival minus the time the fleet
first published the new configuration, both on this process's monotonic clock: pose
stamp to Twist received, the loop a robot sees (transport, the tracker's bridge, the
agent's tick, transport again).

Prints one JSON object: the latencies in seconds, per robot, after ``--warmup-s``.
"""

from __future__ import annotations

import argparse
import json
import math
import threading
import time

import numpy as np
import zenoh

from anicov.ros2 import face as ros2_face
from anicov.ros2.face import Ros2Face
from anicov.ros2.messages import Twist
from anicov.ros2.transport import open_transport
from anicov.wire.session import make_config

#: A Twist component this far from the last one before a jump counts as changed (m/s).
CHANGED_M_S = 1e-9


class Fleet:
    """The robots' two configurations, the jump times and each robot's answers.

    Parameters
    ----------
    configurations : ndarray, shape (2, n, 3)
        ``(x_m, y_m, yaw_rad)`` of every robot in A and in B.
    clock : callable
        Monotonic seconds.
    """

    def __init__(self, configurations: np.ndarray, clock=time.monotonic) -> None:
        self.configurations = configurations
        self._clock = clock
        self._lock = threading.Lock()
        n = configurations.shape[1]
        self._phase = 0
        self._jumped_s: float | None = None
        self._before: list[tuple | None] = [None] * n  # the last Twist before the jump
        self._last: list[tuple | None] = [None] * n
        self._answered = [True] * n
        self.latencies_s: list[list[float]] = [[] for _ in range(n)]

    def jump(self, now_s: float) -> int:
        """Switch to the other configuration at ``now_s``; the new phase (0: A, 1: B)."""
        with self._lock:
            self._phase = 1 - self._phase
            self._jumped_s = now_s
            self._before = list(self._last)
            self._answered = [before is None for before in self._before]
            return self._phase

    def on_twist(self, robot: int, twist: Twist) -> None:
        """A Twist for ``robot`` arrived now."""
        now_s = self._clock()
        values = (*twist.linear, *twist.angular)
        with self._lock:
            self._last[robot] = values
            before = self._before[robot]
            if self._answered[robot] or before is None:
                return
            if max(abs(a - b) for a, b in zip(values, before, strict=True)) > CHANGED_M_S:
                self._answered[robot] = True
                self.latencies_s[robot].append(now_s - self._jumped_s)

    @property
    def phase(self) -> int:
        """The configuration now published."""
        return self._phase


def main() -> int:
    """Run the fleet for ``--duration-s`` and print its latencies."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--transport", choices=("rclpy", "rmw_zenoh"), required=True)
    parser.add_argument("--connect", help="the swarm's router (rmw_zenoh)")
    parser.add_argument("--configurations", required=True, help="JSON: (2, n, 3) poses")
    parser.add_argument("--pose-rate-hz", type=float, default=100.0)
    parser.add_argument("--period-s", type=float, default=0.5)
    parser.add_argument("--duration-s", type=float, default=30.0)
    parser.add_argument("--warmup-s", type=float, default=5.0)
    args = parser.parse_args()

    configurations = np.array(json.loads(args.configurations), dtype=float)
    face = Ros2Face(transport=args.transport)
    fleet = Fleet(configurations)
    session = None
    if args.transport == "rmw_zenoh":
        session = zenoh.open(make_config("client", connect=[args.connect]))
    transport = open_transport(args.transport, "bench_fleet", face.domain_id, session)
    publishers = []
    for robot in range(configurations.shape[1]):
        publishers.append(
            transport.publisher(face.pose_fqn(robot), face.pose_class, ros2_face.POSE_QOS)
        )
        transport.subscribe(
            face.cmd_fqn(robot),
            Twist,
            ros2_face.CMD_QOS,
            lambda payload, robot=robot: fleet.on_twist(robot, Twist.from_cdr(payload)),
        )
    start_s = time.monotonic()
    period_s = 1.0 / args.pose_rate_hz
    next_jump_s = start_s + args.period_s
    step = 0
    while (now_s := time.monotonic()) < start_s + args.duration_s:
        if now_s >= next_jump_s:
            fleet.jump(now_s if now_s - start_s >= args.warmup_s else math.nan)
            next_jump_s += args.period_s
        for robot, (x_m, y_m, yaw_rad) in enumerate(configurations[fleet.phase]):
            message = ros2_face.pose_message(face, robot, x_m, y_m, yaw_rad, now_s)
            publishers[robot](message.to_cdr())
        step += 1
        time.sleep(max(0.0, start_s + step * period_s - time.monotonic()))
    transport.close()
    if session is not None:
        session.close()
    latencies = [[x for x in robot if np.isfinite(x)] for robot in fleet.latencies_s]
    print(json.dumps({"latencies_s": latencies}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
