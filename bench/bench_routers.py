"""Benchmark of a swarm on several routers: traffic per router link, convergence, a router lost.

Two runs of ``anicov run SCENARIO --routers K`` (default paper-5.1 on 3 routers at time
scale 2: agents 0 and 1 with the world, the tracker and the recorder on router 0, agent
2 on router 1, agent 3 on router 2; the routers in a chain 0 <- 1 <- 2), both secured
(the scenario with ``[security] enabled = true``) and with the routers' access-control
trace on (:data:`deploy.traffic.TRACE_ENV`), which logs every message a router lets
through:

1. *traffic*: until the swarm converges. Messages/s on each router link by kind, against
   everything the clients published (:mod:`deploy.traffic`, the router logs), and the
   final cost against the centralized descent of eq. 20 from the same start.
2. *kill*: router ``K-1`` is SIGKILLed at ``--kill-at-s`` simulated seconds (the launcher
   restarts it on its port). From the recording: when the robots behind it vanished for
   the recorder, how long until every survivor had dropped them
   (:func:`deploy.report.detection_s`), when they were back, how long the world had them
   halted, and the cost.

Run from the repository root::

    .venv/bin/python bench/bench_routers.py

It prints the machine and the tables, and writes ``bench/results/routers.json``,
``routers.md`` and the figures ``routers-links.png`` (messages/s per link against the
total), ``routers-cost.png`` (H over time of both runs against the centralized optimum)
and ``routers-kill.png`` (robot 3 around the router's failure).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import sys
import tempfile
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from common import machine_info

from anicov.study.simulate import Law, Problem, simulate
from deploy import report, traffic
from deploy.recording import read_recording
from deploy.run_child import RunChild, start_run
from deploy.scenario import load_scenario, scenario_path
from deploy.topology import chain
from deploy.waiting import WaitTimeout, wait_for

ROOT = Path(__file__).resolve().parents[1]
RUN_TIMEOUT_S = 600.0
KINDS = ("truth", "poses", "cmd", "status", "world_status", "event", "sensor")


def secured(name: str, folder: Path) -> Path:
    """The scenario with ``[security] enabled = true`` (the ACL is what counts)."""
    text = scenario_path(name).read_text() if not Path(name).is_file() else Path(name).read_text()
    if "[security]" in text:
        raise SystemExit(f"{name}: already has a [security] table; give one without it")
    path = folder / "scenario-secured.toml"
    path.write_text(f"{text}\n[security]\nenabled = true\n")
    return path


def launch(scenario: Path, out: Path, routers: int, time_scale: float) -> RunChild:
    """``anicov run`` with the routers' trace on, output in ``out.parent/<name>.launcher.txt``."""
    return start_run(
        scenario,
        out,
        "--routers",
        str(routers),
        "--time-scale",
        f"{time_scale:g}",
        env=traffic.TRACE_ENV,
    )


def finish(run: RunChild, out: Path) -> dict:
    """Wait for the run; its summary (fails loudly if it did not end cleanly)."""
    code = run.wait(RUN_TIMEOUT_S)
    if code != 0:
        raise SystemExit(f"anicov run exited {code}; see {run.log_path}")
    return json.loads((out / "summary.json").read_text())


def counted(out: Path, routers: int, swarm: str) -> traffic.Traffic:
    """The messages of the run's routers (whole run)."""
    zids = [
        json.loads((out / "security" / f"router-{k}.json5").read_text())["id"]
        for k in range(routers)
    ]
    logs = {k: (out / "logs" / f"router-{k}.log").read_text() for k in range(routers)}
    return traffic.traffic(logs, zids, swarm)


def traffic_rows(found: traffic.Traffic) -> list[dict]:
    """Published and per-link rates, msgs/s by kind."""
    rows = [{"what": "published by the clients", **_rates(found, found.total_published)}]
    for (k, j), kinds in sorted(found.links.items()):
        rows.append({"what": f"router {k} -> {j}", **_rates(found, kinds)})
    rows.append({"what": "all router links", **_rates(found, found.total_crossing)})
    return rows


