r"""Child processes of a run: spawn with a log file, watch, kill, stop gracefully.

No orphans, by two mechanisms:

- every child starts in its own session and process group (``start_new_session``), so
  it can be signalled as a group (with anything it forks) and the terminal's Ctrl-C
  reaches only the launcher, which then stops the children in order;
- every child is started through a tiny exec stub that sets Linux
  ``prctl(PR_SET_PDEATHSIG, SIGKILL)`` and then ``exec``\ s the real command, so the
  kernel kills the child if the launcher dies, even by SIGKILL. The stub runs in the
  fresh child (single-threaded), not as a ``preexec_fn`` in the forked launcher, which
  holds Zenoh threads and would risk a deadlock. The death signal fires when the
  *thread* that spawned the child ends, so spawn from the main thread only.

A child may start at a lower CPU priority (:attr:`ProcessSpec.nice`). The stub sets both
the process's nice value and that of its session's *autogroup*: with Linux's autogroup
scheduling (``/proc/sys/kernel/sched_autogroup_enabled``) every session competes with
the others as one, whatever its threads' nice values, so 60 agent sessions would get
60 shares of the CPU to one for the process hosting the router.

Graceful stop is the ros2-launch sequence: SIGINT, then SIGTERM after a timeout, then
SIGKILL, each sent to the child's process group. A child started at a lower priority gets
its priority back first (where the launcher may raise it: as root), so a busy machine
does not stretch its graceful exit past the timeout: an agent at nice 19 beside a
saturated machine gets a few per cent of a core, and its exit would take seconds.
"""

from __future__ import annotations

import logging
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

log = logging.getLogger("anicov.supervisor")

# Runs as ``python -I -S -c STUB PARENT_PID NICE ARGV...`` in the child: die with the
# parent, lower its priority by NICE, then become the real command.
_EXEC_STUB = (
    "import ctypes, os, signal, sys\n"
    "try:\n"
    "    ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG\n"
    "except (AttributeError, OSError):\n"
    "    pass  # not Linux: process groups still let the launcher clean up\n"
    "if os.getppid() != int(sys.argv[1]):\n"
    "    sys.exit(70)  # the launcher died before the death signal was armed\n"
    "nice = int(sys.argv[2])\n"
    "if nice:\n"
    "    os.nice(nice)\n"
    "    try:\n"
    "        with open('/proc/self/autogroup', 'w') as group:\n"
    "            group.write(str(nice))\n"
    "    except OSError:\n"
    "        pass  # no autogroups: the process's nice value is all there is\n"
    "os.execvp(sys.argv[3], sys.argv[3:])\n"
)


@dataclass(frozen=True)
class ProcessSpec:
    """How to start one child.

    Attributes
    ----------
    name : str
        Unique name in the run, e.g. ``"world"``, ``"agent-3"``; also its log file stem.
    argv : tuple of str
        Command line.
    log_path : Path
        File that receives the child's stdout and stderr (appended on restart).
    ready : str or None
        Regular expression that the child prints to its log once it is ready, if any.
    nice : int
        How much lower its CPU priority is than the launcher's, 0 to 19.
    """

    name: str
    argv: tuple[str, ...]
    log_path: Path
    ready: str | None = None
    nice: int = 0


