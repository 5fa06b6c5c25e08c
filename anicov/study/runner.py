"""A whole study as data: its runs (one, a comparison, or a sweep over N) and results.json.

No files and no terminal here: :func:`run_study` takes a progress factory and returns a
:class:`StudyResult`; :func:`results_document` turns it into the JSON-ready dict that
the command writes.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

import anicov

from .config import StudyConfig
from .simulate import Law, Problem, Run, derive_seed, random_start, simulate

#: Per-step positions are stored in results.json when ``n * (steps + 1)`` is at most this.
TRAJECTORY_POINT_LIMIT = 5_000

#: A progress factory: ``progress(description, max_steps)`` is a context manager yielding
#: a ``callback(step, cost)``.
Progress = Callable[[str, int], object]


@dataclass(frozen=True, eq=False)
class StudyRun:
    """One simulation of a study.

    Attributes
    ----------
    label : {"anisotropic", "isotropic"}
        ``isotropic`` is the ``a = b = c = 1`` comparison from the same start.
    seed : int or None
        The run's seed (``derive_seed(agents.seed, n)``), None for explicit starts.
    problem : Problem
    law : Law
    run : Run
    elapsed_s : float
        Wall time of the simulation.
    """

    label: str
    seed: int | None
    problem: Problem
    law: Law
    run: Run
    elapsed_s: float

    @property
    def n(self) -> int:
        return self.run.n


@dataclass(frozen=True, eq=False)
class StudyResult:
    """All runs of a study, anisotropic ones first in sweep order."""

    config: StudyConfig
    runs: tuple[StudyRun, ...]
    elapsed_s: float

    @property
    def anisotropic(self) -> list[StudyRun]:
        return [r for r in self.runs if r.label == "anisotropic"]

    @property
    def isotropic(self) -> list[StudyRun]:
        return [r for r in self.runs if r.label == "isotropic"]


@contextmanager
def _silent(description: str, total: int) -> Iterator[Callable[[int, float], None]]:
    yield lambda step, cost: None


def problem_of(config: StudyConfig) -> Problem:
    """The simulation problem a study describes."""
    return Problem(config.region, config.density, sensor=config.sensor,
                   sensors=config.sensors, resolution=config.resolution)


def law_of(config: StudyConfig) -> Law:
    return Law(config.law, config.gain, config.dt_s)


def initial_positions(config: StudyConfig, n: int) -> tuple[np.ndarray, int | None]:
    """(start positions, seed) of the run with ``n`` agents."""
    if config.agents.initial_positions is not None:
        return np.array(config.agents.initial_positions), None
    seed = derive_seed(config.agents.seed, n)
    return random_start(np.random.default_rng(seed), config.agents.start_box, n), seed


def run_study(config: StudyConfig, progress: Progress = _silent) -> StudyResult:
    """Every run of ``config``: one per N, plus the isotropic comparison if asked."""
    started = time.perf_counter()
    problem, law = problem_of(config), law_of(config)
    runs = []
    jobs = []
    for n in config.agent_counts:
        start, seed = initial_positions(config, n)
        jobs.append(("anisotropic", n, seed, problem, start))
        if config.isotropic_comparison:
            jobs.append(("isotropic", n, seed, problem.isotropic(), start))
    for index, (label, n, seed, run_problem, start) in enumerate(jobs, 1):
        description = f"[{index}/{len(jobs)}] {label} N={n}"
        with progress(description, config.max_steps) as callback:
            t0 = time.perf_counter()
            run = simulate(run_problem, start, law, config.tolerance, config.max_steps,
                           on_step=callback)
            elapsed = time.perf_counter() - t0
        runs.append(StudyRun(label, seed, run_problem, law, run, elapsed))
    return StudyResult(config, tuple(runs), time.perf_counter() - started)


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def run_document(record: StudyRun) -> dict:
    """The results.json entry of one run."""
    run = record.run
    entry = {
        "label": record.label, "n": run.n, "seed": record.seed, "law": record.law.kind,
        "gain": record.law.gain, "dt_s": record.law.dt_s,
        "method": "exact" if record.problem.exact else "grid",
        "steps": run.steps, "converged": run.converged,
        "initial_cost": float(run.costs[0]), "final_cost": run.final_cost,
        "settling_step": run.settling_step,
        "min_distance": _finite(run.min_distance),
        "final_centroid_gap": run.centroid_gap,
        "cost_monotone": run.monotone,
        "elapsed_s": round(record.elapsed_s, 4),
        "initial_positions": run.initial_positions.tolist(),
        "final_positions": run.final_positions.tolist(),
        "final_centroids": run.final.centroids.tolist(),
        "costs": run.costs.tolist(),
    }
    if run.n * (run.steps + 1) <= TRAJECTORY_POINT_LIMIT:
        entry["trajectory"] = run.positions.tolist()
    return entry


def results_document(result: StudyResult) -> dict:
    """The whole results.json: the study echoed, then every run."""
    return {
        "anicov_version": anicov.__version__,
        "study": result.config.to_dict(),
        "elapsed_s": round(result.elapsed_s, 3),
        "trajectory_point_limit": TRAJECTORY_POINT_LIMIT,
        "runs": [run_document(r) for r in result.runs],
    }
