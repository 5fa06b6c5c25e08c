"""A whole study as data: its runs (one, comparisons, or a sweep over N) and results.json.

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
from .simulate import (
    Law,
    Problem,
    Run,
    derive_seed,
    evenly_spaced_orientations,
    random_start,
    simulate,
    track,
)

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
    label : {"anisotropic", "isotropic", "fixed", "optimised", "common", \
             "single_integrator", "tvd"}
        ``isotropic`` is the ``a = b = c = 1`` comparison from the same start; an
        orientation comparison has ``fixed`` and ``optimised`` instead of ``anisotropic``,
        and one ``common`` run per common fixed orientation; a tracking comparison has
        ``single_integrator`` (eq. 20, Lloyd's descent) and ``tvd``.
    seed : int or None
        The run's seed (``derive_seed(agents.seed, n)``), None for explicit starts.
    problem : Problem
    law : Law
    run : Run
    elapsed_s : float
        Wall time of the simulation.
    common_theta : float or None
        The orientation every agent holds in a ``common`` run, radians.
    """

    label: str
    seed: int | None
    problem: Problem
    law: Law
    run: Run
    elapsed_s: float
    common_theta: float | None = None

    @property
    def n(self) -> int:
        """The number of agents of the run."""
        return self.run.n


@dataclass(frozen=True, eq=False)
class StudyResult:
    """All runs of a study, anisotropic ones first in sweep order."""

    config: StudyConfig
    runs: tuple[StudyRun, ...]
    elapsed_s: float

    @property
    def anisotropic(self) -> list[StudyRun]:
        """The ``anisotropic`` runs, in sweep order."""
        return [r for r in self.runs if r.label == "anisotropic"]

    @property
    def isotropic(self) -> list[StudyRun]:
        """The ``isotropic`` comparison runs, in sweep order."""
        return [r for r in self.runs if r.label == "isotropic"]

    def labelled(self, label: str) -> list[StudyRun]:
        """The runs labelled ``label`` (see :class:`StudyRun`), in their order."""
        return [r for r in self.runs if r.label == label]

    @property
    def main(self) -> StudyRun:
        """The run a single-run study's figures show: ``anisotropic``, ``optimised`` or ``tvd``."""
        return (self.anisotropic or self.labelled("optimised") or self.labelled("tvd"))[0]

    @property
    def tracking(self) -> list[StudyRun]:
        """The runs that recorded tracking errors (moving density, tvd or rk4), in order."""
        return [r for r in self.runs if r.run.times_s is not None]

    @property
    def best_common(self) -> StudyRun | None:
        """The ``common`` run of least final cost (the first of equals), if any."""
        common = self.labelled("common")
        return min(common, key=lambda r: r.run.final_cost) if common else None


@contextmanager
def _silent(description: str, total: int) -> Iterator[Callable[[int, float], None]]:
    yield lambda step, cost: None


def problem_of(config: StudyConfig) -> Problem:
    """The simulation problem a study describes."""
    return Problem(
        config.region,
        config.density,
        sensor=config.sensor,
        sensors=config.sensors,
        resolution=config.resolution,
    )


def law_of(config: StudyConfig, orientation: str | None = None, kind: str | None = None) -> Law:
    """The study's law; ``orientation`` and ``kind`` override the study's (comparisons)."""
    orientation = orientation or config.orientation
    gain_theta = config.gain_theta_1_s if orientation == "optimise" else None
    return Law(
        kind or config.law, config.gain, config.dt_s, orientation, gain_theta, config.integrator
    )


def initial_positions(config: StudyConfig, n: int) -> tuple[np.ndarray, int | None]:
    """(start positions, seed) of the run with ``n`` agents."""
    if config.agents.initial_positions is not None:
        return np.array(config.agents.initial_positions), None
    seed = derive_seed(config.agents.seed, n)
    return random_start(np.random.default_rng(seed), config.agents.start_box, n), seed


def _same_axis(a_rad: float, b_rad: float) -> bool:
    """Whether two orientations are the same axis (modulo pi), to round-off."""
    return abs((a_rad - b_rad + math.pi / 2) % math.pi - math.pi / 2) < 1e-12


