"""Checking that a run started with :func:`deploy.run_child.start_run` left nothing behind."""

from __future__ import annotations

import os
import signal
from pathlib import Path

from deploy.waiting import wait_for

RUN_TIMEOUT_S = 180.0  # the runs take 15-70 s on a quiet machine; below pytest's timeout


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
