"""The benchmark's results: dataclasses, the targets, the demand estimate, the markdown.

A :class:`Report` holds every run (:class:`RunResult`, or :class:`FailedRun`), the tile
models (:class:`~bench.swarm.model.TileModel`), the targets and the demand
estimate; :meth:`Report.to_dict` is ``bench/results/NAME.json`` and
:func:`format_report` ``bench/results/NAME.md`` (docs cite their tables: keep their
columns).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from .capture import TrackerStream
from .model import TileModel
from .replay import ReplayCost
from .scenario import RunSettings

TARGET_N = 60
TARGET_RATE_HZ = 10.0
TARGET_P99_MS = 100.0
TARGET_RSS_MB = 60.0
# Traffic "does not grow with N": the median scoped traffic at any larger N at most this
# much above...
TRAFFIC_GROWTH_TOLERANCE = 0.25
# ...from the first N whose region is wider than an agent's neighbourhood (smaller grids
# clip the neighbourhoods at their edges, so the scoped traffic still grows up to there).
TRAFFIC_REFERENCE_N = 100
#: The processes of a run besides the agents, as :func:`~bench.swarm.procfs.classify`
#: names them (``bench``: this process and its router).
OTHERS = ("world", "tracker", "recorder", "launcher", "bench", "router", "view")


def percentile(values, q: float) -> float:
    """The ``q``-th percentile (0-100, linear interpolation) of ``values``; NaN if empty."""
    data = np.asarray(list(values), dtype=float)
    return float(np.percentile(data, q)) if data.size else math.nan


@dataclass(frozen=True)
class Spread:
    """Median, minimum and maximum over agents (NaN when there are none)."""

    median: float
    min: float
    max: float

    @classmethod
    def of(cls, values) -> Spread:
        """The spread of ``values``, those that are None or NaN left out.

        Parameters
        ----------
        values : iterable of float or None
            One value per agent.

        Returns
        -------
        Spread
            Median, minimum and maximum of the rest; all NaN if none is left.
        """
        data = [v for v in values if v is not None and not math.isnan(v)]
        if not data:
            return cls(math.nan, math.nan, math.nan)
        return cls(float(np.median(data)), float(min(data)), float(max(data)))


@dataclass(frozen=True)
class Latency:
    """Frame-to-command latencies over all the commands of a group, milliseconds."""

    p50: float
    p99: float
    max: float
    commands: int

    @classmethod
    def of(cls, values_ms: list[float]) -> Latency:
        """The latency figures of ``values_ms``.

        Parameters
        ----------
        values_ms : list of float
            Frame-to-command latencies, milliseconds, one per command.

        Returns
        -------
        Latency
            Their 50th and 99th percentiles and maximum (NaN if there are none), and how
            many there are.
        """
        return cls(
            percentile(values_ms, 50),
            percentile(values_ms, 99),
            max(values_ms, default=math.nan),
            len(values_ms),
        )


@dataclass(frozen=True)
class ProcessFigures:
    """A process of the run other than the agents: CPU % of one core, RSS MB."""

    cpu_pct: float
    rss_mb: float


@dataclass
class AgentResult:
    """One agent over the window: what the capture saw and what ``/proc`` said."""

    robot: int
    listen_all: bool
    rate_hz: float
    commands: int
    unmatched_commands: int
    latency_p50_ms: float
    latency_p99_ms: float
    cpu_pct: float
    threads_pct: dict[str, float]
    rss_mb: float
    peak_rss_mb: float
    anon_mb: float
    pss_mb: float
    rx_msgs_per_s: float
    rx_msgs_per_s_poses: float
    rx_msgs_per_s_taken: float
    rx_bytes_per_s: float
    rx_bytes_per_s_poses: float
    rx_bytes_per_s_taken: float
    threads: int = 0  # at the window's end (0: unknown)
    tokens_lost: int = 0  # times its liveliness token vanished before the window's end
    what_if: bool = False  # in the half of --what-if-zenoh-runtime


@dataclass
class Group:
    """The agents of one kind in a run (scoped, or listening to every tile)."""

    agents: int
    rate_hz: Spread
    latency_ms: Latency
    cpu_pct: Spread
    rss_mb: Spread
    pss_mb: Spread
    rx_msgs_per_s: Spread
    rx_msgs_per_s_taken: Spread
    rx_bytes_per_s: Spread
    threads_pct: dict[str, float]

    @classmethod
    def of(cls, members: list[AgentResult], latencies_ms: list[float]) -> Group:
        """``members`` and all their commands' latencies (NaN figures if none)."""
        groups = sorted({g for a in members for g in a.threads_pct})
        return cls(
            len(members),
            Spread.of(a.rate_hz for a in members),
            Latency.of(latencies_ms),
            *(
                Spread.of(getattr(a, name) for a in members)
                for name in (
                    "cpu_pct",
                    "rss_mb",
                    "pss_mb",
                    "rx_msgs_per_s",
                    "rx_msgs_per_s_taken",
                    "rx_bytes_per_s",
                )
            ),
            {g: float(np.median([a.threads_pct.get(g, 0.0) for a in members])) for g in groups},
        )


