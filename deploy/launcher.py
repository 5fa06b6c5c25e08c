"""``anicov run SCENARIO``: launch a swarm as processes, watch it, break it, report it.

1. The scenario is validated and the run folder written: ``scenario.toml``, one JSON
   config per process in ``config/``, one log per process in ``logs/``.
2. The Zenoh network: by default a router-mode session inside this process, listening on
   a free ``tcp/127.0.0.1`` port; every child connects to it as a client with that
   explicit endpoint (no multicast). ``--connect ENDPOINT`` uses an existing router.
   With ``[security] enabled = true`` the router admits only the run's processes: each
   gets its own user and password (``--config security/<name>.json5``) and the router
   applies the access control of :mod:`deploy.security` (fresh credentials in the run
   folder's ``security/``, or ``--credentials DIR`` for an existing router).
3. Start order, each step waited for with a deadline: the recorder (its ready line),
   the agents (every liveliness token), the tracker (its ready line), the world (its
   first status). Starting the world last is the start gate: simulated time 0 is when
   every agent is already listening, so no robot gets a head start.
4. Watch: live progress, the scheduled events (:mod:`deploy.schedule`), each announced
   on ``anicov/{swarm}/event`` so it is recorded; a process that exits by itself is
   respawned if its table says ``respawn = true`` (the ros2-launch habit, at most
   :data:`MAX_RESPAWNS` times); stop at ``run.max_time_s``, at convergence
   (``run.stop_when_converged``), on Ctrl-C, or when the world, tracker or recorder dies.
5. Stop (:mod:`deploy.supervisor`): agents, then tracker and world, each SIGINT ->
   SIGTERM -> SIGKILL; the ``run_end`` event carries the exit codes and tells the
   recorder to close ``run.mcap``; then the report is built from it (:mod:`deploy.report`).
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import os
import sys
import time
from pathlib import Path

import zenoh

from anicov.fields import PROSE as check
from anicov.fields import InputError
from anicov.wire.runtime import LOG_FORMAT, add_logging_argument, stop_on_signals
from anicov.wire.session import make_config
from deploy import report, security
from deploy.feed import LiveFeed
from deploy.monitor import ConvergedHold, SimClock, SwarmView
from deploy.progress import AnnounceHandler, Progress, Snapshot
from deploy.recorder import RUN_END_EVENT
from deploy.router import open_router
from deploy.run_folder import RunFolder, agent_name, default_out
from deploy.scenario import Scenario, load_scenario
from deploy.schedule import Action, Schedule
from deploy.supervisor import ProcessSpec, Supervisor, wait_until

log = logging.getLogger("anicov.run")
EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130
WATCH_PERIOD_S = 0.05
MAX_RESPAWNS = 3  # per process, so a crash loop ends
ESSENTIAL = ("recorder", "tracker", "world")


class StartupError(RuntimeError):
    """A process did not come up in time, or died while starting."""


class Launcher:
    """One run: its processes, its view of the swarm, its schedule.

    Parameters
    ----------
    scenario : Scenario
    folder : RunFolder
    swarm : str
        Swarm name of every key of the run.
    connect : list of str
        Existing router endpoints; empty to host the router in this process.
    progress : Progress
    credentials : SecurityFiles, optional
        A secured run's router config and per-process client configs.
    """

    def __init__(self, scenario: Scenario, folder: RunFolder, swarm: str, connect: list[str],
                 progress: Progress, credentials: security.SecurityFiles | None = None) -> None:
        self.scenario = scenario
        self.folder = folder
        self.swarm = swarm
        self.connect = connect
        self.progress = progress
        self.credentials = credentials
        self.supervisor = Supervisor(scenario.run.stop_timeout_s)
        self.view = SwarmView()
        self.clock = SimClock(scenario.run.time_scale)
        self.hold = ConvergedHold()
        self.schedule = Schedule(scenario.events)
        self._killed: set[str] = set()
        self._stopped: set[str] = set()
        self._reported: set[str] = set()
        self._endpoints: list[str] = []
        self.feed: LiveFeed | None = None

    # -- zenoh ---------------------------------------------------------------------------

    def _open_network(self) -> zenoh.Session:
        secured = self.credentials
        if self.connect:
            self._endpoints = list(self.connect)
            return zenoh.open(make_config("client", connect=self.connect,
                                          config_file=secured.client("launcher") if secured
                                          else None))
        # the router's own session is not subject to its access control
        session, self._endpoints = open_router(config_file=secured.router if secured else None)
        return session

    # -- processes -----------------------------------------------------------------------

    def _zenoh_flags(self, name: str) -> list[str]:
        flags = ["--mode", "client", "--swarm", self.swarm]
        for endpoint in self._endpoints:
            flags += ["--connect", endpoint]
        if self.credentials:
            flags += ["--config", str(self.credentials.client(name))]
        return flags

    def spec(self, name: str) -> ProcessSpec:
        """How to start process ``name`` (``recorder``, ``world``, ``tracker``, ``agent-I``)."""
        python, folder = sys.executable, self.folder
        if name == "recorder":
            argv = [python, "-m", "deploy.recorder", "--out", str(folder.mcap),
                    "--scenario", str(folder.scenario)]
            ready = r"recording anicov/"
        elif name == "world":
            argv = [python, "-m", "sim_world", "--world-config", str(folder.config(name))]
            ready = None
        elif name == "tracker":
            argv = [python, "-m", "tracker", "--tracker-config", str(folder.config(name))]
            ready = r"tracker '[^']+': "
        else:
            robot = int(name.removeprefix("agent-"))
            argv = [python, "-m", "agents", "--id", str(robot),
                    "--agent-config", str(folder.config(name))]
            return ProcessSpec(name, (*argv, *self._zenoh_flags(name)), folder.log(name),
                               nice=self.scenario.run.agent_nice)
        return ProcessSpec(name, (*argv, *self._zenoh_flags(name)), folder.log(name), ready)

    def _wait(self, what: str, predicate, names: list[str], interrupt) -> None:
        def give_up() -> str | None:
            if interrupt.is_set():
                return "interrupted"
            dead = [n for n in names if self.supervisor.children[n].exit_code is not None]
            return f"{dead[0]} exited with code {self.supervisor.children[dead[0]].exit_code}" \
                f" while starting (see {self.folder.log(dead[0])})" if dead else None

        def ready() -> bool:
            self.feed.drain()
            return predicate()

        try:
            ok = wait_until(ready, self.scenario.run.startup_timeout_s, give_up)
        except RuntimeError as exc:
            raise StartupError(str(exc)) from None
        if not ok:
            raise StartupError(f"{what} not ready within {self.scenario.run.startup_timeout_s:g}"
                               f" s (see the logs in {self.folder.root / 'logs'})")

    def start_all(self, interrupt) -> None:
        """Recorder, agents, tracker, world, each waited for (raises :class:`StartupError`)."""
        recorder = self.supervisor.start(self.spec("recorder"))
        self._wait("the recorder", recorder.is_ready, ["recorder"], interrupt)
        agents = [agent_name(r) for r in range(self.scenario.n)]
        for name in agents:
            self.supervisor.start(self.spec(name))
        self._wait(f"{len(agents)} agents",
                   lambda: len(self.view.alive) == self.scenario.n, agents, interrupt)
        tracker = self.supervisor.start(self.spec("tracker"))
        self._wait("the tracker", tracker.is_ready, ["tracker"], interrupt)
        self.supervisor.start(self.spec("world"))
        self._wait("the world and the first camera frame",
                   lambda: self.feed.world_seen and self.feed.poses_seen, ["world", "tracker"],
                   interrupt)

    def _resolve(self, robot: int | str | None) -> int | None:
        """A robot id, or the alive robot picked by a selector (``"bottom"``...)."""
        if not isinstance(robot, str):
            return robot
        positions = self.view.positions_m()
        if not positions:
            return None
        axis, sign = {"bottom": (1, 1), "top": (1, -1), "left": (0, 1), "right": (0, -1)}[robot]
        return min(positions, key=lambda r: sign * positions[r][axis])

    def apply(self, action: Action) -> None:
        """Do one scheduled action and announce it."""
        robot = self._resolve(action.robot)
        detail: dict = {"trigger": action.trigger}
        if action.action in ("kill", "restart") and robot is None:
            self.progress.announce(f"event {action.action}: no alive robot matches "
                                   f"{action.robot!r}; skipped")
            return
        sim_s = self.clock.now(time.monotonic())
        if action.action == "kill":
            name = agent_name(robot)
            child = self.supervisor.children[name]
            detail["pid"] = child.pid
            self._killed.add(name)
            self.view.on_liveliness(robot, False)
            detail["exit_code"] = self.supervisor.kill(name)
        elif action.action == "restart":
            self._killed.discard(agent_name(robot))
            self._reported.discard(agent_name(robot))
            detail["pid"] = self.supervisor.start(self.spec(agent_name(robot))).pid
        elif action.action == "stop_tracker":
            # announced when the camera goes dark, not after the tracker's graceful exit
            self._stopped.add("tracker")
            detail["pid"] = self.supervisor.children["tracker"].pid
            self.feed.publish(action.action, robot, **detail)
            code = self.supervisor.stop(["tracker"])["tracker"]
            log.info("tracker (pid %d) stopped with exit code %d", detail["pid"], code)
        else:
            self._stopped.discard("tracker")
            detail["pid"] = self.supervisor.start(self.spec("tracker")).pid
        if action.action != "stop_tracker":
            self.feed.publish(action.action, robot, **detail)
        self.schedule.undo_later(action, robot, sim_s)
        self.view.mark(time.monotonic())
        self.hold.reset()
        who = "" if robot is None else f" robot {robot}"
        self.progress.announce(f"t {sim_s:7.2f} s: {action.action}{who} ({action.trigger})")

    def _respawns(self, name: str) -> bool:
        """Whether ``name`` is declared ``respawn`` and has respawns left."""
        declared = self.scenario.camera.respawn if name == "tracker" \
            else name.startswith("agent-") and self.scenario.agent.respawn
        return declared and self.supervisor.starts[name] <= MAX_RESPAWNS

    def _unexpected_exit(self) -> str | None:
        """Respawn or report what exited by itself; a stop reason if it was essential."""
        for name, code in self.supervisor.exited().items():
            if name in self._killed or name in self._stopped or name in self._reported:
                continue
            robot = int(name.removeprefix("agent-")) if name.startswith("agent-") else None
            if self._respawns(name):
                pid = self.supervisor.start(self.spec(name)).pid
                self.feed.publish("respawn", robot, process=name, exit_code=code, pid=pid)
                self.progress.announce(f"{name} exited with code {code}; respawned")
                continue
            if name in ESSENTIAL:
                return f"{name} exited with code {code} (see {self.folder.log(name)})"
            self._reported.add(name)  # once; the survivors carry on
            self.feed.publish("exit", robot, exit_code=code)
            self.progress.announce(f"{name} exited by itself with code {code}")
        return None

    def watch(self, interrupt) -> str:
        """Run the schedule and the progress line until a stop condition; returns why."""
        run = self.scenario.run
        while True:
            self.feed.drain()
            sim_s = self.clock.now(time.monotonic())
            held_s = self.hold.update(self.view.converged, sim_s)
            settled = self.view.converged and held_s >= run.converged_for_s
            for action in self.schedule.due(sim_s, settled):
                self.apply(action)
                settled = False
            self.progress.update(Snapshot(sim_s, self.view.cost, len(self.view.alive),
                                          self.scenario.n, self.view.max_offset_m,
                                          held_s if self.view.converged else None))
            if interrupt.is_set():
                return "interrupted"
            if sim_s >= run.max_time_s:
                return "max_time"
            if run.stop_when_converged and settled and self.schedule.done:
                return "converged"
            reason = self._unexpected_exit()
            if reason:
                return reason
            time.sleep(WATCH_PERIOD_S)

    def shutdown(self, reason: str) -> dict[str, int]:
        """Stop every process in order; publish ``run_stop`` and ``run_end``; exit codes."""
        self.feed.drain()
        self.feed.publish("run_stop", reason=reason, alive=sorted(self.view.alive))
        recorder = self.supervisor.children.get("recorder")
        if recorder is not None and recorder.exit_code is None and not wait_until(
                lambda: "recorded event run_stop" in recorder.output(),
                self.scenario.run.stop_timeout_s):
            log.warning("the recorder did not confirm run_stop; the report may see the "
                        "shutdown as failures")
        names = self.supervisor.running()
        agents = [n for n in names if n.startswith("agent-")]
        for group in (agents, [n for n in ("tracker", "world") if n in names]):
            self.supervisor.stop(group)
        codes = {name: child.exit_code for name, child in self.supervisor.children.items()
                 if name != "recorder"}
        self.feed.publish(RUN_END_EVENT, reason=reason, exit_codes=codes)
        if recorder is not None:
            if recorder.wait(self.scenario.run.stop_timeout_s) is None:
                log.warning("the recorder did not finish after run_end; stopping it")
            codes["recorder"] = self.supervisor.stop(["recorder"])["recorder"]
        return codes

    def execute(self) -> int:
        """The whole run; returns the exit code of ``anicov run``."""
        try:
            session = self._open_network()
        except zenoh.ZError as exc:
            where = " ".join(self.connect) or "a free loopback port"
            log.error("cannot open the Zenoh network on %s: %s", where, exc)
            return EXIT_FAILED
        with stop_on_signals() as interrupt, session:
            self.feed = LiveFeed(session, self.swarm, self.view, self.clock)
            log.info("run %r: swarm %r on %s, folder %s", self.scenario.name, self.swarm,
                     " ".join(self._endpoints), self.folder.root)
            started = time.monotonic()
            try:
                self.start_all(interrupt)
                self.feed.publish("run_start", scenario=self.scenario.name, n=self.scenario.n,
                             time_scale=self.scenario.run.time_scale,
                             endpoints=self._endpoints)
                reason = self.watch(interrupt)
            except StartupError as exc:
                reason = f"startup failed: {exc}"
            finally:
                self.progress.close()
            log.info("stopping: %s", reason)
            codes = self.shutdown(reason)
            self.feed.close()
        wall_s = time.monotonic() - started
        failed = {n: c for n, c in codes.items() if c != 0 and n not in self._killed}
        log.info("all processes stopped after %.1f s wall; exit codes %s", wall_s, codes)
        if self.folder.mcap.exists():
            summary = report.build(self.folder.root)
            log.info("report: final cost %s, converged %s, in %s", summary["final_cost"],
                     summary["converged"], self.folder.root)
        if reason == "interrupted":
            return EXIT_INTERRUPTED
        if failed or reason not in ("converged", "max_time"):
            log.error("run failed: %s%s", reason, f"; exit codes {failed}" if failed else "")
            return EXIT_FAILED
        return EXIT_OK


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``anicov run``."""
    parser.description = ("Run a scenario as separate processes (world, tracker, recorder, "
                          "one agent per robot) over Zenoh, then write the report.")
    parser.add_argument("scenario", metavar="SCENARIO",
                        help="a name under deploy/scenarios/ (e.g. paper-5.1) or a TOML path")
    parser.add_argument("--out", type=Path, metavar="DIR",
                        help="run folder (default: runs/<scenario>-<timestamp>)")
    parser.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                        help="use the router at ENDPOINT (e.g. tcp/127.0.0.1:7447) instead of "
                             "hosting one on a free loopback port (repeatable)")
    parser.add_argument("--credentials", type=Path, metavar="DIR",
                        help="for a scenario with [security] enabled: the credentials written "
                             "by python -m deploy.security that the router (--connect) was "
                             "started with (default: fresh ones in the run folder)")
    parser.add_argument("--no-progress", action="store_true",
                        help="plain progress lines instead of a live terminal line")
    parser.add_argument("--time-scale", type=float, metavar="X",
                        help="override run.time_scale (simulated seconds per wall second)")
    parser.add_argument("--max-time", type=float, metavar="SECONDS",
                        help="override run.max_time_s (simulated seconds)")
    add_logging_argument(parser)


