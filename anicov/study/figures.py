"""The paper's Figs. 6-11, and the orientation comparison's figures, from a study's result.

The result is a :class:`~anicov.study.runner.StudyResult`.

Figures are :class:`matplotlib.figure.Figure` objects saved to PNG, never pyplot's: no
backend to choose at import, no global state, nothing to close.

Compute functions (``*_view``, :func:`sweep_summary`) return plain data objects; the
``plot_*`` functions only draw them. Spatial plots have equal aspect; squares mark the
initial positions and circles the final ones, as in the paper. Cells are exact polygons
while every agent has the same sensor; otherwise (curved, maybe disconnected cells) a
label image of the general partition at :data:`PLOT_PIXELS` pixels along Q's longer side,
with its cell boundaries traced.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Ellipse, Patch, Polygon
from matplotlib.ticker import FormatStrFormatter, LogLocator, NullFormatter

from anicov.geometry import UniformDensity, grid_partition, partition

from .runner import StudyResult, StudyRun

DPI = 180
LENGTH = "length unit"
#: Pixels along Q's longer side of the label image of curved cells.
PLOT_PIXELS = 500
#: Fejes Toth's constant: second moment of a regular hexagon of unit area, 5 / (18 sqrt 3).
HEXAGON_MOMENT = 5.0 / (18.0 * math.sqrt(3.0))


# ----------------------------------------------------------------------------- data


@dataclass(frozen=True, eq=False)
class GridImage:
    """Cell labels on a grid (general case): ``labels`` (ny, nx), -1 outside Q."""

    labels: np.ndarray
    extent: tuple[float, float, float, float]


@dataclass(frozen=True, eq=False)
class DensityImage:
    """phi on a grid of the view's coordinates: ``x`` (nx,), ``y`` (ny,), ``phi`` (ny, nx)."""

    x: np.ndarray
    y: np.ndarray
    phi: np.ndarray


@dataclass(frozen=True, eq=False)
class SpatialView:
    """What a trajectory/partition plot shows, in one coordinate system.

    Attributes
    ----------
    region : (k, 2) polygon of Q (or F Q)
    cells : list of (k_i, 2) polygons, or None
    grid : GridImage or None
    trajectories : (T, n, 2)
    ellipses : list of (centre (2,), width, height, angle_deg), sensor level sets
    box : (2, 2) start box to outline, or None
    title, xlabel, ylabel : str
    markers : {"both", "initial", "final"}
        Squares at the first positions, circles at the last ones, or only one kind.
    density : DensityImage or None
        phi sampled on a grid, drawn as shading (non-uniform densities only).
    sensor_axes : bool
        Draw the level sets solid in the agents' colours with each sensor's ``a`` axis
        (orientation figures), instead of the paper figures' dotted grey outlines.
    """

    region: np.ndarray
    cells: list[np.ndarray] | None
    grid: GridImage | None
    trajectories: np.ndarray
    ellipses: list[tuple[np.ndarray, float, float, float]]
    box: np.ndarray | None
    title: str
    xlabel: str
    ylabel: str
    markers: str = "both"
    density: DensityImage | None = None
    sensor_axes: bool = False


@dataclass(frozen=True)
class SweepSummary:
    """One row per N of a sweep, sorted by N."""

    n: np.ndarray
    settling_step: np.ndarray
    final_cost: np.ndarray
    steps: np.ndarray
    converged: np.ndarray
    reference_cost: np.ndarray | None  # Fejes Toth lower bound, uniform density only
    title: str


def _initial_sensors(record: StudyRun) -> tuple:
    return record.problem.initial_sensors(record.n)


def _final_sensors(record: StudyRun) -> tuple:
    return record.run.sensors or _initial_sensors(record)


def _density_at(record: StudyRun, initial: bool = False):
    """The density at the run's end (or start): the density itself unless it moves."""
    problem = record.problem
    if not problem.moving:
        return problem.density
    return problem.density_at(0.0 if initial else float(record.run.times_s[-1]))


def _partition_at(record: StudyRun, positions: np.ndarray, sensors=None, initial: bool = False):
    """(exact cell polygons, None) for equal sensors, else (None, label image)."""
    problem = record.problem
    density = _density_at(record, initial)
    sensors = tuple(sensors if sensors is not None else _initial_sensors(record))
    if all(s == sensors[0] for s in sensors):
        return partition(sensors[0], problem.region, positions, density).cells, None
    xmin, ymin, xmax, ymax = problem.region.bounds
    pixel = max(xmax - xmin, ymax - ymin) / PLOT_PIXELS
    grid = grid_partition(list(sensors), problem.region, positions, density, pixel)
    ny, nx = grid.labels.shape
    x0, y0 = grid.origin
    h = grid.resolution
    return None, GridImage(grid.labels, (x0, x0 + nx * h, y0, y0 + ny * h))


