"""What the agent knows of the swarm: the latest pose frame of each tile and who is alive.

Pure bookkeeping, no Zenoh and no clock (receive times are arguments). The node feeds it
from its subscriber callbacks under a lock and takes a :class:`PoseView` once per control
tick; the decision (:mod:`agents.core`) works on that immutable view only.

Freshness. The tracker publishes every tile every camera frame with the frame's ``seq``,
so a tile whose latest frame is ``seq`` tells "these robots, and nobody else, were there
at that frame". The *current frame* is the one of the agent's own latest pose; a tile is
*fresh* if its latest frame is at most ``max_frame_lag`` frames older, and only fresh
tiles count towards the known radius. A neighbour is an alive robot whose latest
detection (in any tile) is at most ``max_frame_lag`` frames older than the current frame:
a robot the camera missed for a frame or two keeps its last position instead of
vanishing from the partition.

Obstacles. A robot the book has seen (in any tile, at any frame) whose liveliness token
is absent has no cell, but its body is still there: a dead robot's controller is gone,
the world halts it and the camera keeps filming it, so its latest detection is where
it stands (the last one the agent got, if the camera lost it or its tile is no longer
listened to). The view lists those positions as obstacles for the buffered cells
(:mod:`anicov.geometry.buffered`).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np

from anicov.geometry import ConvexRegion
from anicov.wire import DropCounter, PoseFrame, TileGrid

Tile = tuple[int, int]


@dataclass(frozen=True, eq=False)
class OwnPose:
    """The agent's own latest measured pose.

    Attributes
    ----------
    xy_m : ndarray, shape (2,)
        Position, metres (projected into Q if it was just outside).
    theta_rad : float
        Heading, radians.
    stamp_s : float
        Camera exposure time of its frame, simulation seconds.
    seq : int
        Camera frame number.
    received_s : float
        When the agent received it, on the agent's monotonic clock, seconds.
    """

    xy_m: np.ndarray
    theta_rad: float
    stamp_s: float
    seq: int
    received_s: float


@dataclass(frozen=True, eq=False)
class PoseView:
    """An immutable snapshot of the book for one control tick.

    Attributes
    ----------
    version : int
        Increases whenever a frame is stored or a robot's liveliness changes.
    own : OwnPose or None
        None until the agent has seen itself.
    fresh_tiles : frozenset of (tx, ty)
        Tiles whose latest frame is fresh relative to ``own.seq`` (empty if ``own`` is None).
    ids : ndarray of int, shape (m,)
        Alive robots other than this one, seen at most ``max_frame_lag`` frames before
        the current frame.
    xy_m : ndarray, shape (m, 2)
        Their positions, metres.
    obstacles_xy_m : ndarray, shape (s, 2)
        Latest detections of the robots seen whose liveliness token is absent (dead, or
        not started yet), metres, in id order.
    """

    version: int
    own: OwnPose | None
    fresh_tiles: frozenset[Tile]
    ids: np.ndarray
    xy_m: np.ndarray
    obstacles_xy_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))


class _PlainRegion:
    """Q in plain Python floats, for the few poses of one frame.

    ``admit`` gives the same answers as :meth:`ConvexRegion.contains` and
    :meth:`ConvexRegion.project` up to rounding, without numpy's per-call overhead (which
    dominates for a handful of points).

    Parameters
    ----------
    region : ConvexRegion
        Q.
    tolerance_m : float
        Metres a pose may lie outside Q and still be admitted (projected into Q).
    """

    def __init__(self, region: ConvexRegion, tolerance_m: float) -> None:
        # (nx, ny, offset, offset + tolerance): Q = {p : nx px + ny py <= offset}.
        self._halfplanes = tuple(
            (nx, ny, offset, offset + tolerance_m)
            for (nx, ny), offset in zip(
                region.normals.tolist(), region.offsets.tolist(), strict=True
            )
        )
        # (x0, y0, dx, dy, dx^2 + dy^2) of each edge (x0, y0) -> (x0 + dx, y0 + dy).
        vertices = region.vertices.tolist()
        self._edges = tuple(
            (x0, y0, x1 - x0, y1 - y0, (x1 - x0) ** 2 + (y1 - y0) ** 2)
            for (x0, y0), (x1, y1) in zip(vertices, vertices[1:] + vertices[:1], strict=True)
        )

    def admit(self, x_m: float, y_m: float) -> tuple[float, float] | None:
        """``(x_m, y_m)`` if in Q, its projection into Q if just outside, else None (metres).

        "Just outside" is at most the tolerance outside Q.
        """
        inside = True
        for nx, ny, offset, limit in self._halfplanes:
            distance = nx * x_m + ny * y_m
            if distance > limit:
                return None
            if distance > offset:
                inside = False
        return (x_m, y_m) if inside else self._project(x_m, y_m)

    def _project(self, x_m: float, y_m: float) -> tuple[float, float]:
        """The nearest point of Q's boundary to a point outside Q, metres."""
        best, nearest = math.inf, (x_m, y_m)
        for x0, y0, dx, dy, length2 in self._edges:
            t = min(max(((x_m - x0) * dx + (y_m - y0) * dy) / length2, 0.0), 1.0)
            px, py = x0 + t * dx, y0 + t * dy
            gap = (px - x_m) * (px - x_m) + (py - y_m) * (py - y_m)
            if gap < best:
                best, nearest = gap, (px, py)
        return nearest


