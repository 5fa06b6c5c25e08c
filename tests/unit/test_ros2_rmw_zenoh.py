"""rmw_zenoh's wire format against the examples of its design document.

The expected strings are copied from ros2/rmw_zenoh ``docs/design.md`` at commit
2feea92b2e423b74ae2a4c0171c56ac851db45af: section *Topic and Service name mapping to
Zenoh key expressions* (keys) and *Graph Cache* (tokens; the node example says "with
ROS_DOMAIN_ID=0 by default" but its token has domain 2, as do the others: the strings are
kept as the document has them). The attachment bytes follow the layout of its
*Publishers* section, written out by hand.
"""

from __future__ import annotations

import random
import struct

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from anicov.fields import InputError
from anicov.ros2.face import CMD_QOS, POSE_QOS, Qos, Ros2Face
from anicov.ros2.messages import Odometry, PoseStamped, Twist
from anicov.ros2.rmw_zenoh import (
    ATTACHMENT_SIZE,
    HUMBLE_TYPE_HASH,
    PUBLISHER,
    SUBSCRIPTION,
    Attachment,
    Token,
    endpoint_token,
    liveliness_key,
    make_gid,
    node_token,
    parse_qos_keyexpr,
    parse_token,
    qos_keyexpr,
    topic_key,
)

STRING = "std_msgs::msg::dds_::String_"
STRING_HASH = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
ADD_TWO_INTS = "example_interfaces::srv::dds_::AddTwoInts_"
ADD_TWO_INTS_HASH = "RIHS01_e118de6bf5eeb66a2491b5bda11202e7b68f198d6f67922cf30364858239c81a"

DOC_KEYS = [
    ((0, "/chatter", STRING, STRING_HASH), f"0/chatter/{STRING}/{STRING_HASH}"),
    ((0, "/robot1/chatter", STRING, STRING_HASH), f"0/robot1/chatter/{STRING}/{STRING_HASH}"),
    (
        (2, "/add_two_ints", ADD_TWO_INTS, ADD_TWO_INTS_HASH),
        f"2/add_two_ints/{ADD_TWO_INTS}/{ADD_TWO_INTS_HASH}",
    ),
]
DOC_NODE = "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/listener"
DOC_SUBSCRIPTION = (
    "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/10/MS/%/%/listener/%chatter/"
    f"{STRING}/{STRING_HASH}/::,10:,:,:,,"
)
DOC_PUBLISHER = (
    "@ros2_lv/2/8b20917502ee955ac4476e0266340d5c/0/10/MP/%/%/talker/%chatter/"
    f"{STRING}/{STRING_HASH}/::,7:,:,:,,"
)
DOC_SERVICE = (
    "@ros2_lv/2/f9980ee0495eaafb3e38f0d19e2eae12/0/10/SS/%/%/add_two_ints_server/"
    f"%add_two_ints/{ADD_TWO_INTS}/{ADD_TWO_INTS_HASH}/::,10:,:,:,,"
)
DOC_CLIENT = (
    "@ros2_lv/2/e1dc8d1b45ae8717fce78689cc655685/0/10/SC/%/%/add_two_ints_client/"
    f"%add_two_ints/{ADD_TWO_INTS}/{ADD_TWO_INTS_HASH}/::,10:,:,:,,"
)


@pytest.mark.parametrize("arguments, expected", DOC_KEYS)
def test_topic_keys_are_the_design_docs(arguments, expected):
    assert topic_key(*arguments) == expected


def test_the_issues_example_key():
    key = topic_key(0, Ros2Face().cmd_fqn(1), Twist.DDS_NAME, Twist.TYPE_HASH)
    assert key == (
        "0/robot_1/cmd_vel/geometry_msgs::msg::dds_::Twist_/"
        "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a"
    )


def test_humble_keys_carry_the_placeholder():
    assert topic_key(0, "/chatter", STRING, HUMBLE_TYPE_HASH) == (
        f"0/chatter/{STRING}/TypeHashNotSupported"
    )


def test_the_node_token_is_the_design_docs():
    assert node_token(2, "aac3178e146ba6f1fc6e6a4085e77f21", 0, "/", "listener") == DOC_NODE
    assert parse_token(DOC_NODE) == Token(
        2, "aac3178e146ba6f1fc6e6a4085e77f21", 0, 0, "NN", "/", "/", "listener"
    )


