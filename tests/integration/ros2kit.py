"""What the ROS 2 tests and benchmarks share: a loopback-only network namespace for DDS.

DDS discovery multicasts on every interface, and this machine's traffic must stay on it:
every rclpy process of the tests runs inside a named network namespace that has only
``lo`` (:class:`LoopbackNamespace`: ``ip netns exec NAME ...``), so processes started
one by one (a launcher, robots killed on purpose) still share one DDS domain.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import uuid
from pathlib import Path

from anicov.ros2.transport import rclpy_available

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


class LoopbackNamespace:
    """A named network namespace with only ``lo`` (up, multicast on), removed on exit."""

    def __init__(self) -> None:
        self.name = f"acv-ros2-{uuid.uuid4().hex[:8]}"

    @property
    def prefix(self) -> list[str]:
        """The command prefix that runs a program inside the namespace."""
        return ["ip", "netns", "exec", self.name]

    def __enter__(self) -> LoopbackNamespace:
        subprocess.run(["ip", "netns", "add", self.name], check=True)
        subprocess.run([*self.prefix, "ip", "link", "set", "lo", "up"], check=True)
        subprocess.run([*self.prefix, "ip", "link", "set", "lo", "multicast", "on"], check=True)
        return self

    def __exit__(self, *exc) -> None:
        subprocess.run(["ip", "netns", "del", self.name], check=False)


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
