"""The agent's publication schedules and frame-gap counting (pure, no Zenoh)."""

from __future__ import annotations

from agents.policy import FrameGaps, SensorSchedule, StatusSchedule
from anicov.geometry import Sensor

FLAGS = ((1, 2), True, False, False)


def test_status_is_due_at_its_rate_with_half_a_tick_of_slack():
    schedule = StatusSchedule(period_s=0.2, control_period_s=0.1, start_s=0.0)
    ticks = [round(0.1 * k, 10) for k in range(11)]
    due = [t for t in ticks if schedule.due(FLAGS, t)]
    assert due[0] == 0.0  # the first tick publishes (its flags are new, and it is on time)
    assert due == [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]
    # Equal rates: a tick a little early still publishes, every tick.
    schedule = StatusSchedule(period_s=0.1, control_period_s=0.1, start_s=0.0)
    assert all(schedule.due(FLAGS, 0.1 * k - 0.03) for k in range(1, 20))


def test_status_is_due_when_the_flags_change_and_restarts_after_a_stall():
    schedule = StatusSchedule(period_s=1.0, control_period_s=0.1, start_s=0.0)
    assert schedule.due(FLAGS, 0.0)
    assert not schedule.due(FLAGS, 0.1)
    assert schedule.due(((1, 3), True, False, False), 0.2)  # a neighbour changed
    assert not schedule.due(((1, 3), True, False, False), 0.3)
    assert schedule.due(((1, 3), True, True, False), 0.4)  # converged
    assert schedule.due(((1, 3), True, True, False), 5.0)  # after a stall: due once...
    assert not schedule.due(((1, 3), True, True, False), 5.5)  # ...then from now on
    assert schedule.due(((1, 3), True, True, False), 6.0)


def test_sensor_state_is_due_on_a_change_a_new_tile_or_its_period():
    schedule = SensorSchedule(period_s=0.5)
    sensor = Sensor(2.0, 1.0, 1.0, 0.3)
    assert schedule.due(sensor, (0, 0), 0.0)
    assert not schedule.due(sensor, (0, 0), 0.1)
    assert not schedule.due(Sensor(2.0, 1.0, 1.0, 0.3 + 1e-12), (0, 0), 0.2)  # noise
    assert schedule.due(Sensor(2.0, 1.0, 1.0, 0.31), (0, 0), 0.2)
    assert schedule.due(Sensor(2.0, 1.0, 1.0, 0.31), (1, 0), 0.3)
    assert not schedule.due(Sensor(2.0, 1.0, 1.0, 0.31), (1, 0), 0.7)
    assert schedule.due(Sensor(2.0, 1.0, 1.0, 0.31), (1, 0), 0.8)


def test_frame_gaps_count_the_frames_never_taken_per_tile():
    gaps = FrameGaps()
    assert gaps.taken((0, 0), 10) == 0  # the first frame of a subscription
    assert gaps.taken((0, 0), 11) == 0
    assert gaps.taken((0, 0), 15) == 3  # 12, 13, 14 overwritten unseen
    assert gaps.taken((0, 0), 14) == 0  # an older frame arriving late
    assert gaps.taken((0, 0), 16) == 0
    assert gaps.taken((1, 0), 40) == 0  # tiles are counted apart
    gaps.forget((0, 0))
    assert gaps.taken((0, 0), 30) == 0  # re-declared: starts over
    gaps.forget()
    assert gaps.taken((1, 0), 45) == 0


def test_presence_leaves_while_a_seen_robot_is_stale_only_when_asked():
    from agents.policy import Presence

    leaving = Presence(leave_when_lost=True)
    assert leaving.holds(seen=False, stale=True)  # not seen yet: the start, not a loss
    assert leaving.holds(seen=True, stale=False)
    assert not leaving.holds(seen=True, stale=True)  # its poses stopped
    assert leaving.holds(seen=True, stale=False)  # back
    staying = Presence(leave_when_lost=False)
    assert staying.holds(seen=True, stale=False) and staying.holds(seen=True, stale=True)
