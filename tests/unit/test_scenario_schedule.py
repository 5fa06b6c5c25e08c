"""When scenario events fire (deploy.schedule), and the launcher's swarm view (deploy.monitor)."""

from __future__ import annotations

import numpy as np
import pytest

from anicov.wire import Status
from deploy.monitor import ConvergedHold, SimClock, SwarmView
from deploy.scenario import ScheduledEvent
from deploy.schedule import Schedule


def event(action, at_s=None, robot=None, duration_s=None):
    return ScheduledEvent(action, at_s, at_s is None, robot, duration_s)


def test_events_fire_in_order_each_on_its_own_trigger():
    schedule = Schedule([event("kill", None, "bottom"), event("stop_tracker", 5.0)])
    assert schedule.due(10.0, converged=False) == []  # the first waits for convergence
    (kill,) = schedule.due(11.0, converged=True)
    assert (kill.action, kill.robot, kill.trigger) == ("kill", "bottom", "converged")
    (stop,) = schedule.due(11.1, converged=False)  # at_s = 5 passed while waiting
    assert (stop.action, stop.trigger) == ("stop_tracker", "at_s=5")
    assert schedule.done


def test_a_timed_action_is_undone_after_its_duration():
    schedule = Schedule([event("kill", 2.0, 1, duration_s=3.0)])
    (kill,) = schedule.due(2.0, converged=False)
    schedule.undo_later(kill, 1, 2.0)
    assert not schedule.done
    assert schedule.due(4.9, converged=False) == []
    (restart,) = schedule.due(5.0, converged=False)
    assert (restart.action, restart.robot) == ("restart", 1)
    assert schedule.done


def status(robot, converged=True, neighbours=(), position=(0.0, 0.0), centroid=(0.0, 0.0)):
    return Status(robot=robot, seq=0, stamp_s=0.0, position=position, centroid=centroid,
                  mass=1.0, cost=0.5, cell=np.zeros((0, 2)), neighbours=list(neighbours),
                  certified=True, converged=converged, stale=False, drops={}, rate_hz=10.0)


def test_converged_needs_fresh_statuses_that_no_longer_count_the_dead():
    view = SwarmView()
    for robot in (0, 1, 2):
        view.on_liveliness(robot, True)
        view.on_status(status(robot, neighbours=[r for r in (0, 1, 2) if r != robot]), 1.0)
    assert view.converged and view.cost == pytest.approx(1.5)
    view.on_liveliness(2, False)
    view.mark(2.0)  # the kill
    assert not view.converged  # statuses older than the event
    view.on_status(status(0, neighbours=[1, 2]), 2.1)
    view.on_status(status(1, neighbours=[0]), 2.1)
    assert not view.converged  # robot 0 still counts robot 2
    view.on_status(status(0, neighbours=[1]), 2.2)
    assert view.converged and view.dead == {2} and view.cost == pytest.approx(1.0)
    view.on_status(status(1, converged=False, position=(1.0, 0.0)), 2.3)
    assert not view.converged and view.max_offset_m == pytest.approx(1.0)


def test_the_sim_clock_extrapolates_the_newest_stamp_and_never_goes_back():
    clock = SimClock(time_scale=4.0)
    assert clock.now(100.0) == 0.0
    clock.observe(2.0, 100.0)
    assert clock.now(100.5) == pytest.approx(4.0)
    clock.observe(1.0, 100.6)  # an older stamp (e.g. a late frame) is ignored
    assert clock.now(100.6) == pytest.approx(4.4)
    clock.observe(3.0, 100.7)  # the world lagged behind the estimate
    assert clock.now(100.7) == pytest.approx(4.4)  # held, not rewound


def test_the_hold_counts_only_an_unbroken_streak():
    hold = ConvergedHold()
    assert hold.update(True, 1.0) == 0.0
    assert hold.update(True, 2.5) == pytest.approx(1.5)
    assert hold.update(False, 3.0) == 0.0
    assert hold.update(True, 4.0) == 0.0
    hold.reset()
    assert hold.update(True, 5.0) == 0.0
