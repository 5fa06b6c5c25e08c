"""Failure detection and convergence of the swarm model (anicov.swarm), fed message by message."""

from __future__ import annotations

import pytest

from anicov.swarm import SwarmModel
from anicov.wire import Event
from tests.unit.test_view_scene import status as scene_status

MS = 10**6  # ns per millisecond


def status(robot: int, neighbours, converged: bool = False):
    return scene_status(robot, neighbours=neighbours, converged=converged)


def swarm(robots: int = 3) -> SwarmModel:
    """Every robot up, each listing every other one, at t = 0."""
    model = SwarmModel()
    for robot in range(robots):
        model.on_liveliness(robot, True, 0)
    for robot in range(robots):
        model.on_status(status(robot, [r for r in range(robots) if r != robot]), 1 * MS)
    return model


def only(model: SwarmModel) -> float | None:
    ((_, detected_s),) = model.detections()
    return detected_s


def test_a_token_gone_before_the_kill_event_starts_the_window():
    model = swarm()
    model.on_liveliness(2, False, 10 * MS)
    model.on_event(Event(stamp_s=0.0, name="kill", robot=2), 60 * MS)
    model.on_status(status(0, [1]), 70 * MS)
    assert only(model) is None  # robot 1 still lists it
    model.on_status(status(1, [0]), 90 * MS)
    assert only(model) == pytest.approx(0.080)  # from the token, not the event


def test_a_survivor_listing_the_robot_again_moves_the_figure_until_the_window_ends():
    model = swarm()
    model.on_event(Event(stamp_s=0.0, name="kill", robot=2), 10 * MS)
    model.on_status(status(0, [1]), 20 * MS)
    model.on_status(status(1, [0]), 30 * MS)
    assert only(model) == pytest.approx(0.020)
    model.on_status(status(1, [0, 2]), 40 * MS)  # a stale pose: listed again
    model.on_status(status(1, [0]), 50 * MS)
    model.on_event(Event(stamp_s=0.0, name="run_stop"), 100 * MS)
    model.on_status(status(0, [1, 2]), 110 * MS)  # after the stop: the window has ended
    assert only(model) == pytest.approx(0.040)


def test_a_survivor_that_fails_before_dropping_the_robot_is_no_survivor():
    model = swarm()
    model.on_event(Event(stamp_s=0.0, name="kill", robot=2), 10 * MS)
    model.on_liveliness(1, False, 15 * MS)  # robot 1 dies still listing 2
    model.on_status(status(0, [1]), 20 * MS)
    assert only(model) == pytest.approx(0.010)


def test_converged_needs_statuses_after_the_last_event_and_no_dead_neighbour():
    model = swarm()
    for robot in range(3):
        model.on_status(status(robot, [r for r in range(3) if r != robot], True), 2 * MS)
    assert model.converged
    model.on_event(Event(stamp_s=0.0, name="kill", robot=2), 10 * MS)
    assert not model.converged  # no status since the kill
    model.on_status(status(0, [1, 2], True), 20 * MS)
    model.on_status(status(1, [0], True), 20 * MS)
    assert not model.converged  # robot 0 still counts the dead robot 2
    model.on_status(status(0, [1], True), 30 * MS)
    assert model.converged
    model.on_event(Event(stamp_s=0.0, name="run_stop"), 40 * MS)
    model.on_liveliness(0, False, 50 * MS)  # the orderly end: no failure, still converged
    assert model.converged and len(model.detections()) == 1