def _level_sets(record: StudyRun, positions: np.ndarray, sensors=None, fill: float = 0.12):
    """Sensor level-set ellipses sized to cover ``fill`` of an average cell."""
    problem = record.problem
    sensors = list(sensors if sensors is not None else _initial_sensors(record))
    cell_area = problem.region.area / len(positions)
    out = []
    for p, s in zip(positions, sensors, strict=True):
        r = math.sqrt(fill * cell_area * s.c * s.c / (math.pi * s.a * s.b))
        out.append((p, 2 * r * s.a / s.c, 2 * r * s.b / s.c, math.degrees(s.theta)))
    return out


def _density_image(record: StudyRun, to_physical=None, samples: int = 160, initial=False):
    """The density phi over the view's bounding box (None for a uniform density).

    A moving density is drawn as it is at the run's end (``initial``: at its start).
    """
    problem = record.problem
    density = _density_at(record, initial)
    if isinstance(density, UniformDensity):
        return None
    region = problem.region.vertices
    if to_physical is not None:
        region = region @ np.linalg.inv(to_physical).T
    lo, hi = region.min(axis=0), region.max(axis=0)
    x, y = np.linspace(lo[0], hi[0], samples), np.linspace(lo[1], hi[1], samples)
    grid = np.stack(np.meshgrid(x, y), axis=-1)
    if to_physical is not None:
        grid = grid @ to_physical.T
    return DensityImage(x, y, density(grid))


def _sensor_text(record: StudyRun) -> str:
    problem = record.problem
    turned = record.law.optimises
    if problem.exact:
        s = problem.sensor
        theta = f"θ₀={angle_text(s.theta)}, θ optimised" if turned else f"θ={angle_text(s.theta)}"
        return f"a={s.a:g}, b={s.b:g}, c={s.c:g}, {theta}"
    return f"{len(problem.sensors)} sensors" + (", θ optimised" if turned else "")


def angle_text(theta: float) -> str:
    """``-pi/6`` style text for simple fractions of pi, else radians (``0.3 rad``)."""
    for q in range(1, 13):
        p = round(theta / math.pi * q)
        if p != 0 and abs(theta - p * math.pi / q) < 1e-9:
            sign = "−" if p < 0 else ""
            p = abs(p)
            numerator = "π" if p == 1 else f"{p}π"
            return f"{sign}{numerator}" if q == 1 else f"{sign}{numerator}/{q}"
    return "0" if theta == 0 else f"{theta:.4g} rad"


def physical_view(record: StudyRun, title: str | None = None) -> SpatialView:
    """Trajectories in Q with the partition at the final positions (Fig. 6b/6c)."""
    final = record.run.final_positions
    sensors = _final_sensors(record)
    cells, grid = _partition_at(record, final, sensors)
    kind = "isotropic" if record.label == "isotropic" else "anisotropic"
    title = title or (
        f"Physical space: {kind} sensors ({_sensor_text(record)}), "
        f"N = {record.n}\nfinal {kind} Voronoi partition"
    )
    return SpatialView(
        record.problem.region.vertices,
        cells,
        grid,
        record.run.positions,
        _level_sets(record, final, sensors),
        None,
        title,
        f"x [{LENGTH}]",
        f"y [{LENGTH}]",
        density=_density_image(record),
    )


def solution_view(record: StudyRun) -> SpatialView:
    """Trajectories of ``z = F p`` with the ordinary Voronoi partition of F Q (Fig. 6a)."""
    problem = record.problem
    if not (problem.exact and record.run.method == "exact"):
        raise ValueError("solution space exists only when all agents share one sensor")
    F = problem.sensor.F
    cells, _ = _partition_at(record, record.run.final_positions)
    z = record.run.positions @ F.T
    return SpatialView(
        problem.region.vertices @ F.T,
        [c @ F.T for c in cells],
        None,
        z,
        [],
        None,
        f"Solution space z = F p ({_sensor_text(record)}), "
        f"N = {record.n}\nfinal ordinary Voronoi partition of F Q",
        "z₁ = (F p)₁ [dimensionless]",
        "z₂ = (F p)₂ [dimensionless]",
        density=_density_image(record, problem.sensor.F_inv),
    )


def initial_view(record: StudyRun, box: np.ndarray | None) -> SpatialView:
    """Initial positions with their partition and the start box (Fig. 9)."""
    start = record.run.initial_positions
    cells, grid = _partition_at(record, start, initial=True)
    seed = "" if record.seed is None else f", seed {record.seed}"
    return SpatialView(
        record.problem.region.vertices,
        cells,
        grid,
        start[None],
        [],
        box,
        f"Initial condition: N = {record.n}{seed}\n"
        f"initial anisotropic partition ({_sensor_text(record)})",
        f"x [{LENGTH}]",
        f"y [{LENGTH}]",
        markers="initial",
        density=_density_image(record, initial=True),
    )


