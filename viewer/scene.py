"""Wire messages in, Foxglove messages out: the pure core of the live view and the replay.

:class:`SwarmScene` is fed the decoded wire messages of one swarm (truth, camera poses,
statuses, sensor states, liveliness, launcher events), each with the time it arrived
(``time_ns``, Unix nanoseconds: the receive time live, the recorded log time in a
replay), and builds, on request, the Foxglove messages of :mod:`viewer.outlet`'s topics.
It opens no socket and reads no clock: time is an argument.

Frames (``foxglove.FrameTransforms``, x, y in metres, z up): ``world`` -> ``robot/<id>``
(the robot's position, its heading as yaw) -> ``robot/<id>/sensor`` (turned to the
sensor's orientation: the world's axes when no sensor is known).

The scene (``foxglove.SceneUpdate``), five entities per robot and the region:

- ``robot/<id>`` in frame ``robot/<id>`` (frame-locked: it follows the transform): the
  body (a cylinder of the truth's radius) and heading (an arrow); metadata ``robot``,
  ``source`` and ``alive``. A robot whose liveliness token is gone is drawn grey with a red
  cross where it stopped, and keeps its trail;
- ``robot/<id>/sensor`` in frame ``robot/<id>/sensor`` (frame-locked): the sensor ellipse
  (the level set ``||q - p||_L = s`` whose area is the cell's, ``s = c sqrt(|V| / (pi a
  b))``, so a robot at its optimum sits in a cell shaped like its ellipse; the region's
  share ``|Q| / n`` while the cell is unknown) and the robot's id;
- ``robot/<id>/cell`` in ``world``: the cell (the polygon of its status, outline and
  translucent fill; in the general case the viewer's own grid partition: label-image fill
  and staircase outline);
- ``robot/<id>/centroid`` in ``world``: the centroid of its status (a sphere), joined by a
  line to the position the status was computed at (the status's ``|p - C|``);
- ``robot/<id>/trail`` in ``world``: its trail;
- ``region`` in ``world``: Q's outline (the view config's, else the hull of the cells).

A moving density (``anicov/<swarm>/density`` frames, :meth:`SwarmScene.on_density`), per
component k, in ``world``:

- ``density/<k>``: the component's ellipses at 1 and 2 sigma (``(q - mu)^T S^-1 (q - mu)
  = 1, 4``), its mean a small sphere; the newest frame extrapolated to the poses' time
  (as the agents extrapolate it), so the ellipses move between frames; metadata
  ``component``, ``weight`` and ``stale`` (no frame within :data:`DENSITY_STALE_NS` of
  receive time: drawn grey). Sent only when it changed (a still component once per
  keyframe). A component of weight 0 is not drawn;
- ``density/<k>/path``: the means of the frames received (every :data:`TRAIL_SPACING`
  of Q's diameter, the newest :data:`DENSITY_PATH_POINTS`); a jump that changes the
  number of components starts the paths afresh.

Deltas and keyframes: an entity is sent only when what it draws changed (a robot that
only moved changes nothing but its transforms), and a transform only when its pose
changed; every :data:`KEYFRAME_PERIOD_NS` (and whenever the caller asks, e.g. when a
client subscribes) a keyframe resends everything: an ``ALL`` deletion, then every entity
and every transform. Entities that go away (a lost robot's cell) are deleted by id.

Robot poses come from the world's truth while it is heard (within :data:`TRUTH_HOLD_NS`),
else from the camera (hardware without a simulator); the simulated time of the poses is
the swarm metrics' ``t_s``.

Also: ``foxglove.PosesInFrame`` of the newest camera frame, JSON metrics of the swarm
per frame and of a robot per status (:data:`SWARM_SCHEMA`, :data:`ROBOT_SCHEMA`), and
``foxglove.Log`` for launcher events, lost robots, failure detection by the survivors and
convergence.
"""

from __future__ import annotations

import colorsys
import functools
import json
import math
from collections import deque
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import shapely
from foxglove.messages import (
    ArrowPrimitive,
    Color,
    CylinderPrimitive,
    FrameTransform,
    FrameTransforms,
    KeyValuePair,
    LinePrimitive,
    LinePrimitiveLineType,
    Log,
    LogLevel,
    Point3,
    Pose,
    PosesInFrame,
    Quaternion,
    SceneEntity,
    SceneEntityDeletion,
    SceneEntityDeletionType,
    SceneUpdate,
    SpherePrimitive,
    TextPrimitive,
    Timestamp,
    TriangleListPrimitive,
    Vector3,
)

from anicov.geometry import ConvexRegion, DensityState, Sensor, grid_partition
from anicov.swarm import RUN_STOP, SwarmModel
from anicov.wire import DensityFrame, Event, PoseFrame, SensorState, Status, TruthFrame
from viewer.config import ViewConfig

WORLD_FRAME = "world"
REGION_ENTITY = "region"
KEYFRAME_PERIOD_NS = 1_000_000_000
"""A keyframe (every entity and transform, after an ``ALL`` deletion) at least this often
(ns of ``time_ns``); between keyframes only what changed is sent."""
LABEL_ANGLE_STEP = math.radians(5)
"""The id label sits above the robot in the world (the sensor frame turned back by the
sensor's orientation, rounded to this step, rad): a turret's turn moves it no more than
half a step off, and its entity is resent only once the rounded angle changes."""
TRUTH_HOLD_NS = 1_000_000_000
"""Robot poses come from the camera once the truth has been silent this long (ns)."""
TRAIL_POINTS = 100
"""Most points of a robot's trail (the newest are kept)."""
TRAIL_SPACING = 1 / 150
"""A trail point is added once the robot moved this fraction of Q's diameter (or of 1 m
without a region) from the last one."""
ELLIPSE_POINTS = 40
ELLIPSE_BINS = 50
"""Ellipse levels are rounded to ``exp(k / ELLIPSE_BINS)`` (2 % steps), so an ellipse is
recomputed only when its cell changed by more than that."""
GENERAL_CELLS_PERIOD_NS = 1_000_000_000
"""General cells are recomputed at most this often (ns): a grid partition of the swarm."""
GRID_PIXELS = 160
"""Pixels across Q's longest side of the general cells' grid."""
HULL_PERIOD_NS = 1_000_000_000
"""Without a configured region, its outline (the hull of the cells) is redone this often."""
CELL_ALPHA = 0.25
DENSITY_PATH_POINTS = 400
"""Most points of a density component's path (the newest are kept)."""
DENSITY_STALE_NS = 1_000_000_000
"""A density with no frame for this long (receive time, ns) is drawn as stale."""
DENSITY_ENTITY = "density"
LEVELS = {"kill": LogLevel.Warning, "exit": LogLevel.Warning}
"""Log level of launcher events by name (others: Info)."""

