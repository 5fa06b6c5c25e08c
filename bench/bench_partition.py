"""Benchmark of the geometry core: one full Lloyd step, exact partition vs a pixel grid.

A full Lloyd step is one partition of the region among all N agents, the mass, centroid
and cost of every cell, and every agent moving to its centroid. Two ways are timed side
by side, in one run, on the same seeded positions:

- **exact**: :func:`anicov.geometry.lloyd_step` (Qhull Voronoi cells in solution space,
  closed-form polygon moments; Owen's T for the Gaussian mixture);
- **grid**: what public coverage code usually does. Pixel centres of a 200 x 200 grid over
  the region's bounding box go to the nearest agent in the metric ``||q - p||_L^2``;
  mass, centroid and cost are pixel sums. Two assignments are timed and the faster one is
  the baseline: a ``scipy.spatial.cKDTree`` on ``z = F p`` queried with the pixels ``F q``
  (the tree is rebuilt every step, since agents move), and a dense distance matrix
  (``|z|^2 - 2 Fq . z`` by matrix product, in chunks, then ``argmin``). Everything that
  does not depend on the positions (pixel centres, mask, ``phi(q) * pixel area``, ``F q``)
  is computed once, outside the timing.

The two parts of the exact step, the cells alone and the density moments of given cells,
are timed too, to show where its time goes.

Accuracy is measured against an independent reference, for a handful of cells per case
(the agents nearest to the region's corners, then seeded random ones): each cell is
rebuilt in physical space as the intersection of Q with the half-planes
``||q - p_i||_L <= ||q - p_j||_L`` for every other agent j (shapely, no Qhull, no solution
space), cut into a triangle fan, and its moments are integrated by adaptive cubature
(``scipy.integrate.cubature``, Gauss-Kronrod, relative tolerance 1e-12) of the density
evaluated pointwise. Both methods are compared with that reference on those cells; the
grid is also compared with the exact method on every cell.

Errors, per cell i: mass ``|m - m_ref| / m_ref``; centroid ``|C - C_ref| / sqrt(area_i)``
(relative to the cell's size, ``area_i`` its geometric area); cost
``|H_i - H_i,ref| / H_i,ref``. Total cost: ``|H - H_exact| / H_exact``.

Run from the repository root::

    .venv/bin/python bench/bench_partition.py

It prints the machine and a table, and writes ``bench/results/partition.json`` and
``bench/results/partition.md``.
"""

from __future__ import annotations

import argparse
import datetime
import gc
import json
import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely
from common import git_state, machine_info, module_at
from scipy.integrate import cubature
from scipy.spatial import cKDTree

from anicov.geometry import (
    ConvexRegion,
    GaussianBump,
    GaussianMixture,
    PolygonSoup,
    Sensor,
    UniformDensity,
    lloyd_step,
    partition,
)
from anicov.geometry.partition import voronoi_cells

RESULTS_DIR = Path(__file__).resolve().parent / "results"
SIDE_M = 10.0
SENSOR = Sensor(a=2.0, b=1.0, c=1.0, theta=-math.pi / 6)
DENSITIES = {
    "uniform": UniformDensity(1.0),
    "gaussian": GaussianMixture(
        0.1,
        (
            GaussianBump(1.0, (2.5, 2.5), ((1.0, 0.3), (0.3, 0.6))),
            GaussianBump(2.0, (7.0, 6.5), ((0.5, 0.0), (0.0, 1.5))),
            GaussianBump(1.5, (4.0, 8.0), ((2.0, -0.5), (-0.5, 0.8))),
        ),
    ),
}
REFERENCE_RTOL = 1e-12
#: One exact Lloyd step at N = 1000, uniform density, milliseconds.
STEP_TARGET_MS = 10.0
ASSIGNMENTS = ("kdtree", "dense")
# Dense assignment works on blocks of this many (pixel, agent) distances: 1 MiB, which
# stays in cache; much larger temporaries were 2-4 x slower on the benchmark machine.
_DENSE_BLOCK_ENTRIES = 1 << 17


