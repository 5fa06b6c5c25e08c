"""The run audit: nothing lost, every robot back, ``H`` recovered (pure).

From a :class:`~anicov.swarm.recording.Recording` and what the publishers counted
themselves (:class:`Published`, which the caller reads from their logs):

- :func:`count_checks`: every publisher's own count against what the recorder wrote: the
  world's truth frames and statuses, each tracker instance's pose frames, each agent
  instance's commands and statuses (its own count after a graceful stop; the ``seq`` run
  otherwise, from 0: a SIGKILLed one leaves no count of what was in flight), the
  launcher's events (``run_end``'s ``events_before``). Commands are DROP at the agent,
  which a starved agent does (its own queue full): the world, a second subscriber of
  every command, counts the gaps it sees itself (``world_status.counters
  .commands_lost``), and ``command_witness`` sets them beside the recording's, up to the
  world's last status: equal, the recorder lost none of the commands that left.
  Messages missing from an agent's ``seq`` run are not counted as recorder losses when
  they fall in a window where the agent had no session (:func:`no_session_windows`);
- :func:`rejoins`: for every restart and resume, when the robot's token and its first
  status came back (:func:`back_ns`, whatever the order in which the recorder received
  the robot's token and the launcher's event);
- :func:`recovery`: for every fault, ``H`` before it, its worst after it, and when it was
  back within a tolerance after the robot's return;
- :func:`spurious_token_losses`: token disappearances that no fault explains.

Times: receive times in integer nanoseconds; figures in simulated seconds through
:meth:`Recording.to_sim_s`. The session's lease is an argument (``lease_s``).
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field

import numpy as np

from anicov.swarm.recording import RUN_END_EVENT, Recording

RECOVERY_TOLERANCE = 0.01
"""``H`` counts as recovered once within this fraction of its value before the fault."""
REJOIN_LIMIT_S = 10.0
"""A restarted or resumed robot is back (token and a status at the recorder) within this
many simulated seconds: start-up of an agent process on a loaded machine."""
FAULTS = ("kill", "hang", "restart")
"""The faults that take a robot out of the swarm (a restart: out and back at once)."""
BACK = ("restart", "resume")
"""The events that bring a robot back."""
EARLY_S = 2.0
"""A SIGKILLed agent's token vanishes up to this long (wall) before the launcher, which
reaps it first, announces the kill; and a robot's token may come back up to this long
after a lease before the launcher's event that brought it back reaches the recorder."""
_NEVER = 1 << 62


@dataclass(frozen=True)
class Published:
    """What the publishers counted themselves (None where one left no count).

    Attributes
    ----------
    truth, world_status : int or None
        The world's truth frames and statuses published (its one instance).
    tracker : list of (int or None)
        Pose frames published, per tracker instance in start order.
    agents : dict of int to list of (dict or None)
        Per robot, per instance in start order: ``{"cmd": n, "status": n}`` published.
    """

    truth: int | None = None
    world_status: int | None = None
    tracker: list[int | None] = field(default_factory=list)
    agents: dict[int, list[dict | None]] = field(default_factory=dict)


def instances(stream: list[tuple[int, int]]) -> list[list[tuple[int, int]]]:
    """One publisher key's ``(log_ns, seq)`` split into process instances.

    A new one starts wherever ``seq`` does not increase (a restarted agent counts from 0
    again).
    """
    runs: list[list[tuple[int, int]]] = []
    for item in stream:
        if not runs or item[1] <= runs[-1][-1][1]:
            runs.append([])
        runs[-1].append(item)
    return runs


