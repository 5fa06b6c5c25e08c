"""PoseBook admits and projects poses as ConvexRegion.contains / project do (plain floats)."""

import logging

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from agents.poses import PoseBook
from anicov.wire import DropCounter, PoseFrame, TileGrid

from .strategies import convex_regions, finite

LOG = logging.getLogger("test_agent_poses")


def _book(region, tolerance_m):
    grid = TileGrid.from_region(region, 100.0)  # one tile holds the whole region
    drops = DropCounter(LOG)
    return PoseBook(0, region, grid, tolerance_m, 2, 1.0, drops, LOG), drops


def _frame(xy, ids=None):
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    ids = list(range(len(xy))) if ids is None else ids
    return PoseFrame(
        stamp_s=0.5,
        seq=3,
        tile=(0, 0),
        ids=ids,
        x_m=xy[:, 0],
        y_m=xy[:, 1],
        theta_rad=np.linspace(-1.0, 1.0, len(xy)),
    )


def _clear_of_the_margin(region, points, tolerance_m):
    """Points not within rounding of the admission boundary (numpy may fuse multiply-adds)."""
    distance = np.asarray(points) @ region.normals.T - region.offsets - tolerance_m
    return bool(np.all(np.abs(distance) > 1e-9))


@settings(max_examples=300, deadline=None)
@given(
    convex_regions(),
    st.tuples(st.floats(-3, 13, **finite), st.floats(-3, 13, **finite)),
    st.floats(0.0, 1.0, **finite),
)
def test_own_pose_is_admitted_and_projected_like_the_region_does(region, point, tolerance_m):
    assume(_clear_of_the_margin(region, [point], tolerance_m))
    book, drops = _book(region, tolerance_m)
    book.add((0, 0), _frame([point]), 0.0)
    own = book.view().own
    if region.contains(point, tol=tolerance_m):
        np.testing.assert_allclose(own.xy_m, region.project(point), rtol=0, atol=1e-12)
        assert own.xy_m.shape == (2,) and own.xy_m.dtype == np.float64
        if region.contains(point, tol=0.0):
            assert own.xy_m.tolist() == list(point)  # inside: kept as measured
        assert own.theta_rad == -1.0 and own.seq == 3 and drops.total == 0
    else:
        assert own is None and drops.snapshot() == {"out_of_region": 1}


@settings(max_examples=200, deadline=None)
@given(
    convex_regions(),
    st.lists(
        st.tuples(st.floats(-3, 13, **finite), st.floats(-3, 13, **finite)),
        min_size=1,
        max_size=8,
    ),
    st.floats(0.0, 1.0, **finite),
)
def test_frame_keeps_the_poses_in_the_region_projected(region, others, tolerance_m):
    points = np.array([region.centroid, *others])
    assume(_clear_of_the_margin(region, points[1:], tolerance_m))
    book, drops = _book(region, tolerance_m)
    for robot in range(len(points)):
        book.set_alive(robot, True)
    book.add((0, 0), _frame(points), 0.0)
    view = book.view()
    admitted = region.contains(points, tol=tolerance_m)
    expected = np.flatnonzero(admitted[1:]) + 1
    assert view.ids.tolist() == expected.tolist()
    assert view.xy_m.shape == (len(expected), 2)
    np.testing.assert_allclose(view.xy_m, region.project(points[expected]), rtol=0, atol=1e-12)
    assert drops.total == int(np.sum(~admitted))
