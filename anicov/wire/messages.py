"""The messages of the wire contract and their msgpack codec (the contract: ``docs/wire.md``).

Every message is a frozen dataclass whose fields are its wire fields, each documented in
its class's ``Parameters``: the field tables of ``docs/wire.md`` are generated from them
(``python -m anicov.docs``), so document a new field there. Construction
validates and normalises the fields (raising :class:`~anicov.fields.InputError`, a
``ValueError``); ``msg.encode()`` gives the msgpack bytes and ``Type.decode(data)`` parses
them back, raising only :class:`WireError`.

Decoding the messages on the hot paths (pose frames, sensor states, statuses) takes one
pass in C first: ``msgspec`` decodes the msgpack into a typed struct that checks every
type, shape and bound it can (:class:`_TypedDecoder`); what is left (finite floats, unique
ids, equal column lengths) is checked on the plain values, and the message is built from
them without checking again. Anything that pass does not accept goes the general way
(``msgpack`` and the field checkers), which accepts or refuses it with the same kind and
text as ever: the typed pass accepts a subset of what the general way accepts, and gives
the same message for it (``tests/unit/test_wire_typed.py``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Annotated, Any, ClassVar, Literal, NamedTuple, Self

import msgpack
import msgspec
import numpy as np

from anicov.fields import LITERAL as f
from anicov.fields import InputError, frozen_array
from anicov.geometry.density import DensityState, GaussianBump, GaussianMixture
from anicov.geometry.sensor import Sensor

WIRE_VERSION = 2
MAX_PAYLOAD_BYTES = 1 << 20
MAX_ROBOT_ID = 2**31 - 1
MAX_TILE_INDEX = 2**31 - 1
#: The most Gaussian components a density message may carry.
MAX_DENSITY_COMPONENTS = 64

LAW_SINGLE_INTEGRATOR = "single_integrator"
LAW_UNICYCLE = "unicycle"
LAWS = (LAW_SINGLE_INTEGRATOR, LAW_UNICYCLE)

MOUNT_WORLD = "world"
MOUNT_TURRET = "turret"
MOUNT_BODY = "body"
MOUNTS = (MOUNT_WORLD, MOUNT_TURRET, MOUNT_BODY)


class WireError(InputError):
    """A payload that is not a valid message of the expected type.

    ``kind`` is one of ``"not_msgpack"``, ``"too_large"``, ``"version"``, ``"wrong_kind"``,
    ``"missing_field"``, ``"bad_type"``, ``"bad_shape"``, ``"not_finite"``, ``"bad_value"``,
    ``"bad_key"`` (see :mod:`anicov.wire.keys`).
    """


_set = object.__setattr__  # (message, name, value): store a validated field of a frozen message


def _array_to_wire(value: Any) -> list:
    """The msgpack hook for the values it cannot write itself: the numpy array fields."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"cannot encode {type(value).__name__}")


class _Message:
    """Codec shared by all messages: ``KIND`` names the schema, the fields are the body."""

    KIND: ClassVar[str]

    def encode(self) -> bytes:
        """The message as msgpack bytes (at most :data:`MAX_PAYLOAD_BYTES`)."""
        body = {"v": WIRE_VERSION, "kind": self.KIND}
        for name in _SCHEMAS[type(self)].fields:
            value = getattr(self, name)
            if value is not None:
                body[name] = value
        data = msgpack.packb(body, use_bin_type=True, default=_array_to_wire)
        if len(data) > MAX_PAYLOAD_BYTES:
            raise WireError(
                f"{self.KIND}: {len(data)} bytes > {MAX_PAYLOAD_BYTES}", kind="too_large"
            )
        return data

    @classmethod
    def decode(cls, data: bytes | bytearray | memoryview) -> Self:
        """Parse msgpack bytes into this message type; raises only :class:`WireError`."""
        typed = _TYPED.get(cls)
        if typed is not None:
            message = typed.decode(data)
            if message is not None:
                return message
        return _from_body(cls, _open(data, cls.KIND))


def _open(data: Any, expected_kind: str | None) -> dict:
    if not isinstance(data, (bytes, bytearray, memoryview)):  # a tuple is faster than a union
        raise WireError(f"payload: expected bytes, got {type(data).__name__}", kind="bad_type")
    if len(data) > MAX_PAYLOAD_BYTES:
        raise WireError(f"payload: {len(data)} bytes > {MAX_PAYLOAD_BYTES}", kind="too_large")
    try:
        body = msgpack.unpackb(data, raw=False, strict_map_key=True)
    except Exception as exc:  # msgpack raises many types for corrupt input
        raise WireError(
            f"payload: not msgpack ({type(exc).__name__})", kind="not_msgpack"
        ) from None
    if not isinstance(body, dict):
        raise WireError(
            f"payload: expected a msgpack map, got {type(body).__name__}", kind="bad_type"
        )
    version = body.get("v")
    if isinstance(version, bool) or version != WIRE_VERSION:
        raise WireError(f"v: expected wire version {WIRE_VERSION}, got {version!r}", kind="version")
    kind = body.get("kind")
    if expected_kind is not None and kind != expected_kind:
        raise WireError(f"kind: expected {expected_kind!r}, got {kind!r}", kind="wrong_kind")
    return body


