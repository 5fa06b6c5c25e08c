"""``anicov report RUN_DIR``: the report of a run, rebuilt from ``run.mcap`` alone.

Writes into the run folder ``summary.json``, the figures of :mod:`deploy.figures` and
``foxglove.mcap``, the run in Foxglove's schemas (:mod:`viewer.replay`).
All times are simulated seconds (the world's clock) except ``detection_s``, which is
wall-clock seconds: it measures how fast the failure news travels (liveliness over Zenoh,
then the survivors' next control tick), which does not scale with ``time_scale``.

- The cost ``H`` is recomputed from the recorded ground truth (positions and each
  robot's actual sensor orientation, the truth's ``sensor_theta_rad``; the scenario's
  ``theta``, or heading plus offset for a body mount, where a frame lacks it) over the
  robots in the swarm at that instant (a killed robot leaves when its liveliness token
  vanishes), not summed from the agents' own, possibly stale, terms. ``cells_method``
  says how: ``"exact"`` (the exact partition, :func:`~anicov.geometry.partition`) when
  every sensor is the same and stays put, otherwise ``"quadtree"``: the general cells of
  :func:`~anicov.geometry.general_partition` at the agents' own finest box side (their
  ``cell_resolution_m``), the method the agents run onboard, with its rigorous error
  bound ``final_cost_error`` (the sum of the cells' ``cost_error``; null when exact).
  ``H`` is evaluated at most at :data:`MAX_COST_SAMPLES` evenly spaced frames (exact) or
  :func:`quadtree_samples` (quadtree; then also at every frame between the last sample
  above the settling band and the next, so the settling time is exact to a frame), plus
  the frames around each event.
- A moving density (:class:`~anicov.geometry.MovingMixture`): ``H(t)`` is taken with
  ``phi(., t)``, the scenario's mixture at each truth frame's simulated time
  (:func:`density_at`). That is the ground truth, by the world's clock: the density
  process publishes exactly this mixture at the truth stamps, so the recorded frames
  (``Recording.densities``) add nothing to it where they exist, and where they do not (a
  killed density process, a lost message) they would make ``H`` depend on the outage the
  run is testing; what the agents did with their extrapolated copy shows in the
  positions. ``tracking_error``: ``|C_i - p_i|`` over time, ``C_i`` the centroid of the
  robot's cell (the cells of ``H``) under the true ``phi(., t)``, as ``t_s`` and
  ``mean_m`` (mean over the robots in the swarm) at the frames ``H`` was computed at;
  ``tracking_error_m`` is its time average over the last half of the run (``t`` from the
  middle of the first and last frames' times to the last, trapezoidal over those frames).
  Both null for a static density.
- ``initial_orientations``, ``final_orientations``: ``{robot id: sensor orientation,
  radians}`` at the first frame (every robot) and the last (robots alive), as used for H.
- ``settling_time_s``: the first time from which ``H`` stays within 10 % of its final
  value (the paper's settling step, Sec. 5.2, in seconds).
- ``events``: each scheduled action (and each process exit or respawn the launcher saw)
  with its time and ``settling_s``, the time from the event until ``H`` stays within
  10 % of the final value; for a kill (or an agent's exit), ``detection_s`` is the
  time from the failure until every survivor that had the robot as a neighbour had
  dropped it for good (``null`` if one never did), each failure on its own window
  (:func:`detection_s`), so robots killed together get one figure each.
- ``converged``: the swarm was converged (:class:`anicov.swarm.SwarmView`) when the
  launcher stopped the run.
- ``pose_source``: ``"truth"`` (the world's ground truth), or ``"tracked"`` for a run on
  external robots (``[world] external = true``: no world, so ``H``, the positions and the
  figures come from the tracker's poses, and a robot whose poses stopped is a ``lost``
  event, timed like a kill: :mod:`anicov.swarm.recording`).
- ``frame_to_command_s``: wall-clock seconds from a camera frame to each command computed
  from it, as the recorder received both (a command's receive time minus that of its
  frame's first pose tile; :attr:`anicov.swarm.recording.Recording.frame_to_command_ns`):
  ``p50``, ``p99`` and ``max`` over the commands of the run, and how many (``commands``);
  null figures when no command's frame was recorded.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from anicov.geometry import (
    Density,
    GeneralPartition,
    MovingMixture,
    Partition,
    Sensor,
    general_partition,
    pairwise_distances,
    partition,
)
from anicov.swarm import ACTIONS, FAILURES, SwarmModel, replay
from deploy import figures, process_configs
from deploy.recording import Recording, read_recording
from viewer import replay as foxglove_replay

SETTLING_BAND = 0.1
EXACT, QUADTREE = "exact", "quadtree"
MAX_COST_SAMPLES = 400
"""Most evenly spaced frames at which H is computed with the exact partition."""
QUADTREE_CELL_BUDGET = 1000
"""General cells computed for the evenly spaced samples of H (about 5 ms each for six
robots at the default resolution): :func:`quadtree_samples` frames."""
QUADTREE_SAMPLES = (40, 150)
"""Fewest and most evenly spaced frames at which H is computed with general cells."""
ORIENTATION_TOL_RAD = 1e-9


@dataclass(frozen=True, eq=False)
class Series:
    """The run over time, cut at the launcher's ``run_stop``.

    Attributes
    ----------
    frames : int
        Number of truth frames up to the stop (T).
    alive : ndarray of bool, shape (T, n)
        Robots in the swarm at each frame.
    cost_index : ndarray of int, shape (K,)
        Frames at which the cost was computed.
    cost : ndarray, shape (K,)
        ``H`` at those frames.
    min_distance_m : ndarray, shape (T,)
        Smallest distance between two robots in the swarm at each frame (inf if < 2).
    method : str
        ``"exact"`` or ``"quadtree"`` (:func:`cells_method`).
    resolution_m : float or None
        Finest quadtree box side, metres (None when exact).
    cost_error : ndarray, shape (K,)
        Stated bound on ``|H - cost|`` at those frames (zeros when exact).
    sensor_theta_rad : ndarray, shape (T, n)
        Each robot's sensor orientation used for ``H`` (:func:`sensor_orientations`).
    tracking_error_m : ndarray, shape (K, n)
        ``|C_i - p_i|`` at the frames of ``cost_index``, metres: ``C_i`` the centroid of
        robot i's cell in the partition of ``H``; NaN for a robot not in the swarm (and at
        a frame without a partition).
    """

    frames: int
    alive: np.ndarray
    cost_index: np.ndarray
    cost: np.ndarray
    min_distance_m: np.ndarray
    method: str
    resolution_m: float | None
    cost_error: np.ndarray
    sensor_theta_rad: np.ndarray
    tracking_error_m: np.ndarray


def sensor_orientations(recording: Recording) -> np.ndarray:
    """Each robot's sensor orientation at each truth frame, radians, shape (T, n).

    The truth's ``sensor_theta_rad`` where a frame carries it; elsewhere what the mount
    implies: heading plus ``offset_rad`` for a body mount, the scenario's ``theta``
    otherwise.
    """
    scenario, truth = recording.scenario, recording.truth
    if scenario.mount.kind == "body":
        fallback = truth.theta_rad + scenario.mount.offset_rad
    else:
        fallback = np.broadcast_to(
            np.array([scenario.sensors[int(r)].theta for r in truth.ids]),
            truth.sensor_theta_rad.shape,
        )
    return np.where(np.isnan(truth.sensor_theta_rad), fallback, truth.sensor_theta_rad)


def cells_method(recording: Recording, theta_rad: np.ndarray | None = None) -> str:
    """``"exact"`` if every robot has the scenario's one sensor, never turned; else ``"quadtree"``.

    "Never turned": the orientations ``theta_rad`` (..., n), default
    :func:`sensor_orientations`, all equal its ``theta`` modulo pi.
    """
    scenario = recording.scenario
    if scenario.general_cells:
        return QUADTREE
    theta_rad = sensor_orientations(recording) if theta_rad is None else theta_rad
    turn = np.mod(np.asarray(theta_rad) - scenario.shared_sensor.theta + np.pi / 2, np.pi)
    return EXACT if np.all(np.abs(turn - np.pi / 2) <= ORIENTATION_TOL_RAD) else QUADTREE


def quadtree_samples(n_robots: int) -> int:
    """How many evenly spaced frames to compute H at with general cells.

    As many as make :data:`QUADTREE_CELL_BUDGET` cells, within :data:`QUADTREE_SAMPLES`.
    """
    low, high = QUADTREE_SAMPLES
    return int(np.clip(QUADTREE_CELL_BUDGET // max(1, n_robots), low, high))


def actual_sensors(recording: Recording, alive: np.ndarray, theta_rad: np.ndarray) -> list[Sensor]:
    """The sensors of the robots ``alive`` (n,), turned to the orientations ``theta_rad`` (n,).

    Each is the scenario's ``a, b, c`` for that robot, at its orientation.
    """
    sensors = recording.scenario.sensors
    return [
        Sensor(s.a, s.b, s.c, float(theta))
        for s, theta in (
            (sensors[int(r)], theta_rad[c]) for c, r in enumerate(recording.truth.ids) if alive[c]
        )
    ]


def density_at(recording: Recording, sim_s: float) -> Density:
    """``phi(., sim_s)``: a moving density's mixture at ``sim_s`` (seconds), else the density.

    The scenario's :meth:`~anicov.geometry.MovingMixture.at`: the ground truth the density
    process publishes (see the module docstring for why not the recorded frames).
    """
    density = recording.scenario.density
    return density.at(float(sim_s)) if isinstance(density, MovingMixture) else density


def frame_cells(
    recording: Recording,
    method: str,
    xy_m: np.ndarray,
    alive: np.ndarray,
    theta_rad: np.ndarray,
    sim_s: float = 0.0,
) -> Partition | GeneralPartition | None:
    """The partition of the robots ``alive`` (n,) by ``method``; None when it is undefined.

    The robots are at positions ``xy_m`` (n, 2) with sensor orientations ``theta_rad`` (n,),
    the density ``phi(., sim_s)`` (:func:`density_at`; ``sim_s`` in simulated seconds,
    used only when the density moves). It is undefined with nobody alive, or two robots on
    one point (bodies pressed into the same corner of Q), which has no Voronoi partition.
    """
    scenario = recording.scenario
    if not np.any(alive):
        return None
    density = density_at(recording, sim_s)
    try:
        if method == EXACT:
            return partition(scenario.shared_sensor, scenario.region, xy_m[alive], density)
        return general_partition(
            actual_sensors(recording, alive, theta_rad),
            scenario.region,
            xy_m[alive],
            density,
            scenario.cell_resolution_m,
        )
    except ValueError:
        return None


def coverage_cost(
    recording: Recording,
    xy_m: np.ndarray,
    alive: np.ndarray,
    theta_rad: np.ndarray | None = None,
    sim_s: float = 0.0,
) -> float:
    """``H`` of the robots ``alive`` (n,) at positions ``xy_m`` (n, 2); nan when undefined.

    With sensor orientations ``theta_rad`` (n,) (default: the scenario's) and the density
    ``phi(., sim_s)``, by :func:`cells_method`; undefined as in :func:`frame_cells`.
    """
    if theta_rad is None:
        theta_rad = np.array(
            [recording.scenario.sensors[int(r)].theta for r in recording.truth.ids]
        )
    cells = frame_cells(
        recording, cells_method(recording, theta_rad), xy_m, alive, theta_rad, sim_s
    )
    return float("nan") if cells is None else cells.total_cost


def end_ns(recording: Recording) -> int:
    """Receive time of the launcher's ``run_stop`` (or of the last truth frame)."""
    stop = recording.event("run_stop")
    return stop[0] if stop is not None else int(recording.truth.log_ns[-1])


def series(recording: Recording) -> Series:
    """Cost and minimum distance over the run (see :class:`Series`)."""
    truth = recording.truth
    frames = max(1, int(np.searchsorted(truth.log_ns, end_ns(recording), side="right")))
    alive = recording.alive_mask()[:frames]
    theta = sensor_orientations(recording)[:frames]
    method = cells_method(recording, theta)
    samples = MAX_COST_SAMPLES if method == EXACT else quadtree_samples(len(truth.ids))
    step = max(1, frames // samples)
    picks = set(range(0, frames, step)) | {frames - 1}
    for log_ns, event in recording.events:  # resolve the jumps at the events
        if event.name in ACTIONS:
            at = int(np.searchsorted(truth.log_ns[:frames], log_ns))
            picks |= {i for i in (at - 1, at, at + 1) if 0 <= i < frames}
    moving = isinstance(recording.scenario.density, MovingMixture)
    known: dict[int, tuple[float, float, np.ndarray]] = {}
    memo: dict[bytes, tuple[float, float, np.ndarray]] = {}

    def evaluate(i: int) -> None:
        key = alive[i].tobytes() + truth.xy_m[i][alive[i]].tobytes() + theta[i][alive[i]].tobytes()
        if moving:  # phi(., t) differs at every frame
            key += truth.sim_s[i : i + 1].tobytes()
        if key not in memo:  # a robot standing still is not recomputed
            cells = frame_cells(
                recording, method, truth.xy_m[i], alive[i], theta[i], truth.sim_s[i]
            )
            gap = np.full(len(truth.ids), np.nan)
            if cells is None:
                memo[key] = (float("nan"), float("nan"), gap)
            else:
                offset = np.asarray(cells.centroids) - truth.xy_m[i][alive[i]]
                gap[alive[i]] = np.hypot(offset[:, 0], offset[:, 1])
                memo[key] = (
                    cells.total_cost,
                    float(np.sum(cells.cost_error)) if method == QUADTREE else 0.0,
                    gap,
                )
        known[i] = memo[key]

    for i in sorted(picks):
        evaluate(i)
    if method == QUADTREE:  # every frame around the last time H left the settling band
        index = np.array(sorted(known))
        cost = np.array([known[i][0] for i in index])
        above = np.flatnonzero(cost > (1 + SETTLING_BAND) * cost[-1])
        if len(above) and above[-1] + 1 < len(index):
            for i in range(index[above[-1]] + 1, index[above[-1] + 1]):
                evaluate(i)
    index = np.array(sorted(known))
    cost = np.array([known[i][0] for i in index])
    error = np.array([known[i][1] for i in index])
    gaps = np.array([known[i][2] for i in index]).reshape(len(index), len(truth.ids))
    min_distance = np.full(frames, np.inf)
    for i in range(frames):
        d = pairwise_distances(truth.xy_m[i][alive[i]])
        if len(d):
            min_distance[i] = d.min()
    return Series(
        frames,
        alive,
        index,
        cost,
        min_distance,
        method,
        recording.scenario.cell_resolution_m if method == QUADTREE else None,
        error,
        theta,
        gaps,
    )


def settling_time_s(sim_s: np.ndarray, cost: np.ndarray, final: float) -> float:
    """First time from which ``cost`` stays within the band of ``final`` (nan if unknown)."""
    if not np.isfinite(final):
        return float("nan")
    above = np.flatnonzero(cost > (1 + SETTLING_BAND) * final)
    if len(above) == 0:
        return float(sim_s[0])
    return float(sim_s[min(above[-1] + 1, len(sim_s) - 1)])


def swarm_model(recording: Recording, stop_ns: int) -> SwarmModel:
    """The recording's statuses, tokens and events up to ``stop_ns`` through the model.

    :func:`anicov.swarm.replay`: convergence and failure detection by the rules the
    launcher and the viewer use.
    """
    return replay(recording.statuses, recording.liveliness, recording.events, stop_ns)


def failure_window(
    recording: Recording, event_ns: int, robot: int, stop_ns: int
) -> tuple[int, int] | None:
    """The receive-time window ``(start_ns, end_ns]`` of a failure of ``robot``.

    The failure is the one announced at ``event_ns`` (a failure event, or its token's
    vanishing); None if there is none. The window is :mod:`anicov.swarm.detection`'s: from
    the failure (the event, or the token vanishing if the recorder saw that first) until
    the robot is back or ``stop_ns``.
    """
    failure = swarm_model(recording, stop_ns).detector.find(robot, event_ns)
    return None if failure is None else (failure.start_ns, failure.end_ns)


def detection_s(recording: Recording, event_ns: int, robot: int, stop_ns: int) -> float | None:
    """Wall seconds from a failure of ``robot`` until every survivor had dropped it for good.

    The failure is the one announced at ``event_ns`` (a failure event, or its token's
    vanishing); only the survivors that had it as a neighbour count. None if one never did
    (or none had it, or there is no such failure). The rules are
    :mod:`anicov.swarm.detection`'s.
    """
    model = swarm_model(recording, stop_ns)
    failure = model.detector.find(robot, event_ns)
    return None if failure is None else model.detector.detection_s(failure)


def event_entries(
    recording: Recording, costs_s: np.ndarray, cost: np.ndarray, final: float
) -> list[dict]:
    """The scheduled actions of the run with their times, detection and settling."""
    actions = [(t, e) for t, e in recording.events if e.name in ACTIONS]
    model = swarm_model(recording, end_ns(recording))
    entries = []
    for log_ns, event in actions:
        at_s = float(recording.to_sim_s(log_ns))
        detail = recording.detail(event)
        entry = {
            "action": event.name,
            "robot": event.robot,
            "t_s": at_s,
            "trigger": detail.get("trigger"),
        }
        later = costs_s >= at_s
        entry["settling_s"] = (
            _number_or_none(settling_time_s(costs_s[later], cost[later], final) - at_s)
            if np.any(later)
            else None
        )
        if event.name in FAILURES:  # each failure on its own window (failure_window)
            failure = None if event.robot is None else model.detector.find(event.robot, log_ns)
            entry["detection_s"] = None if failure is None else model.detector.detection_s(failure)
        entries.append(entry)
    return entries


def converged_at_stop(recording: Recording) -> bool:
    """Whether the swarm was converged at ``run_stop`` (:class:`anicov.swarm.SwarmView`)."""
    return swarm_model(recording, end_ns(recording)).converged


def summarize(recording: Recording, run: Series) -> dict:
    """``summary.json`` of a run (see the module docstring)."""
    truth = recording.truth
    last = run.frames - 1
    final_alive = run.alive[last]
    final = float(run.cost[-1])
    cost_s = truth.sim_s[run.cost_index]
    end_event = recording.event("run_end")
    stop_event = recording.event("run_stop")
    end_detail = recording.detail(end_event[1]) if end_event else {}
    return {
        "scenario": recording.scenario.name,
        "swarm": recording.metadata.get("swarm"),
        "n_robots": int(len(truth.ids)),
        "final_time_s": float(truth.sim_s[last]),
        "final_cost": _number_or_none(final),
        "cells_method": run.method,
        "cell_resolution_m": run.resolution_m,
        "final_cost_error": _number_or_none(float(run.cost_error[-1]))
        if run.method == QUADTREE
        else None,
        "final_positions": {
            str(int(r)): truth.xy_m[last, c].tolist()
            for c, r in enumerate(truth.ids)
            if final_alive[c]
        },
        "initial_orientations": {
            str(int(r)): _number_or_none(float(run.sensor_theta_rad[0, c]))
            for c, r in enumerate(truth.ids)
        },
        "final_orientations": {
            str(int(r)): _number_or_none(float(run.sensor_theta_rad[last, c]))
            for c, r in enumerate(truth.ids)
            if final_alive[c]
        },
        "failed_robots": [int(r) for c, r in enumerate(truth.ids) if not final_alive[c]],
        "settling_time_s": _number_or_none(settling_time_s(cost_s, run.cost, final)),
        "min_distance_m": float(np.min(run.min_distance_m)),
        "converged": converged_at_stop(recording),
        "stop_reason": recording.detail(stop_event[1]).get("reason") if stop_event else None,
        "events": event_entries(recording, cost_s, run.cost, final),
        "exit_codes": end_detail.get("exit_codes", {}),
        "collisions": sorted([list(pair) for pair in recording.collisions]),
        "recording_complete": recording.complete,
        "pose_source": recording.pose_source,
        "messages": dict(sorted(recording.counts.items())),
        "frame_to_command_s": frame_to_command_s(recording.frame_to_command_ns),
        **tracking_entries(recording, run),
    }


def tracking_entries(recording: Recording, run: Series) -> dict:
    """``tracking_error`` and ``tracking_error_m`` of a moving density (nulls if static).

    See the module docstring: ``|C_i - p_i|`` under the true ``phi(., t)`` at the frames
    of ``H``, its mean over the robots in the swarm per frame, and that mean's time
    average over the last half of the run.
    """
    if not isinstance(recording.scenario.density, MovingMixture):
        return {"tracking_error": None, "tracking_error_m": None}
    sim_s = recording.truth.sim_s[run.cost_index]
    mean_m = mean_tracking_error(run.tracking_error_m)
    return {
        "tracking_error": {
            "t_s": sim_s.tolist(),
            "mean_m": [_number_or_none(float(v)) for v in mean_m],
        },
        "tracking_error_m": _number_or_none(last_half_mean(sim_s, mean_m)),
    }


def mean_tracking_error(gaps_m: np.ndarray) -> np.ndarray:
    """Per frame, the mean of ``gaps_m`` (K, n) over the robots that have one (NaN: none)."""
    counted = np.isfinite(gaps_m)
    total = np.where(counted, gaps_m, 0.0).sum(axis=1)
    with np.errstate(invalid="ignore"):
        return total / counted.sum(axis=1)


def last_half_mean(sim_s: np.ndarray, values: np.ndarray) -> float:
    """Time average of ``values`` (K,) at times ``sim_s`` (K,) over the run's last half.

    From the middle of the first and last times to the last (trapezoidal, over the
    samples in that span with a finite value; one sample: its value; none: NaN).
    """
    sim_s, values = np.asarray(sim_s, dtype=float), np.asarray(values, dtype=float)
    keep = (sim_s >= 0.5 * (sim_s[0] + sim_s[-1])) & np.isfinite(values)
    t, v = sim_s[keep], values[keep]
    if len(t) == 0:
        return float("nan")
    if len(t) == 1 or t[-1] == t[0]:
        return float(np.mean(v))
    return float(np.trapezoid(v, t) / (t[-1] - t[0]))


def frame_to_command_s(latency_ns: np.ndarray) -> dict:
    """``p50``, ``p99``, ``max`` (s) and ``commands`` of frame-to-command latencies (ns)."""
    if not len(latency_ns):
        return {"p50": None, "p99": None, "max": None, "commands": 0}
    p50, p99 = np.percentile(latency_ns, [50, 99]) / 1e9
    return {
        "p50": float(p50),
        "p99": float(p99),
        "max": float(latency_ns.max()) / 1e9,
        "commands": int(len(latency_ns)),
    }


def _number_or_none(value: float) -> float | None:
    """JSON has no nan: an undefined figure is null."""
    return value if np.isfinite(value) else None


def build(run_dir: Path) -> dict:
    """Read ``run_dir/run.mcap``, write ``summary.json`` and the figures; the summary."""
    run_dir = Path(run_dir)
    recording = read_recording(run_dir / "run.mcap")
    run = series(recording)
    summary = summarize(recording, run)
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    figures.trajectories(recording, run, summary, run_dir / "trajectories.png")
    figures.cost(recording, run, summary, run_dir / "cost.png")
    figures.min_distance(recording, run, summary, run_dir / "min_distance.png")
    if summary["tracking_error"] is not None:
        figures.tracking_error(recording, run, summary, run_dir / "tracking_error.png")
    foxglove_replay.write(
        run_dir / "run.mcap",
        run_dir / foxglove_replay.FOXGLOVE_MCAP,
        process_configs.view_config(recording.scenario),
    )
    return summary


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``anicov report``."""
    parser.description = (
        "Rebuild a run's summary.json and figures, and its foxglove.mcap, from its run.mcap."
    )
    parser.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="run folder holding run.mcap")


def run(args: argparse.Namespace) -> int:
    """Entry point of ``anicov report``: 0, or 2 if RUN_DIR holds no usable recording."""
    try:
        summary = build(args.run_dir)
    except (OSError, ValueError) as exc:
        print(f"anicov report: {exc}", file=sys.stderr)
        return 2
    print(
        json.dumps(
            {
                k: summary[k]
                for k in ("final_cost", "settling_time_s", "min_distance_m", "converged")
            }
        )
    )
    return 0
