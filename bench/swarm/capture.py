"""What the benchmark process captures from a run, and the figures drawn from it.

Its subscribers (``anicov/{swarm}/poses/*/*``, ``sensor/*/*/*``, ``cmd/*`` and
``status/*``) are callbacks, on purpose: each only stamps the sample's arrival
(``time.monotonic()``, first thing) and stores it, which a ring drained later could not
do. A liveliness subscriber of ``alive/*`` notes every agent token that vanishes
(:attr:`Capture.tokens_lost`: an agent lost before the run's stop). From that capture,
over a window of arrival time:

- per robot (:class:`AgentSeen`): its commands, their rate and frame-to-command latencies
  (``t_cmd - t_frame``: when the command arrived, when the pose tile carrying that robot
  in the frame with exposure ``pose_stamp_s`` arrived), and its inbound traffic as it
  counted it itself (its statuses' cumulative ``rx_messages`` / ``rx_bytes``);
- the tracker's stream (:class:`TrackerStream`): frames per second received and
  simulated seconds per wall second.
"""

from __future__ import annotations

import math
import time
from collections import defaultdict
from dataclasses import dataclass, field

import msgpack

#: An agent's inbound traffic figures: suffix -> the status channels summed (None: every
#: channel). Every channel is what Zenoh delivered to the agent: the pose samples it took
#: at its ticks (``poses``), those its rings overwrote before a tick (``poses_superseded``,
#: bytes at the size of the frame then taken) and liveliness (``alive``); ``_poses`` is the
#: pose samples delivered, ``_taken`` those the agent decoded.
RX_FIGURES = {"": None, "_poses": ("poses", "poses_superseded"), "_taken": ("poses",)}


@dataclass
class Capture:
    """Samples of one run, each ``(receive time, key, payload)``; filled by Zenoh threads."""

    poses: list = field(default_factory=list)
    #: The agents' sensor states (general cells only; the replay delivers them too).
    sensors: list = field(default_factory=list)
    cmds: list = field(default_factory=list)
    status: list = field(default_factory=list)
    #: ``(receive time, robot)`` of every liveliness token that vanished (a lost agent).
    tokens_lost: list = field(default_factory=list)
    first_pose_s: float | None = None

    def subscribe(self, session, swarm: str) -> list:
        """Declare the four subscribers and a liveliness one on ``session``; return them.

        The liveliness subscriber notes every agent token that vanishes.
        """
        from zenoh.handlers import Callback

        def store(into: list):
            def callback(sample) -> None:
                into.append((time.monotonic(), str(sample.key_expr), sample.payload.to_bytes()))

            return Callback(callback, indirect=False)

        def on_pose(sample) -> None:
            now = time.monotonic()
            if self.first_pose_s is None:
                self.first_pose_s = now
            self.poses.append((now, str(sample.key_expr), sample.payload.to_bytes()))

        def on_alive(sample) -> None:
            import zenoh

            if sample.kind == zenoh.SampleKind.DELETE:
                robot = str(sample.key_expr).rsplit("/", 1)[-1]
                self.tokens_lost.append((time.monotonic(), int(robot)))

        return [
            session.liveliness().declare_subscriber(
                f"anicov/{swarm}/alive/*", Callback(on_alive, indirect=False)
            ),
            session.declare_subscriber(
                f"anicov/{swarm}/poses/*/*", Callback(on_pose, indirect=False)
            ),
            session.declare_subscriber(f"anicov/{swarm}/sensor/*/*/*", store(self.sensors)),
            session.declare_subscriber(f"anicov/{swarm}/cmd/*", store(self.cmds)),
            session.declare_subscriber(f"anicov/{swarm}/status/*", store(self.status)),
        ]

    def poses_within(self, start_s: float, end_s: float) -> list:
        """The pose samples that arrived in ``[start_s, end_s)``."""
        return [p for p in self.poses if start_s <= p[0] < end_s]

    def inbound_within(self, start_s: float, end_s: float) -> list:
        """The pose and sensor samples that arrived in ``[start_s, end_s)``, in that order."""
        return sorted(
            (
                *self.poses_within(start_s, end_s),
                *(s for s in self.sensors if start_s <= s[0] < end_s),
            ),
            key=lambda sample: sample[0],
        )


