"""The launcher's Zenoh side: what it listens to, and the events it announces.

In: agent statuses, liveliness tokens, the world's status (the sim clock) and one pose
tile (the tracker's heartbeat: every tile gets a frame per exposure). Zenoh callbacks
only decode and queue; :meth:`LiveFeed.drain`, called from the launcher's main thread,
applies the queue to the :class:`~deploy.monitor.SwarmView` and the
:class:`~deploy.monitor.SimClock`, so those are touched by one thread only.
Out: :class:`~anicov.wire.Event` on ``anicov/{swarm}/event``.
"""

from __future__ import annotations

import json
import logging
import queue
import time

import zenoh

from anicov.wire import (
    DropCounter,
    Event,
    PoseFrame,
    Status,
    WireError,
    WorldStatus,
    alive_wildcard,
    event_key,
    pose_key,
    robot_of_key,
    status_wildcard,
    world_status_key,
)
from deploy.monitor import SimClock, SwarmView

log = logging.getLogger("anicov.run")


class LiveFeed:
    """Subscriptions and the event publisher of one run, on ``session``.

    Parameters
    ----------
    session : zenoh.Session
    swarm : str
    view : SwarmView
        Updated by :meth:`drain`.
    clock : SimClock
        Fed by :meth:`drain` with the world's and the tracker's stamps.
    """

    def __init__(self, session: zenoh.Session, swarm: str, view: SwarmView,
                 clock: SimClock) -> None:
        self.view = view
        self.clock = clock
        self.world_seen = False
        self.poses_seen = False
        self._swarm = swarm
        self._inbox: queue.SimpleQueue = queue.SimpleQueue()
        self._drops = DropCounter(log)
        guarded = self._drops.guarded
        self._events = session.declare_publisher(event_key(swarm))
        self._subscriptions = [
            session.declare_subscriber(status_wildcard(swarm), guarded(self._on_status)),
            session.declare_subscriber(world_status_key(swarm), guarded(self._on_world)),
            session.declare_subscriber(pose_key(swarm, 0, 0), guarded(self._on_pose)),
            session.liveliness().declare_subscriber(alive_wildcard(swarm),
                                                    guarded(self._on_token), history=True),
        ]

    def _decode(self, kind: type, sample: zenoh.Sample):
        return self._drops.decode(kind, sample.payload.to_bytes(), str(sample.key_expr))

    def _on_status(self, sample: zenoh.Sample) -> None:
        status = self._decode(Status, sample)
        if status is not None:
            self._inbox.put(("status", status, time.monotonic()))

    def _on_world(self, sample: zenoh.Sample) -> None:
        world = self._decode(WorldStatus, sample)
        if world is not None:
            self._inbox.put(("world", world.stamp_s, time.monotonic()))

    def _on_pose(self, sample: zenoh.Sample) -> None:
        frame = self._decode(PoseFrame, sample)
        if frame is not None:
            self._inbox.put(("pose", frame.stamp_s, time.monotonic()))

    def _on_token(self, sample: zenoh.Sample) -> None:
        try:
            robot = robot_of_key(str(sample.key_expr), self._swarm, "alive")
        except WireError as exc:
            self._drops.drop(exc.kind, str(exc))
            return
        self._inbox.put(("alive", robot, sample.kind == zenoh.SampleKind.PUT))

    def drain(self) -> None:
        """Apply everything the callbacks queued so far (main thread)."""
        while True:
            try:
                kind, first, second = self._inbox.get_nowait()
            except queue.Empty:
                return
            if kind == "status":
                self.view.on_status(first, second)
            elif kind == "alive":
                self.view.on_liveliness(first, second)
            else:
                self.world_seen |= kind == "world"
                self.poses_seen |= kind == "pose"
                self.clock.observe(first, second)

    def publish(self, name: str, robot: int | None = None, **detail) -> float:
        """Announce event ``name`` (``detail`` as JSON); returns its sim time, seconds."""
        sim_s = self.clock.now(time.monotonic())
        event = Event(stamp_s=sim_s, name=name, robot=robot, detail=json.dumps(detail))
        self._events.put(event.encode())
        return sim_s

    def close(self) -> None:
        """Undeclare the subscriptions and the publisher."""
        for subscription in self._subscriptions:
            subscription.undeclare()
        self._events.undeclare()
