"""What the benchmarks share.

- :func:`machine_info`: the machine a benchmark ran on (CPU, cores, memory, platform,
  Python, load, library versions), in every report;
- :func:`git_state`: HEAD and the uncommitted changes of the measured code;
- :func:`module_at`: a module as it was at an earlier git revision.

They poll with :func:`deploy.waiting.wait_for` and take ports from
:func:`deploy.router.free_loopback_port`, as the launcher and the tests do.

The benchmarks run as scripts from ``bench/`` (``from common import ...``); the
``bench.swarm`` package imports this module as ``bench.common``.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import os
import platform
import re
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # the benchmarks run as scripts from anywhere
    sys.path.insert(0, str(ROOT))
#: The libraries on the hot path whose versions a report names by default.
VERSIONED = ("eclipse-zenoh", "numpy", "scipy", "shapely", "msgpack")
#: What the system benchmarks measure: the code whose uncommitted changes they list.
MEASURED = (":/agents", ":/anicov", ":/tracker", ":/sim_world", ":/deploy")


def machine_info(packages: Sequence[str] = VERSIONED) -> dict:
    """The machine, and the installed versions of ``packages``, as a dict.

    ``cpu`` (model name), ``logical_cpus``, ``usable_cpus`` (this process's affinity),
    ``memory_gb``, ``platform``, ``python``, ``load_average`` (1, 5 and 15 min, now) and
    ``versions``: each of ``packages`` -> its installed version (None if absent).
    """
    cpu = "unknown"
    memory_gb = float("nan")
    try:
        cpu = next(
            (
                line.split(":", 1)[1].strip()
                for line in Path("/proc/cpuinfo").read_text().splitlines()
                if line.startswith("model name")
            ),
            platform.processor() or cpu,
        )
        memory_kb = re.search(r"MemTotal:\s+(\d+)", Path("/proc/meminfo").read_text())
        memory_gb = int(memory_kb[1]) * 1024 / 1e9 if memory_kb else memory_gb
    except OSError:
        pass
    versions = {}
    for package in packages:
        try:
            versions[package] = importlib.metadata.version(package)
        except importlib.metadata.PackageNotFoundError:
            versions[package] = None
    return {
        "cpu": cpu,
        "logical_cpus": os.cpu_count(),
        "usable_cpus": len(os.sched_getaffinity(0)),
        "memory_gb": memory_gb,
        "platform": platform.platform(),
        "python": platform.python_version(),
        "load_average": list(os.getloadavg()),
        "versions": versions,
    }


def git_state(paths: Sequence[str] = MEASURED) -> dict:
    """``commit`` (HEAD, short; None outside git) and ``uncommitted`` files under ``paths``.

    ``uncommitted``: the changed files under ``paths`` (git pathspecs, ``:/`` from the
    repository root).
    """

    def git(*args: str) -> str | None:
        try:
            return subprocess.run(
                ["git", *args], cwd=ROOT, capture_output=True, text=True, check=True
            ).stdout
        except (OSError, subprocess.CalledProcessError):
            return None

    commit = git("rev-parse", "--short", "HEAD")
    status = git("status", "--porcelain", "--", *paths) or ""
    return {
        "commit": commit.strip() if commit else None,
        "uncommitted": [line[3:] for line in status.splitlines()],
    }


def module_at(rev: str, path: str):
    """The module ``path`` as it is in git revision ``rev``, imported beside the current one.

    ``path`` e.g. ``anicov/geometry/general.py``. The copy is named
    ``<package>._<stem>_before``, so its relative imports resolve to the current package.
    """
    source = subprocess.run(
        ["git", "show", f"{rev}:{path}"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout
    package, stem = path.removesuffix(".py").replace("/", ".").rsplit(".", 1)
    copy = Path(tempfile.mkdtemp()) / f"{stem}_before.py"
    copy.write_text(source)
    name = f"{package}._{stem}_before"
    spec = importlib.util.spec_from_file_location(name, copy)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module
