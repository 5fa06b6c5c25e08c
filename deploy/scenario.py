"""The scenario file of ``anicov run``: a TOML schema, validated field by field.

A scenario declares the whole run: region, density (static or moving), sensors, robots
and their start, dynamics, the agents' law, the camera, the world, how long to run and
what to break when. Every field is documented in docs/scenarios.md (*Scenario files*;
tests/unit/test_docs.py checks the two agree); a wrong or unknown field is a
:class:`~anicov.fields.InputError` naming the field, the value and what was
expected. Random starts take a seed, so a run is replayable from its scenario file.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from agents.config import DEFAULT_STATUS_RATE_HZ
from anicov.fields import PROSE as check
from anicov.fields import InputError
from anicov.geometry import ConvexRegion, MovingMixture, Sensor
from anicov.geometry.density import Density
from anicov.geometry.metrics import pairwise_distances
from anicov.ros2.face import Ros2Face
from anicov.swarm import SCHEDULED
from anicov.wire import MOUNTS
from anicov.wire.keys import validate_swarm
from deploy.scenario_fields import REQUIRED, Table

SCENARIO_DIR = Path(__file__).with_name("scenarios")
MODELS = ("single_integrator", "unicycle")
#: The agents' laws: each model's own, or the tracking law tvd on either model.
LAWS = (*MODELS, "tvd")
ACTIONS = SCHEDULED  # the swarm model's: what an event may schedule
#: What ``[chaos]`` may do to an agent: SIGKILL it (restarted ``down_s`` later), SIGSTOP it
#: (SIGCONT ``down_s`` later), restart it (stopped gracefully and started again at once).
CHAOS_FAULTS = ("kill", "hang", "restart")
SELECTORS = ("bottom", "top", "left", "right")
ACTUATORS = ("anicov", "ros2")
POSE_SOURCES = ("camera", "ros2")
WORLD_INTERFACES = ("anicov", "ros2")
ORIENTATIONS = ("fixed", "optimise", "consensus")
ORIENTATION_LAWS = ("discrete", "gradient")
#: Default general-cell resolution: this fraction of a typical cell's side.
CELL_SIDE_FRACTION = 1 / 40
"""Symbolic robots for ``kill``: the alive robot with the lowest / highest y / x."""


@dataclass(frozen=True)
class Robots:
    """Initial poses and bodies.

    Attributes
    ----------
    poses : tuple of (x_m, y_m, theta_rad)
        One initial pose per robot; robot ``i`` has id ``i``.
    """

    poses: tuple[tuple[float, float, float], ...]

    @property
    def n(self) -> int:
        """Number of robots."""
        return len(self.poses)

    @property
    def xy_m(self) -> np.ndarray:
        """Initial positions, shape (n, 2), metres."""
        return np.array([pose[:2] for pose in self.poses], dtype=float)


@dataclass(frozen=True)
class Dynamics:
    """World dynamics of every robot (paper eq. 5 or eq. 23), with limits.

    ``max_speed_m_s`` / ``max_turn_rate_rad_s`` are ``inf`` when unlimited.
    """

    model: str
    max_speed_m_s: float
    max_turn_rate_rad_s: float
    radius_m: float


@dataclass(frozen=True)
class AgentLaw:
    """The onboard controller: law, gains (1/s), rates (sim Hz), timeout (sim s), threshold (m).

    The agent computes and publishes one command per control tick, and its status at
    ``status_rate_hz`` and whenever its neighbours or flags change. ``pose_queue_frames``:
    pose samples an agent keeps per tile between two ticks (older ones are overwritten).
    ``respawn``: restart an agent process that exits by itself (not one an event kills).
    ``orientation``: ``"fixed"``, ``"optimise"`` (by ``orientation_law``, ``"discrete"``
    or ``"gradient"`` with ``gain_theta_1_s``) or ``"consensus"``; ``cell_resolution_m``:
    the finest box side of general cells (None: the agent's default);
    ``sensor_period_s``: the longest gap between two sensor-state publications (sim s).
    ``buffered``: keep out of the other robots' bodies (buffered cells of radius
    ``dynamics.radius_m + buffer_margin_m``); ``buffer_horizon_s``: how long (sim s) a
    command keeps its robot in its buffered cell (None: ``world.command_timeout_s``).
    ``actuator``: ``"anicov"`` (commands to the world on anicov's wire) or ``"ros2"`` (a
    Twist on each robot's ``cmd_vel``, :mod:`agents.actuator`).
    ``law = "tvd"``: the tracking law ``p_dot = k (C - p) + dC/dt`` on ``dynamics.model``
    with that model's gains. ``density_timeout_s``: a moving density's frame older than
    this (sim s) is stale.
    """

    law: str
    gain_1_s: float | None
    gain_v_1_s: float | None
    gain_omega_1_s: float | None
    control_rate_hz: float
    status_rate_hz: float
    pose_queue_frames: int
    pose_timeout_s: float
    converge_threshold_m: float
    respawn: bool
    orientation: str = "fixed"
    orientation_law: str = "discrete"
    gain_theta_1_s: float | None = None
    cell_resolution_m: float | None = None
    sensor_period_s: float = 0.5
    buffered: bool = True
    buffer_margin_m: float = 0.0
    buffer_horizon_s: float | None = None
    actuator: str = "anicov"
    density_timeout_s: float = 1.0


@dataclass(frozen=True)
class DensityProcess:
    """``[density_process]``: the process that publishes a moving density (``anicov density``).

    ``publish_rate_hz``: frames per simulated second (and one at once on a jump).
    ``respawn``: restart the process if it exits by itself.
    """

    publish_rate_hz: float = 10.0
    respawn: bool = False


@dataclass(frozen=True)
class Mount:
    """``[mount]``: how every robot carries its sensor.

    ``kind``: ``"world"`` (fixed in the world frame, the paper's case), ``"turret"``
    (actuated, at most ``max_sensor_rate_rad_s``) or ``"body"`` (the heading plus
    ``offset_rad``).
    """

    kind: str = "world"
    max_sensor_rate_rad_s: float = 1.0
    offset_rad: float = 0.0


@dataclass(frozen=True)
class Camera:
    """The tracker's camera over the arena (paper Sec. 6.1).

    ``quantise`` reports pixel centres; ``noise`` switches the Gaussian pixel and heading
    noise (``pixel_noise_px``, ``heading_noise_rad``: standard deviations) on or off.
    ``tile_size_m`` is the side of the pose tiles (``anicov/{swarm}/poses/{tx}/{ty}``) the
    tracker publishes and the agents subscribe to; ``None`` lets the launcher choose.
    ``respawn``: restart the tracker process if it exits by itself. ``express_poses``:
    publish each pose tile at once, never batched, for radio links (``anicov.wire.qos``).
    ``source``: ``"camera"`` (film the world's truth) or ``"ros2"`` (bridge each robot's
    own ROS 2 pose into the pose tiles, at ``frame_rate_hz``: :mod:`tracker.bridge`).
    """

    width_px: int
    height_px: int
    frame_rate_hz: float
    quantise: bool
    noise: bool
    pixel_noise_px: float
    heading_noise_rad: float
    latency_s: float
    miss_probability: float
    seed: int
    tile_size_m: float | None
    respawn: bool
    express_poses: bool = False
    source: str = "camera"


@dataclass(frozen=True)
class World:
    """The world simulator: physics and truth rates (sim Hz), command timeout (sim s).

    ``interface``: ``"anicov"`` (commands on anicov's wire) or ``"ros2"`` (each robot a
    ROS 2 robot: ``cmd_vel`` in, its pose out at ``pose_rate_hz``, sim Hz).
    ``external``: the robots are outside (real ROS 2 robots, or any node speaking the
    face of ``[ros2]``): no simulator is started.
    """

    physics_rate_hz: float
    truth_rate_hz: float
    command_timeout_s: float
    interface: str = "anicov"
    external: bool = False
    pose_rate_hz: float = 50.0


@dataclass(frozen=True)
class RunControl:
    """Clock and stop condition.

    Attributes
    ----------
    time_scale : float
        Simulated seconds per wall-clock second (> 1 runs faster than real time).
    max_time_s : float
        Stop at this simulated time at the latest.
    stop_when_converged : bool
        Stop once the swarm has been converged for ``converged_for_s`` after every event.
    converged_for_s : float
        Simulated seconds the swarm must stay converged to count as converged (for the
        stop and for ``at = "converged"`` events).
    startup_timeout_s, stop_timeout_s : float
        Wall seconds allowed for the processes to come up, and per stage of the graceful
        stop (SIGINT, then SIGTERM, then SIGKILL).
    agent_nice : int
        How much lower the agents' CPU priority is than the world's, the tracker's, the
        recorder's and the router's (0 to 19, Linux nice values). On one machine the
        agents stand in for the robots' own computers: when they want more CPU than
        there is, they must slow down themselves, not the world, the camera and the
        network they are measured against.
    """

    time_scale: float
    max_time_s: float
    stop_when_converged: bool
    converged_for_s: float
    startup_timeout_s: float
    stop_timeout_s: float
    agent_nice: int = 19


@dataclass(frozen=True)
class ScheduledEvent:
    """One entry of ``[[events]]``: do ``action`` at sim time ``at_s`` or at convergence.

    ``robot`` is an id, a selector of :data:`SELECTORS` (``kill`` only) or ``None`` for
    tracker actions. ``duration_s`` undoes the action after that many sim seconds
    (``kill`` -> restart, ``hang`` -> resume, ``stop_tracker`` -> start).
    """

    action: str
    at_s: float | None
    at_converged: bool
    robot: int | str | None
    duration_s: float | None


@dataclass(frozen=True)
class Chaos:
    """``[chaos]``: a fault every ``period_s`` (simulated) to a random agent, seeded.

    The faults start at ``start_s`` (default ``period_s``) and the last one starts before
    ``until_s`` (default ``run.max_time_s``); each is drawn from ``faults`` and hits a
    robot drawn from all the robots, both with ``random.Random(seed)``, so a scenario
    file replays the same chaos. ``kill`` and ``hang`` are undone ``down_s`` later
    (restart, SIGCONT), before the next fault (``down_s < period_s``), so exactly one
    robot is down at a time. ``tracker_restarts`` spreads that many tracker stops, each
    ``tracker_down_s`` long, evenly over the faults' span, halfway between two of them.
    ``period_s = None`` (no ``[chaos]`` table) is no chaos.
    """

    period_s: float | None = None
    start_s: float | None = None
    until_s: float | None = None
    seed: int = 0
    faults: tuple[str, ...] = CHAOS_FAULTS
    down_s: float = 8.0
    tracker_restarts: int = 0
    tracker_down_s: float = 1.0

    @property
    def enabled(self) -> bool:
        """Whether the scenario has chaos."""
        return self.period_s is not None


@dataclass(frozen=True)
class Security:
    """``[security]``: whether the router admits only the run's processes.

    ``enabled = true``: user/password authentication with one user per process and the
    access control of :mod:`deploy.security` (default off); ``tls`` (default on, used
    only when enabled): every link ``tls/`` with mutual TLS, a run CA and a certificate
    per process (:mod:`deploy.tls`).
    """

    enabled: bool
    tls: bool = True


@dataclass(frozen=True)
class Scenario:
    """A validated scenario; ``source`` is the TOML text it was read from."""

    name: str
    description: str
    swarm: str | None
    region: ConvexRegion
    density: Density
    sensors: tuple[Sensor, ...]
    robots: Robots
    dynamics: Dynamics
    mount: Mount
    agent: AgentLaw
    camera: Camera
    world: World
    run: RunControl
    events: tuple[ScheduledEvent, ...]
    security: Security
    source: str
    chaos: Chaos = Chaos()
    ros2: Ros2Face | None = None
    density_process: DensityProcess = DensityProcess()

    @property
    def n(self) -> int:
        """Number of robots."""
        return self.robots.n

    @property
    def shared_sensor(self) -> Sensor | None:
        """The one sensor every robot has, or ``None`` if they differ (unequal orientations)."""
        first = self.sensors[0]
        return first if all(s == first for s in self.sensors) else None

    @property
    def cell_resolution_m(self) -> float:
        """The agents' finest general-cell box side, metres.

        ``[agent] cell_resolution_m``, or :data:`CELL_SIDE_FRACTION` of a typical cell's
        side ``sqrt(area(Q) / n)``.

        Relative to the cells, not to Q, so that the cells' relative error stays put as
        the swarm grows. (The quadtree rounds it down to Q's side over a power of two: in
        the regions of ``bench/results/general.md`` that is a 2.7 cm box at N = 30 and a
        2.0 cm one at N = 60, measured there to give mass errors of at most 5.8e-4 and
        7.0e-4, under the 1e-3 aimed at, in about 1.4 and 1.7 ms a cell.)
        """
        if self.agent.cell_resolution_m is not None:
            return self.agent.cell_resolution_m
        return CELL_SIDE_FRACTION * math.sqrt(self.region.area / self.n)

    @property
    def buffer_horizon_s(self) -> float:
        """The agents' buffer horizon, sim seconds.

        ``[agent] buffer_horizon_s``, or the world's command timeout: the longest time the
        world applies one command.
        """
        horizon = self.agent.buffer_horizon_s
        return self.world.command_timeout_s if horizon is None else horizon

    @property
    def density_moves(self) -> bool:
        """Whether the density moves: the run then has a density process (``anicov density``)."""
        return isinstance(self.density, MovingMixture)

    @property
    def general_cells(self) -> bool:
        """Whether the agents need general cells: sensors differ or orientations move."""
        return (
            self.shared_sensor is None
            or self.agent.orientation != "fixed"
            or (self.mount.kind == "body")
        )


def scenario_names() -> list[str]:
    """Names of the scenarios shipped in ``deploy/scenarios/``."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def scenario_path(name_or_path: str | Path) -> Path:
    """The file of a shipped scenario name (``paper-5.1``) or of a path to a TOML file."""
    path = Path(name_or_path)
    if path.is_file():
        return path
    shipped = SCENARIO_DIR / f"{name_or_path}.toml"
    if shipped.is_file():
        return shipped
    raise InputError(
        f"scenario: expected a file or one of {scenario_names()}, got {str(name_or_path)!r}"
    )


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Read and validate a scenario by name or path (see :func:`parse_scenario`)."""
    path = scenario_path(name_or_path)
    return parse_scenario(path.read_text(encoding="utf-8"), default_name=path.stem)


def parse_scenario(text: str, default_name: str = "scenario") -> Scenario:
    """Validate scenario TOML ``text``; ``InputError`` names the first bad field."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"scenario: not valid TOML ({exc})") from None
    top = Table(data, "")
    name = top.text("name", default_name)
    swarm = top.text("swarm", None)
    if swarm is not None:
        try:
            validate_swarm(swarm)
        except ValueError as exc:
            raise InputError(str(exc)) from None
    description = top.text("description", "")
    region = check.region(top.raw("region"), "region")
    density = check.density(top.raw("density", {"kind": "uniform"}), "density", moving=True)
    dynamics = _dynamics(top.table("dynamics"))
    robots = _robots(top.table("robots", optional=False), region, dynamics.radius_m)
    sensors = _sensors(top, robots.n)
    mount = _mount(top.table("mount"), dynamics.model)
    agent = _agent(top.table("agent"), dynamics.model, mount)
    camera = _camera(top.table("tracker"))
    world = _world(top.table("world"))
    run = _run(top.table("run"))
    events = tuple(_event(t, robots.n) for t in top.tables("events"))
    security = _security(top.table("security"))
    chaos = _chaos(top.table("chaos"), run) if top.has("chaos") else Chaos()
    ros2 = _ros2(top, agent, camera, world)
    density_process = _density_process(top, density, world)
    if not isinstance(density, MovingMixture):
        for index, event in enumerate(events):
            if event.action in ("kill_density", "start_density"):
                raise InputError(
                    f"events[{index}].action: {event.action!r} needs a moving density "
                    "(no density process runs for a static one)"
                )
    top.finish()
    scenario = Scenario(
        name=name,
        description=description,
        swarm=swarm,
        region=region,
        density=density,
        sensors=sensors,
        robots=robots,
        dynamics=dynamics,
        mount=mount,
        agent=agent,
        camera=camera,
        world=world,
        run=run,
        events=events,
        security=security,
        source=text,
        chaos=chaos,
        ros2=ros2,
        density_process=density_process,
    )
    _check_tracking(scenario)
    return scenario


def _density_process(top: Table, density: Density, world: World) -> DensityProcess:
    """``[density_process]``, read only when the density moves."""
    if not isinstance(density, MovingMixture):
        if top.has("density_process"):
            raise InputError("density_process: only with a moving density (a motion or modulation)")
        return DensityProcess()
    if world.external:
        raise InputError(
            "density: a moving density needs the world's clock (the density process takes "
            "it from the truth), so not with world.external = true"
        )
    table = top.table("density_process")
    process = DensityProcess(
        publish_rate_hz=table.number("publish_rate_hz", 10.0, positive=True),
        respawn=table.boolean("respawn", False),
    )
    table.finish()
    return process


def _check_tracking(scenario: Scenario) -> None:
    """``[agent] law = "tvd"`` needs exact cells and no buffer (agents.config)."""
    if scenario.agent.law != "tvd":
        return
    if scenario.general_cells:
        raise InputError(
            "agent.law: 'tvd' needs exact cells: one shared sensor with a fixed orientation "
            "(the centroid rate of a general cell is not implemented)"
        )
    if scenario.agent.buffered:
        raise InputError(
            "agent.buffered: expected false with law 'tvd' (its feed-forward term is not kept "
            "inside the buffered cell)"
        )


def _sensors(top: Table, n: int) -> tuple[Sensor, ...]:
    given = [key for key in ("sensor", "sensors", "random_sensors") if top.has(key)]
    if len(given) > 1:
        raise InputError(
            f"{given[1]}: give sensor (shared), sensors (one per robot) or "
            f"random_sensors, not both {given[0]} and {given[1]}"
        )
    if top.has("sensors"):
        raw = top.raw("sensors")
        if not isinstance(raw, list) or len(raw) != n:
            raise top.error("sensors", f"a list of {n} sensor tables (one per robot)", raw)
        return tuple(check.sensor(item, f"sensors[{i}]") for i, item in enumerate(raw))
    if top.has("random_sensors"):
        return _random_sensors(top.table("random_sensors"), n)
    return (check.sensor(top.raw("sensor"), "sensor"),) * n


def _random_sensors(table: Table, n: int) -> tuple[Sensor, ...]:
    """``[random_sensors]``: ``a``, ``b`` (m) and ``theta_rad`` drawn uniformly with ``seed``.

    Each from its ``[lo, hi]`` range; ``c`` shared (default 1).
    """
    ranges = {}
    for key in ("a", "b", "theta_rad"):
        lo, hi = table.point(key, [-math.pi / 2, math.pi / 2] if key == "theta_rad" else REQUIRED)
        if hi < lo or (key != "theta_rad" and lo <= 0):
            raise table.error(
                key,
                "[lo, hi] with lo <= hi" + ("" if key == "theta_rad" else " and lo > 0"),
                [lo, hi],
            )
        ranges[key] = (lo, hi)
    c = table.number("c", 1.0, positive=True)
    rng = np.random.default_rng(table.integer("seed", 0, minimum=0))
    table.finish()
    draws = {key: rng.uniform(lo, hi, n) for key, (lo, hi) in ranges.items()}
    return tuple(
        Sensor(float(a), float(b), c, float(t))
        for a, b, t in zip(draws["a"], draws["b"], draws["theta_rad"], strict=True)
    )


def _mount(table: Table, model: str) -> Mount:
    kind = table.text("kind", "world", choices=MOUNTS)
    if kind == "body" and model != "unicycle":
        raise table.error(
            "kind",
            "'world' or 'turret' ('body' turns with the heading of a "
            "unicycle; dynamics.model is 'single_integrator')",
            kind,
        )
    rate = table.number("max_sensor_rate_rad_s", 1.0, positive=True)
    offset = table.number("offset_rad", 0.0)
    if kind != "turret" and table.has("max_sensor_rate_rad_s"):
        raise InputError(f"{table.name('max_sensor_rate_rad_s')}: only for kind 'turret'")
    if kind != "body" and table.has("offset_rad"):
        raise InputError(f"{table.name('offset_rad')}: only for kind 'body'")
    table.finish()
    return Mount(kind, rate, offset)


def _robots(table: Table, region: ConvexRegion, radius_m: float) -> Robots:
    if table.has("poses"):
        rows = table.points("poses", widths=(2, 3))
        if table.has("n") and table.integer("n") != len(rows):
            raise table.error("n", f"{len(rows)} (the number of poses)", table.raw("n"))
        table.finish()
        poses = tuple((r[0], r[1], r[2] if len(r) == 3 else 0.0) for r in rows)
    else:
        poses = _random_poses(table, region, 2 * radius_m)
    for index, pose in enumerate(poses):
        if not region.contains(np.array(pose[:2])):
            raise InputError(f"robots.poses[{index}]: {list(pose[:2])} is outside the region")
    robots = Robots(poses)
    gap = pairwise_distances(robots.xy_m)
    if len(gap) and gap.min() < 2 * radius_m:
        i, j = (int(k[np.argmin(gap)]) for k in np.triu_indices(robots.n, k=1))
        raise InputError(
            f"robots.poses: robots {i} and {j} start {gap.min():.3g} m apart, "
            f"closer than two body radii (2 x dynamics.radius_m = "
            f"{2 * radius_m:g} m)"
        )
    return robots


def _random_poses(
    table: Table, region: ConvexRegion, contact_m: float
) -> tuple[tuple[float, float, float], ...]:
    n = table.integer("n", minimum=1, maximum=10_000)
    seed = table.integer("seed", minimum=0)
    lo, hi = (np.array(corner) for corner in table.points("box_m", min_count=2))
    if len(table.raw("box_m")) != 2 or np.any(hi <= lo):
        raise table.error(
            "box_m",
            "[[xmin, ymin], [xmax, ymax]] with xmin < xmax, ymin < ymax",
            table.raw("box_m"),
        )
    heading = table.number("heading_rad", 0.0)
    separation = table.number("min_separation_m", contact_m, minimum=contact_m)
    table.finish()
    rng = np.random.default_rng(seed)
    chosen: list[np.ndarray] = []
    for _ in range(200 * n):
        candidate = lo + (hi - lo) * rng.random(2)
        if region.contains(candidate) and all(
            np.linalg.norm(candidate - p) >= separation for p in chosen
        ):
            chosen.append(candidate)
            if len(chosen) == n:
                return tuple((float(p[0]), float(p[1]), heading) for p in chosen)
    raise InputError(
        f"robots.box_m: could not place {n} robots {separation} m apart inside "
        "the box and the region; enlarge the box or lower min_separation_m"
    )


def _dynamics(table: Table) -> Dynamics:
    model = table.text("model", "single_integrator", choices=MODELS)
    speed = table.number("max_speed_m_s", None, positive=True)
    turn = table.number("max_turn_rate_rad_s", None, positive=True)
    if model == "single_integrator" and turn is not None:
        raise InputError("dynamics.max_turn_rate_rad_s: only for model 'unicycle'")
    radius = table.number("radius_m", 0.05, positive=True)
    table.finish()
    return Dynamics(
        model, math.inf if speed is None else speed, math.inf if turn is None else turn, radius
    )


def _agent(table: Table, model: str, mount: Mount) -> AgentLaw:
    law = table.text("law", model, choices=LAWS)
    if law not in (model, "tvd"):
        raise table.error("law", f"{model!r} or 'tvd' (the law must match dynamics.model)", law)
    gains = {"single_integrator": ("gain_1_s",), "unicycle": ("gain_v_1_s", "gain_omega_1_s")}
    values: dict[str, float | None] = dict.fromkeys(("gain_1_s", "gain_v_1_s", "gain_omega_1_s"))
    for name in values:
        if name in gains[model]:
            values[name] = table.number(name, positive=True)
        elif table.has(name):
            other = "unicycle" if model == "single_integrator" else "single_integrator"
            raise InputError(f"{table.name(name)}: only for law {other!r}")
    control_rate = table.number("control_rate_hz", 20.0, positive=True)
    status_rate = table.number(
        "status_rate_hz", min(DEFAULT_STATUS_RATE_HZ, control_rate), positive=True
    )
    queue = table.integer("pose_queue_frames", 1, minimum=1, maximum=100_000)
    pose_timeout = table.number("pose_timeout_s", 0.5, positive=True)
    threshold = table.number("converge_threshold_m", 0.01, positive=True)
    respawn = table.boolean("respawn", False)
    orientation = table.text("orientation", "fixed", choices=ORIENTATIONS)
    if orientation != "fixed" and mount.kind != "turret":
        raise table.error(
            "orientation",
            f"'fixed' with mount.kind {mount.kind!r} (only a "
            "turret can steer its sensor; a body mount turns with the "
            "unicycle's steering input)",
            orientation,
        )
    orientation_law = table.text("orientation_law", "discrete", choices=ORIENTATION_LAWS)
    if orientation != "optimise" and table.has("orientation_law"):
        raise InputError(f"{table.name('orientation_law')}: only for orientation 'optimise'")
    gradient = orientation == "optimise" and orientation_law == "gradient"
    if gradient or table.has("gain_theta_1_s"):
        if not gradient:
            raise InputError(f"{table.name('gain_theta_1_s')}: only for orientation_law 'gradient'")
        gain_theta = table.number("gain_theta_1_s", positive=True)
    else:
        gain_theta = None
    resolution = table.number("cell_resolution_m", None, positive=True)
    sensor_period = table.number("sensor_period_s", 0.5, positive=True)
    buffered = table.boolean("buffered", True)
    margin = table.number("buffer_margin_m", 0.0, minimum=0.0)
    horizon = table.number("buffer_horizon_s", None, positive=True)
    actuator = table.text("actuator", "anicov", choices=ACTUATORS)
    density_timeout = table.number("density_timeout_s", 1.0, positive=True)
    table.finish()
    return AgentLaw(
        law=law,
        gain_1_s=values["gain_1_s"],
        gain_v_1_s=values["gain_v_1_s"],
        gain_omega_1_s=values["gain_omega_1_s"],
        control_rate_hz=control_rate,
        status_rate_hz=status_rate,
        pose_queue_frames=queue,
        pose_timeout_s=pose_timeout,
        converge_threshold_m=threshold,
        respawn=respawn,
        orientation=orientation,
        orientation_law=orientation_law,
        gain_theta_1_s=gain_theta,
        cell_resolution_m=resolution,
        sensor_period_s=sensor_period,
        buffered=buffered,
        buffer_margin_m=margin,
        buffer_horizon_s=horizon,
        actuator=actuator,
        density_timeout_s=density_timeout,
    )


def _camera(table: Table) -> Camera:
    camera = Camera(
        width_px=table.integer("width_px", 470, minimum=1),
        height_px=table.integer("height_px", 570, minimum=1),
        frame_rate_hz=table.number("frame_rate_hz", 30.0, positive=True),
        quantise=table.boolean("quantise", True),
        noise=table.boolean("noise", True),
        pixel_noise_px=table.number("pixel_noise_px", 0.5, minimum=0.0),
        heading_noise_rad=table.number("heading_noise_rad", 0.01, minimum=0.0),
        latency_s=table.number("latency_s", 0.0, minimum=0.0),
        miss_probability=table.number("miss_probability", 0.0, minimum=0.0, maximum=1.0),
        seed=table.integer("seed", 0, minimum=0),
        tile_size_m=table.number("tile_size_m", None, positive=True),
        respawn=table.boolean("respawn", False),
        express_poses=table.boolean("express_poses", False),
        source=table.text("source", "camera", choices=POSE_SOURCES),
    )
    table.finish()
    return camera


def _world(table: Table) -> World:
    physics = table.number("physics_rate_hz", 100.0, positive=True)
    truth = table.number("truth_rate_hz", physics, positive=True, maximum=physics)
    world = World(
        physics_rate_hz=physics,
        truth_rate_hz=truth,
        command_timeout_s=table.number("command_timeout_s", 0.5, positive=True),
        interface=table.text("interface", "anicov", choices=WORLD_INTERFACES),
        external=table.boolean("external", False),
        pose_rate_hz=table.number("pose_rate_hz", 50.0, positive=True),
    )
    table.finish()
    return world


def _ros2(top: Table, agent: AgentLaw, camera: Camera, world: World) -> Ros2Face | None:
    """The ``[ros2]`` face if any process speaks ROS 2 (its defaults if absent), else None.

    The ROS 2 roles must meet: Twists need a robot (the world's ROS 2 face or external
    robots), the tracker's ROS 2 source needs robots that publish poses, and so on.
    """
    users = {
        "agent.actuator": agent.actuator == "ros2",
        "tracker.source": camera.source == "ros2",
        "world.interface": world.interface == "ros2",
    }
    robots = "world.external = true" if world.external else 'world.interface = "ros2"'
    outside = world.external or world.interface == "ros2"
    if world.external and world.interface == "ros2":
        raise InputError(
            'world.interface: expected "anicov" with world.external = true (no world runs)'
        )
    if outside and agent.actuator != "ros2":
        raise InputError(f'agent.actuator: expected "ros2" with {robots} (the robots take Twists)')
    if world.external and camera.source != "ros2":
        raise InputError(
            'tracker.source: expected "ros2" with world.external = true (no world to film)'
        )
    if not outside and (agent.actuator == "ros2" or camera.source == "ros2"):
        field = "agent.actuator" if agent.actuator == "ros2" else "tracker.source"
        raise InputError(
            f'{field}: "ros2" needs ROS 2 robots: world.interface = "ros2" or world.external = true'
        )
    if not any(users.values()):
        if top.has("ros2"):
            raise InputError(
                "ros2: no process speaks ROS 2 (set agent.actuator, tracker.source or "
                'world.interface to "ros2", or world.external = true)'
            )
        return None
    return Ros2Face.from_dict(top.raw("ros2", {}), "ros2")


def _run(table: Table) -> RunControl:
    run = RunControl(
        time_scale=table.number("time_scale", 1.0, positive=True),
        max_time_s=table.number("max_time_s", 60.0, positive=True),
        stop_when_converged=table.boolean("stop_when_converged", True),
        converged_for_s=table.number("converged_for_s", 1.0, minimum=0.0),
        startup_timeout_s=table.number("startup_timeout_s", 60.0, positive=True),
        stop_timeout_s=table.number("stop_timeout_s", 5.0, positive=True),
        agent_nice=table.integer("agent_nice", 19, minimum=0, maximum=19),
    )
    table.finish()
    return run


def _security(table: Table) -> Security:
    security = Security(enabled=table.boolean("enabled", False), tls=table.boolean("tls", True))
    table.finish()
    return security


def _chaos(table: Table, run: RunControl) -> Chaos:
    period = table.number("period_s", positive=True)
    start = table.number("start_s", period, minimum=0.0)
    until = table.number("until_s", run.max_time_s, positive=True)
    faults = table.raw("faults", list(CHAOS_FAULTS))
    if (
        not isinstance(faults, list)
        or not faults
        or len(set(map(str, faults))) != len(faults)
        or any(not isinstance(f, str) or f not in CHAOS_FAULTS for f in faults)
    ):
        raise table.error(
            "faults", f"a non-empty list of distinct names from {list(CHAOS_FAULTS)}", faults
        )
    down = table.number("down_s", 8.0, positive=True)
    if down >= period:
        raise table.error(
            "down_s",
            f"a number < period_s ({period:g}): a fault is undone before the next one",
            down,
        )
    restarts = table.integer("tracker_restarts", 0, minimum=0)
    tracker_down = table.number("tracker_down_s", 1.0, positive=True)
    if restarts and tracker_down >= period / 2:
        raise table.error(
            "tracker_down_s",
            f"a number < period_s / 2 ({period / 2:g}): the "
            "tracker is back before the next agent fault",
            tracker_down,
        )
    chaos = Chaos(
        period,
        start,
        until,
        table.integer("seed", 0, minimum=0),
        tuple(faults),
        down,
        restarts,
        tracker_down,
    )
    table.finish()
    return chaos


def _event(table: Table, n: int) -> ScheduledEvent:
    action = table.text("action", choices=ACTIONS)
    if table.has("at_s") == table.has("at"):
        raise InputError(
            f'{table.name("at_s")}: give exactly one of at_s (sim seconds) or at = "converged"'
        )
    at_s = table.number("at_s", None, minimum=0.0)
    at_converged = table.text("at", None, choices=("converged",)) is not None
    robot: int | str | None = None
    if action in ("kill", "restart", "hang", "resume"):
        value = table.raw("robot")
        if action == "kill" and value in SELECTORS:
            robot = value
        else:
            robot = table.integer("robot", minimum=0, maximum=n - 1)
    elif table.has("robot"):
        raise InputError(f"{table.name('robot')}: not used by action {action!r}")
    duration = None
    if action in ("kill", "hang", "stop_tracker", "kill_density"):
        duration = table.number("duration_s", None, positive=True)
    elif table.has("duration_s"):
        raise InputError(
            f"{table.name('duration_s')}: only for 'kill' (restart after), "
            "'hang' (resume after), 'stop_tracker' and 'kill_density' (start again after)"
        )
    table.finish()
    return ScheduledEvent(action, at_s, at_converged, robot, duration)
