"""The paper's Figs. 6-11 from a :class:`~anicov.study.runner.StudyResult` (matplotlib, Agg).

Compute functions (``*_view``, :func:`sweep_summary`) return plain data objects; the
``plot_*`` functions only draw them. Spatial plots have equal aspect; squares mark the
initial positions and circles the final ones, as in the paper.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Ellipse, Patch, Polygon  # noqa: E402

from anicov.geometry import UniformDensity, grid_partition, partition  # noqa: E402

from .runner import StudyResult, StudyRun  # noqa: E402

DPI = 180
LENGTH = "length unit"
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


def _partition_at(record: StudyRun, positions: np.ndarray):
    problem = record.problem
    if problem.exact:
        return partition(problem.sensor, problem.region, positions, problem.density).cells, None
    grid = grid_partition(list(problem.sensors), problem.region, positions, problem.density,
                          problem.resolution)
    ny, nx = grid.labels.shape
    x0, y0 = grid.origin
    h = grid.resolution
    return None, GridImage(grid.labels, (x0, x0 + nx * h, y0, y0 + ny * h))


def _level_sets(record: StudyRun, positions: np.ndarray, fill: float = 0.12):
    """Sensor level-set ellipses sized to cover ``fill`` of an average cell."""
    problem = record.problem
    sensors = [problem.sensor] * len(positions) if problem.exact else list(problem.sensors)
    cell_area = problem.region.area / len(positions)
    out = []
    for p, s in zip(positions, sensors, strict=True):
        r = math.sqrt(fill * cell_area * s.c * s.c / (math.pi * s.a * s.b))
        out.append((p, 2 * r * s.a / s.c, 2 * r * s.b / s.c, math.degrees(s.theta)))
    return out


def _density_image(record: StudyRun, to_physical=None, samples: int = 160):
    """phi over the view's bounding box (None for a uniform density)."""
    problem = record.problem
    if isinstance(problem.density, UniformDensity):
        return None
    region = problem.region.vertices
    if to_physical is not None:
        region = region @ np.linalg.inv(to_physical).T
    lo, hi = region.min(axis=0), region.max(axis=0)
    x, y = np.linspace(lo[0], hi[0], samples), np.linspace(lo[1], hi[1], samples)
    grid = np.stack(np.meshgrid(x, y), axis=-1)
    if to_physical is not None:
        grid = grid @ to_physical.T
    return DensityImage(x, y, problem.density(grid))


def _sensor_text(record: StudyRun) -> str:
    problem = record.problem
    if problem.exact:
        s = problem.sensor
        return f"a={s.a:g}, b={s.b:g}, c={s.c:g}, θ={angle_text(s.theta)}"
    return f"{len(problem.sensors)} sensors"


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
    cells, grid = _partition_at(record, final)
    kind = "isotropic" if record.label == "isotropic" else "anisotropic"
    title = title or (f"Physical space: {kind} sensors ({_sensor_text(record)}), "
                      f"N = {record.n}\nfinal {kind} Voronoi partition")
    return SpatialView(record.problem.region.vertices, cells, grid, record.run.positions,
                       _level_sets(record, final), None, title,
                       f"x [{LENGTH}]", f"y [{LENGTH}]", density=_density_image(record))


def solution_view(record: StudyRun) -> SpatialView:
    """Trajectories of ``z = F p`` with the ordinary Voronoi partition of F Q (Fig. 6a)."""
    problem = record.problem
    if not problem.exact:
        raise ValueError("solution space exists only when all agents share one sensor")
    F = problem.sensor.F  # noqa: N806
    cells, _ = _partition_at(record, record.run.final_positions)
    z = record.run.positions @ F.T
    return SpatialView(problem.region.vertices @ F.T, [c @ F.T for c in cells], None, z, [],
                       None, f"Solution space z = F p ({_sensor_text(record)}), "
                       f"N = {record.n}\nfinal ordinary Voronoi partition of F Q",
                       "z₁ = (F p)₁ [dimensionless]", "z₂ = (F p)₂ [dimensionless]",
                       density=_density_image(record, problem.sensor.F_inv))