def run_study(config: StudyConfig, progress: Progress = _silent) -> StudyResult:
    """Every run of ``config``: one per N, plus the comparisons asked for.

    An orientation comparison runs the start with the orientations held (``fixed``) and
    optimised (``optimised``) and, with a shared sensor, held at each common orientation
    ``k pi / K`` (``common``); the common run at the sensor's own orientation is the
    ``fixed`` run itself, so it is not simulated twice.
    """
    started = time.perf_counter()
    problem = problem_of(config)
    runs = []
    jobs = []
    for n in config.agent_counts:
        start, seed = initial_positions(config, n)
        if config.orientation_comparison:
            jobs.append(("fixed", n, seed, problem, law_of(config, "fixed"), start, None))
            jobs.append(("optimised", n, seed, problem, law_of(config, "optimise"), start, None))
            if config.common_orientations is not None:
                for theta in evenly_spaced_orientations(config.common_orientations):
                    jobs.append(
                        (
                            "common",
                            n,
                            seed,
                            problem.with_orientation(float(theta)),
                            law_of(config, "fixed"),
                            start,
                            float(theta),
                        )
                    )
        elif config.tracking_comparison:
            for label, kind in (("single_integrator", "euler"), ("tvd", "tvd")):
                jobs.append((label, n, seed, problem, law_of(config, kind=kind), start, None))
        else:
            jobs.append(("anisotropic", n, seed, problem, law_of(config), start, None))
        if config.isotropic_comparison:
            jobs.append(
                ("isotropic", n, seed, problem.isotropic(), law_of(config, "fixed"), start, None)
            )
    for index, (label, n, seed, run_problem, law, start, theta) in enumerate(jobs, 1):
        fixed = runs[0] if runs and runs[0].label == "fixed" else None
        if theta is not None and fixed is not None and _same_axis(theta, config.sensor.theta):
            runs.append(
                StudyRun(label, seed, fixed.problem, fixed.law, fixed.run, fixed.elapsed_s, theta)
            )
            continue
        what = label if theta is None else f"common θ={theta:.3f}"
        description = f"[{index}/{len(jobs)}] {what} N={n}"
        with progress(description, config.max_steps) as callback:
            t0 = time.perf_counter()
            if law.tracks or run_problem.moving or config.tracking_comparison:
                run = track(run_problem, start, law, config.tolerance, config.max_steps, callback)
            else:
                run = simulate(
                    run_problem,
                    start,
                    law,
                    config.tolerance,
                    config.max_steps,
                    on_step=callback,
                    tolerance_theta_rad=config.tolerance_theta_rad,
                )
            elapsed = time.perf_counter() - t0
        runs.append(StudyRun(label, seed, run_problem, law, run, elapsed, theta))
    return StudyResult(config, tuple(runs), time.perf_counter() - started)


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def run_document(record: StudyRun) -> dict:
    """The results.json entry of one run."""
    run = record.run
    entry = {
        "label": record.label,
        "n": run.n,
        "seed": record.seed,
        "law": record.law.kind,
        "gain": record.law.gain,
        "dt_s": record.law.dt_s,
        "integrator": None if record.law.kind == "lloyd" else record.law.integrator,
        "orientation": record.law.orientation,
        "gain_theta_1_s": record.law.gain_theta_1_s,
        "common_theta": record.common_theta,
        "method": run.method,
        "steps": run.steps,
        "converged": run.converged,
        "initial_cost": float(run.costs[0]),
        "final_cost": run.final_cost,
        "settling_step": run.settling_step,
        "min_distance": _finite(run.min_distance),
        "final_centroid_gap": run.centroid_gap,
        "cost_monotone": run.monotone,
        "final_cost_error_bound": run.final_cost_bound,
        "final_cell_cost_error_max": (
            0.0
            if run.final.cost_error is None
            else float(np.max(run.final.cost_error, initial=0.0))
        ),
        "elapsed_s": round(record.elapsed_s, 4),
        "initial_positions": run.initial_positions.tolist(),
        "final_positions": run.final_positions.tolist(),
        "final_centroids": run.final.centroids.tolist(),
        "initial_orientations": run.initial_orientations.tolist(),
        "final_orientations": run.final_orientations.tolist(),
        "costs": run.costs.tolist(),
        "cost_error_bounds": run.bounds.tolist(),
    }
    if run.times_s is not None:
        errors = run.tracking_errors
        entry["times_s"] = run.times_s.tolist()
        entry["tracking_errors"] = errors.tolist()
        entry["mean_tracking_error_last_half"] = run.mean_tracking_error_last_half
        entry["final_tracking_error_max"] = float(np.max(errors[-1]))
    if run.n * (run.steps + 1) <= TRAJECTORY_POINT_LIMIT:
        entry["trajectory"] = run.positions.tolist()
        if run.orientations is not None:
            entry["orientation_trajectory"] = run.orientations.tolist()
        if run.centroids is not None:
            entry["centroid_trajectory"] = run.centroids.tolist()
    return entry


