"""The world simulator's config file (JSON), validated with errors naming the field.

Format (``--world-config FILE``; fields with a default may be left out)::

    {
      "region": [[0, 0], [5, 0], [5, 4], [0, 4]],   // convex polygon Q, metres
      "model": "single_integrator",                 // or "unicycle"
      "robots": [{"id": 0, "x_m": 0.5, "y_m": 0.5, "theta_rad": 0.0}, ...],
      "radius_m": 0.05,              // robot disc radius, m (default 0.05)
      "max_speed_m_s": 0.5,          // default 0.5
      "max_turn_rate_rad_s": 3.0,    // default 3.0 (unicycle)
      "physics_rate_hz": 100.0,      // integration rate, sim Hz (default 100)
      "truth_rate_hz": 100.0,        // truth publish rate, sim Hz, <= physics (default 100)
      "command_timeout_s": 0.5,      // halt a robot whose command is older, sim s
      "time_scale": 1.0,             // sim seconds per wall second (default 1)
      "status_period_s": 0.5         // WorldStatus period, sim s (default 0.5)
    }

Robot ids are unique integers in ``[0, 2**31 - 1]``; initial positions must lie in Q.
Unknown fields are refused (they are usually typos).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from anicov.geometry.region import ConvexRegion
from anicov.wire import MAX_ROBOT_ID
from anicov.wire import fields as f
from sim_world.dynamics import MODELS, Limits, WorldState, wrap_angle

_DEFAULTS = {
    "radius_m": 0.05,
    "max_speed_m_s": 0.5,
    "max_turn_rate_rad_s": 3.0,
    "physics_rate_hz": 100.0,
    "truth_rate_hz": 100.0,
    "command_timeout_s": 0.5,
    "time_scale": 1.0,
    "status_period_s": 0.5,
}
_REQUIRED = ("region", "model", "robots")
_ROBOT_FIELDS = ("id", "x_m", "y_m", "theta_rad")


@dataclass(frozen=True)
class WorldConfig:
    """Validated world settings (see the module docstring for the file format).

    Attributes
    ----------
    region : ConvexRegion
    model : str
    initial : WorldState
        Robot poses at simulation time 0.
    radius_m : float
    limits : Limits
    physics_rate_hz, truth_rate_hz : float
    command_timeout_s, time_scale, status_period_s : float
    """

    region: ConvexRegion
    model: str
    initial: WorldState
    radius_m: float
    limits: Limits
    physics_rate_hz: float
    truth_rate_hz: float
    command_timeout_s: float
    time_scale: float
    status_period_s: float

    @property
    def dt_s(self) -> float:
        """Physics step, simulation seconds."""
        return 1.0 / self.physics_rate_hz

    @property
    def truth_every_steps(self) -> int:
        """Truth is published every this many physics steps (>= 1)."""
        return max(1, round(self.physics_rate_hz / self.truth_rate_hz))


def world_config_from_dict(data: Any, name: str = "world-config") -> WorldConfig:
    """Validate a parsed world config; raises :class:`~anicov.wire.fields.FieldError`."""
    data = f.mapping(data, name)
    f.reject_unknown(data, (*_REQUIRED, *_DEFAULTS), name)
    for key in _REQUIRED:
        f.require(data, key, f"{name}.{key}")
    values = {key: data.get(key, default) for key, default in _DEFAULTS.items()}
    region = f.region(data["region"], f"{name}.region")
    model = f.text(data["model"], f"{name}.model", choices=MODELS)
    numbers = {key: f.number(values[key], f"{name}.{key}", positive=True) for key in values}
    if numbers["truth_rate_hz"] > numbers["physics_rate_hz"]:
        raise f.FieldError(
            "bad_value",
            f"{name}.truth_rate_hz: must not exceed physics_rate_hz ({numbers['physics_rate_hz']})",
        )
    return WorldConfig(
        region=region,
        model=model,
        initial=_robots(data["robots"], f"{name}.robots", region),
        radius_m=numbers["radius_m"],
        limits=Limits(numbers["max_speed_m_s"], numbers["max_turn_rate_rad_s"]),
        physics_rate_hz=numbers["physics_rate_hz"],
        truth_rate_hz=numbers["truth_rate_hz"],
        command_timeout_s=numbers["command_timeout_s"],
        time_scale=numbers["time_scale"],
        status_period_s=numbers["status_period_s"],
    )


def _robots(value: Any, name: str, region: ConvexRegion) -> WorldState:
    if not isinstance(value, list) or not value:
        raise f.FieldError("bad_type", f"{name}: expected a non-empty list of robots")
    ids, xy, theta = [], [], []
    for index, robot in enumerate(value):
        where = f"{name}[{index}]"
        robot = f.mapping(robot, where)
        f.reject_unknown(robot, _ROBOT_FIELDS, where)
        robot_id = f.integer(
            f.require(robot, "id", f"{where}.id"), f"{where}.id", maximum=MAX_ROBOT_ID
        )
        if robot_id in ids:
            raise f.FieldError("bad_value", f"{where}.id: duplicate robot id {robot_id}")
        x = f.number(f.require(robot, "x_m", f"{where}.x_m"), f"{where}.x_m")
        y = f.number(f.require(robot, "y_m", f"{where}.y_m"), f"{where}.y_m")
        if not region.contains([x, y]):
            raise f.FieldError("bad_value", f"{where}: ({x}, {y}) lies outside the region")
        ids.append(robot_id)
        xy.append((x, y))
        theta.append(f.number(robot.get("theta_rad", 0.0), f"{where}.theta_rad"))
    return WorldState(ids, xy, wrap_angle(theta))


def load_world_config(path: str | Path) -> WorldConfig:
    """Read and validate a world config file."""
    return world_config_from_dict(f.load_json(path, "world-config"), "world-config")
