"""Benchmark of one agent's tick on a moving density against the same density held still.

Issue 22's performance target: one agent's tick with a moving three-component mixture
costs at most 1.5 times the static mixture's, exact cells, N = 60.

What is timed is the agent's decision, :meth:`agents.core.AgentCore.decide`: the same
call the node makes every control tick (the cell by ``local_cell``, its certificate,
the law), on synthetic inputs replayed tick by tick:

- N robots in a 10 x 10 square, seeded uniform start; the agent is the robot nearest
  the middle (a full interior cell); at tick k every robot has moved ``k`` small seeded
  steps, so no tick hits the agent's cell cache (as in a run, where the robots move);
- **moving**: ``density_source = "wire"``, law ``tvd``; tick k reads the density
  process's frame of time ``t_k`` (a fresh :class:`~agents.density_book.DensityReading`),
  which the agent extrapolates to its pose's time and whose ``dC/dt`` it takes from the
  cell's pass over the moments;
- **static**: the same three Gaussians at ``t = 0`` as the agent's configured density,
  law ``single_integrator`` (Lloyd), as a static scenario runs it.

The two run side by side in one process, interleaved tick by tick (so a change in the
machine's load hits both), garbage collection off, ``time.perf_counter`` around each
``decide``; each repeat replays every tick once for each; the figure is the median over
the repeats of each repeat's median tick, and their ratio.

Run from the repository root::

    .venv/bin/python bench/bench_density.py

It prints the machine and the table and writes ``bench/results/density.md``.
"""

from __future__ import annotations

import argparse
import datetime
import gc
import logging
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from common import git_state, machine_info

from agents.config import parse_agent_config
from agents.core import AgentCore
from agents.density_book import DensityReading
from agents.poses import OwnPose, PoseView
from anicov.fields import density_to_dict
from anicov.geometry import (
    Circle,
    ConvexRegion,
    Linear,
    MovingBump,
    MovingMixture,
    Waypoints,
)
from anicov.wire import TileGrid