@dataclass(frozen=True)
class StepResult:
    """What one Lloyd step produces, for n agents.

    Attributes
    ----------
    mass : ndarray, shape (n,)
        ``int_{V_i} phi`` (density units times square metres).
    centroids : ndarray, shape (n, 2)
        Cell centroids, metres; NaN for a cell that got no mass.
    cost : ndarray, shape (n,)
        ``int_{V_i} ||q - p_i||_L^2 phi``.
    next_positions : ndarray, shape (n, 2)
        Positions after the step, metres (an agent with an empty cell stays put).
    """

    mass: np.ndarray
    centroids: np.ndarray
    cost: np.ndarray
    next_positions: np.ndarray


def exact_step(sensor: Sensor, region: ConvexRegion, positions: np.ndarray, density) -> StepResult:
    """One Lloyd step with the exact partition; positions (n, 2) in metres."""
    next_positions, cells = lloyd_step(sensor, region, positions, density)
    return StepResult(cells.mass, cells.centroids, cells.cost, next_positions)


def exact_cells(sensor: Sensor, region: ConvexRegion, positions: np.ndarray) -> PolygonSoup:
    """The cells alone, as :func:`anicov.geometry.partition` builds them."""
    solution_cells = voronoi_cells(region.transformed(sensor.F), sensor.to_solution(positions))
    return solution_cells.transformed(sensor.F_inv)