class _Schema(NamedTuple):
    """A message type's field names, all and those without a default, in declaration order."""

    fields: tuple[str, ...]
    required: tuple[str, ...]

    @classmethod
    def of(cls, message_type: type) -> _Schema:
        fields = dataclasses.fields(message_type)
        return cls(
            tuple(field.name for field in fields),
            tuple(
                field.name
                for field in fields
                if field.default is dataclasses.MISSING
                and field.default_factory is dataclasses.MISSING
            ),
        )


def _from_body(cls: type, body: dict) -> Any:
    fields, required = _SCHEMAS[cls]
    try:
        for name in required:
            if name not in body:  # (checked first: the qualified name is only for the error)
                f.require(body, name, cls.KIND)
        return cls(**{name: body[name] for name in fields if name in body})
    except WireError:
        raise
    except InputError as exc:
        raise WireError(str(exc), kind=exc.kind) from None


def decode_message(data: bytes | bytearray | memoryview) -> _Message:
    """Parse any message of the contract, dispatching on its ``kind``; raises :class:`WireError`."""
    body = _open(data, None)
    kind = body.get("kind")
    if not isinstance(kind, str) or kind not in MESSAGE_TYPES:
        raise WireError(
            f"kind: expected one of {sorted(MESSAGE_TYPES)}, got {kind!r}", kind="wrong_kind"
        )
    return _from_body(MESSAGE_TYPES[kind], body)


def _robot(value: Any, name: str) -> int:
    return f.integer(value, name, maximum=MAX_ROBOT_ID)


def _robots(value: Any, name: str, **shape: int) -> np.ndarray:
    return f.int_array(value, name, maximum=MAX_ROBOT_ID, **shape)


_POSE_FLOATS = ("x_m", "y_m", "theta_rad")


def _poses(message: Any, optional: tuple[str, ...] = ()) -> None:
    """Validate the ``ids, x_m, y_m, theta_rad`` columns shared by truth and pose frames.

    Also the ``optional`` float columns of the message that are not ``None``.

    The float columns are views of one read-only array (one allocation for all of them).
    """
    kind = message.KIND
    ids = f.int_list(message.ids, f"{kind}.ids", maximum=MAX_ROBOT_ID)
    n = len(ids)
    if len(set(ids)) != n:
        raise InputError(f"{kind}.ids: robot ids must be unique", kind="bad_value")
    # Loops, not comprehensions: on the hot path of every frame their closures would cost.
    floats: list[float] = []
    for name in _POSE_FLOATS:
        floats += f.float_list(getattr(message, name), f"{kind}.{name}", length=n)
    present = []
    for name in optional:
        column = getattr(message, name)
        if column is not None:
            present.append(name)
            floats += f.float_list(column, f"{kind}.{name}", length=n)
    columns = frozen_array(floats, np.float64)
    _set(message, "ids", frozen_array(ids, np.int64))
    _set(message, "x_m", columns[:n])
    _set(message, "y_m", columns[n : 2 * n])
    _set(message, "theta_rad", columns[2 * n : 3 * n])
    for index, name in enumerate(present, start=3):
        _set(message, name, columns[index * n : (index + 1) * n])


class _PoseColumns:
    """Accessors for messages carrying the ``ids, x_m, y_m, theta_rad`` columns."""

    ids: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray

    @property
    def xy_m(self) -> np.ndarray:
        """Positions, shape (n, 2), metres."""
        return np.column_stack([self.x_m, self.y_m])

    def __len__(self) -> int:
        return len(self.ids)


