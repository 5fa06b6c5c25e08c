"""Failure detection: when every survivor has dropped a failed robot (pure, incremental).

A failure of robot ``R`` is *announced* at ``announced_ns``: by a launcher event (kill,
hang, exit: :meth:`FailureDetector.announce`), or by its liveliness token vanishing (a
token loss nobody announced, e.g. on hardware without a launcher). Its window is
``(start_ns, end_ns]``:

- it starts at the failure: the announcement, or the token vanishing if that came first
  and the token is not back (a process killed from outside is announced only once the
  launcher has noticed its exit);
- it ends when the robot is back (a recovery event for it, or its token appearing again,
  after the announcement) or at :meth:`FailureDetector.finish` (the run's stop); not at
  the next event, which may be another robot's failure a few milliseconds later.

A *survivor* is a robot alive at the start (every robot counts as alive until a change
says otherwise: its token vanishing or a failure event of it); one that fails itself
before dropping ``R`` is no survivor (several robots killed at once do not wait for each
other), one that dropped it and failed later still counts. A survivor had ``R`` as a
neighbour if its last status at or before the start, or one in the window, lists it; it
dropped it with its first status after the last one that lists it.
:meth:`FailureDetector.detection_s` is the time from the start until the last survivor
that had ``R`` dropped it, or None while one has not (or none had it): a figure that can
still change while the window is open (a survivor listing ``R`` again), final once closed.

Times are receive times in integer nanoseconds on one clock; feed the inputs in receive
order, and at equal times statuses before liveliness changes before events.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

from anicov.wire import Status


@dataclass
class _Survivor:
    """One other robot's record for a failure of robot ``R``."""

    listed: bool  # its latest status counted lists R
    had: bool  # some status counted listed R
    drop_ns: int | None = None  # its first status after the last one listing R


@dataclass
class Failure:
    """One failure being watched (see the module docstring; times in ns).

    Attributes
    ----------
    robot : int
    announced_ns : int
        The event's receive time, or the token's vanishing for an unannounced loss.
    start_ns : int
        The window's start.
    name : str or None
        The event's name; None for a token loss (``lost`` of the detector).
    end_ns : int or None
        The window's end; None while it is open.
    noted : bool
        Whether :meth:`FailureDetector.take_detected` gave it already (or an unannounced
        loss is explained by an announced failure of the same robot).
    """

    robot: int
    announced_ns: int
    start_ns: int
    name: str | None
    end_ns: int | None = None
    noted: bool = False
    survivors: dict[int, _Survivor] = field(default_factory=dict, repr=False)


