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
- ``converged``: the swarm was converged (:class:`deploy.monitor.SwarmView`) when the
  launcher stopped the run.
- ``frame_to_command_s``: wall-clock seconds from a camera frame to each command computed
  from it, as the recorder received both (a command's receive time minus that of its
  frame's first pose tile; :attr:`deploy.recording.Recording.frame_to_command_ns`):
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
    GeneralPartition,
    Partition,
    Sensor,
    general_partition,
    pairwise_distances,
    partition,
)
from anicov.wire import Status
from deploy import figures, process_configs
from deploy.monitor import SwarmView
from deploy.recording import Recording, read_recording
from viewer import replay

ACTIONS = ("kill", "restart", "hang", "resume", "stop_tracker", "start_tracker", "exit", "respawn")
"""Events of the summary: the scheduled actions, and processes that exited by themselves
(``exit``: an agent the survivors must do without) or were respawned."""
FAILURES = ("kill", "hang", "exit")
"""Events after which the survivors must drop a robot (a hung one: once its lease ends)."""
RECOVERIES = ("restart", "resume", "respawn")
"""Events that bring a robot back: the end of its failure's window."""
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


def frame_cells(
    recording: Recording, method: str, xy_m: np.ndarray, alive: np.ndarray, theta_rad: np.ndarray
) -> Partition | GeneralPartition | None:
    """The partition of the robots ``alive`` (n,) by ``method``; None when it is undefined.

    The robots are at positions ``xy_m`` (n, 2) with sensor orientations ``theta_rad`` (n,).
    It is undefined with nobody alive, or two robots on one point (bodies pressed into the
    same corner of Q), which has no Voronoi partition.
    """
    scenario = recording.scenario
    if not np.any(alive):
        return None
    try:
        if method == EXACT:
            return partition(scenario.shared_sensor, scenario.region, xy_m[alive], scenario.density)
        return general_partition(
            actual_sensors(recording, alive, theta_rad),
            scenario.region,
            xy_m[alive],
            scenario.density,
            scenario.cell_resolution_m,
        )
    except ValueError:
        return None


def coverage_cost(
    recording: Recording, xy_m: np.ndarray, alive: np.ndarray, theta_rad: np.ndarray | None = None
) -> float:
    """``H`` of the robots ``alive`` (n,) at positions ``xy_m`` (n, 2); nan when undefined.

    With sensor orientations ``theta_rad`` (n,) (default: the scenario's), by
    :func:`cells_method`; undefined as in :func:`frame_cells`.
    """
    if theta_rad is None:
        theta_rad = np.array(
            [recording.scenario.sensors[int(r)].theta for r in recording.truth.ids]
        )
    cells = frame_cells(recording, cells_method(recording, theta_rad), xy_m, alive, theta_rad)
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
    known: dict[int, tuple[float, float]] = {}
    memo: dict[bytes, tuple[float, float]] = {}

    def evaluate(i: int) -> None:
        key = alive[i].tobytes() + truth.xy_m[i][alive[i]].tobytes() + theta[i][alive[i]].tobytes()
        if key not in memo:  # a robot standing still is not recomputed
            cells = frame_cells(recording, method, truth.xy_m[i], alive[i], theta[i])
            memo[key] = (
                (float("nan"), float("nan"))
                if cells is None
                else (
                    cells.total_cost,
                    float(np.sum(cells.cost_error)) if method == QUADTREE else 0.0,
                )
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
    )


def settling_time_s(sim_s: np.ndarray, cost: np.ndarray, final: float) -> float:
    """First time from which ``cost`` stays within the band of ``final`` (nan if unknown)."""
    if not np.isfinite(final):
        return float("nan")
    above = np.flatnonzero(cost > (1 + SETTLING_BAND) * final)
    if len(above) == 0:
        return float(sim_s[0])
    return float(sim_s[min(above[-1] + 1, len(sim_s) - 1)])


def failure_window(
    recording: Recording, event_ns: int, robot: int, stop_ns: int
) -> tuple[int, int]:
    """The receive-time window ``(start_ns, end_ns]`` of a failure of ``robot``.

    The failure is the one announced at ``event_ns``. The window starts at the failure: the
    event, or the robot's liveliness token vanishing if the recorder saw that first (a
    process killed from outside is announced only once the launcher notices its exit). It
    ends when the robot is back (a ``restart`` or ``respawn`` event for it, or its token
    again) or at ``stop_ns``; not at the next event, which may be another robot's failure
    a few milliseconds later.
    """
    vanished = None
    for log_ns, who, alive in recording.liveliness:
        if log_ns > event_ns:
            break
        if who == robot:
            vanished = None if alive else log_ns
    start_ns = event_ns if vanished is None else min(event_ns, vanished)
    back = [
        t for t, e in recording.events if e.name in RECOVERIES and e.robot == robot and t > event_ns
    ]
    back += [t for t, who, alive in recording.liveliness if who == robot and alive and t > event_ns]
    return start_ns, min([stop_ns, *back])