@dataclass
class RunResult:
    """One run of ``n`` robots: the machine around it, its processes, its agents."""

    n: int
    region_side_m: float
    tiles: int
    listen_all_robots: list[int]
    exit_code: int | None
    startup_s: float
    total_wall_s: float
    busy_before_pct: float
    quiet_wait_s: float
    load_average_before: list[float]
    load_average_window_end: list[float]
    machine_busy_pct: float
    run_cpu_pct: float
    foreign_cpu_pct: float
    agents_found: int
    agent_cpu_total_pct: float
    tracker_stream: TrackerStream
    unmatched_commands: int
    healthy: bool
    model: TileModel
    groups: dict[str, Group]  # "scoped", "listen_all" (+ "runtime_what_if", "runtime_as_is")
    others: dict[str, ProcessFigures]
    replay: ReplayCost | None
    per_agent: list[AgentResult]

    @property
    def scoped(self) -> Group:
        """The group of the scoped agents (those not listening to every tile)."""
        return self.groups["scoped"]

    @property
    def listen_all(self) -> Group:
        """The group of the agents that listen to every tile."""
        return self.groups["listen_all"]


@dataclass(frozen=True)
class FailedRun:
    """A run that did not get through its window."""

    n: int
    error: str


@dataclass(frozen=True)
class DemandAtN:
    """The estimate at one size: pose rates and CPU use of the agents.

    Pose samples delivered (``delivered_per_s``) and taken (``taken_per_s``) per agent per
    second; CPU % of one core per agent (``agent_pct``) and for all N agents
    (``agents_pct``).
    """

    delivered_per_s: float
    taken_per_s: float
    agent_pct: float
    agents_pct: float


@dataclass(frozen=True)
class Demand:
    """CPU the agents would need at full rate (:func:`demand`)."""

    reference_n: int
    reference_healthy: bool
    robot: int
    sample_us: float
    rest_us: float
    tick_ms: float
    per_n: dict[int, DemandAtN]


@dataclass(frozen=True)
class Target:
    """One target of the benchmark, judged.

    ``target``: what is aimed at, in words; ``met``: whether the runs met it; ``detail``:
    the figures (or the missing run) it was judged on.
    """

    target: str
    met: bool
    detail: str


@dataclass
class Report:
    """Everything one invocation measured; :meth:`to_dict` is the results JSON."""

    command: str
    date_utc: str
    git: dict
    machine: dict
    settings: RunSettings
    sensor: dict
    wall_s: float
    runs: list[RunResult | FailedRun]
    models: list[TileModel] = field(default_factory=list)
    targets: list[Target] = field(default_factory=list)
    demand: Demand | None = None

    def to_dict(self) -> dict:
        """The results JSON of this invocation.

        Returns
        -------
        dict
            The fields as plain data (dataclasses as dicts), ``"benchmark": "swarm"``, and
            the settings with the sensor, ``time_scale`` 1.0 and ``noise`` False added.
        """
        return {
            "benchmark": "swarm",
            "command": self.command,
            "date_utc": self.date_utc,
            "git": self.git,
            "machine": self.machine,
            "settings": asdict(self.settings)
            | {"sensor": self.sensor, "time_scale": 1.0, "noise": False},
            "wall_s": self.wall_s,
            "runs": [asdict(run) for run in self.runs],
            "models": [asdict(model) for model in self.models],
            "targets": [asdict(target) for target in self.targets],
            "demand": None if self.demand is None else asdict(self.demand),
        }


def measured(runs: list[RunResult | FailedRun]) -> dict[int, RunResult]:
    """The runs that got through their window, by N."""
    return {run.n: run for run in runs if isinstance(run, RunResult)}