@dataclasses.dataclass(frozen=True, eq=False)
class TruthFrame(_PoseColumns, _Message):
    """World ground truth of every robot at one instant (read only by the tracker).

    Parameters
    ----------
    stamp_s : float
        Simulation time of the state, seconds.
    seq : int
        Frame sequence number, >= 0, increasing by one per frame.
    radius_m : float
        Radius of the (disc) robots, metres, > 0.
    ids : array_like of int, shape (n,)
        Robot ids, unique, in ``[0, MAX_ROBOT_ID]``.
    x_m, y_m : array_like of float, shape (n,)
        Positions, metres.
    theta_rad : array_like of float, shape (n,)
        Headings, radians, counter-clockwise from the world x axis.
    sensor_theta_rad : array_like of float, shape (n,), or None
        Actual orientation of each robot's sensor, radians, counter-clockwise from the
        world x axis; ``None`` (absent on the wire): unknown.
    """

    KIND: ClassVar[str] = "truth"
    stamp_s: float
    seq: int
    radius_m: float
    ids: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    theta_rad: np.ndarray
    sensor_theta_rad: np.ndarray | None = None

    def __post_init__(self) -> None:
        _set(self, "stamp_s", f.number(self.stamp_s, "truth.stamp_s"))
        _set(self, "seq", f.integer(self.seq, "truth.seq"))
        _set(self, "radius_m", f.number(self.radius_m, "truth.radius_m", positive=True))
        _poses(self, ("sensor_theta_rad",))


@dataclasses.dataclass(frozen=True, eq=False)
class PoseFrame(_PoseColumns, _Message):
    """Tracker-measured poses of the robots detected in one tile in one camera frame.

    Published for every tile every frame; an empty frame means "nobody seen here".

    Parameters
    ----------
    stamp_s : float
        Exposure time of the camera frame, simulation seconds (not the publish time).
    seq : int
        Camera frame number, >= 0; the same for all tiles of a frame.
    tile : tuple of int, (tx, ty)
        Tile indices, >= 0 (see :class:`~anicov.wire.tiles.TileGrid`).
    ids : array_like of int, shape (n,)
        Ids of the robots detected in the tile, unique.
    x_m, y_m : array_like of float, shape (n,)
        Measured positions, metres.
    theta_rad : array_like of float, shape (n,)
        Measured headings, radians.
    """

    KIND: ClassVar[str] = "poses"
    stamp_s: float
    seq: int
    tile: tuple[int, int]
    ids: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    theta_rad: np.ndarray

    def __post_init__(self) -> None:
        _set(self, "stamp_s", f.number(self.stamp_s, "poses.stamp_s"))
        _set(self, "seq", f.integer(self.seq, "poses.seq"))
        tx, ty = f.int_list(self.tile, "poses.tile", maximum=MAX_TILE_INDEX, length=2)
        _set(self, "tile", (tx, ty))
        _poses(self)


@dataclasses.dataclass(frozen=True, eq=False)
class Command(_Message):
    """Velocity command from agent ``robot`` to the world, optionally with a sensor set point.

    Exactly the pair of velocity fields of ``law`` is set: ``vx_m_s, vy_m_s`` for
    ``"single_integrator"`` (eq. 5), ``v_m_s, omega_rad_s`` for ``"unicycle"`` (eq. 23).
    ``sensor_theta_rad`` is allowed with both laws.

    Parameters
    ----------
    robot : int
        Id of the commanded robot, in ``[0, MAX_ROBOT_ID]``.
    seq : int
        Command sequence number of this agent, >= 0, increasing.
    stamp_s : float
        Simulation time at which the command was computed (the agent's estimate), seconds.
    pose_stamp_s : float
        ``stamp_s`` of the pose frame the command was computed from, seconds.
    law : str
        ``"single_integrator"`` or ``"unicycle"``.
    vx_m_s, vy_m_s : float or None
        World-frame velocity, metres per second: required with law
        ``"single_integrator"``, absent with ``"unicycle"``.
    v_m_s : float or None
        Forward speed, metres per second: required with law ``"unicycle"``, absent with
        ``"single_integrator"``.
    omega_rad_s : float or None
        Turn rate, radians per second, counter-clockwise: required with law
        ``"unicycle"``, absent with ``"single_integrator"``.
    sensor_theta_rad : float or None
        Set point of the robot's sensor mount (a turret), radians, counter-clockwise from
        the world x axis; ``None``: no mount command. The world counts one for a robot
        without a turret as dropped (``no_turret``) and still applies the velocity.
    """

    KIND: ClassVar[str] = "cmd"
    robot: int
    seq: int
    stamp_s: float
    pose_stamp_s: float
    law: str
    vx_m_s: float | None = None
    vy_m_s: float | None = None
    v_m_s: float | None = None
    omega_rad_s: float | None = None
    sensor_theta_rad: float | None = None

    def __post_init__(self) -> None:
        _set(self, "robot", _robot(self.robot, "cmd.robot"))
        _set(self, "seq", f.integer(self.seq, "cmd.seq"))
        _set(self, "stamp_s", f.number(self.stamp_s, "cmd.stamp_s"))
        _set(self, "pose_stamp_s", f.number(self.pose_stamp_s, "cmd.pose_stamp_s"))
        _set(self, "law", f.text(self.law, "cmd.law", choices=LAWS))
        used, unused = _COMMAND_PAIRS[self.law]
        for name in used:
            value = getattr(self, name)
            if value is None:
                raise InputError(f"cmd.{name}: required by law {self.law!r}", kind="missing_field")
            _set(self, name, f.number(value, f"cmd.{name}"))
        for name in unused:
            if getattr(self, name) is not None:
                raise InputError(f"cmd.{name}: not allowed with law {self.law!r}", kind="bad_value")
        if self.sensor_theta_rad is not None:
            _set(self, "sensor_theta_rad", f.number(self.sensor_theta_rad, "cmd.sensor_theta_rad"))

    @property
    def controls(self) -> tuple[float, float]:
        """``(vx_m_s, vy_m_s)`` or ``(v_m_s, omega_rad_s)``, according to ``law``."""
        first, second = _COMMAND_PAIRS[self.law][0]
        return getattr(self, first), getattr(self, second)

    @classmethod
    def of_controls(
        cls,
        law: str,
        controls: tuple[float, float],
        **fields,
    ) -> Command:
        """The command of ``law`` whose :attr:`controls` are ``controls``; ``fields``: the rest."""
        # an unknown law takes any pair: the validator refuses it by name
        pair = _COMMAND_PAIRS.get(law, _COMMAND_PAIRS[LAW_SINGLE_INTEGRATOR])[0]
        return cls(law=law, **dict(zip(pair, controls, strict=True)), **fields)


