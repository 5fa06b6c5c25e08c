"""From ROS 2 robots' own poses to tiled pose frames: the tracker as a mocap bridge (pure).

With ``source = "ros2"`` the tracker films nothing: each robot (or a motion-capture
driver) publishes its pose, and the tracker turns the newest pose of every robot into
the usual frames, one :class:`~anicov.wire.PoseFrame` per tile, at its frame rate. So the
agents read poses exactly as they do from the camera, and a robot whose poses stop
leaves the frames once its newest pose is older than ``timeout_s``: its neighbours drop
it within their frame lag, as they drop a robot the camera no longer sees.

Each frame is stamped with the newest pose stamp it carries (``stamps = "header"``: the
robots' clocks are the run's simulated clock, as a simulator's ``use_sim_time``) or
with the bridge's own clock (``"receipt"``: real robots, whose clocks the run does not
share; the time of the frame, simulated seconds since the tracker started).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from anicov.wire import PoseFrame, TileGrid

STAMPS = ("header", "receipt")


@dataclass(frozen=True)
class BridgedPose:
    """One robot's newest pose: metres, radians, its stamp and when it came (seconds)."""

    x_m: float
    y_m: float
    yaw_rad: float
    stamp_s: float
    received_s: float


class PoseBridge:
    """The newest pose of each robot, cut into tiled frames on demand.

    Parameters
    ----------
    ids : iterable of int
        The robots bridged; poses of others are refused by :meth:`on_pose`.
    grid : TileGrid
    timeout_s : float
        A pose older than this (receipt to frame, seconds of the caller's clock) is left
        out of the frames.
    stamps : str
        ``"header"`` or ``"receipt"`` (module docstring).
    """

    def __init__(self, ids, grid: TileGrid, timeout_s: float, stamps: str) -> None:
        if stamps not in STAMPS:
            raise ValueError(f"stamps: expected one of {STAMPS}, got {stamps!r}")
        self._ids = frozenset(int(i) for i in ids)
        self._grid = grid
        self._timeout_s = timeout_s
        self._stamps = stamps
        self._poses: dict[int, BridgedPose] = {}
        self.seq = 0

    def on_pose(self, robot: int, pose: BridgedPose) -> bool:
        """Keep ``pose`` as ``robot``'s newest; False (kept nothing) for an unknown robot.

        A pose whose stamp is older than the held one is ignored (a reordered message).
        """
        if robot not in self._ids:
            return False
        held = self._poses.get(robot)
        if held is None or pose.stamp_s >= held.stamp_s:
            self._poses[robot] = pose
        return True

    def fresh(self, now_s: float) -> list[int]:
        """The robots whose newest pose is at most ``timeout_s`` old at ``now_s``, sorted."""
        return sorted(
            robot
            for robot, pose in self._poses.items()
            if now_s - pose.received_s <= self._timeout_s
        )

    def frame(self, now_s: float, clock_s: float) -> list[PoseFrame] | None:
        """The next frame, one PoseFrame per tile of the grid, or None before any pose.

        Parameters
        ----------
        now_s : float
            The caller's clock (the one of ``received_s``), seconds.
        clock_s : float
            The bridge's own clock, simulated seconds: the stamp with ``"receipt"``.
        """
        if not self._poses:
            return None
        robots = self.fresh(now_s)
        if self._stamps == "receipt":
            stamp_s = clock_s
        else:  # the newest stamp held: the robots' clock, also while all are stale
            stamp_s = max(pose.stamp_s for pose in self._poses.values())
        ids = np.array(robots, dtype=np.int64)
        xy_m = np.array([(self._poses[r].x_m, self._poses[r].y_m) for r in robots]).reshape(-1, 2)
        yaw_rad = np.array([self._poses[r].yaw_rad for r in robots], dtype=float)
        tiles = self._grid.tiles_of(xy_m)
        frames = []
        for tile in self._grid.all_tiles():
            rows = np.flatnonzero((tiles[:, 0] == tile[0]) & (tiles[:, 1] == tile[1]))
            frames.append(
                PoseFrame(
                    stamp_s=stamp_s,
                    seq=self.seq,
                    tile=tile,
                    ids=ids[rows],
                    x_m=xy_m[rows, 0],
                    y_m=xy_m[rows, 1],
                    theta_rad=yaw_rad[rows],
                )
            )
        self.seq += 1
        return frames
