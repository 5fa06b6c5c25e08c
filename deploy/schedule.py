"""The order in which a scenario's ``[[events]]`` and ``[chaos]`` fire.

Pure: time is an argument.

Events fire in list order, each once its own trigger holds after the previous one has
fired: ``at_s`` when simulated time reaches it, ``at = "converged"`` when the swarm has
been converged (as :class:`anicov.swarm.SwarmView` defines it) for
``run.converged_for_s``. An action with ``duration_s`` is undone that many simulated
seconds later (``kill`` -> ``restart``, ``hang`` -> ``resume``, ``stop_tracker`` ->
``start_tracker``), whatever the later events do.

The faults of ``[chaos]`` (:func:`chaos_actions`) are drawn once, from the scenario's
seed, and fire at their own times, beside the events' chain.
"""

from __future__ import annotations

import math
import random
from collections.abc import Sequence
from dataclasses import dataclass

from deploy.scenario import Chaos, ScheduledEvent

UNDO = {
    "kill": "restart",
    "hang": "resume",
    "stop_tracker": "start_tracker",
    "kill_density": "start_density",
}


@dataclass(frozen=True)
class Action:
    """One thing for the launcher to do now.

    Attributes
    ----------
    action : str
        ``"kill"``, ``"restart"``, ``"hang"``, ``"resume"``, ``"stop_tracker"``,
        ``"start_tracker"``, ``"kill_density"`` or ``"start_density"``.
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


def chaos_actions(chaos: Chaos, n: int) -> list[tuple[float, Action]]:
    """The faults of ``chaos`` for ``n`` robots: ``(sim time, action)``, in time order.

    Fault ``k`` (0, 1, ...) fires at ``start_s + k * period_s`` while that is before
    ``until_s``: its kind drawn from ``chaos.faults``, then its robot from ``0 .. n-1``,
    with one ``random.Random(chaos.seed)``. ``kill`` and ``hang`` carry ``down_s`` (the
    launcher's undo restarts or resumes the robot). The ``tracker_restarts`` tracker
    stops (each ``tracker_down_s``) fall halfway between two faults, spread evenly over
    them: after faults ``round((j + 1) * F / (R + 1)) - 1`` of the ``F`` faults, for
    ``j < R``. No chaos: ``[]``.
    """
    if not chaos.enabled:
        return []
    rng = random.Random(chaos.seed)
    start = chaos.period_s if chaos.start_s is None else chaos.start_s
    until = math.inf if chaos.until_s is None else chaos.until_s
    actions: list[tuple[float, Action]] = []
    k = 0
    while start + k * chaos.period_s < until:
        at_s = start + k * chaos.period_s
        fault = rng.choice(chaos.faults)
        robot = rng.randrange(n)
        down = chaos.down_s if fault in UNDO else None
        actions.append((at_s, Action(fault, robot, f"chaos #{k}", down)))
        k += 1
    for j in range(chaos.tracker_restarts):
        after = max(0, round((j + 1) * k / (chaos.tracker_restarts + 1)) - 1)
        at_s = start + (after + 0.5) * chaos.period_s
        actions.append(
            (at_s, Action("stop_tracker", None, f"chaos tracker #{j}", chaos.tracker_down_s))
        )
    return sorted(actions, key=lambda item: item[0])


class Schedule:
    """The events still to fire, the chaos still to come and the undo actions pending."""

    def __init__(
        self, events: Sequence[ScheduledEvent], chaos: Sequence[tuple[float, Action]] = ()
    ) -> None:
        self._events = list(events)
        self._chaos = sorted(chaos, key=lambda item: item[0])
        self._undo: list[tuple[float, Action]] = []

    @property
    def done(self) -> bool:
        """Whether every event and fault has fired and no undo is pending."""
        return not self._events and not self._chaos and not self._undo

    def due(self, sim_s: float, converged: bool) -> list[Action]:
        """Actions due at ``sim_s``; ``converged``: the swarm has held converged long enough.

        Undo actions and chaos faults come first, in time order (an undo before a fault due
        at the same time); then at most one scenario event per call, so the caller can
        apply it (and reset its convergence clock) before the next one is considered.
        """
        ready = [item for item in self._undo if item[0] <= sim_s]
        self._undo = [item for item in self._undo if item[0] > sim_s]
        faults = [item for item in self._chaos if item[0] <= sim_s]
        self._chaos = self._chaos[len(faults) :]
        timed = [(t, 0, a) for t, a in ready] + [(t, 1, a) for t, a in faults]
        actions = [action for _, _, action in sorted(timed, key=lambda item: item[:2])]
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
            undo = Action(
                UNDO[action.action], robot, f"{action.duration_s:g} s after {action.action}"
            )
            self._undo.append((sim_s + action.duration_s, undo))
