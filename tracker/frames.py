"""From the truth stream to camera frames cut into tiles, on simulation time (pure).

The camera is clocked by the truth stamps, so it follows the world's time scale and a
run replays exactly. Frame ``k`` is exposed at ``t_k = k / frame_rate_hz`` and reports the
latest truth at ``t_k`` (stamp <= t_k, so up to one truth period older); it is released
when the truth stream reaches ``t_k + latency_s``. At most one frame is exposed per truth
frame: instants the truth stream skipped over are not filmed (``skipped_frames``), so keep
the truth rate at or above the camera rate. A truth clock that goes backwards means the
world restarted: the schedule starts afresh and unreleased frames are discarded.
"""

from __future__ import annotations

import collections
import math

import numpy as np

from anicov.wire import PoseFrame, TileGrid, TruthFrame
from tracker.camera import Camera, observe

_EPS_FRAMES = 1e-6  # stamps within this many frame periods of an instant count as on it


class FrameMaker:
    """Turns truth frames into tiled pose frames, with the camera's effects and latency.

    Parameters
    ----------
    camera : Camera
    grid : TileGrid
        Tiles of the pose stream; every tile gets a frame, empty or not.
    rng : numpy.random.Generator
        Noise source (seeded by the caller).
    """

    def __init__(self, camera: Camera, grid: TileGrid, rng: np.random.Generator) -> None:
        self._camera = camera
        self._grid = grid
        self._rng = rng
        self._held: TruthFrame | None = None
        self._next_frame = 0
        self._pending: collections.deque[tuple[float, list[PoseFrame]]] = collections.deque()
        self.skipped_frames = 0
        self.restarts = 0

    def on_truth(self, truth: TruthFrame) -> list[list[PoseFrame]]:
        """Take the next truth frame; return the frames due for release by its stamp.

        Returns
        -------
        list of list of PoseFrame
            Released frames, oldest first; each is one PoseFrame per tile of the grid.
        """
        rate_hz = self._camera.frame_rate_hz
        if self._held is not None and truth.stamp_s < self._held.stamp_s:
            self._held = None
            self._pending.clear()
            self.restarts += 1
        if self._held is None:
            self._next_frame = math.ceil(truth.stamp_s * rate_hz - _EPS_FRAMES)
        latest = math.floor(truth.stamp_s * rate_hz + _EPS_FRAMES)
        if latest >= self._next_frame:
            exposure_s = latest / rate_hz
            on_instant = truth.stamp_s <= exposure_s + _EPS_FRAMES / rate_hz
            source = truth if on_instant or self._held is None else self._held
            self.skipped_frames += latest - self._next_frame
            self._next_frame = latest + 1
            release_s = exposure_s + self._camera.latency_s
            self._pending.append((release_s, self._expose(source, exposure_s, latest)))
        self._held = truth
        released = []
        while self._pending and self._pending[0][0] <= truth.stamp_s + _EPS_FRAMES / rate_hz:
            released.append(self._pending.popleft()[1])
        return released

    def _expose(self, truth: TruthFrame, exposure_s: float, seq: int) -> list[PoseFrame]:
        detected, xy_m, theta_rad = observe(truth.xy_m, truth.theta_rad, self._camera, self._rng)
        ids, xy_m, theta_rad = truth.ids[detected], xy_m[detected], theta_rad[detected]
        tiles = self._grid.tiles_of(xy_m)
        flat = tiles[:, 1] * self._grid.nx + tiles[:, 0]
        order = np.argsort(flat, kind="stable")
        bounds = np.searchsorted(flat[order], np.arange(self._grid.nx * self._grid.ny + 1))
        frames = []
        for index, (tx, ty) in enumerate(self._grid.all_tiles()):
            rows = order[bounds[index] : bounds[index + 1]]
            frames.append(
                PoseFrame(
                    stamp_s=exposure_s,
                    seq=seq,
                    tile=(tx, ty),
                    ids=ids[rows],
                    x_m=xy_m[rows, 0],
                    y_m=xy_m[rows, 1],
                    theta_rad=theta_rad[rows],
                )
            )
        return frames