def _rates(found: traffic.Traffic, counts) -> dict:
    return {
        "total": found.rate(counts),
        **{kind: counts.get(kind, 0) / found.window_s for kind in KINDS},
    }


def cost_curve(out: Path) -> tuple[np.ndarray, np.ndarray, object]:
    """(wall s since the first frame, H) of a run, and its recording."""
    recording = read_recording(out / "run.mcap")
    run = report.series(recording)
    log_ns = recording.truth.log_ns[run.cost_index]
    return (log_ns - recording.truth.log_ns[0]) * 1e-9, run.cost, recording


def kill_figures(recording, robots: list[int], kill_ns: int) -> dict:
    """Around the router's failure: vanish, drop, return and halt of ``robots``."""
    stop_ns = report.end_ns(recording)
    result = {}
    for robot in robots:
        downs = [
            t
            for t, r, alive in recording.liveliness
            if r == robot and not alive and t >= kill_ns - 10**9
        ]
        ups = [
            t
            for t, r, alive in recording.liveliness
            if r == robot and alive and downs and t > downs[0]
        ]
        vanished = downs[0] if downs else None
        back = ups[0] if ups else None
        truth = recording.truth
        column = int(np.flatnonzero(truth.ids == robot)[0])
        moving = np.linalg.norm(np.diff(truth.xy_m[:, column], axis=0), axis=1) > 0
        window = (truth.log_ns[1:] > kill_ns) & (truth.log_ns[1:] < (back or stop_ns))
        still = np.flatnonzero(window & ~moving)
        result[robot] = {
            "vanished_after_kill_s": None if vanished is None else (vanished - kill_ns) * 1e-9,
            "dropped_by_all_survivors_s": None
            if vanished is None
            else report.detection_s(recording, vanished, robot, back or stop_ns),
            "back_after_kill_s": None if back is None else (back - kill_ns) * 1e-9,
            "halted_after_kill_s": None
            if not len(still)
            else (truth.log_ns[1:][still[0]] - kill_ns) * 1e-9,
        }
    return result


