"""The agent config file: one JSON object written by the launcher (``--agent-config``).

Times and rates are simulated time; ``time_scale`` (simulated seconds per second of the
agent's monotonic clock) converts them to the agent's clock. Format (units in the names;
``null`` means "no limit" for the speed limits)::

    {"robot": 0,                                  # optional if --id is given
     "swarm": "demo",                             # optional if --swarm is given
     "region": [[x, y], ...],                     # convex polygon Q, metres
     "density": {"kind": "uniform", "value": 1.0} |
                {"kind": "gaussian_mixture", "base": 0.1,
                 "components": [{"weight": 1.0, "mean": [x, y], "cov": [[..], [..]]}]},
     "sensor": {"a": 2, "b": 1, "c": 1, "theta": 0},   # this robot's sensor at the start
     "cells": "exact",                            # or "general" (see below)
     "metric_floor": 0.11,                        # general: 1/m^2 (default: own sensor's)
     "cell_resolution_m": 0.05,                   # general: finest box side (optional)
     "orientation": "fixed",                      # or "optimise", "consensus" (turret)
     "orientation_law": "discrete",               # optimise: or "gradient"
     "gain_theta_1_s": 1.0,                       # gradient: rad/s per (cost/rad)
     "mount": {"kind": "world", "offset_rad": 0.0, "max_rate_rad_s": 1.0},
     "sensor_period_s": 0.5,                      # general: republish own sensor, sim s
     "law": {"kind": "single_integrator", "k": 1.0} |          # k in 1/s (eq. 20)
            {"kind": "unicycle", "k_v": 0.5, "k_omega": 0.5} | # 1/s each (eqs. 24-25)
            {"kind": "tvd", "model": "single_integrator", "k": 1.0} |  # tracking (below)
            {"kind": "tvd", "model": "unicycle", "k_v": 0.5, "k_omega": 0.5},
     "density_source": "config",                  # or "wire": anicov/{swarm}/density
     "density_timeout_s": 1.0,                    # wire: no frame this long -> stale, sim s
     "control_rate_hz": 20,                       # command rate
     "status_rate_hz": 5,                         # default: min(5, control_rate_hz)
     "pose_queue_frames": 1,                      # frames kept per tile between ticks
     "time_scale": 1.0,                           # sim seconds per agent-clock second
     "pose_timeout_s": 0.5,                       # own pose older -> zero, stale
     "converge_threshold_m": 0.02,                # 0 disables the converged stop
     "converge_release_factor": 2.0,              # restart beyond factor * threshold
     "max_speed_m_s": 0.5, "max_turn_rate_rad_s": 3.0,
     "radius_m": 0.05,                            # body radius; default 0 (a point)
     "buffered": true,                            # keep out of the others' bodies
     "buffer_margin_m": 0.0,                      # clearance added to radius_m
     "buffer_horizon_s": 0.5,                     # a command stays safe this long, sim s
     "tile_size_m": 1.0,                          # must equal the tracker's
     "initial_radius_m": 1.0,                     # default: tile_size_m
     "radius_margin": 0.1,                        # widen to required * (1 + margin)
     "radius_shrink_factor": 2.0,                 # shrink once radius > factor * that
     "listen_all_tiles": false,                   # listen to every tile, never scope
     "region_tolerance_m": 0.05,                  # poses farther out of Q are dropped
     "max_frame_lag": 2,                          # tile frames this much older still count
     "actuator": "anicov",                        # or "ros2": a Twist on the robot's cmd_vel
     "leave_when_lost": false,                    # drop the token while the own pose is stale
     "ros2": {"transport": "rclpy", "domain_id": 0,   # ros2: anicov.ros2.face.Ros2Face
              "namespace": "robot_{id}", "cmd_topic": "cmd_vel",
              "pose_type": "pose_stamped", "pose_topic": "pose",
              "frame_id": "map", "child_frame_id": "base_link"}}

Moving densities. With ``"density_source": "wire"`` the agent subscribes to
``anicov/{swarm}/density`` (the density process) and takes the newest frame at each tick
(:mod:`agents.density_book`); its density at the tick is that state extrapolated to the
world's time ``t`` = own pose's stamp + that pose's age (simulated), so a late frame
costs accuracy, not safety. Until the first frame it holds still (zero command), with
``density`` (the density at ``t = 0``) as its cell's weight for the status. No frame
for ``density_timeout_s`` (simulated): ``density_stale`` in the status, and it keeps
extrapolating the last one. With ``"config"`` (the default) ``density`` is static and
the agent reads no density frames. On a moving density the converged stop does not
zero the command (the centroid moves on).

Law ``"tvd"`` (Lee, Diaz-Mercado and Egerstedt 2015): ``p_dot = k (C - p) + dC/dt``,
``dC/dt`` the rate of the own cell's centroid with the cell held fixed
(:meth:`~anicov.geometry.density.DensityState.moments_and_centroid_rates`, exact), for
``"model": "single_integrator"`` (gain ``k``), or its unicycle version
(:func:`~anicov.geometry.tvd_unicycle`, gains ``k_v``, ``k_omega``) for ``"unicycle"``;
the command on the wire is that model's. It needs exact cells (the centroid rate of a
curved general cell is not implemented) and no buffer (``buffered`` false or a radius of
0: the feed-forward term is not kept inside the buffered cell). On a static density it
is the model's law (``dC/dt = 0``).

Actuator (:mod:`agents.actuator`). ``"anicov"`` sends each command to the world on
``anicov/{swarm}/cmd/{robot}``; ``"ros2"`` sends it to a ROS 2 robot as a
``geometry_msgs/msg/Twist`` in its body frame on the ``cmd_vel`` the ``"ros2"`` table
names, through its transport (``rclpy`` or ``rmw_zenoh``).

The status goes out ``status_rate_hz`` times a second and, besides, on the tick where
the agent's neighbours, ``certified``, ``converged`` or ``stale`` change, so a failure
shows on the wire at once without a full-rate status stream.

Poses are taken at each control tick, not as they arrive: each subscription keeps the
newest ``pose_queue_frames`` samples per tile (per tile of the grid for the all-tiles
subscription) and older ones are overwritten unseen. A slow agent therefore acts on the
newest frame, never works through a backlog, and examines at most that many samples of a
tile per tick (bad payloads beyond that are superseded unseen, not counted).

Cells. ``"exact"`` (the paper's distributed mode, Remark 2): every robot carries this
very sensor and never turns it, so the cell is the exact polygon of
:func:`~anicov.geometry.local_cell`. ``"general"``: metrics may differ and change; the
agent reads its neighbours' :class:`~anicov.wire.SensorState` from the tiles it listens
to, publishes its own (on every change and every ``sensor_period_s``) and computes its
cell with :func:`~anicov.geometry.general_cell`, certified against ``metric_floor``: a
lower bound on the smallest eigenvalue of every robot's metric in the swarm
(``min (c / max(a, b))^2``; the launcher takes it over the scenario's sensors). A known
robot whose sensor has not arrived yet leaves the cell uncertified (the agent holds).

Orientation (general cells only; it needs ``mount.kind = "turret"``). ``"fixed"``: the
sensor keeps its orientation (or, on a ``"body"`` mount, turns with the heading plus
``offset_rad``). ``"optimise"``: the agent steers it to lower H, by the ``"discrete"``
law (toward ``theta*``, the principal axis of its cell's second moment) or the
``"gradient"`` law ``theta_dot = -gain_theta_1_s dH/dtheta``; ``"consensus"``: toward
the common orientation of doubled-angle averaging with its neighbours. Either way the
turn is limited to ``mount.max_rate_rad_s`` (simulated time) and sent to the world as
the command's ``sensor_theta_rad``. A body mount cannot optimise: on a unicycle the
heading is the steering input of eqs. 24-25, so the sensor would turn with every
manoeuvre and no law keeps H from rising.

Bodies. With ``buffered`` (the default) and ``radius_m + buffer_margin_m = r > 0`` the
agent keeps its robot out of the other robots' bodies by design: it drives toward its
centroid pulled into its *buffered cell* (:mod:`anicov.geometry.buffered`): its cell
(exact cells; a square around it for general cells) cut to Q shrunk by ``r`` and to the
half-planes ``r`` on its side of the Euclidean bisector with every alive robot it knows,
and kept ``2 r`` from every robot it sees whose liveliness token is absent (a dead
robot's body stays where the camera sees it: an obstacle, with no cell). The target is
``g = p + (Pi(p + s (C - p)) - p) / s``, ``Pi`` the projection onto the buffered cell
in the own sensor's metric, ``s = min(1, k buffer_horizon_s)`` (``k_v`` for the
unicycle): the command keeps the robot in its buffered cell for ``buffer_horizon_s``
of simulated time, and is the paper's wherever that stays clear of the buffer. An empty
buffered cell holds the robot (zero, not converged). The guarantee, for the single
integrator: docs/scenarios.md (*Finite-size robots*). ``buffered = false`` or ``r = 0``
is the paper's unbuffered law.

``listen_all_tiles`` keeps the agent subscribed to every pose tile (``poses/*/*``) even
though its cell needs only the tiles near it: the unscoped baseline that
``bench/bench_swarm.py`` compares the inbound traffic against. The cell and the command
are the same either way (the extra poses are farther than the cell needs).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from anicov.fields import PROSE as check
from anicov.fields import InputError
from anicov.geometry import ConvexRegion, Sensor
from anicov.geometry.density import Density
from anicov.ros2.face import Ros2Face
from anicov.wire import LAW_SINGLE_INTEGRATOR, LAW_UNICYCLE, MAX_ROBOT_ID, MOUNTS, validate_swarm

_REQUIRED = ("region", "density", "sensor", "law", "tile_size_m")
_OPTIONAL = (
    "robot",
    "swarm",
    "cells",
    "metric_floor",
    "cell_resolution_m",
    "orientation",
    "orientation_law",
    "gain_theta_1_s",
    "mount",
    "sensor_period_s",
    "control_rate_hz",
    "status_rate_hz",
    "pose_queue_frames",
    "time_scale",
    "pose_timeout_s",
    "converge_threshold_m",
    "converge_release_factor",
    "max_speed_m_s",
    "max_turn_rate_rad_s",
    "initial_radius_m",
    "radius_margin",
    "radius_shrink_factor",
    "listen_all_tiles",
    "region_tolerance_m",
    "max_frame_lag",
    "radius_m",
    "buffered",
    "buffer_margin_m",
    "buffer_horizon_s",
    "actuator",
    "ros2",
    "leave_when_lost",
    "density_source",
    "density_timeout_s",
)
ACTUATORS = ("anicov", "ros2")
#: Default general-cell finest box side: this fraction of Q's longest bounding-box side.
CELL_RESOLUTION_FRACTION = 1 / 128
CELLS = ("exact", "general")
ORIENTATIONS = ("fixed", "optimise", "consensus")
ORIENTATION_LAWS = ("discrete", "gradient")
LAW_TVD = "tvd"
MODELS = (LAW_SINGLE_INTEGRATOR, LAW_UNICYCLE)
DENSITY_SOURCES = ("config", "wire")
#: Default periodic status rate, simulated hertz (capped by the control rate).
DEFAULT_STATUS_RATE_HZ = 5.0
#: Default tolerance for poses outside Q: this fraction of Q's diameter.
REGION_TOLERANCE_FRACTION = 0.01


@dataclass(frozen=True)
class Law:
    """The control law and its gains.

    Attributes
    ----------
    kind : {"single_integrator", "unicycle", "tvd"}
    k : float
        Single-integrator gain of eq. 20 (and of tvd on it), 1/s.
    k_v, k_omega : float
        Unicycle gains of eqs. 24-25 (and of tvd on it), 1/s each.
    model : {"single_integrator", "unicycle"}
        The robot the law drives: ``kind`` itself, except for tvd.
    """

    kind: str
    k: float = 0.0
    k_v: float = 0.0
    k_omega: float = 0.0
    model: str = LAW_SINGLE_INTEGRATOR

    @property
    def tracking(self) -> bool:
        """Whether the law adds the centroid's rate ``dC/dt`` (tvd)."""
        return self.kind == LAW_TVD


