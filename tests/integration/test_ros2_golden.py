"""The type hashes of anicov.ros2.messages are those a real ROS 2 graph reports.

A subprocess (:mod:`tests.integration.ros2_graph_probe`) in a network namespace holding
only ``lo`` (DDS discovery multicasts; nothing may leave this host) creates an rclpy
node with a publisher of each face type and prints the type name and RIHS01 hash its
graph reports for each topic.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from anicov.ros2.messages import Odometry, PoseStamped, Twist

pytest.importorskip("rclpy")

pytestmark = pytest.mark.ros2

REPO_ROOT = Path(__file__).resolve().parents[2]
PROBE_TIMEOUT_S = 120.0


def _unavailable() -> str | None:
    if os.geteuid() != 0:
        return "needs root, to run rclpy in a network namespace of its own (unshare -n)"
    for tool in ("unshare", "ip"):
        if shutil.which(tool) is None:
            return f"needs {tool!r}, to run rclpy in a network namespace with only lo"
    return None


@pytest.mark.skipif(_unavailable() is not None, reason=str(_unavailable()))
def test_type_hashes_equal_the_rclpy_graphs():
    script = (
        "ip link set lo up && ip link set lo multicast on && "
        f"exec {sys.executable} -m tests.integration.ros2_graph_probe"
    )
    done = subprocess.run(
        ["unshare", "-n", "sh", "-c", script],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=PROBE_TIMEOUT_S,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    reported = json.loads(done.stdout.strip().splitlines()[-1])
    assert reported == {
        "/probe/cmd_vel": [Twist.ROS_NAME, Twist.TYPE_HASH],
        "/probe/pose": [PoseStamped.ROS_NAME, PoseStamped.TYPE_HASH],
        "/probe/odom": [Odometry.ROS_NAME, Odometry.TYPE_HASH],
    }
