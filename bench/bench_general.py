"""Benchmark of one agent's general-case cell per tick: the certified quadtree vs a raster.

What a robot of a heterogeneous swarm computes every control tick: its own cell for
unequal metrics (:func:`anicov.geometry.general_cell`) from the agents within its
certificate radius, as the runtime will (``known`` = the agents within the cell's
``required_radius_m``, so the cell is certified: the same as from everyone). Per scenario
(N agents in a square, seeded uniform positions, sensors ``a ~ U[1, 3]``,
``b ~ U[0.5, 1.5]``, ``c = 1``, ``theta ~ U[-pi, pi)``, uniform density) and per
resolution, every agent's cell is timed (``time.perf_counter``, round-robin over the
agents, many repeats, garbage collection off) and checked:

- **measured mass error** ``|m - m_ref| / m_ref`` against a reference: the same agent's
  cell at a much finer resolution (``--reference-resolution``), whose own rigorous bound
  (``mass_error``, stated beside) is far below the errors measured; the method itself is
  checked against an independent raster in ``tests/unit/test_general_cell.py``;
- **stated bound** ``mass_error / m``, the rigorous one of the cell.

Resolutions are absolute (``--resolutions``, metres) and relative to each cell's own size
(``--fractions``: ``resolution_m = f * sqrt(area)`` of the reference cell, which a robot
would take from its previous tick). The finest boxes are ``side / (4 2^k)``, the largest
such side that is at most the resolution asked for; the tables give it.

**Raster alternative**, side by side in the same run: :func:`anicov.geometry.grid_partition`
of the agent's neighbourhood only (the square of half side ``reach_m`` of the reference cell
around it, within Q, and the same known agents), at the pixel sizes ``--grid-resolutions``;
its mass error is measured against the same reference.

``--before REV`` also times :func:`general_cell` as it is in git revision ``REV`` (e.g.
``1e2438f``, where it was added) in the same run, round-robin with the current one, on the
same cells, and checks that both give the same mass.

Run from the repository root::

    .venv/bin/python bench/bench_general.py

It prints the machine and the tables, and writes ``bench/results/general.json`` and
``bench/results/general.md``.
"""

from __future__ import annotations

import argparse
import datetime
import gc
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
from common import git_state, machine_info, module_at

from anicov.geometry import (
    ConvexRegion,
    Sensor,
    UniformDensity,
    general_cell,
    grid_partition,
    metric_floor,
)

ROOT = Path(__file__).resolve().parents[1]
RESULTS_DIR = Path(__file__).resolve().parent / "results"
DENSITY = UniformDensity(1.0)
TARGET_MS = 2.0
TARGET_ERROR = 1e-3


def make_swarm(n: int, side_m: float, seed: int):
    """Seeded positions (n, 2) in the ``side_m`` square and heterogeneous sensors."""
    rng = np.random.default_rng(seed)
    positions = rng.uniform(0.0, side_m, (n, 2))
    sensors = [
        Sensor(
            float(rng.uniform(1.0, 3.0)),
            float(rng.uniform(0.5, 1.5)),
            1.0,
            float(rng.uniform(-math.pi, math.pi)),
        )
        for _ in range(n)
    ]
    return positions, sensors


def known_set(positions: np.ndarray, i: int, radius_m: float) -> np.ndarray:
    """Indices of the other agents within ``radius_m`` of agent i."""
    distance = np.linalg.norm(positions - positions[i], axis=1)
    return np.flatnonzero((distance <= radius_m) & (np.arange(len(positions)) != i))


