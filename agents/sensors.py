"""What the agent knows of its neighbours' sensors.

Pure bookkeeping, no Zenoh and no clock (times are arguments). The camera cannot see
where a sensor points, so in the general mode every agent publishes its own
:class:`~anicov.wire.SensorState` on the tile it stands in (when:
:class:`~agents.policy.SensorSchedule`), and reads those of the tiles it listens to.
"""

from __future__ import annotations

from anicov.geometry import Sensor
from anicov.wire import SensorState


class SensorBook:
    """The newest sensor state of each other robot.

    A state replaces the stored one if its ``stamp_s`` is later, or equal with a higher
    ``seq`` (an agent that restarts counts ``seq`` from 0 again, but time goes on).

    Parameters
    ----------
    own_robot : int
        This agent's robot id: its own states (echoed by a wildcard) are ignored.
    """

    def __init__(self, own_robot: int) -> None:
        self._own = own_robot
        self._states: dict[int, SensorState] = {}
        self._sensors: dict[int, Sensor] = {}

    def add(self, state: SensorState) -> bool:
        """Store ``state`` if it is newer than the one held; whether it was stored."""
        if state.robot == self._own:
            return False
        held = self._states.get(state.robot)
        if held is not None and (state.stamp_s, state.seq) <= (held.stamp_s, held.seq):
            return False
        self._states[state.robot] = state
        self._sensors[state.robot] = state.to_sensor()
        return True

    def forget(self, robot: int) -> None:
        """Drop what is known of ``robot`` (its liveliness token vanished)."""
        self._states.pop(robot, None)
        self._sensors.pop(robot, None)

    def sensor(self, robot: int) -> Sensor | None:
        """The newest sensor of ``robot``, or None if none was received."""
        return self._sensors.get(robot)

    def state(self, robot: int) -> SensorState | None:
        """The newest state of ``robot``, or None."""
        return self._states.get(robot)