# -- targets and the estimate ---------------------------------------------------------------


def traffic_target(by_n: dict[int, RunResult], models: dict[int, TileModel]) -> Target:
    """Scoped inbound traffic flat in N.

    Judged on the model from :data:`TRAFFIC_REFERENCE_N` on.
    """
    sizes = sorted(models)
    rates = {n: models[n].rates() for n in sizes}
    far = [n for n in sizes if n >= TRAFFIC_REFERENCE_N]
    growth = (
        max(rates[n].scoped_msgs for n in far) / rates[far[0]].scoped_msgs - 1
        if len(far) > 1
        else math.nan
    )
    every = rates[far[-1]].all_msgs / rates[far[0]].all_msgs if len(far) > 1 else math.nan
    seen = ", ".join(
        f"N={n}: {run.scoped.rx_msgs_per_s.median:.0f} (all tiles "
        f"{run.listen_all.rx_msgs_per_s.median:.0f}"
        f"{'' if run.healthy else ', pipeline behind'})"
        for n, run in sorted(by_n.items())
    )
    model = ", ".join(
        f"N={n}: {rates[n].scoped_msgs:.0f} (all tiles {rates[n].all_msgs:.0f})" for n in sizes
    )
    return Target(
        "inbound traffic per agent does not grow with N (fixed density)",
        not math.isnan(growth) and growth <= TRAFFIC_GROWTH_TOLERANCE,
        f"model (each agent's own core at the converged configuration), median "
        f"msg/s: {model}; from N = {far[0] if far else '-'} to "
        f"{far[-1] if far else '-'} at most {100 * growth:+.0f} % scoped "
        f"(tolerance +{100 * TRAFFIC_GROWTH_TOLERANCE:.0f} %) while every tile "
        f"grows x{every:.1f}. Measured median rx msg/s: {seen}",
    )


def targets(runs: list[RunResult | FailedRun], models: dict[int, TileModel]) -> list[Target]:
    """The four targets, each met or not with its figure."""
    by_n = measured(runs)
    at = by_n.get(TARGET_N)
    if at is None:
        return [
            Target(f"N = {TARGET_N} ran", False, f"no run at N = {TARGET_N}"),
            traffic_target(by_n, models),
        ]
    scoped, every = at.scoped, at.per_agent
    slow = [a.robot for a in every if a.rate_hz < TARGET_RATE_HZ]
    rss = max(a.rss_mb for a in every)
    return [
        Target(
            f"N = {TARGET_N}: every agent >= {TARGET_RATE_HZ:g} Hz",
            not slow,
            f"min {min(a.rate_hz for a in every):.2f} Hz over all {len(every)} agents "
            f"(scoped: median {scoped.rate_hz.median:.2f}, min {scoped.rate_hz.min:.2f}); "
            f"{len(slow)} below",
        ),
        Target(
            f"N = {TARGET_N}: p99 latency <= {TARGET_P99_MS:g} ms",
            scoped.latency_ms.p99 <= TARGET_P99_MS,
            f"p99 {scoped.latency_ms.p99:.1f} ms (p50 {scoped.latency_ms.p50:.1f} ms, "
            f"{scoped.latency_ms.commands} commands of the scoped agents)",
        ),
        Target(
            f"N = {TARGET_N}: RSS <= {TARGET_RSS_MB:g} MB per agent",
            rss <= TARGET_RSS_MB,
            f"max {rss:.1f} MB, median {scoped.rss_mb.median:.1f} MB "
            f"(PSS median {scoped.pss_mb.median:.1f} MB)",
        ),
        traffic_target(by_n, models),
    ]


