"""The long chaos run: a soak of N agents under a fault every period.

``anicov run`` of :func:`bench.chaos.scenario_toml` (30 robots, 20 simulated minutes,
``[chaos]``: every 20 simulated seconds a robot drawn with the seed is SIGKILLed and
restarted 8 s later, or hung (SIGSTOP) and resumed 8 s later, or restarted at once; the
tracker stopped for 1 s twice), its processes sampled from ``/proc`` meanwhile; then
what :func:`bench.chaos.analyse` measures: leaked processes, RSS growth per process, the
recorder's counts against every publisher's own, rejoins, and the recovery of ``H``
after each fault.

    .venv/bin/python bench/bench_chaos.py                 # the 20-minute soak
    .venv/bin/python bench/bench_chaos.py --probe 1 1.5 2 # what time scale keeps up at N

``--probe`` runs the scenario without chaos for ``--probe-minutes`` at each time scale
and prints the simulated seconds per wall second the world achieved (and the agents'
control rates), to pick ``--time-scale``. Writes ``bench/results/chaos.{json,md}`` and
``chaos-cost.png`` (``--results NAME``).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import statistics
import sys
import tempfile
from pathlib import Path

from common import git_state, machine_info  # puts the repository on sys.path

from anicov.swarm import audit
from bench import chaos

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "bench" / "results"


def probe(n: int, scales: list[float], minutes: float, work: Path) -> list[dict]:
    """Runs without chaos at each time scale: achieved sim s per wall s, agents' rates."""
    from deploy.recording import read_recording

    rows = []
    for scale in scales:
        scenario = work / f"probe-{scale:g}.toml"
        scenario.write_text(chaos.scenario_toml(n, minutes, scale, chaos=False))
        load = os.getloadavg()
        record = chaos.run_sampled(scenario, work / f"probe-{scale:g}", 600 + 120 * minutes)
        recording = read_recording(record.run_dir / "run.mcap")
        rates = [s.rate_hz for _, s in recording.statuses]
        achieved = chaos.achieved_scale(recording, window_s=30.0)
        row = {
            "time_scale": scale,
            "load_1min": [load[0], os.getloadavg()[0]],
            "achieved": achieved,
            "wall_s": record.wall_s,
            "agent_rate_hz_median": statistics.median(rates) if rates else None,
            "agent_rate_hz_p5": sorted(rates)[len(rates) // 20] if rates else None,
            "wanted_rate_hz": 10.0 * scale,
        }
        print(json.dumps(row), flush=True)
        rows.append(row)
    return rows


def markdown(result: dict, meta: dict, ok: dict, recovery_limit_s: float) -> str:
    """``chaos.md``: the must-shows, then the details."""
    counts = result["counts"]
    totals = counts["totals"]
    witness = counts.get("command_witness") or {}
    rss = result["rss"]
    worst = max(rss, key=lambda r: r["growth"]) if rss else None
    rejoin = [
        max(r["token_s"], r["status_s"])
        for r in result["rejoins"]
        if r["token_s"] is not None and r["status_s"] is not None
    ]
    measured = [r for r in result["recovery"] if not r["late"]]
    recovered = [r["recovered_s"] for r in measured if r["recovered_s"] is not None]
    excursions = [r["peak"] / r["pre"] - 1 for r in result["recovery"] if r["peak"]]
    by_action: dict[str, list[float]] = {}
    for r in result["recovery"]:
        if r["recovered_s"] is not None:
            by_action.setdefault(r["action"], []).append(r["recovered_s"])
    scale = result["time_scale"]
    lines = [
        "# The long chaos run",
        "",
        f"`{meta['command']}`",
        "",
        f"Date (UTC): {meta['date']}; commit {meta['git']['commit']}; uncommitted: "
        f"{', '.join(meta['git']['uncommitted']) or 'none'}"
        + (
            f"; the recording analysed again {meta['reanalysed']} (`--reanalyse`)"
            if meta.get("reanalysed")
            else ""
        )
        + "  ",
        f"Machine: {meta['machine']['cpu']}, {meta['machine']['usable_cpus']} usable cores, "
        f"{meta['machine']['platform']}, Python {meta['machine']['python']}, eclipse-zenoh "
        f"{meta['machine']['versions']['eclipse-zenoh']}  ",
        f"Load average (1 min) before / after: {meta['load_before'][0]:.2f} / "
        f"{meta['load_after'][0]:.2f} (the machine is shared)  ",
        f"Scenario: {meta['n']} robots, {meta['minutes']:g} simulated minutes at time scale "
        f"{meta['time_scale']:g}; a fault every {meta['period_s']:g} s (seed {meta['seed']}, "
        f"down {meta['down_s']:g} s), tracker stopped {meta['tracker_restarts']} times; "
        f"{result['wall_s']:.0f} s wall; stop: {result['stop_reason']} at "
        f"t = {result['final_time_s']:.1f} s; the world achieved {scale['overall']:.3f} "
        f"sim s per wall s (slowest minute {scale['slowest_minute']:.3f})",
        "",
        "| must show | measured | |",
        "|---|---|---|",
        f"| no leaked process | {len(result['leaks'])} left after `anicov run` returned "
        f"({len(meta['pids'])} pids sampled) | {'yes' if ok['no_leaked_process'] else 'NO'} |",
        "| RSS growth < 5 % per process, minute 2 to the stop | worst "
        + (
            f"{worst['growth']:+.1%} ({worst['name']}, {worst['rss_mb']:.1f} -> "
            f"{worst['end_rss_mb']:.1f} MB); {len(rss)} processes measured"
            if worst
            else "none measured"
        )
        + f" | {'yes' if ok['rss_growth_under_5_percent'] else 'NO'} |",
        f"| the recorder lost nothing | truth frames {totals['truth_lost']}, world statuses "
        f"{totals['world_status_lost']}, agent statuses {totals['status_lost']}, events "
        f"{totals['events_lost']} missing, {totals['duplicates']} duplicates; command gaps "
        f"{witness.get('recorder_gaps')} in the recording against "
        f"{witness.get('world_commands_lost')} the world counted itself ("
        f"{totals['cmd_lost'] + totals['disconnected']} of {totals['cmd_published']} "
        f"commands missing, {totals['disconnected']} of them published by an agent without a "
        f"session: hung, or its link closed; what the world missed too never left its agent, "
        f"starved of CPU at nice 19) | "
        f"{'yes' if ok['recorder_lost_nothing'] else 'NO'} |",
        f"| (pose frames) | {totals['tracker_lost']} of {totals['poses_published']} "
        f"({totals['tracker_lost'] / max(1, totals['poses_published']):.1%}) dropped by the "
        f"router toward the recorder (its 2-batch DATA queue, docs/wire.md#session) | |",
        f"| every restarted agent rejoins | {sum(map(audit.rejoined, result['rejoins']))} of "
        f"{len(result['rejoins'])} back (token and a status) before their next fault; "
        f"{sum(r <= audit.REJOIN_LIMIT_S for r in rejoin)} within {audit.REJOIN_LIMIT_S:g} s; "
        + (
            f"median {statistics.median(rejoin):.2f} s, 95th percentile "
            f"{sorted(rejoin)[int(0.95 * (len(rejoin) - 1))]:.2f} s, slowest {max(rejoin):.2f} s"
            if rejoin
            else "-"
        )
        + f" | {'yes' if ok['every_restarted_agent_rejoined'] else 'NO'} |",
        f"| H recovers after each fault | {len(recovered)} of {len(measured)} faults whose robot "
        f"was back before the next fault: H within {audit.RECOVERY_TOLERANCE:.0%} of its value "
        f"before the fault at most {recovery_limit_s:g} s after the robot's return; "
        + (
            f"median {statistics.median(recovered):.1f} s, slowest {max(recovered):.1f} s"
            if recovered
            else "-"
        )
        + f"; {len(result['recovery']) - len(measured)} robots back only after the next fault"
        + f" | {'yes' if ok['H_recovered_after_every_fault'] else 'NO'} |",
        f"| (healthy robots dropped) | {len(result['spurious_token_losses'])} token losses no "
        f"fault explains | |",
        f"| no collision | {len(result['collisions'] or [])} | "
        f"{'yes' if ok['no_collision'] else 'NO'} |",
        "",
        "Recovery by fault (s from the robot's return until H is within "
        f"{audit.RECOVERY_TOLERANCE:.0%} of H before the fault; largest excursion of H "
        + (f"{max(excursions):+.1%}" if excursions else "-")
        + "):",
        "",
        "| fault | count | median | max |",
        "|---|---:|---:|---:|",
    ]
    for action, values in sorted(by_action.items()):
        lines.append(
            f"| {action} | {len(values)} | {statistics.median(values):.1f} | {max(values):.1f} |"
        )
    world = counts["world"]
    agent_rows = [row for agent in counts["agents"].values() for row in agent["instances"]]
    lines += [
        "",
        "Publishers' counts against the recording:",
        "",
        "| publisher | published | recorded | lost |",
        "|---|---:|---:|---:|",
        f"| world truth | {world['truth']['published']} | {world['truth']['recorded']} | "
        f"{world['truth']['lost']} |",
        f"| world status | {world['world_status']['published']} | "
        f"{world['world_status']['recorded']} | {world['world_status']['lost']} |",
    ]
    for k, row in enumerate(counts["tracker"]):
        lines.append(
            f"| tracker instance {k} pose frames | {row['published']} | "
            f"{row['recorded']} | {row['lost']} |"
        )
    for kind in ("cmd", "status"):
        graceful = [r[kind] for r in agent_rows if r["graceful"]]
        killed = [r[kind] for r in agent_rows if not r["graceful"]]
        lines.append(
            f"| agents' {kind}, {len(graceful)} instances stopped gracefully (their "
            f"final count) | {sum(r['published'] for r in graceful)} | "
            f"{sum(r['recorded'] for r in graceful)} | "
            f"{sum(r['lost'] for r in graceful)} |"
        )
        lines.append(
            f"| agents' {kind}, {len(killed)} instances SIGKILLed (their seq run "
            f"from 0) | {sum(r['expected'] for r in killed)} | "
            f"{sum(r['recorded'] for r in killed)} | {sum(r['lost'] for r in killed)} |"
        )
    lines.append(
        f"| launcher events (`run_end`'s `events_before`) | "
        f"{counts['events']['published']} | {counts['events']['recorded']} | "
        f"{totals['events_lost']} |"
    )
    lines += [
        "",
        "RSS per process (MB, from minute 2 after its start to the stop):",
        "",
        "| process | from, s | to, s | RSS | end | peak | growth | in the second half |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rss:
        half = "-" if r.get("second_half_growth") is None else f"{r['second_half_growth']:+.2%}"
        lines.append(
            f"| {r['name']} (pid {r['pid']}) | {r['from_s']:.0f} | {r['to_s']:.0f} | "
            f"{r['rss_mb']:.1f} | {r['end_rss_mb']:.1f} | {r['peak_mb']:.1f} | "
            f"{r['growth']:+.2%} | {half} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Run the soak (or the probe) and write its results."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=30)
    parser.add_argument("--minutes", type=float, default=20.0, help="simulated minutes")
    parser.add_argument("--time-scale", type=float, default=1.0)
    parser.add_argument("--period", type=float, default=20.0, help="simulated s between faults")
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument(
        "--down", type=float, default=8.0, help="simulated s a killed or hung robot stays down"
    )
    parser.add_argument("--tracker-restarts", type=int, default=2)
    parser.add_argument(
        "--recovery-limit",
        type=float,
        default=None,
        help="simulated s after a robot's return within which H must recover "
        "(default: period - down, the time to the next fault)",
    )
    parser.add_argument(
        "--probe",
        type=float,
        nargs="+",
        metavar="SCALE",
        help="only measure what these time scales achieve (no chaos)",
    )
    parser.add_argument("--probe-minutes", type=float, default=2.0)
    parser.add_argument("--results", default="chaos")
    parser.add_argument(
        "--reanalyse",
        type=Path,
        metavar="RUN_DIR",
        help="analyse the kept run folder of the results file again (its /proc samples are "
        "kept), e.g. after a fix of the analysis",
    )
    parser.add_argument(
        "--keep",
        type=Path,
        metavar="DIR",
        help="keep the run folder in DIR (default: a temporary directory)",
    )
    args = parser.parse_args(argv)
    recovery_limit_s = args.recovery_limit or (args.period - args.down)
    if args.reanalyse:
        stored = json.loads((RESULTS / f"{args.results}.json").read_text())
        meta, result = stored["meta"], stored["result"]
        result.update(chaos.analyse_recording(args.reanalyse))
        meta["reanalysed"] = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
        return write(args, meta, result, meta["recovery_limit_s"])
    machine = machine_info()
    with tempfile.TemporaryDirectory(prefix="bench-chaos-") as tmp:
        work = args.keep or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        if args.probe:
            rows = probe(args.n, args.probe, args.probe_minutes, work)
            store = RESULTS / f"{args.results}-probe.json"
            store.write_text(
                json.dumps(
                    {
                        "machine": machine,
                        "git": git_state(),
                        "n": args.n,
                        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
                        "runs": rows,
                    },
                    indent=1,
                )
                + "\n"
            )
            return 0
        scenario = work / "chaos.toml"
        scenario.write_text(
            chaos.scenario_toml(
                args.n,
                args.minutes,
                args.time_scale,
                args.period,
                args.seed,
                args.down,
                args.tracker_restarts,
            )
        )
        load_before = os.getloadavg()
        date = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
        timeout_s = 900.0 + 1.5 * args.minutes * 60.0 / args.time_scale
        record = chaos.run_sampled(scenario, work / "run", timeout_s)
        load_after = os.getloadavg()
        result = chaos.analyse(record)
    meta = {
        "command": " ".join(
            [
                ".venv/bin/python",
                "bench/bench_chaos.py",
                *(argv if argv is not None else sys.argv[1:]),
            ]
        ),
        "date": date,
        "git": git_state(),
        "machine": machine,
        "load_before": load_before,
        "load_after": load_after,
        "n": args.n,
        "minutes": args.minutes,
        "time_scale": args.time_scale,
        "period_s": args.period,
        "seed": args.seed,
        "down_s": args.down,
        "tracker_restarts": args.tracker_restarts,
        "recovery_limit_s": recovery_limit_s,
        "pids": sorted(record.sampler.samples),
    }
    return write(args, meta, result, recovery_limit_s)


def write(args: argparse.Namespace, meta: dict, result: dict, recovery_limit_s: float) -> int:
    """Write ``chaos.{json,md}`` and the figure; 0 if every must-show held, else 1."""
    ok = chaos.checks(result, recovery_limit_s)
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / f"{args.results}.json").write_text(
        json.dumps(chaos.as_jsonable({"meta": meta, "checks": ok, "result": result}), indent=1)
        + "\n"
    )
    (RESULTS / f"{args.results}.md").write_text(markdown(result, meta, ok, recovery_limit_s))
    chaos.figure(
        result,
        RESULTS / f"{args.results}-cost.png",
        f"{meta['n']} robots, a fault every {meta['period_s']:g} s (seed {meta['seed']}): H(t)",
    )
    print((RESULTS / f"{args.results}.md").read_text())
    return 0 if all(ok.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