class PoseBook:
    """Latest pose frame per tile, liveliness of robots, the agent's own pose.

    Parameters
    ----------
    robot : int
        This agent's robot id.
    region : ConvexRegion
        Q; poses farther than ``tolerance_m`` outside it are dropped, nearer ones projected.
    grid : TileGrid
        The tracker's tiles; a frame of a tile outside it is dropped (``tile_outside_grid``:
        the tracker and the agent disagree on ``tile_size_m``).
    tolerance_m : float
        Metres.
    max_frame_lag : int
        Frames a tile may lag the own pose's frame and still be fresh.
    restart_after_s : float
        A frame not newer than its tile's latest is a restarted stream (the world restarted
        and frame numbers began again), not a duplicate, if that latest frame was received
        more than this long ago (agent clock, seconds): the book then forgets everything.
    drops : DropCounter
        Where rejected frames and poses are counted.
    logger : logging.Logger
    """

    def __init__(
        self,
        robot: int,
        region: ConvexRegion,
        grid: TileGrid,
        tolerance_m: float,
        max_frame_lag: int,
        restart_after_s: float,
        drops: DropCounter,
        logger: logging.Logger,
    ) -> None:
        self._robot = robot
        self._region = _PlainRegion(region, tolerance_m)
        self._grid = grid
        self._max_frame_lag = max_frame_lag
        self._restart_after_s = restart_after_s
        self._drops = drops
        self._logger = logger
        self._tiles: dict[Tile, tuple[int, float]] = {}  # tile -> latest (seq, received_s)
        self._seen: dict[int, tuple[int, tuple[float, float]]] = {}  # robot -> last (seq, xy)
        self._alive: set[int] = set()
        self._own: OwnPose | None = None
        self._version = 0

    def set_alive(self, robot: int, alive: bool) -> None:
        """Record that ``robot``'s liveliness token appeared (True) or vanished (False)."""
        if alive == (robot in self._alive):
            return
        if alive:
            self._alive.add(robot)
        else:
            self._alive.discard(robot)
        self._version += 1
        self._logger.info("robot %d is %s", robot, "alive" if alive else "gone")

    def add(self, key_tile: Tile, frame: PoseFrame, received_s: float) -> None:
        """Store a decoded frame that arrived on tile key ``key_tile`` at ``received_s``.

        Drops (and counts) the whole frame if its tile disagrees with its key
        (``tile_mismatch``), lies outside the grid (``tile_outside_grid``) or its ``seq``
        is not newer than the tile's latest (``duplicate`` / ``out_of_order``; but see
        ``restart_after_s``); drops single poses outside Q (``out_of_region``).
        """
        if frame.tile != key_tile:
            self._drops.drop("tile_mismatch", f"frame of tile {frame.tile} on key {key_tile}")
            return
        if not (key_tile[0] < self._grid.nx and key_tile[1] < self._grid.ny):
            self._drops.drop(
                "tile_outside_grid",
                f"tile {key_tile} outside the "
                f"{self._grid.nx} x {self._grid.ny} grid (check tile_size_m)",
            )
            return
        seq = frame.seq
        last = self._tiles.get(key_tile)
        if last is not None and seq <= last[0]:
            last_seq, last_received_s = last
            if received_s - last_received_s <= self._restart_after_s:
                kind = "duplicate" if seq == last_seq else "out_of_order"
                self._drops.drop(kind, f"tile {key_tile}: seq {seq} after {last_seq}")
                return
            self._logger.info(
                "pose stream restarted (tile %s: seq %d after %d); starting afresh",
                key_tile,
                seq,
                last_seq,
            )
            self._tiles.clear()
            self._seen.clear()
            self._own = None
        self._tiles[key_tile] = (seq, received_s)
        self._version += 1
        # Plain floats: a frame holds a handful of robots, too few for numpy to pay off.
        for robot, x, y, theta in zip(
            frame.ids.tolist(),
            frame.x_m.tolist(),
            frame.y_m.tolist(),
            frame.theta_rad.tolist(),
            strict=True,
        ):
            xy = self._region.admit(x, y)
            if xy is None:
                self._drops.drop("out_of_region", f"tile {key_tile}: robot {robot} outside Q")
                continue
            seen = self._seen.get(robot)
            if seen is not None and seq <= seen[0]:
                continue
            self._seen[robot] = (seq, xy)
            if robot == self._robot:
                self._own = OwnPose(np.array(xy), theta, frame.stamp_s, seq, received_s)

    def view(self) -> PoseView:
        """The current snapshot (cheap: one pass over the tiles and the robots seen)."""
        own = self._own
        if own is None:
            return PoseView(
                self._version, None, frozenset(), np.zeros(0, np.int64), np.zeros((0, 2))
            )
        oldest = own.seq - self._max_frame_lag
        fresh = frozenset(t for t, (seq, _) in self._tiles.items() if seq >= oldest)
        others = sorted(
            robot
            for robot, (seq, _) in self._seen.items()
            if seq >= oldest and robot != self._robot and robot in self._alive
        )
        xy = np.array([self._seen[robot][1] for robot in others]).reshape(-1, 2)
        obstacles = np.array(
            [
                xy
                for robot, (_, xy) in sorted(self._seen.items())
                if robot != self._robot and robot not in self._alive
            ]
        ).reshape(-1, 2)
        return PoseView(self._version, own, fresh, np.array(others, dtype=np.int64), xy, obstacles)
