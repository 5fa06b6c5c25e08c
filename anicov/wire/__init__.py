"""The wire contract between anicov processes: key expressions, messages, session config.

This docstring is the one documented place of the contract. Wire version: 2
(:data:`WIRE_VERSION`); a change to any key or schema below that breaks a reader bumps it.

Version 2 (from 1) adds each robot's own sensor: the :class:`SensorState` message on the
``sensor/{tx}/{ty}/{robot}`` keys, the optional ``Command.sensor_theta_rad`` (turret set
point) and the optional ``TruthFrame.sensor_theta_rad`` column. A version-1 reader drops
every version-2 payload as ``version`` (and the reverse).

Key expressions
---------------
``{swarm}`` is the swarm/run name, one key chunk of 1-64 characters from
``[A-Za-z0-9_.-]`` (:func:`validate_swarm`). Tiles and robots are decimal integers.

==========================================  ===============  =================  ==============
key                                         message          publisher          subscribers
==========================================  ===============  =================  ==============
``anicov/{swarm}/truth``                    TruthFrame       sim_world          tracker only
``anicov/{swarm}/poses/{tx}/{ty}``          PoseFrame        tracker            agents (nearby
                                                                                tiles), recorder
``anicov/{swarm}/sensor/{tx}/{ty}/{robot}`` SensorState      agent ``robot``    agents (nearby
                                                                                tiles), recorder
``anicov/{swarm}/cmd/{robot}``              Command          agent ``robot``    sim_world
``anicov/{swarm}/status/{robot}``           Status           agent ``robot``    launcher/recorder
``anicov/{swarm}/alive/{robot}``            (liveliness)     agent ``robot``    agents, launcher
``anicov/{swarm}/event``                    Event            launcher           recorder
``anicov/{swarm}/world/status``             WorldStatus      sim_world          launcher/recorder
==========================================  ===============  =================  ==============

Poses are spatially scoped: the region's bounding box is cut into square tiles of side
``tile_size_m`` (from the scenario) anchored at its lower-left corner,
``tx = floor((x - x0) / tile_size_m)`` clamped into the grid (:class:`TileGrid`). The
tracker publishes every tile every camera frame, empty ones included, so a subscriber can
tell "nobody there" from "nothing received". An agent subscribes to
:func:`tiles_within` its radius of interest only.

Sensor states are scoped by the same tiles, since the camera cannot see where a sensor
points: agent ``robot`` publishes its :class:`SensorState` on :func:`sensor_key` of the
tile of its current position (its own pose as the tracker reports it, on the same
:class:`TileGrid`), on every change of its sensor (any field but ``seq`` and ``stamp_s``)
and at least every ``sensor_period_s`` (the agent's setting, default 0.5 s), so a
subscriber that joins a tile (:func:`sensor_tile_wildcard`) learns the sensors there
within that period. A robot that moves to another tile publishes on that tile's key from
then on; a reader keeps the newest state per robot (not per key, by ``stamp_s`` then
``seq``), and forgets a robot whose liveliness token is gone. :func:`sensor_wildcard`
subscribes to every tile (recorder, view).
Every agent also serves its newest state to queries on its current key (a queryable), so
an agent that sees a robot whose sensor it lacks asks for it on
:func:`sensor_robot_wildcard` (``anicov/{swarm}/sensor/*/*/{robot}``) instead of waiting
for the next periodic publication.

``alive/{robot}`` is a Zenoh liveliness token (``session.liveliness().declare_token``);
a lost agent shows as a ``SampleKind.DELETE`` sample on a liveliness subscriber.

Messages
--------
Every payload is a msgpack map with ``"v": 2`` and ``"kind"``; unknown extra fields are
ignored (forward compatible within a version); ``None``-valued optional fields are
omitted. Arrays are msgpack lists. Times are seconds of simulation time, positions metres,
angles radians counter-clockwise from the world x axis. Robot ids are integers in
``[0, 2**31 - 1]``; ``seq`` counters are non-negative integers.

``TruthFrame`` (kind ``"truth"``): ``stamp_s`` float, ``seq`` int, ``radius_m`` float > 0,
``ids`` list[int] (unique), ``x_m``, ``y_m``, ``theta_rad`` list[float] of the same length,
and optional ``sensor_theta_rad`` list[float] of the same length (each robot's actual
sensor orientation; absent means unknown).

``PoseFrame`` (kind ``"poses"``): ``stamp_s`` float (camera exposure time), ``seq`` int
(camera frame number, the same for all tiles of a frame), ``tile`` [tx, ty], and the robots
detected in that tile as columns ``ids``, ``x_m``, ``y_m``, ``theta_rad`` like TruthFrame
(empty lists for an empty tile).

``Command`` (kind ``"cmd"``): ``robot`` int, ``seq`` int, ``stamp_s`` float,
``pose_stamp_s`` float (stamp of the PoseFrame it was computed from), ``law``
(``"single_integrator"`` | ``"unicycle"``) and, accordingly, ``vx_m_s``, ``vy_m_s`` float
or ``v_m_s``, ``omega_rad_s`` float (the other pair absent), and optional
``sensor_theta_rad`` float with either law (set point of the robot's sensor mount, a
turret, radians; absent means no mount command; the world counts one for a robot
without a turret as dropped, ``no_turret``, and still applies the velocity).

``SensorState`` (kind ``"sensor"``): ``robot``, ``seq`` int, ``stamp_s`` float, ``a``,
``b`` float > 0 (the ellipse's axes along the sensor's own x and y, metres), ``c``
float > 0 (dimensionless), ``theta_rad`` float (the sensor's orientation), ``mount``
(``"world"`` fixed in the world frame | ``"turret"`` actuated | ``"body"`` turning with
the robot), optional ``consensus`` [float, float] (the agent's doubled-angle
orientation-consensus state; absent when the agent runs no consensus). An orientation is
an axis: ``theta_rad`` and ``theta_rad + pi`` describe the same sensor.
:meth:`SensorState.to_sensor` gives the :class:`~anicov.geometry.Sensor`.

``Status`` (kind ``"status"``): ``robot``, ``seq`` int, ``stamp_s`` float, ``position``,
``centroid`` [x, y], ``mass`` float >= 0, ``cost`` float, ``cell`` list of [x, y],
``neighbours`` list[int], ``certified``, ``converged``, ``stale`` bool, ``drops``
map str -> int, ``rate_hz`` float >= 0, and optional ``rx_messages``, ``rx_bytes`` map
str -> int (inbound samples and payload bytes so far, by channel ``poses`` / ``alive``;
absent means none counted).

``Event`` (kind ``"event"``): ``stamp_s`` float, ``name`` str (1-64 chars, e.g.
``"kill"``), optional ``robot`` int, ``detail`` str (default ``""``).

``WorldStatus`` (kind ``"world_status"``): ``stamp_s`` float, ``seq`` int, ``halted``
list[int], ``collisions`` list of [id, id], ``drops`` and ``counters`` map str -> int.

Validation and drops
--------------------
``Type.decode(data)`` (and :func:`decode_message`) raise only :class:`WireError`, whose
``kind`` is one of ``not_msgpack``, ``too_large`` (over :data:`MAX_PAYLOAD_BYTES` = 1 MiB),
``version``, ``wrong_kind``, ``missing_field``, ``bad_type``, ``bad_shape``,
``not_finite``, ``bad_value``, ``bad_key`` and whose message names the field. Handlers
never raise on bad input: they count it in a :class:`DropCounter` (first drop of each kind
logged at WARNING) and drop it.

Session
-------
:func:`add_zenoh_arguments` gives every process ``--mode``, ``--connect``, ``--listen``,
``--config`` and ``--swarm``; :func:`make_config` builds the ``zenoh.Config`` with
multicast scouting disabled (explicit endpoints only).
"""