def demand(
    runs: list[RunResult | FailedRun], models: dict[int, TileModel], control_rate_hz: float
) -> Demand | None:
    """CPU the agents would need at full rate, from a reference run's costs and the model.

    The reference is the smallest healthy run with a replay (else the smallest run with
    one, flagged). Its replay gives the node's Python cost per taken pose sample (decode +
    pose book) and per control tick (decision, publishing, the rest of the tick), in
    thread CPU time. The rest of its replayed agent's measured CPU (measured minus both
    replayed parts: Zenoh's transport filling the rings, the calls that empty them, the
    GIL hand-overs) is charged per pose sample delivered, the agent's own
    ``rx_msgs_per_s_poses`` (taken + superseded): the transport handles every delivered
    sample whether or not a tick takes it.

    At size N an agent, taking at most one sample per tile per tick (one frame kept per
    tile), then needs, in % of one core::

        100 x (taken/s x per-taken + delivered/s x rest + ticks/s x per-tick)

    with delivered/s = the model's median tiles x the camera rate, taken/s = those tiles
    x min(camera rate, control rate) and ticks/s = the control rate. None without a
    replayed run.
    """
    replayed = sorted((r for r in measured(runs).values() if r.replay), key=lambda r: r.n)
    reference = next((r for r in replayed if r.healthy), replayed[0] if replayed else None)
    if reference is None:
        return None
    replay = reference.replay
    agent = reference.per_agent[replay.robot]
    sample_s, tick_s = replay.sample_us / 1e6, replay.tick_ms / 1e3
    python_pct = replay.cpu_pct.taken + replay.cpu_pct.ticks
    rest_s = max(0.0, agent.cpu_pct - python_pct) / 100 / max(agent.rx_msgs_per_s_poses, 1.0)
    per_n = {}
    for n, model in sorted(models.items()):
        delivered = model.rates().scoped_msgs
        taken = delivered * min(1.0, control_rate_hz / model.frames_per_s)
        agent_pct = 100 * (taken * sample_s + delivered * rest_s + control_rate_hz * tick_s)
        per_n[n] = DemandAtN(delivered, taken, agent_pct, n * agent_pct)
    return Demand(
        reference.n,
        reference.healthy,
        replay.robot,
        1e6 * sample_s,
        1e6 * rest_s,
        1e3 * tick_s,
        per_n,
    )


# -- markdown ---------------------------------------------------------------------------------


def _f(value: float | None, digits: int = 1) -> str:
    return (
        "-"
        if value is None or (isinstance(value, float) and math.isnan(value))
        else f"{value:.{digits}f}"
    )


def _threads(threads_pct: dict[str, float]) -> str:
    """Thread groups by CPU, largest first, those of at least 0.05 %."""
    return ", ".join(
        f"{k} {v:.1f}" for k, v in sorted(threads_pct.items(), key=lambda kv: -kv[1]) if v >= 0.05
    )


def _header(report: Report) -> list[str]:
    m, s = report.machine, report.settings
    v = m["versions"]
    nice = (
        (f"; what-if: the agents run at nice +{s.agent_nice} instead of the scenario default")
        if s.agent_nice is not None
        else ""
    )
    if s.router_drop_wait_us is not None:
        nice += (
            f"; what-if: the router drops a sample for a congested subscriber after "
            f"{s.router_drop_wait_us} us (Zenoh default 1000 us)"
        )
    if s.zenoh_runtime is not None:
        half = {
            "even": "the even-numbered agents",
            "odd": "the odd-numbered agents",
            "random": "a seeded random half of the agents",
        }[s.what_if_half]
        nice += (
            f"; what-if: {half} run with `ZENOH_RUNTIME={s.zenoh_runtime}`, the others as they are"
        )
    return [
        "# Swarm benchmark: N agent processes, tracker at 30 Hz",
        "",
        f"Command: `{report.command}`  ",
        f"Date (UTC): {report.date_utc}; commit {report.git['commit']}; uncommitted "
        f"changes: {', '.join(report.git['uncommitted']) or 'none'}  ",
        f"Machine: {m['cpu']}, {m['logical_cpus']} logical CPUs ({m['usable_cpus']} usable), "
        f"{m['memory_gb']:.0f} GB, {m['platform']}, Python {m['python']}, "
        f"eclipse-zenoh {v['eclipse-zenoh']}, numpy {v['numpy']}, scipy {v['scipy']}, "
        f"shapely {v['shapely']}, msgpack {v['msgpack']}  ",
        f"Setup: {s.density_per_m2:g} robots/m^2 (square of area N / density), tiles of "
        f"{s.tile_size_m:g} m, sensor (2, 1, 1, -pi/6), uniform density, single "
        f"integrators, control {s.control_rate_hz:g} Hz, camera {s.frame_rate_hz:g} "
        f"frames/s, noise off; warm-up {s.warmup_s:g} s then a {s.window_s:g} s "
        f"window (wall); {s.listen_all} agents per run listen to every tile{nice}.",
        "",
    ]


