"""How often an agent's threads wake up: context switches per second, by thread.

A thread that blocks (on a lock, a timed wait, a socket) and is woken again makes one
voluntary context switch (``voluntary_ctxt_switches`` of ``/proc/PID/task/TID/status``);
one preempted while it ran makes an involuntary one. So an agent's main thread that
wakes once per control tick makes about one voluntary switch per tick, and every other
wake-up shows as more. Run beside a live run (``bench/bench_swarm.py --keep-runs DIR``,
during its window), from the repository root::

    .venv/bin/python -m bench.swarm.wakeups RUN_FOLDER [--window 10]

It prints, per thread class (:func:`bench.swarm.procfs.thread_group`), the median over
the run's agents of their voluntary and involuntary switches per second.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections import defaultdict
from pathlib import Path

from deploy.graph import robot_of

from .procfs import PROC, find_processes, thread_group


def switches(pid: int, proc: Path = PROC) -> dict[int, tuple[str, int, int]]:
    """Per thread of process ``pid``: tid -> (its class, voluntary, involuntary switches)."""
    here = proc / str(pid)
    pid_comm = (here / "comm").read_text().strip()
    out = {}
    for task in (here / "task").iterdir():
        try:
            comm = (task / "comm").read_text().strip()
            fields = dict(
                line.split(":\t", 1) for line in (task / "status").read_text().splitlines()
            )
        except (OSError, ValueError):
            continue
        group = "main" if task.name == str(pid) else thread_group(comm, pid_comm)
        out[int(task.name)] = (
            group,
            int(fields["voluntary_ctxt_switches"]),
            int(fields["nonvoluntary_ctxt_switches"]),
        )
    return out


def rates(folder: Path, window_s: float) -> dict[str, tuple[float, float]]:
    """Per thread class, the median over the agents of ``folder``'s run of their switches/s.

    Only the threads alive at both ends of the window count (a thread that started or
    ended meanwhile, or an agent restarted, is left out).
    """
    agents = {n: p for n, p in find_processes(folder).items() if robot_of(n) is not None}
    before = {n: switches(p) for n, p in agents.items()}
    t0 = time.monotonic()
    time.sleep(window_s)
    after = {}
    for name, pid in agents.items():
        try:
            after[name] = switches(pid)
        except OSError:  # the agent is gone
            continue
    dt = time.monotonic() - t0
    per_group: dict[str, list[tuple[float, float]]] = defaultdict(list)
    for name, threads in after.items():
        sums: dict[str, list[float]] = defaultdict(lambda: [0.0, 0.0])
        for tid, (group, v, i) in threads.items():
            if tid in before[name]:
                _, v0, i0 = before[name][tid]
                sums[group][0] += (v - v0) / dt
                sums[group][1] += (i - i0) / dt
        for group, (v, i) in sums.items():
            per_group[group].append((v, i))
    return {
        group: (statistics.median(v for v, _ in rows), statistics.median(i for _, i in rows))
        for group, rows in sorted(per_group.items())
    }


def main(argv: list[str] | None = None) -> int:
    """Print the wake-ups of the agents of one run (see the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path, help="the run folder (--keep-runs)")
    parser.add_argument("--window", type=float, default=10.0, help="seconds")
    args = parser.parse_args(argv)
    for group, (voluntary, involuntary) in rates(args.folder, args.window).items():
        print(f"{group}: {voluntary:.1f} voluntary, {involuntary:.1f} involuntary switches/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
