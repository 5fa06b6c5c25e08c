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
      }
    }

The camera covers the region's bounding box plus ``margin_m`` (see :mod:`tracker.camera`).
Unknown fields are refused (they are usually typos).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from anicov.fields import LITERAL as f
from anicov.fields import InputError
from anicov.geometry.region import ConvexRegion
from anicov.wire import TileGrid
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
    """

    region: ConvexRegion
    grid: TileGrid
    camera: Camera
    seed: int
    express_poses: bool = False


def tracker_config_from_dict(data: Any, name: str = "tracker-config") -> TrackerConfig:
    """Validate a parsed tracker config; raises :class:`~anicov.fields.InputError`."""
    data = f.mapping(data, name)
    f.keys(data, name, optional=("region", "tile_size_m", "seed", "camera", "express_poses"))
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
    )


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
