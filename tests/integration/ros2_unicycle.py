"""One simulated ROS 2 unicycle robot, written with rclpy alone (no anicov code).

It speaks the face a lab's robot would (docs/ros2.md): ``geometry_msgs/msg/Twist`` on
``/<ns>/cmd_vel`` (``linear.x``, ``angular.z``, body frame), ``geometry_msgs/msg/PoseStamped``
on ``/<ns>/pose`` in frame ``map`` at ``--pose-rate-hz``, stamped with the node's clock.
It integrates the unicycle at ``--physics-rate-hz`` and halts ``--command-timeout-s``
after its last Twist, as a real base does. Run inside a network namespace with only
loopback (DDS discovery must stay on this host)::

    python tests/integration/ros2_unicycle.py --namespace robot_3 --pose 0.3 1.2 0.0
"""

from __future__ import annotations

import argparse
import math
import signal
import threading
import time

import rclpy
from geometry_msgs.msg import PoseStamped, Twist
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from rclpy.signals import SignalHandlerOptions


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--namespace", required=True)
    parser.add_argument("--pose", nargs=3, type=float, required=True, metavar=("X", "Y", "YAW"))
    parser.add_argument("--physics-rate-hz", type=float, default=100.0)
    parser.add_argument("--pose-rate-hz", type=float, default=50.0)
    parser.add_argument("--command-timeout-s", type=float, default=0.5)
    parser.add_argument("--max-speed-m-s", type=float, default=0.3)
    parser.add_argument("--max-turn-rate-rad-s", type=float, default=3.0)
    args = parser.parse_args()

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("unicycle", namespace=args.namespace)
    x, y, yaw = args.pose
    lock = threading.Lock()
    command = {"v": 0.0, "omega": 0.0, "at": -math.inf}

    def on_twist(twist: Twist) -> None:
        with lock:
            command.update(v=twist.linear.x, omega=twist.angular.z, at=time.monotonic())

    node.create_subscription(Twist, "cmd_vel", on_twist, QoSProfile(depth=10))
    publisher = node.create_publisher(PoseStamped, "pose", qos_profile_sensor_data)
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    spinner = threading.Thread(target=rclpy.spin, args=(node,), daemon=True)
    spinner.start()

    dt = 1.0 / args.physics_rate_hz
    steps_per_pose = max(1, round(args.physics_rate_hz / args.pose_rate_hz))
    start = time.monotonic()
    step = 0
    while not stop.is_set():
        with lock:
            fresh = time.monotonic() - command["at"] <= args.command_timeout_s
            v = command["v"] if fresh else 0.0
            omega = command["omega"] if fresh else 0.0
        v = max(-args.max_speed_m_s, min(args.max_speed_m_s, v))
        omega = max(-args.max_turn_rate_rad_s, min(args.max_turn_rate_rad_s, omega))
        x += v * math.cos(yaw) * dt
        y += v * math.sin(yaw) * dt
        yaw = math.atan2(math.sin(yaw + omega * dt), math.cos(yaw + omega * dt))
        if step % steps_per_pose == 0:
            message = PoseStamped()
            message.header.stamp = node.get_clock().now().to_msg()
            message.header.frame_id = "map"
            message.pose.position.x, message.pose.position.y = x, y
            message.pose.orientation.z = math.sin(yaw / 2.0)
            message.pose.orientation.w = math.cos(yaw / 2.0)
            publisher.publish(message)
        step += 1
        stop.wait(max(0.0, start + step * dt - time.monotonic()))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
