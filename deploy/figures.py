"""The report's figures (matplotlib, no display): trajectories, cost, minimum distance.

- ``trajectories.png``: the robots' true paths over Q with the final anisotropic
  partition of the robots still in the swarm, as the paper's Figs. 6b and 15/16: squares
  at the start, circles at the end, ``+`` at the final centroids, ``x`` where a robot
  failed and hollow diamonds where the others were at that moment. Each robot's sensor
  is drawn as the ellipse ``||q - p||_L = s`` at its final pose with its final
  orientation (solid) and at the start with its initial one (faint, dashed), one level
  ``s`` for all robots (so bigger ellipses are weaker sensors: their cost grows slower),
  chosen so that the largest ellipse spans about half a typical cell. Exact cells are
  polygons; general cells (curved, possibly in pieces) are a label image: the grid
  partition at :data:`PLOT_PIXELS_PER_SIDE` pixels across Q with the final orientations,
  each robot's pixels in its colour, the boundaries in grey; the centroids are those of
  the cells H was computed with.
- ``cost.png``: ``H`` over simulated time (Fig. 8, here on a log axis so the tail
  shows), with the stated error bound as a band for general cells, events as vertical
  lines.
- ``min_distance.png``: the smallest distance between two robots over time (Fig. 7),
  with the body contact distance ``2 r``.

A moving density (:class:`~anicov.geometry.MovingMixture`): the final partition of
``trajectories.png`` is that of ``phi(., t)`` at the last frame, and the figure shows
where the density's peaks went: each component's mean along the run (the true path, a
dashed black line, a star where it ended, with its 1 and 2 sigma ellipses there) and,
as grey dots, the means the density process put on the wire (its recorded frames: a
gap is an outage). ``tracking_error.png``: ``|C_i - p_i|`` under the true ``phi(., t)``
over time, each robot thin and the swarm's mean thick, with the last-half average
(``tracking_error_m``) and the events.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from matplotlib.patches import Ellipse, Polygon

from anicov.geometry import MovingMixture, Sensor, general_partition, grid_partition, partition

DPI = 150
MAX_LABELLED = 12  # robot ids at the start squares, for small swarms only
PLOT_PIXELS_PER_SIDE = 400
"""Pixels across Q's longest side of the general cells' label image."""
CELL_ALPHA = 0.22
ELLIPSE_SPAN = 0.6
"""The largest sensor ellipse's major axis, as a fraction of sqrt(|Q| / n)."""
ACTION_COLOURS = {
    "kill": "tab:red",
    "exit": "tab:red",
    "restart": "tab:green",
    "respawn": "tab:green",
    "hang": "tab:purple",
    "resume": "tab:olive",
    "stop_tracker": "tab:orange",
    "start_tracker": "tab:blue",
    "kill_density": "tab:brown",
    "start_density": "tab:cyan",
}


def _colour(index: int):
    return matplotlib.colormaps.get_cmap("tab10" if index < 10 else "tab20")(index % 20)


