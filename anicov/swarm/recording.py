"""The recording format (``run.mcap``) and its one reader.

What the recorder (:mod:`deploy.recorder`) writes and everything that reads a run back
(the report, the viewer's replay, the bench's audit) goes through here:

- one MCAP channel per key expression and message kind seen on it, message encoding
  :data:`ENCODING`, schema name = the wire message kind (``"poses"``, ``"status"``, ...;
  :data:`INVALID_KIND` for a payload that is not a wire message); payloads exactly as
  received;
- liveliness changes on their token's key as the msgpack map
  ``{"v": WIRE_VERSION, "kind": "liveliness", "alive": true | false}``
  (:func:`liveliness_payload`);
- log time and publish time are the receive time (Unix nanoseconds), increasing in the
  order of the file;
- the scenario attached as :data:`SCENARIO_ATTACHMENT`, the run's identity in the metadata
  record :data:`RUN_METADATA`; the launcher's last event is :data:`RUN_END_EVENT`.

:class:`RecordReader` is the one pass over the records (a recording cut short by a crash
reads up to its last complete chunk); :func:`read` collects what the report and the audit
use into a :class:`Recording`. The clock of the report is simulated time: every message's
receive time (log time) is mapped to sim time through the world's truth frames, which
carry both.

A run on external robots has no world and so no truth: :func:`read` then takes the
tracked poses for it (``Recording.pose_source = "tracked"``; :func:`tracked_truth`), and a
robot that leaves the tracked frames for :data:`LOST_AFTER_S` or longer is a failure
nobody announced: :func:`pose_losses` adds a ``lost`` event at the first frame without it
(and ``found`` when it is back), so the report times the survivors' detection from when
its poses stopped.
"""

from __future__ import annotations

import json
from array import array
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO, NamedTuple

import msgpack
import numpy as np
from mcap.exceptions import McapError
from mcap.records import Attachment, Channel, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from anicov.wire import (
    WIRE_VERSION,
    Command,
    DensityFrame,
    Event,
    PoseFrame,
    Status,
    TruthFrame,
    WireError,
    WorldStatus,
)

ENCODING = "msgpack"
"""Every message's encoding: the payload as it came over the wire."""
LIVELINESS_KIND = "liveliness"
"""The schema name of the recorded token changes."""
INVALID_KIND = "invalid"
"""The schema name of a payload that is no wire message."""
RUN_END_EVENT = "run_end"
"""The launcher's last event: the recorder stops once it has it on file."""
LOST_AFTER_S = 0.5
"""How long a robot must be absent from the tracked frames to be lost (runs without
truth), seconds of receive time: the agents' default ``pose_timeout_s``, after which an
agent whose own pose stopped leaves the swarm. A shorter gap (a late pose stream at the
start) is no failure."""
POSE_LOST, POSE_FOUND = "lost", "found"
"""The events :func:`pose_losses` adds: a robot's tracked poses stopped, came back."""
RUN_METADATA = "anicov.run"
"""The metadata record of the run's identity (swarm, wire version, start time)."""
SCENARIO_ATTACHMENT = "scenario.toml"
"""The attachment holding the scenario file."""


def message_kind(payload: bytes) -> str:
    """The ``kind`` field of a msgpack wire message, or :data:`INVALID_KIND`."""
    try:
        body = msgpack.unpackb(payload, raw=False)
    except Exception:  # any corrupt payload is just "invalid"
        return INVALID_KIND
    kind = body.get("kind") if isinstance(body, dict) else None
    return kind if isinstance(kind, str) and kind else INVALID_KIND


def liveliness_payload(alive: bool) -> bytes:
    """The recorded form of a liveliness change."""
    return msgpack.packb({"v": WIRE_VERSION, "kind": LIVELINESS_KIND, "alive": alive})


def liveliness_change(topic: str, payload: bytes) -> tuple[int, bool]:
    """``(robot, alive)`` of a recorded liveliness change on ``topic`` (``.../alive/<id>``).

    Raises ``ValueError`` for anything else.
    """
    try:
        return int(topic.rsplit("/", 1)[1]), bool(msgpack.unpackb(payload)["alive"])
    except (ValueError, KeyError, TypeError, IndexError, msgpack.UnpackException) as exc:
        raise ValueError(f"{topic}: not a recorded token change") from exc


