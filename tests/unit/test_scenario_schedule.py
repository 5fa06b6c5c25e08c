"""When scenario events fire (deploy.schedule), and the launcher's swarm view (anicov.swarm)."""

from __future__ import annotations

import numpy as np
import pytest

from anicov.swarm import ConvergedHold, SimClock, SwarmView
from anicov.wire import Status
from deploy.scenario import Chaos, ScheduledEvent, parse_scenario
from deploy.schedule import Action, Schedule, chaos_actions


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


CHAOTIC = """
region = [[0, 0], [4, 0], [4, 3], [0, 3]]
sensor = { a = 2.0, b = 1.0 }
[robots]
poses = [[1.0, 1.0], [3.0, 2.0], [2.0, 1.5]]
[agent]
gain_1_s = 1.0
[run]
max_time_s = 100.0
[chaos]
period_s = 10.0
seed = 4
down_s = 3.0
tracker_restarts = 2
"""


def test_chaos_is_a_seeded_fault_per_period_each_undone_before_the_next():
    scenario = parse_scenario(CHAOTIC)
    chaos = scenario.chaos
    assert (chaos.start_s, chaos.until_s, chaos.faults) == (
        10.0,
        100.0,
        ("kill", "hang", "restart"),
    )
    actions = chaos_actions(chaos, scenario.n)
    faults = [(t, a) for t, a in actions if a.action != "stop_tracker"]
    assert [t for t, _ in faults] == [10.0 * k for k in range(1, 10)]  # the last before 100
    assert {a.action for _, a in faults} == {"kill", "hang", "restart"}
    assert all(0 <= a.robot < 3 for _, a in faults)
    assert all(
        a.duration_s == 3.0 if a.action in ("kill", "hang") else a.duration_s is None
        for _, a in faults
    )
    assert chaos_actions(chaos, scenario.n) == actions  # replayable from the file
    assert chaos_actions(Chaos(**{**chaos.__dict__, "seed": 5}), 3) != actions
    tracker = [(t, a.duration_s) for t, a in actions if a.action == "stop_tracker"]
    assert tracker == [(35.0, 1.0), (65.0, 1.0)]  # halfway between faults, spread out
    assert chaos_actions(Chaos(), 3) == []


def test_chaos_fires_beside_the_events_and_its_undo_comes_before_the_next_fault():
    chaos = [(10.0, Action("hang", 1, "chaos #0", 5.0)), (15.0, Action("kill", 2, "chaos #1", 5.0))]
    schedule = Schedule([event("kill", None, "bottom")], chaos)
    assert schedule.due(9.0, converged=False) == []
    (hang,) = schedule.due(10.0, converged=False)  # the converged event still waits
    assert (hang.action, hang.robot) == ("hang", 1)
    schedule.undo_later(hang, 1, 10.0)
    resume, kill = schedule.due(15.0, converged=False)
    assert (resume.action, resume.robot, kill.action) == ("resume", 1, "kill")
    schedule.undo_later(kill, 2, 15.0)
    (event_kill,) = schedule.due(16.0, converged=True)
    assert (event_kill.action, event_kill.trigger) == ("kill", "converged")
    assert not schedule.done
    (restart,) = schedule.due(20.0, converged=False)
    assert (restart.action, restart.robot) == ("restart", 2)
    assert schedule.done


def status(robot, converged=True, neighbours=(), position=(0.0, 0.0), centroid=(0.0, 0.0)):
    return Status(
        robot=robot,
        seq=0,
        stamp_s=0.0,
        position=position,
        centroid=centroid,
        mass=1.0,
        cost=0.5,
        cell=np.zeros((0, 2)),
        neighbours=list(neighbours),
        certified=True,
        converged=converged,
        stale=False,
        drops={},
        rate_hz=10.0,
    )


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