class Child:
    """One started instance of a :class:`ProcessSpec`."""

    def __init__(self, spec: ProcessSpec) -> None:
        self.spec = spec
        spec.log_path.parent.mkdir(parents=True, exist_ok=True)
        with spec.log_path.open("ab") as out:
            self._log_offset = out.tell()
            out.write(
                f"--- {time.strftime('%Y-%m-%d %H:%M:%S')} start: {' '.join(spec.argv)}\n".encode()
            )
            out.flush()
            self.popen = subprocess.Popen(
                [
                    sys.executable,
                    "-I",
                    "-S",
                    "-c",
                    _EXEC_STUB,
                    str(os.getpid()),
                    str(spec.nice),
                    *spec.argv,
                ],
                stdin=subprocess.DEVNULL,
                stdout=out,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )

    @property
    def pid(self) -> int:
        """Process id (also its process group id)."""
        return self.popen.pid

    @property
    def exit_code(self) -> int | None:
        """Exit code (negative: killed by that signal), or ``None`` while it runs."""
        return self.popen.poll()

    def output(self) -> str:
        """What this instance wrote to its log so far."""
        with self.spec.log_path.open("rb") as log_file:
            log_file.seek(self._log_offset)
            return log_file.read().decode(errors="replace")

    def is_ready(self) -> bool:
        """Whether the log shows the spec's ready pattern (True if it has none)."""
        return self.spec.ready is None or re.search(self.spec.ready, self.output()) is not None

    def signal_group(self, sig: signal.Signals) -> None:
        """Send ``sig`` to the child's process group (no-op once the group is gone)."""
        try:
            os.killpg(self.pid, sig)
        except (ProcessLookupError, PermissionError):
            pass

    def restore_priority(self) -> None:
        """Give a child started at a lower priority its normal one back (before a stop).

        Its process group's nice value and its session's autogroup go back to 0. Only
        a privileged launcher may raise a priority: otherwise nothing changes.
        """
        if not self.spec.nice:
            return
        try:
            os.setpriority(os.PRIO_PGRP, self.pid, 0)
            with open(f"/proc/{self.pid}/autogroup", "w") as group:
                group.write("0")
        except OSError:  # not privileged, no autogroups, or the child is gone
            pass

    def wait(self, timeout_s: float) -> int | None:
        """Wait up to ``timeout_s`` for the exit; the exit code or ``None``."""
        try:
            return self.popen.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            return None


class Supervisor:
    """The children of one run, by name; the latest instance of each name is kept.

    Parameters
    ----------
    stop_timeout_s : float
        Wall seconds per stage of a graceful stop.
    """

    def __init__(self, stop_timeout_s: float) -> None:
        self.stop_timeout_s = stop_timeout_s
        self.children: dict[str, Child] = {}
        self.starts: dict[str, int] = {}

    def start(self, spec: ProcessSpec) -> Child:
        """Start ``spec`` (a restart if its name ran before and has exited)."""
        previous = self.children.get(spec.name)
        if previous is not None and previous.exit_code is None:
            raise RuntimeError(f"{spec.name} is already running (pid {previous.pid})")
        child = Child(spec)
        self.children[spec.name] = child
        self.starts[spec.name] = self.starts.get(spec.name, 0) + 1
        log.info("started %s (pid %d), log %s", spec.name, child.pid, spec.log_path)
        return child

    def kill(self, name: str) -> None:
        """SIGKILL the process group of ``name``; :meth:`reap` waits for it."""
        self.children[name].signal_group(signal.SIGKILL)

    def reap(self, name: str) -> int:
        """Wait for ``name`` to exit; returns its exit code."""
        return self.children[name].popen.wait()

    def stop(self, names: Sequence[str]) -> dict[str, int]:
        """Stop ``names`` gracefully, all at once (signals sent together); exit codes."""
        running = [self.children[n] for n in names if self.children[n].exit_code is None]
        for child in running:
            child.restore_priority()
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            for child in running:
                child.signal_group(sig)
            deadline = time.monotonic() + self.stop_timeout_s
            for child in running:
                child.wait(max(0.0, deadline - time.monotonic()))
            running = [c for c in running if c.exit_code is None]
            if not running:
                break
            log.warning(
                "%s still running %.1f s after %s",
                [c.spec.name for c in running],
                self.stop_timeout_s,
                sig.name,
            )
        for name in names:
            self.children[name].signal_group(signal.SIGKILL)  # leftovers in the group
        return {name: self.children[name].popen.wait() for name in names}

    def exited(self) -> dict[str, int]:
        """Exit codes of the children that are no longer running."""
        return {
            name: code
            for name, child in self.children.items()
            if (code := child.exit_code) is not None
        }

    def running(self) -> list[str]:
        """Names of the children still running."""
        return [name for name, child in self.children.items() if child.exit_code is None]
