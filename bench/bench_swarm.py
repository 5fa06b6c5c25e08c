"""Benchmark of the system: N agent processes, the tracker at 30 Hz, on this machine.

The command line of :mod:`bench.swarm` (its docstring says what is run and measured).
Run from the repository root (4 to 7 minutes)::

    .venv/bin/python bench/bench_swarm.py

It prints the machine and a table, and writes ``bench/results/swarm.json`` and
``bench/results/swarm.md`` (``--results-name NAME``: ``NAME.{json,md}``).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # run as a script from anywhere
    sys.path.insert(0, str(ROOT))

from bench.common import git_state, machine_info  # noqa: E402
from bench.swarm.model import model_of  # noqa: E402
from bench.swarm.report import (  # noqa: E402
    TARGET_N,
    FailedRun,
    Report,
    demand,
    format_report,
    targets,
)
from bench.swarm.run import launch_child, run_once  # noqa: E402
from bench.swarm.scenario import (  # noqa: E402
    QUIET_BUSY_PCT,
    QUIET_TIMEOUT_S,
    RANDOM_SENSORS,
    SENSOR,
    RunSettings,
)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """Parse the benchmark's command line.

    Parameters
    ----------
    argv : list of str or None
        The arguments, without the program name; None: ``sys.argv[1:]``.

    Returns
    -------
    argparse.Namespace
        The options, including the hidden ``--child-*`` ones the benchmark passes to the
        run processes it starts.
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[10, 30, 60, 100])
    parser.add_argument("--density", type=float, default=0.6, help="robots per m^2")
    parser.add_argument("--tile-size", type=float, default=2.5, help="pose tile side, m")
    parser.add_argument(
        "--control-rate",
        type=float,
        default=12.0,
        help="agent control rate, Hz (default %(default)s: the target is "
        ">= 10 Hz; at 20 Hz this 2-core machine saturates at N = 60)",
    )
    parser.add_argument("--frame-rate", type=float, default=30.0, help="camera frames/s")
    parser.add_argument("--warmup", type=float, default=10.0, help="wall s before the window")
    parser.add_argument("--window", type=float, default=20.0, help="measurement window, s")
    parser.add_argument(
        "--listen-all",
        type=int,
        default=2,
        help="agents per run that listen to every tile (robots 0, 1, ...)",
    )
    parser.add_argument(
        "--model-sizes",
        type=int,
        nargs="*",
        default=[200, 400],
        help="further sizes for the tile model only (no processes)",
    )
    parser.add_argument(
        "--profile-sizes",
        type=int,
        nargs="*",
        default=[10, TARGET_N],
        help="sizes at which a median agent's node is replayed and profiled",
    )
    parser.add_argument(
        "--quiet",
        type=float,
        nargs=2,
        default=[QUIET_BUSY_PCT, QUIET_TIMEOUT_S],
        metavar=("PCT", "SECONDS"),
        help="before each run, wait until the machine uses less than PCT %% "
        "of one core, at most SECONDS (default %(default)s)",
    )
    parser.add_argument(
        "--agent-nice",
        type=int,
        default=None,
        metavar="K",
        help="what-if: the scenario's [run] agent_nice (how many nice levels "
        "the agents run below the world, tracker and router; default: "
        "the scenario default)",
    )
    parser.add_argument(
        "--router",
        choices=("embedded", "process"),
        default="embedded",
        help="embedded: this process hosts the router, as anicov run does by "
        "default; process: anicov router in a process of its own, as "
        "with anicov run --connect (default %(default)s)",
    )
    parser.add_argument(
        "--router-drop-wait-us",
        type=int,
        metavar="US",
        help="what-if: the router waits this long (Zenoh default 1000 us) "
        "before dropping a sample for a subscriber that does not keep up",
    )
    parser.add_argument(
        "--what-if-zenoh-runtime",
        metavar="SPEC",
        help="what-if: half the agents (--what-if-half) run with "
        "ZENOH_RUNTIME=SPEC (Zenoh's runtime pools, RON, e.g. "
        "'(rx: (handover: app))'; '()' is Zenoh's defaults), the others "
        "as they are; the report compares the two halves of the run",
    )
    parser.add_argument(
        "--what-if-half",
        choices=("even", "odd", "random"),
        default="even",
        help="the agents of the what-if: even or odd ids, or half of them "
        "drawn with the seed (default %(default)s)",
    )
    parser.add_argument(
        "--sensors",
        choices=("shared", "random"),
        default="shared",
        help="shared: every robot the paper's Sec. 5.2 sensor (exact cells); "
        "random: a, b, theta drawn per robot (general cells)",
    )
    parser.add_argument(
        "--orientation",
        choices=("fixed", "optimise"),
        default="fixed",
        help="optimise: turret sensors the agents steer (discrete law)",
    )
    parser.add_argument(
        "--results-name",
        default="swarm",
        help="stem of the result files in --out-dir (default %(default)s)",
    )
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--startup-timeout", type=float, default=300.0)
    parser.add_argument(
        "--report", action="store_true", help="build each run's report (figures) as anicov run does"
    )
    parser.add_argument(
        "--keep-runs",
        type=Path,
        metavar="DIR",
        help="keep the run folders (logs, recordings, reports) under DIR",
    )
    parser.add_argument("--out-dir", type=Path, default=ROOT / "bench" / "results")
    parser.add_argument("--child-run", type=Path, help=argparse.SUPPRESS)
    parser.add_argument("--child-connect", help=argparse.SUPPRESS)
    parser.add_argument("--child-listen-all", default="", help=argparse.SUPPRESS)
    parser.add_argument(
        "--view",
        action="store_true",
        help="also run the live view (anicov run --view) with a Foxglove client "
        "subscribed to every channel (bench/bench_view.py)",
    )
    parser.add_argument("--child-report", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--child-view-port", type=int, help=argparse.SUPPRESS)
    return parser.parse_args(argv)


def settings_of(args: argparse.Namespace) -> RunSettings:
    """The settings every run of this invocation shares, from the parsed options.

    Parameters
    ----------
    args : argparse.Namespace
        The options from :func:`parse_args`.

    Returns
    -------
    RunSettings
        Density, tile size, rates, window, seed, what-ifs and the rest, as given.
    """
    return RunSettings(
        args.density,
        args.tile_size,
        args.control_rate,
        args.frame_rate,
        args.warmup,
        args.window,
        args.listen_all,
        args.seed,
        args.startup_timeout,
        args.report,
        tuple(args.profile_sizes),
        *args.quiet,
        args.agent_nice,
        args.router_drop_wait_us,
        args.router,
        args.sensors,
        args.orientation,
        args.view,
        args.what_if_zenoh_runtime,
        args.what_if_half,
    )


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark at each ``--sizes`` N, or one run's child process.

    With ``--child-run``, launch that run's processes in this one (the benchmark starts
    itself so); otherwise print the machine, run every size (a failed run is reported and
    skipped), add the tile model at ``--model-sizes``, print the report and write it to
    ``--out-dir`` as ``<results-name>.json`` and ``.md``.

    Parameters
    ----------
    argv : list of str or None
        The arguments, without the program name; None: ``sys.argv[1:]``.

    Returns
    -------
    int
        The exit status: 0, or in a child, that of the run it launched.
    """
    args = parse_args(argv)
    if args.child_run is not None:
        listen_all = [int(x) for x in args.child_listen_all.split(",") if x]
        return launch_child(
            args.child_run, args.child_connect, listen_all, args.child_report, args.child_view_port
        )

    settings = settings_of(args)
    command = " ".join([".venv/bin/python", "bench/bench_swarm.py", *(argv or sys.argv[1:])])
    machine = machine_info()
    v = machine["versions"]
    print(
        f"machine: {machine['cpu']}, {machine['logical_cpus']} logical CPUs, "
        f"{machine['platform']}, Python {machine['python']}, eclipse-zenoh "
        f"{v['eclipse-zenoh']}, numpy {v['numpy']}; load {os.getloadavg()[0]:.2f}",
        flush=True,
    )
    started = time.monotonic()
    runs = []
    with tempfile.TemporaryDirectory(prefix="bench-swarm-") as scratch:
        root = args.keep_runs or Path(scratch)
        for n in args.sizes:
            folder = root / f"n{n}-{time.strftime('%H%M%S')}"
            try:
                run = run_once(n, settings, folder, lambda text: print(text, flush=True))
            except (RuntimeError, subprocess.TimeoutExpired) as exc:
                print(f"  N = {n}: failed: {exc}", flush=True)
                runs.append(FailedRun(n, str(exc)))
                continue
            runs.append(run)
            g = run.scoped
            print(
                f"  N = {n}: rate {g.rate_hz.median:.1f} / {g.rate_hz.min:.1f} Hz, latency "
                f"p50 {g.latency_ms.p50:.0f} / p99 {g.latency_ms.p99:.0f} ms, CPU "
                f"{g.cpu_pct.median:.1f} %, RSS {g.rss_mb.median:.0f} MB, rx "
                f"{g.rx_msgs_per_s.median:.0f} msg/s (taken "
                f"{g.rx_msgs_per_s_taken.median:.0f}), frames "
                f"{run.tracker_stream.frames_per_s:.1f}/s, other CPU "
                f"{run.foreign_cpu_pct:.0f} %",
                flush=True,
            )
    wall_s = time.monotonic() - started
    models = {run.n: run.model for run in runs if not isinstance(run, FailedRun)}
    for n in args.model_sizes:
        if n not in models:
            models[n] = model_of(n, settings)
    report = Report(
        command=command,
        date_utc=datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        git=git_state(),
        machine=machine,
        settings=settings,
        sensor=SENSOR if args.sensors == "shared" else RANDOM_SENSORS,
        wall_s=wall_s,
        runs=runs,
        models=[models[n] for n in sorted(models)],
        targets=targets(runs, models),
        demand=demand(runs, models, settings.control_rate_hz),
    )
    text = format_report(report)
    print(text)
    args.out_dir.mkdir(parents=True, exist_ok=True)
    (args.out_dir / f"{args.results_name}.json").write_text(
        json.dumps(report.to_dict(), indent=1) + "\n", encoding="utf-8"
    )
    (args.out_dir / f"{args.results_name}.md").write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
