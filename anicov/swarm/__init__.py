"""The swarm model: what a run's messages say of the swarm, one set of rules (pure).

- :mod:`anicov.swarm.view`: :class:`SwarmView` (convergence), :class:`SimClock` and
  :class:`ConvergedHold` (the launcher's timing of it);
- :mod:`anicov.swarm.detection`: failure detection and its timing;
- :mod:`anicov.swarm.model`: :class:`SwarmModel`, both fed statuses, tokens and events,
  as the report and the viewer use them;
- :mod:`anicov.swarm.recording`: the recording format (``run.mcap``) and its one reader;
- :mod:`anicov.swarm.audit`: the run audit (nothing lost, rejoins, recovery).

No Zenoh and no clock in here: times are arguments. It imports :mod:`anicov.geometry`
and :mod:`anicov.wire` only, of ours.
"""

from anicov.swarm.detection import Failure, FailureDetector
from anicov.swarm.model import (
    ACTIONS,
    FAILURES,
    RECOVERIES,
    RUN_STOP,
    SCHEDULED,
    SwarmModel,
    replay,
)
from anicov.swarm.view import ConvergedHold, SimClock, SwarmView

__all__ = [
    "ACTIONS",
    "SCHEDULED",
    "FAILURES",
    "RECOVERIES",
    "RUN_STOP",
    "ConvergedHold",
    "Failure",
    "FailureDetector",
    "SimClock",
    "SwarmModel",
    "SwarmView",
    "replay",
]