RESULTS = Path(__file__).resolve().parent / "results" / "density.md"
REGION = [[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]]
SENSOR = {"a": 2.0, "b": 1.0, "c": 1.0, "theta": 0.5}
STEP_M = 0.01  # each robot's step per tick, metres
DT_S = 0.1  # simulated seconds per tick (10 Hz)
TARGET = 1.5
#: Three components over a floor, each with its own motion (circle, line, waypoints).
MIXTURE = MovingMixture(
    0.05,
    (
        MovingBump(1.0, ((1.0, 0.0), (0.0, 1.0)), Circle((5.0, 5.0), 3.0, 0.2)),
        MovingBump(0.8, ((0.6, 0.2), (0.2, 0.9)), Linear((2.0, 7.0), (0.05, -0.03))),
        MovingBump(
            0.6,
            ((1.5, -0.3), (-0.3, 0.8)),
            Waypoints(((7.0, 2.0), (8.0, 8.0), (3.0, 3.0)), 0.3, loop=True),
        ),
    ),
)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """The benchmark's options."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--robots", type=int, default=60, help="N (default 60)")
    parser.add_argument("--ticks", type=int, default=100, help="ticks per repeat (100)")
    parser.add_argument("--repeats", type=int, default=9, help="repeats (9)")
    parser.add_argument("--seed", type=int, default=22)
    parser.add_argument("--out", type=Path, default=RESULTS)
    return parser.parse_args(argv)


def agent_config(moving: bool):
    """The agent's config: tvd on the wire's density, or Lloyd on the mixture at t = 0."""
    data = {
        "robot": 0,
        "swarm": "bench",
        "region": REGION,
        "sensor": SENSOR,
        "tile_size_m": 10.0,
        "buffered": False,
        "control_rate_hz": 10.0,
        "converge_threshold_m": 0.01,
    }
    if moving:
        data |= {
            "density": {"kind": "uniform"},
            "law": {"kind": "tvd", "k": 1.0},
            "density_source": "wire",
            "density_timeout_s": 1.0,
        }
    else:
        data |= {
            "density": density_to_dict(MIXTURE.at(0.0)),
            "law": {"kind": "single_integrator", "k": 1.0},
        }
    return parse_agent_config(data)


def trajectory(robots: int, ticks: int, seed: int) -> tuple[int, np.ndarray]:
    """The agent's index and every robot's position at every tick, (ticks, robots, 2)."""
    rng = np.random.default_rng(seed)
    start = rng.uniform(0.5, 9.5, size=(robots, 2))
    headings = rng.uniform(-math.pi, math.pi, size=(ticks, robots))
    steps = STEP_M * np.stack([np.cos(headings), np.sin(headings)], axis=-1)
    xy = np.clip(start + np.cumsum(steps, axis=0), 0.05, 9.95)
    agent = int(np.argmin(np.hypot(*(start - 5.0).T)))
    return agent, xy


def views(agent: int, xy: np.ndarray) -> list[PoseView]:
    """One pose view per tick: the agent's own pose and the others' (all alive, fresh)."""
    others = np.array([r for r in range(xy.shape[1]) if r != agent])
    return [
        PoseView(
            k + 1,
            OwnPose(xy[k, agent].copy(), 0.0, k * DT_S, k, k * DT_S),
            frozenset({(0, 0)}),
            others,
            xy[k, others].copy(),
        )
        for k in range(len(xy))
    ]


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark, print its table and write :data:`RESULTS` (or ``--out``)."""
    args = parse_args(argv)
    log = logging.getLogger("bench-density")
    grid = TileGrid.from_region(ConvexRegion(REGION), 10.0)
    agent, xy = trajectory(args.robots, args.ticks, args.seed)
    ticks = views(agent, xy)
    readings = [DensityReading(MIXTURE.state(k * DT_S), False, k + 1) for k in range(args.ticks)]
    machine = machine_info()
    started = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
    per_repeat: dict[str, list[float]] = {"static": [], "moving": []}
    neighbours = {"static": [], "moving": []}
    gc.disable()
    try:
        for _ in range(args.repeats + 1):  # the first is a warm-up
            cores = {
                "static": AgentCore(agent_config(False), grid, log),
                "moving": AgentCore(agent_config(True), grid, log),
            }
            times: dict[str, list[float]] = {"static": [], "moving": []}
            for k, view in enumerate(ticks):
                for name, core in cores.items():
                    reading = readings[k] if name == "moving" else None
                    begin = time.perf_counter()
                    decision = core.decide(view, view.own.received_s, density=reading)
                    times[name].append(time.perf_counter() - begin)
                    neighbours[name].append(len(decision.cell.neighbours))
                    if not decision.certified:
                        raise SystemExit(f"tick {k} ({name}): the cell is not certified")
            for name in per_repeat:
                per_repeat[name].append(statistics.median(times[name]) * 1e3)
    finally:
        gc.enable()
    median = {name: statistics.median(values[1:]) for name, values in per_repeat.items()}
    spread = {name: (min(values[1:]), max(values[1:])) for name, values in per_repeat.items()}
    ratio = median["moving"] / median["static"]
    ratios = [
        m / s for m, s in zip(per_repeat["moving"][1:], per_repeat["static"][1:], strict=True)
    ]
    load_end = machine_info()["load_average"]
    git = git_state()
    lines = [
        "# Density benchmark: one agent's tick, moving mixture (tvd) vs static mixture (Lloyd)",
        "",
        f"Command: `.venv/bin/python bench/bench_density.py{_flags(argv)}`  ",
        f"Date (UTC): {started}; commit {git['commit']}; uncommitted changes in the measured "
        f"code: {', '.join(git['uncommitted']) or 'none'}  ",
        f"Machine: {machine['cpu']}, {machine['logical_cpus']} logical CPUs "
        f"({machine['usable_cpus']} usable), {machine['platform']}, Python {machine['python']}, "
        + ", ".join(f"{k} {v}" for k, v in machine["versions"].items() if v)
        + "  ",
        "Load average (1, 5, 15 min) at start "
        + " / ".join(f"{v:.2f}" for v in machine["load_average"])
        + ", at end "
        + " / ".join(f"{v:.2f}" for v in load_end)
        + " (a shared host)  ",
        f"N = {args.robots}, exact cells, sensor a, b, c, theta = 2, 1, 1, 0.5, Q = 10 x 10; "
        f"agent = robot {agent} (nearest the middle), {statistics.mean(neighbours['moving']):.1f} "
        f"Voronoi neighbours on average; {args.ticks} ticks per repeat (robots step "
        f"{STEP_M} m a tick, seed {args.seed}), {args.repeats} repeats after a warm-up, "
        "interleaved tick by tick, gc off.  ",
        "Mixture: base 0.05 and three Gaussians (a circle, a line, a looping polyline); "
        "static = the same at t = 0.",
        "",
        "## One tick (`AgentCore.decide`), ms",
        "",
        "| density | law | median of the repeats' medians | repeats' range |",
        "|---|---|---:|---:|",
        f"| static, 3 components | single_integrator | {median['static']:.3f} | "
        f"{spread['static'][0]:.3f} - {spread['static'][1]:.3f} |",
        f"| moving, 3 components | tvd | {median['moving']:.3f} | "
        f"{spread['moving'][0]:.3f} - {spread['moving'][1]:.3f} |",
        "",
        f"**Moving / static: x{ratio:.2f}** (per repeat x{min(ratios):.2f} - "
        f"x{max(ratios):.2f}); target at most x{TARGET}: "
        + ("met." if ratio <= TARGET else "**not met**."),
        "",
    ]
    text = "\n".join(lines)
    print(text)
    args.out.write_text(text, encoding="utf-8")
    return 0


def _flags(argv: list[str] | None) -> str:
    flags = sys.argv[1:] if argv is None else argv
    return "".join(f" {flag}" for flag in flags)


if __name__ == "__main__":
    sys.exit(main())
