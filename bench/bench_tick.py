r"""An agent's CPU per tick on two trees of the code, side by side, on the same inputs.

Replays the agent that ``bench/bench_swarm.py`` replayed in a run (its median-CPU scoped
agent, :mod:`bench.swarm.replay`) on the samples that run kept (``--keep-runs DIR``:
each run folder holds its ``replay-window.msgpack`` and the agents' configs), once per
tree per repeat, in a fresh process whose ``agents`` and ``anicov`` are that tree's,
alternating the trees' order from one repeat to the next. The replay harness is this
tree's for both, so both are timed alike. Per tree it reports the medians over repeats
of the CPU per tick (thread CPU time) by where it goes:

- *intake*: the pose samples taken per tick (decode + pose book) and the sensor states;
- *decision*: :meth:`agents.core.AgentCore.decide`;
- *publish*: the command, status and own sensor state, encoded and put;
- *rest*: the rest of the tick (the pose view, re-scoping, the node's glue);

and the decoding of one message (``Type.decode``) of the kinds the agent reads or writes:
the run's pose frames and sensor states, and the replayed agent's own statuses (best of
a few passes, microseconds per message). Run from the repository root::

    git worktree add /tmp/base <commit>
    .venv/bin/python bench/bench_tick.py --runs RUN_DIR [RUN_DIR ...] \
        --trees /tmp/base . --repeats 7 --results-name tick-60

It writes ``bench/results/<results-name>.{json,md}``.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # run as a script from anywhere
    sys.path.insert(0, str(ROOT))

from bench.common import git_state, machine_info  # noqa: E402

#: The parts of a tick, in the order the tables show them.
PARTS = ("intake", "decision", "publish", "rest")
#: The message kinds whose decoding is timed.
KINDS = ("PoseFrame", "SensorState", "Status")
#: Passes over the payloads of one kind when timing its decoding (the best one counts).
DECODE_PASSES = 5

#: What a replay process runs: ``python -c CHILD harness run_dir``, cwd the tree.
CHILD = r"""
import importlib.util, json, sys, time
sys.path.insert(0, ".")
harness_path, run = sys.argv[1], __import__("pathlib").Path(sys.argv[2])
spec = importlib.util.spec_from_file_location("tick_harness", harness_path)
harness = sys.modules["tick_harness"] = importlib.util.module_from_spec(spec)
spec.loader.exec_module(harness)
from agents.config import load_agent_config
from anicov import wire
from deploy.graph import agent_name

robot, robots, window, sensors = harness.load_window(run)
config = load_agent_config(run / "config" / f"{agent_name(robot)}.json")
replay = harness.NodeReplay(config, robots, sensors if config.general else None, window[0][0])
cost = replay.run(window)
payloads = {
    "PoseFrame": [p for _, key, p in window if "/poses/" in key],
    "SensorState": [p for _, key, p in window if "/sensor/" in key],
    "Status": replay.session.puts_on(replay.status_key),
}
decode_us = {}
for kind, items in payloads.items():
    if not items:
        continue
    decode = getattr(wire, kind).decode
    best = float("inf")
    for _ in range(PASSES):
        t0 = time.thread_time()
        for payload in items:
            decode(payload)
        best = min(best, time.thread_time() - t0)
    decode_us[kind] = 1e6 * best / len(items)
print(json.dumps({"split_ms": cost.split_ms, "decode_us": decode_us, "robot": robot,
                  "ticks_per_s": cost.ticks_per_s, "taken_per_s": cost.taken_per_s,
                  "statuses_per_s": cost.statuses_per_s}))
""".replace("PASSES", str(DECODE_PASSES))


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """The command line (see the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=Path, nargs="+", required=True, help="kept run folders")
    parser.add_argument("--trees", type=Path, nargs=2, required=True, metavar=("BEFORE", "AFTER"))
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--results-name", default="tick")
    parser.add_argument("--out-dir", type=Path, default=ROOT / "bench" / "results")
    return parser.parse_args(argv)


def replay_once(tree: Path, run: Path) -> dict:
    """One replay of ``run``'s inputs on the code of ``tree``, in a process of its own."""
    out = subprocess.run(
        [sys.executable, "-c", CHILD, str(ROOT / "bench" / "swarm" / "replay.py"), str(run)],
        cwd=tree,
        env={**os.environ, "PYTHONPATH": str(tree)},
        capture_output=True,
        text=True,
    )
    if out.returncode != 0:
        raise RuntimeError(f"the replay of {run} on {tree} failed:\n{out.stderr}")
    return json.loads(out.stdout.splitlines()[-1])


def tree_label(tree: Path) -> str:
    """``path (commit)`` of a tree."""
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], cwd=tree, capture_output=True, text=True
    ).stdout.strip()
    dirty = subprocess.run(
        ["git", "status", "--porcelain", "--", "agents", "anicov"],
        cwd=tree,
        capture_output=True,
        text=True,
    ).stdout.strip()
    return f"{tree.resolve()} ({commit}{' + uncommitted' if dirty else ''})"


