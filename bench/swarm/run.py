"""One run of N robots: the router, the launcher in a child process, the window measured.

The benchmark process hosts the Zenoh router itself (a router-mode session on a free
loopback port, as the launcher would; or ``anicov router`` in a process of its own) and
runs the launcher in a child process pointed at it (``connect``): exactly ``anicov run``
(:class:`deploy.launcher.Launcher`: recorder, N agents, tracker, world, each its own OS
process), except that a few agents listen to every tile and the report is not built unless
asked. The measuring process holds nothing but the router and the subscribers of its
:class:`~bench.swarm.capture.Capture`.
"""

from __future__ import annotations

import contextlib
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from deploy.graph import agent_name, robot_of
from deploy.router import free_loopback_port
from deploy.waiting import wait_for

from ..common import ROOT
from . import procfs
from .capture import Capture, agent_figures, tracker_figures
from .model import model_of
from .replay import profile_agent, replay_agent, save_window
from .report import OTHERS, AgentResult, Group, ProcessFigures, RunResult, percentile
from .scenario import RunSettings, region_side_m, scenario_of, tiles_of, what_if_robots

ENTRY = ROOT / "bench" / "bench_swarm.py"  # the child runs it with --child-run
STOP_GRACE_S = 10.0  # wall seconds the run may take to end by itself after the window
#: Wall seconds beyond the scenario's start-up timeout to wait for the first pose frame.
FIRST_POSE_SLACK_S = 30.0
#: ``--what-if-zenoh-runtime``: the launcher child gets ``PYTHONPATH`` with this
#: ``sitecustomize.py`` (so every process it starts runs it first), the spec in
#: ``ANICOV_BENCH_ZENOH_RUNTIME`` and the robots of the what-if half in
#: ``ANICOV_BENCH_ZENOH_RUNTIME_ROBOTS``; the agent of such a robot puts the spec in its
#: ``ZENOH_RUNTIME`` before anything opens a session (Zenoh reads the variable once, when
#: its first runtime pool starts).
SITECUSTOMIZE = '''\
"""bench/bench_swarm.py --what-if-zenoh-runtime: ZENOH_RUNTIME of half the agents."""
import os

_spec = os.environ.get("ANICOV_BENCH_ZENOH_RUNTIME")
if _spec is not None:
    with open("/proc/self/cmdline", "rb") as _cmdline:
        _args = _cmdline.read().decode(errors="replace").split(chr(0))
    _robots = os.environ.get("ANICOV_BENCH_ZENOH_RUNTIME_ROBOTS", "").split(",")
    if ("agents" in [b for a, b in zip(_args, _args[1:]) if a == "-m"] and "--id" in _args
            and _args[_args.index("--id") + 1] in _robots):
        os.environ["ZENOH_RUNTIME"] = _spec
'''


def launch_child(
    folder: Path,
    endpoint: str,
    listen_all: list[int],
    with_report: bool,
    view_port: int | None = None,
) -> int:
    """The launcher half (runs in the child process): configs, then ``Launcher.execute``.

    Exactly ``anicov run SCENARIO --out FOLDER --connect ENDPOINT --no-progress``, except
    that agents ``listen_all`` get ``listen_all_tiles = true`` in their config and, unless
    ``with_report``, the report is not built at the end: its figures are not needed here,
    and building them from the recording takes up to a minute of CPU that the next run
    would compete with (``anicov report FOLDER`` builds them later from ``run.mcap``).
    ``view_port``: also the live view, as ``anicov run --view --view-port PORT``.
    """
    import logging

    from anicov.runtime import LOG_FORMAT
    from deploy.graph import build
    from deploy.launcher import Launcher
    from deploy.progress import Progress
    from deploy.run_folder import RunFolder
    from deploy.scenario import load_scenario

    try:  # die with the benchmark: SIGINT, so the launcher still stops its children
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGINT))
    except (AttributeError, OSError):
        pass
    scenario = load_scenario(folder / "bench-scenario.toml")
    run = RunFolder(folder)
    graph = build(
        scenario,
        scenario.swarm,
        {agent_name(robot): {"listen_all_tiles": True} for robot in listen_all},
    )
    run.write_configs(scenario, graph)
    logging.basicConfig(level="INFO", format=LOG_FORMAT, filename=str(run.log("launcher")))
    with run.log("progress").open("w", encoding="utf-8") as stream:
        return Launcher(
            scenario,
            graph,
            run,
            [endpoint],
            Progress(stream, False),
            view_port=view_port,
            report=with_report,
        ).execute()


