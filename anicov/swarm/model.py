"""The swarm as its messages tell it: convergence and failure detection, one set of rules.

:class:`SwarmModel` is fed agent statuses, liveliness changes and launcher events in
receive order (the report replays a recording through it, :func:`replay`; the viewer
feeds it live or from a recording) and holds a :class:`~anicov.swarm.view.SwarmView`
(``converged``) and a :class:`~anicov.swarm.detection.FailureDetector` (``detection_s``):

- a failure event (:data:`FAILURES`) counts the robot down (before its token goes: a
  hung robot's token stays up for a lease) and announces its failure;
- a recovery event (:data:`RECOVERIES`) ends the robot's failure windows;
- every action (:data:`ACTIONS`) is an event after which only newer statuses count for
  convergence;
- :data:`RUN_STOP` ends every window and freezes the model: the agents then leave in
  order, and their vanishing tokens are no failures.
"""

from __future__ import annotations

from collections.abc import Iterable

from anicov.swarm.detection import Failure, FailureDetector
from anicov.swarm.view import SwarmView
from anicov.wire import Event, Status

SCHEDULED = (
    "kill",
    "restart",
    "hang",
    "resume",
    "stop_tracker",
    "start_tracker",
    "kill_density",
    "start_density",
)
"""What a scenario's ``[[events]]`` may schedule (the launcher carries them out)."""
ACTIONS = (*SCHEDULED, "exit", "respawn", "lost", "found")
"""The launcher's actions: the scheduled ones (:data:`SCHEDULED`), and processes that
exited by themselves (``exit``: an agent the survivors must do without) or were
respawned; and, in a run on external robots, a robot whose tracked poses stopped
(``lost``) or came back (``found``, :func:`anicov.swarm.recording.pose_losses`)."""
FAILURES = ("kill", "hang", "exit", "lost")
"""Events after which the survivors must drop a robot (a hung one: once its lease ends)."""
RECOVERIES = ("restart", "resume", "respawn", "found")
"""Events that bring a robot back: the end of its failure's window."""
RUN_STOP = "run_stop"
"""The launcher's stop: what follows is the orderly end of the run."""


class SwarmModel:
    """Convergence and failure detection of one swarm (module docstring).

    Times are receive times, integer nanoseconds on one clock.
    """

    def __init__(self) -> None:
        self.view = SwarmView()
        self.detector = FailureDetector()
        self.stopped_ns: int | None = None

    def on_status(self, status: Status, time_ns: int) -> None:
        """An agent's status."""
        if self.stopped_ns is None:
            self.view.on_status(status, time_ns * 1e-9)
            self.detector.on_status(status, time_ns)

    def on_liveliness(self, robot: int, alive: bool, time_ns: int) -> None:
        """Robot ``robot``'s liveliness token appeared (True) or vanished (False)."""
        if self.stopped_ns is None:
            self.view.on_liveliness(robot, alive)
            self.detector.on_change(robot, alive, time_ns, token=True)

    def on_event(self, event: Event, time_ns: int) -> None:
        """A launcher event (others than :data:`ACTIONS` and :data:`RUN_STOP` change nothing)."""
        if self.stopped_ns is not None:
            return
        if event.name == RUN_STOP:
            self.finish(time_ns)
            return
        if event.name not in ACTIONS:
            return
        if event.robot is not None and event.name in FAILURES:
            self.view.on_liveliness(event.robot, False)
            self.detector.on_change(event.robot, False, time_ns, token=False)
            self.detector.announce(event.robot, time_ns, event.name)
        elif event.robot is not None and event.name in RECOVERIES:
            self.detector.on_recovery(event.robot, time_ns)
            if event.name == "found":  # its poses are back: so is it, whatever its token did
                self.view.on_liveliness(event.robot, True)
        self.view.mark(time_ns * 1e-9)

    def finish(self, time_ns: int) -> None:
        """The end (the stop, or the end of a recording): every window ends, nothing more."""
        if self.stopped_ns is None:
            self.detector.finish(time_ns)
            self.stopped_ns = time_ns

    @property
    def converged(self) -> bool:
        """:attr:`SwarmView.converged` (frozen at the stop)."""
        return self.view.converged

    def detections(self) -> list[tuple[Failure, float | None]]:
        """Every announced failure with its ``detection_s`` (None: not detected), in order."""
        return [(f, self.detector.detection_s(f)) for f in self.detector.failures]


def replay(
    statuses: Iterable[tuple[int, Status]],
    liveliness: Iterable[tuple[int, int, bool]],
    events: Iterable[tuple[int, Event]],
    until_ns: int,
) -> SwarmModel:
    """A :class:`SwarmModel` fed a recording's messages up to ``until_ns``, then finished.

    ``statuses`` ``(log_ns, status)``, ``liveliness`` ``(log_ns, robot, alive)`` and
    ``events`` ``(log_ns, event)``, each in receive order; merged by receive time, at equal
    times statuses, then tokens, then events.
    """
    model = SwarmModel()
    stream = sorted(
        [(t, 0, s) for t, s in statuses]
        + [(t, 1, (r, a)) for t, r, a in liveliness]
        + [(t, 2, e) for t, e in events],
        key=lambda entry: (entry[0], entry[1]),
    )
    for time_ns, kind, item in stream:
        if time_ns > until_ns:
            break
        if kind == 0:
            model.on_status(item, time_ns)
        elif kind == 1:
            model.on_liveliness(*item, time_ns)
        else:
            model.on_event(item, time_ns)
    model.finish(until_ns)
    return model