def _runs_table(report: Report) -> list[str]:
    lines = [
        "Scoped agents (the system as designed); rate and CPU/RSS/traffic are median / min or "
        "max over agents, latency p50 / p99 over all their commands. CPU is % of one core "
        f"(the machine has {100 * report.machine['usable_cpus']} %); *other CPU* is what "
        "processes outside the run used meanwhile (the machine is shared). Inbound traffic "
        "as the agents counted it: *rx* is every sample Zenoh delivered (pose samples taken "
        "at a tick + those a one-frame ring overwrote first + liveliness), *taken* the pose "
        "samples decoded (at most one per tile per tick):",
        "",
        "| N | region | tiles | rate Hz med / min | latency ms p50 / p99 | CPU % med / max "
        "| RSS MB med / max | PSS MB med | rx msg/s med / max | taken msg/s med "
        "| rx kB/s med / max | all-tiles rx msg/s med | all-tiles rx kB/s med "
        "| all agents CPU % | other CPU % |",
        "|---:|---|---:|---|---|---|---|---:|---|---:|---|---:|---:|---:|---:|",
    ]
    for run in report.runs:
        if isinstance(run, FailedRun):
            lines.append(f"| {run.n} | failed: {run.error} |" + " |" * 13)
            continue
        g, a, side = run.scoped, run.listen_all, run.region_side_m
        lines.append(
            f"| {run.n} | {side:.2f} x {side:.2f} m | {run.tiles} "
            f"| {_f(g.rate_hz.median, 2)} / {_f(g.rate_hz.min, 2)} "
            f"| {_f(g.latency_ms.p50)} / {_f(g.latency_ms.p99)} "
            f"| {_f(g.cpu_pct.median)} / {_f(g.cpu_pct.max)} "
            f"| {_f(g.rss_mb.median)} / {_f(g.rss_mb.max)} "
            f"| {_f(g.pss_mb.median)} "
            f"| {_f(g.rx_msgs_per_s.median, 0)} / {_f(g.rx_msgs_per_s.max, 0)} "
            f"| {_f(g.rx_msgs_per_s_taken.median, 0)} "
            f"| {_f(g.rx_bytes_per_s.median / 1e3)} / {_f(g.rx_bytes_per_s.max / 1e3)} "
            f"| {_f(a.rx_msgs_per_s.median, 0)} | {_f(a.rx_bytes_per_s.median / 1e3)} "
            f"| {_f(run.agent_cpu_total_pct, 0)} | {_f(run.foreign_cpu_pct, 0)} |"
        )
    lines += [
        "",
        "The all-tiles agents (`listen_all_tiles = true`) of the same runs:",
        "",
        "| N | agents | rate Hz med / min | latency ms p50 / p99 | CPU % med | "
        "rx msg/s med | taken msg/s med | rx kB/s med |",
        "|---:|---:|---|---|---:|---:|---:|---:|",
    ]
    for run in measured(report.runs).values():
        a = run.listen_all
        if a.agents:
            lines.append(
                f"| {run.n} | {a.agents} "
                f"| {_f(a.rate_hz.median, 2)} / {_f(a.rate_hz.min, 2)} "
                f"| {_f(a.latency_ms.p50)} / {_f(a.latency_ms.p99)} "
                f"| {_f(a.cpu_pct.median)} | {_f(a.rx_msgs_per_s.median, 0)} "
                f"| {_f(a.rx_msgs_per_s_taken.median, 0)} "
                f"| {_f(a.rx_bytes_per_s.median / 1e3)} |"
            )
    return lines


def _models_table(report: Report) -> list[str]:
    by_n = measured(report.runs)
    lines = [
        "",
        "Inbound pose traffic delivered per agent: the model (each agent's own "
        "core asked which tiles it needs at the converged configuration, times the "
        "camera rate; no processes) beside what the agents counted in the runs (rx: "
        "every sample delivered):",
        "",
        "| N | tiles | scoped tiles med / max | scoped msg/s | scoped kB/s "
        "| every tile msg/s | every tile kB/s | measured scoped rx msg/s "
        "| measured all-tiles rx msg/s |",
        "|---:|---:|---|---:|---:|---:|---:|---:|---:|",
    ]
    for model in report.models:
        rates, run = model.rates(), by_n.get(model.n)
        if run is None:
            seen = "| - | - |"
        else:
            behind = "" if run.healthy else " (behind)"
            seen = (
                f"| {_f(run.scoped.rx_msgs_per_s.median, 0)}{behind} "
                f"| {_f(run.listen_all.rx_msgs_per_s.median, 0)}{behind} |"
            )
        lines.append(
            f"| {model.n} | {model.tiles} | {np.median(model.scoped_tiles):g} / "
            f"{max(model.scoped_tiles)} | {rates.scoped_msgs:.0f} "
            f"| {rates.scoped_bytes / 1e3:.1f} | {rates.all_msgs:.0f} "
            f"| {rates.all_bytes / 1e3:.1f} {seen}"
        )
    return lines


