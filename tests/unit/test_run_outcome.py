"""The end of ``anicov run``: its exit code and last line (:func:`deploy.launcher.outcome`)."""

from __future__ import annotations

import logging

import pytest

from deploy.launcher import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_KILLED, EXIT_OK, outcome

CLEAN = {**{f"agent-{i}": 0 for i in range(8)}, "tracker": 0, "world": 0, "recorder": 0}
HAND_KILLED = {"agent-7": -9, "agent-2": -9, "agent-5": -15}


def test_a_clean_run_says_so():
    assert outcome("converged", CLEAN, set(), set()) == (
        EXIT_OK,
        logging.INFO,
        "run ended: converged; every process stopped cleanly",
    )


def test_a_scheduled_kill_is_intended():
    code, _, line = outcome("max_time", {**CLEAN, "agent-3": -9}, {"agent-3"}, {"agent-3"})
    assert code == EXIT_OK and line == "run ended: max_time; every process stopped cleanly"


def test_agents_killed_from_outside_are_named_and_get_their_own_exit_code():
    code, level, line = outcome("converged", {**CLEAN, **HAND_KILLED}, set(), set(HAND_KILLED))
    assert (code, level) == (EXIT_KILLED, logging.WARNING)
    assert line.startswith(
        "run ended: converged; 3 agents killed from outside by a signal, "
        "not by the schedule (agent-2 SIGKILL, agent-5 SIGTERM, agent-7 "
        "SIGKILL); the survivors went on without them; exit code 3"
    )
    assert "--allow-kills" in line and "failed" not in line


def test_allow_kills_counts_them_as_intended():
    code, level, line = outcome(
        "converged", {**CLEAN, **HAND_KILLED}, set(), set(HAND_KILLED), allow_kills=True
    )
    assert (code, level) == (EXIT_OK, logging.INFO)
    assert "3 agents killed from outside" in line and line.endswith("allowed by --allow-kills")


def test_a_failure_wins_over_kills_from_outside_and_the_line_names_both():
    codes = {**CLEAN, **HAND_KILLED, "agent-0": 1, "agent-1": -11, "agent-4": -9, "tracker": 1}
    lost = {*HAND_KILLED, "agent-0", "agent-1"}
    code, level, line = outcome("converged", codes, set(), lost, allow_kills=True)
    assert (code, level) == (EXIT_FAILED, logging.ERROR)
    assert line.startswith(
        "run failed: converged, but agent-0 exited by itself with code 1, "
        "agent-1 died of SIGSEGV, agent-4 had to be SIGKILLed at the stop, "
        "tracker exited with code 1 at the stop; 3 agents killed from outside"
    )


@pytest.mark.parametrize(
    "reason",
    [
        "world exited with code -9 (see logs/world.log)",
        "startup failed: the tracker not ready within 60 s",
    ],
)
def test_a_run_stopped_by_a_failure_fails(reason):
    code, _, line = outcome(reason, {**CLEAN, "world": -9}, set(), {"world", "agent-2"})
    assert code == EXIT_FAILED
    assert (
        line == f"run failed: {reason}; world died of SIGKILL; 1 agent exited by itself "
        f"with code 0 (agent-2)"
    )


def test_a_world_killed_from_outside_is_no_agent_kill():
    code, _, line = outcome(
        "world exited with code -9", {**CLEAN, "world": -9}, set(), {"world"}, allow_kills=True
    )
    assert code == EXIT_FAILED and "killed from outside" not in line


def test_an_interrupted_run_is_130_and_still_names_what_happened():
    code, _, line = outcome("interrupted", {**CLEAN, "agent-2": -9}, set(), {"agent-2"})
    assert code == EXIT_INTERRUPTED
    assert line == (
        "run interrupted; 1 agent killed from outside by a signal, not by the "
        "schedule (agent-2 SIGKILL)"
    )
