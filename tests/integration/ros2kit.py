"""What the ROS 2 tests share: whether they can run here, and rclpy robots to drive.

Every rclpy process runs inside a loopback-only network namespace
(:class:`deploy.run_child.LoopbackNamespace`): DDS must not multicast off this host.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

from anicov.ros2.transport import rclpy_available
from deploy.run_child import LoopbackNamespace

UNICYCLE = Path(__file__).with_name("ros2_unicycle.py")


def unavailable() -> str | None:
    """Why the ROS 2 tests cannot run here, or None."""
    if not rclpy_available():
        return "rclpy is not installed (pip install '.[ros2]')"
    if os.geteuid() != 0:
        return "needs root for a network namespace"
    if shutil.which("ip") is None:
        return "needs ip (iproute2) for a network namespace"
    return None


def start_unicycle(
    namespace: LoopbackNamespace,
    robot: int,
    pose: tuple[float, float, float],
    log_path: Path,
    *flags: str,
) -> subprocess.Popen:
    """One simulated ROS 2 robot (``ros2_unicycle.py``) as ``/robot_<robot>``."""
    with log_path.open("wb") as log:
        return subprocess.Popen(
            [
                *namespace.prefix,
                sys.executable,
                str(UNICYCLE),
                "--namespace",
                f"robot_{robot}",
                "--pose",
                *map(str, pose),
                *flags,
            ],
            stdout=log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
        )
