"""Lossy and slow links: the swarm with every agent behind an impaired link.

Per profile and per wire setting: the measurements behind
``docs/wire.md#quality-of-service``.

Each run is ``python -m tests.integration.netns --kill --profile P``: ``anicov run`` of
the 8-robot scenario of ``tests/integration/netns.py`` with each agent in its own network
namespace behind an emulated link (``tests/integration/linkem.py``: loss, delay, rate),
the bottom robot SIGKILLed once the swarm has converged, the run stopped when the
survivors have converged again (or at 120 s). Needs root, ``ip`` and ``/dev/net/tun``.

A *variant* reverts some of the wire settings in every process of the run, through a
``sitecustomize`` on ``PYTHONPATH`` that patches :data:`anicov.wire.qos.QOS` and the
constants of :mod:`anicov.wire.session` before any node starts (:data:`VARIANTS`):
``before`` is the wire as it was before these measurements (Zenoh's defaults: every
publisher DROP at priority DATA, batched; 64 KiB batches; the kernel's socket buffers;
a 2 s lease), ``after`` the current code, the others one choice each undone. Each run
records the send buffer its agents had (``agent_sndbuf``, None: the kernel's; the
``agents-sndbuf-*`` variants change the agents' alone), shown per row.

    .venv/bin/python bench/bench_faults.py [--profiles loss delay rate combined]
        [--variants before after] [--reps 1]

It prints the machine and a table, and writes ``bench/results/faults-links.{json,md}``
(``--results NAME``: ``NAME.{json,md}``; the runs are appended to the json, so several
invocations build one table).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from common import git_state, machine_info

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "bench" / "results"
RUN_TIMEOUT_S = 600.0

_ALL_KINDS = ("truth", "poses", "sensor", "cmd", "status", "event", "world_status")
_ZENOH_DEFAULT = {
    "congestion_control": "DROP",
    "priority": "DATA",
    "express": False,
    "reliability": "RELIABLE",
}
VARIANTS = {
    "before": {
        "qos": {kind: _ZENOH_DEFAULT for kind in _ALL_KINDS},
        "session": {"BATCH_SIZE_BYTES": 65535, "TCP_SNDBUF_BYTES": None, "LEASE_S": 2.0},
        "batched_poses": True,
    },
    "after": {},
    "poses-batched": {"batched_poses": True},
    "poses-block": {"qos": {"poses": {"congestion_control": "BLOCK"}}},
    "cmd-plain": {"qos": {"cmd": {"priority": "DATA", "express": False}}},
    "batch-64k": {"session": {"BATCH_SIZE_BYTES": 65535}},
    "sndbuf-kernel": {"session": {"TCP_SNDBUF_BYTES": None}},
    "sndbuf-16k": {"session": {"TCP_SNDBUF_BYTES": 16384}},
    "agents-sndbuf-8k": {"session": {"TCP_SNDBUF_BYTES": 8192}, "only": "agents"},
    "agents-sndbuf-16k": {"session": {"TCP_SNDBUF_BYTES": 16384}, "only": "agents"},
    "agents-sndbuf-kernel": {"session": {"TCP_SNDBUF_BYTES": None}, "only": "agents"},
    "lease-2s": {"session": {"LEASE_S": 2.0}},
    "lease-3s": {"session": {"LEASE_S": 3.0}},
}

SITECUSTOMIZE = '''\
"""bench/bench_faults.py: patch the wire settings of this process (ANICOV_BENCH_OVERRIDE)."""
import json
import os

_override = os.environ.get("ANICOV_BENCH_OVERRIDE")
if _override and json.loads(_override).get("only"):  # e.g. "agents": python -m agents only
    with open("/proc/self/cmdline", "rb") as _cmdline:
        _args = _cmdline.read().decode(errors="replace").split(chr(0))
    if json.loads(_override)["only"] not in [b for a, b in zip(_args, _args[1:]) if a == "-m"]:
        _override = None
if _override:
    import dataclasses

    import zenoh

    from anicov.wire import qos, session

    _override = json.loads(_override)
    _enums = {"congestion_control": zenoh.CongestionControl, "priority": zenoh.Priority,
              "reliability": zenoh.Reliability}
    for _kind, _fields in _override.get("qos", {}).items():
        qos.QOS[_kind] = dataclasses.replace(qos.QOS[_kind], **{
            k: getattr(_enums[k], v) if k in _enums else v for k, v in _fields.items()})
    for _name, _value in _override.get("session", {}).items():
        setattr(session, _name, _value)
'''


def agent_sndbuf(variant: str) -> int | None:
    """The agents' TCP send buffer in a run of ``variant`` (None: the kernel's)."""
    from anicov.wire import session

    return VARIANTS[variant].get("session", {}).get("TCP_SNDBUF_BYTES", session.TCP_SNDBUF_BYTES)


def one_run(profile: str, variant: str, work: Path, site: Path, seed: int) -> dict:
    """One run; its outcome and link figures, with the load and wall time around it."""
    out = work / f"{profile}-{variant}-{seed}"
    while out.exists():  # an earlier invocation kept it
        out = out.with_name(out.name + "+")
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(site), str(ROOT)]),
        "ANICOV_BENCH_OVERRIDE": json.dumps(VARIANTS[variant]),
    }
    load_before = os.getloadavg()[0]
    started = time.monotonic()
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "tests.integration.netns",
            "--kill",
            "--profile",
            profile,
            "--seed",
            str(seed),
            "--out",
            str(out),
            *(["--batched-poses"] if VARIANTS[variant].get("batched_poses") else []),
        ],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=RUN_TIMEOUT_S,
    )
    wall_s = time.monotonic() - started
    result_path = out / "netns-result.json"
    if not result_path.exists():
        return {
            "profile": profile,
            "variant": variant,
            "agent_sndbuf": agent_sndbuf(variant),
            "seed": seed,
            "error": (proc.stderr or proc.stdout)[-2000:],
            "wall_s": wall_s,
        }
    result = json.loads(result_path.read_text())
    return {
        "profile": profile,
        "variant": variant,
        "agent_sndbuf": agent_sndbuf(variant),
        "seed": seed,
        "exit_code": proc.returncode,
        "wall_s": wall_s,
        "load_1min": [load_before, os.getloadavg()[0]],
        "outcome": result["outcome"],
        "links": result["links"],
        "packets": _packets(result["packets"]),
    }


def _packets(counts: dict) -> dict:
    """Per direction, summed over the agents: packets, lost, dropped at the full queue."""
    total: dict[str, dict[str, int]] = {}
    for name, row in counts.items():
        side = total.setdefault(
            name.rsplit(":", 1)[1], {"packets": 0, "bytes": 0, "lost": 0, "queue_full": 0}
        )
        for key in side:
            side[key] += row[key]
    return total


def _median(values: list) -> float | None:
    values = [v for v in values if v is not None]
    return statistics.median(values) if values else None


def _fmt(value, spec: str = ".2f") -> str:
    return "-" if value is None else format(value, spec)


def table(runs: list[dict]) -> str:
    """One row per (profile, variant): medians over the repetitions (and their count)."""
    rows = [
        "| profile | variant | agents' sndbuf | runs | converged, s | error at the kill | "
        "token lost, s | detection, s | re-deployed, s | final error | loop p50 / p99, s | "
        "commands lost | spurious token losses | collisions |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    keys = sorted(
        {(r["profile"], r["variant"], r.get("agent_sndbuf")) for r in runs},
        key=lambda k: (
            list(PROFILE_ORDER).index(k[0]) if k[0] in PROFILE_ORDER else 99,
            list(VARIANTS).index(k[1]) if k[1] in VARIANTS else 99,
            k[2] or 0,
        ),
    )
    for profile, variant, sndbuf in keys:
        group = [
            r
            for r in runs
            if (r["profile"], r["variant"], r.get("agent_sndbuf")) == (profile, variant, sndbuf)
            and "outcome" in r
            and r["outcome"]
        ]
        if not group:
            continue
        o = [r["outcome"] for r in group]
        links = [r["links"] for r in group]
        stopped = sum(x["stop_reason"] == "converged" for x in o)
        rows.append(
            f"| {profile} | {variant} | {'kernel' if sndbuf is None else sndbuf} "
            f"| {len(group)} ({stopped} re-converged) "
            f"| {_fmt(_median([x['converged_s'] for x in o]), '.1f')} "
            f"| {_fmt(_median([100 * x['error'] for x in o]), '+.2f')} % "
            f"| {_fmt(_median([x.get('token_lost_s') for x in o]))} "
            f"| {_fmt(_median([x.get('detection_s') for x in o]))} "
            f"| {_fmt(_median([x.get('redeploy_s') for x in o]), '.1f')} "
            f"| {_fmt(_median([100 * x['final_error'] for x in o if 'final_error' in x]), '+.2f')}"
            f" % | {_fmt(_median([lk['loop_latency_s']['p50'] for lk in links]))} / "
            f"{_fmt(_median([lk['loop_latency_s']['p99'] for lk in links]))} "
            f"| {_fmt(_median([100 * lk['commands_lost'] for lk in links]), '.1f')} % "
            f"| {' '.join(str(len(lk['spurious_losses'])) for lk in links)} "
            f"| {' '.join(str(len(x['collisions'])) for x in o)} |"
        )
    return "\n".join(rows)


PROFILE_ORDER = ("clean", "loss", "delay", "rate", "combined", "one-slow")


def main() -> int:
    """Run the profiles and variants asked for; write the results."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--profiles",
        nargs="+",
        default=["loss", "delay", "rate", "combined"],
        choices=PROFILE_ORDER,
    )
    parser.add_argument(
        "--variants", nargs="+", default=["before", "after"], choices=list(VARIANTS)
    )
    parser.add_argument("--reps", type=int, default=1)
    parser.add_argument(
        "--first-seed",
        type=int,
        default=0,
        help="emulator seed of the first repetition (then +1 each)",
    )
    parser.add_argument(
        "--fresh", action="store_true", help="start a new results file instead of appending"
    )
    parser.add_argument(
        "--results",
        default="faults-links",
        help="results file name in bench/results/ (default faults-links)",
    )
    parser.add_argument(
        "--keep",
        type=Path,
        metavar="DIR",
        help="keep the run folders in DIR (default: a temporary directory)",
    )
    parser.add_argument(
        "--table-only", action="store_true", help="only rewrite the .md from the .json (no runs)"
    )
    args = parser.parse_args()
    if args.table_only:
        stored = json.loads((RESULTS / f"{args.results}.json").read_text())
        (RESULTS / f"{args.results}.md").write_text(
            markdown(stored["runs"], stored["machine"], stored.get("notes", []))
        )
        return 0
    machine = machine_info()
    print(json.dumps(machine), flush=True)
    RESULTS.mkdir(parents=True, exist_ok=True)
    store = RESULTS / f"{args.results}.json"
    stored = {} if args.fresh or not store.exists() else json.loads(store.read_text())
    runs, notes = list(stored.get("runs", [])), stored.get("notes", [])
    with tempfile.TemporaryDirectory(prefix="bench-faults-") as tmp:
        site = Path(tmp) / "site"
        site.mkdir()
        work = args.keep or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        (site / "sitecustomize.py").write_text(SITECUSTOMIZE)
        for rep in range(args.first_seed, args.first_seed + args.reps):
            for profile in args.profiles:
                for variant in args.variants:
                    run = one_run(profile, variant, work, site, rep)
                    run["date"] = datetime.datetime.now().isoformat(timespec="seconds")
                    runs.append(run)
                    o = run.get("outcome") or {}
                    print(
                        f"{profile:9s} {variant:14s} rep {rep}: stop {o.get('stop_reason')} "
                        f"converged {_fmt(o.get('converged_s'), '.1f')} s, detection "
                        f"{_fmt(o.get('detection_s'))} s, final error "
                        f"{_fmt(100 * o['final_error'] if 'final_error' in o else None)} %, "
                        f"spurious {len((run.get('links') or {}).get('spurious_losses', []))}"
                        f", {run['wall_s']:.0f} s wall"
                        + (f"\n{run['error']}" if "error" in run else ""),
                        flush=True,
                    )
                    store.write_text(
                        json.dumps(
                            {"machine": machine, "git": git_state(), "notes": notes, "runs": runs},
                            indent=1,
                        )
                        + "\n"
                    )
    (RESULTS / f"{args.results}.md").write_text(markdown(runs, machine, notes))
    print(table(runs))
    return 0


def markdown(runs: list[dict], machine: dict, notes: list[str]) -> str:
    """``faults-links.md``: the table of :func:`table` with its machine and notes."""
    dates = sorted(r["date"] for r in runs if r.get("date"))
    span = f"{dates[0]} to {dates[-1]}" if dates else "-"
    return (
        f"# Lossy and slow links\n\n`.venv/bin/python bench/bench_faults.py` "
        f"({len(runs)} runs, {span}; medians per row; the last two columns list each "
        f"run)\n\nMachine: {machine['cpu']}, {machine['usable_cpus']} usable cores, "
        f"{machine['platform']}, Python {machine['python']}, eclipse-zenoh "
        f"{machine['versions']['eclipse-zenoh']}\n\n"
        + "".join(f"Note: {note}\n\n" for note in notes)
        + table(runs)
        + "\n"
    )


if __name__ == "__main__":
    sys.exit(main())