def open_bench_router(drop_wait_us: int | None):
    """The run's router in this process, on a free loopback port, as the launcher opens it.

    With ``drop_wait_us``, its congestion-control wait before dropping a sample for a
    subscriber whose queue is full is that many microseconds (Zenoh's default: 1000).
    """
    import zenoh

    from anicov.wire.session import router_config
    from deploy.router import free_loopback_endpoint, open_router

    if drop_wait_us is None:
        return open_router()
    endpoint = free_loopback_endpoint()
    config = router_config([endpoint])
    config.insert_json5(
        "transport/link/tx/queue/congestion_control/drop/wait_before_drop", str(int(drop_wait_us))
    )
    return zenoh.open(config), [endpoint]


class RouterProcess:
    """``anicov router`` in a process of its own, and a client session of this process.

    The router runs on a free loopback port (what ``anicov run --connect`` uses); the
    client session is connected to it.
    """

    def __init__(self, log_path: Path) -> None:
        import zenoh

        from anicov.wire.session import make_config
        from deploy.router import free_loopback_endpoint

        self.endpoint = free_loopback_endpoint()
        self._log = log_path.open("w", encoding="utf-8")
        self.process = subprocess.Popen(
            [sys.executable, "-m", "deploy.cli", "router", "--listen", self.endpoint],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=self._log,
            text=True,
            cwd=ROOT,
        )
        line = self.process.stdout.readline()  # "router listening on ..." once bound
        if "router listening on" not in line:
            self.close()
            raise RuntimeError(f"anicov router did not start (said {line!r}); see {log_path}")
        self.session = zenoh.open(make_config("client", connect=[self.endpoint]))

    def close(self) -> None:
        """Close the session, then stop the router (SIGINT, as its Ctrl-C)."""
        session = getattr(self, "session", None)
        if session is not None:
            session.close()
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self._log.close()