@dataclass(frozen=True)
class Mount:
    """How the sensor sits on the robot.

    Attributes
    ----------
    kind : {"world", "turret", "body"}
        Fixed in the world frame, actuated, or turning with the body.
    offset_rad : float
        Body mount: sensor orientation minus heading, radians.
    max_rate_rad_s : float
        Turret: the largest turn rate, simulated rad/s.
    """

    kind: str = "world"
    offset_rad: float = 0.0
    max_rate_rad_s: float = 1.0


@dataclass(frozen=True)
class OrientationControl:
    """How the agent steers its sensor (see the module docstring).

    Attributes
    ----------
    mode : {"fixed", "optimise", "consensus"}
    law : {"discrete", "gradient"}
        For ``optimise``.
    gain_theta_1_s : float
        ``k_theta`` of the gradient law, rad/s per unit of dH/dtheta.
    """

    mode: str = "fixed"
    law: str = "discrete"
    gain_theta_1_s: float = 0.0


@dataclass(frozen=True, eq=False)
class AgentConfig:
    """A validated agent configuration (see the module docstring for the file format).

    Attributes
    ----------
    robot : int
        This agent's robot id.
    swarm : str
        Swarm (run) name, the key chunk after ``anicov/``.
    region : ConvexRegion
    density : UniformDensity or GaussianMixture
    sensor : Sensor
        This robot's sensor at the start.
    general : bool
        Whether cells are ``"general"`` (unequal or changing metrics).
    metric_floor : float
        Lower bound on every robot's metric eigenvalues, 1/m^2 (general cells).
    cell_resolution_m : float
        Finest quadtree box side of the general cells, metres.
    orientation : OrientationControl
    mount : Mount
    sensor_period_s : float
        Longest time between two publications of the own sensor state, simulated s.
    law : Law
    control_rate_hz, status_rate_hz : float
        Simulated hertz.
    pose_queue_frames : int
        Pose samples kept per tile between two ticks (older ones are overwritten).
    time_scale : float
        Simulated seconds per second of the agent's clock.
    pose_timeout_s : float
        Simulated seconds.
    converge_threshold_m, converge_release_factor : float
    max_speed_m_s, max_turn_rate_rad_s : float
        Limits, ``math.inf`` when unlimited.
    tile_size_m, initial_radius_m, radius_margin, radius_shrink_factor : float
    listen_all_tiles : bool
        Whether to listen to every pose tile instead of those near the agent.
    region_tolerance_m : float
    max_frame_lag : int
    radius_m : float
        The robot's body radius, metres (0: a point).
    buffered : bool
        Whether to drive within the buffered cell (see the module docstring).
    buffer_margin_m : float
        Clearance added to ``radius_m`` for the buffer, metres.
    buffer_horizon_s : float
        Simulated seconds a command keeps the robot in its buffered cell.
    actuator : str
        ``"anicov"`` or ``"ros2"`` (see the module docstring).
    ros2 : Ros2Face or None
        The robot's ROS 2 names and transport (actuator ``"ros2"`` only).
    leave_when_lost : bool
        Drop the liveliness token while the own pose is stale, once it has been seen
        (:class:`agents.policy.Presence`): for robots that publish their own poses.
    density_source : str
        ``"config"`` (``density`` is static) or ``"wire"`` (the density process's).
    density_timeout_s : float
        Seconds of the agent's clock without a density frame after which the density
        is stale (``"wire"`` only).
    """

    robot: int
    swarm: str
    region: ConvexRegion
    density: Density
    sensor: Sensor
    law: Law
    tile_size_m: float
    initial_radius_m: float
    cell_resolution_m: float
    region_tolerance_m: float
    general: bool = False
    metric_floor: float = 1.0
    orientation: OrientationControl = field(default_factory=OrientationControl)
    mount: Mount = field(default_factory=Mount)
    sensor_period_s: float = 0.5
    control_rate_hz: float = 20.0
    status_rate_hz: float = 5.0
    pose_queue_frames: int = 1
    time_scale: float = 1.0
    pose_timeout_s: float = 0.5
    converge_threshold_m: float = 0.0
    converge_release_factor: float = 2.0
    max_speed_m_s: float = math.inf
    max_turn_rate_rad_s: float = math.inf
    radius_margin: float = 0.1
    radius_shrink_factor: float = 2.0
    listen_all_tiles: bool = False
    max_frame_lag: int = 2
    radius_m: float = 0.0
    buffered: bool = True
    buffer_margin_m: float = 0.0
    buffer_horizon_s: float = 0.5
    actuator: str = "anicov"
    ros2: Ros2Face | None = None
    leave_when_lost: bool = False
    density_source: str = "config"
    density_timeout_s: float = 1.0

    @property
    def buffer_m(self) -> float:
        """The buffer radius ``r`` of the buffered cells, metres (0: the unbuffered law)."""
        return self.radius_m + self.buffer_margin_m if self.buffered else 0.0