def _overridden(scenario: Scenario, args: argparse.Namespace) -> Scenario:
    changes = {}
    for flag, field in (("time_scale", "time_scale"), ("max_time", "max_time_s")):
        value = getattr(args, flag)
        if value is not None:
            changes[field] = check.number(value, f"--{flag.replace('_', '-')}", positive=True)
    if not changes:
        return scenario
    return dataclasses.replace(scenario, run=dataclasses.replace(scenario.run, **changes))


def _credentials(scenario: Scenario, swarm: str, folder: RunFolder,
                 args: argparse.Namespace) -> security.SecurityFiles | None:
    """A secured run's credentials: given (``--credentials``), or fresh in ``security/``."""
    if not scenario.security.enabled:
        if args.credentials is not None:
            raise InputError("--credentials: the scenario has no [security] enabled = true")
        return None
    if args.credentials is None:
        if args.connect:
            raise InputError("--credentials: a secured scenario on an existing router needs "
                             "the credentials that router was started with (python -m "
                             "deploy.security --swarm NAME --robots N --out DIR, then anicov "
                             "router --config DIR/router.json5)")
        return security.generate(folder.root / "security", swarm, range(scenario.n))
    if scenario.swarm is None:
        raise InputError("swarm: a secured scenario with --credentials needs the swarm name "
                         "the credentials were written for")
    users = ["launcher", "recorder", "world", "tracker", *map(agent_name, range(scenario.n))]
    try:
        return security.existing(args.credentials, users)
    except ValueError as exc:
        raise InputError(f"--credentials: {exc}") from None