def trajectories(recording, run, summary: dict, path: Path) -> None:
    """Paths, final partition, sensors, start/end markers; written to ``path``."""
    scenario, truth = recording.scenario, recording.truth
    last = run.frames - 1
    alive = run.alive[last]
    fig = Figure(figsize=(7.2, 7.2 * _aspect(scenario.region)))
    ax = fig.subplots()
    ax.add_patch(
        Polygon(scenario.region.vertices, closed=True, fill=False, lw=1.5, color="black", zorder=4)
    )
    columns = np.flatnonzero(alive)
    final_sensors = _sensors(scenario, truth.ids, run.sensor_theta_rad[last])
    xy = truth.xy_m[last]
    centroids = None
    moving = isinstance(scenario.density, MovingMixture)
    density = scenario.density.at(float(truth.sim_s[last])) if moving else scenario.density
    if len(columns):
        try:
            centroids = _draw_cells(
                ax,
                scenario,
                density,
                run.method,
                run.resolution_m,
                [final_sensors[c] for c in columns],
                xy[columns],
                columns,
            )
        except ValueError as exc:  # e.g. bodies pressed onto one point: no partition
            ax.text(
                0.5,
                0.01,
                f"no final partition: {exc}",
                transform=ax.transAxes,
                ha="center",
                va="bottom",
                fontsize=8,
                color="tab:red",
            )
    if centroids is not None:
        ax.plot(
            centroids[:, 0], centroids[:, 1], "k+", ms=13, mew=1.2, zorder=6, label="final centroid"
        )
    level = _ellipse_level(scenario, max(1, len(columns)))
    start_sensors = _sensors(scenario, truth.ids, run.sensor_theta_rad[0])
    for column, robot in enumerate(truth.ids):
        path_xy = truth.xy_m[: run.frames, column]
        colour = _colour(column)
        _ellipse(ax, start_sensors[column], path_xy[0], level, colour, lw=0.9, ls="--", alpha=0.45)
        ax.plot(path_xy[:, 0], path_xy[:, 1], "-", color=colour, lw=1.2, zorder=3)
        ax.plot(*path_xy[0], "s", color=colour, ms=7, mfc="white", mew=1.5, zorder=5)
        if alive[column]:
            _ellipse(ax, final_sensors[column], path_xy[-1], level, colour, lw=1.8)
            ax.plot(*path_xy[-1], "o", color=colour, ms=7, mec="white", mew=0.8, zorder=7)
        else:
            gone = int(np.argmin(run.alive[:, column]))
            ax.plot(*path_xy[gone], "x", color=colour, ms=10, mew=2.5, zorder=7)
        if len(truth.ids) <= MAX_LABELLED:
            ax.annotate(
                str(int(robot)),
                path_xy[0],
                textcoords="offset points",
                xytext=(5, -11),
                fontsize=8,
                color=colour,
            )
    kills = [e for e in summary["events"] if e["action"] in ("kill", "exit")]
    for event in kills:
        at = min(int(np.searchsorted(truth.sim_s[: run.frames], event["t_s"])), last)
        others = run.alive[at] & (truth.ids != event["robot"])
        ax.plot(
            truth.xy_m[at, others, 0],
            truth.xy_m[at, others, 1],
            "D",
            color="0.2",
            mfc="none",
            ms=8,
            mew=1.0,
        )
    if kills:
        ax.plot([], [], "D", color="0.2", mfc="none", label="at the failure")
    if moving:
        _draw_peaks(ax, recording, truth.sim_s[: run.frames])
    ax.plot([], [], "s", color="0.3", mfc="white", label="start")
    ax.plot([], [], "o", color="0.3", label="end")
    if not np.all(alive):
        ax.plot([], [], "x", color="0.3", mew=2.5, label="failed")
    ax.plot([], [], "-", color="0.3", lw=1.8, label=rf"sensor level set $\|q-p\|_L = {level:.2g}$")
    ax.plot([], [], "--", color="0.3", lw=0.9, alpha=0.6, label="sensor at the start")
    xmin, ymin, xmax, ymax = scenario.region.bounds
    pad = 0.03 * max(xmax - xmin, ymax - ymin)
    ax.set_xlim(xmin - pad, xmax + pad)
    ax.set_ylim(ymin - pad, ymax + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    final = summary["final_cost"]
    how = "exact cells" if run.method == "exact" else "general cells"
    cost_text = "" if final is None else f", H = {final:.4g}"
    if final is not None and summary.get("final_cost_error") is not None:
        cost_text += f" ± {summary['final_cost_error']:.2g}"
    ax.set_title(
        f"{scenario.name}: trajectories and final partition ({how}{cost_text})", fontsize=10
    )
    ax.legend(
        loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, framealpha=0.9, borderaxespad=0.0
    )
    fig.tight_layout()
    fig.savefig(path, dpi=DPI, bbox_inches="tight")  # the legend sits outside the axes


def _sensors(scenario, ids, theta_rad) -> list[Sensor]:
    """Each robot's sensor (``ids`` order) turned to ``theta_rad`` (n,)."""
    return [
        Sensor(s.a, s.b, s.c, float(theta))
        for s, theta in zip((scenario.sensors[int(r)] for r in ids), theta_rad, strict=True)
    ]


def _draw_peaks(ax, recording, sim_s: np.ndarray) -> None:
    """Each component's true path over ``sim_s`` (T,), its end, and the wire's means.

    The end with the component's 1 and 2 sigma ellipses (``(q - mu)^T S^-1 (q - mu) = 1,
    4``); the wire's means are those of the recorded density frames.
    """
    density = recording.scenario.density
    for k, bump in enumerate(density.bumps):
        path = np.array([bump.path.position(float(t)) for t in sim_s])
        label = "density peak's path (true)" if k == 0 else None
        ax.plot(path[:, 0], path[:, 1], "--", color="black", lw=1.1, zorder=5, label=label)
        end = path[-1]
        ax.plot(*end, "*", color="black", ms=12, mfc="gold", zorder=8)
        values, vectors = np.linalg.eigh(np.array(bump.cov))
        angle = np.degrees(np.arctan2(vectors[1, 1], vectors[0, 1]))
        for sigmas in (1, 2):
            ax.add_patch(
                Ellipse(
                    end,
                    2 * sigmas * np.sqrt(values[1]),
                    2 * sigmas * np.sqrt(values[0]),
                    angle=angle,
                    fill=False,
                    edgecolor="black",
                    ls=":" if sigmas == 2 else "-",
                    lw=0.9,
                    zorder=5,
                )
            )
    ax.plot([], [], "*", color="black", mfc="gold", ms=10, label=r"peak at the end (1, 2 $\sigma$)")
    frames = [frame for _, frame in recording.densities]
    if frames:
        means = np.concatenate([frame.mean for frame in frames]).reshape(-1, 2)
        ax.plot(
            means[:, 0],
            means[:, 1],
            ".",
            color="0.45",
            ms=2.5,
            zorder=4,
            label="peaks on the wire (density frames)",
        )


def _draw_cells(ax, scenario, density, method: str, resolution_m, sensors, xy_m, columns):
    """Draw the final cells of the robots ``columns`` under ``density``; their centroids (k, 2).

    The cells are polygons if exact, else a label image; the centroids are as computed for H.
    """
    if method == "exact":
        cells = partition(sensors[0], scenario.region, xy_m, density)
        for cell, column in zip(cells.cells, columns, strict=True):
            ax.add_patch(
                Polygon(
                    cell,
                    closed=True,
                    facecolor=_colour(column),
                    alpha=CELL_ALPHA,
                    edgecolor="0.35",
                    lw=0.8,
                    zorder=1,
                )
            )
        return cells.centroids
    xmin, ymin, xmax, ymax = scenario.region.bounds
    grid = grid_partition(
        sensors,
        scenario.region,
        xy_m,
        density,
        max(xmax - xmin, ymax - ymin) / PLOT_PIXELS_PER_SIDE,
    )
    labels = grid.labels
    palette = np.array([to_rgba(_colour(c), CELL_ALPHA) for c in columns] + [(0, 0, 0, 0)])
    image = palette[np.where(labels >= 0, labels, len(columns))]
    ny, nx = labels.shape
    x0, y0 = grid.origin
    h = grid.resolution
    ax.imshow(
        image,
        origin="lower",
        interpolation="nearest",
        zorder=1,
        extent=(x0, x0 + nx * h, y0, y0 + ny * h),
    )
    xs, ys = x0 + (np.arange(nx) + 0.5) * h, y0 + (np.arange(ny) + 0.5) * h
    for k in range(len(columns)):  # each cell's outline, pieces included
        if np.any(labels == k):
            ax.contour(
                xs,
                ys,
                (labels == k).astype(float),
                levels=[0.5],
                colors="0.35",
                linewidths=0.8,
                zorder=2,
            )
    return general_partition(sensors, scenario.region, xy_m, density, resolution_m).centroids


def _ellipse_level(scenario, n_alive: int) -> float:
    """The level ``s`` of ``||q - p||_L = s`` drawn for every sensor.

    The largest ellipse's major axis is :data:`ELLIPSE_SPAN` of ``sqrt(|Q| / n)``.
    """
    widest = max(max(s.a, s.b) / s.c for s in scenario.sensors)
    return ELLIPSE_SPAN * np.sqrt(scenario.region.area / n_alive) / (2 * widest)


def _ellipse(ax, sensor: Sensor, centre, level: float, colour, **style) -> None:
    """Draw the level set ``||q - centre||_L = level`` of ``sensor``, an ellipse.

    Its semi-axes are ``level a / c`` along the sensor's orientation and ``level b / c``
    across it.
    """
    ax.add_patch(
        Ellipse(
            centre,
            2 * level * sensor.a / sensor.c,
            2 * level * sensor.b / sensor.c,
            angle=np.degrees(sensor.theta),
            fill=False,
            edgecolor=colour,
            zorder=4,
            **style,
        )
    )


def _aspect(region) -> float:
    xmin, ymin, xmax, ymax = region.bounds
    return float(np.clip((ymax - ymin) / (xmax - xmin), 0.6, 1.4))


def _mark_events(ax, summary: dict) -> None:
    """Draw a vertical line per event.

    Each is labelled, or with more than :data:`MAX_LABELLED` of them (a chaos run) one
    label per action.
    """
    events = summary["events"]
    labelled: set[str] = set()
    for event in events:
        robot = "" if event["robot"] is None else f" {event['robot']}"
        if len(events) <= MAX_LABELLED:
            label = f"{event['action']}{robot} at {event['t_s']:.1f} s"
        else:
            label = None if event["action"] in labelled else event["action"]
            labelled.add(event["action"])
        ax.axvline(
            event["t_s"],
            color=ACTION_COLOURS.get(event["action"], "0.5"),
            ls="--",
            lw=1.0 if len(events) <= MAX_LABELLED else 0.5,
            label=label,
        )


def cost(recording, run, summary: dict, path: Path) -> None:
    """``H`` over time with the events, the final value and the settling time."""
    sim_s = recording.truth.sim_s[run.cost_index]
    fig = Figure(figsize=(6.4, 4.0))
    ax = fig.subplots()
    if run.method == "exact":
        ax.plot(sim_s, run.cost, "-", color="tab:blue", lw=1.5, label="H (true poses, exact cells)")
    else:
        ax.plot(
            sim_s,
            run.cost,
            "-",
            color="tab:blue",
            lw=1.5,
            label=f"H (true poses and sensors, general cells at {run.resolution_m:.2g} m)",
        )
        ax.fill_between(
            sim_s,
            np.maximum(run.cost - run.cost_error, 1e-12 * run.cost),
            run.cost + run.cost_error,
            color="tab:blue",
            alpha=0.2,
            lw=0,
            label="stated error bound",
        )
    if summary["final_cost"] is not None:
        ax.axhline(
            summary["final_cost"],
            color="0.4",
            ls=":",
            lw=1.0,
            label=f"final H = {summary['final_cost']:.4g}",
        )
    if summary["settling_time_s"] is not None:
        ax.axvline(
            summary["settling_time_s"],
            color="0.4",
            ls="-.",
            lw=1.0,
            label=f"settled (10 %) at {summary['settling_time_s']:.1f} s",
        )
    _mark_events(ax, summary)
    ax.set_yscale("log")  # the start dwarfs the tail otherwise
    ax.set_xlabel("t [s] (simulated)")
    ax.set_ylabel("H (log scale)")
    ax.set_title(f"{recording.scenario.name}: coverage cost", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)


def min_distance(recording, run, summary: dict, path: Path) -> None:
    """Smallest pairwise distance between robots in the swarm over time, with the events."""
    sim_s = recording.truth.sim_s[: run.frames]
    distance = np.where(np.isfinite(run.min_distance_m), run.min_distance_m, np.nan)
    contact = 2 * recording.scenario.dynamics.radius_m
    fig = Figure(figsize=(6.4, 4.0))
    ax = fig.subplots()
    ax.plot(sim_s, distance, "-", color="tab:blue", lw=1.5, label="min distance")
    ax.axhline(
        contact, color="tab:red", ls="--", lw=1.0, label=f"bodies touch (2r = {contact:g} m)"
    )
    _mark_events(ax, summary)
    ax.set_ylim(bottom=0)
    ax.set_xlabel("t [s] (simulated)")
    ax.set_ylabel(r"$\min_{i<j} \|p_i - p_j\|$ [m]")
    ax.set_title(f"{recording.scenario.name}: minimum distance between robots", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)


def tracking_error(recording, run, summary: dict, path: Path) -> None:
    """``|C_i - p_i|`` over time under the true ``phi(., t)``: robots, their mean, the events."""
    truth = recording.truth
    sim_s = truth.sim_s[run.cost_index]
    fig = Figure(figsize=(6.4, 4.0))
    ax = fig.subplots()
    for column in range(len(truth.ids)):
        ax.plot(
            sim_s, run.tracking_error_m[:, column], "-", color=_colour(column), lw=0.7, alpha=0.6
        )
    ax.plot([], [], "-", color="0.5", lw=0.7, label=r"each robot, $\|C_i - p_i\|$")
    series = summary["tracking_error"]
    mean = np.array([np.nan if v is None else v for v in series["mean_m"]])
    ax.plot(sim_s, mean, "-", color="black", lw=1.8, label="mean over the robots")
    if summary["tracking_error_m"] is not None:
        half = 0.5 * (sim_s[0] + sim_s[-1])
        ax.hlines(
            summary["tracking_error_m"],
            half,
            sim_s[-1],
            color="tab:red",
            lw=1.5,
            label=f"last half: {summary['tracking_error_m']:.3g} m",
        )
    _mark_events(ax, summary)
    ax.set_ylim(bottom=0)
    ax.set_xlabel("t [s] (simulated)")
    ax.set_ylabel(r"$\|C_i - p_i\|$ [m] (true $\varphi(\cdot, t)$)")
    ax.set_title(
        f"{recording.scenario.name}: tracking error ({recording.scenario.agent.law})", fontsize=10
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