def load_agent_config(
    path: str | Path, robot: int | None = None, swarm: str | None = None
) -> AgentConfig:
    """Read and validate an agent config file; :class:`InputError` names the bad field.

    ``robot`` and ``swarm`` (from the command line) fill in or must agree with the file.
    """
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(
            f"agent-config: cannot read {str(path)!r}: {getattr(exc, 'strerror', None) or exc}"
        ) from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(
            f"agent-config: not valid JSON ({exc.msg} at line {exc.lineno}, column {exc.colno})"
        ) from None
    return parse_agent_config(data, robot=robot, swarm=swarm)


def parse_agent_config(
    data: Any, robot: int | None = None, swarm: str | None = None
) -> AgentConfig:
    """Validate a decoded JSON object (see the module docstring).

    Parameters
    ----------
    data : mapping
        The decoded file.
    robot : int, optional
        Robot id from the command line; required if the file has no ``robot``.
    swarm : str, optional
        Swarm name from the command line; default ``"default"`` if neither gives one.
    """
    source = check.mapping(data, "")
    check.keys(source, "", required=_REQUIRED, optional=_OPTIONAL)
    robot = _robot(source, robot)
    swarm = _swarm(source, swarm)
    region = check.region(source["region"], "region")
    own = check.sensor(source["sensor"], "sensor")
    general = check.text(source.get("cells", "exact"), "cells", choices=CELLS) == "general"
    mount = _mount(source.get("mount", {}))
    orientation = _orientation(source, general, mount)
    xmin, ymin, xmax, ymax = region.bounds
    tile_size_m = _positive(source, "tile_size_m", None)
    control_rate_hz = _positive(source, "control_rate_hz", 20.0)
    threshold_m = check.number(
        source.get("converge_threshold_m", 0.0), "converge_threshold_m", minimum=0.0
    )
    config = AgentConfig(
        robot=robot,
        swarm=swarm,
        region=region,
        density=check.density(source["density"], "density"),
        sensor=own,
        general=general,
        metric_floor=_metric_floor(source, own),
        cell_resolution_m=_positive(
            source, "cell_resolution_m", CELL_RESOLUTION_FRACTION * max(xmax - xmin, ymax - ymin)
        ),
        orientation=orientation,
        mount=mount,
        sensor_period_s=_positive(source, "sensor_period_s", 0.5),
        law=_law(source["law"]),
        control_rate_hz=control_rate_hz,
        status_rate_hz=_positive(
            source, "status_rate_hz", min(DEFAULT_STATUS_RATE_HZ, control_rate_hz)
        ),
        pose_queue_frames=check.integer(
            source.get("pose_queue_frames", 1), "pose_queue_frames", minimum=1, maximum=100_000
        ),
        time_scale=_positive(source, "time_scale", 1.0),
        pose_timeout_s=_positive(source, "pose_timeout_s", 0.5),
        converge_threshold_m=threshold_m,
        converge_release_factor=check.number(
            source.get("converge_release_factor", 2.0), "converge_release_factor", minimum=1.0
        ),
        max_speed_m_s=_limit(source, "max_speed_m_s"),
        max_turn_rate_rad_s=_limit(source, "max_turn_rate_rad_s"),
        tile_size_m=tile_size_m,
        initial_radius_m=_positive(source, "initial_radius_m", tile_size_m),
        radius_margin=check.number(source.get("radius_margin", 0.1), "radius_margin", minimum=0.0),
        radius_shrink_factor=check.number(
            source.get("radius_shrink_factor", 2.0), "radius_shrink_factor", minimum=1.0
        ),
        listen_all_tiles=check.boolean(source.get("listen_all_tiles", False), "listen_all_tiles"),
        region_tolerance_m=check.number(
            source.get("region_tolerance_m", REGION_TOLERANCE_FRACTION * region.diameter),
            "region_tolerance_m",
            minimum=0.0,
        ),
        max_frame_lag=check.integer(
            source.get("max_frame_lag", 2), "max_frame_lag", minimum=0, maximum=1000
        ),
        radius_m=check.number(source.get("radius_m", 0.0), "radius_m", minimum=0.0),
        buffered=check.boolean(source.get("buffered", True), "buffered"),
        buffer_margin_m=check.number(
            source.get("buffer_margin_m", 0.0), "buffer_margin_m", minimum=0.0
        ),
        buffer_horizon_s=_positive(source, "buffer_horizon_s", 0.5),
        leave_when_lost=check.boolean(source.get("leave_when_lost", False), "leave_when_lost"),
        **_actuator(source),
        **_density_source(source),
    )
    _check_tracking(config)
    return config


