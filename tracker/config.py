"""The tracker's config file (JSON), validated with errors naming the field.

Format (``--tracker-config FILE``; fields with a default may be left out)::

    {
      "region": [[0, 0], [5, 0], [5, 4], [0, 4]],  // convex polygon Q, metres
      "tile_size_m": 1.0,                          // pose tile side, metres
      "seed": 0,                                   // noise seed (default 0)
      "express_poses": false,                      // each tile at once (radio links)
      "camera": {                                  // optional; defaults shown
        "width_px": 470, "height_px": 570, "margin_m": 0.0, "frame_rate_hz": 30.0,
        "quantise": true, "pixel_noise_std_px": 0.0, "heading_noise_std_rad": 0.0,
        "latency_s": 0.0, "miss_probability": 0.0
      },
      "source": "camera",                          // or "ros2" (below)
      "ros2": {"transport": "rclpy", "domain_id": 0,  // ros2: Ros2Face
               "namespace": "robot_{id}", "cmd_topic": "cmd_vel",
               "pose_type": "pose_stamped", "pose_topic": "pose",
               "frame_id": "map", "child_frame_id": "base_link"},
      "robots": [0, 1, 2],                         // ros2: the robot ids to bridge
      "stamps": "header",                          // ros2: or "receipt" (tracker.bridge)
      "pose_timeout_s": 0.2,                       // ros2: older poses leave the frames
      "time_scale": 1.0                            // ros2: sim seconds per wall second
    }

The camera covers the region's bounding box plus ``margin_m`` (see :mod:`tracker.camera`).
With ``"source": "ros2"`` the tracker films nothing: it subscribes to each robot's pose
topic and publishes the newest poses as tiled frames at the camera's ``frame_rate_hz``
(simulated), as a motion-capture bridge (:mod:`tracker.bridge`); the camera's other
fields are then unused. ``pose_timeout_s`` is simulated seconds (default 0.2).
Unknown fields are refused (they are usually typos).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from anicov.fields import LITERAL as f
from anicov.fields import InputError
from anicov.geometry.region import ConvexRegion
from anicov.ros2.face import Ros2Face
from anicov.wire import MAX_ROBOT_ID, TileGrid
from tracker.bridge import STAMPS
from tracker.camera import Camera

_CAMERA_FIELDS = (
    "width_px",
    "height_px",
    "margin_m",
    "frame_rate_hz",
    "quantise",
    "pixel_noise_std_px",
    "heading_noise_std_rad",
    "latency_s",
    "miss_probability",
)


@dataclass(frozen=True)
class TrackerConfig:
    """Validated tracker settings.

    Attributes
    ----------
    region : ConvexRegion
    grid : TileGrid
        Tiles of the pose stream (region bounds, ``tile_size_m``).
    camera : Camera
    seed : int
        Seed of the camera noise generator.
    express_poses : bool
        Publish every pose tile at once, never batched (``anicov.wire.qos``): for radio
        links, where a queue of batches would hold stale frames.
    source : str
        ``"camera"`` (film the world's truth) or ``"ros2"`` (bridge the robots' poses).
    ros2 : Ros2Face or None
        The robots' ROS 2 names and transport (``"ros2"`` only).
    robots : tuple of int
        The robots bridged (``"ros2"`` only).
    stamps : str
        ``"header"`` or ``"receipt"`` (:mod:`tracker.bridge`).
    pose_timeout_s : float
        Simulated seconds.
    time_scale : float
        Simulated seconds per wall-clock second.
    """

    region: ConvexRegion
    grid: TileGrid
    camera: Camera
    seed: int
    express_poses: bool = False
    source: str = "camera"
    ros2: Ros2Face | None = None
    robots: tuple[int, ...] = ()
    stamps: str = "header"
    pose_timeout_s: float = 0.2
    time_scale: float = 1.0


SOURCES = ("camera", "ros2")
_ROS2_FIELDS = ("ros2", "robots", "stamps", "pose_timeout_s", "time_scale")


def tracker_config_from_dict(data: Any, name: str = "tracker-config") -> TrackerConfig:
    """Validate a parsed tracker config; raises :class:`~anicov.fields.InputError`."""
    data = f.mapping(data, name)
    f.keys(
        data,
        name,
        optional=("region", "tile_size_m", "seed", "camera", "express_poses", "source")
        + _ROS2_FIELDS,
    )
    source = f.text(data.get("source", "camera"), f"{name}.source", choices=SOURCES)
    if source == "camera" and any(key in data for key in _ROS2_FIELDS):
        extra = next(key for key in _ROS2_FIELDS if key in data)
        raise InputError(f'{name}.{extra}: only with source "ros2"')
    region = f.region(f.require(data, "region", name), f"{name}.region")
    tile_size_m = f.number(
        f.require(data, "tile_size_m", name),
        f"{name}.tile_size_m",
        positive=True,
    )
    try:
        grid = TileGrid.from_region(region, tile_size_m)
    except InputError as exc:
        raise InputError(f"{name}: {exc}", kind=exc.kind) from None
    return TrackerConfig(
        region=region,
        grid=grid,
        camera=_camera(data.get("camera", {}), f"{name}.camera", region),
        seed=f.integer(data.get("seed", 0), f"{name}.seed"),
        express_poses=f.boolean(data.get("express_poses", False), f"{name}.express_poses"),
        **(_ros2_fields(data, name) if source == "ros2" else {}),
    )


def _ros2_fields(data: dict, name: str) -> dict[str, Any]:
    """The fields of a ``"source": "ros2"`` tracker, checked."""
    robots = f.int_list(f.require(data, "robots", name), f"{name}.robots", maximum=MAX_ROBOT_ID)
    if not robots or len(set(robots)) != len(robots):
        raise InputError(f"{name}.robots: expected a non-empty list of distinct robot ids")
    return {
        "source": "ros2",
        "ros2": Ros2Face.from_dict(f.require(data, "ros2", name), f"{name}.ros2"),
        "robots": tuple(robots),
        "stamps": f.text(data.get("stamps", "header"), f"{name}.stamps", choices=STAMPS),
        "pose_timeout_s": f.number(
            data.get("pose_timeout_s", 0.2), f"{name}.pose_timeout_s", positive=True
        ),
        "time_scale": f.number(data.get("time_scale", 1.0), f"{name}.time_scale", positive=True),
    }


def _camera(value: Any, name: str, region: ConvexRegion) -> Camera:
    value = f.mapping(value, name)
    f.keys(value, name, optional=_CAMERA_FIELDS)
    try:
        return Camera.covering(region.bounds, **value)
    except InputError as exc:  # Camera names its fields "camera.<field>"
        raise InputError(f"{name.rsplit('.', 1)[0]}.{exc}", kind=exc.kind) from None


def load_tracker_config(path: str | Path) -> TrackerConfig:
    """Read and validate a tracker config file."""
    return tracker_config_from_dict(f.load_json(path, "tracker-config"), "tracker-config")
