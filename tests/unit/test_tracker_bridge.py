"""The tracker's ROS 2 bridge: newest poses per robot, cut into tiled frames."""

from __future__ import annotations

import numpy as np
import pytest

from anicov.geometry import ConvexRegion
from anicov.wire import TileGrid
from tracker.bridge import BridgedPose, PoseBridge

GRID = TileGrid.from_region(ConvexRegion.rectangle(2.0, 2.0), 1.0)


def pose(x, y, stamp_s, received_s, yaw=0.0):
    return BridgedPose(x, y, yaw, stamp_s, received_s)


def by_robot(frames):
    found = {}
    for frame in frames:
        for robot, x, y in zip(
            frame.ids.tolist(), frame.x_m.tolist(), frame.y_m.tolist(), strict=True
        ):
            found[robot] = (frame.tile, x, y)
    return found


def test_every_tile_gets_a_frame_and_each_robot_lands_in_its_tile():
    bridge = PoseBridge([0, 1, 2], GRID, timeout_s=0.5, stamps="header")
    bridge.on_pose(0, pose(0.5, 0.5, 1.0, 10.0))
    bridge.on_pose(1, pose(1.5, 0.5, 1.1, 10.0))
    bridge.on_pose(2, pose(1.5, 1.5, 1.2, 10.0))
    frames = bridge.frame(now_s=10.1, clock_s=99.0)
    assert [f.tile for f in frames] == GRID.all_tiles()
    assert {f.seq for f in frames} == {0}
    assert {f.stamp_s for f in frames} == {1.2}  # the newest header stamp
    assert by_robot(frames) == {0: ((0, 0), 0.5, 0.5), 1: ((1, 0), 1.5, 0.5), 2: ((1, 1), 1.5, 1.5)}
    assert bridge.frame(now_s=10.2, clock_s=99.0)[0].seq == 1


def test_a_robot_whose_poses_stop_leaves_the_frames_after_the_timeout():
    bridge = PoseBridge([0, 1], GRID, timeout_s=0.5, stamps="receipt")
    bridge.on_pose(0, pose(0.5, 0.5, 1.0, 10.0))
    bridge.on_pose(1, pose(1.5, 0.5, 1.0, 10.4))
    assert set(by_robot(bridge.frame(10.5, clock_s=3.0))) == {0, 1}
    frames = bridge.frame(10.51, clock_s=3.25)
    assert set(by_robot(frames)) == {1}
    assert frames[0].stamp_s == 3.25  # receipt: the bridge's own clock
    assert bridge.fresh(11.0) == []


def test_unknown_robots_and_reordered_poses_are_not_kept():
    bridge = PoseBridge([0], GRID, timeout_s=1.0, stamps="header")
    assert bridge.frame(0.0, 0.0) is None
    assert not bridge.on_pose(7, pose(0.5, 0.5, 1.0, 0.0))
    assert bridge.on_pose(0, pose(0.5, 0.5, 2.0, 0.0))
    assert bridge.on_pose(0, pose(1.5, 1.5, 1.0, 0.1))  # older stamp: ignored
    assert by_robot(bridge.frame(0.2, 0.0))[0] == ((0, 0), 0.5, 0.5)


def test_stamps_must_be_named():
    with pytest.raises(ValueError, match="stamps"):
        PoseBridge([0], GRID, 1.0, "wall")


def test_empty_frames_keep_the_robots_clock():
    bridge = PoseBridge([0], GRID, timeout_s=0.1, stamps="header")
    bridge.on_pose(0, pose(0.5, 0.5, 4.0, 0.0))
    frames = bridge.frame(5.0, clock_s=0.0)
    assert all(len(f.ids) == 0 for f in frames)
    assert np.isclose(frames[0].stamp_s, 4.0)