def _density_source(source: Mapping) -> dict[str, Any]:
    """``density_source`` and, for ``"wire"``, its ``density_timeout_s``."""
    kind = check.text(
        source.get("density_source", "config"), "density_source", choices=DENSITY_SOURCES
    )
    if kind == "config":
        if "density_timeout_s" in source:
            raise InputError('density_timeout_s: only with density_source "wire"')
        return {}
    return {
        "density_source": kind,
        "density_timeout_s": _positive(source, "density_timeout_s", 1.0),
    }


def _check_tracking(config: AgentConfig) -> None:
    """Law tvd needs exact cells and no buffer (see the module docstring)."""
    if not config.law.tracking:
        return
    if config.general:
        raise InputError(
            "law.kind: 'tvd' needs cells = 'exact' (the centroid rate of a general cell is "
            "not implemented)"
        )
    if config.buffer_m > 0:
        raise InputError(
            "law.kind: 'tvd' needs buffered = false or radius_m + buffer_margin_m = 0 (its "
            "feed-forward term is not kept inside the buffered cell)"
        )


def _actuator(source: Mapping) -> dict[str, Any]:
    """``actuator`` and, for ``"ros2"``, the ``ros2`` table it needs."""
    actuator = check.text(source.get("actuator", "anicov"), "actuator", choices=ACTUATORS)
    if actuator == "anicov":
        if "ros2" in source:
            raise InputError('ros2: only with actuator "ros2"')
        return {}
    return {
        "actuator": actuator,
        "ros2": Ros2Face.from_dict(check.require(source, "ros2", ""), "ros2"),
    }


