"""What ``/proc`` tells of a run's processes: CPU per process and per thread, memory.

Every reader takes the ``/proc`` folder as ``proc`` (a fixture tree in the tests). CPU is
utime + stime, seconds (``/proc/PID/stat``, and ``/proc/PID/task/TID/stat`` per thread);
memory is ``VmRSS`` / ``VmHWM`` / ``RssAnon`` of ``/proc/PID/status`` and the PSS of
``/proc/PID/smaps_rollup`` (which shares the library pages among the processes that map
them), MB of 1e6 bytes.

The machine's CPU use comes from the root cgroup's ``cpuacct.usage`` (cgroup v1) or
``cpu.stat`` ``usage_usec`` (v2): the scheduler's own runtime of every task, the same
clock as a process's utime + stime. The tick counts of ``/proc/stat`` are only the
fallback: with a tickless idle kernel (``NO_HZ_IDLE``, this machine's) a CPU that wakes
for bursts shorter than a tick is counted idle, and a viewer, a publisher and a router
using 13 % of a core between them read as 1 % there.
"""

from __future__ import annotations

import math
import os
import re
import time
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

from deploy.graph import agent_name

CLOCK_TICKS_PER_S = os.sysconf("SC_CLK_TCK")
PROC = Path("/proc")
CGROUP = Path("/sys/fs/cgroup")


@dataclass(frozen=True)
class ProcStat:
    """Of ``/proc/PID/stat``: CPU seconds so far and the thread count."""

    cpu_s: float
    threads: int


@dataclass(frozen=True)
class CpuSample:
    """A process's CPU seconds so far at ``t`` (``time.monotonic()``).

    All threads (``cpu_s``), and by thread group (``threads``).
    """

    cpu_s: float
    threads: dict[str, float]
    t: float


@dataclass(frozen=True)
class CpuUse:
    """CPU % of one core between two samples: the process's and by thread group."""

    cpu_pct: float
    threads_pct: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class Memory:
    """RSS, peak RSS, anonymous RSS and PSS, MB, and the thread count.

    NaN where ``/proc`` did not say; a thread count of 0: unknown.
    """

    rss_mb: float = math.nan
    peak_rss_mb: float = math.nan
    anon_mb: float = math.nan
    pss_mb: float = math.nan
    threads: int = 0


def parse_proc_stat(text: str) -> ProcStat:
    """``/proc/PID/stat`` (or ``.../task/TID/stat``).

    The command name (field 2) is in parentheses and may hold spaces or parentheses, so
    the fields are counted from the last ``)``.
    """
    rest = text[text.rindex(")") + 2 :].split()
    # rest[0] is field 3 (state): utime is field 14, stime 15, num_threads 20.
    return ProcStat((int(rest[11]) + int(rest[12])) / CLOCK_TICKS_PER_S, int(rest[17]))


def parse_proc_status(text: str) -> dict[str, float]:
    """The ``Vm*`` / ``Rss*`` lines of ``/proc/PID/status``, in MB (1e6 bytes)."""
    values = {}
    for line in text.splitlines():
        match = re.match(r"(Vm\w+|Rss\w+):\s+(\d+) kB", line)
        if match:
            values[match[1]] = int(match[2]) * 1024 / 1e6
    return values


def parse_smaps_rollup(text: str) -> float:
    """PSS of ``/proc/PID/smaps_rollup``, MB (1e6 bytes); NaN if absent."""
    match = re.search(r"^Pss:\s+(\d+) kB", text, re.MULTILINE)
    return int(match[1]) * 1024 / 1e6 if match else math.nan


def parse_cpu_line(text: str) -> float:
    """Busy CPU seconds of all CPUs (not idle or iowait) from ``/proc/stat``'s tick counts."""
    for line in text.splitlines():
        if line.startswith("cpu "):
            ticks = [int(x) for x in line.split()[1:]]
            total = sum(ticks[:8])  # guest times are already in user / nice
            return (total - ticks[3] - ticks[4]) / CLOCK_TICKS_PER_S
    raise ValueError("no 'cpu' line in /proc/stat")


def cgroup_busy_s(cgroup: Path = CGROUP) -> float | None:
    """CPU seconds of every task of the root cgroup (v1 ``cpuacct``, or v2); None if unread."""
    try:
        return int((cgroup / "cpuacct" / "cpuacct.usage").read_text()) / 1e9
    except (OSError, ValueError):
        pass
    try:
        text = (cgroup / "cpu.stat").read_text()
    except OSError:
        return None
    match = re.search(r"^usage_usec (\d+)$", text, re.MULTILINE)
    return int(match[1]) / 1e6 if match else None


_MODULES = {
    "sim_world": "world",
    "tracker": "tracker",
    "deploy.recorder": "recorder",
    "viewer": "view",
    "deploy.cli": "launcher",
}


def process_name(argv: list[str]) -> str | None:
    """Process name (``agent-3``, ``world``, ``tracker``, ``recorder``, ``view``, ``launcher``).

    From a command line: ``python -m MODULE ...`` (an agent without ``--id``: ``agent``),
    or the benchmark's launcher child (``--child-run``); None for any other.
    """
    if "--child-run" in argv:
        return "launcher"
    modules = [b for a, b in zip(argv, argv[1:], strict=False) if a == "-m"]
    if not modules:
        return None
    if modules[0] == "agents":
        return agent_name(int(argv[argv.index("--id") + 1])) if "--id" in argv else "agent"
    return _MODULES.get(modules[0])