_IDENTITY = Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)
_ORIGIN = Vector3(x=0.0, y=0.0, z=0.0)
_GREY = Color(r=0.55, g=0.55, b=0.55, a=1.0)
_RED = Color(r=0.9, g=0.1, b=0.1, a=1.0)
_BLACK = Color(r=0.1, g=0.1, b=0.1, a=1.0)
_WHITE = Color(r=1.0, g=1.0, b=1.0, a=1.0)
_DENSITY = Color(r=0.95, g=0.25, b=0.85, a=1.0)
_DENSITY_FAINT = Color(r=0.95, g=0.25, b=0.85, a=0.5)
_DENSITY_STALE = Color(r=0.6, g=0.45, b=0.6, a=0.7)

SWARM_SCHEMA = {
    "title": "anicov.SwarmMetrics",
    "type": "object",
    "description": "The swarm at one scene frame (times simulated seconds, lengths metres)",
    "properties": {
        "t_s": {"type": "number", "description": "simulated time of the poses drawn, s"},
        "cost": {
            "type": "number",
            "description": "H: sum of the alive agents' latest reported cost terms",
        },
        "alive": {"type": "integer", "description": "robots whose liveliness token is up"},
        "robots": {"type": "integer", "description": "robots seen"},
        "max_offset_m": {"type": "number", "description": "largest |p - C| of the alive, m"},
        "min_rate_hz": {"type": "number", "description": "smallest control rate, Hz"},
        "drops": {"type": "integer", "description": "inputs dropped, summed over agents"},
        "mean_neighbours": {"type": "number", "description": "mean Voronoi neighbours"},
        "converged": {
            "type": "boolean",
            "description": "every alive agent converged, no dead neighbour",
        },
    },
}
ROBOT_SCHEMA = {
    "title": "anicov.RobotMetrics",
    "type": "object",
    "description": "One agent's status (times simulated seconds, lengths metres)",
    "properties": {
        "robot": {"type": "integer"},
        "t_s": {"type": "number", "description": "simulated time of the status, s"},
        "offset_m": {"type": "number", "description": "|p - C|, m"},
        "rate_hz": {"type": "number", "description": "achieved control rate, Hz"},
        "drops": {"type": "integer", "description": "inputs the agent dropped so far"},
        "neighbours": {"type": "integer", "description": "Voronoi neighbours"},
        "cost": {"type": "number", "description": "the agent's term of H"},
        "mass": {"type": "number", "description": "integral of phi over the cell"},
        "certified": {"type": "boolean"},
        "converged": {"type": "boolean"},
        "stale": {"type": "boolean"},
    },
}


class Frame(NamedTuple):
    """The messages of one scene frame.

    Attributes
    ----------
    scene : SceneUpdate
        Every entity (after an ``ALL`` deletion) in a keyframe, else those that changed
        and the deletions of those that went.
    transforms : FrameTransforms
        Every robot's two transforms in a keyframe, else those that changed.
    detections : PosesInFrame or None
        The newest camera frame, if one arrived since the last frame.
    swarm : dict
        :data:`SWARM_SCHEMA` metrics.
    keyframe : bool
        Whether this frame is a keyframe.
    """

    scene: SceneUpdate
    transforms: FrameTransforms
    detections: PosesInFrame | None
    swarm: dict
    keyframe: bool = False