def final_view(record: StudyRun) -> SpatialView:
    """Final positions and partition of a sweep run (Fig. 9, right)."""
    final = record.run.final_positions
    sensors = _final_sensors(record)
    cells, grid = _partition_at(record, final, sensors)
    return SpatialView(
        record.problem.region.vertices,
        cells,
        grid,
        final[None],
        _level_sets(record, final, sensors),
        None,
        f"After {record.run.steps} {record.law.kind} steps: N = {record.n}\n"
        "final anisotropic partition",
        f"x [{LENGTH}]",
        f"y [{LENGTH}]",
        markers="final",
        density=_density_image(record),
    )


def sweep_summary(result: StudyResult) -> SweepSummary:
    """Settling step and final cost per N (Figs. 10, 11)."""
    runs = sorted(result.anisotropic, key=lambda r: r.n)
    n = np.array([r.n for r in runs])
    reference = None
    problem = runs[0].problem
    if (
        problem.exact
        and isinstance(problem.density, UniformDensity)
        and all(r.run.method == "exact" for r in runs)
    ):
        # Fejes Toth: in F Q (area |det F| A) N points have cost >= N G (area / N)^2; the
        # map back to Q divides by |det F|, and phi = value scales it.
        area = problem.region.area
        reference = HEXAGON_MOMENT * problem.density.value * problem.sensor.det_F * area * area / n
    return SweepSummary(
        n,
        np.array([r.run.settling_step for r in runs]),
        np.array([r.run.final_cost for r in runs]),
        np.array([r.run.steps for r in runs]),
        np.array([r.run.converged for r in runs]),
        reference,
        f"{_sensor_text(runs[0])}, {runs[0].law.kind} law",
    )


# ----------------------------------------------------------------------------- plots


def _colours(n: int) -> list:
    cmap = matplotlib.colormaps.get_cmap("tab10" if n <= 10 else "tab20")
    return [cmap(i % cmap.N) for i in range(n)]


def _draw_spatial(ax, view: SpatialView) -> list:
    """Draw one view on ``ax``; returns the legend handles."""
    n = view.trajectories.shape[1]
    colours = _colours(n)
    handles = []
    if view.density is not None:
        outline = Polygon(view.region, closed=True, transform=ax.transData)
        shade = ax.contourf(
            view.density.x,
            view.density.y,
            view.density.phi,
            levels=12,
            cmap="Greys",
            alpha=0.35,
            zorder=0,
        )
        shade.set_clip_path(outline)
        handles.append(Patch(facecolor="0.6", alpha=0.35, label="density φ (darker = higher)"))
    if view.grid is not None:
        labels = view.grid.labels
        masked = np.ma.masked_less(labels, 0)
        ax.imshow(
            masked,
            origin="lower",
            extent=view.grid.extent,
            interpolation="nearest",
            cmap=ListedColormap(colours),
            vmin=-0.5,
            vmax=n - 0.5,
            alpha=0.25,
        )
        x0, x1, y0, y1 = view.grid.extent
        ny, nx = labels.shape
        xs = x0 + (np.arange(nx) + 0.5) * (x1 - x0) / nx
        ys = y0 + (np.arange(ny) + 0.5) * (y1 - y0) / ny
        for i in np.unique(labels[labels >= 0]):
            ax.contour(
                xs, ys, (labels == i).astype(float), levels=[0.5], colors="0.35", linewidths=0.8
            )
        handles.append(
            Patch(facecolor="0.9", edgecolor="0.35", label="Voronoi cells (curved: label image)")
        )
    if view.cells is not None:
        for i, cell in enumerate(view.cells):
            if len(cell):
                ax.add_patch(
                    Polygon(cell, closed=True, facecolor=colours[i], alpha=0.15, edgecolor="none")
                )
                ax.add_patch(
                    Polygon(cell, closed=True, fill=False, edgecolor="0.35", linewidth=0.8)
                )
        handles.append(Patch(facecolor="0.9", edgecolor="0.35", label="Voronoi cells"))
    ax.add_patch(Polygon(view.region, closed=True, fill=False, edgecolor="black", linewidth=1.6))
    handles.append(Line2D([], [], color="black", linewidth=1.6, label="region boundary"))
    if view.box is not None:
        (x0, y0), (x1, y1) = view.box
        ax.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], "--", color="0.3", linewidth=1)
        handles.append(Line2D([], [], color="0.3", linestyle="--", label="start box"))
    for i, (centre, width, height, angle) in enumerate(view.ellipses):
        if view.sensor_axes:
            ax.add_patch(
                Ellipse(
                    centre,
                    width,
                    height,
                    angle=angle,
                    fill=False,
                    edgecolor=colours[i],
                    linewidth=1.6,
                    zorder=4,
                )
            )
            along = (
                0.5
                * max(width, height)
                * np.array([math.cos(math.radians(angle)), math.sin(math.radians(angle))])
            )
            if height > width:  # the long axis is b, across a
                along = 0.5 * height * np.array([-along[1], along[0]]) / np.hypot(*along)
            ax.plot(
                *np.transpose([centre - along, centre + along]),
                "-",
                color="black",
                linewidth=0.9,
                zorder=4,
            )
        else:
            ax.add_patch(
                Ellipse(
                    centre,
                    width,
                    height,
                    angle=angle,
                    fill=False,
                    edgecolor="0.25",
                    linestyle=":",
                    linewidth=1.0,
                )
            )
    if view.ellipses and view.sensor_axes:
        handles.append(
            Line2D(
                [],
                [],
                color="0.25",
                linewidth=1.6,
                label="sensor level set ‖q − p‖_L = r, long axis",
            )
        )
    elif view.ellipses:
        handles.append(
            Line2D([], [], color="0.25", linestyle=":", label="sensor level set ‖q − p‖_L = r")
        )
    traj = view.trajectories
    marker_size = 7 if n <= 10 else 4.5
    if len(traj) > 1:
        for i in range(n):
            ax.plot(traj[:, i, 0], traj[:, i, 1], "-", color=colours[i], linewidth=1.4)
        handles.append(Line2D([], [], color="0.3", linewidth=1.4, label="trajectory"))
    if view.markers in ("both", "initial"):
        for i in range(n):
            ax.plot(
                *traj[0, i],
                "s",
                color=colours[i],
                markeredgecolor="black",
                markersize=marker_size,
                zorder=5,
            )
        handles.append(
            Line2D(
                [],
                [],
                marker="s",
                linestyle="none",
                color="0.6",
                markeredgecolor="black",
                label="initial position",
            )
        )
    if view.markers in ("both", "final"):
        for i in range(n):
            ax.plot(
                *traj[-1, i],
                "o",
                color=colours[i],
                markeredgecolor="black",
                markersize=marker_size,
                zorder=6,
            )
        handles.append(
            Line2D(
                [],
                [],
                marker="o",
                linestyle="none",
                color="0.6",
                markeredgecolor="black",
                label="final position",
            )
        )
    lo, hi = view.region.min(axis=0), view.region.max(axis=0)
    pad = 0.04 * float(np.max(hi - lo))
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")
    ax.set_xlabel(view.xlabel)
    ax.set_ylabel(view.ylabel)
    ax.set_title(view.title, fontsize=10)
    ax.grid(True, linewidth=0.3, alpha=0.5)
    return handles