def tracking_document(result: StudyResult) -> dict | None:
    """The tracking comparison's verdict (None without one).

    Each law's mean tracking error ``|C_i - p_i|`` over the agents and the last half of
    the run, and ``improvement``: Lloyd's (single integrator) divided by tvd's.
    """
    lloyd, tvd = result.labelled("single_integrator"), result.labelled("tvd")
    if not lloyd or not tvd:
        return None
    out = {
        label: {
            "mean_tracking_error_last_half": record.run.mean_tracking_error_last_half,
            "final_tracking_error_max": float(np.max(record.run.tracking_errors[-1])),
        }
        for label, record in (("single_integrator", lloyd[0]), ("tvd", tvd[0]))
    }
    tvd_error = out["tvd"]["mean_tracking_error_last_half"]
    lloyd_error = out["single_integrator"]["mean_tracking_error_last_half"]
    out["improvement"] = lloyd_error / tvd_error if tvd_error > 0 else None
    return out


def tracking_rows(result: StudyResult) -> list[tuple[str, int, float, int, float]]:
    """``(label, step, t_s, agent, error)`` rows of every tracking run: tracking_error.csv."""
    rows = []
    for record in result.tracking:
        run = record.run
        for step, (t_s, errors) in enumerate(zip(run.times_s, run.tracking_errors, strict=True)):
            rows += [
                (record.label, step, float(t_s), agent, float(e)) for agent, e in enumerate(errors)
            ]
    return rows


def comparison_document(result: StudyResult) -> dict | None:
    """The orientation comparison's verdict (None without a comparison).

    The verdict gives every final H, the best common orientation and the best run.

    ``best_is_certain`` says whether the best run's final H plus its stated bound is below
    every other run's final H minus its own bound.
    """
    fixed, optimised = result.labelled("fixed"), result.labelled("optimised")
    if not fixed or not optimised:
        return None

    def summary(record: StudyRun) -> dict:
        return {
            "final_cost": record.run.final_cost,
            "final_cost_error_bound": record.run.final_cost_bound,
            "final_orientations": record.run.final_orientations.tolist(),
        }

    candidates = {"fixed": fixed[0], "optimised": optimised[0]}
    out: dict = {"fixed": summary(fixed[0]), "optimised": summary(optimised[0])}
    best_common = result.best_common
    if best_common is not None:
        out["common"] = [
            {"theta": r.common_theta, "final_cost": r.run.final_cost}
            for r in result.labelled("common")
        ]
        out["best_common"] = {"theta": best_common.common_theta, **summary(best_common)}
        candidates["best_common"] = best_common
    best = min(candidates, key=lambda k: candidates[k].run.final_cost)
    top = candidates[best].run
    out["best"] = best
    out["best_is_certain"] = all(
        top.final_cost + top.final_cost_bound < r.run.final_cost - r.run.final_cost_bound
        for k, r in candidates.items()
        if k != best and r.run is not top
    )
    return out


def results_document(result: StudyResult) -> dict:
    """The whole results.json: the study echoed, then every run."""
    document = {
        "anicov_version": anicov.__version__,
        "study": result.config.to_dict(),
        "elapsed_s": round(result.elapsed_s, 3),
        "trajectory_point_limit": TRAJECTORY_POINT_LIMIT,
        "runs": [run_document(r) for r in result.runs],
    }
    comparison = comparison_document(result)
    if comparison is not None:
        document["orientation_comparison"] = comparison
    tracking = tracking_document(result)
    if tracking is not None:
        document["tracking_comparison"] = tracking
    return document
