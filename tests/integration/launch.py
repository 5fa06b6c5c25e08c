"""Running ``anicov run`` as a real process from a test, and checking it left nothing behind."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from .conftest import REPO_ROOT, wait_for

RUN_TIMEOUT_S = 420.0  # a few runs share two cores; the runs themselves take 15-60 s


@dataclass
class Launch:
    """A running ``python -m deploy.cli run ...``, output in ``out_dir.parent``."""

    popen: subprocess.Popen
    out_dir: Path
    log_path: Path

    def output(self) -> str:
        """What the launcher printed so far (stdout and stderr)."""
        return self.log_path.read_text(errors="replace")

    def wait(self, timeout_s: float = RUN_TIMEOUT_S) -> int:
        """Wait for the launcher to exit; its exit code (fails the test on timeout)."""
        try:
            return self.popen.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.popen.send_signal(signal.SIGINT)
            self.popen.wait(timeout=60)
            raise AssertionError(
                f"anicov run took more than {timeout_s} s:\n{self.output()[-4000:]}"
            ) from None

    def signal(self, sig: signal.Signals) -> None:
        """Send ``sig`` to the launcher process only (as a terminal's Ctrl-C would)."""
        self.popen.send_signal(sig)


def launch(scenario: str | Path, out_dir: Path, *flags: str) -> Launch:
    """Start ``anicov run SCENARIO --out OUT_DIR --no-progress FLAGS...``."""
    log_path = out_dir.parent / f"{out_dir.name}.launcher.txt"
    argv = [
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
            cwd=REPO_ROOT,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
            start_new_session=True,
        )
    return Launch(popen, out_dir, log_path)


def processes_mentioning(text: str) -> list[int]:
    """Pids of live processes whose command line contains ``text`` (zombies excluded)."""
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if text in cmdline:
            pids.append(int(entry.name))
    return pids


def assert_no_orphans(out_dir: Path, timeout_s: float = 10.0) -> None:
    """Every process of the run (they all name its folder in their argv) is gone.

    On failure the leftovers are killed (so later tests start clean) and named.
    """
    try:
        wait_for(
            lambda: not processes_mentioning(str(out_dir)),
            timeout_s,
            f"the processes of {out_dir} to be gone",
        )
    except AssertionError:
        left = processes_mentioning(str(out_dir))
        for pid in left:
            os.kill(pid, signal.SIGKILL)
        raise AssertionError(f"orphan processes of {out_dir}: pids {left}") from None
