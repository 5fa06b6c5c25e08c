"""The order in which a scenario's ``[[events]]`` fire (pure; time is an argument).

Events fire in list order, each once its own trigger holds after the previous one has
fired: ``at_s`` when simulated time reaches it, ``at = "converged"`` when the swarm has
been converged (as :class:`deploy.monitor.SwarmView` defines it) for
``run.converged_for_s``. An action with ``duration_s`` is undone that many simulated
seconds later (``kill`` -> ``restart``, ``stop_tracker`` -> ``start_tracker``), whatever
the later events do.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from deploy.scenario import ScheduledEvent

UNDO = {"kill": "restart", "stop_tracker": "start_tracker"}


@dataclass(frozen=True)
class Action:
    """One thing for the launcher to do now.

    Attributes
    ----------
    action : str
        ``"kill"``, ``"restart"``, ``"stop_tracker"`` or ``"start_tracker"``.
    robot : int, str or None
        Robot id, a selector such as ``"bottom"`` (resolved by the launcher), or None.
    trigger : str
        Why it fires now, for the event record (``"at_s=12"``, ``"converged"``, ...).
    duration_s : float or None
        Undo the action this many simulated seconds later.
    """

    action: str
    robot: int | str | None
    trigger: str
    duration_s: float | None = None


class Schedule:
    """The events still to fire, and the undo actions pending."""

    def __init__(self, events: Sequence[ScheduledEvent]) -> None:
        self._events = list(events)
        self._undo: list[tuple[float, Action]] = []

    @property
    def done(self) -> bool:
        """Whether every event has fired and no undo is pending."""
        return not self._events and not self._undo

    def due(self, sim_s: float, converged: bool) -> list[Action]:
        """Actions due at ``sim_s``; ``converged``: the swarm has held converged long enough.

        At most one scenario event is returned per call, so the caller can apply it (and
        reset its convergence clock) before the next one is considered.
        """
        ready = [item for item in self._undo if item[0] <= sim_s]
        self._undo = [item for item in self._undo if item[0] > sim_s]
        actions = [action for _, action in sorted(ready, key=lambda item: item[0])]
        if self._events:
            event = self._events[0]
            if event.at_converged and converged:
                trigger = "converged"
            elif event.at_s is not None and sim_s >= event.at_s:
                trigger = f"at_s={event.at_s:g}"
            else:
                return actions
            self._events.pop(0)
            actions.append(Action(event.action, event.robot, trigger, event.duration_s))
        return actions

    def undo_later(self, action: Action, robot: int | None, sim_s: float) -> None:
        """Schedule the undo of ``action`` (applied at ``sim_s`` to ``robot``), if timed."""
        if action.duration_s is not None:
            undo = Action(UNDO[action.action], robot,
                          f"{action.duration_s:g} s after {action.action}")
            self._undo.append((sim_s + action.duration_s, undo))