def run_once(n: int, settings: RunSettings, folder: Path, log) -> RunResult:
    """One swarm of ``n`` robots: launch, warm up, measure, stop; its figures."""
    swarm = f"bench-{n}-{os.getpid()}"
    text = scenario_of(n, settings, swarm)
    model = model_of(n, settings)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "bench-scenario.toml").write_text(text, encoding="utf-8")
    listen_all = list(range(min(settings.listen_all, n)))
    what_if = what_if_robots(n, settings) if settings.zenoh_runtime is not None else []
    quiet_wait_s = time.monotonic()
    busy_before_pct = procfs.wait_for_quiet(settings.quiet_busy_pct, settings.quiet_timeout_s)
    quiet_wait_s = time.monotonic() - quiet_wait_s
    load_before = list(os.getloadavg())
    capture = Capture()
    router = None
    if settings.router == "process":
        router = RouterProcess(folder / "router.log")
        session, endpoints = router.session, [router.endpoint]
    else:
        session, endpoints = open_bench_router(settings.router_drop_wait_us)
    with contextlib.ExitStack() as stack:
        stack.callback(router.close if router is not None else session.close)
        subscriptions = capture.subscribe(session, swarm)
        view_flags = []
        if settings.view:  # the live view, watched by a Foxglove client of every channel
            from bench.bench_view import ViewClient

            view_port = free_loopback_port()
            view_flags = ["--child-view-port", str(view_port)]
            stack.callback(ViewClient(f"ws://127.0.0.1:{view_port}").stop)
        env = None
        if settings.zenoh_runtime is not None:  # half the agents' runtime (SITECUSTOMIZE)
            site = folder / "site"
            site.mkdir(exist_ok=True)
            (site / "sitecustomize.py").write_text(SITECUSTOMIZE, encoding="utf-8")
            env = {
                **os.environ,
                "ANICOV_BENCH_ZENOH_RUNTIME": settings.zenoh_runtime,
                "ANICOV_BENCH_ZENOH_RUNTIME_ROBOTS": ",".join(map(str, what_if)),
                "PYTHONPATH": os.pathsep.join(
                    [str(site), str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]
                ),
            }
        launched_s = time.monotonic()
        with (folder / "child.log").open("wb") as child_log:
            child = subprocess.Popen(
                [
                    sys.executable,
                    str(ENTRY),
                    "--child-run",
                    str(folder),
                    "--child-connect",
                    endpoints[0],
                    "--child-listen-all",
                    ",".join(map(str, listen_all)),
                    *(["--child-report"] if settings.report else []),
                    *view_flags,
                ],
                stdin=subprocess.DEVNULL,
                stdout=child_log,
                stderr=subprocess.STDOUT,
                cwd=ROOT,
                env=env,
            )
        try:
            wait_for(
                lambda: capture.first_pose_s is not None,
                settings.startup_timeout_s + FIRST_POSE_SLACK_S,
                f"the first pose frame of N = {n} (see {folder})",
                abort=lambda: (
                    child.poll() is not None and f"the launcher exited with {child.poll()}"
                ),
            )
            startup_s = capture.first_pose_s - launched_s
            log(
                f"  N = {n}: world started {startup_s:.1f} s after launch; warm-up "
                f"{settings.warmup_s:g} s, window {settings.window_s:g} s"
            )
            start_s = capture.first_pose_s + settings.warmup_s
            time.sleep(max(0.0, start_s - time.monotonic()))  # the warm-up
            pids = procfs.find_processes(folder)
            pids["bench"] = os.getpid()
            if router is not None:
                pids["router"] = router.process.pid
            machine_before = procfs.machine_cpu()
            cpu_before = procfs.cpu_snapshot(pids)
            end_s = start_s + settings.window_s
            time.sleep(max(0.0, end_s - time.monotonic()))  # the window
            cpu_after = procfs.cpu_snapshot(pids)
            machine_after = procfs.machine_cpu()
            memory = procfs.memory_snapshot(pids)
            load_window = list(os.getloadavg())
            try:  # the run ends 2 simulated seconds later, unless the world fell behind
                # (then its report, which takes minutes at N = 100, must not be interrupted)
                code = child.wait(
                    timeout=settings.startup_timeout_s if settings.report else STOP_GRACE_S
                )
            except subprocess.TimeoutExpired:
                child.send_signal(signal.SIGINT)  # the launcher's Ctrl-C: a graceful stop
                code = child.wait(timeout=settings.startup_timeout_s)
        except BaseException:
            if child.poll() is None:
                child.send_signal(signal.SIGINT)
                child.wait(timeout=60)
            raise
        finally:
            for subscription in subscriptions:
                subscription.undeclare()
    total_s = time.monotonic() - launched_s
    cpu = procfs.cpu_percent(cpu_before, cpu_after)
    busy_pct = procfs.busy_pct(machine_before, machine_after)
    ours_pct = sum(c.cpu_pct for c in cpu.values())
    seen = agent_figures(capture, start_s, end_s)
    per_agent = [
        agent_result(
            robot,
            robot in listen_all,
            seen.get(robot),
            cpu.get(agent_name(robot)),
            memory.get(agent_name(robot)),
        )
        for robot in range(n)
    ]
    for t, robot in capture.tokens_lost:
        if t < end_s and 0 <= robot < n:
            per_agent[robot].tokens_lost += 1
    for robot in what_if:
        per_agent[robot].what_if = True
    halves = []
    if settings.zenoh_runtime is not None:  # the what-if's two halves of the scoped agents
        halves = [
            (label, [a for a in per_agent if not a.listen_all and a.what_if == chosen])
            for label, chosen in (("runtime_what_if", True), ("runtime_as_is", False))
        ]
    groups = {}
    for label, members in (
        ("scoped", [a for a in per_agent if not a.listen_all]),
        ("listen_all", [a for a in per_agent if a.listen_all]),
        *halves,
    ):
        latencies = [x for a in members if a.robot in seen for x in seen[a.robot].latency_ms]
        groups[label] = Group.of(members, latencies)
    stream = tracker_figures(capture, start_s, end_s)
    return RunResult(
        n=n,
        region_side_m=region_side_m(n, settings.density_per_m2),
        tiles=tiles_of(n, settings),
        listen_all_robots=listen_all,
        exit_code=code,
        startup_s=startup_s,
        total_wall_s=total_s,
        busy_before_pct=busy_before_pct,
        quiet_wait_s=quiet_wait_s,
        load_average_before=load_before,
        load_average_window_end=load_window,
        machine_busy_pct=busy_pct,
        run_cpu_pct=ours_pct,
        foreign_cpu_pct=busy_pct - ours_pct,
        agents_found=sum(robot_of(name) is not None for name in pids),
        agent_cpu_total_pct=sum(a.cpu_pct for a in per_agent if not math.isnan(a.cpu_pct)),
        tracker_stream=stream,
        unmatched_commands=sum(a.unmatched_commands for a in per_agent),
        healthy=stream.healthy(settings.frame_rate_hz),
        model=model,
        groups=groups,
        others={
            name: ProcessFigures(
                cpu[name].cpu_pct if name in cpu else math.nan,
                memory[name].rss_mb if name in memory else math.nan,
            )
            for name in OTHERS
        },
        replay=replay_of(n, settings, folder, capture.inbound_within(start_s, end_s), per_agent)
        if n in settings.profile_sizes
        else None,
        per_agent=per_agent,
    )