@pytest.mark.parametrize(
    "token, kind, zid, node, topic, type_name, type_hash, depth",
    [
        (DOC_SUBSCRIPTION, "MS", "aac3178e146ba6f1fc6e6a4085e77f21", "listener", "/chatter",
         STRING, STRING_HASH, 10),
        (DOC_PUBLISHER, "MP", "8b20917502ee955ac4476e0266340d5c", "talker", "/chatter",
         STRING, STRING_HASH, 7),
        (DOC_SERVICE, "SS", "f9980ee0495eaafb3e38f0d19e2eae12", "add_two_ints_server",
         "/add_two_ints", ADD_TWO_INTS, ADD_TWO_INTS_HASH, 10),
        (DOC_CLIENT, "SC", "e1dc8d1b45ae8717fce78689cc655685", "add_two_ints_client",
         "/add_two_ints", ADD_TWO_INTS, ADD_TWO_INTS_HASH, 10),
    ],
)  # fmt: skip
def test_endpoint_tokens_are_the_design_docs(
    token, kind, zid, node, topic, type_name, type_hash, depth
):
    qos = Qos("reliable", "volatile", "keep_last", depth)
    built = endpoint_token(kind, 2, zid, 0, 10, "/", node, topic, type_name, type_hash, qos)
    assert built == token
    assert parse_token(token) == Token(
        2, zid, 0, 10, kind, "/", "/", node, topic, type_name, type_hash, qos
    )


def test_anicovs_own_tokens_name_the_robots_topics():
    face = Ros2Face()
    zid = "1f"
    token = endpoint_token(
        PUBLISHER, 0, zid, 3, 4, face.node_namespace(5), "anicov_agent", face.cmd_fqn(5),
        Twist.DDS_NAME, Twist.TYPE_HASH, CMD_QOS,
    )  # fmt: skip
    assert token == (
        "@ros2_lv/0/1f/3/4/MP/%/%robot_5/anicov_agent/%robot_5%cmd_vel/"
        f"geometry_msgs::msg::dds_::Twist_/{Twist.TYPE_HASH}/::,10:,:,:,,"
    )
    parsed = parse_token(token)
    assert face.robot_of_cmd_topic(parsed.topic) == 5
    assert parsed.namespace == "/robot_5" and parsed.qos == CMD_QOS
    pose = endpoint_token(
        SUBSCRIPTION, 0, zid, 3, 5, "/", "anicov_tracker", face.pose_fqn(5),
        PoseStamped.DDS_NAME, PoseStamped.TYPE_HASH, POSE_QOS,
    )  # fmt: skip
    assert pose.endswith(
        f"/%robot_5%pose/{PoseStamped.DDS_NAME}/{PoseStamped.TYPE_HASH}/2::,5:,:,:,,"
    )
    assert parse_token(pose).qos == POSE_QOS


@given(
    st.sampled_from(["reliable", "best_effort"]),
    st.sampled_from(["volatile", "transient_local"]),
    st.sampled_from(["keep_last", "keep_all"]),
    st.integers(1, 2**31 - 1),
)
def test_qos_strings_read_back(reliability, durability, history, depth):
    qos = Qos(reliability, durability, history, depth)
    assert parse_qos_keyexpr(qos_keyexpr(qos)) == qos


def test_qos_defaults_are_rmw_zenohs():
    assert qos_keyexpr(Qos("reliable", "volatile", "keep_last", 42)) == "::,:,:,:,,"
    assert qos_keyexpr(Qos("best_effort", "transient_local", "keep_all", 1)) == "2:1:2,1:,:,:,,"
    # A foreign endpoint's deadline, lifespan and lease are checked and dropped.
    assert parse_qos_keyexpr("::,:1,5:2,0:1,3,0") == Qos("reliable", depth=42)


def test_liveliness_key_matches_a_domain():
    assert liveliness_key(3) == "@ros2_lv/3/**"


