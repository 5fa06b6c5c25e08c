"""ROS 2 without ROS 2: the pure layer of anicov's ROS 2 face (issue 20).

- :mod:`anicov.ros2.cdr`: plain CDR (XCDR1, little endian) writer and reader.
- :mod:`anicov.ros2.messages`: Twist, PoseStamped, Odometry and their parts, with CDR,
  ROS and DDS type names and RIHS01 type hashes.
- :mod:`anicov.ros2.face`: the robot face (REP 103/105): the ``[ros2]`` table, topic
  names and QoS, commands to and from Twist, poses to and from messages.
- :mod:`anicov.ros2.rmw_zenoh`: rmw_zenoh's wire format: topic keys, the attachment,
  liveliness tokens.

Nothing here imports rclpy or zenoh; the shells that do are the agents' actuator, the
tracker's ROS 2 source and the world's ROS 2 interface.
"""