_COMMAND_PAIRS = {
    LAW_SINGLE_INTEGRATOR: (("vx_m_s", "vy_m_s"), ("v_m_s", "omega_rad_s")),
    LAW_UNICYCLE: (("v_m_s", "omega_rad_s"), ("vx_m_s", "vy_m_s")),
}


@dataclasses.dataclass(frozen=True, eq=False)
class SensorState(_Message):
    """Agent ``robot``'s own elliptic sensor (eq. 2) and how it is mounted.

    The camera cannot see where a sensor points, so each agent publishes its own, on the
    key of the tile it is in (:func:`~anicov.wire.keys.sensor_key`).

    Parameters
    ----------
    robot : int
        Id of the robot carrying the sensor, in ``[0, MAX_ROBOT_ID]``.
    seq : int
        Sensor-state sequence number of this agent, >= 0, increasing.
    stamp_s : float
        Simulation time of the state (the agent's estimate), seconds.
    a, b : float
        Axes of the ellipse along the sensor's own x and y, metres, > 0.
    c : float
        Scale of the sensing performance on a level set, dimensionless, > 0.
    theta_rad : float
        Orientation of the sensor, radians, counter-clockwise from the world x axis. An
        orientation is an axis: ``theta_rad`` and ``theta_rad + pi`` are the same sensor.
    mount : str
        ``"world"`` (fixed in the world frame), ``"turret"`` (actuated) or ``"body"``
        (turns with the robot).
    consensus : array_like of float, shape (2,), or None
        The agent's doubled-angle orientation-consensus state; ``None`` when the agent
        does not run the consensus.
    """

    KIND: ClassVar[str] = "sensor"
    robot: int
    seq: int
    stamp_s: float
    a: float
    b: float
    c: float
    theta_rad: float
    mount: str
    consensus: np.ndarray | None = None

    def __post_init__(self) -> None:
        _set(self, "robot", _robot(self.robot, "sensor.robot"))
        _set(self, "seq", f.integer(self.seq, "sensor.seq"))
        _set(self, "stamp_s", f.number(self.stamp_s, "sensor.stamp_s"))
        for name in ("a", "b", "c"):
            _set(self, name, f.number(getattr(self, name), f"sensor.{name}", positive=True))
        _set(self, "theta_rad", f.number(self.theta_rad, "sensor.theta_rad"))
        _set(self, "mount", f.text(self.mount, "sensor.mount", choices=MOUNTS))
        if self.consensus is not None:
            _set(self, "consensus", f.float_array(self.consensus, "sensor.consensus", length=2))

    def to_sensor(self) -> Sensor:
        """The sensor as geometry sees it: ``Sensor(a, b, c, theta_rad)``."""
        return Sensor(self.a, self.b, self.c, self.theta_rad)


