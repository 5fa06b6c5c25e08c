"""What the agent knows of a moving density: the newest density frame. Pure bookkeeping.

No Zenoh and no clock (receive times are arguments, on the agent's monotonic clock). The
node takes the density frames waiting in its ring at each control tick, oldest first,
into the book, and hands the tick's :class:`DensityReading` to the decision
(:mod:`agents.core`), which extrapolates the state to its own time: a late frame costs
accuracy, not safety.

Which frames count. Every frame is a whole state, so the newest supersedes the rest. A
frame is taken if it is the first, a ``jump`` (the density process started, or the world
restarted: the old state is dropped at once), newer than the last by ``seq``, or comes
after the density went stale (a restarted process whose first frame, the jump, was
lost counts from 0 again: it is picked up once the old state is ``timeout_s`` old). Any
other frame is a duplicate or out of order: counted and dropped.

Staleness. The density is stale before the first frame and once the newest is older than
``timeout_s`` (received then, on the agent's clock): the decision keeps extrapolating
the last state and the status says so.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

from anicov.geometry import DensityState
from anicov.wire import DensityFrame, DropCounter


@dataclass(frozen=True, eq=False)
class DensityReading:
    """The density book at one control tick.

    Attributes
    ----------
    state : DensityState or None
        The newest state taken (None before the first frame).
    stale : bool
        Whether there is no frame yet, or the newest is older than the book's timeout.
    version : int
        Increases with every frame taken (0 before the first).
    """

    state: DensityState | None
    stale: bool
    version: int


class DensityBook:
    """The newest density frame and when it came.

    Parameters
    ----------
    timeout_s : float
        Seconds of the agent's clock after which the newest frame is stale, > 0.
    drops : DropCounter
        Where refused frames are counted (``density_duplicate``, ``density_out_of_order``).
    logger : logging.Logger
    """

    def __init__(self, timeout_s: float, drops: DropCounter, logger: logging.Logger) -> None:
        self._timeout_s = timeout_s
        self._drops = drops
        self._logger = logger
        self._state: DensityState | None = None
        self._seq = -1
        self._received_s = 0.0
        self._version = 0

    def add(self, frame: DensityFrame, received_s: float) -> bool:
        """Take ``frame``, received at ``received_s``, if it counts; whether it did."""
        first = self._state is None
        stale = not first and received_s - self._received_s > self._timeout_s
        if not (first or frame.jump or frame.seq > self._seq or stale):
            kind = "density_duplicate" if frame.seq == self._seq else "density_out_of_order"
            self._drops.drop(kind, f"density seq {frame.seq} after {self._seq}")
            return False
        if first or frame.jump or frame.seq <= self._seq:
            self._logger.info(
                "density %s: seq %d, t = %.3f s",
                "received" if first else "jump" if frame.jump else "stream restarted",
                frame.seq,
                frame.stamp_s,
            )
        self._state = frame.state
        self._seq = frame.seq
        self._received_s = received_s
        self._version += 1
        return True

    def reading(self, now_s: float) -> DensityReading:
        """The reading at ``now_s`` (agent clock, seconds)."""
        stale = self._state is None or now_s - self._received_s > self._timeout_s
        return DensityReading(self._state, stale, self._version)