class Scenario:
    """One swarm, its certified neighbourhoods and reference cells."""

    def __init__(self, n: int, side_m: float, seed: int, reference_m: float) -> None:
        self.n, self.side_m = n, side_m
        self.region = ConvexRegion.rectangle(side_m, side_m)
        self.positions, self.sensors = make_swarm(n, side_m, seed)
        self.floor = metric_floor(self.sensors)
        certified = [self.certified(i, reference_m) for i in range(n)]
        self.reference = [cell for _, cell, _ in certified]
        self.reference_known = [known for known, _, _ in certified]

    def cell(
        self,
        i: int,
        known: np.ndarray,
        resolution_m: float,
        radius_m: float = math.inf,
        function=general_cell,
    ):
        """Agent i's general-case cell from the agents ``known``, in Q with the density.

        Parameters
        ----------
        i : int
            The agent.
        known : numpy.ndarray of int, shape (m,)
            Indices of the other agents it knows (m may be 0).
        resolution_m : float
            Resolution asked for (the finest boxes are at most this side), metres.
        radius_m : float
            Passed as ``known_radius_m``: every agent within this distance of agent i is in
            ``known``, metres.
        function : callable
            :func:`anicov.geometry.general_cell`, or the same function at another git
            revision (``--before``).

        Returns
        -------
        GeneralCell
            What ``function`` returns.
        """
        return function(
            self.sensors[i],
            self.region,
            self.positions[i],
            self.positions[known],
            [self.sensors[j] for j in known],
            DENSITY,
            self.floor,
            resolution_m,
            known_radius_m=radius_m,
        )

    def certified(self, i: int, resolution_m: float):
        """The certified known set of agent i at this resolution and the cell from it.

        The known set the runtime would settle on at this resolution and the cell from
        it, certified: the smallest radius R (from the cell from everyone up) whose agents
        give a cell that requires at most R. (Fewer agents can give a larger cell, with
        far pieces no known agent contests, that requires more.) Returns
        ``(known, cell, R)``, R in metres.
        """
        everyone = np.delete(np.arange(self.n), i)
        radius = self.cell(i, everyone, resolution_m).required_radius_m
        while True:
            known = known_set(self.positions, i, radius)
            cell = self.cell(i, known, resolution_m, radius)
            if cell.certified:
                return known, cell, radius
            radius = cell.required_radius_m


def time_calls(calls: dict[str, list], repeats: int):
    """Wall and CPU milliseconds of every call of each list, round-robin over names and cells.

    Wall from ``time.perf_counter``, CPU from ``time.thread_time``: two dicts of lists.
    """
    wall = {name: [] for name in calls}
    cpu = {name: [] for name in calls}
    for fns in calls.values():  # warm-up
        for fn in fns:
            fn()
    enabled = gc.isenabled()
    gc.disable()
    try:
        for _ in range(repeats):
            for k in range(max(len(v) for v in calls.values())):
                for name, fns in calls.items():
                    if k < len(fns):
                        start, start_cpu = time.perf_counter(), time.thread_time()
                        fns[k]()
                        cpu[name].append(1e3 * (time.thread_time() - start_cpu))
                        wall[name].append(1e3 * (time.perf_counter() - start))
    finally:
        if enabled:
            gc.enable()
    return wall, cpu


def summary(ms: list[float], cpu_ms: list[float] | None = None, cells: int = 1) -> dict:
    """Median, p90 and min of the samples, milliseconds (and the CPU median if given).

    With ``cells`` (the samples run repetition by repetition over that many cells) also
    the median over cells of each cell's fastest repetition (``best_median_ms``): what a
    cell costs when nothing else runs.
    """
    out = {
        "median_ms": float(np.median(ms)),
        "p90_ms": float(np.percentile(ms, 90)),
        "min_ms": float(np.min(ms)),
    }
    if cpu_ms is not None:
        out["cpu_median_ms"] = float(np.median(cpu_ms))
    if cells > 1:
        out["best_median_ms"] = float(np.median(np.reshape(ms, (-1, cells)).min(axis=0)))
    return out


def relative(values: list[float]) -> dict:
    """The ``max`` and ``median`` of ``values`` (in their own unit), as floats."""
    values = np.asarray(values)
    return {"max": float(values.max()), "median": float(np.median(values))}


def neighbourhood(scenario: Scenario, i: int, reach_m: float, pixel_m: float):
    """Q within the square of half side ``reach_m`` (plus a pixel) around agent i."""
    xmin, ymin, xmax, ymax = scenario.region.bounds
    p = scenario.positions[i]
    lo = np.maximum([xmin, ymin], p - reach_m - pixel_m)
    hi = np.minimum([xmax, ymax], p + reach_m + pixel_m)
    return ConvexRegion.rectangle(hi[0] - lo[0], hi[1] - lo[1], origin=lo)