def _downs(recording: Recording) -> dict[int, list[tuple[int, bool]]]:
    """Each robot's known changes, in receive order: ``(log_ns, alive)``.

    They come from its liveliness token and its failure events (``alive`` False).
    """
    changes: dict[int, list[tuple[int, bool]]] = {}
    for log_ns, robot, alive in recording.liveliness:
        changes.setdefault(robot, []).append((log_ns, alive))
    for log_ns, event in recording.events:
        if event.name in FAILURES and event.robot is not None:
            changes.setdefault(event.robot, []).append((log_ns, False))
    return {robot: sorted(items) for robot, items in changes.items()}


def detection_s(recording: Recording, event_ns: int, robot: int, stop_ns: int) -> float | None:
    """Wall seconds from a failure of ``robot`` until every survivor had dropped it for good.

    The failure is the one announced at ``event_ns``; only the survivors that had it as a
    neighbour count. None if one never did (or none had it).

    The window is :func:`failure_window`. A survivor is a robot alive at the failure; one
    that fails itself before dropping ``robot`` is no survivor (several robots killed at
    once do not wait for each other), one that dropped it and failed later still counts.
    A survivor had ``robot`` as a neighbour if its last status before the failure, or one
    in the window, lists it; it dropped it with its first status after the last one that
    lists it.
    """
    start_ns, end_ns = failure_window(recording, event_ns, robot, stop_ns)
    changes = _downs(recording)
    before: dict[int, Status] = {}
    during: dict[int, list[tuple[int, Status]]] = {}
    for log_ns, status in recording.statuses:
        if log_ns > end_ns:
            break
        if status.robot == robot:
            continue
        if log_ns <= start_ns:
            before[status.robot] = status
        else:
            during.setdefault(status.robot, []).append((log_ns, status))
    drops: list[int | None] = []
    for other in sorted(set(before) | set(during)):
        history = changes.get(other, [])
        if not _alive_at(history, start_ns):
            continue  # down at the failure: not a survivor
        death = next((t for t, alive in history if t > start_ns and not alive), None)
        until = end_ns if death is None else min(death, end_ns)
        seen = [(t, s) for t, s in during.get(other, []) if t <= until]
        listed = [k for k, (_, s) in enumerate(seen) if robot in s.neighbours.tolist()]
        if listed:
            drop = seen[listed[-1] + 1][0] if listed[-1] + 1 < len(seen) else None
        elif other in before and robot in before[other].neighbours.tolist():
            drop = seen[0][0] if seen else None
        else:
            continue  # never had it as a neighbour
        if drop is None and death is not None and death <= end_ns:
            continue  # failed itself before it dropped the robot
        drops.append(drop)
    if not drops or None in drops:
        return None
    return (max(drops) - start_ns) * 1e-9


def _alive_at(history: list[tuple[int, bool]], log_ns: int) -> bool:
    """Whether the last change at or before ``log_ns`` left the robot alive.

    True if there is none: every robot counts from the start.
    """
    state = True
    for t, alive in history:
        if t > log_ns:
            break
        state = alive
    return state


def event_entries(
    recording: Recording, costs_s: np.ndarray, cost: np.ndarray, final: float
) -> list[dict]:
    """The scheduled actions of the run with their times, detection and settling."""
    actions = [(t, e) for t, e in recording.events if e.name in ACTIONS]
    stop_ns = end_ns(recording)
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
            entry["detection_s"] = (
                None
                if event.robot is None
                else detection_s(recording, log_ns, event.robot, stop_ns)
            )
        entries.append(entry)
    return entries


def converged_at_stop(recording: Recording) -> bool:
    """Replay statuses, tokens and events up to ``run_stop`` through :class:`SwarmView`."""
    view = SwarmView()
    stop_ns = end_ns(recording)
    stream = (
        [(t, 0, s) for t, s in recording.statuses]
        + [(t, 1, (r, a)) for t, r, a in recording.liveliness]
        + [(t, 2, e) for t, e in recording.events if e.name in ACTIONS]
    )
    for log_ns, kind, item in sorted(stream, key=lambda entry: (entry[0], entry[1])):
        if log_ns > stop_ns:
            break
        if kind == 0:
            view.on_status(item, log_ns)
        elif kind == 1:
            view.on_liveliness(*item)
        else:
            if item.name in FAILURES and item.robot is not None:
                view.on_liveliness(item.robot, False)
            view.mark(log_ns)
    return view.converged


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
        "messages": dict(sorted(recording.counts.items())),
        "frame_to_command_s": frame_to_command_s(recording.frame_to_command_ns),
    }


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
    replay.write(
        run_dir / "run.mcap",
        run_dir / replay.FOXGLOVE_MCAP,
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