def no_session_windows(
    robot: int, tokens: list[tuple[int, int, bool]], lease_s: float
) -> list[tuple[int, int]]:
    """When ``robot`` had no session to publish into, ``(start_ns, end_ns)`` windows.

    From a lease before each disappearance of its token at the recorder (a link that
    stalls is closed a lease after its last delivery) until its token is back. A hung
    agent's lease runs out while it is stopped, and once resumed it publishes into nothing
    (Zenoh drops it) until its client has reconnected; that is the session, not the
    recorder.
    """
    lease_ns = int(lease_s * 1e9)
    windows, down = [], None
    for t, r, alive in tokens:
        if r != robot:
            continue
        if not alive and down is None:
            down = t
        elif alive and down is not None:
            windows.append((down - lease_ns, t))
            down = None
    if down is not None:
        windows.append((down - lease_ns, _NEVER))
    return windows


def check_stream(
    recorded: list[tuple[int, int]], published: int | None, windows: list[tuple[int, int]]
) -> dict:
    """One publisher instance's recorded ``(log_ns, seq)`` against its own count.

    ``published``: the count it logged (None: it left none, SIGKILLed). Missing seqs are
    those of ``0 .. max(published - 1, last seq)`` never recorded; each counts as
    ``disconnected`` when the recorded messages around it bracket one of ``windows``
    (:func:`no_session_windows`), else as ``lost``. ``gaps_ns`` has, for each missing one,
    the receive time of the next message recorded: when another subscriber counting the
    gaps in ``seq`` (the world) would have counted it.
    """
    seqs = [s for _, s in recorded]
    top = max(seqs) if seqs else -1
    expected = published if published is not None else top + 1
    have = set(seqs)
    missing = sorted(set(range(max(expected, top + 1))) - have)
    by_seq = {s: t for t, s in recorded}
    ordered = sorted(have)
    lost = disconnected = 0
    gaps_ns = []
    for s in missing:
        k = bisect.bisect_left(ordered, s)
        t_before = by_seq[ordered[k - 1]] if k > 0 else 0
        t_after = by_seq[ordered[k]] if k < len(ordered) else _NEVER
        gaps_ns.append(t_after)
        if any(t_before <= end and start <= t_after for start, end in windows):
            disconnected += 1
        else:
            lost += 1
    return {
        "recorded": len(seqs),
        "unique": len(have),
        "published": published,
        "expected": expected,
        "lost": lost,
        "disconnected": disconnected,
        "duplicates": len(seqs) - len(have),
        "gaps_ns": gaps_ns,
    }


def _agent_rows(recording: Recording, published: Published, lease_s: float) -> dict:
    statuses: dict[int, list[tuple[int, int]]] = {}
    for t, status in recording.statuses:
        statuses.setdefault(status.robot, []).append((t, status.seq))
    commands = {
        r: [(int(t), int(s)) for t, s in a] for r, a in recording.sequences.commands.items()
    }
    agents = {}
    for robot in sorted(set(commands) | set(statuses)):
        logged = published.agents.get(robot, [])
        windows = no_session_windows(robot, recording.liveliness, lease_s)
        cmd_runs = instances(commands.get(robot, []))
        status_runs = instances(statuses.get(robot, []))
        rows = []
        for k in range(max(len(cmd_runs), len(status_runs))):
            own = logged[k] if k < len(logged) else None
            rows.append(
                {
                    "instance": k,
                    "graceful": own is not None,
                    "cmd": check_stream(
                        cmd_runs[k] if k < len(cmd_runs) else [],
                        own["cmd"] if own else None,
                        windows,
                    ),
                    "status": check_stream(
                        status_runs[k] if k < len(status_runs) else [],
                        own["status"] if own else None,
                        windows,
                    ),
                }
            )
        agents[robot] = {"instances": rows, "log_instances": len(logged)}
    return agents