def wire_head(payload: bytes, kind: str) -> bytes | None:
    """``payload``'s head up to its kind, if it starts the way the wire encoders write.

    That is a msgpack map header, then ``"v": WIRE_VERSION`` and ``"kind": kind`` (as
    :mod:`anicov.wire.messages` encodes); ``None`` for any other layout.
    """
    first = payload[:1]
    header = 1 if b"\x80" <= first <= b"\x8f" else {b"\xde": 3, b"\xdf": 5}.get(first)
    if header is None:
        return None
    head = (
        payload[:header]
        + msgpack.packb("v")
        + msgpack.packb(WIRE_VERSION)
        + msgpack.packb("kind")
        + msgpack.packb(kind)
    )
    return head if payload.startswith(head) else None


class Record(NamedTuple):
    """One recorded message: its kind (schema name), key, payload, receive time (Unix ns)."""

    kind: str
    topic: str
    payload: bytes
    log_ns: int


class RecordReader:
    """One sequential pass over a ``run.mcap`` stream; iterate it for its :class:`Record`.

    While (and after) it is read: ``metadata`` (the :data:`RUN_METADATA` record),
    ``scenario_text`` (the attached scenario, or None) and ``complete`` (the file ended
    with its footer: the recorder closed it properly).
    """

    def __init__(self, stream: BinaryIO) -> None:
        self._stream = stream
        self.metadata: dict[str, str] = {}
        self.scenario_text: str | None = None
        self.complete = False

    def __iter__(self) -> Iterator[Record]:
        schemas: dict[int, str] = {}
        channels: dict[int, tuple[str, str]] = {}
        try:
            for record in StreamReader(self._stream).records:
                if isinstance(record, Message):
                    kind, topic = channels[record.channel_id]
                    yield Record(kind, topic, record.data, record.log_time)
                elif isinstance(record, Channel):
                    channels[record.id] = (schemas.get(record.schema_id, ""), record.topic)
                elif isinstance(record, Schema):
                    schemas[record.id] = record.name
                elif isinstance(record, Attachment) and record.name == SCENARIO_ATTACHMENT:
                    self.scenario_text = record.data.decode()
                elif isinstance(record, Metadata) and record.name == RUN_METADATA:
                    self.metadata = dict(record.metadata)
                elif isinstance(record, Footer):
                    self.complete = True
        except McapError:
            pass  # cut short: keep what was read


@dataclass(frozen=True, eq=False)
class Truth:
    """The world's ground truth over time (robots in the column order of ``ids``).

    Attributes
    ----------
    log_ns : ndarray of int64, shape (T,)
        Receive times, Unix nanoseconds.
    sim_s : ndarray, shape (T,)
        Simulated times of the frames, seconds.
    ids : ndarray of int, shape (n,)
    xy_m : ndarray, shape (T, n, 2)
        Positions, metres.
    theta_rad : ndarray, shape (T, n)
        Headings, radians.
    sensor_theta_rad : ndarray, shape (T, n)
        Each robot's actual sensor orientation, radians, from the frames' optional
        ``sensor_theta_rad`` column; NaN where a frame did not carry it (a version-1
        world, or a robot missing from the frame).
    seq : ndarray of int64, shape (T,)
        The frames' sequence numbers.
    """

    log_ns: np.ndarray
    sim_s: np.ndarray
    ids: np.ndarray
    xy_m: np.ndarray
    theta_rad: np.ndarray
    sensor_theta_rad: np.ndarray
    seq: np.ndarray


@dataclass(frozen=True, eq=False)
class Sequences:
    """The publishers' sequence numbers as recorded, for the audit (receive times in ns).

    Attributes
    ----------
    world_status : ndarray of int64, shape (W,)
        The world statuses' ``seq``, in receive order.
    world_counters : (int, dict) or None
        The last world status: its receive time and ``counters``.
    pose_ns : ndarray of int64, shape (P,)
        Receive time of every pose tile.
    commands : dict of int to ndarray of int64, shape (K, 2)
        Per robot, ``(log_ns, seq)`` of its commands, in receive order.
    """

    world_status: np.ndarray
    world_counters: tuple[int, dict] | None
    pose_ns: np.ndarray
    commands: dict[int, np.ndarray]


