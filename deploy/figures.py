"""The report's figures (matplotlib, no display): trajectories, cost, minimum distance.

- ``trajectories.png``: the robots' true paths over Q with the final anisotropic
  partition of the robots still in the swarm, as the paper's Figs. 6b and 15/16: squares
  at the start, circles at the end, ``+`` at the final centroids, ``x`` where a robot
  failed and hollow diamonds where the others were at that moment.
- ``cost.png``: ``H`` over simulated time (Fig. 8, here on a log axis so the tail
  shows), events as vertical lines.
- ``min_distance.png``: the smallest distance between two robots over time (Fig. 7),
  with the body contact distance ``2 r``.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402 - after choosing the headless backend
import numpy as np  # noqa: E402
from matplotlib.patches import Polygon  # noqa: E402

from anicov.geometry import partition  # noqa: E402

DPI = 150
MAX_LABELLED = 12  # robot ids at the start squares, for small swarms only
ACTION_COLOURS = {"kill": "tab:red", "exit": "tab:red", "restart": "tab:green",
                  "respawn": "tab:green", "stop_tracker": "tab:orange",
                  "start_tracker": "tab:blue"}


def _colour(index: int):
    return plt.get_cmap("tab10" if index < 10 else "tab20")(index % 20)


def trajectories(recording, run, summary: dict, path: Path) -> None:
    """Paths, final partition, start/end markers; written to ``path``."""
    scenario, truth = recording.scenario, recording.truth
    last = run.frames - 1
    alive = run.alive[last]
    fig, ax = plt.subplots(figsize=(6.4, 6.4 * _aspect(scenario.region)))
    ax.add_patch(Polygon(scenario.region.vertices, closed=True, fill=False, lw=1.5,
                         color="black"))
    sensor = scenario.shared_sensor
    cells = None
    if sensor is not None and np.any(alive):
        try:
            cells = partition(sensor, scenario.region, truth.xy_m[last][alive],
                              scenario.density)
        except ValueError as exc:  # e.g. bodies pressed onto one point: no partition
            ax.text(0.5, 0.01, f"no final partition: {exc}", transform=ax.transAxes,
                    ha="center", va="bottom", fontsize=8, color="tab:red")
    if cells is not None:
        columns = np.flatnonzero(alive)
        for cell, column in zip(cells.cells, columns, strict=True):
            ax.add_patch(Polygon(cell, closed=True, facecolor=_colour(column), alpha=0.12,
                                 edgecolor="0.35", lw=0.8))
        ax.plot(cells.centroids[:, 0], cells.centroids[:, 1], "k+", ms=11, mew=1.2,
                zorder=5, label="final centroid")
    for column, robot in enumerate(truth.ids):
        xy = truth.xy_m[: run.frames, column]
        colour = _colour(column)
        ax.plot(xy[:, 0], xy[:, 1], "-", color=colour, lw=1.2)
        ax.plot(*xy[0], "s", color=colour, ms=7, mfc="white", mew=1.5)
        if alive[column]:
            ax.plot(*xy[-1], "o", color=colour, ms=7)
        else:
            gone = int(np.argmin(run.alive[:, column]))
            ax.plot(*xy[gone], "x", color=colour, ms=10, mew=2.5)
        if len(truth.ids) <= MAX_LABELLED:
            ax.annotate(str(int(robot)), xy[0], textcoords="offset points", xytext=(5, -11),
                        fontsize=8, color=colour)
    kills = [e for e in summary["events"] if e["action"] in ("kill", "exit")]
    for event in kills:
        at = min(int(np.searchsorted(truth.sim_s[: run.frames], event["t_s"])), last)
        others = run.alive[at] & (truth.ids != event["robot"])
        ax.plot(truth.xy_m[at, others, 0], truth.xy_m[at, others, 1], "D", color="0.2",
                mfc="none", ms=8, mew=1.0)
    if kills:
        ax.plot([], [], "D", color="0.2", mfc="none", label="at the failure")
    ax.plot([], [], "s", color="0.3", mfc="white", label="start")
    ax.plot([], [], "o", color="0.3", label="end")
    if not np.all(alive):
        ax.plot([], [], "x", color="0.3", mew=2.5, label="failed")
    xmin, ymin, xmax, ymax = scenario.region.bounds
    pad = 0.03 * max(xmax - xmin, ymax - ymin)
    ax.set_xlim(xmin - pad, xmax + pad)
    ax.set_ylim(ymin - pad, ymax + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    final = summary["final_cost"]
    ax.set_title(f"{scenario.name}: trajectories and final partition"
                 + ("" if final is None else f" (H = {final:.4g})"), fontsize=10)
    ax.legend(loc="upper right", fontsize=8, framealpha=0.9)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def _aspect(region) -> float:
    xmin, ymin, xmax, ymax = region.bounds
    return float(np.clip((ymax - ymin) / (xmax - xmin), 0.6, 1.4))


def _mark_events(ax, summary: dict) -> None:
    for event in summary["events"]:
        robot = "" if event["robot"] is None else f" {event['robot']}"
        ax.axvline(event["t_s"], color=ACTION_COLOURS.get(event["action"], "0.5"), ls="--",
                   lw=1.0, label=f"{event['action']}{robot} at {event['t_s']:.1f} s")


def cost(recording, run, summary: dict, path: Path) -> None:
    """``H`` over time with the events, the final value and the settling time."""
    sim_s = recording.truth.sim_s[run.cost_index]
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    ax.plot(sim_s, run.cost, "-", color="tab:blue", lw=1.5, label="H (true poses, exact cells)")
    if summary["final_cost"] is not None:
        ax.axhline(summary["final_cost"], color="0.4", ls=":", lw=1.0,
                   label=f"final H = {summary['final_cost']:.4g}")
    if summary["settling_time_s"] is not None:
        ax.axvline(summary["settling_time_s"], color="0.4", ls="-.", lw=1.0,
                   label=f"settled (10 %) at {summary['settling_time_s']:.1f} s")
    _mark_events(ax, summary)
    ax.set_yscale("log")  # the start dwarfs the tail otherwise
    ax.set_xlabel("t [s] (simulated)")
    ax.set_ylabel("H (log scale)")
    ax.set_title(f"{recording.scenario.name}: coverage cost", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def min_distance(recording, run, summary: dict, path: Path) -> None:
    """Smallest pairwise distance between robots in the swarm over time, with the events."""
    sim_s = recording.truth.sim_s[: run.frames]
    distance = np.where(np.isfinite(run.min_distance_m), run.min_distance_m, np.nan)
    contact = 2 * recording.scenario.dynamics.radius_m
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    ax.plot(sim_s, distance, "-", color="tab:blue", lw=1.5, label="min distance")
    ax.axhline(contact, color="tab:red", ls="--", lw=1.0,
               label=f"bodies touch (2r = {contact:g} m)")
    _mark_events(ax, summary)
    ax.set_ylim(bottom=0)
    ax.set_xlabel("t [s] (simulated)")
    ax.set_ylabel(r"$\min_{i<j} \|p_i - p_j\|$ [m]")
    ax.set_title(f"{recording.scenario.name}: minimum distance between robots", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
