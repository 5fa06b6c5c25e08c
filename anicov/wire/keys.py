"""Key expressions of the wire contract (the list is in ``docs/wire.md``).

Every key starts with ``anicov/{swarm}/``; the swarm (run) name is one key chunk of
letters, digits, ``_``, ``-`` and ``.`` (so never ``*``, ``$``, ``/``, ``?``, ``#`` or empty).
"""

from __future__ import annotations

import re

from anicov.wire.messages import MAX_ROBOT_ID, MAX_TILE_INDEX, WireError

PREFIX = "anicov"
_SWARM = re.compile(r"[A-Za-z0-9_.\-]{1,64}")


def validate_swarm(swarm: str) -> str:
    """``swarm`` if it is a valid swarm name, else ``ValueError`` saying what is allowed."""
    if not isinstance(swarm, str) or not _SWARM.fullmatch(swarm):
        raise ValueError(
            f"swarm: expected 1-64 characters from [A-Za-z0-9_.-] (no '*', '$', '/', '?', "
            f"'#'), got {swarm!r}"
        )
    return swarm


def _key(swarm: str, *chunks: object) -> str:
    return "/".join((PREFIX, validate_swarm(swarm), *map(str, chunks)))


def _index(value: int, name: str, maximum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= maximum:
        raise ValueError(f"{name}: expected an integer in [0, {maximum}], got {value!r}")
    return value


def truth_key(swarm: str) -> str:
    """``anicov/{swarm}/truth``: :class:`TruthFrame` from the world (read by the tracker)."""
    return _key(swarm, "truth")


def pose_key(swarm: str, tx: int, ty: int) -> str:
    """``anicov/{swarm}/poses/{tx}/{ty}``: :class:`PoseFrame` of one tile."""
    return _key(swarm, "poses", _index(tx, "tx", MAX_TILE_INDEX), _index(ty, "ty", MAX_TILE_INDEX))


def pose_wildcard(swarm: str) -> str:
    """``anicov/{swarm}/poses/*/*``: the pose frames of every tile."""
    return _key(swarm, "poses", "*", "*")


def sensor_key(swarm: str, tx: int, ty: int, robot: int) -> str:
    """``anicov/{swarm}/sensor/{tx}/{ty}/{robot}``: :class:`SensorState` of agent ``robot``.

    Published on the tile ``(tx, ty)`` of the robot's current position.
    """
    return _key(
        swarm,
        "sensor",
        _index(tx, "tx", MAX_TILE_INDEX),
        _index(ty, "ty", MAX_TILE_INDEX),
        _index(robot, "robot", MAX_ROBOT_ID),
    )


def sensor_tile_wildcard(swarm: str, tx: int, ty: int) -> str:
    """``anicov/{swarm}/sensor/{tx}/{ty}/*``: the sensor states of the robots in one tile."""
    return _key(
        swarm, "sensor", _index(tx, "tx", MAX_TILE_INDEX), _index(ty, "ty", MAX_TILE_INDEX), "*"
    )


def sensor_robot_wildcard(swarm: str, robot: int) -> str:
    """``anicov/{swarm}/sensor/*/*/{robot}``: robot ``robot``'s sensor state, in any tile."""
    return _key(swarm, "sensor", "*", "*", _index(robot, "robot", MAX_ROBOT_ID))


def sensor_wildcard(swarm: str) -> str:
    """``anicov/{swarm}/sensor/*/*/*``: the sensor states of every robot in every tile."""
    return _key(swarm, "sensor", "*", "*", "*")


def cmd_key(swarm: str, robot: int) -> str:
    """``anicov/{swarm}/cmd/{robot}``: :class:`Command` from agent ``robot`` to the world."""
    return _key(swarm, "cmd", _index(robot, "robot", MAX_ROBOT_ID))


def cmd_wildcard(swarm: str) -> str:
    """``anicov/{swarm}/cmd/*``: the commands of every agent."""
    return _key(swarm, "cmd", "*")


def status_key(swarm: str, robot: int) -> str:
    """``anicov/{swarm}/status/{robot}``: :class:`Status` of agent ``robot``."""
    return _key(swarm, "status", _index(robot, "robot", MAX_ROBOT_ID))


def status_wildcard(swarm: str) -> str:
    """``anicov/{swarm}/status/*``: the status of every agent."""
    return _key(swarm, "status", "*")


def alive_key(swarm: str, robot: int) -> str:
    """``anicov/{swarm}/alive/{robot}``: liveliness token of agent ``robot``."""
    return _key(swarm, "alive", _index(robot, "robot", MAX_ROBOT_ID))


def alive_wildcard(swarm: str) -> str:
    """``anicov/{swarm}/alive/*``: the liveliness tokens of every agent."""
    return _key(swarm, "alive", "*")


_PROCESS = re.compile(r"[a-z][a-z0-9_-]{0,63}")


def ready_key(swarm: str, process: str) -> str:
    """``anicov/{swarm}/ready/{process}``: the token a process holds once it is ready.

    The recorder, the tracker, the density process and the live view declare it when
    their publishers and subscriptions are in place and hold it for their life: the
    launcher starts the next stage on it, not on a log line.
    """
    if not isinstance(process, str) or not _PROCESS.fullmatch(process):
        raise ValueError(f"process: expected a name of [a-z0-9_-], got {process!r}")
    return _key(swarm, "ready", process)


def ready_wildcard(swarm: str) -> str:
    """``anicov/{swarm}/ready/*``: every process's readiness token."""
    return _key(swarm, "ready", "*")


def process_of_ready_key(key: str, swarm: str) -> str:
    """The process of a readiness token's key; :class:`WireError` if it is not one."""
    prefix = _key(swarm, "ready", "")
    process = key.removeprefix(prefix) if key.startswith(prefix) else None
    if process is None or not _PROCESS.fullmatch(process):
        raise WireError(f"key {key!r}: not a readiness token of swarm {swarm!r}", "bad_key")
    return process


_SESSION = re.compile(r"[0-9a-f]{1,32}")


def claim_key(swarm: str, robot: int, session: str) -> str:
    """``anicov/{swarm}/claim/{robot}/{session}``: a claim token for robot id ``robot``.

    The liveliness token of a process that starts as agent ``robot``, ``session`` its Zenoh
    session id (lowercase hex): the duplicate-id check (``agents.node.claim_robot``).
    """
    if not isinstance(session, str) or not _SESSION.fullmatch(session):
        raise ValueError(f"session: expected 1-32 lowercase hex digits, got {session!r}")
    return _key(swarm, "claim", _index(robot, "robot", MAX_ROBOT_ID), session)


def claim_wildcard(swarm: str, robot: int) -> str:
    """``anicov/{swarm}/claim/{robot}/*``: the claims of every process starting as ``robot``."""
    return _key(swarm, "claim", _index(robot, "robot", MAX_ROBOT_ID), "*")


def session_of_claim(key: str, swarm: str, robot: int) -> str:
    """The session id in a ``claim_key(swarm, robot, session)`` key.

    :class:`WireError` of kind ``"bad_key"`` for any other key.
    """
    robot_chunk, session = _chunks(key, swarm, "claim", 2)
    if robot_chunk != str(robot) or not _SESSION.fullmatch(session):
        raise WireError(f"key {key!r}: not a claim of robot {robot}", kind="bad_key")
    return session


def event_key(swarm: str) -> str:
    """``anicov/{swarm}/event``: :class:`Event` from the launcher (faults, lifecycle)."""
    return _key(swarm, "event")


def density_key(swarm: str) -> str:
    """``anicov/{swarm}/density``: :class:`DensityFrame` from the density process."""
    return _key(swarm, "density")


def world_status_key(swarm: str) -> str:
    """``anicov/{swarm}/world/status``: :class:`WorldStatus` from the world."""
    return _key(swarm, "world", "status")


def _chunks(key: str, swarm: str, channel: str, count: int) -> list[str]:
    parts = str(key).split("/")
    if len(parts) != 3 + count or parts[:3] != [PREFIX, swarm, channel]:
        raise WireError(f"key {key!r}: expected {PREFIX}/{swarm}/{channel}/...", kind="bad_key")
    return parts[3:]


def _parse_index(chunk: str, key: str, maximum: int) -> int:
    if not chunk.isdigit() or not chunk.isascii() or int(chunk) > maximum:
        raise WireError(f"key {key!r}: {chunk!r} is not an index in [0, {maximum}]", kind="bad_key")
    return int(chunk)


def robot_of_key(key: str, swarm: str, channel: str) -> int:
    """The robot id in a ``anicov/{swarm}/{channel}/{robot}`` key (``channel`` e.g. ``"cmd"``).

    Raises :class:`WireError` of kind ``"bad_key"`` for any other key.
    """
    (chunk,) = _chunks(key, swarm, channel, 1)
    return _parse_index(chunk, key, MAX_ROBOT_ID)


def tile_of_key(key: str, swarm: str) -> tuple[int, int]:
    """``(tx, ty)`` of a ``anicov/{swarm}/poses/{tx}/{ty}`` key; ``WireError`` otherwise."""
    tx, ty = _chunks(key, swarm, "poses", 2)
    return _parse_index(tx, key, MAX_TILE_INDEX), _parse_index(ty, key, MAX_TILE_INDEX)


def sensor_key_parts(key: str, swarm: str) -> tuple[int, int, int]:
    """``(tx, ty, robot)`` of a ``anicov/{swarm}/sensor/{tx}/{ty}/{robot}`` key.

    Raises :class:`WireError` of kind ``"bad_key"`` for any other key.
    """
    tx, ty, robot = _chunks(key, swarm, "sensor", 3)
    return (
        _parse_index(tx, key, MAX_TILE_INDEX),
        _parse_index(ty, key, MAX_TILE_INDEX),
        _parse_index(robot, key, MAX_ROBOT_ID),
    )