@dataclass(frozen=True, eq=False)
class Recording:
    """Everything the report and the audit use from one ``run.mcap``.

    Attributes
    ----------
    scenario_text : str
        The attached scenario file.
    metadata : dict of str to str
        The ``anicov.run`` metadata record (swarm, wire version, start time).
    truth : Truth
    statuses : list of (int, Status)
        Agent statuses with their receive times (ns), in receive order.
    liveliness : list of (int, int, bool)
        ``(log_ns, robot, alive)`` token changes, in receive order.
    events : list of (int, Event)
        Launcher events with receive times, in receive order.
    collisions : set of (int, int)
        Robot pairs the world reported in contact.
    counts : dict of str to int
        Messages per kind.
    complete : bool
        Whether the file ends with its footer (the recorder closed it properly).
    frame_to_command_ns : ndarray of int64, shape (K,)
        For each recorded command whose frame was recorded: its receive time minus the
        receive time of the first pose tile of the camera frame it was computed from (the
        frame whose ``stamp_s`` is the command's ``pose_stamp_s``), nanoseconds, in
        receive order. Both times are the recorder's, so this is the camera-to-command
        loop as the recorder sees it: tracker publish, router, the wait for the agent's
        tick, its work and publish, router again.
    sequences : Sequences
    pose_source : str
        ``"truth"`` (the world's) or ``"tracked"`` (the tracker's poses: no world ran).
    densities : list of (int, DensityFrame)
        The density process's frames (``anicov/<swarm>/density``, a moving density) with
        their receive times (ns), in receive order; empty for a static density.
    """

    scenario_text: str
    metadata: dict[str, str]
    truth: Truth
    statuses: list[tuple[int, Status]]
    liveliness: list[tuple[int, int, bool]]
    events: list[tuple[int, Event]]
    collisions: set[tuple[int, int]]
    counts: dict[str, int]
    complete: bool
    frame_to_command_ns: np.ndarray
    sequences: Sequences
    pose_source: str
    densities: list[tuple[int, DensityFrame]] = field(default_factory=list, kw_only=True)

    def to_sim_s(self, log_ns) -> np.ndarray:
        """Receive times (ns) to simulated seconds, interpolated along the truth frames."""
        return np.interp(
            np.asarray(log_ns, dtype=np.int64) - self.truth.log_ns[0],
            self.truth.log_ns - self.truth.log_ns[0],
            self.truth.sim_s,
        )

    def event(self, name: str) -> tuple[int, Event] | None:
        """The first event called ``name``, with its receive time, or None."""
        return next((item for item in self.events if item[1].name == name), None)

    @staticmethod
    def detail(event: Event) -> dict:
        """An event's JSON detail ({} if it is not JSON)."""
        try:
            value = json.loads(event.detail)
        except json.JSONDecodeError:
            return {}
        return value if isinstance(value, dict) else {}

    def alive_mask(self) -> np.ndarray:
        """Whether each robot (column of ``truth.ids``) is in the swarm at each frame, (T, n).

        Every robot counts from the start; it leaves when its liveliness token vanishes
        and comes back when a token appears again (a restart).
        """
        column = {int(r): c for c, r in enumerate(self.truth.ids)}
        mask = np.ones((len(self.truth.log_ns), len(column)), dtype=bool)
        for log_ns, robot, alive in self.liveliness:
            if robot in column:
                start = np.searchsorted(self.truth.log_ns, log_ns, side="right")
                mask[start:, column[robot]] = alive
        return mask


_DECODERS = {
    "truth": TruthFrame,
    "status": Status,
    "event": Event,
    "world_status": WorldStatus,
    "poses": PoseFrame,
    "cmd": Command,
    "density": DensityFrame,
}


