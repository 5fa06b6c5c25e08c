"""When the agent publishes, and what it counts of what it missed: pure, no Zenoh.

The node (:mod:`agents.node`) asks these at every tick; times are arguments, on the
agent's monotonic clock, seconds.

- :class:`StatusSchedule`: the status at ``status_rate_hz`` and on any tick where what
  it reports of the swarm changed (neighbours and flags);
- :class:`SensorSchedule`: the own sensor state on every change and every period;
- :class:`FrameGaps`: the pose frames a one-slot ring overwrote before a tick could take
  them, from the gaps in each tile's frame numbers.
"""

from __future__ import annotations

import math

from anicov.geometry import Sensor


class StatusSchedule:
    """The status is due every ``period_s``, and on a tick whose flags changed.

    A tick within half a control period of the next due time counts as due, so that a
    status rate equal to the control rate publishes on every tick despite jitter. After a
    stall (a due time already in the past) the schedule restarts from now instead of
    catching up.

    Parameters
    ----------
    period_s : float
        Status period, seconds (> 0).
    control_period_s : float
        Control period, seconds (> 0).
    start_s : float
        When the first status is due.
    """

    def __init__(self, period_s: float, control_period_s: float, start_s: float) -> None:
        self._period_s = period_s
        self._slack_s = 0.5 * control_period_s
        self._next_s = start_s
        self._last_flags: tuple | None = None

    def due(self, flags: tuple, now_s: float) -> bool:
        """Whether to publish at ``now_s``, given the tick's ``flags``.

        ``flags`` is any comparable tuple (neighbours, certified, converged, stale); a change
        makes it due. If due by time, the schedule moves on.
        """
        changed, self._last_flags = flags != self._last_flags, flags
        on_time = now_s >= self._next_s - self._slack_s
        if on_time:
            self._next_s += self._period_s
            if self._next_s < now_s:
                self._next_s = now_s + self._period_s
        return on_time or changed


class SensorSchedule:
    """When to publish the own sensor state: on every change and every ``period_s``.

    Parameters
    ----------
    period_s : float
        Longest time between two publications, on the caller's clock, seconds (> 0).
    tolerance_rad : float
        An orientation change up to this is no change (numerical noise), radians.
    """

    def __init__(self, period_s: float, tolerance_rad: float = 1e-9) -> None:
        self._period_s = period_s
        self._tolerance_rad = tolerance_rad
        self._last: tuple[Sensor, tuple] | None = None
        self._next_s = -math.inf

    def due(self, sensor: Sensor, tile: tuple[int, int], now_s: float) -> bool:
        """Whether to publish ``sensor``, seen from ``tile``, at ``now_s``.

        If so the schedule counts it as published.
        """
        last = self._last
        changed = (
            last is None
            or last[1] != tile
            or any(getattr(sensor, name) != getattr(last[0], name) for name in ("a", "b", "c"))
            or abs(sensor.theta - last[0].theta) > self._tolerance_rad
        )
        if not (changed or now_s >= self._next_s):
            return False
        self._last = (sensor, tile)
        self._next_s = now_s + self._period_s
        return True


class FrameGaps:
    """Frames of each tile that were never taken: every tile gets every frame number.

    A subscription declared anew (the tile left and came back, or the every-tile one
    replaced) starts over: :meth:`forget` it.
    """

    def __init__(self) -> None:
        self._newest: dict[object, int] = {}

    def taken(self, tile, seq: int) -> int:
        """Record that frame ``seq`` of ``tile`` was taken; the number of frames skipped.

        That is how many frames between it and the newest taken before were skipped (0 for
        the first one, or an older frame).
        """
        newest = self._newest.get(tile)
        if newest is None or seq > newest:
            self._newest[tile] = seq
        return 0 if newest is None else max(0, seq - newest - 1)

    def forget(self, tile=None) -> None:
        """Start ``tile`` over (None: every tile)."""
        if tile is None:
            self._newest.clear()
        else:
            self._newest.pop(tile, None)


class Presence:
    """Whether an agent holds its liveliness token: it leaves the swarm while its robot is lost.

    With ``leave_when_lost`` (robots that publish their own poses: ``[tracker] source =
    "ros2"``, where poses that stop mean a robot that stopped), an agent that has seen its
    robot drops its token while the own pose is stale and declares it again once a fresh
    pose comes: the swarm, the launcher and the report then count the robot as failed, as
    if its agent had died. Without it (a camera: a dark camera is no lost robot) the token
    is held for the agent's life.

    Parameters
    ----------
    leave_when_lost : bool
    """

    def __init__(self, leave_when_lost: bool) -> None:
        self._leave_when_lost = leave_when_lost
        self._seen = False

    def holds(self, seen: bool, stale: bool) -> bool:
        """Whether to hold the token after a tick that has (``seen``) or lacks an own pose."""
        self._seen |= seen
        return not (self._leave_when_lost and self._seen and stale)
