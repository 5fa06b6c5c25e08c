"""Reading a run back from its MCAP file alone (see :mod:`deploy.recorder` for the layout).

One sequential pass over the records (so a recording cut short by a crash still reads
up to its last complete chunk). The clock of the report is simulated time: every
message's receive time (log time) is mapped to sim time through the world's truth
frames, which carry both.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import msgpack
import numpy as np
from mcap.exceptions import McapError
from mcap.records import Attachment, Channel, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from anicov.wire import Command, Event, PoseFrame, Status, TruthFrame, WireError, WorldStatus
from deploy.recorder import LIVELINESS_KIND, RUN_METADATA, SCENARIO_ATTACHMENT
from deploy.scenario import Scenario, parse_scenario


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
    """

    log_ns: np.ndarray
    sim_s: np.ndarray
    ids: np.ndarray
    xy_m: np.ndarray
    theta_rad: np.ndarray
    sensor_theta_rad: np.ndarray


@dataclass(frozen=True, eq=False)
class Recording:
    """Everything the report uses from one ``run.mcap``.

    Attributes
    ----------
    scenario : Scenario
        Parsed from the attached scenario file.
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
    """

    scenario: Scenario
    metadata: dict[str, str]
    truth: Truth
    statuses: list[tuple[int, Status]]
    liveliness: list[tuple[int, int, bool]]
    events: list[tuple[int, Event]]
    collisions: set[tuple[int, int]]
    counts: dict[str, int]
    complete: bool
    frame_to_command_ns: np.ndarray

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

    def detail(self, event: Event) -> dict:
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
    frame_to_command_ns: list[int] = field(default_factory=list)

    def add(self, kind: str, topic: str, message: Message) -> None:
        self.counts[kind] = self.counts.get(kind, 0) + 1
        decoder = {
            "truth": TruthFrame,
            "status": Status,
            "event": Event,
            "world_status": WorldStatus,
            "poses": PoseFrame,
            "cmd": Command,
        }.get(kind)
        try:
            if decoder is not None:
                value = decoder.decode(message.data)
            elif kind == LIVELINESS_KIND:
                value = bool(msgpack.unpackb(message.data)["alive"])
            else:
                return
        except (WireError, KeyError, ValueError, TypeError):
            self.counts["undecodable"] = self.counts.get("undecodable", 0) + 1
            return
        item = (message.log_time, value)
        if kind == "poses":
            first = self.first_tile_ns.get(value.stamp_s)
            if first is None or message.log_time < first:
                self.first_tile_ns[value.stamp_s] = message.log_time
        elif kind == "cmd":
            first = self.first_tile_ns.get(value.pose_stamp_s)
            if first is not None:
                self.frame_to_command_ns.append(message.log_time - first)
        elif kind == "truth":
            self.truth.append(item)
        elif kind == "status":
            self.statuses.append(item)
        elif kind == "event":
            self.events.append(item)
        elif kind == "world_status":
            self.collisions.update(map(tuple, value.collisions.tolist()))
        else:
            self.liveliness.append((message.log_time, int(topic.rsplit("/", 1)[1]), value))


def read_recording(path: Path) -> Recording:
    """Read ``path`` (a ``run.mcap``); ``ValueError`` if it holds no scenario or no truth."""
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str]] = {}
    metadata: dict[str, str] = {}
    scenario_text = None
    collected = _Collector()
    complete = False
    with Path(path).open("rb") as stream:
        try:
            for record in StreamReader(stream).records:
                if isinstance(record, Message):
                    kind, topic = channels[record.channel_id]
                    collected.add(kind, topic, record)
                elif isinstance(record, Channel):
                    channels[record.id] = (schemas.get(record.schema_id, ""), record.topic)
                elif isinstance(record, Schema):
                    schemas[record.id] = record.name
                elif isinstance(record, Attachment) and record.name == SCENARIO_ATTACHMENT:
                    scenario_text = record.data.decode()
                elif isinstance(record, Metadata) and record.name == RUN_METADATA:
                    metadata = dict(record.metadata)
                elif isinstance(record, Footer):
                    complete = True
        except McapError:
            pass  # cut short: keep what was read
    if scenario_text is None:
        raise ValueError(f"{path}: no {SCENARIO_ATTACHMENT} attachment; not an anicov run")
    if not collected.truth:
        raise ValueError(f"{path}: no truth frames recorded (did the world start?)")
    return Recording(
        scenario=parse_scenario(scenario_text),
        metadata=metadata,
        truth=_truth(sorted(collected.truth, key=lambda item: item[0])),
        statuses=sorted(collected.statuses, key=lambda item: item[0]),
        liveliness=sorted(collected.liveliness, key=lambda item: item[0]),
        events=sorted(collected.events, key=lambda item: item[0]),
        collisions=collected.collisions,
        counts=collected.counts,
        complete=complete,
        frame_to_command_ns=np.array(collected.frame_to_command_ns, dtype=np.int64),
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
    )