def _others_table(report: Report) -> list[str]:
    lines = [
        "",
        "Other processes (CPU % of one core over the window / RSS MB), tracker "
        "stream as received, where a scoped agent's CPU goes (median % by thread):",
        "",
        "| N | world | tracker | recorder | launcher | bench + router | frames/s "
        "| sim s per wall s | startup s | machine busy before % | agent threads % |",
        "|---:|---|---|---|---|---|---:|---:|---:|---:|---|",
    ]
    for run in measured(report.runs).values():
        cells = " | ".join(
            f"{_f(run.others[k].cpu_pct, 0)} / {_f(run.others[k].rss_mb, 0)}"
            for k in ("world", "tracker", "recorder", "launcher", "bench")
        )
        stream = run.tracker_stream
        lines.append(
            f"| {run.n} | {cells} | {_f(stream.frames_per_s)} "
            f"| {_f(stream.sim_per_wall, 3)} | {_f(run.startup_s)} "
            f"| {_f(run.busy_before_pct, 0)} | {_threads(run.scoped.threads_pct)} |"
        )
    return lines


def _median(values) -> float:
    data = [v for v in values if not math.isnan(v)]
    return float(np.median(data)) if data else math.nan


def _runtime_table(report: Report) -> list[str]:
    """``--what-if-zenoh-runtime``: the what-if and as-is scoped agents side by side.

    The scoped agents of each run's what-if half (:func:`~.scenario.what_if_robots`) beside
    the others, and the difference of their medians.
    """
    spec = report.settings.zenoh_runtime
    runs = [r for r in measured(report.runs).values() if "runtime_what_if" in r.groups]
    if spec is None or not runs:
        return []
    lines = [
        "",
        f"What-if `ZENOH_RUNTIME={spec}` ({report.settings.what_if_half} half of "
        "the scoped agents) beside the others as they are, in the same run: medians "
        "over the agents of "
        "each half (rate also min; latency p50 / p99 over all their commands); CPU "
        "per tick is an agent's CPU over its control rate; Zenoh threads: its CPU "
        "outside the main thread; threads at the window's end; rx: every sample Zenoh "
        "delivered to it; tokens lost: liveliness tokens that vanished before the "
        "window's end:",
        "",
        "| N | half | agents | rate Hz med / min | latency ms p50 / p99 "
        "| CPU % | CPU ms per tick | CPU % by thread | Zenoh threads CPU % | RSS MB "
        "| PSS MB | threads | rx msg/s | tokens lost |",
        "|---:|---|---:|---|---|---:|---:|---|---:|---:|---:|---:|---:|---:|",
    ]
    for run in runs:
        medians = {}
        for label, name in (("runtime_what_if", "what-if"), ("runtime_as_is", "as is")):
            g = run.groups[label]
            members = [
                a
                for a in run.per_agent
                if not a.listen_all and a.what_if == (label == "runtime_what_if")
            ]
            m = medians[label] = {
                "cpu": g.cpu_pct.median,
                "tick": _median([10 * a.cpu_pct / a.rate_hz for a in members if a.rate_hz > 0]),
                "zenoh": _median([a.cpu_pct - a.threads_pct.get("main", 0.0) for a in members]),
                "rss": g.rss_mb.median,
                "pss": g.pss_mb.median,
                "threads": _median([float(a.threads) for a in members if a.threads]),
            }
            lines.append(
                f"| {run.n} | {name} | {g.agents} | {_f(g.rate_hz.median, 2)} / "
                f"{_f(g.rate_hz.min, 2)} | {_f(g.latency_ms.p50)} / {_f(g.latency_ms.p99)} "
                f"| {_f(m['cpu'], 2)} | {_f(m['tick'], 3)} | {_threads(g.threads_pct)} "
                f"| {_f(m['zenoh'], 2)} | {_f(m['rss'])} | {_f(m['pss'])} | {_f(m['threads'], 0)} "
                f"| {_f(g.rx_msgs_per_s.median, 0)} | {sum(a.tokens_lost for a in members)} |"
            )
        a, b = medians["runtime_what_if"], medians["runtime_as_is"]
        lines.append(
            f"| {run.n} | difference | | | | {a['cpu'] - b['cpu']:+.2f} "
            f"| {a['tick'] - b['tick']:+.3f} | | {a['zenoh'] - b['zenoh']:+.2f} "
            f"| {a['rss'] - b['rss']:+.1f} "
            f"| {a['pss'] - b['pss']:+.1f} | {a['threads'] - b['threads']:+.0f} "
            "| | |"
        )
    return lines


