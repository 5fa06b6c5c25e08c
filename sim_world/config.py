"""The world simulator's config file (JSON), validated with errors naming the field.

Format (``--world-config FILE``; fields with a default may be left out)::

    {
      "region": [[0, 0], [5, 0], [5, 4], [0, 4]],   // convex polygon Q, metres
      "model": "single_integrator",                 // or "unicycle"
      "robots": [{"id": 0, "x_m": 0.5, "y_m": 0.5, "theta_rad": 0.0,  // heading, rad
                  "mount": {"kind": "turret", "theta_rad": 0.3}}, ...],
      "radius_m": 0.05,              // robot disc radius, m (default 0.05)
      "max_speed_m_s": 0.5,          // default 0.5
      "max_turn_rate_rad_s": 3.0,    // default 3.0 (unicycle)
      "max_sensor_rate_rad_s": 1.0,  // turret turn rate limit, rad/s (default 1.0)
      "physics_rate_hz": 100.0,      // integration rate, sim Hz (default 100)
      "truth_rate_hz": 100.0,        // truth publish rate, sim Hz, <= physics (default 100)
      "command_timeout_s": 0.5,      // halt a robot whose command is older, sim s
      "time_scale": 1.0,             // sim seconds per wall second (default 1)
      "status_period_s": 0.5,        // WorldStatus period, sim s (default 0.5)
      "interface": "anicov",         // or "ros2": each robot a ROS 2 robot (below)
      "ros2": {"transport": "rclpy", "domain_id": 0,  // ROS 2 names: Ros2Face
               "namespace": "robot_{id}", "cmd_topic": "cmd_vel",
               "pose_type": "pose_stamped", "pose_topic": "pose",
               "frame_id": "map", "child_frame_id": "base_link"},
      "pose_rate_hz": 50.0           // ros2: poses per robot per sim second (default 50)
    }

``"interface": "anicov"`` takes the commands on ``anicov/{swarm}/cmd/*``; ``"ros2"``
makes every robot a ROS 2 robot (:mod:`sim_world.ros2_robots`): ``cmd_vel`` Twists in,
poses or odometry out, through the ``"ros2"`` table's transport. The truth goes out on
anicov's wire either way.

Robot ids are unique integers in ``[0, 2**31 - 1]``; initial positions must lie in Q.
A robot's optional ``"mount"`` says how its sensor is mounted (the dynamics are in
:mod:`sim_world.dynamics`):

- ``{"kind": "world", "theta_rad": T}`` (the default when ``"mount"`` or its ``"kind"`` is
  absent): fixed in the world frame at orientation ``T``, radians (default 0.0).
- ``{"kind": "turret", "theta_rad": T}``: actuated, starting at ``T`` (default 0.0); it
  follows the newest ``sensor_theta_rad`` set point of the robot's commands at most
  ``max_sensor_rate_rad_s``, the shorter way modulo pi, and holds until the first one
  (a set point does not expire with its command: the turret completes its last slew).
- ``{"kind": "body", "offset_rad": D}``: turns with the robot, at heading + ``D``
  (default 0.0).

Unknown fields are refused (they are usually typos), and so are the mount fields another
kind uses (``offset_rad`` on a turret, ``theta_rad`` on a body mount).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from anicov.fields import LITERAL as f
from anicov.fields import InputError
from anicov.geometry.region import ConvexRegion
from anicov.ros2.face import Ros2Face
from anicov.wire import MAX_ROBOT_ID, MOUNT_BODY, MOUNT_TURRET, MOUNT_WORLD, MOUNTS
from sim_world.dynamics import MODELS, Limits, SensorMounts, WorldState, wrap_angle

_DEFAULTS = {
    "radius_m": 0.05,
    "max_speed_m_s": 0.5,
    "max_turn_rate_rad_s": 3.0,
    "max_sensor_rate_rad_s": 1.0,
    "physics_rate_hz": 100.0,
    "truth_rate_hz": 100.0,
    "command_timeout_s": 0.5,
    "time_scale": 1.0,
    "status_period_s": 0.5,
    "pose_rate_hz": 50.0,
}
INTERFACES = ("anicov", "ros2")
_REQUIRED = ("region", "model", "robots")
_ROBOT_FIELDS = ("id", "x_m", "y_m", "theta_rad", "mount")
_MOUNT_FIELDS = {  # the fields of a "mount" map, by kind
    MOUNT_WORLD: ("kind", "theta_rad"),
    MOUNT_TURRET: ("kind", "theta_rad"),
    MOUNT_BODY: ("kind", "offset_rad"),
}


@dataclass(frozen=True)
class WorldConfig:
    """Validated world settings (see the module docstring for the file format).

    Attributes
    ----------
    region : ConvexRegion
    model : str
    initial : WorldState
        Robot poses at simulation time 0.
    mounts : SensorMounts
        The robots' sensor mounts and sensor orientations at time 0, in state order.
    radius_m : float
    limits : Limits
        Including ``max_sensor_rate_rad_s``.
    physics_rate_hz, truth_rate_hz : float
    command_timeout_s, time_scale, status_period_s : float
    interface : str
        ``"anicov"`` or ``"ros2"``.
    ros2 : Ros2Face or None
        The robots' ROS 2 names and transport (``interface = "ros2"`` only).
    pose_rate_hz : float
        ROS 2 poses per robot per simulated second.
    """

    region: ConvexRegion
    model: str
    initial: WorldState
    mounts: SensorMounts
    radius_m: float
    limits: Limits
    physics_rate_hz: float
    truth_rate_hz: float
    command_timeout_s: float
    time_scale: float
    status_period_s: float
    interface: str = "anicov"
    ros2: Ros2Face | None = None
    pose_rate_hz: float = 50.0

    @property
    def dt_s(self) -> float:
        """Physics step, simulation seconds."""
        return 1.0 / self.physics_rate_hz

    @property
    def truth_every_steps(self) -> int:
        """Truth is published every this many physics steps (>= 1)."""
        return max(1, round(self.physics_rate_hz / self.truth_rate_hz))


def world_config_from_dict(data: Any, name: str = "world-config") -> WorldConfig:
    """Validate a parsed world config; raises :class:`~anicov.fields.InputError`."""
    data = f.mapping(data, name)
    f.keys(data, name, required=_REQUIRED, optional=(*_DEFAULTS, "interface", "ros2"))
    values = {key: data.get(key, default) for key, default in _DEFAULTS.items()}
    region = f.region(data["region"], f"{name}.region")
    model = f.text(data["model"], f"{name}.model", choices=MODELS)
    numbers = {key: f.number(values[key], f"{name}.{key}", positive=True) for key in values}
    if numbers["truth_rate_hz"] > numbers["physics_rate_hz"]:
        raise InputError(
            f"{name}.truth_rate_hz: must not exceed physics_rate_hz ({numbers['physics_rate_hz']})"
        )
    initial, mounts = _robots(data["robots"], f"{name}.robots", region)
    interface = f.text(data.get("interface", "anicov"), f"{name}.interface", choices=INTERFACES)
    if interface == "ros2":
        ros2 = Ros2Face.from_dict(f.require(data, "ros2", name), f"{name}.ros2")
    elif "ros2" in data:
        raise InputError(f'{name}.ros2: only with interface "ros2"')
    else:
        ros2 = None
    return WorldConfig(
        region=region,
        model=model,
        initial=initial,
        mounts=mounts,
        radius_m=numbers["radius_m"],
        limits=Limits(
            numbers["max_speed_m_s"],
            numbers["max_turn_rate_rad_s"],
            numbers["max_sensor_rate_rad_s"],
        ),
        physics_rate_hz=numbers["physics_rate_hz"],
        truth_rate_hz=numbers["truth_rate_hz"],
        command_timeout_s=numbers["command_timeout_s"],
        time_scale=numbers["time_scale"],
        status_period_s=numbers["status_period_s"],
        interface=interface,
        ros2=ros2,
        pose_rate_hz=numbers["pose_rate_hz"],
    )


def _robots(value: Any, name: str, region: ConvexRegion) -> tuple[WorldState, SensorMounts]:
    if not isinstance(value, list) or not value:
        raise InputError(f"{name}: expected a non-empty list of robots", kind="bad_type")
    ids, xy, theta, kinds, offsets, sensors = [], [], [], [], [], []
    for index, robot in enumerate(value):
        where = f"{name}[{index}]"
        robot = f.mapping(robot, where)
        f.keys(robot, where, optional=_ROBOT_FIELDS)
        robot_id = f.integer(f.require(robot, "id", where), f"{where}.id", maximum=MAX_ROBOT_ID)
        if robot_id in ids:
            raise InputError(f"{where}.id: duplicate robot id {robot_id}")
        x = f.number(f.require(robot, "x_m", where), f"{where}.x_m")
        y = f.number(f.require(robot, "y_m", where), f"{where}.y_m")
        if not region.contains([x, y]):
            raise InputError(f"{where}: ({x}, {y}) lies outside the region")
        heading = f.number(robot.get("theta_rad", 0.0), f"{where}.theta_rad")
        kind, offset, sensor = _mount(robot.get("mount", {}), f"{where}.mount", heading)
        ids.append(robot_id)
        xy.append((x, y))
        theta.append(heading)
        kinds.append(kind)
        offsets.append(offset)
        sensors.append(sensor)
    return WorldState(ids, xy, wrap_angle(theta)), SensorMounts(kinds, offsets, wrap_angle(sensors))


def _mount(value: Any, name: str, heading_rad: float) -> tuple[str, float, float]:
    """``(kind, offset_rad, sensor theta_rad at time 0)`` of a robot's ``"mount"`` map."""
    mount = f.mapping(value, name)
    kind = f.text(mount.get("kind", MOUNT_WORLD), f"{name}.kind", choices=MOUNTS)
    f.keys(mount, f"{name} (kind {kind!r})", optional=_MOUNT_FIELDS[kind])
    if kind == MOUNT_BODY:
        offset = f.number(mount.get("offset_rad", 0.0), f"{name}.offset_rad")
        return kind, offset, heading_rad + offset
    return kind, 0.0, f.number(mount.get("theta_rad", 0.0), f"{name}.theta_rad")


def load_world_config(path: str | Path) -> WorldConfig:
    """Read and validate a world config file."""
    return world_config_from_dict(f.load_json(path, "world-config"), "world-config")