class FailureDetector:
    """Every failure of a swarm and when its survivors dropped the robot (module docstring).

    Attributes
    ----------
    failures : list of Failure
        The announced failures, in order.
    lost : list of Failure
        Every token loss, each watched from its vanishing, in order.
    """

    def __init__(self) -> None:
        self.failures: list[Failure] = []
        self.lost: list[Failure] = []
        self._open: list[Failure] = []
        self._token_down: dict[int, Failure] = {}  # robot -> its loss while the token is gone
        self._neighbours: dict[int, list[int]] = {}  # robot -> its latest status's
        self._history: dict[int, list[tuple[int, bool]]] = {}  # robot -> (ns, alive) changes
        self._last_down_ns: dict[int, int] = {}

    def _snapshot(self, robot: int) -> dict[int, _Survivor]:
        return {
            other: _Survivor(listed=robot in listed, had=robot in listed)
            for other, listed in self._neighbours.items()
            if other != robot
        }

    def on_status(self, status: Status, time_ns: int) -> None:
        """Agent ``status.robot``'s status, received at ``time_ns``."""
        other = status.robot
        listed = status.neighbours.tolist()
        self._neighbours[other] = listed
        down_ns = self._last_down_ns.get(other)
        for failure in self._open:
            if failure.robot == other or (down_ns is not None and down_ns > failure.start_ns):
                continue  # its own status, or a survivor failed since: its record ends there
            record = failure.survivors.get(other)
            if record is None:
                record = failure.survivors[other] = _Survivor(listed=False, had=False)
            if failure.robot in listed:
                record.listed = record.had = True
                record.drop_ns = None
            elif record.listed:
                record.listed, record.drop_ns = False, time_ns

    def on_change(self, robot: int, alive: bool, time_ns: int, token: bool) -> None:
        """Robot ``robot`` came back (``alive``) or went down at ``time_ns``.

        ``token``: the change is its liveliness token (else a failure event, which
        :meth:`announce` then announces). A token's return ends the robot's windows.
        """
        self._history.setdefault(robot, []).append((time_ns, alive))
        if not alive:
            self._last_down_ns[robot] = time_ns
        if not token:
            return
        if alive:
            self.on_recovery(robot, time_ns)
            self._token_down.pop(robot, None)
            return
        previous = self._token_down.get(robot)
        if previous is not None:
            self._close(previous, time_ns)
        loss = Failure(robot, time_ns, time_ns, None, survivors=self._snapshot(robot))
        # a hung robot's token goes a lease after its announced failure: nothing new
        loss.noted = any(f.robot == robot and f.name is not None for f in self._open)
        self._token_down[robot] = loss
        self._open.append(loss)
        self.lost.append(loss)

    def announce(self, robot: int, time_ns: int, name: str) -> Failure:
        """A failure of ``robot`` announced at ``time_ns`` by the event ``name``."""
        loss = self._token_down.get(robot)
        if loss is not None and loss.end_ns is None:  # its token went first: from then
            failure = Failure(
                robot,
                time_ns,
                loss.start_ns,
                name,
                noted=loss.noted,
                survivors=copy.deepcopy(loss.survivors),
            )
            loss.noted = True
        else:
            failure = Failure(robot, time_ns, time_ns, name, survivors=self._snapshot(robot))
        self._open.append(failure)
        self.failures.append(failure)
        return failure

    def on_recovery(self, robot: int, time_ns: int) -> None:
        """``robot`` is back at ``time_ns``: its windows announced before then end."""
        for failure in [f for f in self._open if f.robot == robot and f.announced_ns < time_ns]:
            self._close(failure, time_ns)

    def finish(self, time_ns: int) -> None:
        """The run stopped at ``time_ns``: every open window ends."""
        for failure in list(self._open):
            self._close(failure, time_ns)

    def _close(self, failure: Failure, time_ns: int) -> None:
        failure.end_ns = time_ns
        self._open.remove(failure)

    def _alive_at(self, robot: int, time_ns: int) -> bool:
        state = True
        for t, alive in self._history.get(robot, ()):
            if t > time_ns:
                break
            state = alive
        return state

    def _drops(self, failure: Failure) -> list[int | None]:
        """When each survivor that had the robot as a neighbour dropped it (None: not yet)."""
        start_ns, end_ns = failure.start_ns, failure.end_ns
        drops: list[int | None] = []
        for other, record in failure.survivors.items():
            if not record.had or not self._alive_at(other, start_ns):
                continue
            death = next(
                (t for t, alive in self._history.get(other, ()) if t > start_ns and not alive),
                None,
            )
            if record.drop_ns is None and death is not None and (end_ns is None or death <= end_ns):
                continue  # failed itself before it dropped the robot
            drops.append(record.drop_ns)
        return drops

    def detection_s(self, failure: Failure) -> float | None:
        """Seconds from the start of ``failure`` until every survivor had dropped it.

        None while one has not (or if none had the robot as a neighbour).
        """
        drops = self._drops(failure)
        if not drops or None in drops:
            return None
        return (max(drops) - failure.start_ns) * 1e-9

    def find(self, robot: int, announced_ns: int) -> Failure | None:
        """The failure of ``robot`` announced at ``announced_ns`` (an event, else a loss)."""
        return next(
            (
                f
                for f in (*self.failures, *self.lost)
                if f.robot == robot and f.announced_ns == announced_ns
            ),
            None,
        )

    def take_detected(self) -> list[tuple[Failure, float, int]]:
        """The open failures detected since the last call.

        Each with its ``detection_s`` and how many survivors had the robot as a neighbour;
        each failure once (a token loss that an announced failure explains, never).
        """
        found = []
        for failure in self._open:
            if not failure.noted:
                drops = self._drops(failure)
                if drops and None not in drops:
                    failure.noted = True
                    found.append((failure, (max(drops) - failure.start_ns) * 1e-9, len(drops)))
        return found