def grid_cell(scenario: Scenario, i: int, known: np.ndarray, reach_m: float, pixel_m: float):
    """Agent i's mass from a raster of its neighbourhood (it and its known agents)."""
    agents = np.concatenate([[i], known])
    grid = grid_partition(
        [scenario.sensors[j] for j in agents],
        neighbourhood(scenario, i, reach_m, pixel_m),
        scenario.positions[agents],
        DENSITY,
        resolution=pixel_m,
    )
    return float(grid.mass[0]), float(grid.mass_error[0])


def run_scenario(
    n: int,
    side_m: float,
    *,
    seed: int,
    resolutions: list[float],
    fractions: list[float],
    grid_resolutions: list[float],
    grid_agents: int,
    repeats: int,
    reference_m: float,
    before,
) -> dict:
    """Time and check every agent's cell of one scenario at every setting, and the raster.

    Parameters
    ----------
    n : int
        Agents in the square.
    side_m : float
        Side of the square Q, metres.
    seed : int
        Seed of the positions, the sensors and the rastered sample.
    resolutions : list of float
        Absolute resolutions, metres.
    fractions : list of float
        Resolutions as fractions of each reference cell's ``sqrt(area)``.
    grid_resolutions : list of float
        Raster pixel sides, metres.
    grid_agents : int
        Agents (a seeded sample) rastered, one call each.
    repeats : int
        Timed repetitions of every cell.
    reference_m : float
        Resolution of the reference cells, metres.
    before : module or None
        :mod:`anicov.geometry.general` at another revision, timed beside the current one.

    Returns
    -------
    dict
        ``n``, ``side_m``, the metric ``floor`` (1/m^2), one row per setting and method
        (``rows``: resolution, timing in ms, measured mass error and stated bound), the
        ``certificate`` (required radius against the farthest neighbour, metres) and the
        ``target`` (:func:`check_target`).
    """
    scenario = Scenario(n, side_m, seed, reference_m)
    reference = scenario.reference
    rows = []
    settings = [("absolute", r) for r in resolutions] + [("fraction", f) for f in fractions]
    for kind, value in settings:
        per_cell = [
            value if kind == "absolute" else value * math.sqrt(reference[i].mass / DENSITY.value)
            for i in range(n)
        ]
        cells = [scenario.certified(i, per_cell[i]) for i in range(n)]
        calls = {
            "general": [
                (
                    lambda i=i, known=known, res=res, radius=radius: scenario.cell(
                        i, known, res, radius
                    )
                )
                for i, ((known, _, radius), res) in enumerate(zip(cells, per_cell, strict=True))
            ]
        }
        if before is not None:
            calls["before"] = [
                (
                    lambda i=i, known=known, res=res, radius=radius: scenario.cell(
                        i, known, res, radius, before.general_cell
                    )
                )
                for i, ((known, _, radius), res) in enumerate(zip(cells, per_cell, strict=True))
            ]
        samples, cpu = time_calls(calls, repeats)
        errors = [
            abs(cell.mass - reference[i].mass) / reference[i].mass
            for i, (_, cell, _) in enumerate(cells)
        ]
        bounds = [cell.mass_error / cell.mass for _, cell, _ in cells]
        row = {
            "method": "general",
            "kind": kind,
            "value": value,
            "resolution_m": relative([cell.resolution_m for _, cell, _ in cells]),
            "timing": summary(samples["general"], cpu["general"], n),
            "mass_error": relative(errors),
            "stated_bound": relative(bounds),
            "known_agents": relative([len(known) for known, _, _ in cells]),
            "required_radius_m": relative([cell.required_radius_m for _, cell, _ in cells]),
            "samples_ms": samples["general"],
        }
        if before is not None:
            old = [
                scenario.cell(i, known, per_cell[i], radius, before.general_cell)
                for i, (known, _, radius) in enumerate(cells)
            ]
            row["before"] = summary(samples["before"], cpu["before"], n)
            row["before_same_mass"] = float(
                max(abs(o.mass - c.mass) / c.mass for o, (_, c, _) in zip(old, cells, strict=True))
            )
            row["before_samples_ms"] = samples["before"]
        rows.append(row)
    known_ref = scenario.reference_known
    sample = np.sort(
        np.random.default_rng(seed).choice(n, min(grid_agents, n), replace=False)
    ).tolist()
    for pixel_m in grid_resolutions:
        samples, results = [], []
        for i in sample:  # one call each: a raster this fine takes long
            start = time.perf_counter()
            results.append(grid_cell(scenario, i, known_ref[i], reference[i].reach_m, pixel_m))
            samples.append(1e3 * (time.perf_counter() - start))
        rows.append(
            {
                "method": "grid",
                "kind": "absolute",
                "value": pixel_m,
                "agents": sample,
                "resolution_m": {"max": pixel_m, "median": pixel_m},
                "timing": summary(samples),
                "mass_error": relative(
                    [
                        abs(m - reference[i].mass) / reference[i].mass
                        for i, (m, _) in zip(sample, results, strict=True)
                    ]
                ),
                "stated_bound": relative([b / m for m, b in results]),
                "samples_ms": samples,
            }
        )
    # How far the certificate reaches beyond the agents that actually cut the cell.
    farthest = []
    for i, cell in enumerate(reference):
        known = known_ref[i]
        if len(cell.neighbours):
            gaps = np.linalg.norm(
                scenario.positions[known[cell.neighbours]] - scenario.positions[i], axis=1
            )
            farthest.append(float(gaps.max()))
    certificate = {
        "required_radius_m": relative([c.required_radius_m for c in reference]),
        "farthest_neighbour_m": relative(farthest),
        "ratio": relative(
            [
                c.required_radius_m / f
                for c, f in zip([c for c in reference if len(c.neighbours)], farthest, strict=True)
            ]
        ),
        "known_agents": relative([len(k) for k in known_ref]),
        "reference_bound": relative([c.mass_error / c.mass for c in reference]),
        "reference_resolution_m": reference[0].resolution_m,
    }
    return {
        "n": n,
        "side_m": side_m,
        "floor": scenario.floor,
        "rows": rows,
        "certificate": certificate,
        "target": check_target(rows),
    }