def count_checks(recording: Recording, published: Published, lease_s: float) -> dict:
    """Every publisher's own count against the recording (module docstring)."""
    sequences = recording.sequences
    result: dict = {
        "world": {
            "truth": check_stream([(0, int(s)) for s in recording.truth.seq], published.truth, []),
            "world_status": check_stream(
                [(0, int(s)) for s in sequences.world_status], published.world_status, []
            ),
        }
    }
    # the tracker: its instances are separated by the launcher's start_tracker events
    starts = [t for t, e in recording.events if e.name == "start_tracker"]
    bounds = [0, *starts, _NEVER]
    per_instance = [
        int(np.count_nonzero((sequences.pose_ns >= lo) & (sequences.pose_ns < hi)))
        for lo, hi in zip(bounds, bounds[1:], strict=False)
    ]
    counted = published.tracker + [None] * len(per_instance)
    result["tracker"] = [
        {"recorded": r, "published": p, "lost": None if p is None else p - r}
        for r, p in zip(per_instance, counted, strict=False)
    ]
    agents = result["agents"] = _agent_rows(recording, published, lease_s)
    rows = [row for agent in agents.values() for row in agent["instances"]]
    end = recording.event(RUN_END_EVENT)
    recorded_events = sum(1 for _, e in recording.events if e.name != RUN_END_EVENT)
    before = None if end is None else recording.detail(end[1]).get("events_before")
    result["events"] = {"recorded": recorded_events, "published": before}
    world = result["world"]
    totals = {
        "truth_lost": world["truth"]["lost"],
        "world_status_lost": world["world_status"]["lost"],
        "status_lost": sum(row["status"]["lost"] for row in rows),
        "cmd_lost": sum(row["cmd"]["lost"] for row in rows),
        "cmd_published": sum(row["cmd"]["expected"] for row in rows),
        "disconnected": sum(row[k]["disconnected"] for row in rows for k in ("cmd", "status")),
        "duplicates": sum(stream["duplicates"] for stream in world.values())
        + sum(row[k]["duplicates"] for row in rows for k in ("cmd", "status")),
        "tracker_lost": sum(r["lost"] or 0 for r in result["tracker"]),
        "poses_published": sum(r["published"] or 0 for r in result["tracker"]),
    }
    # the world is a second subscriber of every command: the gaps it counted itself
    # (world_status.counters.commands_lost) against the recording's, each counted when the
    # command after it arrived, up to the world's last status
    if sequences.world_counters is not None:
        until_ns, counters = sequences.world_counters
        result["command_witness"] = {
            "world_commands_lost": counters.get("commands_lost"),
            "recorder_gaps": sum(1 for row in rows for t in row["cmd"]["gaps_ns"] if t < until_ns),
        }
    for stream in [*world.values(), *(row[k] for row in rows for k in ("cmd", "status"))]:
        stream["gaps"] = len(stream.pop("gaps_ns"))
    totals["events_lost"] = None if before is None else before - recorded_events
    totals["agent_instances_without_count"] = sum(not row["graceful"] for row in rows)
    result["totals"] = totals
    return result


def back_ns(
    recording: Recording, robot: int, fault_ns: int, until_ns: int, lease_s: float
) -> tuple[int | None, int | None]:
    """When ``robot``, out since ``fault_ns``, was back: ``(token_ns, status_ns)``.

    ``until_ns`` is the event that brought it back (for a restart of a running robot, the
    restart itself). Order-independent: its token may reach the recorder before or after
    the launcher's events. The robot left at its last token loss within
    ``[fault_ns - EARLY_S, until_ns + lease_s + EARLY_S]`` (a killed agent's token goes a
    moment before the kill is announced; a restarted one's old token goes as its process
    stops, which may follow the event); it is back with its first token and its first
    status after that loss. Without a loss in there (a hang shorter than a lease) it never
    left: its token counts back at ``until_ns``, its status is the first after
    ``fault_ns``. None where one never came.
    """
    lo, hi = fault_ns - int(EARLY_S * 1e9), until_ns + int((lease_s + EARLY_S) * 1e9)
    losses = [
        t for t, r, alive in recording.liveliness if r == robot and not alive and lo <= t <= hi
    ]
    if losses:
        left = losses[-1]
        token = next(
            (t for t, r, alive in recording.liveliness if r == robot and alive and t > left), None
        )
    else:
        left, token = fault_ns, until_ns
    status = next((t for t, s in recording.statuses if s.robot == robot and t > left), None)
    return token, status