@dataclass
class _Collector:
    truth: list[tuple[int, TruthFrame]] = field(default_factory=list)
    statuses: list[tuple[int, Status]] = field(default_factory=list)
    liveliness: list[tuple[int, int, bool]] = field(default_factory=list)
    events: list[tuple[int, Event]] = field(default_factory=list)
    collisions: set[tuple[int, int]] = field(default_factory=set)
    counts: dict[str, int] = field(default_factory=dict)
    #: receive time (ns) of the first pose tile of each camera frame, by its ``stamp_s``
    first_tile_ns: dict[float, int] = field(default_factory=dict)
    frame_to_command_ns: array = field(default_factory=lambda: array("q"))
    world_status: array = field(default_factory=lambda: array("q"))
    world_counters: tuple[int, dict] | None = None
    pose_ns: array = field(default_factory=lambda: array("q"))
    commands: dict[int, array] = field(default_factory=dict)
    densities: list[tuple[int, DensityFrame]] = field(default_factory=list)
    #: pose frames, kept only while no truth has come (a run on external robots)
    poses: list[tuple[int, PoseFrame]] = field(default_factory=list)

    def add(self, record: Record) -> None:
        kind, log_ns = record.kind, record.log_ns
        self.counts[kind] = self.counts.get(kind, 0) + 1
        decoder = _DECODERS.get(kind)
        try:
            if decoder is not None:
                value = decoder.decode(record.payload)
            elif kind == LIVELINESS_KIND:
                value = liveliness_change(record.topic, record.payload)
            else:
                return
        except (WireError, KeyError, ValueError, TypeError):
            self.counts["undecodable"] = self.counts.get("undecodable", 0) + 1
            return
        if kind == "poses":
            self.pose_ns.append(log_ns)
            if not self.truth:
                self.poses.append((log_ns, value))
            first = self.first_tile_ns.get(value.stamp_s)
            if first is None or log_ns < first:
                self.first_tile_ns[value.stamp_s] = log_ns
        elif kind == "cmd":
            self.commands.setdefault(value.robot, array("q")).extend((log_ns, value.seq))
            first = self.first_tile_ns.get(value.pose_stamp_s)
            if first is not None:
                self.frame_to_command_ns.append(log_ns - first)
        elif kind == "truth":
            self.truth.append((log_ns, value))
            self.poses.clear()
        elif kind == "status":
            self.statuses.append((log_ns, value))
        elif kind == "event":
            self.events.append((log_ns, value))
        elif kind == "density":
            self.densities.append((log_ns, value))
        elif kind == "world_status":
            self.collisions.update(map(tuple, value.collisions.tolist()))
            self.world_status.append(value.seq)
            self.world_counters = (log_ns, dict(value.counters))
        else:
            self.liveliness.append((log_ns, *value))


def read(path: Path) -> Recording:
    """Read ``path`` (a ``run.mcap``); ``ValueError`` if it holds no scenario or no truth."""
    collected = _Collector()
    with Path(path).open("rb") as stream:
        reader = RecordReader(stream)
        for record in reader:
            collected.add(record)
    if reader.scenario_text is None:
        raise ValueError(f"{path}: no {SCENARIO_ATTACHMENT} attachment; not an anicov run")
    if not (collected.truth or collected.poses):
        raise ValueError(f"{path}: no truth frames and no poses recorded (did the world start?)")

    def by_time(items: list) -> list:
        return sorted(items, key=lambda item: item[0])

    if collected.truth:
        truth, source, events = _truth(by_time(collected.truth)), "truth", collected.events
    else:
        truth, seen = tracked_truth(by_time(collected.poses))
        source, events = "tracked", collected.events + pose_losses(truth, seen)
    return Recording(
        scenario_text=reader.scenario_text,
        metadata=reader.metadata,
        truth=truth,
        pose_source=source,
        densities=by_time(collected.densities),
        statuses=by_time(collected.statuses),
        liveliness=by_time(collected.liveliness),
        events=by_time(events),
        collisions=collected.collisions,
        counts=collected.counts,
        complete=reader.complete,
        frame_to_command_ns=np.array(collected.frame_to_command_ns, dtype=np.int64),
        sequences=Sequences(
            world_status=np.array(collected.world_status, dtype=np.int64),
            world_counters=collected.world_counters,
            pose_ns=np.array(collected.pose_ns, dtype=np.int64),
            commands={
                robot: np.array(items, dtype=np.int64).reshape(-1, 2)
                for robot, items in sorted(collected.commands.items())
            },
        ),
    )


def _truth(frames: list[tuple[int, TruthFrame]]) -> Truth:
    """Stack truth frames; robots are the columns of the first frame's ids."""
    ids = frames[0][1].ids
    column = {int(r): c for c, r in enumerate(ids)}
    xy = np.full((len(frames), len(ids), 2), np.nan)
    theta = np.full((len(frames), len(ids)), np.nan)
    sensor = np.full((len(frames), len(ids)), np.nan)
    for row, (_, frame) in enumerate(frames):
        cols = [column[int(r)] for r in frame.ids]
        xy[row, cols] = frame.xy_m
        theta[row, cols] = frame.theta_rad
        if frame.sensor_theta_rad is not None:
            sensor[row, cols] = frame.sensor_theta_rad
    return Truth(
        np.array([t for t, _ in frames], dtype=np.int64),
        np.array([f.stamp_s for _, f in frames]),
        ids,
        xy,
        theta,
        sensor,
        np.array([f.seq for _, f in frames], dtype=np.int64),
    )