def _configure_logging(level: str, folder: RunFolder, progress: Progress, live: bool) -> None:
    """Log to stderr (through the live line when it is on) and to ``logs/launcher.log``."""
    root = logging.getLogger()
    root.setLevel(level)
    for handler in (AnnounceHandler(progress) if live else logging.StreamHandler(),
                    logging.FileHandler(folder.log("launcher"))):
        handler.setFormatter(logging.Formatter(LOG_FORMAT))
        root.addHandler(handler)


def run(args: argparse.Namespace) -> int:
    """Entry point of ``anicov run``: 0 done, 1 failed, 2 bad input, 130 interrupted."""
    try:
        scenario = _overridden(load_scenario(args.scenario), args)
        folder = RunFolder(args.out or default_out(scenario.name))
    except InputError as exc:
        print(f"anicov run: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    swarm = scenario.swarm or f"{scenario.name}-{os.getpid()}-{time.strftime('%H%M%S')}"
    try:
        credentials = _credentials(scenario, swarm, folder, args)
    except InputError as exc:
        print(f"anicov run: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    folder.write_configs(scenario, swarm)
    live = sys.stderr.isatty() and not args.no_progress
    progress = Progress(sys.stderr, live)
    _configure_logging(args.log_level, folder, progress, live)
    return Launcher(scenario, folder, swarm, list(args.connect), progress,
                    credentials).execute()