def _chaos(recording: Recording, event) -> bool:
    return str(recording.detail(event).get("trigger", "")).startswith("chaos")


def _episode_start(events: list, k: int) -> int:
    """The fault that a recovery ``events[k]`` ends: the robot's open kill or hang, else itself."""
    t, event = events[k]
    for u, other in reversed(events[:k]):
        if other.robot != event.robot:
            continue
        if other.name in ("kill", "hang"):
            return u
        if other.name in (*BACK, "respawn"):
            break
    return t


def rejoins(recording: Recording, lease_s: float) -> list[dict]:
    """When each restarted or resumed robot was back, simulated seconds after the event.

    For every ``restart`` and ``resume``: ``token_s`` and ``status_s``, until its token and
    its first status came back to the recorder (:func:`back_ns`; negative if the recorder
    had them before the launcher's event; None: never); ``deadline_s``, until its next
    chaos fault or the end of the recording, by when it must have rejoined.
    """
    events = recording.events
    end_ns = max([t for t, _, _ in recording.liveliness] + [t for t, _ in events] + [0])
    rows = []
    for k, (t, event) in enumerate(events):
        if event.name not in BACK or event.robot is None:
            continue
        token, status = back_ns(recording, event.robot, _episode_start(events, k), t, lease_s)
        deadline = next(
            (
                u
                for u, other in events[k + 1 :]
                if other.robot == event.robot and other.name in FAULTS and _chaos(recording, other)
            ),
            end_ns,
        )
        at_s = float(recording.to_sim_s(t))
        rows.append(
            {
                "action": event.name,
                "robot": event.robot,
                "t_s": at_s,
                "trigger": recording.detail(event).get("trigger"),
                "token_s": None if token is None else float(recording.to_sim_s(token)) - at_s,
                "status_s": None if status is None else float(recording.to_sim_s(status)) - at_s,
                "deadline_s": float(recording.to_sim_s(deadline)) - at_s,
            }
        )
    return rows


def rejoined(row: dict) -> bool:
    """Whether a restarted or resumed robot (a :func:`rejoins` row) was back in time.

    Its token and a status, before its next fault or the end.
    """
    return (
        row["token_s"] is not None
        and row["status_s"] is not None
        and max(row["token_s"], row["status_s"]) <= row["deadline_s"]
    )


def returns_of(recording: Recording, lease_s: float) -> dict:
    """When each faulted robot's token came back after its fault (:func:`back_ns`).

    Simulated seconds, by ``(robot, fault time in simulated seconds)``; None if it never
    came back.
    """
    events = recording.events
    result = {}
    for k, (t, event) in enumerate(events):
        if event.name not in FAULTS or event.robot is None:
            continue
        until = t
        if event.name != "restart":  # a kill or hang ends with the robot's next return
            until = next(
                (u for u, e in events[k + 1 :] if e.robot == event.robot and e.name in BACK), None
            )
        token = None if until is None else back_ns(recording, event.robot, t, until, lease_s)[0]
        at_s = float(recording.to_sim_s(t))
        result[(event.robot, at_s)] = None if token is None else float(recording.to_sim_s(token))
    return result


def actions(recording: Recording) -> list[dict]:
    """The launcher's events with ``action``, ``robot``, ``t_s`` (simulated) and ``trigger``."""
    return [
        {
            "action": event.name,
            "robot": event.robot,
            "t_s": float(recording.to_sim_s(t)),
            "trigger": recording.detail(event).get("trigger"),
        }
        for t, event in recording.events
    ]


