"""The launcher's Zenoh side: what it listens to, and the events it announces.

In: agent statuses, liveliness tokens, the world's status (the sim clock) and one pose
tile (the tracker's heartbeat: every tile gets a frame per exposure). No Python runs on
Zenoh's threads for the frequent ones: Zenoh queues them in ring channels, which never
block (the launcher's session is usually the run's router), and :meth:`LiveFeed.drain`,
called from the launcher's main thread, takes them and applies them to the
:class:`~anicov.swarm.SwarmView` and the :class:`~anicov.swarm.SimClock`, so those
are touched by one thread only. Liveliness changes are rare and must not be lost: a
callback queues each one, in order.
Out: :class:`~anicov.wire.Event` on ``anicov/{swarm}/event``.
"""

from __future__ import annotations

import json
import logging
import queue
import time

import zenoh

from anicov.swarm import SimClock, SwarmView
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
    process_of_ready_key,
    ready_wildcard,
    robot_of_key,
    status_wildcard,
    world_status_key,
)
from anicov.wire.qos import QOS

log = logging.getLogger("anicov.run")
STATUS_RING = 4096  # statuses; about 3.4 s of 60 agents at 20 Hz between two drains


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

    def __init__(
        self, session: zenoh.Session, swarm: str, view: SwarmView, clock: SimClock
    ) -> None:
        self.view = view
        self.clock = clock
        self.world_seen = False
        self.poses_seen = False
        self._swarm = swarm
        self._tokens: queue.SimpleQueue[tuple[int, bool]] = queue.SimpleQueue()
        self._drops = DropCounter(log)
        # Wire QoS (anicov.wire.qos): an event is never superseded and run_end stops the
        # recorder, so BLOCK, express.
        self._events = session.declare_publisher(event_key(swarm), **QOS["event"].publisher())
        # only the newest world status and pose frame matter: rings of one
        self._statuses, self._world, self._pose = (
            session.declare_subscriber(key, zenoh.handlers.RingChannel(capacity))
            for key, capacity in (
                (status_wildcard(swarm), STATUS_RING),
                (world_status_key(swarm), 1),
                (pose_key(swarm, 0, 0), 1),
            )
        )
        self._liveliness = session.liveliness().declare_subscriber(
            alive_wildcard(swarm), self._drops.guarded(self._on_token), history=True
        )
        # the processes' readiness tokens (anicov.wire.ready_key): what the start waits on
        self.ready: set[str] = set()
        self._readiness = session.liveliness().declare_subscriber(
            ready_wildcard(swarm), self._drops.guarded(self._on_ready), history=True
        )
        self._arrived_after_s = time.monotonic()  # what the status ring holds arrived later
        self.published = 0  # events published so far (run_end says how many came before it)

    def _decode(self, kind: type, sample: zenoh.Sample):
        return self._drops.decode(kind, sample.payload.to_bytes(), str(sample.key_expr))

    def _on_token(self, sample: zenoh.Sample) -> None:
        try:
            robot = robot_of_key(str(sample.key_expr), self._swarm, "alive")
        except WireError as exc:
            self._drops.drop(exc.kind, str(exc))
            return
        self._tokens.put((robot, sample.kind == zenoh.SampleKind.PUT))

    def _on_ready(self, sample: zenoh.Sample) -> None:
        try:
            process = process_of_ready_key(str(sample.key_expr), self._swarm)
        except WireError as exc:
            self._drops.drop(exc.kind, str(exc))
            return
        if sample.kind == zenoh.SampleKind.PUT:
            self.ready.add(process)
        else:
            self.ready.discard(process)

    def drain(self) -> None:
        """Apply what arrived since the last call (main thread).

        Liveliness changes are applied one by one, in order. Of the statuses only the
        newest sample of each robot's key is decoded and applied (the view keeps only the
        newest anyway; an invalid newest one is counted and the robot keeps its previous
        status). Arrival times are known only to the launcher's loop period (the interval
        between two calls, :data:`deploy.launcher.WATCH_PERIOD_S` plus the loop's work):
        a status is taken as received at the start of the previous call that emptied the
        ring, no later than its true arrival, so one that arrived before an event marked
        between two calls (:meth:`SwarmView.mark`) never counts as newer than the event
        (convergence after an event is seen up to one period late); the world's and the
        tracker's stamps are observed when taken, after their arrival, so the
        :class:`SimClock` never runs ahead of the world.
        """
        now_s = time.monotonic()
        while True:
            try:
                robot, alive = self._tokens.get_nowait()
            except queue.Empty:
                break
            self.view.on_liveliness(robot, alive)
        newest: dict[str, zenoh.Sample] = {}
        emptied = False
        for _ in range(STATUS_RING):  # bounded: the loop ends even under a flood
            sample = self._statuses.try_recv()
            if sample is None:
                emptied = True
                break
            newest[str(sample.key_expr)] = sample
        for sample in newest.values():
            status = self._decode(Status, sample)
            if status is not None:
                self.view.on_status(status, self._arrived_after_s)
        if emptied:
            self._arrived_after_s = now_s
        for subscriber, kind in ((self._world, WorldStatus), (self._pose, PoseFrame)):
            sample = subscriber.try_recv()
            message = None if sample is None else self._decode(kind, sample)
            if message is not None:
                self.world_seen |= kind is WorldStatus
                self.poses_seen |= kind is PoseFrame
                self.clock.observe(message.stamp_s, time.monotonic())

    def publish(self, name: str, robot: int | None = None, **detail) -> float:
        """Announce event ``name`` (``detail`` as JSON); returns its sim time, seconds."""
        sim_s = self.clock.now(time.monotonic())
        event = Event(stamp_s=sim_s, name=name, robot=robot, detail=json.dumps(detail))
        self._events.put(event.encode())
        self.published += 1
        return sim_s

    def close(self) -> None:
        """Undeclare the subscriptions and the publisher."""
        for subscription in (
            self._statuses,
            self._world,
            self._pose,
            self._liveliness,
            self._readiness,
        ):
            subscription.undeclare()
        self._events.undeclare()
