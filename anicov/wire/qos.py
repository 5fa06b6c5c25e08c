"""How each wire message travels: congestion control, priority, express, reliability.

The table and the measurements behind it: ``docs/wire.md#quality-of-service``.

Every publisher of a wire key is declared with the options of its kind here
(``session.declare_publisher(key, **QOS["poses"].publisher())``; ``session.put(key,
payload, **QOS["sensor"].put())`` where the key changes), so the choice is made once.

The rule the measurements gave (``bench/faults.md``, "Lossy and slow links"): a sample
that the next one supersedes within a control period (poses, commands, statuses, sensor
states) is never worth waiting for, so its publisher never blocks (``DROP``): a full
queue toward one slow robot drops that robot's copy, instead of stalling the publisher
and every other robot behind it. A message that nothing supersedes and whose loss breaks
a reader (launcher events: ``run_end`` stops the recorder; world statuses: the
collisions of the report) is ``BLOCK``. Poses are best effort (a pose is never worth a
retransmission; over the TCP links of today's sessions Zenoh still delivers them
reliably, see the docs) and batched, except over radio links (``[tracker]
express_poses``): there each tile goes at once, so the few frames a congested queue holds
are each a whole, fresh frame; on wired links batching halves a router's CPU. Commands
are express at a higher priority than the rest, so a robot's command never waits behind
its own status.

A density frame is a whole state that readers extrapolate, superseded by the next one
(a few per second), so it is ``DROP`` too; it is rare and small, and a jump (a new
target) must reach the robots at once, so it is express, at DATA_HIGH: ahead of the
poses, whose cells it weighs.

Truth crosses no radio: it travels at INTERACTIVE_LOW, a priority no robot's link carries,
which a router queues deeper (``anicov.wire.session.ROUTER_WIRED_QUEUE_BATCHES``).

Liveliness tokens (``alive``, ``claim``) are declarations, not publications: Zenoh sends
them reliably, at its control priority, and they have no options here.
"""

from __future__ import annotations

from dataclasses import dataclass

import zenoh


@dataclass(frozen=True)
class KeyQos:
    """The publication options of one message kind.

    Attributes
    ----------
    congestion_control : zenoh.CongestionControl
        ``DROP``: a sample that finds its transmission queue full (after Zenoh's
        ``wait_before_drop``) is dropped for that link only; ``BLOCK``: the publisher
        (or the router forwarding it) waits for room.
    priority : zenoh.Priority
        Zenoh serves the queues of a link highest priority first.
    express : bool
        Sent at once, never batched with other messages.
    reliability : zenoh.Reliability
        ``BEST_EFFORT``: may travel on a best-effort link if the session has one (never
        retransmitted); ``RELIABLE``: only on reliable links.
    """

    congestion_control: zenoh.CongestionControl
    priority: zenoh.Priority
    express: bool
    reliability: zenoh.Reliability

    def publisher(self, express: bool | None = None) -> dict:
        """Keyword arguments of ``session.declare_publisher``; ``express`` overrides."""
        return {**self.put(express), "reliability": self.reliability}

    def put(self, express: bool | None = None) -> dict:
        """Keyword arguments of ``session.put`` (which takes no reliability)."""
        return {
            "congestion_control": self.congestion_control,
            "priority": self.priority,
            "express": self.express if express is None else express,
        }


_DROP, _BLOCK = zenoh.CongestionControl.DROP, zenoh.CongestionControl.BLOCK
_P = zenoh.Priority
_RELIABLE, _BEST_EFFORT = zenoh.Reliability.RELIABLE, zenoh.Reliability.BEST_EFFORT

#: The options of every published message kind (the ``kind`` of its payload).
QOS: dict[str, KeyQos] = {
    "truth": KeyQos(_DROP, _P.INTERACTIVE_LOW, False, _RELIABLE),
    "poses": KeyQos(_DROP, _P.DATA, False, _BEST_EFFORT),
    "sensor": KeyQos(_DROP, _P.DATA_HIGH, False, _RELIABLE),
    "cmd": KeyQos(_DROP, _P.INTERACTIVE_HIGH, True, _RELIABLE),
    "status": KeyQos(_DROP, _P.DATA_LOW, False, _RELIABLE),
    "event": KeyQos(_BLOCK, _P.DATA, True, _RELIABLE),
    "world_status": KeyQos(_BLOCK, _P.DATA_LOW, False, _RELIABLE),
    "density": KeyQos(_DROP, _P.DATA_HIGH, True, _RELIABLE),
}