def _robot(source: Mapping, robot: int | None) -> int:
    in_file = source.get("robot")
    if in_file is not None:
        in_file = check.integer(in_file, "robot", minimum=0, maximum=MAX_ROBOT_ID)
    if robot is not None:
        robot = check.integer(robot, "--id", minimum=0, maximum=MAX_ROBOT_ID)
    if in_file is not None and robot is not None and in_file != robot:
        raise InputError(f"robot: the file says {in_file} but --id says {robot}")
    result = robot if robot is not None else in_file
    if result is None:
        raise InputError("robot: required field is missing (give it in the file or with --id)")
    return result


def _swarm(source: Mapping, swarm: str | None) -> str:
    in_file = source.get("swarm")
    for name, value in (("swarm", in_file), ("--swarm", swarm)):
        if value is not None:
            try:
                validate_swarm(value)
            except ValueError as exc:
                raise InputError(f"{name}{str(exc).removeprefix('swarm')}") from None
    if in_file is not None and swarm is not None and in_file != swarm:
        raise InputError(f"swarm: the file says {in_file!r} but --swarm says {swarm!r}")
    return swarm or in_file or "default"


def _metric_floor(source: Mapping, own: Sensor) -> float:
    floor = _positive(source, "metric_floor", own.min_stretch**2)
    if floor > own.min_stretch**2 * (1 + 1e-12):
        raise InputError(
            f"metric_floor: expected at most this robot's own smallest metric eigenvalue "
            f"{own.min_stretch**2!r} (a bound over every robot's), got {floor!r}"
        )
    return floor


