"""Print the type hashes a real rclpy graph reports for the face's topic types.

``python -m tests.integration.ros2_graph_probe`` creates one rclpy node with a publisher
of each of ``geometry_msgs/msg/Twist``, ``geometry_msgs/msg/PoseStamped`` and
``nav_msgs/msg/Odometry``, waits until the node's graph lists each publisher, and prints
what the graph says as one JSON object ``{topic: [topic_type, str(topic_type_hash)]}``.
No anicov code is involved, so the figures are ROS 2's own. Run it only inside a network
namespace with just ``lo`` (``tests/integration/test_ros2_golden.py`` does): DDS
discovery multicasts.
"""

from __future__ import annotations

import json

import rclpy
from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import Odometry

from deploy.waiting import wait_for

TOPICS = {"/probe/cmd_vel": Twist, "/probe/pose": PoseStamped, "/probe/odom": Odometry}
GRAPH_TIMEOUT_S = 20.0


def main() -> None:
    rclpy.init()
    try:
        node = rclpy.create_node("anicov_type_hash_probe")
        for topic, cls in TOPICS.items():
            node.create_publisher(cls, topic, 10)
        reported = {}
        for topic in TOPICS:
            infos = wait_for(
                lambda topic=topic: node.get_publishers_info_by_topic(topic),
                GRAPH_TIMEOUT_S,
                f"the graph to list the publisher of {topic}",
            )
            reported[topic] = [infos[0].topic_type, str(infos[0].topic_type_hash)]
        node.destroy_node()
    finally:
        rclpy.shutdown()
    print(json.dumps(reported), flush=True)


if __name__ == "__main__":
    main()