def timestamp(time_ns: int) -> Timestamp:
    """A Foxglove timestamp of Unix nanoseconds."""
    return Timestamp(time_ns // 1_000_000_000, time_ns % 1_000_000_000)


def yaw(theta_rad: float) -> Quaternion:
    """The rotation by ``theta_rad`` about z, as a quaternion."""
    return Quaternion(x=0.0, y=0.0, z=math.sin(theta_rad / 2), w=math.cos(theta_rad / 2))


def robot_colour(robot: int, alpha: float = 1.0) -> Color:
    """A distinct colour per robot id (hues a golden angle apart)."""
    r, g, b = colorsys.hsv_to_rgb((0.13 + 0.618034 * robot) % 1.0, 0.7, 0.9)
    return Color(r=r, g=g, b=b, a=alpha)


def ellipse_outline(sensor: Sensor, level: float) -> np.ndarray:
    """Points of ``||q||_L = level`` around the origin, shape (:data:`ELLIPSE_POINTS`, 2), m.

    ``F^-1 (level cos t, level sin t)``.
    """
    t = np.linspace(0.0, 2 * np.pi, ELLIPSE_POINTS, endpoint=False)
    return sensor.to_physical(level * np.column_stack([np.cos(t), np.sin(t)]))


def ellipse_level(sensor: Sensor, area_m2: float) -> float:
    """The level ``s`` whose ellipse ``||q - p||_L = s`` has area ``area_m2`` (> 0).

    ``pi s^2 a b / c^2 = area``, rounded to :data:`ELLIPSE_BINS` steps per e-fold.
    """
    level = sensor.c * math.sqrt(area_m2 / (math.pi * sensor.a * sensor.b))
    return math.exp(round(math.log(level) * ELLIPSE_BINS) / ELLIPSE_BINS)


def sigma_ellipse(mean, chol: np.ndarray, sigmas: float) -> np.ndarray:
    """Points of ``(q - mean)^T S^-1 (q - mean) = sigmas^2``, shape (:data:`ELLIPSE_POINTS`, 2).

    ``mean + sigmas A (cos t, sin t)`` with ``A A^T = S`` (``chol``, (2, 2)), metres.
    """
    t = np.linspace(0.0, 2 * np.pi, ELLIPSE_POINTS, endpoint=False)
    circle = sigmas * np.column_stack([np.cos(t), np.sin(t)])
    return np.asarray(mean, dtype=float) + circle @ np.asarray(chol).T


def polygon_area(vertices: np.ndarray) -> float:
    """Area of a simple polygon (k, 2), m^2 (shoelace; 0 for fewer than 3 vertices)."""
    if len(vertices) < 3:
        return 0.0
    x, y = vertices[:, 0], vertices[:, 1]
    twice = np.dot(x[:-1], y[1:]) - np.dot(y[:-1], x[1:]) + x[-1] * y[0] - y[-1] * x[0]
    return 0.5 * abs(float(twice))


@functools.lru_cache(maxsize=4096)
def _pair(key: str, value: str) -> KeyValuePair:
    """A metadata entry (the SDK's messages are immutable: made once per value)."""
    return KeyValuePair(key=key, value=value)


@functools.lru_cache(maxsize=16)
def _body_size(radius_m: float) -> Vector3:
    """A robot body's cylinder: diameter ``2 r``, height ``r``."""
    return Vector3(x=2 * radius_m, y=2 * radius_m, z=radius_m)


def _points(xy: np.ndarray, z: float) -> list[Point3]:
    return [Point3(x=x, y=y, z=z) for x, y in xy.tolist()]


def _line(
    points: list[Point3],
    colour: Color,
    thickness: float,
    kind: LinePrimitiveLineType = LinePrimitiveLineType.LineStrip,
    pose: Pose | None = None,
) -> LinePrimitive:
    return LinePrimitive(
        type=kind, points=points, color=colour, thickness=thickness, scale_invariant=True, pose=pose
    )


def fan_triangles(vertices: np.ndarray, z: float, colour: Color) -> TriangleListPrimitive:
    """A convex polygon (k, 2) as a triangle fan from its first vertex."""
    k = len(vertices)
    index = np.array([[0, i, i + 1] for i in range(1, k - 1)], dtype=np.intp).ravel()
    return TriangleListPrimitive(points=_points(vertices[index], z), color=colour)


def _runs(edges: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Runs of True along each row of ``edges`` (r, m): (row, first, one past last)."""
    padded = np.zeros((edges.shape[0], edges.shape[1] + 2), dtype=np.int8)
    padded[:, 1:-1] = edges
    step = np.diff(padded, axis=1)
    rows, starts = np.nonzero(step == 1)
    _, ends = np.nonzero(step == -1)
    return rows, starts, ends


def label_image(
    mask: np.ndarray, origin: np.ndarray, pixel_m: float, z: float, colour: Color, outline: Color
) -> tuple[TriangleListPrimitive, LinePrimitive]:
    """One cell of a label image as primitives: its filled pixels and its boundary.

    The pixels of ``mask`` (ny, nx; row 0 at the bottom, pixel (0, 0) with its lower-left
    corner at ``origin``, side ``pixel_m`` metres) filled as one rectangle per row run,
    and its boundary as merged pixel edges.
    """
    x0, y0 = float(origin[0]), float(origin[1])
    rows, starts, ends = _runs(mask)
    left, right = x0 + starts * pixel_m, x0 + ends * pixel_m
    bottom = y0 + rows * pixel_m
    top = bottom + pixel_m
    corners = np.stack(
        [left, bottom, right, bottom, right, top, left, bottom, right, top, left, top], axis=1
    ).reshape(-1, 2)
    fill = TriangleListPrimitive(points=_points(corners, z), color=colour)
    padded = np.pad(mask, 1)
    vertical = padded[1:-1, 1:] != padded[1:-1, :-1]  # (ny, nx + 1): edges at x = x0 + j h
    horizontal = padded[1:, 1:-1] != padded[:-1, 1:-1]  # (ny + 1, nx): edges at y = y0 + i h
    cols, lo, hi = _runs(vertical.T)
    segments = [
        np.stack(
            [x0 + cols * pixel_m, y0 + lo * pixel_m, x0 + cols * pixel_m, y0 + hi * pixel_m], axis=1
        )
    ]
    rows, lo, hi = _runs(horizontal)
    segments.append(
        np.stack(
            [x0 + lo * pixel_m, y0 + rows * pixel_m, x0 + hi * pixel_m, y0 + rows * pixel_m], axis=1
        )
    )
    ends_xy = np.concatenate(segments).reshape(-1, 2)
    return fill, _line(_points(ends_xy, z + 0.001), outline, 1.5, LinePrimitiveLineType.LineList)


class _Update:
    """A scene update in the making: an entity goes out only if what it draws is new.

    Each entity is put with the version of what it draws, and goes out only if that
    version is new (or in a keyframe, which goes out whole).

    Parameters
    ----------
    sent : dict
        Entity id -> (version, entity) of what was last sent, updated here.
    stamp : Timestamp
        The frame's time, of the entities made now and of the deletions.
    keyframe : bool
        Send every entity put, after an ``ALL`` deletion.
    """

    def __init__(self, sent: dict[str, tuple], stamp: Timestamp, keyframe: bool) -> None:
        self._sent, self._stamp, self.keyframe = sent, stamp, keyframe
        self._entities: list[SceneEntity] = []
        self._deletions = (
            [SceneEntityDeletion(timestamp=stamp, type=SceneEntityDeletionType.All)]
            if keyframe
            else []
        )

    def put(self, entity_id: str, version, build) -> None:
        """Entity ``entity_id`` at ``version``; ``build(stamp)`` makes it if that is new."""
        sent = self._sent.get(entity_id)
        if sent is None or sent[0] != version:
            sent = self._sent[entity_id] = (version, build(self._stamp))
            self._entities.append(sent[1])
        elif self.keyframe:
            self._entities.append(sent[1])

    def drop(self, entity_id: str) -> None:
        """Entity ``entity_id`` is no more: deleted if it was sent."""
        if self._sent.pop(entity_id, None) is not None and not self.keyframe:
            self._deletions.append(
                SceneEntityDeletion(
                    timestamp=self._stamp, type=SceneEntityDeletionType.MatchingId, id=entity_id
                )
            )

    def message(self) -> SceneUpdate:
        return SceneUpdate(deletions=self._deletions, entities=self._entities)


@dataclass
class _Robot:
    """What the scene knows of one robot (mutable; times in ns, poses metres/radians)."""

    robot: int
    truth: tuple[float, float, float, float] | None = None  # x, y, heading, stamp_s
    truth_ns: int = -1
    sensor_theta_rad: float | None = None
    camera: tuple[float, float, float, float] | None = None
    status: Status | None = None
    status_ns: int = -1
    offset_m: float = 0.0  # |p - C| of the latest status
    sensor_state: SensorState | None = None
    alive: bool = True
    trail: deque = field(default_factory=lambda: deque(maxlen=TRAIL_POINTS))
    trail_xy: tuple[float, float] | None = None
    trail_added: int = 0  # points ever added to the trail (its version)
    colours: tuple = ()  # body, cell fill, trail, lost trail
    names: tuple = ()  # entity ids: body (and its frame), sensor (and its frame), cell,
    #                    centroid, trail
    cell_key: bytes | None = None  # the latest status's polygon (exact cells; None: none)
    cell_area_m2: float | None = None  # its area
    centroid_key: bytes | None = None  # the latest status's position and centroid
    general: tuple | None = None  # (fill, outline, area_m2) of the viewer's grid partition
    general_key: bytes | None = None  # its pixels (packed)
    body_tf: tuple | None = None  # (x, y, heading) of the last robot/<id> transform made
    sensor_tf: float | None = None  # the turn of the last robot/<id>/sensor one, rad
    drawn: tuple | None = None  # the versions of its five entities when last put
    sphere: tuple = (None, None, None)  # ((x, y, r), sphere, point) of its centroid
    ellipse: tuple = (None, None)  # ((sensor, area_m2), (a, b, c, level)) last drawn


class SwarmScene:
    """The view of one swarm, fed wire messages, giving Foxglove messages (pure).

    Parameters
    ----------
    config : ViewConfig
        Region, density and sensors when known (:mod:`viewer.config`).
    """

    def __init__(self, config: ViewConfig) -> None:
        self.config = config
        self._general = config.general  # (a property: read once)
        self._robots: dict[int, _Robot] = {}
        self._radius_m = 0.05
        self._truth_ns = -1
        self._poses: dict[tuple[int, int], PoseFrame] = {}
        self._camera_seq = -1
        self._sent_camera_seq = -1
        self._logs: list[tuple[int, Log]] = []
        #: convergence and failure detection, by the rules the report uses
        self.swarm = SwarmModel()
        self._converged = False
        self._changed_ns: int | None = None  # latest status, token or event not yet judged
        self._stopping = False  # the launcher announced run_stop: tokens now go in order
        self._general_ns = -GENERAL_CELLS_PERIOD_NS
        self._hull_ns = -HULL_PERIOD_NS
        self._region_entity: SceneEntity | None = None
        self._region_vertices: np.ndarray | None = None
        self._region_version = 0
        self._region_area_m2 = config.region.area if config.region is not None else None
        self._order: list[int] = []  # robot ids, sorted
        self._sent: dict[str, tuple] = {}  # entity id -> (version, entity) last sent
        self._keyframe_ns: int | None = None
        if config.region is not None:
            self._set_region(config.region.vertices)
        diameter = config.region.diameter if config.region is not None else 1.0
        self._trail_step_m = TRAIL_SPACING * diameter
        self._density: DensityState | None = None  # the newest density frame's state
        self._density_ns = -1  # when it came
        self._density_paths: list[deque] = []  # per component: its means (Point3)
        self._density_path_xy: list[tuple[float, float]] = []
        self._density_path_added: list[int] = []
        self._density_drawn = 0  # components drawn in the last frame

    # -- input ---------------------------------------------------------------------------

    def _robot(self, robot: int) -> _Robot:
        state = self._robots.get(robot)
        if state is None:
            state = self._robots[robot] = _Robot(robot)
            state.colours = (
                robot_colour(robot),
                robot_colour(robot, CELL_ALPHA),
                robot_colour(robot, 0.8),
                robot_colour(robot, 0.4),
            )
            name = f"robot/{robot}"
            state.names = (
                name,
                f"{name}/sensor",
                f"{name}/cell",
                f"{name}/centroid",
                f"{name}/trail",
            )
            self._order = sorted(self._robots)
        return state

    def _moved(self, state: _Robot, x: float, y: float) -> None:
        last = state.trail_xy
        if last is None or math.hypot(x - last[0], y - last[1]) >= self._trail_step_m:
            state.trail.append(Point3(x=x, y=y, z=0.003))
            state.trail_xy = (x, y)
            state.trail_added += 1

    def on_truth(self, truth: TruthFrame, time_ns: int) -> None:
        """The world's ground truth of every robot (the newest frame is enough)."""
        self._truth_ns = time_ns
        self._radius_m = truth.radius_m
        sensor = truth.sensor_theta_rad
        for column, (robot, x, y, theta) in enumerate(_poses_of(truth)):
            state = self._robot(robot)
            state.truth = (x, y, theta, truth.stamp_s)
            state.truth_ns = time_ns
            state.sensor_theta_rad = None if sensor is None else float(sensor[column])
            self._moved(state, x, y)

    def on_poses(self, frame: PoseFrame, time_ns: int) -> None:
        """One tile of a camera frame (the newest of each tile is enough)."""
        previous = self._poses.get(frame.tile)
        if previous is not None and previous.seq > frame.seq:
            return
        self._poses[frame.tile] = frame
        self._camera_seq = max(self._camera_seq, frame.seq)
        camera_only = self.camera_needed(time_ns)
        for robot, x, y, theta in _poses_of(frame):
            state = self._robot(robot)
            state.camera = (x, y, theta, frame.stamp_s)
            if camera_only:
                self._moved(state, x, y)

    def camera_needed(self, time_ns: int) -> bool:
        """Whether the camera places the robots at ``time_ns``.

        It does when no truth was heard within :data:`TRUTH_HOLD_NS`.
        """
        return time_ns - self._truth_ns > TRUTH_HOLD_NS

    def on_density(self, frame: DensityFrame, time_ns: int) -> None:
        """A density frame: kept if it is the first, a ``jump``, or newer by ``stamp_s``.

        (A restarted density process counts ``seq`` from 0 again but stamps by the world's
        clock.) Its component means extend the paths.
        """
        old = self._density
        if not (old is None or frame.jump or frame.stamp_s > old.time_s):
            return
        state = frame.state
        count = len(state.mixture.bumps)
        if len(self._density_paths) != count:  # the first frame, or a jump to a new mixture
            self._density_paths = [deque(maxlen=DENSITY_PATH_POINTS) for _ in range(count)]
            self._density_path_xy = [(math.inf, math.inf)] * count
            self._density_path_added = [0] * count
        self._density, self._density_ns = state, time_ns
        for k, bump in enumerate(state.mixture.bumps):
            x, y = bump.mean
            last = self._density_path_xy[k]
            if not math.hypot(x - last[0], y - last[1]) < self._trail_step_m:
                self._density_paths[k].append(Point3(x=x, y=y, z=0.006))
                self._density_path_xy[k] = (x, y)
                self._density_path_added[k] += 1

    def on_sensor(self, state: SensorState) -> None:
        """An agent's own sensor state (general cells); the newest by stamp is kept."""
        robot = self._robot(state.robot)
        old = robot.sensor_state
        if old is None or (state.stamp_s, state.seq) >= (old.stamp_s, old.seq):
            robot.sensor_state = state

    def on_status(self, status: Status, time_ns: int) -> dict:
        """An agent's status; returns its :data:`ROBOT_SCHEMA` metrics."""
        state = self._robot(status.robot)
        state.status, state.status_ns = status, time_ns
        state.offset_m = _offset_m(status)
        cell = status.cell
        key = cell.tobytes() if len(cell) >= 3 and not self._general else None
        if key != state.cell_key:  # (a converged agent reports the same cell again)
            state.cell_key = key
            state.cell_area_m2 = None if key is None else polygon_area(cell)
        state.centroid_key = status.position.tobytes() + status.centroid.tobytes()
        self.swarm.on_status(status, time_ns)
        self._changed_ns = time_ns
        return robot_metrics(status, state.offset_m)

    def on_liveliness(self, robot: int, alive: bool, time_ns: int) -> None:
        """Robot ``robot``'s liveliness token appeared (True) or vanished (False)."""
        self.swarm.on_liveliness(robot, alive, time_ns)
        self._changed_ns = time_ns
        state = self._robot(robot)
        if state.alive == alive:
            return
        if self._stopping and not alive:  # the orderly end of a run, not a failure
            self._log(time_ns, LogLevel.Info, f"robot {robot} stopped{self._at(state)}")
            return
        state.alive = alive
        if alive:
            self._log(time_ns, LogLevel.Info, f"robot {robot} joined (liveliness token up)")
        else:
            self._log(
                time_ns,
                LogLevel.Warning,
                f"robot {robot} lost: liveliness token gone{self._at(state)}",
            )

    def on_event(self, event: Event, time_ns: int) -> None:
        """A launcher event (kill, restart, run_start, ...), logged as it is.

        After ``run_stop`` the agents leave in order: their tokens no longer count as
        losses.
        """
        self._stopping |= event.name == RUN_STOP
        self.swarm.on_event(event, time_ns)
        self._changed_ns = time_ns
        who = "" if event.robot is None else f" robot {event.robot}"
        detail = _detail(event.detail)
        self._log(
            time_ns,
            LEVELS.get(event.name, LogLevel.Info),
            f"{event.name}{who} at t = {event.stamp_s:.2f} s{detail}",
            name="launcher",
        )

    def take_logs(self) -> list[tuple[int, Log]]:
        """The logs made since the last call, with their times (ns), in order.

        Failure detection and convergence (:attr:`swarm`, the report's rules) are judged
        here, once for every status, token and event that arrived since the last call, at
        the time of the latest of them.
        """
        if self._changed_ns is not None:
            self._check_detection(self._changed_ns)
            self._check_convergence(self._changed_ns)
            self._changed_ns = None
        logs, self._logs = self._logs, []
        return logs

    # -- derived events ------------------------------------------------------------------

    def _log(self, time_ns: int, level: LogLevel, message: str, name: str = "view") -> None:
        self._logs.append(
            (time_ns, Log(timestamp=timestamp(time_ns), level=level, message=message, name=name))
        )

    @staticmethod
    def _at(state: _Robot) -> str:
        pose = state.truth or state.camera
        return "" if pose is None else f" at ({pose[0]:.3f}, {pose[1]:.3f}) m, t = {pose[3]:.2f} s"

    def _alive(self) -> list[_Robot]:
        return [s for s in self._robots.values() if s.alive and s.status is not None]

    def _check_detection(self, time_ns: int) -> None:
        """Log each failure once every survivor that had the robot as a neighbour dropped it."""
        for failure, detected_s, survivors in self.swarm.detector.take_detected():
            what = "failure" if failure.name is None else f"failure ({failure.name})"
            self._log(
                time_ns,
                LogLevel.Info,
                f"robot {failure.robot}'s {what} detected: every survivor that had it as a "
                f"neighbour ({survivors}) dropped it within {detected_s:.3f} s (wall)",
            )

    def _check_convergence(self, time_ns: int) -> None:
        converged = self.converged
        if converged and not self._converged:
            alive = self._alive()
            cost = sum(s.status.cost for s in alive)
            self._log(
                time_ns,
                LogLevel.Info,
                f"swarm converged: {len(alive)} robots at their centroids, "
                f"H = {cost:.6g} (t = {max(s.status.stamp_s for s in alive):.2f} s)",
            )
        self._converged = converged

    @property
    def converged(self) -> bool:
        """:attr:`anicov.swarm.SwarmModel.converged`: the report's rule, frozen at the stop."""
        return self.swarm.converged

    # -- output --------------------------------------------------------------------------

    def _pose(self, state: _Robot, time_ns: int) -> tuple[tuple, str] | None:
        if state.truth is not None and time_ns - state.truth_ns <= TRUTH_HOLD_NS:
            return state.truth, "truth"
        if state.camera is not None:
            return state.camera, "camera"
        return (state.truth, "truth") if state.truth is not None else None

    def _sensor(self, state: _Robot) -> Sensor | None:
        """The robot's sensor: its own sensor state, else the config's.

        Turned to the truth's orientation when it carries one.
        """
        own = state.sensor_state
        if own is not None:
            sensor = own.to_sensor()
        elif state.robot < len(self.config.sensors):
            sensor = self.config.sensors[state.robot]
        else:
            return None
        if state.sensor_theta_rad is not None and math.isfinite(state.sensor_theta_rad):
            sensor = Sensor(sensor.a, sensor.b, sensor.c, state.sensor_theta_rad)
        return sensor

    def frame(self, time_ns: int, keyframe: bool = False) -> Frame:
        """The scene, transforms, detections and swarm metrics at ``time_ns``.

        A keyframe (an ``ALL`` deletion, then every entity and every transform) when
        ``keyframe`` is asked for, on the first frame and once the last keyframe is
        :data:`KEYFRAME_PERIOD_NS` old; otherwise the entities whose drawing changed since
        the last frame (and deletions of those that went) and the transforms that changed.
        """
        if self._general and time_ns - self._general_ns >= GENERAL_CELLS_PERIOD_NS:
            self._general_cells()
            self._general_ns = time_ns
        if self.config.region is None and time_ns - self._hull_ns >= HULL_PERIOD_NS:
            self._hull()
            self._hull_ns = time_ns
        if (
            keyframe
            or self._keyframe_ns is None
            or time_ns - self._keyframe_ns >= KEYFRAME_PERIOD_NS
        ):
            keyframe, self._keyframe_ns = True, time_ns
        stamp = timestamp(time_ns)
        update = _Update(self._sent, stamp, keyframe)
        transforms: list[FrameTransform] = []
        share_m2 = self._share_m2()
        t_s = -math.inf
        for robot in self._order:
            state = self._robots[robot]
            posed = self._pose(state, time_ns)
            if posed is None:
                continue
            (x, y, theta, stamp_s), source = posed
            if stamp_s > t_s:
                t_s = stamp_s
            sensor = self._sensor(state)
            self._transforms(state, x, y, theta, sensor, stamp, keyframe, transforms)
            self._entities(state, source, sensor, share_m2, update)
        if self._region_entity is not None:
            update.put(REGION_ENTITY, self._region_version, lambda _: self._region_entity)
        self._density_entities(t_s, time_ns, update)
        return Frame(
            update.message(),
            FrameTransforms(transforms=transforms),
            self._detections(stamp),
            self._swarm(t_s),
            keyframe,
        )

    def _density_entities(self, t_s: float, time_ns: int, update: _Update) -> None:
        """Put each density component's ellipses and path (see the module docstring).

        The newest frame's state extrapolated to ``t_s`` (the poses' simulated time; its
        own stamp while no pose is known).
        """
        if self._density is None:
            return
        state = self._density
        if math.isfinite(t_s) and t_s != state.time_s:
            state = state.extrapolated(t_s)
        stale = time_ns - self._density_ns > DENSITY_STALE_NS
        bumps = state.mixture.bumps
        for k, bump in enumerate(bumps):
            name = f"{DENSITY_ENTITY}/{k}"
            if bump.weight > 0:
                update.put(
                    name,
                    (bump.mean, bump.weight, bump.cov, stale, self._radius_m),
                    lambda stamp, k=k, bump=bump: self._component_entity(k, bump, stale, stamp),
                )
            else:
                update.drop(name)
            path = self._density_paths[k] if k < len(self._density_paths) else ()
            if len(path) >= 2:
                update.put(
                    f"{name}/path",
                    (self._density_path_added[k], len(path)),
                    lambda stamp, k=k, path=path: SceneEntity(
                        timestamp=stamp,
                        frame_id=WORLD_FRAME,
                        id=f"{DENSITY_ENTITY}/{k}/path",
                        metadata=[_pair("component", str(k))],
                        lines=[_line(list(path), _DENSITY_FAINT, 1.5)],
                    ),
                )
        for k in range(len(bumps), self._density_drawn):  # gone with a jump
            update.drop(f"{DENSITY_ENTITY}/{k}")
            update.drop(f"{DENSITY_ENTITY}/{k}/path")
        self._density_drawn = len(bumps)

    def _component_entity(self, k: int, bump, stale: bool, stamp: Timestamp) -> SceneEntity:
        """``density/<k>``: one component's 1 and 2 sigma ellipses and its mean."""
        colour = _DENSITY_STALE if stale else _DENSITY
        faint = _DENSITY_STALE if stale else _DENSITY_FAINT
        lines = [
            _line(
                _points(sigma_ellipse(bump.mean, bump.chol, sigmas), 0.006),
                colour if sigmas == 1 else faint,
                2.0 if sigmas == 1 else 1.2,
                LinePrimitiveLineType.LineLoop,
            )
            for sigmas in (1, 2)
        ]
        size = 0.6 * self._radius_m
        x, y = bump.mean
        return SceneEntity(
            timestamp=stamp,
            frame_id=WORLD_FRAME,
            id=f"{DENSITY_ENTITY}/{k}",
            metadata=[
                _pair("component", str(k)),
                _pair("weight", f"{bump.weight:.6g}"),
                _pair("stale", "true" if stale else "false"),
            ],
            lines=lines,
            spheres=[
                SpherePrimitive(
                    pose=Pose(position=Vector3(x=x, y=y, z=0.006), orientation=_IDENTITY),
                    size=Vector3(x=size, y=size, z=size),
                    color=colour,
                )
            ],
        )

    def _share_m2(self) -> float | None:
        """``|Q| / n`` over the alive robots (the ellipse area while a cell is unknown)."""
        alive = sum(s.alive for s in self._robots.values())
        return self._region_area_m2 / alive if self._region_area_m2 and alive else None

    @staticmethod
    def _transforms(
        state: _Robot,
        x: float,
        y: float,
        theta: float,
        sensor: Sensor | None,
        stamp: Timestamp,
        keyframe: bool,
        out: list,
    ) -> None:
        """Append to ``out`` the robot's transforms that changed since they were last made.

        All of them in a keyframe: ``world`` -> ``robot/<id>`` (position, heading) and
        ``robot/<id>`` -> ``robot/<id>/sensor`` (the sensor's orientation less the heading:
        it changes only when one of them turns).
        """
        body = (x, y, theta)
        if keyframe or body != state.body_tf:
            state.body_tf = body
            out.append(
                FrameTransform(
                    timestamp=stamp,
                    parent_frame_id=WORLD_FRAME,
                    child_frame_id=state.names[0],
                    translation=Vector3(x=x, y=y, z=0.0),
                    rotation=yaw(theta),
                )
            )
        turn = (0.0 if sensor is None else sensor.theta) - theta
        if keyframe or turn != state.sensor_tf:
            state.sensor_tf = turn
            out.append(
                FrameTransform(
                    timestamp=stamp,
                    parent_frame_id=state.names[0],
                    child_frame_id=state.names[1],
                    translation=_ORIGIN,
                    rotation=yaw(turn),
                )
            )

    def _entities(
        self,
        state: _Robot,
        source: str,
        sensor: Sensor | None,
        share_m2: float | None,
        update: _Update,
    ) -> None:
        """Put the robot's five entities into ``update``, each with the version of what it draws.

        So only the changed ones are remade and sent.
        """
        r, alive, general = self._radius_m, state.alive, self._general
        if not alive:
            area_m2 = None
        elif general:
            area_m2 = None if state.general is None else state.general[2]
        else:
            area_m2 = state.cell_area_m2
        ellipse = None
        if alive and sensor is not None and (area_m2 or share_m2):
            shape = (sensor, area_m2 or share_m2)
            if state.ellipse[0] != shape:  # (a level is a log and an exp: once per area)
                state.ellipse = (
                    shape,
                    (sensor.a, sensor.b, sensor.c, ellipse_level(sensor, area_m2 or share_m2)),
                )
            ellipse = state.ellipse[1]
        label_steps = 0 if sensor is None else round(sensor.theta / LABEL_ANGLE_STEP)
        cell = None if not alive else state.general_key if general else state.cell_key
        centroid = (state.centroid_key, r) if alive and state.status is not None else None
        trail = (state.trail_added, alive) if len(state.trail) >= 2 else None
        versions = ((alive, source, r), (alive, ellipse, label_steps, r), cell, centroid, trail)
        if versions == state.drawn and not update.keyframe:
            return  # (most robots, most frames: nothing but their transforms changed)
        state.drawn = versions
        body_id, sensor_id, cell_id, centroid_id, trail_id = state.names
        update.put(body_id, versions[0], lambda stamp: self._body(state, source, stamp))
        update.put(
            sensor_id,
            versions[1],
            lambda stamp: self._sensor_entity(state, ellipse, label_steps, stamp),
        )
        if cell is None:
            update.drop(cell_id)
        else:
            update.put(cell_id, cell, lambda stamp: self._cell_entity(state, stamp))
        if centroid is None:
            update.drop(centroid_id)
        else:
            update.put(centroid_id, centroid, lambda stamp: self._centroid_entity(state, stamp))
        if trail is not None:
            update.put(trail_id, trail, lambda stamp: self._trail_entity(state, stamp))

    def _body(self, state: _Robot, source: str, stamp: Timestamp) -> SceneEntity:
        """``robot/<id>`` in its own frame: body and heading, or a lost robot's grey body.

        A lost robot's grey body comes with a red cross.
        """
        r, robot, name = self._radius_m, state.robot, state.names[0]
        metadata = [
            _pair("robot", str(robot)),
            _pair("source", source),
            _pair("alive", "true" if state.alive else "false"),
        ]
        pose = Pose(position=Vector3(x=0.0, y=0.0, z=r / 2), orientation=_IDENTITY)
        body = CylinderPrimitive(
            pose=pose, size=_body_size(r), color=state.colours[0] if state.alive else _GREY
        )
        if not state.alive:
            cross = np.array([[-r, -r], [r, r], [-r, r], [r, -r]])
            return SceneEntity(
                timestamp=stamp,
                frame_id=name,
                frame_locked=True,
                id=name,
                metadata=metadata,
                cylinders=[body],
                lines=[_line(_points(cross, 2 * r), _RED, 4, LinePrimitiveLineType.LineList)],
            )
        arrow = ArrowPrimitive(
            pose=pose,
            shaft_length=1.4 * r,
            shaft_diameter=0.3 * r,
            head_length=0.8 * r,
            head_diameter=0.7 * r,
            color=_BLACK,
        )
        return SceneEntity(
            timestamp=stamp,
            frame_id=name,
            frame_locked=True,
            id=name,
            metadata=metadata,
            cylinders=[body],
            arrows=[arrow],
        )

    def _sensor_entity(
        self, state: _Robot, ellipse: tuple | None, label_steps: int, stamp: Timestamp
    ) -> SceneEntity:
        """``robot/<id>/sensor`` in the sensor's frame: the ellipse and the id label.

        The ellipse ``(a, b, c, level)`` (axis-aligned there) and the id label, placed
        above the robot in the world (the frame's orientation in the world,
        ``label_steps * LABEL_ANGLE_STEP``, undone).
        """
        r, robot, name = self._radius_m, state.robot, state.names[1]
        angle = label_steps * LABEL_ANGLE_STEP
        label = TextPrimitive(
            pose=Pose(
                position=Vector3(x=1.8 * r * math.sin(angle), y=1.8 * r * math.cos(angle), z=r),
                orientation=_IDENTITY,
            ),
            billboard=True,
            font_size=14,
            scale_invariant=True,
            color=_WHITE if state.alive else _GREY,
            text=str(robot) if state.alive else f"{robot} (lost)",
        )
        lines = []
        if ellipse is not None:
            a, b, c, level = ellipse
            lines.append(
                _line(
                    _points(ellipse_outline(Sensor(a, b, c), level), 0.004),
                    state.colours[0],
                    2.0,
                    LinePrimitiveLineType.LineLoop,
                )
            )
        return SceneEntity(
            timestamp=stamp,
            frame_id=name,
            frame_locked=True,
            id=name,
            metadata=[_pair("robot", str(robot))],
            texts=[label],
            lines=lines,
        )

    def _cell_entity(self, state: _Robot, stamp: Timestamp) -> SceneEntity:
        """``robot/<id>/cell``: the status's polygon, or the viewer's general cell."""
        if self._general:
            fill, outline, _ = state.general
        else:
            colour, fill_colour, _, _ = state.colours
            cell = state.status.cell
            outline = _line(_points(cell, 0.002), colour, 2.0, LinePrimitiveLineType.LineLoop)
            fill = fan_triangles(cell, 0.001, fill_colour)
        return SceneEntity(
            timestamp=stamp,
            frame_id=WORLD_FRAME,
            id=state.names[2],
            metadata=[_pair("robot", str(state.robot))],
            lines=[outline],
            triangles=[fill],
        )

    def _centroid_entity(self, state: _Robot, stamp: Timestamp) -> SceneEntity:
        """``robot/<id>/centroid``: the status's centroid, joined to its position."""
        r = self._radius_m
        (px, py), (cx, cy) = state.status.position.tolist(), state.status.centroid.tolist()
        if state.sphere[0] != (cx, cy, r):  # (a robot on its way: the same centroid)
            sphere = SpherePrimitive(
                pose=Pose(position=Vector3(x=cx, y=cy, z=0.005), orientation=_IDENTITY),
                size=Vector3(x=r, y=r, z=r),
                color=state.colours[0],
            )
            state.sphere = ((cx, cy, r), sphere, Point3(x=cx, y=cy, z=0.005))
        _, sphere, centre = state.sphere
        return SceneEntity(
            timestamp=stamp,
            frame_id=WORLD_FRAME,
            id=state.names[3],
            metadata=[_pair("robot", str(state.robot))],
            spheres=[sphere],
            lines=[_line([Point3(x=px, y=py, z=0.005), centre], _BLACK, 1.0)],
        )

    def _trail_entity(self, state: _Robot, stamp: Timestamp) -> SceneEntity:
        """``robot/<id>/trail``: its last :data:`TRAIL_POINTS` positions."""
        _, _, colour, lost_colour = state.colours
        return SceneEntity(
            timestamp=stamp,
            frame_id=WORLD_FRAME,
            id=state.names[4],
            metadata=[_pair("robot", str(state.robot))],
            lines=[_line(list(state.trail), colour if state.alive else lost_colour, 1.5)],
        )

    def _general_cells(self) -> None:
        """Every alive robot's curved cell from a grid partition (truth poses, sensors).

        A cell's primitives are remade only when its pixels changed.
        """
        config = self.config
        alive = [s for s in self._robots.values() if s.alive and (s.truth or s.camera)]
        sensors = [self._sensor(s) for s in alive]
        cells: dict[int, tuple] = {}
        try:
            if (
                config.region is None
                or config.density is None
                or not alive
                or any(s is None for s in sensors)
            ):
                return
            xy = np.array([(s.truth or s.camera)[:2] for s in alive])
            xmin, ymin, xmax, ymax = config.region.bounds
            try:
                grid = grid_partition(
                    sensors,
                    config.region,
                    xy,
                    config.density,
                    max(xmax - xmin, ymax - ymin) / GRID_PIXELS,
                )
            except ValueError:  # e.g. two robots on one point: no partition
                return
            h = grid.resolution
            for k, state in enumerate(alive):
                mask = grid.labels == k
                if not mask.any():
                    continue
                key = (mask.shape, np.packbits(mask).tobytes())
                if key == state.general_key:
                    cells[state.robot] = (state.general, key)
                    continue
                fill, outline = label_image(
                    mask,
                    grid.origin,
                    h,
                    0.001,
                    robot_colour(state.robot, CELL_ALPHA),
                    robot_colour(state.robot),
                )
                cells[state.robot] = ((fill, outline, float(np.count_nonzero(mask)) * h * h), key)
        finally:
            for state in self._robots.values():
                state.general, state.general_key = cells.get(state.robot, (None, None))

    def _hull(self) -> None:
        """The region's outline as the convex hull of every reported cell.

        Q is convex, so once every cell is known this is Q itself.
        """
        cells = [
            s.status.cell
            for s in self._robots.values()
            if s.status is not None and len(s.status.cell)
        ]
        if cells:
            hull = shapely.MultiPoint(np.concatenate(cells)).convex_hull
            if isinstance(hull, shapely.Polygon):
                self._set_region(np.array(hull.exterior.coords)[:-1])

    def _set_region(self, vertices: np.ndarray) -> None:
        vertices = np.asarray(vertices, dtype=float)
        if self._region_vertices is not None and np.array_equal(vertices, self._region_vertices):
            return
        self._region_vertices = vertices
        self._region_version += 1
        width = 0.004 * ConvexRegion(vertices).diameter if len(vertices) >= 3 else 0.01
        self._region_entity = SceneEntity(
            frame_id=WORLD_FRAME,
            id=REGION_ENTITY,
            metadata=[KeyValuePair(key="kind", value="region")],
            lines=[
                LinePrimitive(
                    type=LinePrimitiveLineType.LineLoop,
                    points=_points(vertices, 0.0),
                    color=_WHITE,
                    thickness=width,
                )
            ],
        )

    def _detections(self, stamp: Timestamp) -> PosesInFrame | None:
        """The robots of the newest camera frame, if it is new."""
        if self._camera_seq == self._sent_camera_seq:
            return None
        self._sent_camera_seq = self._camera_seq
        poses = [
            Pose(position=Vector3(x=x, y=y, z=0.0), orientation=yaw(theta))
            for frame in self._poses.values()
            if frame.seq == self._camera_seq
            for x, y, theta in zip(
                frame.x_m.tolist(), frame.y_m.tolist(), frame.theta_rad.tolist(), strict=True
            )
        ]
        return PosesInFrame(timestamp=stamp, frame_id=WORLD_FRAME, poses=poses)

    def _swarm(self, t_s: float) -> dict:
        alive = self._alive()
        statuses = [s.status for s in alive]
        return {
            "t_s": t_s if math.isfinite(t_s) else 0.0,
            "cost": float(sum(s.cost for s in statuses)),
            "alive": sum(s.alive for s in self._robots.values()),
            "robots": len(self._robots),
            "max_offset_m": max((s.offset_m for s in alive), default=0.0),
            "min_rate_hz": min((s.rate_hz for s in statuses), default=0.0),
            "drops": sum(sum(s.drops.values()) for s in statuses),
            "mean_neighbours": float(np.mean([len(s.neighbours) for s in statuses]))
            if statuses
            else 0.0,
            "converged": self.converged,
        }


def _poses_of(frame: TruthFrame | PoseFrame):
    """``(robot, x_m, y_m, theta_rad)`` of each robot of a truth or camera frame."""
    return zip(
        frame.ids.tolist(),
        frame.x_m.tolist(),
        frame.y_m.tolist(),
        frame.theta_rad.tolist(),
        strict=True,
    )


def _offset_m(status: Status) -> float:
    (px, py), (cx, cy) = status.position.tolist(), status.centroid.tolist()
    return math.hypot(px - cx, py - cy)


def robot_metrics(status: Status, offset_m: float) -> dict:
    """An agent's status, with its ``|p - C|`` ``offset_m``, as :data:`ROBOT_SCHEMA` metrics."""
    return {
        "robot": status.robot,
        "t_s": status.stamp_s,
        "offset_m": offset_m,
        "rate_hz": status.rate_hz,
        "drops": sum(status.drops.values()),
        "neighbours": len(status.neighbours),
        "cost": status.cost,
        "mass": status.mass,
        "certified": status.certified,
        "converged": status.converged,
        "stale": status.stale,
    }


def _detail(text: str) -> str:
    """An event's JSON detail as ``": key value, ..."`` (free text as it is; "" if none)."""
    if not text:
        return ""
    try:
        value = json.loads(text)
    except json.JSONDecodeError:
        return f": {text}"
    if isinstance(value, dict):
        return ": " + ", ".join(f"{k} {v}" for k, v in value.items()) if value else ""
    return f": {value}"