def summary(samples: list[dict]) -> dict:
    """Medians and minima over repeats of the split and the decodings."""
    split = {
        part: {
            "median": statistics.median(s["split_ms"][part] for s in samples),
            "min": min(s["split_ms"][part] for s in samples),
        }
        for part in PARTS
    }
    totals = [sum(s["split_ms"].values()) for s in samples]
    decode = {
        kind: statistics.median(s["decode_us"][kind] for s in samples)
        for kind in KINDS
        if all(kind in s["decode_us"] for s in samples)
    }
    return {
        "split_ms": split,
        "total_ms": {"median": statistics.median(totals), "min": min(totals)},
        "decode_us": decode,
        "ticks_per_s": statistics.median(s["ticks_per_s"] for s in samples),
        "taken_per_s": statistics.median(s["taken_per_s"] for s in samples),
    }


def format_report(report: dict) -> str:
    """The Markdown tables of a report."""
    m = report["machine"]
    lines = [
        "# An agent's CPU per tick, two trees side by side (replayed)",
        "",
        f"Command: `{report['command']}`  ",
        f"Date (UTC): {report['date_utc']}; load average before / after: "
        f"{' '.join(f'{x:.2f}' for x in report['load_before'])} / "
        f"{' '.join(f'{x:.2f}' for x in report['load_after'])}  ",
        f"Machine: {m['cpu']}, {m['logical_cpus']} logical CPUs, {m['platform']}, "
        f"Python {m['python']}  ",
        f"Before: {report['trees'][0]}  ",
        f"After: {report['trees'][1]}  ",
        f"Repeats: {report['repeats']} per tree, alternating; figures are medians over "
        "repeats (min in brackets), thread CPU time, ms per tick.",
        "",
    ]
    for run in report["runs"]:
        before, after = run["before"], run["after"]
        lines += [
            f"## {run['run']} (robot {run['robot']}, {before['ticks_per_s']:.1f} ticks/s, "
            f"{before['taken_per_s']:.0f} pose samples taken/s)",
            "",
            "| tree | " + " | ".join(PARTS) + " | total |",
            "|---|" + "---:|" * (len(PARTS) + 1),
        ]
        for label, side in (("before", before), ("after", after)):
            cells = [
                f"{side['split_ms'][p]['median']:.3f} ({side['split_ms'][p]['min']:.3f})"
                for p in PARTS
            ]
            total = side["total_ms"]
            lines.append(
                f"| {label} | " + " | ".join(cells) + f" | {total['median']:.3f} "
                f"({total['min']:.3f}) |"
            )
        ratio = [
            before["split_ms"][p]["median"] / after["split_ms"][p]["median"]
            if after["split_ms"][p]["median"] > 0
            else float("nan")
            for p in PARTS
        ]
        lines.append(
            "| before / after | "
            + " | ".join(f"x{r:.2f}" for r in ratio)
            + f" | x{before['total_ms']['median'] / after['total_ms']['median']:.2f} |"
        )
        kinds = [k for k in KINDS if k in before["decode_us"] and k in after["decode_us"]]
        lines += [
            "",
            "Decoding one message, us (median over repeats of the best pass):",
            "",
            "| tree | " + " | ".join(kinds) + " |",
            "|---|" + "---:|" * len(kinds),
        ]
        for label, side in (("before", before), ("after", after)):
            lines.append(
                f"| {label} | " + " | ".join(f"{side['decode_us'][k]:.1f}" for k in kinds) + " |"
            )
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Replay every ``--runs`` folder on both ``--trees``, print and write the report."""
    args = parse_args(argv)
    command = " ".join([".venv/bin/python", "bench/bench_tick.py", *(argv or sys.argv[1:])])
    load_before = list(os.getloadavg())
    samples: dict[tuple[int, int], list[dict]] = {}
    for repeat in range(args.repeats):
        for r, run in enumerate(args.runs):
            order = (0, 1) if (repeat + r) % 2 == 0 else (1, 0)
            for t in order:
                result = replay_once(args.trees[t], run)
                samples.setdefault((r, t), []).append(result)
                print(
                    f"repeat {repeat + 1}: {run.name} on {args.trees[t]}: "
                    + ", ".join(f"{p} {result['split_ms'][p]:.3f}" for p in PARTS)
                    + " ms",
                    flush=True,
                )
    report = {
        "benchmark": "tick",
        "command": command,
        "date_utc": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "git": git_state(),
        "machine": machine_info(),
        "load_before": load_before,
        "load_after": list(os.getloadavg()),
        "trees": [tree_label(tree) for tree in args.trees],
        "repeats": args.repeats,
        "runs": [
            {
                "run": str(run),
                "robot": samples[(r, 0)][0]["robot"],
                "before": summary(samples[(r, 0)]),
                "after": summary(samples[(r, 1)]),
                "samples": {"before": samples[(r, 0)], "after": samples[(r, 1)]},
            }
            for r, run in enumerate(args.runs)
        ],
    }
    text = format_report(report)
    print(text)
    args.out_dir.mkdir(parents=True, exist_ok=True)
    (args.out_dir / f"{args.results_name}.json").write_text(
        json.dumps(report, indent=1) + "\n", encoding="utf-8"
    )
    (args.out_dir / f"{args.results_name}.md").write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