@dataclasses.dataclass(frozen=True, eq=False)
class Status(_Message):
    """Agent status, for monitoring and the recording.

    Parameters
    ----------
    robot, seq : int
        Agent's robot id and status sequence number (>= 0).
    stamp_s : float
        Simulation time of the pose the status describes, seconds.
    position, centroid : array_like of float, shape (2,)
        Robot position and its cell's centroid, metres.
    mass : float
        Mass of the cell (integral of the density over it), >= 0.
    cost : float
        The agent's term of the coverage cost H.
    cell : array_like of float, shape (k, 2)
        Cell polygon vertices, metres (k = 0 when unknown).
    neighbours : array_like of int, shape (m,)
        Ids of the Voronoi neighbours.
    certified : bool
        Whether the cell is certified complete (all possible neighbours were seen).
    converged : bool
        Whether the agent considers itself at its centroid.
    stale : bool
        Whether the agent's pose information is older than its staleness limit.
    drops : dict of str to int
        The agent's drop counts by kind.
    rate_hz : float
        Achieved control rate, hertz, >= 0.
    rx_messages, rx_bytes : dict of str to int, optional
        Inbound samples and their payload bytes received by the agent so far (cumulative),
        by channel (``"poses"``, ``"alive"``); empty (every channel 0) by default, so a
        payload without them still decodes.
    density_stale : bool or None
        Whether the agent's density (from ``anicov/{swarm}/density``) is stale: none
        received yet, or none for its ``density_timeout_s``; it then keeps extrapolating
        the newest it has. ``None`` (absent on the wire): the agent's density is static
        (its config's), so it reads no density messages.
    density_stamp_s : float or None
        ``stamp_s`` of the density message the agent extrapolates from, simulation
        seconds; ``None`` with a static density or before the first message.
    """

    KIND: ClassVar[str] = "status"
    robot: int
    seq: int
    stamp_s: float
    position: np.ndarray
    centroid: np.ndarray
    mass: float
    cost: float
    cell: np.ndarray
    neighbours: np.ndarray
    certified: bool
    converged: bool
    stale: bool
    drops: dict[str, int]
    rate_hz: float
    rx_messages: dict[str, int] = dataclasses.field(default_factory=dict)
    rx_bytes: dict[str, int] = dataclasses.field(default_factory=dict)
    density_stale: bool | None = None
    density_stamp_s: float | None = None

    def __post_init__(self) -> None:
        _set(self, "robot", _robot(self.robot, "status.robot"))
        _set(self, "seq", f.integer(self.seq, "status.seq"))
        _set(self, "stamp_s", f.number(self.stamp_s, "status.stamp_s"))
        for name in ("position", "centroid"):
            _set(self, name, f.float_array(getattr(self, name), f"status.{name}", length=2))
        _set(self, "mass", f.number(self.mass, "status.mass", minimum=0.0))
        _set(self, "cost", f.number(self.cost, "status.cost"))
        _set(self, "cell", f.float_array(self.cell, "status.cell", columns=2))
        _set(self, "neighbours", _robots(self.neighbours, "status.neighbours"))
        for name in ("certified", "converged", "stale"):
            _set(self, name, f.boolean(getattr(self, name), f"status.{name}"))
        _set(self, "drops", f.counts(self.drops, "status.drops"))
        _set(self, "rate_hz", f.number(self.rate_hz, "status.rate_hz", minimum=0.0))
        for name in ("rx_messages", "rx_bytes"):
            _set(self, name, f.counts(getattr(self, name), f"status.{name}"))
        if self.density_stale is not None:
            _set(self, "density_stale", f.boolean(self.density_stale, "status.density_stale"))
        if self.density_stamp_s is not None:
            _set(self, "density_stamp_s", f.number(self.density_stamp_s, "status.density_stamp_s"))


@dataclasses.dataclass(frozen=True, eq=False)
class Event(_Message):
    """A launcher or fault event (kill, restart, partition, ...), for the recording.

    Parameters
    ----------
    stamp_s : float
        Time of the event, seconds (simulation time when known).
    name : str
        Event name, e.g. ``"kill"``, 1 to 64 characters.
    robot : int or None
        Robot concerned, if any.
    detail : str
        Free text.
    """

    KIND: ClassVar[str] = "event"
    stamp_s: float
    name: str
    robot: int | None = None
    detail: str = ""

    def __post_init__(self) -> None:
        _set(self, "stamp_s", f.number(self.stamp_s, "event.stamp_s"))
        _set(self, "name", f.text(self.name, "event.name", max_length=64))
        if not self.name:
            raise InputError("event.name: must not be empty", kind="bad_value")
        if self.robot is not None:
            _set(self, "robot", _robot(self.robot, "event.robot"))
        _set(self, "detail", f.text(self.detail, "event.detail", max_length=65536))


