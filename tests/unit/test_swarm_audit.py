"""The run audit (anicov.swarm.audit): rejoins whatever the order of token and event."""

from __future__ import annotations

import json

import numpy as np
import pytest

from anicov.swarm import audit
from anicov.swarm.recording import Recording, Sequences, Truth
from anicov.wire import Event
from tests.unit.test_view_scene import status

LEASE_S = 4.0
S = 10**9  # ns per second; the truth maps 1 s of receive time to 1 s of sim time


def recording(events, tokens, statuses) -> Recording:
    """Robot 3's story: ``events`` (name, s), ``tokens`` (s, alive), ``statuses`` (s)."""
    return Recording(
        scenario_text="",
        metadata={},
        pose_source="truth",
        truth=Truth(
            np.array([0, 100 * S]),
            np.array([0.0, 100.0]),
            np.array([3]),
            np.zeros((2, 1, 2)),
            np.zeros((2, 1)),
            np.full((2, 1), np.nan),
            np.array([0, 1]),
        ),
        statuses=[(round(t * S), status(3, seq=k)) for k, t in enumerate(statuses)],
        liveliness=sorted((round(t * S), 3, alive) for t, alive in tokens),
        events=sorted(
            (
                round(t * S),
                Event(stamp_s=t, name=name, robot=3, detail=json.dumps({"trigger": "chaos"})),
            )
            for name, t in events
        ),
        collisions=set(),
        counts={},
        complete=True,
        frame_to_command_ns=np.zeros(0, dtype=np.int64),
        sequences=Sequences(np.zeros(0, dtype=np.int64), None, np.zeros(0, dtype=np.int64), {}),
    )


@pytest.mark.parametrize("token_s", [20.629, 20.63, 20.631])  # before, with, after the event
def test_a_resumed_robot_rejoins_whether_its_token_or_the_event_is_recorded_first(token_s):
    # as robot 4 of the failed soak: hung at 12.6 s, its token gone a lease later,
    # resumed at 20.63 s, back at once
    run = recording(
        events=[("hang", 12.6), ("resume", 20.63), ("kill", 40.0)],
        tokens=[(0.0, True), (17.6, False), (token_s, True)],
        statuses=[1.0, 12.5, token_s + 0.002],
    )
    (row,) = audit.rejoins(run, LEASE_S)
    assert row["token_s"] == pytest.approx(token_s - 20.63, abs=1e-6)
    assert row["status_s"] == pytest.approx(token_s + 0.002 - 20.63, abs=1e-6)
    assert row["deadline_s"] == pytest.approx(40.0 - 20.63)
    assert audit.rejoined(row)
    ((robot, hang_s), back_s), *_ = audit.returns_of(run, LEASE_S).items()
    assert (robot, hang_s, back_s) == (3, pytest.approx(12.6), pytest.approx(token_s, abs=1e-6))


@pytest.mark.parametrize("token_s", [24.99, 25.01])
def test_a_killed_robot_rejoins_with_its_new_token_after_the_old_one_went(token_s):
    # the kill's token vanishes just before the launcher announces it; restarted at 25 s
    run = recording(
        events=[("kill", 17.0), ("restart", 25.0)],
        tokens=[(0.0, True), (16.999, False), (token_s, True)],
        statuses=[16.9, token_s + 0.5],
    )
    (row,) = audit.rejoins(run, LEASE_S)
    assert row["token_s"] == pytest.approx(token_s - 25.0, abs=1e-6)
    assert row["status_s"] == pytest.approx(token_s + 0.5 - 25.0, abs=1e-6)


def test_a_robot_whose_token_never_came_back_did_not_rejoin():
    run = recording(
        events=[("kill", 17.0), ("restart", 25.0)],
        tokens=[(0.0, True), (17.001, False)],
        statuses=[16.9],
    )
    (row,) = audit.rejoins(run, LEASE_S)
    assert row["token_s"] is None and row["status_s"] is None and not audit.rejoined(row)


def test_a_restart_of_a_running_robot_counts_from_its_old_token_going():
    # the old process's token goes 0.4 s after the event, the new one is up 1.5 s later
    run = recording(
        events=[("restart", 30.0)],
        tokens=[(0.0, True), (30.4, False), (31.9, True)],
        statuses=[29.9, 30.2, 32.0],
    )
    (row,) = audit.rejoins(run, LEASE_S)
    assert row["token_s"] == pytest.approx(1.9, abs=1e-6)
    assert row["status_s"] == pytest.approx(2.0, abs=1e-6)  # not the old one's at 30.2 s


def test_spurious_token_losses_are_those_no_fault_explains():
    run = recording(
        events=[("hang", 12.6), ("resume", 20.63)],
        tokens=[(0.0, True), (17.6, False), (20.63, True), (50.0, False), (50.5, True)],
        statuses=[],
    )
    assert audit.spurious_token_losses(run, LEASE_S) == [{"robot": 3, "log_ns": 50 * S}]