@pytest.mark.parametrize(
    "token, match",
    [
        ("@ros2_lv/0/ab/0/0/NN/%/%", "9 \\(node\\) or 13"),
        ("@other/0/ab/0/0/NN/%/%/n", "9 \\(node\\) or 13"),
        ("@ros2_lv/0/ab/0/0/NN/%/%/n/", "9 \\(node\\) or 13"),
        ("@ros2_lv/0/ab/0/0/XX/%/%/n", "token kind"),
        ("@ros2_lv/0/ab/0/0/MP/%/%/n", "token kind"),
        ("@ros2_lv/x/ab/0/0/NN/%/%/n", "token domain_id"),
        ("@ros2_lv/0/ab/-1/0/NN/%/%/n", "token node_id"),
        ("@ros2_lv/0/AB/0/0/NN/%/%/n", "zid"),
        ("@ros2_lv/0/ab/0/0/NN/%/robot_1/n", "namespace"),
        (DOC_PUBLISHER.replace("%chatter", "chatter"), "token topic"),
        (DOC_PUBLISHER.replace(STRING_HASH, "RIHS01_00"), "type_hash"),
        (DOC_PUBLISHER.replace(STRING + "/", "String/"), "dds_type_name"),
        (DOC_PUBLISHER.replace("::,7:,:,:,,", "::,7:,:,:,"), "token qos"),
        (DOC_PUBLISHER.replace("::,7:,:,:,,", "9::,7:,:,:,,"), "unsupported reliability"),
        (DOC_PUBLISHER.replace("::,7:,:,:,,", "::,x:,:,:,,"), "decimal numbers"),
        (42, "token: expected a string"),
    ],
)
def test_bad_tokens_are_refused(token, match):
    with pytest.raises(InputError, match=match):
        parse_token(token)


def test_builders_refuse_what_no_token_can_hold():
    with pytest.raises(InputError, match="node_name"):
        node_token(0, "ab", 0, "/", "a/b")
    with pytest.raises(InputError, match="kind"):
        endpoint_token("NN", 0, "ab", 0, 1, "/", "n", "/t", STRING, STRING_HASH, CMD_QOS)
    with pytest.raises(InputError, match="fqn"):
        topic_key(0, "chatter", STRING, STRING_HASH)
    with pytest.raises(InputError, match="qos.depth"):
        qos_keyexpr(Qos("reliable", depth=0))


# -- the attachment --------------------------------------------------------------------


def test_the_attachment_is_the_design_docs_layout():
    gid = bytes(range(16))
    data = Attachment(1, 1_700_000_000_123_456_789, gid).encode()
    expected = (
        bytes.fromhex("0100000000000000")  # sequence number 1, int64 little endian
        + struct.pack("<q", 1_700_000_000_123_456_789)  # source timestamp, ns
        + b"\x10"  # GID length 16
        + gid
    )
    assert data == expected and len(data) == ATTACHMENT_SIZE == 33
    assert Attachment.decode(data) == Attachment(1, 1_700_000_000_123_456_789, gid)


@given(
    st.integers(-(2**63), 2**63 - 1),
    st.integers(-(2**63), 2**63 - 1),
    st.binary(min_size=16, max_size=16),
)
def test_attachments_read_back(sequence, stamp, gid):
    assert Attachment.decode(Attachment(sequence, stamp, gid).encode()) == Attachment(
        sequence, stamp, gid
    )


@given(st.binary(max_size=64))
def test_any_bytes_give_an_attachment_or_an_input_error(data):
    try:
        attachment = Attachment.decode(data)
    except InputError:
        assert len(data) != 33 or data[16] != 16
    else:
        assert attachment.encode() == data


def test_bad_attachments_are_refused():
    good = Attachment(1, 2, bytes(16)).encode()
    with pytest.raises(InputError, match="expected 33 bytes, got 32"):
        Attachment.decode(good[:-1])
    with pytest.raises(InputError, match="GID length of 16, got 15"):
        Attachment.decode(good[:16] + b"\x0f" + good[17:])
    with pytest.raises(InputError, match="expected bytes"):
        Attachment.decode("x" * 33)
    with pytest.raises(InputError, match="attachment.gid"):
        Attachment(1, 2, bytes(15))


def test_gids_come_from_the_caller():
    assert make_gid(bytes(range(16))) == bytes(range(16))
    assert make_gid(np.random.default_rng(5)) == make_gid(np.random.default_rng(5))
    assert make_gid(random.Random(5)) == random.Random(5).randbytes(16)
    assert len(make_gid(np.random.default_rng(1))) == 16
    with pytest.raises(InputError, match="gid"):
        make_gid(b"short")
    with pytest.raises(InputError, match="gid"):
        make_gid(5)


def test_odometry_topics_have_their_own_key():
    face = Ros2Face(pose_type="odometry", pose_topic="odom")
    key = topic_key(0, face.pose_fqn(2), Odometry.DDS_NAME, Odometry.TYPE_HASH)
    assert key == f"0/robot_2/odom/nav_msgs::msg::dds_::Odometry_/{Odometry.TYPE_HASH}"