@dataclasses.dataclass(frozen=True, eq=False)
class WorldStatus(_Message):
    """The world simulator's health, published at a low rate.

    Parameters
    ----------
    stamp_s : float
        Simulation time, seconds.
    seq : int
        Status sequence number, >= 0.
    halted : array_like of int, shape (h,)
        Robots currently halted (no command, or the last one older than the timeout).
    collisions : array_like of int, shape (m, 2)
        Pairs of robot ids whose discs overlapped at some step since the last status.
    drops : dict of str to int
        Commands dropped so far, by kind.
    counters : dict of str to int
        Running counters, e.g. ``"steps"``, ``"commands"``, ``"late_ticks"``.
    """

    KIND: ClassVar[str] = "world_status"
    stamp_s: float
    seq: int
    halted: np.ndarray
    collisions: np.ndarray
    drops: dict[str, int]
    counters: dict[str, int]

    def __post_init__(self) -> None:
        _set(self, "stamp_s", f.number(self.stamp_s, "world_status.stamp_s"))
        _set(self, "seq", f.integer(self.seq, "world_status.seq"))
        _set(self, "halted", _robots(self.halted, "world_status.halted"))
        _set(self, "collisions", _robots(self.collisions, "world_status.collisions", columns=2))
        _set(self, "drops", f.counts(self.drops, "world_status.drops"))
        _set(self, "counters", f.counts(self.counters, "world_status.counters"))


@dataclasses.dataclass(frozen=True, eq=False)
class DensityFrame(_Message):
    """The density phi at one instant with its rates: the density process's state.

    A Gaussian mixture ``phi(q) = base + sum_k w_k exp(-1/2 (q - mu_k)^T S_k^-1 (q -
    mu_k))`` at ``stamp_s`` with each mean's velocity and each weight's rate there
    (:class:`~anicov.geometry.density.DensityState`): a reader extrapolates it to its own
    time to first order (``state.extrapolated(t_s)``), so a late message costs accuracy,
    not safety. Each frame is the whole state; the newest supersedes the others. Checked
    whole on decoding: ``phi`` is a valid density (``state``).

    Parameters
    ----------
    seq : int
        Frame number of this density process, >= 0, increasing by one per frame; a
        restarted process counts from 0 again (and announces it with ``jump``).
    stamp_s : float
        The reference time the parameters hold at, simulation seconds (the world's).
    jump : bool
        Whether this state does not continue the previous one (the process started, the
        world restarted, a target appeared): a reader drops its old state at once.
    base : float
        Uniform floor of phi, >= 0, density units.
    weight : array_like of float, shape (K,)
        Peak height of each component, >= 0, density units; ``K <=
        MAX_DENSITY_COMPONENTS`` (64). ``base > 0`` or some weight > 0.
    mean : array_like of float, shape (K, 2)
        Each component's mean, metres.
    cov : array_like of float, shape (K, 3)
        Each component's covariance as ``[s_xx, s_xy, s_yy]``, square metres, positive
        definite (``s_xx > 0``, ``s_xx s_yy - s_xy^2 > 0``).
    velocity_m_s : array_like of float, shape (K, 2)
        ``d mu_k / dt``, metres per second.
    weight_rate_per_s : array_like of float, shape (K,)
        ``d w_k / dt``, density units per second.
    """

    KIND: ClassVar[str] = "density"
    seq: int
    stamp_s: float
    jump: bool
    base: float
    weight: np.ndarray
    mean: np.ndarray
    cov: np.ndarray
    velocity_m_s: np.ndarray
    weight_rate_per_s: np.ndarray

    def __post_init__(self) -> None:
        _set(self, "seq", f.integer(self.seq, "density.seq"))
        _set(self, "stamp_s", f.number(self.stamp_s, "density.stamp_s"))
        _set(self, "jump", f.boolean(self.jump, "density.jump"))
        _set(self, "base", f.number(self.base, "density.base", minimum=0.0))
        size = len(self.weight) if isinstance(self.weight, (list, tuple, np.ndarray)) else 0
        if size > MAX_DENSITY_COMPONENTS:
            raise InputError(
                f"density.weight: expected at most {MAX_DENSITY_COMPONENTS} components, got {size}",
                kind="bad_shape",
            )
        weight = f.float_array(self.weight, "density.weight")
        count = len(weight)
        if weight.size and weight.min() < 0:
            raise InputError("density.weight: expected numbers >= 0", kind="bad_value")
        _set(self, "weight", weight)
        for name, columns in (("mean", 2), ("cov", 3), ("velocity_m_s", 2)):
            value = f.float_array(getattr(self, name), f"density.{name}", columns=columns)
            if len(value) != count:
                raise InputError(
                    f"density.{name}: expected {count} rows (one per weight), got {len(value)}",
                    kind="bad_shape",
                )
            _set(self, name, value)
        _set(
            self,
            "weight_rate_per_s",
            f.float_array(self.weight_rate_per_s, "density.weight_rate_per_s", length=count),
        )
        _set(self, "_state", self._checked_state())

    def _checked_state(self) -> DensityState:
        """The fields as a :class:`DensityState`; :class:`InputError` if phi is not a density."""
        bumps = []
        for k, (weight, mean, (sxx, sxy, syy)) in enumerate(
            zip(self.weight.tolist(), self.mean.tolist(), self.cov.tolist(), strict=True)
        ):
            if not (sxx > 0 and sxx * syy - sxy * sxy > 0):
                raise InputError(
                    f"density.cov[{k}]: expected a positive definite [s_xx, s_xy, s_yy], got "
                    f"{[sxx, sxy, syy]}",
                    kind="bad_value",
                )
            try:
                bumps.append(GaussianBump(weight, tuple(mean), ((sxx, sxy), (sxy, syy))))
            except ValueError as exc:  # (a determinant that rounds to 0 differently)
                raise InputError(f"density.cov[{k}]: {exc}", kind="bad_value") from None
        if self.base == 0 and not any(b.weight > 0 for b in bumps):
            raise InputError(
                "density.weight: base is 0 and every weight is 0, so phi would be 0 everywhere",
                kind="bad_value",
            )
        return DensityState(
            GaussianMixture(self.base, tuple(bumps)),
            self.velocity_m_s,
            self.weight_rate_per_s,
            self.stamp_s,
        )

    @property
    def state(self) -> DensityState:
        """The density at ``stamp_s`` with its rates, as geometry sees it."""
        return self._state

    @classmethod
    def from_state(cls, state: DensityState, seq: int, jump: bool = False) -> DensityFrame:
        """The frame of ``state`` (its ``time_s`` becomes ``stamp_s``)."""
        bumps = state.mixture.bumps
        return cls(
            seq=seq,
            stamp_s=state.time_s,
            jump=jump,
            base=state.mixture.base,
            weight=[b.weight for b in bumps],
            mean=[list(b.mean) for b in bumps],
            cov=[[b.cov[0][0], b.cov[0][1], b.cov[1][1]] for b in bumps],
            velocity_m_s=state.velocities_m_s,
            weight_rate_per_s=state.weight_rates_per_s,
        )