def initial_view(record: StudyRun, box: np.ndarray | None) -> SpatialView:
    """Initial positions with their partition and the start box (Fig. 9)."""
    start = record.run.initial_positions
    cells, grid = _partition_at(record, start)
    seed = "" if record.seed is None else f", seed {record.seed}"
    return SpatialView(record.problem.region.vertices, cells, grid, start[None], [], box,
                       f"Initial condition: N = {record.n}{seed}\n"
                       f"initial anisotropic partition ({_sensor_text(record)})",
                       f"x [{LENGTH}]", f"y [{LENGTH}]", markers="initial",
                       density=_density_image(record))


def final_view(record: StudyRun) -> SpatialView:
    """Final positions and partition of a sweep run (Fig. 9, right)."""
    final = record.run.final_positions
    cells, grid = _partition_at(record, final)
    return SpatialView(record.problem.region.vertices, cells, grid, final[None],
                       _level_sets(record, final), None,
                       f"After {record.run.steps} {record.law.kind} steps: N = {record.n}\n"
                       "final anisotropic partition", f"x [{LENGTH}]", f"y [{LENGTH}]",
                       markers="final", density=_density_image(record))


def sweep_summary(result: StudyResult) -> SweepSummary:
    """Settling step and final cost per N (Figs. 10, 11)."""
    runs = sorted(result.anisotropic, key=lambda r: r.n)
    n = np.array([r.n for r in runs])
    reference = None
    problem = runs[0].problem
    if problem.exact and isinstance(problem.density, UniformDensity):
        # Fejes Toth: in F Q (area |det F| A) N points have cost >= N G (area / N)^2; the
        # map back to Q divides by |det F|, and phi = value scales it.
        area = problem.region.area
        reference = (HEXAGON_MOMENT * problem.density.value * problem.sensor.det_F
                     * area * area / n)
    return SweepSummary(n, np.array([r.run.settling_step for r in runs]),
                        np.array([r.run.final_cost for r in runs]),
                        np.array([r.run.steps for r in runs]),
                        np.array([r.run.converged for r in runs]), reference,
                        f"{_sensor_text(runs[0])}, {runs[0].law.kind} law")


# ----------------------------------------------------------------------------- plots


def _colours(n: int) -> list:
    cmap = plt.get_cmap("tab10" if n <= 10 else "tab20")
    return [cmap(i % cmap.N) for i in range(n)]


def _draw_spatial(ax, view: SpatialView) -> list:
    """Draw one view on ``ax``; returns the legend handles."""
    n = view.trajectories.shape[1]
    colours = _colours(n)
    handles = []
    if view.density is not None:
        outline = Polygon(view.region, closed=True, transform=ax.transData)
        shade = ax.contourf(view.density.x, view.density.y, view.density.phi, levels=12,
                            cmap="Greys", alpha=0.35, zorder=0)
        shade.set_clip_path(outline)
        handles.append(Patch(facecolor="0.6", alpha=0.35, label="density φ (darker = higher)"))
    if view.grid is not None:
        masked = np.ma.masked_less(view.grid.labels, 0)
        ax.imshow(masked, origin="lower", extent=view.grid.extent, interpolation="nearest",
                  cmap=ListedColormap(colours), vmin=-0.5, vmax=n - 0.5, alpha=0.25)
        handles.append(Patch(facecolor="0.85", edgecolor="none", label="cells (grid)"))
    if view.cells is not None:
        for i, cell in enumerate(view.cells):
            if len(cell):
                ax.add_patch(Polygon(cell, closed=True, facecolor=colours[i], alpha=0.15,
                                     edgecolor="none"))
                ax.add_patch(Polygon(cell, closed=True, fill=False, edgecolor="0.35",
                                     linewidth=0.8))
        handles.append(Patch(facecolor="0.9", edgecolor="0.35", label="Voronoi cells"))
    ax.add_patch(Polygon(view.region, closed=True, fill=False, edgecolor="black",
                         linewidth=1.6))
    handles.append(Line2D([], [], color="black", linewidth=1.6, label="region boundary"))
    if view.box is not None:
        (x0, y0), (x1, y1) = view.box
        ax.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], "--", color="0.3", linewidth=1)
        handles.append(Line2D([], [], color="0.3", linestyle="--", label="start box"))
    for centre, width, height, angle in view.ellipses:
        ax.add_patch(Ellipse(centre, width, height, angle=angle, fill=False,
                             edgecolor="0.25", linestyle=":", linewidth=1.0))
    if view.ellipses:
        handles.append(Line2D([], [], color="0.25", linestyle=":",
                              label="sensor level set ‖q − p‖_L = r"))
    traj = view.trajectories
    marker_size = 7 if n <= 10 else 4.5
    if len(traj) > 1:
        for i in range(n):
            ax.plot(traj[:, i, 0], traj[:, i, 1], "-", color=colours[i], linewidth=1.4)
        handles.append(Line2D([], [], color="0.3", linewidth=1.4, label="trajectory"))
    if view.markers in ("both", "initial"):
        for i in range(n):
            ax.plot(*traj[0, i], "s", color=colours[i], markeredgecolor="black",
                    markersize=marker_size, zorder=5)
        handles.append(Line2D([], [], marker="s", linestyle="none", color="0.6",
                              markeredgecolor="black", label="initial position"))
    if view.markers in ("both", "final"):
        for i in range(n):
            ax.plot(*traj[-1, i], "o", color=colours[i], markeredgecolor="black",
                    markersize=marker_size, zorder=6)
        handles.append(Line2D([], [], marker="o", linestyle="none", color="0.6",
                              markeredgecolor="black", label="final position"))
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
    plt.close(fig)
    return path