def _mount(value: Any) -> Mount:
    source = check.mapping(value, "mount")
    check.keys(source, "mount", optional=("kind", "offset_rad", "max_rate_rad_s"))
    return Mount(
        kind=check.text(source.get("kind", "world"), "mount.kind", choices=MOUNTS),
        offset_rad=check.number(source.get("offset_rad", 0.0), "mount.offset_rad"),
        max_rate_rad_s=check.number(
            source.get("max_rate_rad_s", 1.0), "mount.max_rate_rad_s", positive=True
        ),
    )


def _orientation(source: Mapping, general: bool, mount: Mount) -> OrientationControl:
    mode = check.text(source.get("orientation", "fixed"), "orientation", choices=ORIENTATIONS)
    law = check.text(
        source.get("orientation_law", "discrete"), "orientation_law", choices=ORIENTATION_LAWS
    )
    if mode != "fixed" and not general:
        raise InputError(
            f"orientation: {mode!r} needs cells = 'general' (the exact cells "
            "assume every sensor equal and fixed)"
        )
    if mode != "fixed" and mount.kind != "turret":
        raise InputError(
            f"orientation: {mode!r} needs mount.kind = 'turret', got {mount.kind!r} (a "
            "world mount cannot turn; a body mount turns with the unicycle's steering)"
        )
    if mode != "optimise" and "orientation_law" in source:
        raise InputError("orientation_law: only used with orientation = 'optimise'")
    if not (mode == "optimise" and law == "gradient"):
        if "gain_theta_1_s" in source:
            raise InputError("gain_theta_1_s: only used with orientation_law = 'gradient'")
        return OrientationControl(mode, law)
    if "gain_theta_1_s" not in source:
        raise InputError("gain_theta_1_s: required with orientation_law = 'gradient'")
    gain = check.number(source["gain_theta_1_s"], "gain_theta_1_s", positive=True)
    return OrientationControl(mode, law, gain)