MESSAGE_TYPES: dict[str, type] = {
    cls.KIND: cls
    for cls in (
        TruthFrame,
        PoseFrame,
        Command,
        SensorState,
        Status,
        Event,
        WorldStatus,
        DensityFrame,
    )
}
_SCHEMAS: dict[type, _Schema] = {cls: _Schema.of(cls) for cls in MESSAGE_TYPES.values()}


# -- the typed pass of decoding (see the module docstring) ----------------------------------

_RobotId = Annotated[int, msgspec.Meta(ge=0, le=MAX_ROBOT_ID)]
_TileIndex = Annotated[int, msgspec.Meta(ge=0, le=MAX_TILE_INDEX)]
_Count = Annotated[int, msgspec.Meta(ge=0, le=2**63 - 1)]
_Counts = dict[Annotated[str, msgspec.Meta(max_length=64)], _Count]
_Mount = Literal["world", "turret", "body"]
_Pair = Annotated[list[float], msgspec.Meta(min_length=2, max_length=2)]


class _PoseWire(msgspec.Struct):
    v: Literal[2]
    kind: Literal["poses"]
    stamp_s: float
    seq: _Count
    tile: tuple[_TileIndex, _TileIndex]
    ids: list[_RobotId]
    x_m: list[float]
    y_m: list[float]
    theta_rad: list[float]


class _SensorWire(msgspec.Struct):
    v: Literal[2]
    kind: Literal["sensor"]
    robot: _RobotId
    seq: _Count
    stamp_s: float
    a: Annotated[float, msgspec.Meta(gt=0)]
    b: Annotated[float, msgspec.Meta(gt=0)]
    c: Annotated[float, msgspec.Meta(gt=0)]
    theta_rad: float
    mount: _Mount
    consensus: _Pair | None = None


class _StatusWire(msgspec.Struct):
    v: Literal[2]
    kind: Literal["status"]
    robot: _RobotId
    seq: _Count
    stamp_s: float
    position: _Pair
    centroid: _Pair
    mass: Annotated[float, msgspec.Meta(ge=0)]
    cost: float
    cell: list[tuple[float, float]]
    neighbours: list[_RobotId]
    certified: bool
    converged: bool
    stale: bool
    drops: _Counts
    rate_hz: Annotated[float, msgspec.Meta(ge=0)]
    rx_messages: _Counts = {}
    rx_bytes: _Counts = {}
    density_stale: bool | None = None
    density_stamp_s: float | None = None