def plot_spatial(view: SpatialView, path: Path) -> Path:
    """One spatial view to a PNG."""
    lo, hi = view.region.min(axis=0), view.region.max(axis=0)
    aspect = float((hi[1] - lo[1]) / (hi[0] - lo[0]))
    width = 6.4 if aspect <= 1.3 else 4.8
    fig, ax = plt.subplots(figsize=(width, min(width * aspect, 7.5) + 1.2))
    handles = _draw_spatial(ax, view)
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=2,
              fontsize=8, frameon=False)
    return _save(fig, path)


def plot_initial_and_final(initial: SpatialView, final: SpatialView, path: Path) -> Path:
    """Fig. 9: an example start (left) and where it ends (right)."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 6))
    handles = _draw_spatial(axes[0], initial)
    extra = _draw_spatial(axes[1], final)
    labels = {h.get_label() for h in handles}
    handles += [h for h in extra if h.get_label() not in labels]
    fig.legend(handles=handles, loc="lower center", ncol=4, fontsize=8, frameon=False,
               bbox_to_anchor=(0.5, -0.02))
    fig.subplots_adjust(bottom=0.16, wspace=0.25)
    return _save(fig, path)


def _step_axis(ax, record: StudyRun, time_axis: bool = True) -> None:
    if record.law.kind == "euler":
        ax.set_xlabel(f"step k (Euler, dt = {record.law.dt_s:g} s, gain k = "
                      f"{record.law.gain:g} 1/s)")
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
    fig, ax = plt.subplots(figsize=(7, 4.3))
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
    ax.set_title(f"Pairwise distances, N = {run.n} ({_sensor_text(record)}): "
                 f"minimum over the run {run.min_distance:.3g} > 0", fontsize=10)
    ax.grid(True, linewidth=0.3, alpha=0.6)
    ax.legend(fontsize=8, ncol=2 if d.shape[1] > 3 else 1, loc="lower right")
    return _save(fig, path)


def plot_cost(record: StudyRun, path: Path) -> Path:
    """Fig. 8: H vs step, and H - H_final on a log scale."""
    run = record.run
    steps = np.arange(run.steps + 1)
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7, 6), sharex=True,
                                      gridspec_kw={"height_ratios": [3, 2]})
    top.plot(steps, run.costs, color="tab:blue", linewidth=1.6, label="H(p(k))")
    top.axhline(run.final_cost, color="0.4", linestyle="--", linewidth=0.9,
                label=f"final H = {run.final_cost:.5g}")
    settle = run.settling_step
    top.axvline(settle, color="tab:orange", linestyle=":", linewidth=1.2,
                label=f"settling step {settle} (within 10 % of final)")
    top.set_ylabel("cost H (eq. 10) [φ · length²]")
    top.set_title(f"Coverage cost, N = {run.n} ({_sensor_text(record)}), "
                  f"{'monotone' if run.monotone else 'NOT monotone'}", fontsize=10)
    top.legend(fontsize=8)
    top.grid(True, linewidth=0.3, alpha=0.6)
    gap = run.costs - run.final_cost
    positive = gap > 0
    bottom.semilogy(steps[positive], gap[positive], color="tab:blue", linewidth=1.4)
    bottom.set_ylabel("H − H_final")
    bottom.grid(True, which="both", linewidth=0.3, alpha=0.5)
    _step_axis(bottom, record, time_axis=False)
    if record.law.kind == "euler":
        top.secondary_xaxis("top", functions=(lambda k: k * record.law.dt_s,
                                              lambda t: t / record.law.dt_s)
                            ).set_xlabel("time t [s]")
    fig.tight_layout()
    return _save(fig, path)


def plot_settling(summary: SweepSummary, path: Path) -> Path:
    """Fig. 10: N vs settling step."""
    fig, ax = plt.subplots(figsize=(6.4, 4.3))
    ax.plot(summary.n, summary.settling_step, "o-", color="tab:blue", label="settling step")
    missed = ~summary.converged
    if np.any(missed):
        ax.plot(summary.n[missed], summary.settling_step[missed], "x", color="tab:red",
                markersize=10, label="did not converge within max_steps")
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
    fig, ax = plt.subplots(figsize=(6.4, 4.3))
    ax.plot(summary.n, summary.final_cost, "o-", color="tab:blue", label="final cost H")
    if summary.reference_cost is not None:
        dense = np.linspace(summary.n.min(), summary.n.max(), 200)
        scale = summary.reference_cost[0] * summary.n[0]
        ax.plot(dense, scale / dense, "--", color="0.4",
                label="hexagonal lower bound (Fejes Tóth) ∝ 1/N")
    ax.set_xlabel("number of agents N")
    ax.set_ylabel("final cost H (eq. 10) [φ · length²]")
    ax.set_title(f"Number of agents vs final cost\n{summary.title}", fontsize=10)
    ax.set_xticks(summary.n)
    ax.set_ylim(bottom=0)
    ax.grid(True, linewidth=0.3, alpha=0.6)
    ax.legend(fontsize=8)
    return _save(fig, path)


def write_figures(result: StudyResult, out_dir: Path) -> list[Path]:
    """Every figure the study calls for, as PNGs in ``out_dir``; returns their paths.

    A sweep gives Figs. 9-11; a single run gives Figs. 6a (shared sensor only), 6b,
    6c (with ``isotropic_comparison``), 7 and 8.
    """
    out_dir = Path(out_dir)
    written = []
    config = result.config
    if config.sweep is not None:
        summary = sweep_summary(result)
        runs = sorted(result.anisotropic, key=lambda r: r.n)
        example = runs[len(runs) // 2]
        written.append(plot_initial_and_final(initial_view(example, config.agents.start_box),
                                              final_view(example),
                                              out_dir / "fig9_initial_condition.png"))
        written.append(plot_settling(summary, out_dir / "fig10_settling.png"))
        written.append(plot_final_cost(summary, out_dir / "fig11_final_cost.png"))
        return written
    main = result.anisotropic[0]
    if main.problem.exact:
        written.append(plot_spatial(solution_view(main), out_dir / "fig6a_solution_space.png"))
    written.append(plot_spatial(physical_view(main), out_dir / "fig6b_physical_space.png"))
    if result.isotropic:
        written.append(plot_spatial(physical_view(result.isotropic[0]),
                                    out_dir / "fig6c_isotropic.png"))
    written.append(plot_distances(main, out_dir / "fig7_pairwise_distances.png"))
    written.append(plot_cost(main, out_dir / "fig8_cost.png"))
    return written