def tracked_truth(tiles: list[tuple[int, PoseFrame]]) -> tuple[Truth, np.ndarray]:
    """The tracked poses as a :class:`Truth`, and where each robot was seen, (T, n) bool.

    ``tiles``: ``(log_ns, frame)`` in receive order; the tiles of one camera frame share
    its ``seq`` (a frame's receive time is its first tile's). Robots are every id seen,
    sorted; a robot missing from a frame stays where it was last seen (before its first
    sighting: where it was first seen), as a lost robot's body stays where it stopped.
    Sensor orientations are unknown (NaN: the report takes the scenario's).
    """
    frames: dict[int, tuple[int, float, dict[int, tuple[float, float, float]]]] = {}
    for log_ns, tile in tiles:
        first_ns, stamp_s, poses = frames.setdefault(tile.seq, (log_ns, tile.stamp_s, {}))
        for robot, x, y, theta in zip(
            tile.ids.tolist(),
            tile.x_m.tolist(),
            tile.y_m.tolist(),
            tile.theta_rad.tolist(),
            strict=True,
        ):
            poses[robot] = (x, y, theta)
    order = sorted(frames, key=lambda seq: frames[seq][0])
    ids = np.array(sorted({r for seq in order for r in frames[seq][2]}), dtype=np.int64)
    column = {int(r): c for c, r in enumerate(ids)}
    pose = np.full((len(order), len(ids), 3), np.nan)
    for row, seq in enumerate(order):
        for robot, values in frames[seq][2].items():
            pose[row, column[robot]] = values
    seen = ~np.isnan(pose[:, :, 0])
    for c in range(len(ids)):  # carry the last sighting forward, the first one backward
        rows = np.flatnonzero(seen[:, c])
        if len(rows):
            last = np.maximum.accumulate(np.where(seen[:, c], np.arange(len(order)), -1))
            pose[:, c] = pose[np.where(last >= 0, last, rows[0]), c]
    truth = Truth(
        np.array([frames[seq][0] for seq in order], dtype=np.int64),
        np.array([frames[seq][1] for seq in order]),
        ids,
        pose[:, :, :2],
        pose[:, :, 2],
        np.full((len(order), len(ids)), np.nan),
        np.array(order, dtype=np.int64),
    )
    return truth, seen


def pose_losses(truth: Truth, seen: np.ndarray) -> list[tuple[int, Event]]:
    """A ``lost`` event where a robot's tracked poses stop, ``found`` where they resume.

    A robot (once seen) is lost at the first frame without it when it stays out of the
    frames for :data:`LOST_AFTER_S` or more (until the next frame with it, or the end),
    and found at that next frame. The events carry the frame's receive time and stamp,
    detail ``{"trigger": "poses"}``.
    """
    events = []
    end_ns = int(truth.log_ns[-1]) if len(truth.log_ns) else 0
    for c, robot in enumerate(truth.ids.tolist()):
        present = np.flatnonzero(seen[:, c])
        if not len(present):
            continue
        gaps = np.flatnonzero(np.diff(present) > 1)
        starts = [present[g] + 1 for g in gaps]  # first frame without it, then back at
        backs = [present[g + 1] for g in gaps]
        if present[-1] + 1 < len(seen):
            starts.append(present[-1] + 1)
            backs.append(None)
        for start, back in zip(starts, backs, strict=True):
            until_ns = end_ns if back is None else int(truth.log_ns[back])
            if (until_ns - int(truth.log_ns[start])) * 1e-9 >= LOST_AFTER_S:
                events.append(_pose_event(POSE_LOST, robot, truth, start))
                if back is not None:
                    events.append(_pose_event(POSE_FOUND, robot, truth, back))
    return events


def _pose_event(name: str, robot: int, truth: Truth, row: int) -> tuple[int, Event]:
    detail = json.dumps({"trigger": "poses"})
    return int(truth.log_ns[row]), Event(float(truth.sim_s[row]), name, robot, detail)