def check_target(rows: list[dict]) -> dict:
    """The fastest general setting with measured max mass error <= 1e-3, against 2 ms."""
    good = [r for r in rows if r["method"] == "general" and r["mass_error"]["max"] <= TARGET_ERROR]
    if not good:
        return {"met": False, "detail": "no resolution reached the error target"}
    best = min(good, key=lambda r: r["timing"]["median_ms"])
    t = best["timing"]
    return {
        "met": t["median_ms"] <= TARGET_MS,
        "setting": f"{best['kind']} {best['value']:g}",
        "median_ms": t["median_ms"],
        "p90_ms": t["p90_ms"],
        "cpu_median_ms": t["cpu_median_ms"],
        "best_median_ms": t["best_median_ms"],
        "best_met": t["best_median_ms"] <= TARGET_MS,
        "p90_met": t["p90_ms"] <= TARGET_MS,
        "mass_error_max": best["mass_error"]["max"],
    }


def load_average() -> list[float]:
    """The machine's load average over 1, 5 and 15 minutes, from ``/proc/loadavg``."""
    return [float(x) for x in Path("/proc/loadavg").read_text().split()[:3]]


def calibration_us(calls: int = 20000) -> float:
    """The fastest of ``calls`` numpy additions of two 2-element arrays, microseconds.

    The per-call overhead that dominates a cell's time. On a shared host it moves with
    what the other guests do (0.6 to 1.0 us seen on the machine of the recorded figures),
    even at a load average near 0, so it is recorded beside every run.
    """
    a = np.ones(2)
    best = math.inf
    for _ in range(calls):
        start = time.perf_counter()
        np.add(a, a)
        best = min(best, time.perf_counter() - start)
    return 1e6 * best