def _replays(report: Report) -> list[str]:
    lines = []
    for run in measured(report.runs).values():
        replay = run.replay
        if replay is None:
            continue
        agent = run.per_agent[replay.robot]
        lines += [
            "",
            f"Where the time of a scoped agent goes at N = {run.n} (robot "
            f"{replay.robot}, the median CPU): its measured CPU {agent.cpu_pct:.1f} % "
            f"(by thread: {_threads(agent.threads_pct)}). Its own node (`AgentNode`) "
            f"replayed in-process on a fake session (no Zenoh) on the "
            f"{replay.delivered_per_s:.0f} pose samples/s delivered to the tiles it "
            f"subscribed to, each tick taking what its rings kept (the newest per tile; "
            f"{replay.superseded_per_s:.0f}/s superseded unseen): "
            f"{replay.taken_per_s:.0f} taken/s x ({replay.decode_us:.0f} us decode + "
            f"{replay.book_us:.0f} us pose book) = {replay.cpu_pct.taken:.1f} %, and "
            f"{replay.ticks_per_s:.1f} ticks/s x ({replay.decide_ms:.2f} ms decision + "
            f"{replay.publish_ms:.2f} ms publishing the command, and the status "
            f"{replay.statuses_per_s:.1f} times/s, + {replay.other_ms:.2f} ms the rest of "
            f"the tick) = {replay.cpu_pct.ticks:.1f} %. Largest own time under cProfile "
            "(during the ticks):",
            "",
            "| function | own time % | calls |",
            "|---|---:|---:|",
        ]
        lines += [
            f"| `{row.function}` | {row.own_pct:.1f} | {row.calls} |"
            for row in replay.top_own_time[:10]
        ]
    return lines


def _demand_table(report: Report) -> list[str]:
    estimate, s = report.demand, report.settings
    if estimate is None:
        return []
    cores = 100 * report.machine["usable_cpus"]
    lines = [
        "",
        f"CPU the agents need at full rate (estimate): from the "
        f"{'healthy' if estimate.reference_healthy else '(behind!)'} N = "
        f"{estimate.reference_n} run, a pose sample taken costs an agent "
        f"{estimate.sample_us:.0f} us of Python (decode + pose book, replayed), a "
        f"pose sample delivered {estimate.rest_us:.0f} us of the rest of its measured "
        f"CPU (Zenoh transport and rings, GIL), a control tick "
        f"{estimate.tick_ms:.2f} ms; with the model's tiles x {s.frame_rate_hz:g} "
        f"frames/s delivered, tiles x {min(s.frame_rate_hz, s.control_rate_hz):g}/s "
        f"taken (one per tile per tick at most) and {s.control_rate_hz:g} ticks/s:",
        "",
        "| N | delivered/s per agent | taken/s per agent | CPU % per agent "
        "| all agents CPU % | x the machine |",
        "|---:|---:|---:|---:|---:|---:|",
    ]
    lines += [
        f"| {n} | {e.delivered_per_s:.0f} | {e.taken_per_s:.0f} | {e.agent_pct:.1f} "
        f"| {e.agents_pct:.0f} | {e.agents_pct / cores:.1f} |"
        for n, e in sorted(estimate.per_n.items())
    ]
    return lines


def format_report(report: Report) -> str:
    """Markdown: machine, settings, the tables, where the time goes, targets."""
    lines = [
        *_header(report),
        *_runs_table(report),
        *_models_table(report),
        *_others_table(report),
        *_runtime_table(report),
        *_replays(report),
        *_demand_table(report),
        "",
        "Targets:",
        "",
    ]
    lines += [
        f"- **{'Met' if t.met else 'Missed'}**: {t.target}: {t.detail}" for t in report.targets
    ]
    return "\n".join(lines) + "\n"
