"""``anicov run`` as a child process: how tests, benchmarks and scripts start a whole run.

The child is ``python -m deploy.cli run SCENARIO --out OUT_DIR --no-progress FLAGS...``
of this same interpreter and this same code, in a session of its own (so the terminal's
Ctrl-C reaches only its caller, and a signal sent to :attr:`RunChild.popen` reaches the
launcher only, as a user's ``kill`` would), its output in ``<OUT_DIR>.launcher.txt``
beside the run folder.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import uuid
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from deploy.waiting import WaitTimeout

#: The folder ``deploy`` is imported from: the child runs the code its caller imported.
CODE_ROOT = Path(__file__).resolve().parents[1]


@dataclass
class RunChild:
    """A running ``anicov run``; its output in :attr:`log_path`."""

    popen: subprocess.Popen
    out_dir: Path
    log_path: Path

    def output(self) -> str:
        """What the launcher printed so far (stdout and stderr)."""
        return self.log_path.read_text(errors="replace")

    def signal(self, sig: signal.Signals) -> None:
        """Send ``sig`` to the launcher process only (as a terminal's Ctrl-C would)."""
        self.popen.send_signal(sig)

    def stop(self, grace_s: float) -> int:
        """Interrupt the launcher (SIGINT), SIGKILL its group after ``grace_s``; exit code."""
        self.popen.send_signal(signal.SIGINT)
        try:
            return self.popen.wait(timeout=grace_s)
        except subprocess.TimeoutExpired:
            os.killpg(self.popen.pid, signal.SIGKILL)
            return self.popen.wait()

    def wait(self, timeout_s: float, stop_grace_s: float = 60.0) -> int:
        """Wait for the launcher to exit; its exit code.

        Raises
        ------
        WaitTimeout
            After ``timeout_s`` seconds, once the run is stopped (:meth:`stop`), with the
            end of its output.
        """
        try:
            return self.popen.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.stop(stop_grace_s)
            raise WaitTimeout(
                f"anicov run took more than {timeout_s:g} s:\n{self.output()[-4000:]}"
            ) from None


def start_run(
    scenario: str | Path,
    out_dir: Path,
    *flags: str,
    env: Mapping[str, str] | None = None,
    prefix: Sequence[str] = (),
) -> RunChild:
    """Start ``anicov run SCENARIO --out OUT_DIR --no-progress FLAGS...``.

    ``env`` adds to (or overrides) this process's environment for the child; ``prefix``
    goes before the command (``ip netns exec NAME``: the run in a network namespace).
    """
    out_dir = Path(out_dir).absolute()
    if Path(scenario).exists():  # a file, not a shipped scenario's name: the child's cwd differs
        scenario = Path(scenario).absolute()
    log_path = out_dir.parent / f"{out_dir.name}.launcher.txt"
    argv = [
        *prefix,
        sys.executable,
        "-m",
        "deploy.cli",
        "run",
        str(scenario),
        "--out",
        str(out_dir),
        "--no-progress",
        *flags,
    ]
    with log_path.open("wb") as log:
        popen = subprocess.Popen(
            argv,
            stdout=log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            cwd=CODE_ROOT,
            env={**os.environ, **(env or {}), "PYTHONUNBUFFERED": "1"},
            start_new_session=True,
        )
    return RunChild(popen, out_dir, log_path)


class LoopbackNamespace:
    """A named network namespace with only ``lo`` (up, multicast on), removed on exit.

    DDS discovery multicasts on every interface: the tests and benchmarks run every rclpy
    process inside one (``prefix``: ``ip netns exec NAME``), so processes started one by
    one (a run, robots killed on purpose) share one DDS domain and nothing leaves the
    host. Needs root and ``ip`` (iproute2).
    """

    def __init__(self) -> None:
        self.name = f"acv-ros2-{uuid.uuid4().hex[:8]}"

    @property
    def prefix(self) -> list[str]:
        """The command prefix that runs a program inside the namespace."""
        return ["ip", "netns", "exec", self.name]

    def __enter__(self) -> LoopbackNamespace:
        subprocess.run(["ip", "netns", "add", self.name], check=True)
        subprocess.run([*self.prefix, "ip", "link", "set", "lo", "up"], check=True)
        subprocess.run([*self.prefix, "ip", "link", "set", "lo", "multicast", "on"], check=True)
        return self

    def __exit__(self, *exc) -> None:
        subprocess.run(["ip", "netns", "del", self.name], check=False)