from anicov.wire.drops import DropCounter
from anicov.wire.keys import (
    alive_key,
    alive_wildcard,
    cmd_key,
    cmd_wildcard,
    event_key,
    pose_key,
    pose_wildcard,
    robot_of_key,
    sensor_key,
    sensor_key_parts,
    sensor_robot_wildcard,
    sensor_tile_wildcard,
    sensor_wildcard,
    status_key,
    status_wildcard,
    tile_of_key,
    truth_key,
    validate_swarm,
    world_status_key,
)
from anicov.wire.messages import (
    LAW_SINGLE_INTEGRATOR,
    LAW_UNICYCLE,
    LAWS,
    MAX_PAYLOAD_BYTES,
    MAX_ROBOT_ID,
    MESSAGE_TYPES,
    MOUNT_BODY,
    MOUNT_TURRET,
    MOUNT_WORLD,
    MOUNTS,
    WIRE_VERSION,
    Command,
    Event,
    PoseFrame,
    SensorState,
    Status,
    TruthFrame,
    WireError,
    WorldStatus,
    decode_message,
)
from anicov.wire.tiles import TileGrid, tiles_within

__all__ = [
    "LAWS",
    "LAW_SINGLE_INTEGRATOR",
    "LAW_UNICYCLE",
    "MAX_PAYLOAD_BYTES",
    "MAX_ROBOT_ID",
    "MESSAGE_TYPES",
    "MOUNTS",
    "MOUNT_BODY",
    "MOUNT_TURRET",
    "MOUNT_WORLD",
    "WIRE_VERSION",
    "Command",
    "DropCounter",
    "Event",
    "PoseFrame",
    "SensorState",
    "Status",
    "TileGrid",
    "TruthFrame",
    "WireError",
    "WorldStatus",
    "alive_key",
    "alive_wildcard",
    "cmd_key",
    "cmd_wildcard",
    "decode_message",
    "event_key",
    "pose_key",
    "pose_wildcard",
    "robot_of_key",
    "sensor_key",
    "sensor_key_parts",
    "sensor_tile_wildcard",
    "sensor_robot_wildcard",
    "sensor_wildcard",
    "status_key",
    "status_wildcard",
    "tile_of_key",
    "tiles_within",
    "truth_key",
    "validate_swarm",
    "world_status_key",
]
