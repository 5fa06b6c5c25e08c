"""The one polling loop (deploy.waiting): its value, its deadline, and its early abort."""

from __future__ import annotations

import itertools

import pytest

from deploy.waiting import WaitTimeout, wait_for


def test_returns_the_first_truthy_value():
    calls = itertools.count()
    assert wait_for(lambda: next(calls) >= 3 and "ready", 5.0, interval_s=0.0) == "ready"


def test_times_out_naming_what_and_the_details():
    with pytest.raises(WaitTimeout) as caught:
        wait_for(lambda: None, 0.0, "the swarm", details=lambda: "router log tail")
    assert str(caught.value) == "timed out after 0 s waiting for the swarm\nrouter log tail"
    assert caught.value.abort_reason is None


def test_an_abort_gives_up_before_the_deadline_with_its_reason():
    with pytest.raises(WaitTimeout) as caught:
        wait_for(lambda: False, 600.0, "agent 3", abort=lambda: "agent 3 exited with code 2")
    assert str(caught.value) == "gave up waiting for agent 3: agent 3 exited with code 2"
    assert caught.value.abort_reason == "agent 3 exited with code 2"


def test_a_timeout_fails_a_test_as_an_assertion():
    assert issubclass(WaitTimeout, AssertionError)