def format_report(report: dict) -> str:
    """The Markdown of ``report`` (what :func:`main` builds): the run, then per scenario.

    For every scenario a table of the settings (finest box, wall and CPU times in ms,
    measured mass error and stated bound, the ``--before`` times and speed-up), the
    certificate's radii and whether the target (<= 2 ms per cell, error <= 1e-3) was met.
    """
    m = report["machine"]
    dirty = ", ".join(report["git"]["uncommitted"]) or "none"
    s = report["settings"]
    lines = [
        "# General cell benchmark: one agent's certified cell per tick",
        "",
        f"Command: `{report['command']}`  ",
        f"Date (UTC): {report['date_utc']}; commit {report['git']['commit']}; uncommitted "
        f"changes in anicov/geometry: {dirty}  ",
        f"Machine: {m['cpu']}, {m['logical_cpus']} logical CPUs, {m['platform']}, Python "
        f"{m['python']}, numpy {m['versions']['numpy']}; load average (1, 5, 15 min) at start "
        f"{' / '.join(f'{x:.2f}' for x in m['load_start'])}, at end "
        f"{' / '.join(f'{x:.2f}' for x in m['load_end'])}; fastest numpy call (2-element "
        f"add) {m['numpy_call_us_start']:.2f} us at start, {m['numpy_call_us_end']:.2f} us "
        f"at end  ",
        f"Sensors a ~ U[1, 3], b ~ U[0.5, 1.5], c = 1, theta ~ U[-pi, pi); uniform density; "
        f"seed {s['seed']}; {s['repeats']} timed repetitions of every cell, round-robin "
        f"(grid: one call for each of {s['grid_agents']} sampled agents); reference "
        f"resolution {s['reference_resolution_m']:g} m.",
        "",
    ]
    for case in report["scenarios"]:
        c = case["certificate"]
        lines += [
            f"## N = {case['n']} in {case['side_m']:g} x {case['side_m']:g} m "
            f"(metric floor {case['floor']:.3f} / m^2)",
            "",
            "Every agent's cell, from the agents within its required radius (certified). "
            "Times per cell over all agents and repetitions; errors over the agents "
            "(measured: against the reference; bound: the cell's stated mass_error).",
            "",
            "| method | resolution asked | finest box, m | wall median ms | wall p90 ms "
            "| CPU median ms | best-of-repeats median ms "
            "| measured mass error max / median | stated bound max / median "
            "| before: wall median / p90 / best ms | speed-up (wall median / best) |",
            "|---|---|---:|---:|---:|---:|---:|---|---|---|---:|",
        ]
        for r in case["rows"]:
            asked = (
                f"{r['value']:g} m" if r["kind"] == "absolute" else f"{r['value']:g} x sqrt(area)"
            )
            res = r["resolution_m"]
            box = (
                f"{res['median']:.4f}"
                if r["kind"] == "absolute" or r["method"] == "grid"
                else f"{res['median']:.4f} (median)"
            )
            t = r["timing"]
            cpu = f"{t['cpu_median_ms']:.2f}" if "cpu_median_ms" in t else "-"
            best = f"{t['best_median_ms']:.2f}" if "best_median_ms" in t else "-"
            before, speedup = "-", "-"
            if "before" in r:
                b = r["before"]
                before = f"{b['median_ms']:.2f} / {b['p90_ms']:.2f} / {b['best_median_ms']:.2f}"
                speedup = (
                    f"x{b['median_ms'] / t['median_ms']:.2f} / "
                    f"x{b['best_median_ms'] / t['best_median_ms']:.2f}"
                )
            lines.append(
                f"| {r['method']} | {asked} | {box} | {t['median_ms']:.2f} | {t['p90_ms']:.2f} "
                f"| {cpu} | {best} "
                f"| {r['mass_error']['max']:.1e} / {r['mass_error']['median']:.1e} "
                f"| {r['stated_bound']['max']:.1e} / {r['stated_bound']['median']:.1e} "
                f"| {before} | {speedup} |"
            )
        t = case["target"]
        lines += [
            "",
            f"Certificate: required radius {c['required_radius_m']['median']:.2f} m "
            f"median ({c['required_radius_m']['max']:.2f} max); the farthest agent that "
            f"actually cuts the cell {c['farthest_neighbour_m']['median']:.2f} m median "
            f"({c['farthest_neighbour_m']['max']:.2f} max); ratio "
            f"{c['ratio']['median']:.1f} median ({c['ratio']['max']:.1f} max); known agents "
            f"{c['known_agents']['median']:.0f} median ({c['known_agents']['max']:.0f} max) "
            f"of {case['n'] - 1}. Reference: finest box {c['reference_resolution_m']:.4f} m, "
            f"stated bound {c['reference_bound']['max']:.1e} max.",
            "",
        ]
        if "setting" in t:
            lines.append(
                f"Target (<= {TARGET_MS:g} ms per cell with measured mass error <= "
                f"{TARGET_ERROR:g}): {'MET' if t['met'] else 'MISSED'} at {t['setting']}: "
                f"wall median {t['median_ms']:.2f} ms, p90 {t['p90_ms']:.2f} ms "
                f"({'within' if t['p90_met'] else 'above'} the target), CPU median "
                f"{t['cpu_median_ms']:.2f} ms, best-of-repeats median "
                f"{t['best_median_ms']:.2f} ms ({'within' if t['best_met'] else 'above'}), "
                f"max error {t['mass_error_max']:.1e}."
            )
        else:
            lines.append(f"Target: MISSED: {t['detail']}.")
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark with the command-line arguments ``argv``; the exit status, 0.

    Prints the machine and the tables and writes ``general.json`` and ``general.md`` to
    ``--out-dir`` (default ``bench/results``).
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--scenarios",
        nargs="+",
        default=["30:7", "60:10"],
        help="N:side_m pairs (default: 30:7 60:10)",
    )
    parser.add_argument(
        "--resolutions",
        type=float,
        nargs="+",
        default=[0.1, 0.05, 0.025],
        help="absolute resolutions, metres (default: 0.1 0.05 0.025)",
    )
    parser.add_argument(
        "--fractions",
        type=float,
        nargs="*",
        default=[0.04, 0.02],
        help="resolutions as fractions of each cell's sqrt(area) (default: 0.04 0.02)",
    )
    parser.add_argument(
        "--grid-resolutions",
        type=float,
        nargs="*",
        default=[0.02, 0.01, 0.005, 0.0025],
        help="raster pixel sides, metres (default: 0.02 0.01 0.005 0.0025)",
    )
    parser.add_argument(
        "--grid-agents",
        type=int,
        default=8,
        help="agents (seeded sample) rastered, one call each (default: 8)",
    )
    parser.add_argument(
        "--reference-resolution",
        type=float,
        default=0.002,
        help="resolution of the reference cells, metres (default: 0.002)",
    )
    parser.add_argument(
        "--repeats", type=int, default=15, help="timed repetitions of every cell (default: 15)"
    )
    parser.add_argument(
        "--before",
        default=None,
        metavar="REV",
        help="also time general_cell of this git revision (e.g. 1e2438f, where it was added)",
    )
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out-dir", type=Path, default=RESULTS_DIR)
    args = parser.parse_args(argv)
    command = " ".join(
        [".venv/bin/python", "bench/bench_general.py", *(sys.argv[1:] if argv is None else argv)]
    )
    before = module_at(args.before, "anicov/geometry/general.py") if args.before else None
    load_start, calibration_start = load_average(), calibration_us()
    machine = machine_info(("numpy", "scipy"))
    print(
        f"machine: {machine['cpu']}, load average {load_start}, fastest numpy call "
        f"{calibration_start:.2f} us",
        flush=True,
    )
    scenarios = []
    for spec in args.scenarios:
        n, side = spec.split(":")
        scenarios.append(
            run_scenario(
                int(n),
                float(side),
                seed=args.seed,
                resolutions=args.resolutions,
                fractions=args.fractions,
                grid_resolutions=args.grid_resolutions,
                grid_agents=args.grid_agents,
                repeats=args.repeats,
                reference_m=args.reference_resolution,
                before=before,
            )
        )
    report = {
        "command": command,
        "date_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "git": git_state((":/anicov/geometry",)),
        "machine": {
            **machine,
            "load_start": load_start,
            "load_end": load_average(),
            "numpy_call_us_start": calibration_start,
            "numpy_call_us_end": calibration_us(),
        },
        "settings": {
            "seed": args.seed,
            "repeats": args.repeats,
            "before": args.before,
            "grid_agents": args.grid_agents,
            "reference_resolution_m": args.reference_resolution,
            "target_ms": TARGET_MS,
            "target_error": TARGET_ERROR,
        },
        "scenarios": scenarios,
    }
    text = format_report(report)
    print(text)
    args.out_dir.mkdir(parents=True, exist_ok=True)
    (args.out_dir / "general.json").write_text(json.dumps(report, indent=1) + "\n")
    (args.out_dir / "general.md").write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