def agent_result(
    robot: int, listen_all: bool, seen, cpu: procfs.CpuUse | None, memory: procfs.Memory | None
) -> AgentResult:
    """One agent's figures: what the capture saw of it, its CPU and memory.

    ``seen``: its :class:`~bench.swarm.capture.AgentSeen`, None if the capture has nothing
    of it; ``cpu`` and ``memory``: None if ``/proc`` had nothing.
    """
    from .capture import AgentSeen

    seen = seen or AgentSeen()
    cpu = cpu or procfs.CpuUse(math.nan)
    memory = memory or procfs.Memory()
    return AgentResult(
        robot=robot,
        listen_all=listen_all,
        rate_hz=seen.rate_hz,
        commands=seen.commands,
        unmatched_commands=seen.unmatched,
        latency_p50_ms=percentile(seen.latency_ms, 50),
        latency_p99_ms=percentile(seen.latency_ms, 99),
        cpu_pct=cpu.cpu_pct,
        threads_pct=cpu.threads_pct,
        rss_mb=memory.rss_mb,
        peak_rss_mb=memory.peak_rss_mb,
        anon_mb=memory.anon_mb,
        pss_mb=memory.pss_mb,
        rx_msgs_per_s=seen.rx_msgs_per_s,
        rx_msgs_per_s_poses=seen.rx_msgs_per_s_poses,
        rx_msgs_per_s_taken=seen.rx_msgs_per_s_taken,
        rx_bytes_per_s=seen.rx_bytes_per_s,
        rx_bytes_per_s_poses=seen.rx_bytes_per_s_poses,
        rx_bytes_per_s_taken=seen.rx_bytes_per_s_taken,
        threads=memory.threads,
    )


def replay_of(
    n: int, settings: RunSettings, folder: Path, window: list, per_agent: list[AgentResult]
):
    """The scoped agent of median CPU, its node replayed and profiled.

    The agent of median CPU shows what one typical agent spends its time on; its node is
    replayed on the window's pose (and sensor) samples, which are kept in ``folder``
    (:func:`~bench.swarm.replay.save_window`: ``bench/bench_tick.py`` replays them again).
    """
    from dataclasses import replace

    from deploy.scenario import parse_scenario

    scoped = sorted((a.cpu_pct, a.robot) for a in per_agent if not a.listen_all)
    if not scoped or not window:
        return None
    robot = scoped[len(scoped) // 2][1]
    config = folder / "config" / f"{agent_name(robot)}.json"
    sensors = parse_scenario((folder / "bench-scenario.toml").read_text()).sensors
    save_window(folder, robot, n, window, sensors)
    return replace(
        replay_agent(config, window, n, sensors),
        robot=robot,
        top_own_time=profile_agent(config, window, n, sensors),
    )