@dataclass
class AgentSeen:
    """One robot's agent as the capture saw it over a window.

    ``rx_*_per_s``: its inbound traffic per second between its first and last status of
    the window (messages or payload bytes; the suffixes of :data:`RX_FIGURES`), NaN
    without two statuses.
    """

    commands: int = 0
    latency_ms: list[float] = field(default_factory=list)
    unmatched: int = 0
    rate_hz: float = 0.0
    rx_msgs_per_s: float = math.nan
    rx_msgs_per_s_poses: float = math.nan
    rx_msgs_per_s_taken: float = math.nan
    rx_bytes_per_s: float = math.nan
    rx_bytes_per_s_poses: float = math.nan
    rx_bytes_per_s_taken: float = math.nan


@dataclass(frozen=True)
class TrackerStream:
    """The tracker's frames as received.

    Per second (``frames_per_s``), simulated seconds per wall second (``sim_per_wall``),
    and how many tiles carried them (``tiles``).
    """

    frames_per_s: float
    sim_per_wall: float
    tiles: int

    def healthy(self, frame_rate_hz: float) -> bool:
        """Whether the pose pipeline kept up.

        The camera rate and the world's clock within 5 %.
        """
        return self.frames_per_s >= 0.95 * frame_rate_hz and self.sim_per_wall >= 0.95


def frame_times(poses: list) -> dict[tuple[float, int], float]:
    """From the pose samples, when each robot's first tile of each frame arrived.

    Returns ``(stamp, robot) ->`` when its first tile of that frame arrived
    (``time.monotonic()`` s, as captured).
    """
    seen: dict[tuple[float, int], float] = {}
    for t, _key, payload in poses:
        body = msgpack.unpackb(payload)
        for robot in body["ids"]:
            seen.setdefault((body["stamp_s"], robot), t)
    return seen


def agent_figures(capture: Capture, start_s: float, end_s: float) -> dict[int, AgentSeen]:
    """Rate, latencies and inbound traffic of every robot over ``[start_s, end_s)``."""
    seen = frame_times(capture.poses)
    out: dict[int, AgentSeen] = defaultdict(AgentSeen)
    for t, _key, payload in capture.cmds:
        if not start_s <= t < end_s:
            continue
        body = msgpack.unpackb(payload)
        robot = body["robot"]
        entry = out[robot]
        entry.commands += 1
        t_frame = seen.get((body["pose_stamp_s"], robot))
        if t_frame is None:
            entry.unmatched += 1
        else:
            entry.latency_ms.append(1000 * (t - t_frame))
    statuses: dict[int, list] = defaultdict(list)
    for t, _key, payload in capture.status:
        if start_s <= t < end_s:
            body = msgpack.unpackb(payload)
            statuses[body["robot"]].append(
                (t, body.get("rx_messages", {}), body.get("rx_bytes", {}))
            )
    for robot, history in statuses.items():
        entry = out[robot]
        (t0, m0, b0), (t1, m1, b1) = history[0], history[-1]
        dt = t1 - t0
        for name, first, last in (("rx_msgs_per_s", m0, m1), ("rx_bytes_per_s", b0, b1)):
            for suffix, channels in RX_FIGURES.items():
                delta = sum(
                    last.get(c, 0) - first.get(c, 0)
                    for c in (channels or first.keys() | last.keys())
                )
                setattr(entry, name + suffix, delta / dt if dt > 0 else math.nan)
    for entry in out.values():
        entry.rate_hz = entry.commands / (end_s - start_s)
    return dict(out)


def tracker_figures(capture: Capture, start_s: float, end_s: float) -> TrackerStream:
    """Frames per second received, and simulated seconds per wall second, in the window."""
    window = capture.poses_within(start_s, end_s)
    by_stamp: dict[float, float] = {}
    for t, stamp in sorted(
        {(t, msgpack.unpackb(p)["stamp_s"]) for t, _, p in window}, key=lambda x: (x[1], x[0])
    ):
        by_stamp.setdefault(stamp, t)  # a frame's first tile to arrive
    if len(by_stamp) < 2:
        return TrackerStream(math.nan, math.nan, 0)
    pairs = sorted(by_stamp.items())
    (s0, t0), (s1, t1) = pairs[0], pairs[-1]
    return TrackerStream(
        len(pairs) / (end_s - start_s),
        (s1 - s0) / (t1 - t0) if t1 > t0 else math.nan,
        len({key for _, key, _ in window}),
    )