def spurious_token_losses(recording: Recording, lease_s: float) -> list[dict]:
    """Token disappearances at the recorder that no fault of that robot explains.

    A fault explains one from :data:`EARLY_S` before its event to a lease and
    :data:`EARLY_S` after (a hung agent's goes once its lease has run out). What is left is
    a healthy agent dropped. ``robot`` and ``log_ns`` each.
    """
    faults = [(t, e.robot) for t, e in recording.events if e.name in FAULTS and e.robot is not None]
    before, after = int(EARLY_S * 1e9), int((lease_s + EARLY_S) * 1e9)
    stop = next((t for t, e in recording.events if e.name == "run_stop"), _NEVER)
    return [
        {"robot": robot, "log_ns": t}
        for t, robot, alive in recording.liveliness
        if not alive
        and t < stop
        and not any(r == robot and u - before <= t <= u + after for u, r in faults)
    ]


def recovery(
    events: list[dict],
    sim_s: np.ndarray,
    cost: np.ndarray,
    returns: dict,
    tolerance: float = RECOVERY_TOLERANCE,
) -> list[dict]:
    """How ``H`` came back after each chaos fault.

    ``events``: :func:`actions`; ``(sim_s, cost)``: ``H`` over time; ``returns``:
    :func:`returns_of`. Per fault (``kill``, ``hang``, ``restart``, ``stop_tracker``):
    ``pre``, H at the last sample before it; ``back_s``, when the robot was back (for the
    tracker its start); ``recovered_s``, from then until H was first within ``tolerance``
    of ``pre``; ``peak``, the largest H in between. The window ends at the next agent
    fault (a tracker stop between two is one more disturbance, not the end of the first
    one's window); ``recovered_s`` is None if H did not come back within it, and the row
    is marked ``late`` if the robot itself came back only after the window.
    """
    faults = [
        e
        for e in events
        if e["action"] in (*FAULTS, "stop_tracker")
        and str(e.get("trigger", "")).startswith("chaos")
    ]
    rows = []
    for k, fault in enumerate(faults):
        t = fault["t_s"]
        later = [
            f["t_s"]
            for f in faults[k + 1 :]
            if fault["action"] == "stop_tracker" or f["action"] != "stop_tracker"
        ]
        until = later[0] if later else float(sim_s[-1])
        if fault["action"] == "stop_tracker":
            back = next(
                (e["t_s"] for e in events if e["action"] == "start_tracker" and e["t_s"] >= t), t
            )
        else:
            back = returns.get((fault["robot"], t))
        before = np.flatnonzero(sim_s < t)
        if not len(before):
            continue
        pre = float(cost[before[-1]])
        row = {
            "action": fault["action"],
            "robot": fault["robot"],
            "t_s": t,
            "pre": pre,
            "next_fault_s": until - t,
            "back_s": None if back is None else back - t,
            "late": back is None or back >= until,
        }
        window = (sim_s >= t) & (sim_s < until)
        row["peak"] = float(cost[window].max()) if window.any() else None
        recovered = None
        if not row["late"]:
            after = np.flatnonzero(
                (sim_s >= back) & (sim_s < until) & (cost <= pre * (1 + tolerance))
            )
            recovered = float(sim_s[after[0]]) - back if len(after) else None
        row["recovered_s"] = recovered
        rows.append(row)
    return rows


def recorder_lost_nothing(result: dict) -> bool:
    """Whether the recorder lost nothing of what reached it.

    ``result`` holds :func:`count_checks` as ``counts`` and ``recorder_possibly_lossy``
    (batches the recorder logged as possibly lossy). Every truth frame, world status,
    agent status and launcher event the publishers counted is in ``run.mcap`` (but for
    what an agent published without a session), once each; the recording has the command
    gaps the world saw itself, no more; the recorder's ring never overflowed. Pose frames
    are not in it: the router drops some toward any subscriber on a busy machine.
    """
    totals = result["counts"]["totals"]
    witness = result["counts"].get("command_witness") or {}
    return (
        totals["truth_lost"] == totals["world_status_lost"] == totals["status_lost"] == 0
        and totals["events_lost"] == 0
        and totals["duplicates"] == 0
        and witness.get("recorder_gaps") is not None
        and witness["recorder_gaps"] == witness["world_commands_lost"]
        and result["recorder_possibly_lossy"] == 0
    )