class GridBaseline:
    """Nearest-agent assignment of pixel centres and pixel-sum moments.

    Parameters
    ----------
    sensor, region, density
        As for :func:`anicov.geometry.partition`.
    pixels : int
        Pixels per side of the grid over the region's bounding box (200 in the benchmark).
    """

    def __init__(self, sensor: Sensor, region: ConvexRegion, density, pixels: int) -> None:
        xmin, ymin, xmax, ymax = region.bounds
        hx, hy = (xmax - xmin) / pixels, (ymax - ymin) / pixels
        xs = xmin + (np.arange(pixels) + 0.5) * hx
        ys = ymin + (np.arange(pixels) + 0.5) * hy
        centres = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
        self.sensor = sensor
        self.centres = centres[region.contains(centres, tol=0.0)]  # (P, 2) metres
        self.solution_centres = sensor.to_solution(self.centres)  # F q, (P, 2)
        weights = density(self.centres) * hx * hy  # phi(q) * pixel area, (P,)
        # Per-pixel terms whose per-cell sums give mass, first moment and cost (see step).
        self.terms = np.stack(
            [  # (4, P)
                weights,
                weights * self.centres[:, 0],
                weights * self.centres[:, 1],
                weights * np.einsum("ij,ij->i", self.solution_centres, self.solution_centres),
            ]
        )

    def assign(self, z: np.ndarray, method: str) -> np.ndarray:
        """Index of the nearest agent (solution-space sites z, (n, 2)) for every pixel.

        ``method`` is ``"kdtree"`` (cKDTree on z, one query per pixel) or ``"dense"``
        (distance matrix by matrix product, ``_DENSE_BLOCK_ENTRIES`` entries at a time,
        then argmin).
        """
        if method == "kdtree":
            return cKDTree(z).query(self.solution_centres, k=1)[1]
        if method != "dense":
            raise ValueError(f"method: expected 'kdtree' or 'dense', got {method!r}")
        # argmin_j |Fq - z_j|^2 = argmin_j (|z_j|^2 - 2 Fq . z_j): |Fq|^2 is common to a row.
        z_sq = np.einsum("ij,ij->i", z, z)
        twice_z_t = 2.0 * z.T
        rows = max(1, _DENSE_BLOCK_ENTRIES // len(z))
        labels = np.empty(len(self.solution_centres), dtype=np.intp)
        for start in range(0, len(labels), rows):
            block = self.solution_centres[start : start + rows]
            labels[start : start + rows] = np.argmin(z_sq - block @ twice_z_t, axis=1)
        return labels

    def step(self, positions: np.ndarray, method: str) -> StepResult:
        """One Lloyd step on the grid; positions (n, 2) in metres.

        Per cell, with w = phi(q) * pixel area summed over its pixels: mass ``sum w``,
        first moment ``sum w q``, and cost ``sum w |F q - z_i|^2 = sum w |F q|^2
        - 2 z_i . F (sum w q) + |z_i|^2 mass``, so only four weighted bincounts of
        precomputed per-pixel terms depend on the assignment.
        """
        n = len(positions)
        z = self.sensor.to_solution(positions)
        labels = self.assign(z, method)
        mass, first_x, first_y, spread = (
            np.bincount(labels, column, minlength=n) for column in self.terms
        )
        first = np.column_stack([first_x, first_y])
        cost = (
            spread
            - 2.0 * np.einsum("ij,ij->i", z, self.sensor.to_solution(first))
            + np.einsum("ij,ij->i", z, z) * mass
        )
        with np.errstate(invalid="ignore", divide="ignore"):
            centroids = first / mass[:, None]
        next_positions = np.where(mass[:, None] > 0, centroids, positions)
        return StepResult(mass, centroids, cost, next_positions)


def make_positions(n: int, seed: int) -> np.ndarray:
    """Seeded uniform random positions in the SIDE_M x SIDE_M square, shape (n, 2), metres."""
    return np.random.default_rng(seed).uniform(0.0, SIDE_M, size=(n, 2))


def cell_polygon(sensor: Sensor, region: ConvexRegion, positions: np.ndarray, i: int) -> np.ndarray:
    """Agent i's anisotropic Voronoi cell built independently in physical space.

    Intersection (shapely) of Q with ``{q : 2 (p_j - p_i)^T L q <= p_j^T L p_j -
    p_i^T L p_i}`` for every j != i. Returns the (k, 2) vertices, counter-clockwise.
    """
    metric = sensor.L
    far = 100.0 * region.diameter
    planes = [shapely.Polygon(region.vertices)]
    p_i = positions[i]
    for j in np.flatnonzero(np.arange(len(positions)) != i):
        normal = 2.0 * metric @ (positions[j] - p_i)
        offset = positions[j] @ metric @ positions[j] - p_i @ metric @ p_i
        unit = normal / np.linalg.norm(normal)
        foot = unit * offset / np.linalg.norm(normal)  # a point on the bisector line
        along = np.array([-unit[1], unit[0]]) * far
        planes.append(
            shapely.Polygon(
                [foot - along, foot + along, foot + along - far * unit, foot - along - far * unit]
            )
        )
    cell = shapely.orient_polygons(shapely.intersection_all(planes))
    return np.asarray(cell.exterior.coords)[:-1]


def reference_moments(
    sensor: Sensor, polygon: np.ndarray, site: np.ndarray, density
) -> dict[str, np.ndarray | float]:
    """Mass, centroid, cost and area of one convex polygon by adaptive cubature.

    The polygon (k, 2) is cut into a fan of triangles; each triangle (v0, v1, v2) is the
    image of the unit square under ``(s, t) -> v0 + s (v1 - v0) + s t (v2 - v1)`` (Duffy),
    Jacobian ``2 area s``, so the integrand stays smooth and Gauss-Kronrod converges.
    ``site`` (2,) is the agent the cost is measured from. Returns ``mass``, ``centroid``
    (2,), ``cost``, ``area`` and ``error``: the cubature's error estimate relative to the
    integrals.
    """
    v0, v1, v2 = polygon[0], polygon[1:-1], polygon[2:]  # fan: (T, 2) each
    twice_area = np.abs(
        (v1[:, 0] - v0[0]) * (v2[:, 1] - v0[1]) - (v1[:, 1] - v0[1]) * (v2[:, 0] - v0[0])
    )
    metric = sensor.L

    def integrand(st: np.ndarray) -> np.ndarray:
        s, t = st[:, :1, None], st[:, 1:, None]  # (P, 1, 1)
        q = v0 + s * (v1 - v0) + s * t * (v2 - v1)  # (P, T, 2)
        d = q - site
        weight = density(q) * twice_area * s[..., 0]  # (P, T)
        cost = np.einsum("pti,ij,ptj->pt", d, metric, d)
        terms = np.stack(
            [
                weight,
                weight * q[..., 0],
                weight * q[..., 1],
                weight * cost,
                twice_area * s[..., 0] * np.ones_like(cost),
            ],
            axis=-1,
        )
        return terms.sum(axis=1)  # (P, 5): mass, first x, first y, cost, area

    result = cubature(integrand, [0.0, 0.0], [1.0, 1.0], rule="gk21", rtol=REFERENCE_RTOL, atol=0.0)
    if result.status != "converged":
        raise RuntimeError(f"reference cubature did not converge: {result.status}")
    mass, first_x, first_y, cost, area = result.estimate
    return {
        "mass": mass,
        "centroid": np.array([first_x, first_y]) / mass,
        "cost": cost,
        "area": area,
        "error": float(np.max(result.error / np.abs(result.estimate))),
    }


def check_cells(region: ConvexRegion, positions: np.ndarray, count: int, seed: int) -> np.ndarray:
    """Indices of the cells to check: agents nearest to Q's corners, then random ones."""
    corners = [int(np.argmin(np.linalg.norm(positions - v, axis=1))) for v in region.vertices]
    chosen = list(dict.fromkeys(corners))[:count]
    others = np.setdiff1d(np.arange(len(positions)), chosen)
    rng = np.random.default_rng(seed)
    extra = rng.choice(others, size=min(count - len(chosen), len(others)), replace=False)
    return np.array(chosen + sorted(extra.tolist()), dtype=np.intp)


def cell_errors(
    result: StepResult, mass: np.ndarray, centroids: np.ndarray, cost: np.ndarray, area: np.ndarray
) -> dict[str, np.ndarray]:
    """Per-cell relative errors of ``result`` against reference values for the same cells.

    ``mass``, ``cost``, ``area`` (n,) and ``centroids`` (n, 2) are the reference; ``result``
    holds the same n cells. Centroid error is relative to ``sqrt(area)``; it is NaN for a
    cell the result left empty.
    """
    shift = np.linalg.norm(result.centroids - centroids, axis=1)
    return {
        "mass": np.abs(result.mass - mass) / mass,
        "centroid": shift / np.sqrt(area),
        "cost": np.abs(result.cost - cost) / cost,
    }


def summarize(errors: dict[str, np.ndarray]) -> dict[str, float]:
    """Max and median of each error over the cells (empty grid cells left out)."""
    out = {}
    for name, values in errors.items():
        finite = values[np.isfinite(values)]
        out[f"{name}_max"] = float(np.max(finite))
        out[f"{name}_median"] = float(np.median(finite))
    return out


def time_steps(
    steps: dict[str, Callable[[], object]], repeats: int, warmup: int
) -> dict[str, dict]:
    """Wall time of each zero-argument callable, in milliseconds.

    The callables run round-robin (one of each per repetition) so that a change of load
    on the machine hits all of them alike; the garbage collector is off while timing.
    Returns ``{name: {"median_ms", "min_ms", "samples_ms"}}``.
    """
    for _ in range(warmup):
        for step in steps.values():
            step()
    samples = {name: [] for name in steps}
    gc_was_enabled = gc.isenabled()
    gc.disable()
    try:
        for _ in range(repeats):
            for name, step in steps.items():
                start = time.perf_counter()
                step()
                samples[name].append(1e3 * (time.perf_counter() - start))
    finally:
        if gc_was_enabled:
            gc.enable()
    return {
        name: {"median_ms": float(np.median(s)), "min_ms": float(np.min(s)), "samples_ms": s}
        for name, s in samples.items()
    }


def run_case(
    n: int,
    density_name: str,
    *,
    pixels: int,
    repeats: int,
    warmup: int,
    n_check: int,
    seed: int,
    before=None,
) -> dict:
    """Time and check one (N, density) case; returns a JSON-ready dict.

    ``before``: :mod:`anicov.geometry.partition` of an earlier revision, whose partition
    is timed beside the current one (``partition`` and ``partition_before``).
    """
    region = ConvexRegion.rectangle(SIDE_M, SIDE_M)
    density = DENSITIES[density_name]
    positions = make_positions(n, seed)
    grid = GridBaseline(SENSOR, region, density, pixels)

    soup = exact_cells(SENSOR, region, positions)
    steps = {
        "exact": lambda: exact_step(SENSOR, region, positions, density),
        "exact_cells": lambda: exact_cells(SENSOR, region, positions),
        "exact_moments": lambda: density.moments(soup),
    }
    if before is not None:
        steps["partition"] = lambda: partition(SENSOR, region, positions, density)
        steps["partition_before"] = lambda: before.partition(SENSOR, region, positions, density)
    steps.update({f"grid_{m}": (lambda m=m: grid.step(positions, m)) for m in ASSIGNMENTS})
    timing = time_steps(steps, repeats, warmup)
    faster = min(ASSIGNMENTS, key=lambda m: timing[f"grid_{m}"]["median_ms"])

    exact = exact_step(SENSOR, region, positions, density)
    exact_area = partition(SENSOR, region, positions, density).soup.signed_areas()
    gridded = {m: grid.step(positions, m) for m in ASSIGNMENTS}
    z = SENSOR.to_solution(positions)
    dense_agrees = float(np.mean(grid.assign(z, "dense") == grid.assign(z, "kdtree")))

    picked = check_cells(region, positions, n_check, seed)
    refs = [
        reference_moments(SENSOR, cell_polygon(SENSOR, region, positions, i), positions[i], density)
        for i in picked
    ]
    ref_mass = np.array([r["mass"] for r in refs])
    ref_centroids = np.array([r["centroid"] for r in refs])
    ref_cost = np.array([r["cost"] for r in refs])
    ref_area = np.array([r["area"] for r in refs])

    def on_picked(result: StepResult) -> StepResult:
        return StepResult(
            result.mass[picked],
            result.centroids[picked],
            result.cost[picked],
            result.next_positions[picked],
        )

    exact_vs_ref = summarize(
        cell_errors(on_picked(exact), ref_mass, ref_centroids, ref_cost, ref_area)
    )
    grid_vs_ref = summarize(
        cell_errors(on_picked(gridded[faster]), ref_mass, ref_centroids, ref_cost, ref_area)
    )
    grid_vs_exact = summarize(
        cell_errors(gridded[faster], exact.mass, exact.centroids, exact.cost, exact_area)
    )
    grid_vs_exact["total_cost"] = float(
        abs(gridded[faster].cost.sum() - exact.cost.sum()) / exact.cost.sum()
    )
    reference_error = max(r["error"] for r in refs)
    # The exact error cannot be certified below the reference's own error or rounding.
    floor = max(reference_error, np.finfo(float).eps)
    ratio = {
        name: grid_vs_ref[f"{name}_max"] / max(exact_vs_ref[f"{name}_max"], floor)
        for name in ("mass", "centroid", "cost")
    }
    return {
        "n": n,
        "density": density_name,
        "timing": timing,
        "grid_faster": faster,
        "grid_pixels_in_region": len(grid.centres),
        "grid_empty_cells": int(np.sum(gridded[faster].mass == 0)),
        "grid_assignments_agree": dense_agrees,
        "checked_cells": picked.tolist(),
        "reference_error": reference_error,
        "exact_vs_reference": exact_vs_ref,
        "grid_vs_reference": grid_vs_ref,
        "grid_vs_exact": grid_vs_exact,
        "accuracy_ratio_min": min(ratio.values()),
        "accuracy_ratio": ratio,
    }


def check_targets(cases: list[dict]) -> list[dict]:
    """The three targets of the benchmark, each with ``met`` and the figures behind it."""
    by_key = {(c["n"], c["density"]): c for c in cases}
    targets = []
    if (1000, "uniform") in by_key:
        median = by_key[1000, "uniform"]["timing"]["exact"]["median_ms"]
        targets.append(
            {
                "target": f"N = 1000 uniform, exact step <= {STEP_TARGET_MS:g} ms (median)",
                "met": median <= STEP_TARGET_MS,
                "detail": f"{median:.1f} ms",
            }
        )
    small = [c for c in cases if c["n"] <= 100]
    if small:
        speedups = [best_grid_ms(c) / c["timing"]["exact"]["median_ms"] for c in small]
        targets.append(
            {
                "target": "exact faster than the best 200 x 200 grid at N <= 100 (medians)",
                "met": all(s > 1.0 for s in speedups),
                "detail": ", ".join(
                    f"N={c['n']} {c['density']}: x{s:.2f}"
                    for c, s in zip(small, speedups, strict=True)
                ),
            }
        )
        worst = min(small, key=lambda c: c["accuracy_ratio_min"])
        targets.append(
            {
                "target": "exact >= 100 x more accurate than the grid at N <= 100 "
                "(max error vs the independent reference, worst of mass/centroid/cost)",
                "met": all(c["accuracy_ratio_min"] >= 100.0 for c in small),
                "detail": f"smallest ratio >= {worst['accuracy_ratio_min']:.2g} "
                f"(N={worst['n']} {worst['density']})",
            }
        )
    return targets


def best_grid_ms(case: dict) -> float:
    """Median time of the faster grid assignment of a case, milliseconds."""
    return case["timing"][f"grid_{case['grid_faster']}"]["median_ms"]


def numerics_info() -> dict:
    """The machine, its BLAS and the threading/BLAS environment variables.

    The machine is :func:`common.machine_info` with numpy, scipy and shapely.
    """
    blas = np.show_config(mode="dicts")["Build Dependencies"]["blas"]
    env_words = ("BLAS", "OMP_", "MKL", "CORETYPE", "NUM_THREADS")
    return {
        **machine_info(("numpy", "scipy", "shapely")),
        "blas": {k: blas.get(k) for k in ("name", "version", "openblas configuration")},
        "environment": {
            k: v for k, v in sorted(os.environ.items()) if any(w in k for w in env_words)
        },
    }


def fmt_load(load: list[float]) -> str:
    """Load averages as ``a / b / c``."""
    return " / ".join(f"{x:.2f}" for x in load)


def format_report(report: dict) -> str:
    """The results as Markdown: machine, timing table, accuracy table, targets."""
    m, s = report["machine"], report["settings"]
    dirty = ", ".join(report["git"]["uncommitted"]) or "none"
    lines = [
        "# Partition benchmark: one full Lloyd step, exact vs 200 x 200 grid",
        "",
        f"Command: `{report['command']}`  ",
        f"Date (UTC): {report['date_utc']}; commit {report['git']['commit']}; uncommitted "
        f"changes in anicov/geometry: {dirty}  ",
        f"Machine: {m['cpu']}, {m['logical_cpus']} logical CPUs, {m['platform']}, "
        f"Python {m['python']}, numpy {m['versions']['numpy']}, scipy "
        f"{m['versions']['scipy']}, shapely {m['versions']['shapely']}  ",
        f"BLAS: {m['blas']['name']} {m['blas']['version']} "
        f"({m['blas']['openblas configuration']}); environment: {m['environment'] or '{}'}; "
        f"load average (1, 5, 15 min) at start {fmt_load(m['load_average_start'])}, "
        f"at end {fmt_load(m['load_average_end'])}  ",
        f"Region {SIDE_M:g} x {SIDE_M:g} square; sensor a, b, c, theta = 2, 1, 1, -pi/6; "
        f"seeded uniform random positions (seed {s['seed']}); grid {s['grid_pixels']} x "
        f"{s['grid_pixels']} pixels; {s['repeats']} timed repetitions after "
        f"{s['warmup']} warm-up, round-robin.",
        "",
        "## Time per Lloyd step (ms, median / min)",
        "",
        "| N | density | exact | (its cells) | (its moments) | grid kdtree | grid dense "
        "| baseline | exact speed-up |",
        "|---:|---|---:|---:|---:|---:|---:|---|---:|",
    ]
    for c in report["cases"]:
        t = c["timing"]
        cell = {k: f"{v['median_ms']:.2f} / {v['min_ms']:.2f}" for k, v in t.items()}
        lines.append(
            f"| {c['n']} | {c['density']} | {cell['exact']} | {cell['exact_cells']} "
            f"| {cell['exact_moments']} | {cell['grid_kdtree']} "
            f"| {cell['grid_dense']} | {c['grid_faster']} | "
            f"x{best_grid_ms(c) / t['exact']['median_ms']:.2f} |"
        )
    if s.get("before"):
        lines += [
            "",
            f"## The partition against revision {s['before']} (ms, median / min, "
            "the same repetitions)",
            "",
            "| N | density | now | before | speed-up |",
            "|---:|---|---:|---:|---:|",
        ]
        for c in report["cases"]:
            now, then = c["timing"]["partition"], c["timing"]["partition_before"]
            lines.append(
                f"| {c['n']} | {c['density']} | {now['median_ms']:.2f} / "
                f"{now['min_ms']:.2f} | {then['median_ms']:.2f} / {then['min_ms']:.2f} "
                f"| x{then['median_ms'] / now['median_ms']:.2f} |"
            )
    agree = min(c["grid_assignments_agree"] for c in report["cases"])
    lines += [
        "",
        "Speed-up = baseline (faster grid) median / exact median; > 1 means exact is "
        'faster. "(its cells)" and "(its moments)" time the two parts of the exact '
        "step alone (Qhull cells; density moments of given cells); the rest of a step is "
        "input checks and the centroid/cost arithmetic. The grid's pixel centres, "
        "phi(q) x pixel area and F q are computed once per case, outside the timing; the "
        "kd-tree is rebuilt every step. The two grid assignments give the same owner to "
        f"{100 * agree:.4f} % of the pixels (worst case).",
        "",
        "## Accuracy (relative errors; max / median over cells)",
        "",
        "Mass: |dm|/m. Centroid: |dC| / sqrt(cell area). Cost: |dH_i|/H_i. "
        '"vs ref": the checked cells against the independent reference (shapely cell, '
        f'adaptive cubature, rtol {REFERENCE_RTOL:g}). "grid vs exact": all cells.',
        "",
        "| N | density | exact vs ref: mass / centroid / cost (max) | grid vs ref (max) "
        "| grid vs exact: mass | centroid | cost | total cost | ratio >= |",
        "|---:|---|---|---|---|---|---|---:|---:|",
    ]
    for c in report["cases"]:
        e, r, g = c["exact_vs_reference"], c["grid_vs_reference"], c["grid_vs_exact"]
        maxima = [
            " / ".join(f"{d[f'{k}_max']:.1e}" for k in ("mass", "centroid", "cost")) for d in (e, r)
        ]
        spreads = [
            f"{g[f'{k}_max']:.1e} / {g[f'{k}_median']:.1e}" for k in ("mass", "centroid", "cost")
        ]
        lines.append(
            f"| {c['n']} | {c['density']} | {' | '.join(maxima)} | "
            f"{' | '.join(spreads)} | {g['total_cost']:.1e} | "
            f"{c['accuracy_ratio_min']:.1e} |"
        )
    lines += [
        "",
        "Ratio = grid max error / exact max error against the reference, the worst of "
        "mass, centroid and cost, with the exact error floored at the reference's own "
        "error estimate (so it is a lower bound).",
        "",
        "## Targets",
        "",
    ]
    lines += [
        f"- {'MET' if t['met'] else 'MISSED'}: {t['target']} -- {t['detail']}"
        for t in report["targets"]
    ]
    empty = [c for c in report["cases"] if c["grid_empty_cells"]]
    if empty:
        lines += [
            "",
            "Grid cells with no pixel (left out of the centroid errors): "
            + ", ".join(f"N={c['n']} {c['density']}: {c['grid_empty_cells']}" for c in empty),
        ]
    return "\n".join(lines) + "\n"


def run(
    sizes: tuple[int, ...],
    *,
    pixels: int,
    repeats: int,
    warmup: int,
    n_check: int,
    seed: int,
    command: str,
    before: str | None = None,
) -> dict:
    """Every (N, density) case, the targets, the machine: the full JSON-ready report."""
    load_at_start = list(os.getloadavg())
    module = module_at(before, "anicov/geometry/partition.py") if before else None
    cases = [
        run_case(
            n,
            name,
            pixels=pixels,
            repeats=repeats,
            warmup=warmup,
            n_check=n_check,
            seed=seed,
            before=module,
        )
        for n in sizes
        for name in DENSITIES
    ]
    return {
        "command": command,
        "date_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "git": git_state((":/anicov/geometry",)),
        "machine": {
            **numerics_info(),
            "load_average_start": load_at_start,
            "load_average_end": list(os.getloadavg()),
        },
        "settings": {
            "sizes": list(sizes),
            "grid_pixels": pixels,
            "repeats": repeats,
            "warmup": warmup,
            "n_check": n_check,
            "seed": seed,
            "region_side_m": SIDE_M,
            "sensor": {"a": SENSOR.a, "b": SENSOR.b, "c": SENSOR.c, "theta": SENSOR.theta},
            "densities": {k: repr(v) for k, v in DENSITIES.items()},
            "reference_rtol": REFERENCE_RTOL,
            "before": before,
        },
        "cases": cases,
        "targets": check_targets(cases),
    }


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark, print the report, write the results files."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--sizes",
        type=int,
        nargs="+",
        default=[10, 100, 1000],
        help="numbers of agents N (default: 10 100 1000)",
    )
    parser.add_argument(
        "--pixels", type=int, default=200, help="grid pixels per side (default: 200)"
    )
    parser.add_argument(
        "--repeats",
        type=int,
        default=21,
        help="timed repetitions per method and case (default: 21)",
    )
    parser.add_argument("--warmup", type=int, default=2, help="untimed runs first (default: 2)")
    parser.add_argument(
        "--check-cells",
        type=int,
        default=6,
        help="cells per case checked against the reference (default: 6)",
    )
    parser.add_argument("--seed", type=int, default=1, help="positions seed (default: 1)")
    parser.add_argument(
        "--before",
        metavar="REV",
        help="also time anicov.geometry.partition of this git revision, side by side",
    )
    parser.add_argument(
        "--out-dir",
        type=Path,
        default=RESULTS_DIR,
        help="where partition.json and partition.md go (default: bench/results)",
    )
    args = parser.parse_args(argv)
    command = " ".join(
        [".venv/bin/python", "bench/bench_partition.py", *(sys.argv[1:] if argv is None else argv)]
    )
    report = run(
        tuple(args.sizes),
        pixels=args.pixels,
        repeats=args.repeats,
        warmup=args.warmup,
        n_check=args.check_cells,
        seed=args.seed,
        command=command,
        before=args.before,
    )
    text = format_report(report)
    print(text)
    args.out_dir.mkdir(parents=True, exist_ok=True)
    (args.out_dir / "partition.json").write_text(json.dumps(report, indent=1) + "\n")
    (args.out_dir / "partition.md").write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