def _finite(values: list[float]) -> bool:
    """Whether every float of ``values`` is finite; may say no for finite ones too.

    A sum is finite only if every term is (a sum that overflows also says no: the general
    way then decides).
    """
    return math.isfinite(sum(values))


def _built(cls: type, fields: dict) -> Any:
    """A message of type ``cls`` holding ``fields`` (already valid): no checks run."""
    message = object.__new__(cls)
    message.__dict__.update(fields)
    return message


def _pose_frame(wire: _PoseWire) -> PoseFrame | None:
    ids = wire.ids
    n = len(ids)
    floats = wire.x_m + wire.y_m + wire.theta_rad
    if (
        len(wire.x_m) != n
        or len(wire.y_m) != n
        or len(wire.theta_rad) != n
        or len(set(ids)) != n
        or not _finite(floats)
        or not math.isfinite(wire.stamp_s)
    ):
        return None
    columns = frozen_array(floats, np.float64)
    return _built(
        PoseFrame,
        {
            "stamp_s": wire.stamp_s,
            "seq": wire.seq,
            "tile": wire.tile,
            "ids": frozen_array(ids, np.int64),
            "x_m": columns[:n],
            "y_m": columns[n : 2 * n],
            "theta_rad": columns[2 * n :],
        },
    )


def _sensor_state(wire: _SensorWire) -> SensorState | None:
    consensus = wire.consensus
    scalars = [wire.stamp_s, wire.a, wire.b, wire.c, wire.theta_rad, *(consensus or ())]
    if not _finite(scalars):
        return None
    return _built(
        SensorState,
        {
            "robot": wire.robot,
            "seq": wire.seq,
            "stamp_s": wire.stamp_s,
            "a": wire.a,
            "b": wire.b,
            "c": wire.c,
            "theta_rad": wire.theta_rad,
            "mount": wire.mount,
            "consensus": None if consensus is None else frozen_array(consensus, np.float64),
        },
    )


def _status(wire: _StatusWire) -> Status | None:
    cell: list[float] = []
    for row in wire.cell:
        cell += row
    scalars = [wire.stamp_s, wire.mass, wire.cost, wire.rate_hz, *wire.position, *wire.centroid]
    if wire.density_stamp_s is not None:
        scalars.append(wire.density_stamp_s)
    if not (_finite(scalars) and _finite(cell)):
        return None
    return _built(
        Status,
        {
            "robot": wire.robot,
            "seq": wire.seq,
            "stamp_s": wire.stamp_s,
            "position": frozen_array(wire.position, np.float64),
            "centroid": frozen_array(wire.centroid, np.float64),
            "mass": wire.mass,
            "cost": wire.cost,
            "cell": frozen_array(cell, np.float64, 2),
            "neighbours": frozen_array(wire.neighbours, np.int64),
            "certified": wire.certified,
            "converged": wire.converged,
            "stale": wire.stale,
            "drops": wire.drops,
            "rate_hz": wire.rate_hz,
            "rx_messages": wire.rx_messages,
            "rx_bytes": wire.rx_bytes,
            "density_stale": wire.density_stale,
            "density_stamp_s": wire.density_stamp_s,
        },
    )


class _TypedDecoder:
    """The typed pass for one message type: a message, or None to go the general way.

    Parameters
    ----------
    wire : type
        The ``msgspec.Struct`` of the message's wire fields, with their types and bounds.
    build : callable
        ``build(struct)``: the message from a decoded struct after the checks msgspec
        cannot make, or None if one fails.
    """

    def __init__(self, wire: type, build: Callable[[Any], Any]) -> None:
        self._decode = msgspec.msgpack.Decoder(wire).decode
        self._build = build

    def decode(self, data: Any) -> Any:
        """The message of ``data``, or None (not bytes, too large, or not accepted here)."""
        if type(data) is not bytes or len(data) > MAX_PAYLOAD_BYTES:
            return None
        try:
            wire = self._decode(data)
        except (msgspec.DecodeError, msgspec.ValidationError):
            return None
        return self._build(wire)


_TYPED: dict[type, _TypedDecoder] = {
    PoseFrame: _TypedDecoder(_PoseWire, _pose_frame),
    SensorState: _TypedDecoder(_SensorWire, _sensor_state),
    Status: _TypedDecoder(_StatusWire, _status),
}