def _save(fig, path: Path) -> Path:
    fig.savefig(path, dpi=DPI, bbox_inches="tight")
    return path


def plot_spatial(view: SpatialView, path: Path) -> Path:
    """One spatial view to a PNG."""
    lo, hi = view.region.min(axis=0), view.region.max(axis=0)
    aspect = float((hi[1] - lo[1]) / (hi[0] - lo[0]))
    width = 6.4 if aspect <= 1.3 else 4.8
    fig = Figure(figsize=(width, min(width * aspect, 7.5) + 1.2))
    ax = fig.subplots()
    handles = _draw_spatial(ax, view)
    ax.legend(
        handles=handles,
        loc="upper center",
        bbox_to_anchor=(0.5, -0.12),
        ncol=2,
        fontsize=8,
        frameon=False,
    )
    return _save(fig, path)


def plot_initial_and_final(initial: SpatialView, final: SpatialView, path: Path) -> Path:
    """Fig. 9: an example start (left) and where it ends (right)."""
    fig = Figure(figsize=(11, 6))
    axes = fig.subplots(1, 2)
    handles = _draw_spatial(axes[0], initial)
    extra = _draw_spatial(axes[1], final)
    labels = {h.get_label() for h in handles}
    handles += [h for h in extra if h.get_label() not in labels]
    fig.legend(
        handles=handles,
        loc="lower center",
        ncol=4,
        fontsize=8,
        frameon=False,
        bbox_to_anchor=(0.5, -0.02),
    )
    fig.subplots_adjust(bottom=0.16, wspace=0.25)
    return _save(fig, path)


def _step_axis(ax, record: StudyRun, time_axis: bool = True) -> None:
    if record.law.kind in ("euler", "tvd"):
        how = "Euler" if record.law.integrator == "euler" else "RK4"
        ax.set_xlabel(
            f"step k ({record.law.kind}, {how}, dt = {record.law.dt_s:g} s, "
            f"gain k = {record.law.gain:g} 1/s)"
        )
        if not time_axis:
            return
        dt = record.law.dt_s
        top = ax.secondary_xaxis("top", functions=(lambda k: k * dt, lambda t: t / dt))
        top.set_xlabel("time t [s]")
    else:
        ax.set_xlabel("Lloyd step k")


