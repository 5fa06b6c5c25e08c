"""The supervisor's children: priority (nice and autogroup) set before the real command runs."""

from __future__ import annotations

import os
import signal
import sys
from pathlib import Path

import pytest

from deploy.supervisor import Child, ProcessSpec
from deploy.waiting import WaitTimeout, wait_for

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc")


def exec_done(pid: int, command: str, timeout_s: float = 10.0) -> bool:
    """Whether the child became the real ``command``: its command line holds it, and not
    the stub's (which names ``prctl``; before the first exec it is still the parent's)."""

    def became() -> bool:
        line = Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace")
        return command in line and "prctl" not in line

    try:
        return wait_for(became, timeout_s, f"pid {pid} to exec {command!r}", interval_s=0.01)
    except WaitTimeout:
        return False


def nice_of(pid: int) -> int:
    """Field 19 of ``/proc/PID/stat``, counted after the parenthesised command name."""
    text = Path(f"/proc/{pid}/stat").read_text()
    return int(text[text.rindex(")") + 2 :].split()[16])


@pytest.mark.parametrize("nice", [0, 7])
def test_a_child_runs_at_its_nice_value_and_so_does_its_autogroup(tmp_path, nice):
    command = "import signal; signal.pause()"  # lives until the SIGKILL below
    spec = ProcessSpec(
        "sleeper", (sys.executable, "-c", command), tmp_path / "sleeper.log", nice=nice
    )
    child = Child(spec)
    try:
        assert exec_done(child.pid, command)
        assert nice_of(child.pid) == os.nice(0) + nice
        autogroup = Path(f"/proc/{child.pid}/autogroup")
        if autogroup.exists():  # e.g. "/autogroup-57 nice 7"
            assert autogroup.read_text().split()[-1] == str(nice)
            assert os.getsid(child.pid) == child.pid  # a session, hence an autogroup, of its own
    finally:
        child.signal_group(signal.SIGKILL)
        child.wait(10.0)


@pytest.mark.skipif(os.geteuid() != 0, reason="only a privileged launcher raises a priority")
def test_a_child_gets_its_priority_back_before_it_is_stopped(tmp_path):
    command = "import signal; signal.pause()"
    spec = ProcessSpec("sleeper", (sys.executable, "-c", command), tmp_path / "s.log", nice=19)
    child = Child(spec)
    try:
        assert exec_done(child.pid, command)
        assert nice_of(child.pid) == os.nice(0) + 19
        child.restore_priority()
        assert nice_of(child.pid) == 0
        autogroup = Path(f"/proc/{child.pid}/autogroup")
        if autogroup.exists():
            assert autogroup.read_text().split()[-1] == "0"
    finally:
        child.signal_group(signal.SIGKILL)
        child.wait(10.0)