def _law(value: Any) -> Law:
    source = check.mapping(value, "law")
    kinds = (*MODELS, LAW_TVD)
    if "kind" not in source:
        raise InputError(
            f"law.kind: required field is missing; expected {check.one_of(kinds)}",
            kind="missing_field",
        )
    kind = check.text(source["kind"], "law.kind", choices=kinds)
    tvd = kind == LAW_TVD
    model = kind
    if tvd:
        model = check.text(source.get("model", LAW_SINGLE_INTEGRATOR), "law.model", choices=MODELS)
    extra = ("model",) if tvd else ()
    if model == LAW_SINGLE_INTEGRATOR:
        check.keys(source, "law", required=("kind", "k"), optional=extra)
        return Law(kind, k=check.number(source["k"], "law.k", positive=True), model=model)
    check.keys(source, "law", required=("kind", "k_v", "k_omega"), optional=extra)
    return Law(
        kind,
        k_v=check.number(source["k_v"], "law.k_v", positive=True),
        k_omega=check.number(source["k_omega"], "law.k_omega", positive=True),
        model=model,
    )


def _positive(source: Mapping, name: str, default: float | None) -> float:
    if name not in source and default is not None:
        return float(default)
    return check.number(source.get(name), name, positive=True)


def _limit(source: Mapping, name: str) -> float:
    value = source.get(name)
    return math.inf if value is None else check.number(value, name, positive=True)