def plot_distances(record: StudyRun, path: Path) -> Path:
    """Fig. 7: every pairwise distance (or min/median/max when there are many) vs step."""
    run = record.run
    steps = np.arange(run.steps + 1)
    d = run.distances
    fig = Figure(figsize=(7, 4.3))
    ax = fig.subplots()
    i, j = np.triu_indices(run.n, k=1)
    if d.shape[1] <= 15:
        for k in range(d.shape[1]):
            ax.plot(steps, d[:, k], linewidth=1.4, label=f"agents {i[k] + 1}–{j[k] + 1}")
    else:
        ax.fill_between(steps, d.min(axis=1), d.max(axis=1), color="0.85", label="range")
        ax.plot(steps, np.median(d, axis=1), color="0.3", label="median")
        ax.plot(steps, d.min(axis=1), color="tab:red", label="minimum")
    ax.axhline(0.0, color="black", linewidth=0.8)
    ax.set_ylim(bottom=0.0)
    ax.set_ylabel(f"distance ‖p_i − p_j‖ [{LENGTH}]")
    _step_axis(ax, record)
    ax.set_title(
        f"Pairwise distances, N = {run.n} ({_sensor_text(record)}): "
        f"minimum over the run {run.min_distance:.3g} > 0",
        fontsize=10,
    )
    ax.grid(True, linewidth=0.3, alpha=0.6)
    ax.legend(fontsize=8, ncol=2 if d.shape[1] > 3 else 1, loc="lower right")
    return _save(fig, path)


def plot_cost(record: StudyRun, path: Path) -> Path:
    """Fig. 8: H vs step, and H - H_final on a log scale."""
    run = record.run
    steps = np.arange(run.steps + 1)
    fig = Figure(figsize=(7, 6))
    top, bottom = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [3, 2]})
    top.plot(steps, run.costs, color="tab:blue", linewidth=1.6, label="H(p(k))")
    top.axhline(
        run.final_cost,
        color="0.4",
        linestyle="--",
        linewidth=0.9,
        label=f"final H = {run.final_cost:.5g}",
    )
    settle = run.settling_step
    top.axvline(
        settle,
        color="tab:orange",
        linestyle=":",
        linewidth=1.2,
        label=f"settling step {settle} (within 10 % of final)",
    )
    top.set_ylabel("cost H (eq. 10) [φ · length²]")
    top.set_title(
        f"Coverage cost, N = {run.n} ({_sensor_text(record)}), "
        f"{'monotone' if run.monotone else 'NOT monotone'}",
        fontsize=10,
    )
    top.legend(fontsize=8)
    top.grid(True, linewidth=0.3, alpha=0.6)
    gap = run.costs - run.final_cost
    positive = gap > 0
    bottom.semilogy(steps[positive], gap[positive], color="tab:blue", linewidth=1.4)
    bottom.set_ylabel("H − H_final")
    bottom.grid(True, which="both", linewidth=0.3, alpha=0.5)
    _step_axis(bottom, record, time_axis=False)
    if record.law.kind in ("euler", "tvd"):
        top.secondary_xaxis(
            "top", functions=(lambda k: k * record.law.dt_s, lambda t: t / record.law.dt_s)
        ).set_xlabel("time t [s]")
    fig.tight_layout()
    return _save(fig, path)


def plot_settling(summary: SweepSummary, path: Path) -> Path:
    """Fig. 10: N vs settling step."""
    fig = Figure(figsize=(6.4, 4.3))
    ax = fig.subplots()
    ax.plot(summary.n, summary.settling_step, "o-", color="tab:blue", label="settling step")
    missed = ~summary.converged
    if np.any(missed):
        ax.plot(
            summary.n[missed],
            summary.settling_step[missed],
            "x",
            color="tab:red",
            markersize=10,
            label="did not converge within max_steps",
        )
    ax.set_xlabel("number of agents N")
    ax.set_ylabel("settling step (H within 10 % of final) [steps]")
    ax.set_title(f"Number of agents vs settling time\n{summary.title}", fontsize=10)
    ax.set_xticks(summary.n)
    ax.set_ylim(bottom=0)
    ax.grid(True, linewidth=0.3, alpha=0.6)
    ax.legend(fontsize=8)
    return _save(fig, path)


def plot_final_cost(summary: SweepSummary, path: Path) -> Path:
    """Fig. 11: N vs final cost, with the hexagonal lower bound when phi is uniform."""
    fig = Figure(figsize=(6.4, 4.3))
    ax = fig.subplots()
    ax.plot(summary.n, summary.final_cost, "o-", color="tab:blue", label="final cost H")
    if summary.reference_cost is not None:
        dense = np.linspace(summary.n.min(), summary.n.max(), 200)
        scale = summary.reference_cost[0] * summary.n[0]
        ax.plot(
            dense,
            scale / dense,
            "--",
            color="0.4",
            label="hexagonal lower bound (Fejes Tóth) ∝ 1/N",
        )
    ax.set_xlabel("number of agents N")
    ax.set_ylabel("final cost H (eq. 10) [φ · length²]")
    ax.set_title(f"Number of agents vs final cost\n{summary.title}", fontsize=10)
    ax.set_xticks(summary.n)
    ax.set_ylim(bottom=0)
    ax.grid(True, linewidth=0.3, alpha=0.6)
    ax.legend(fontsize=8)
    return _save(fig, path)