def plot_links(rows: list[dict], path: Path, title: str) -> None:
    """Stacked bars: msgs/s of each link by kind, against what was published."""
    fig, ax = plt.subplots(figsize=(8, 4.2))
    labels = [row["what"] for row in rows]
    bottom = np.zeros(len(rows))
    for kind in KINDS:
        values = np.array([row[kind] for row in rows])
        if values.any():
            ax.barh(labels, values, left=bottom, label=kind)
            bottom += values
    for y, total in enumerate(bottom):
        ax.text(total, y, f" {total:.0f}", va="center", fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("messages / s (wall)")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_cost(curves: dict, reference: float, kill_s: float | None, path: Path) -> None:
    """H over wall time of each run, with the centralized optimum."""
    fig, ax = plt.subplots(figsize=(7, 3.8))
    for label, (t_s, cost) in curves.items():
        ax.plot(t_s, cost, label=label)
    ax.axhline(reference, color="k", ls=":", lw=1, label="centralized, same start")
    if kill_s is not None:
        ax.axvline(kill_s, color="r", ls="--", lw=1, label="router killed")
    ax.set_yscale("log")
    ax.set_xlabel("wall s since the first truth frame")
    ax.set_ylabel("H (true, recorded)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_kill(recording, robot: int, kill_ns: int, path: Path) -> None:
    """Robot ``robot`` around the failure of its router: token, survivors, speed."""
    span = (kill_ns - 2 * 10**9, kill_ns + 8 * 10**9)
    fig, axes = plt.subplots(3, 1, figsize=(7, 5.5), sharex=True)

    def wall(ns):
        return (np.asarray(ns, dtype=np.int64) - kill_ns) * 1e-9

    changes = [(t, alive) for t, r, alive in recording.liveliness if r == robot]
    t, state = [span[0]], [1]
    for log_ns, alive in changes:
        t += [log_ns, log_ns]
        state += [state[-1], int(alive)]
    t.append(span[1])
    state.append(state[-1])
    axes[0].plot(wall(t), state)
    axes[0].set_ylabel(f"robot {robot}\ntoken (recorder)")
    axes[0].set_yticks([0, 1])
    by_robot: dict[int, list] = {}
    for log_ns, s in recording.statuses:
        if s.robot != robot and span[0] <= log_ns <= span[1]:
            by_robot.setdefault(int(s.robot), []).append(
                (log_ns, int(robot in s.neighbours.tolist()))
            )
    for other, points in sorted(by_robot.items()):
        points = np.array(points)
        axes[1].step(
            wall(points[:, 0]), points[:, 1] + 0.03 * other, where="post", label=f"robot {other}"
        )
    axes[1].set_ylabel(f"lists {robot} as\nneighbour")
    axes[1].legend(fontsize=7, ncol=3)
    truth = recording.truth
    column = int(np.flatnonzero(truth.ids == robot)[0])
    inside = (truth.log_ns >= span[0]) & (truth.log_ns <= span[1])
    sim = truth.sim_s[inside]
    xy = truth.xy_m[inside, column]
    speed = np.linalg.norm(np.diff(xy, axis=0), axis=1) / np.maximum(np.diff(sim), 1e-9)
    axes[2].plot(wall(truth.log_ns[inside][1:]), speed)
    axes[2].set_ylabel(f"robot {robot}\nspeed (m/s sim)")
    axes[2].set_xlabel("wall s since the router was SIGKILLed")
    for ax in axes:
        ax.axvline(0, color="r", ls="--", lw=1)
    axes[0].set_xlim(wall(span[0]), wall(span[1]))
    axes[0].set_title(
        f"robot {robot} while its router is SIGKILLed and restarted (red: the kill)", fontsize=9
    )
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def table(rows: list[dict]) -> str:
    """A Markdown table of :func:`traffic_rows`: one line per row, msgs/s total and by kind.

    Kinds no row has any message of are left out.
    """
    kinds = [k for k in KINDS if any(row[k] for row in rows)]
    lines = ["| | total | " + " | ".join(kinds) + " |", "|---|---|" + "---|" * len(kinds)]
    for row in rows:
        lines.append(
            f"| {row['what']} | {row['total']:.1f} | "
            + " | ".join(f"{row[k]:.1f}" for k in kinds)
            + " |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run the traffic run and the kill run from the arguments ``argv``; the exit status, 0.

    Prints the tables and writes ``routers.json``, ``routers.md`` and the three figures to
    ``--out-dir``; exits with a message if the kill run ends before ``--kill-at-s``.
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper-5.1")
    parser.add_argument("--routers", type=int, default=3)
    parser.add_argument("--time-scale", type=float, default=2.0)
    parser.add_argument(
        "--kill-at-s",
        type=float,
        default=6.0,
        help="simulated time at which the last router is SIGKILLed",
    )
    parser.add_argument("--out-dir", type=Path, default=ROOT / "bench" / "results")
    args = parser.parse_args(argv)
    machine = machine_info()
    scenario = load_scenario(args.scenario)
    topology = chain(args.routers, scenario.n)
    work = Path(tempfile.mkdtemp(prefix="bench-routers-"))
    path = secured(args.scenario, work)
    started = time.strftime("%Y-%m-%d %H:%M:%S")

    out = work / "traffic"
    summary = finish(launch(path, out, args.routers, args.time_scale), out)
    found = counted(out, args.routers, summary["swarm"])
    rows = traffic_rows(found)
    problem = Problem(scenario.region, scenario.density, sensor=scenario.shared_sensor)
    reference = simulate(
        problem, scenario.robots.xy_m, Law("euler", scenario.agent.gain_1_s, 0.02), 1e-7, 100_000
    )

    killed = args.routers - 1
    out_kill = work / "kill"
    run_kill = launch(path, out_kill, args.routers, args.time_scale)

    def reached() -> bool:
        times = re.findall(r"\bt\s+([0-9.]+) s \|", run_kill.output())
        return bool(times) and float(times[-1]) >= args.kill_at_s

    try:
        wait_for(
            reached,
            RUN_TIMEOUT_S,
            f"simulated {args.kill_at_s} s",
            abort=lambda: run_kill.popen.poll() is not None and "the run ended",
        )
    except WaitTimeout:
        raise SystemExit(
            f"the kill run ended before {args.kill_at_s} s; see {run_kill.log_path}"
        ) from None
    pid = int(
        re.search(
            rf"started router-{killed} \(pid (\d+)\)",
            (out_kill / "logs" / "launcher.log").read_text(),
        )[1]
    )
    kill_ns = time.time_ns()
    os.killpg(pid, signal.SIGKILL)
    summary_kill = finish(run_kill, out_kill)
    kill_rows = traffic_rows(counted(out_kill, args.routers, summary_kill["swarm"]))

    t_s, cost, _ = cost_curve(out)
    t_kill, cost_kill, recording = cost_curve(out_kill)
    failure = kill_figures(recording, topology.robots_of(killed), kill_ns)
    kill_wall_s = (kill_ns - recording.truth.log_ns[0]) * 1e-9
    args.out_dir.mkdir(parents=True, exist_ok=True)
    plot_links(
        rows,
        args.out_dir / "routers-links.png",
        f"{args.scenario}, {args.routers} routers (chain), time scale "
        f"{args.time_scale:g}: messages/s per router link vs published",
    )
    plot_cost(
        {"traffic run": (t_s, cost), f"router-{killed} killed": (t_kill, cost_kill)},
        reference.final_cost,
        kill_wall_s,
        args.out_dir / "routers-cost.png",
    )
    robot = topology.robots_of(killed)[0]
    plot_kill(recording, robot, kill_ns, args.out_dir / "routers-kill.png")

    result = {
        "machine": machine,
        "command": " ".join(["bench/bench_routers.py", *(argv or sys.argv[1:])]),
        "date": started,
        "scenario": args.scenario,
        "routers": args.routers,
        "time_scale": args.time_scale,
        "placement": {f"router-{k}": topology.robots_of(k) for k in range(args.routers)},
        "traffic": {
            "window_s": found.window_s,
            "rows": rows,
            "final_cost": summary["final_cost"],
            "centralized_final_cost": reference.final_cost,
            "cost_error": summary["final_cost"] / reference.final_cost - 1,
            "converged": summary["converged"],
        },
        "kill": {
            "router": f"router-{killed}",
            "at_sim_s": args.kill_at_s,
            "robots": failure,
            "final_cost": summary_kill["final_cost"],
            "converged": summary_kill["converged"],
            "events": summary_kill["events"],
            "rows": kill_rows,
        },
    }
    (args.out_dir / "routers.json").write_text(json.dumps(result, indent=2) + "\n")
    failure_lines = "\n".join(
        f"| {r} | " + " | ".join("-" if v is None else f"{v:.3f}" for v in figures.values()) + " |"
        for r, figures in failure.items()
    )
    text = f"""Machine: {machine["cpu"]}, {machine["logical_cpus"]} logical CPUs, \
{machine["platform"]}, Python {machine["python"]}, load average \
{machine["load_average"][0]:.1f}
Command: {result["command"]} ({started})

{args.scenario} on {args.routers} routers in a chain, time scale {args.time_scale:g}, \
secured, routers' ACL trace on; placement {result["placement"]} (world, tracker, recorder \
on router-0).

Traffic run ({found.window_s:.1f} s wall, messages/s):

{table(rows)}

Final cost {summary["final_cost"]:.6f}, centralized {reference.final_cost:.6f} \
({100 * result["traffic"]["cost_error"]:+.3f} %), converged {summary["converged"]}.

router-{killed} SIGKILLed at {args.kill_at_s:g} s simulated (wall seconds after the kill):

| robot | vanished (recorder) | dropped by every survivor, after vanishing | back | halted |
|---|---|---|---|---|
{failure_lines}

Final cost {summary_kill["final_cost"]:.6f}, converged {summary_kill["converged"]}.
"""
    (args.out_dir / "routers.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
