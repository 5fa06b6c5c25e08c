"""What is known of a running swarm, from agent statuses and liveliness (pure).

:class:`SwarmView` is fed live by the launcher and replayed from the recording by the
report and the viewer (through :class:`anicov.swarm.model.SwarmModel`), so "converged"
means the same in all of them: every alive agent has a status newer than the last event,
each says ``converged``, and none still counts a dead robot as a neighbour (so a survivor
that has not yet noticed a failure is not converged). :class:`SimClock` and
:class:`ConvergedHold` time the launcher's stop at convergence.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from anicov.wire import Status


@dataclass
class SwarmView:
    """Latest status per robot, who is alive, and the convergence test.

    Times are on any one monotonic clock the caller uses consistently (seconds).
    """

    statuses: dict[int, Status] = field(default_factory=dict)
    received_s: dict[int, float] = field(default_factory=dict)
    alive: set[int] = field(default_factory=set)
    seen: set[int] = field(default_factory=set)
    since_s: float = -np.inf

    def on_status(self, status: Status, now_s: float) -> None:
        """Take agent ``status.robot``'s newest status, received at ``now_s``."""
        self.statuses[status.robot] = status
        self.received_s[status.robot] = now_s

    def on_liveliness(self, robot: int, alive: bool) -> None:
        """Robot ``robot``'s liveliness token appeared (True) or vanished (False)."""
        self.seen.add(robot)
        (self.alive.add if alive else self.alive.discard)(robot)

    def mark(self, now_s: float) -> None:
        """An event happened at ``now_s``: only later statuses count for convergence."""
        self.since_s = now_s

    @property
    def dead(self) -> set[int]:
        """Robots whose token was seen and is gone."""
        return self.seen - self.alive

    def _current(self) -> list[Status]:
        return [self.statuses[r] for r in sorted(self.alive) if r in self.statuses]

    @property
    def converged(self) -> bool:
        """Whether every alive agent reports converged, after the last event, dead-free."""
        if not self.alive:
            return False
        dead = self.dead
        for robot in self.alive:
            status = self.statuses.get(robot)
            if (
                status is None
                or self.received_s[robot] < self.since_s
                or not status.converged
                or dead.intersection(status.neighbours.tolist())
            ):
                return False
        return True

    @property
    def cost(self) -> float:
        """Sum of the alive agents' reported cost terms (each from its own view), or nan."""
        current = self._current()
        return float(sum(s.cost for s in current)) if current else float("nan")

    @property
    def max_offset_m(self) -> float:
        """Largest ``|p - C|`` over the alive agents' latest statuses, metres, or nan."""
        current = self._current()
        if not current:
            return float("nan")
        return float(max(np.linalg.norm(s.position - s.centroid) for s in current))

    def positions_m(self) -> dict[int, np.ndarray]:
        """Latest reported position of each alive robot, metres."""
        return {s.robot: s.position for s in self._current()}


class SimClock:
    """Simulated time estimated from observed stamps and the time scale.

    ``now(wall_s) = newest_stamp_s + time_scale * (wall_s - wall_at_newest_stamp_s)``,
    never going backwards; 0 before the first stamp. Feed it stamps that are close to the
    publisher's present (the world's status, the tracker's frames).
    """

    def __init__(self, time_scale: float) -> None:
        self.time_scale = time_scale
        self._stamp_s = 0.0
        self._wall_s: float | None = None
        self._last_s = 0.0

    def observe(self, stamp_s: float, wall_s: float) -> None:
        """A message with sim time ``stamp_s`` arrived at wall time ``wall_s``."""
        if self._wall_s is None or stamp_s > self._stamp_s:
            self._stamp_s, self._wall_s = stamp_s, wall_s

    def _extrapolate(self, wall_s: float) -> float:
        if self._wall_s is None:
            return 0.0
        return self._stamp_s + self.time_scale * (wall_s - self._wall_s)

    def now(self, wall_s: float) -> float:
        """Estimated simulated time at ``wall_s``, seconds."""
        self._last_s = max(self._last_s, self._extrapolate(wall_s))
        return self._last_s


class ConvergedHold:
    """How long (sim seconds) a condition has held continuously."""

    def __init__(self) -> None:
        self._since_s: float | None = None

    def update(self, holds: bool, sim_s: float) -> float:
        """Feed the condition at ``sim_s``; returns for how long it has held (0 if not)."""
        if not holds:
            self._since_s = None
            return 0.0
        if self._since_s is None:
            self._since_s = sim_s
        return sim_s - self._since_s

    def reset(self) -> None:
        """Forget the current streak (after an event)."""
        self._since_s = None
