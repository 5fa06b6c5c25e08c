"""The ROS 2 robot face: the [ros2] table, names, commands to and from Twist, poses."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from anicov.fields import InputError
from anicov.ros2.face import (
    CMD_QOS,
    POSE_QOS,
    QUATERNION_NORM_TOLERANCE,
    Ros2Face,
    command_to_twist,
    pose_from_message,
    pose_message,
    quaternion_to_yaw,
    twist_to_command,
    yaw_to_quaternion,
    zero_twist,
)
from anicov.ros2.messages import Header, Odometry, Pose, PoseStamped, Time, Twist
from anicov.wire import LAW_SINGLE_INTEGRATOR, LAW_UNICYCLE, MAX_ROBOT_ID

speeds = st.floats(-10, 10)
angles = st.floats(-20, 20)


# -- the table -------------------------------------------------------------------------


def test_defaults_are_the_issues_face():
    face = Ros2Face.from_dict({})
    assert face == Ros2Face()
    assert face.cmd_fqn(1) == "/robot_1/cmd_vel"
    assert face.pose_fqn(12) == "/robot_12/pose"
    assert face.node_namespace(0) == "/robot_0"
    assert face.pose_class is PoseStamped
    assert (face.frame(3), face.child_frame(3)) == ("map", "base_link")
    assert face.domain_id == 0 and face.transport == "rclpy"
    assert (CMD_QOS.reliability, CMD_QOS.durability, CMD_QOS.depth) == ("reliable", "volatile", 10)
    assert POSE_QOS.reliability == "best_effort"


def test_odometry_defaults_to_odom_and_the_table_round_trips():
    face = Ros2Face.from_dict(
        {
            "transport": "rmw_zenoh",
            "domain_id": 7,
            "namespace": "/lab/bot{id}",
            "pose_type": "odometry",
            "frame_id": "bot{id}/odom",
        }
    )
    assert face.pose_fqn(4) == "/lab/bot4/odom"
    assert face.cmd_fqn(4) == "/lab/bot4/cmd_vel"
    assert face.pose_class is Odometry
    assert face.frame(4) == "bot4/odom"
    assert Ros2Face.from_dict(face.to_dict()) == face


@pytest.mark.parametrize(
    "table, message",
    [
        ([], "ros2: expected a table"),
        ({"topic": "x"}, "ros2.topic: unknown field"),
        ({"transport": "dds"}, "ros2.transport: expected one of 'rclpy', 'rmw_zenoh'"),
        ({"domain_id": 233}, "ros2.domain_id: expected an integer <= 232"),
        ({"domain_id": -1}, "ros2.domain_id: expected an integer >= 0"),
        ({"domain_id": 1.0}, "ros2.domain_id: expected an integer"),
        ({"namespace": "robot"}, r"ros2.namespace: expected exactly one \{id\}"),
        ({"namespace": "r{id}_{id}"}, r"ros2.namespace: expected exactly one \{id\}"),
        ({"namespace": "{id}"}, "ros2.namespace: expected an absolute ROS 2 name"),
        ({"namespace": "robot_{id}/"}, "ros2.namespace: expected an absolute ROS 2 name"),
        ({"namespace": "a//r{id}"}, "ros2.namespace: expected an absolute ROS 2 name"),
        ({"cmd_topic": "/cmd_vel"}, "ros2.cmd_topic: expected a relative ROS 2 name"),
        ({"cmd_topic": "cmd vel"}, "ros2.cmd_topic: expected a relative ROS 2 name"),
        ({"pose_topic": "~/pose"}, "ros2.pose_topic: expected a relative ROS 2 name"),
        ({"pose_type": "pose"}, "ros2.pose_type: expected one of 'pose_stamped', 'odometry'"),
        ({"frame_id": ""}, "ros2.frame_id: expected a non-empty frame name"),
        ({"child_frame_id": "base link"}, "ros2.child_frame_id: expected a non-empty frame"),
        ({"frame_id": 3}, "ros2.frame_id: expected a string"),
    ],
)
def test_bad_tables_are_refused_naming_the_field(table, message):
    with pytest.raises(InputError, match=message):
        Ros2Face.from_dict(table)


def test_errors_use_the_given_path():
    with pytest.raises(InputError, match=r"^scenario\.ros2\.pose_type: "):
        Ros2Face.from_dict({"pose_type": 1}, "scenario.ros2")


@given(st.integers(0, MAX_ROBOT_ID))
def test_topic_names_lead_back_to_their_robot(robot):
    face = Ros2Face(namespace="fleet/r{id}_x", pose_topic="tracked/pose")
    assert face.robot_of_cmd_topic(face.cmd_fqn(robot)) == robot
    assert face.robot_of_pose_topic(face.pose_fqn(robot)) == robot
    assert face.robot_of_cmd_topic(face.pose_fqn(robot)) is None


@pytest.mark.parametrize(
    "fqn", ["/robot_01/cmd_vel", "/robot_/cmd_vel", "/robot_1/cmd_vel/x", "/x/robot_1/cmd_vel"]
)
def test_other_topics_have_no_robot(fqn):
    assert Ros2Face().robot_of_cmd_topic(fqn) is None
    assert Ros2Face().robot_of_cmd_topic(f"/robot_{MAX_ROBOT_ID + 1}/cmd_vel") is None


# -- commands --------------------------------------------------------------------------


@given(speeds, speeds, angles)
def test_unicycle_commands_are_linear_x_and_angular_z(v, omega, yaw):
    twist = command_to_twist(LAW_UNICYCLE, (v, omega), yaw)
    assert twist == Twist((v, 0.0, 0.0), (0.0, 0.0, omega))
    assert twist_to_command(LAW_UNICYCLE, twist, yaw) == (v, omega)


@given(speeds, speeds, angles)
def test_single_integrator_commands_turn_into_the_body_frame_and_back(vx, vy, yaw):
    twist = command_to_twist(LAW_SINGLE_INTEGRATOR, (vx, vy), yaw)
    assert math.hypot(*twist.linear[:2]) == pytest.approx(math.hypot(vx, vy), abs=1e-9)
    assert twist.linear[2] == 0.0 and twist.angular == (0.0, 0.0, 0.0)
    back = twist_to_command(LAW_SINGLE_INTEGRATOR, twist, yaw)
    assert back == pytest.approx((vx, vy), abs=1e-9)


def test_the_body_frame_is_rep_103s():
    # Facing +y (yaw 90 degrees), a world velocity along +x is to the robot's right.
    twist = command_to_twist(LAW_SINGLE_INTEGRATOR, (1.0, 0.0), math.pi / 2)
    assert twist.linear[:2] == pytest.approx((0.0, -1.0), abs=1e-12)
    # Facing +x, the body frame is the world frame.
    assert command_to_twist(LAW_SINGLE_INTEGRATOR, (0.3, -0.2), 0.0).linear == (0.3, -0.2, 0.0)


def test_commands_take_the_controls_the_agent_decides():
    controls = np.array([0.5, -0.25])  # Decision.controls may come from numpy
    assert command_to_twist(LAW_UNICYCLE, controls, 0.0).linear[0] == 0.5


def test_zero_twist_stops_either_law():
    assert zero_twist() == Twist((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    for law in (LAW_UNICYCLE, LAW_SINGLE_INTEGRATOR):
        assert twist_to_command(law, zero_twist(), 1.0) == (0.0, 0.0)


def test_a_unicycle_ignores_what_a_differential_drive_cannot_do():
    twist = Twist((0.2, 5.0, 1.0), (3.0, 4.0, -0.1))
    assert twist_to_command(LAW_UNICYCLE, twist, 0.0) == (0.2, -0.1)


@pytest.mark.parametrize(
    "twist, field",
    [
        (Twist((math.nan, 0, 0)), "twist.linear.x"),
        (Twist((0, 0, 0), (0, 0, math.inf)), "twist.angular.z"),
    ],
)
def test_non_finite_twists_are_refused(twist, field):
    with pytest.raises(InputError, match=field) as raised:
        twist_to_command(LAW_UNICYCLE, twist, 0.0)
    assert raised.value.kind == "not_finite"
    if field == "twist.linear.x":
        with pytest.raises(InputError, match=field):
            twist_to_command(LAW_SINGLE_INTEGRATOR, twist, 0.0)


def test_bad_commands_are_refused():
    with pytest.raises(InputError, match="law"):
        command_to_twist("bicycle", (0.0, 0.0), 0.0)
    with pytest.raises(InputError, match="controls"):
        command_to_twist(LAW_UNICYCLE, (0.0,), 0.0)
    with pytest.raises(InputError, match="twist.linear.y"):
        twist_to_command(LAW_SINGLE_INTEGRATOR, Twist((0, math.nan, 0)), 0.0)
    with pytest.raises(InputError, match="twist: expected a Twist"):
        twist_to_command(LAW_UNICYCLE, (0.0, 0.0), 0.0)


# -- poses -----------------------------------------------------------------------------


@given(st.floats(-math.pi + 1e-9, math.pi))
def test_yaw_to_quaternion_and_back(yaw):
    q = yaw_to_quaternion(yaw)
    assert math.fsum(c * c for c in q) == pytest.approx(1.0)
    assert quaternion_to_yaw(q) == pytest.approx(yaw, abs=1e-12)


@given(angles, st.floats(0.1, 10))
def test_quaternion_to_yaw_is_the_angle_modulo_a_turn_at_any_scale(yaw, scale):
    q = [scale * c for c in yaw_to_quaternion(yaw)]
    difference = quaternion_to_yaw(q) - yaw
    assert math.remainder(difference, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
    assert quaternion_to_yaw([-c for c in q]) == pytest.approx(quaternion_to_yaw(q))


def test_the_yaw_of_a_pitched_robot_is_its_heading():
    # Yaw 0.7 then pitch 0.3 (ZYX): q = q_z(0.7) * q_y(0.3).
    cz, sz, cy, sy = math.cos(0.35), math.sin(0.35), math.cos(0.15), math.sin(0.15)
    q = (-sz * sy, cz * sy, sz * cy, cz * cy)
    assert quaternion_to_yaw(q) == pytest.approx(0.7)


@given(
    st.floats(-50, 50),
    st.floats(-50, 50),
    st.floats(-math.pi + 1e-6, math.pi),
    st.floats(0, 1e6),
    st.sampled_from(["pose_stamped", "odometry"]),
    st.integers(0, 99),
)
def test_pose_messages_read_back(x, y, yaw, stamp, pose_type, robot):
    face = Ros2Face(pose_type=pose_type, frame_id="r{id}/map")
    message = pose_message(face, robot, x, y, yaw, stamp)
    assert isinstance(message, face.pose_class)
    assert message.header.frame_id == f"r{robot}/map"
    decoded = face.pose_class.from_cdr(message.to_cdr())
    x2, y2, yaw2, stamp2 = pose_from_message(decoded, frame_id=face.frame(robot))
    assert (x2, y2) == (x, y)
    assert yaw2 == pytest.approx(yaw, abs=1e-9)
    assert stamp2 == pytest.approx(stamp, abs=1e-9)


def test_odometry_carries_the_child_frame_and_twist():
    face = Ros2Face(pose_type="odometry", child_frame_id="robot_{id}/base_link")
    twist = Twist((0.1, 0.0, 0.0), (0.0, 0.0, 0.2))
    message = pose_message(face, 2, 1.0, 2.0, 0.5, 3.25, twist=twist)
    assert message.child_frame_id == "robot_2/base_link"
    assert message.twist == twist
    assert message.header.stamp == Time(3, 250_000_000)
    assert pose_message(face, 2, 1.0, 2.0, 0.5, 3.25).twist == zero_twist()


def test_stamps_carry_into_the_next_second():
    assert Time.from_seconds(1.9999999999) == Time(2, 0)
    assert Time.from_seconds(-0.5) == Time(-1, 500_000_000)


def _stamped(position=(0.0, 0.0, 0.0), orientation=(0.0, 0.0, 0.0, 1.0), frame="map", ns=0):
    return PoseStamped(Header(Time(1, ns), frame), Pose(position, orientation))


@pytest.mark.parametrize(
    "message, match",
    [
        (_stamped(position=(math.nan, 0, 0)), "pose.position.x: expected a finite"),
        (_stamped(position=(0, math.inf, 0)), "pose.position.y: expected a finite"),
        (_stamped(orientation=(0, 0, math.nan, 1)), "pose.orientation.z: expected a finite"),
        (_stamped(orientation=(0, 0, 0, 0)), "pose.orientation: expected a unit quaternion"),
        (_stamped(orientation=(0, 0, 0.8, 0.8)), "unit quaternion, got norm 1.13"),
        (_stamped(frame="odom"), "header.frame_id: expected 'map', got 'odom'"),
        (_stamped(ns=1_000_000_000), "header.stamp.nanosec: expected < 1e9"),
        (Twist(), "pose: expected a PoseStamped or Odometry"),
    ],
)
def test_bad_poses_are_refused(message, match):
    with pytest.raises(InputError, match=match):
        pose_from_message(message, frame_id="map")


def test_a_nearly_unit_quaternion_passes_and_z_is_not_used():
    near = 1 + QUATERNION_NORM_TOLERANCE / 2
    pose = _stamped(position=(1.0, 2.0, math.nan), orientation=(0, 0, 0, near))
    assert pose_from_message(pose) == (1.0, 2.0, 0.0, 1.0)


def test_pose_message_refuses_non_finite_inputs():
    with pytest.raises(InputError, match="x_m"):
        pose_message(Ros2Face(), 1, math.nan, 0.0, 0.0, 0.0)
    with pytest.raises(InputError, match="stamp_s"):
        pose_message(Ros2Face(), 1, 0.0, 0.0, 0.0, math.inf)
    with pytest.raises(InputError, match="yaw_rad"):
        pose_message(Ros2Face(), 1, 0.0, 0.0, math.nan, 0.0)