def classify(argv: list[str], folder: str) -> str | None:
    """:func:`process_name` of a process whose command line names ``folder``, else None."""
    return process_name(argv) if any(folder in arg for arg in argv) else None


def thread_group(comm: str, pid_comm: str) -> str:
    """Coarse thread class of an agent: ``main`` or the Zenoh pool name.

    ``main``: control ticks (taking and decoding the poses, deciding, publishing); the Zenoh
    pool name: transport, filling the rings.

    Zenoh names its runtime threads ``app-0``, ``rx-1``, ``net-0``... (digits stripped).
    """
    if comm == pid_comm:
        return "main"
    return re.sub(r"[-_]?\d+$", "", comm) or comm


def find_processes(folder: Path, proc: Path = PROC) -> dict[str, int]:
    """Name -> pid of the processes of the run in ``folder`` (by their command lines)."""
    found = {}
    for entry in proc.iterdir():
        if not entry.name.isdigit():
            continue
        try:
            argv = (entry / "cmdline").read_bytes().decode(errors="replace").split("\0")
        except OSError:
            continue
        name = classify([a for a in argv if a], str(folder))
        if name is not None:
            found[name] = int(entry.name)
    return found


def cpu_snapshot(pids: dict[str, int], proc: Path = PROC) -> dict[str, CpuSample]:
    """Per process: CPU seconds so far, and per thread group of its threads."""
    snap = {}
    for name, pid in pids.items():
        here = proc / str(pid)
        try:
            total = parse_proc_stat((here / "stat").read_text()).cpu_s
            pid_comm = (here / "comm").read_text().strip()
            groups: dict[str, float] = defaultdict(float)
            for task in (here / "task").iterdir():
                try:
                    comm = (task / "comm").read_text().strip()
                    cpu = parse_proc_stat((task / "stat").read_text()).cpu_s
                except OSError:
                    continue
                groups[thread_group(comm, pid_comm) if task.name != str(pid) else "main"] += cpu
        except OSError:
            continue
        snap[name] = CpuSample(total, dict(groups), time.monotonic())
    return snap


def memory_snapshot(pids: dict[str, int], proc: Path = PROC) -> dict[str, Memory]:
    """Per process: RSS, peak RSS, anonymous RSS and PSS, MB, and its thread count."""
    snap = {}
    for name, pid in pids.items():
        here = proc / str(pid)
        try:
            status = parse_proc_status((here / "status").read_text())
        except OSError:
            continue
        try:
            pss = parse_smaps_rollup((here / "smaps_rollup").read_text())
        except OSError:
            pss = math.nan
        try:
            threads = parse_proc_stat((here / "stat").read_text()).threads
        except OSError:
            threads = 0
        snap[name] = Memory(
            status.get("VmRSS", math.nan),
            status.get("VmHWM", math.nan),
            status.get("RssAnon", math.nan),
            pss,
            threads,
        )
    return snap


def cpu_percent(before: dict[str, CpuSample], after: dict[str, CpuSample]) -> dict[str, CpuUse]:
    """CPU % of one core per process, and per thread group, between two snapshots."""
    out = {}
    for name, first in before.items():
        last = after.get(name)
        if last is None:
            continue
        dt = last.t - first.t
        out[name] = CpuUse(
            100 * (last.cpu_s - first.cpu_s) / dt,
            {g: 100 * (last.threads.get(g, 0.0) - c) / dt for g, c in first.threads.items()},
        )
    return out


def machine_cpu(proc: Path = PROC, cgroup: Path = CGROUP) -> tuple[float, float]:
    """``(t, busy)``: now (``time.monotonic()``) and the busy CPU seconds of all CPUs.

    From :func:`cgroup_busy_s` where the cgroup file is readable, else ``/proc/stat``
    (see the module docstring for why).
    """
    busy = cgroup_busy_s(cgroup)
    if busy is None:
        busy = parse_cpu_line((proc / "stat").read_text())
    return time.monotonic(), busy


def busy_pct(before: tuple[float, float], after: tuple[float, float]) -> float:
    """The machine's CPU use between two :func:`machine_cpu` readings, % of one core."""
    return 100 * (after[1] - before[1]) / (after[0] - before[0])


def wait_for_quiet(
    max_busy_pct: float,
    timeout_s: float,
    sample_s: float = 3.0,
    proc: Path = PROC,
    cgroup: Path = CGROUP,
) -> float:
    """Wait until the machine's CPU use is below ``max_busy_pct``; return the last sample.

    CPU use of all processes over ``sample_s``, % of one core; wait at most ``timeout_s``.
    """
    deadline = time.monotonic() + timeout_s
    while True:
        first = machine_cpu(proc, cgroup)
        time.sleep(sample_s)  # the sample itself
        busy = busy_pct(first, machine_cpu(proc, cgroup))
        if busy < max_busy_pct or time.monotonic() >= deadline:
            return busy