def _run_name(record: StudyRun) -> str:
    """A run's name in the orientation figures."""
    if record.label == "common":
        return f"best common fixed θ = {angle_text(record.common_theta)}"
    if record.label == "optimised":
        return "orientations optimised"
    thetas = record.run.initial_orientations
    if np.all(thetas == thetas[0]):
        return f"orientations fixed (θ = {angle_text(float(thetas[0]))})"
    return "orientations fixed (as given)"


def _comparison_runs(result: StudyResult) -> list[StudyRun]:
    """fixed, best common (if any), optimised."""
    runs = [result.labelled("fixed")[0]]
    if result.best_common is not None:
        runs.append(result.best_common)
    runs.append(result.labelled("optimised")[0])
    return runs


def _bound_text(record: StudyRun) -> str:
    bound = record.run.final_cost_bound
    return f" ± {bound:.2g}" if bound > 0 else ""


_RUN_STYLE = {
    "fixed": ("tab:blue", "-"),
    "common": ("tab:green", "--"),
    "optimised": ("tab:red", "-"),
}


def _pi_ticks(ax, values: np.ndarray) -> None:
    """Set y ticks at multiples of pi/4 covering ``values``, labelled as fractions of pi."""
    lo = math.floor(float(np.min(values)) / (math.pi / 4) - 0.1)
    hi = math.ceil(float(np.max(values)) / (math.pi / 4) + 0.1)
    ticks = np.arange(lo, hi + 1) * (math.pi / 4)
    step = max(1, len(ticks) // 9)
    ticks = ticks[::step]
    ax.set_yticks(ticks)
    ax.set_yticklabels([angle_text(float(t)) for t in ticks])
    ax.set_ylim(ticks[0], ticks[-1])


def plot_orientation_cost(result: StudyResult, path: Path) -> Path:
    """H(k) with orientations fixed, at the best common orientation and optimised, to a PNG.

    H(k) is on top; every agent's orientation along the optimised run is at the bottom.
    """
    runs = _comparison_runs(result)
    optimised = runs[-1]
    fig = Figure(figsize=(7.5, 7))
    top, bottom = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [3, 2]})
    for record in runs:
        colour, style = _RUN_STYLE[record.label]
        steps = np.arange(record.run.steps + 1)
        top.plot(
            steps,
            record.run.costs,
            style,
            color=colour,
            linewidth=1.7,
            label=f"{_run_name(record)}: final H = {record.run.final_cost:.5g}"
            f"{_bound_text(record)}",
        )
    finals = np.array([r.run.final_cost for r in runs])
    highest = max(float(np.max(r.run.costs)) for r in runs)
    logarithmic = highest > 10 * float(finals.min())
    if logarithmic:
        top.set_yscale("log")
        top.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
        top.yaxis.set_major_formatter(FormatStrFormatter("%g"))
        top.yaxis.set_minor_formatter(NullFormatter())
        top.set_ylabel("cost H [φ · length²] (log scale)")
    else:
        top.set_ylim(bottom=0)
        top.set_ylabel("cost H [φ · length²]")
    # Inset: the last three quarters of the runs, where the final costs part.
    longest = max(r.run.steps for r in runs)
    # Under the plateau (linear axis: at ~0.6 of the height) or above it (log axis).
    inset = top.inset_axes((0.38, 0.22, 0.58, 0.4) if logarithmic else (0.38, 0.08, 0.58, 0.36))
    for record in runs:
        colour, style = _RUN_STYLE[record.label]
        inset.plot(
            np.arange(record.run.steps + 1), record.run.costs, style, color=colour, linewidth=1.5
        )
    spread = max(float(finals.max() - finals.min()), 1e-3 * float(finals.max()))
    inset.set_ylim(finals.min() - 0.3 * spread, finals.max() + 0.5 * spread)
    inset.set_xlim(longest // 4, longest)
    inset.tick_params(labelsize=7)
    inset.set_title("zoom on the final costs (linear)", fontsize=7)
    inset.grid(True, linewidth=0.3, alpha=0.5)
    top.set_title(
        f"Coverage cost, N = {optimised.n}, {optimised.law.kind} law: orientation "
        "fixed vs optimised\nfrom the same start",
        fontsize=10,
    )
    top.grid(True, which="both", linewidth=0.3, alpha=0.5)
    top.legend(fontsize=8)
    thetas = optimised.run.orientations
    steps = np.arange(optimised.run.steps + 1)
    colours = _colours(optimised.n)
    for i in range(optimised.n):
        bottom.plot(steps, thetas[:, i], color=colours[i], linewidth=1.4, label=f"agent {i + 1}")
    _pi_ticks(bottom, thetas)
    bottom.set_ylabel("θ_i [rad] (optimised run)")
    bottom.grid(True, linewidth=0.3, alpha=0.5)
    bottom.legend(fontsize=7, ncol=min(optimised.n, 6), loc="best")
    _step_axis(bottom, optimised, time_axis=False)
    if optimised.law.kind == "euler":
        bottom.set_xlabel(
            bottom.get_xlabel() + f", k_θ = {optimised.law.gain_theta_1_s:g} rad/s per (cost/rad)"
        )
    fig.tight_layout()
    return _save(fig, path)


def plot_common_orientations(result: StudyResult, path: Path) -> Path:
    """Final H of every common fixed orientation, against the optimised run's."""
    common = sorted(result.labelled("common"), key=lambda r: r.common_theta)
    best = result.best_common
    optimised = result.labelled("optimised")[0]
    theta = np.array([r.common_theta for r in common])
    cost = np.array([r.run.final_cost for r in common])
    fig = Figure(figsize=(7, 4.3))
    ax = fig.subplots()
    ax.plot(theta, cost, "o-", color="tab:green", label="all agents fixed at one common θ")
    ax.plot(
        [best.common_theta],
        [best.run.final_cost],
        "*",
        color="tab:green",
        markersize=16,
        markeredgecolor="black",
        label=f"best common θ = {angle_text(best.common_theta)}: H = {best.run.final_cost:.5g}",
    )
    ax.axhline(
        optimised.run.final_cost,
        color="tab:red",
        linewidth=1.4,
        label=f"orientations optimised: H = {optimised.run.final_cost:.5g}{_bound_text(optimised)}",
    )
    ticks = np.arange(5) * (math.pi / 4)
    ax.set_xticks(ticks)
    ax.set_xticklabels([angle_text(float(t)) for t in ticks])
    ax.set_xlim(-0.05, math.pi)
    ax.set_xlabel("common orientation θ [rad] (an axis: θ and θ + π are the same sensor)")
    ax.set_ylabel("final cost H [φ · length²]")
    every = np.append(cost, optimised.run.final_cost)
    spread = float(every.max() - every.min()) or 0.1 * float(every.max())
    ax.set_ylim(every.min() - 0.15 * spread, every.max() + 0.35 * spread)
    ax.set_title(
        f"Final cost vs common fixed orientation ({len(common)} values k π / "
        f"{len(common)}), N = {optimised.n}, {optimised.law.kind} law",
        fontsize=10,
    )
    ax.grid(True, linewidth=0.3, alpha=0.6)
    ax.legend(fontsize=8, loc="upper right")
    return _save(fig, path)


def orientation_view(record: StudyRun) -> SpatialView:
    """Final partition with every sensor's level set and long axis, and the trajectories."""
    final = record.run.final_positions
    sensors = _final_sensors(record)
    cells, grid = _partition_at(record, final, sensors)
    method = "exact cells" if cells is not None else "curved cells"
    title = (
        f"{_run_name(record)}\nfinal H = {record.run.final_cost:.5g}"
        f"{_bound_text(record)} ({method})"
    )
    return SpatialView(
        record.problem.region.vertices,
        cells,
        grid,
        record.run.positions,
        _level_sets(record, final, sensors),
        None,
        title,
        f"x [{LENGTH}]",
        f"y [{LENGTH}]",
        density=_density_image(record),
        sensor_axes=True,
    )


def plot_orientation_partitions(result: StudyResult, path: Path) -> Path:
    """Final partitions side by side: fixed, best common (if any), optimised."""
    views = [orientation_view(r) for r in _comparison_runs(result)]
    lo, hi = views[0].region.min(axis=0), views[0].region.max(axis=0)
    aspect = float((hi[1] - lo[1]) / (hi[0] - lo[0]))
    width = 5.2
    fig = Figure(figsize=(width * len(views), min(width * aspect, 7.5) + 1.6))
    axes = fig.subplots(1, len(views))
    handles, labels = [], set()
    for ax, view in zip(np.atleast_1d(axes), views, strict=True):
        for h in _draw_spatial(ax, view):
            if h.get_label() not in labels:
                labels.add(h.get_label())
                handles.append(h)
    fig.suptitle(
        f"Final partitions from the same start, N = {views[0].trajectories.shape[1]}"
        f" ({result.config.law} law)",
        fontsize=11,
    )
    fig.legend(
        handles=handles,
        loc="lower center",
        ncol=4,
        fontsize=8,
        frameon=False,
        bbox_to_anchor=(0.5, -0.03),
    )
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    return _save(fig, path)


TRACKING_NAMES = {
    "single_integrator": "Lloyd, p' = −k (p − C)",
    "tvd": "TVD, p' = k (C − p) + dC/dt",
}


def _tracking_name(record: StudyRun) -> str:
    return TRACKING_NAMES.get(record.label, record.label)


def plot_tracking_error(result: StudyResult, path: Path) -> Path:
    """``|C_i - p_i|`` against time for every tracking run: each agent, and their mean."""
    fig = Figure(figsize=(7.5, 4.6))
    ax = fig.subplots()
    colours = ("tab:blue", "tab:red", "tab:green", "tab:purple")
    for record, colour in zip(result.tracking, colours * len(result.tracking), strict=False):
        run = record.run
        errors = run.tracking_errors
        positive = np.where(errors > 0, errors, np.nan)
        ax.semilogy(run.times_s, positive, color=colour, linewidth=0.5, alpha=0.35)
        mean = run.mean_tracking_error_last_half
        ax.semilogy(
            run.times_s,
            np.mean(errors, axis=1),
            color=colour,
            linewidth=1.8,
            label=f"{_tracking_name(record)}: mean over agents (last half {mean:.3g})",
        )
    record = result.tracking[0]
    ax.axvline(record.run.times_s[-1] / 2, color="0.5", linestyle=":", linewidth=1.0)
    ax.set_xlabel(f"time t [s] (k = {record.law.gain:g} 1/s, dt = {record.law.dt_s:g} s)")
    ax.set_ylabel(f"tracking error |C_i − p_i| [{LENGTH}]")
    ax.set_title(
        f"Tracking a moving density, N = {record.n}: thin lines one agent each", fontsize=10
    )
    ax.grid(True, which="both", linewidth=0.3, alpha=0.5)
    ax.legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    return _save(fig, path)


def peak_paths(record: StudyRun) -> list[np.ndarray]:
    """The path of each moving component's mean over the run, (T, 2) each."""
    density = record.problem.density
    times = record.run.times_s
    return [np.array([b.path.position(float(t)) for t in times]) for b in density.bumps]


def plot_tracking_paths(result: StudyResult, path: Path) -> Path:
    """Each tracking run side by side: trajectories, final cells, the peaks' paths."""
    records = result.tracking
    fig = Figure(figsize=(5.6 * len(records), 6.2))
    axes = np.atleast_1d(fig.subplots(1, len(records)))
    handles = []
    for ax, record in zip(axes, records, strict=True):
        view = physical_view(record, title=f"{_tracking_name(record)}, N = {record.n}")
        handles = _draw_spatial(ax, view)
        for k, peak in enumerate(peak_paths(record)):
            ax.plot(peak[:, 0], peak[:, 1], color="black", linestyle="--", linewidth=1.0)
            ax.plot(*peak[-1], marker="*", color="black", markersize=11, linestyle="none")
            if k == 0:
                handles.append(
                    Line2D([], [], color="black", linestyle="--", marker="*", label="peak's path")
                )
    fig.legend(handles=handles, loc="lower center", ncol=4, fontsize=8, frameon=False)
    fig.subplots_adjust(bottom=0.14, wspace=0.2)
    return _save(fig, path)


def write_figures(result: StudyResult, out_dir: Path) -> list[Path]:
    """Every figure the study calls for, as PNGs in ``out_dir``; returns their paths.

    A sweep gives Figs. 9-11; a single run gives Figs. 6a (shared sensor, exact
    throughout), 6b, 6c (with ``isotropic_comparison``), 7 and 8. An orientation
    comparison gives ``orientation_cost.png``, ``orientation_partitions.png``,
    ``orientation_common.png`` (shared sensor) and Figs. 6b, 7 and 8 of the optimised run.
    Runs in continuous time add ``tracking_error.png``; a moving density adds
    ``tracking_paths.png``; a tracking comparison's Figs. 6-8 are of its tvd run.
    """
    out_dir = Path(out_dir)
    written = []
    config = result.config
    if result.tracking and config.sweep is None:
        written.append(plot_tracking_error(result, out_dir / "tracking_error.png"))
        if result.tracking[0].problem.moving:
            written.append(plot_tracking_paths(result, out_dir / "tracking_paths.png"))
    if config.sweep is not None:
        summary = sweep_summary(result)
        runs = sorted(result.anisotropic, key=lambda r: r.n)
        example = runs[len(runs) // 2]
        written.append(
            plot_initial_and_final(
                initial_view(example, config.agents.start_box),
                final_view(example),
                out_dir / "fig9_initial_condition.png",
            )
        )
        written.append(plot_settling(summary, out_dir / "fig10_settling.png"))
        written.append(plot_final_cost(summary, out_dir / "fig11_final_cost.png"))
        return written
    if config.orientation_comparison:
        written.append(plot_orientation_cost(result, out_dir / "orientation_cost.png"))
        written.append(plot_orientation_partitions(result, out_dir / "orientation_partitions.png"))
        if result.best_common is not None:
            written.append(plot_common_orientations(result, out_dir / "orientation_common.png"))
    main = result.main
    if main.problem.exact and main.run.method == "exact":
        written.append(plot_spatial(solution_view(main), out_dir / "fig6a_solution_space.png"))
    written.append(plot_spatial(physical_view(main), out_dir / "fig6b_physical_space.png"))
    if result.isotropic:
        written.append(
            plot_spatial(physical_view(result.isotropic[0]), out_dir / "fig6c_isotropic.png")
        )
    written.append(plot_distances(main, out_dir / "fig7_pairwise_distances.png"))
    written.append(plot_cost(main, out_dir / "fig8_cost.png"))
    return written
