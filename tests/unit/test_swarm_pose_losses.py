"""Runs on external robots: a robot whose tracked poses stop is lost; a short gap is not."""

from __future__ import annotations

import numpy as np

from anicov.swarm.model import replay
from anicov.swarm.recording import LOST_AFTER_S, POSE_FOUND, POSE_LOST, Truth, pose_losses
from anicov.wire import Status

FRAME_NS = 33_000_000  # 30 frames a second


def truth_of(seen: np.ndarray) -> Truth:
    frames, n = seen.shape
    log_ns = np.arange(frames, dtype=np.int64) * FRAME_NS
    return Truth(
        log_ns,
        log_ns * 1e-9,
        np.arange(n),
        np.zeros((frames, n, 2)),
        np.zeros((frames, n)),
        np.full((frames, n), np.nan),
        np.arange(frames, dtype=np.int64),
    )


def test_a_gap_shorter_than_the_pose_timeout_is_no_loss_a_longer_one_is():
    seen = np.ones((120, 3), dtype=bool)
    short = int(0.8 * LOST_AFTER_S * 1e9 / FRAME_NS)
    seen[10 : 10 + short, 0] = False  # a late stream: shorter than LOST_AFTER_S
    seen[40:70, 1] = False  # 1 s away, then back
    seen[90:, 2] = False  # gone for good
    events = [(t, e.name, e.robot) for t, e in pose_losses(truth_of(seen), seen)]
    assert events == [
        (40 * FRAME_NS, POSE_LOST, 1),
        (70 * FRAME_NS, POSE_FOUND, 1),
        (90 * FRAME_NS, POSE_LOST, 2),
    ]


def status(robot: int, neighbours: list[int], converged: bool = True) -> Status:
    return Status(
        robot=robot,
        seq=0,
        stamp_s=0.0,
        position=[0.0, 0.0],
        centroid=[0.0, 0.0],
        mass=1.0,
        cost=0.0,
        cell=np.zeros((0, 2)),
        neighbours=neighbours,
        certified=True,
        converged=converged,
        stale=False,
        drops={},
        rate_hz=10.0,
        rx_messages={},
        rx_bytes={},
    )


def test_a_robot_found_again_counts_in_the_swarm_again():
    seen = np.ones((60, 2), dtype=bool)
    seen[10:40, 1] = False
    events = pose_losses(truth_of(seen), seen)
    tokens = [(0, 0, True), (0, 1, True)]
    late = 50 * FRAME_NS
    statuses = [(late, status(0, [1])), (late, status(1, [0]))]
    model = replay(statuses, tokens, events, 60 * FRAME_NS)
    assert model.converged  # robot 1 is back: its neighbour's listing is no dead robot
