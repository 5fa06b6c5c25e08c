"""``anicov run SCENARIO``: launch a swarm as processes, watch it, break it, report it.

1. The scenario is validated and the run folder written: ``scenario.toml``, one JSON
   config per process in ``config/``, one log per process in ``logs/``.
2. The Zenoh network: by default a router-mode session inside this process, listening on
   a free ``tcp/127.0.0.1`` port; every child connects to it as a client with that
   explicit endpoint (no multicast). ``--connect ENDPOINT`` uses an existing router.
   ``--routers K`` starts K router processes instead (``router-0`` ..., on free loopback
   ports in a chain, :mod:`deploy.topology`), first of all; each child is a client of its
   own host's router, the launcher of router 0; a router that exits is restarted on its
   port (its clients rejoin), and the routers are stopped last.
   With ``[security] enabled = true`` the router admits only the run's processes: each
   gets its own user and password (``--config security/<name>.json5``) and the router
   applies the access control of :mod:`deploy.security` (fresh credentials in the run
   folder's ``security/``, or ``--credentials DIR`` for an existing router). Unless
   ``[security] tls = false``, every link is then ``tls/`` with mutual TLS: the hosted
   router and the ``--routers`` listen on ``tls/127.0.0.1`` ports, each process shows
   its own certificate signed by the run CA (``security/<name>.pem``), and a
   ``--connect`` endpoint must be ``tls/`` too.
3. Start order, each step waited for with a deadline: the recorder (its ready line),
   with ``--view`` the live view (``anicov view``, its ready line: then the launcher
   prints where to connect), the agents (every liveliness token), the tracker (its ready
   line), the world (its first status). Starting the world last is the start gate:
   simulated time 0 is when every agent is already listening, so no robot gets a head
   start.
4. Watch: live progress, the scheduled events and the ``[chaos]`` faults
   (:mod:`deploy.schedule`: kill, restart, hang / resume by SIGSTOP / SIGCONT, stop and
   start the tracker), each announced on ``anicov/{swarm}/event`` so it is recorded; a
   process that exits by itself is respawned if its table says ``respawn = true`` (the
   ros2-launch habit, at most :data:`MAX_RESPAWNS` times); stop at ``run.max_time_s``, at
   convergence (``run.stop_when_converged``: every event fired, every running agent
   that is not hung back in the swarm, and the swarm converged), on Ctrl-C, or when the
   world, tracker or recorder dies.
5. Stop (:mod:`deploy.supervisor`): agents, then tracker, world and view, each SIGINT ->
   SIGTERM -> SIGKILL; the ``run_end`` event carries the exit codes and tells the
   recorder to close ``run.mcap``; then the report is built from it (:mod:`deploy.report`).
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import os
import signal
import sys
import time
from pathlib import Path

import zenoh

from anicov.fields import PROSE as check
from anicov.fields import InputError
from anicov.ros2.transport import RCLPY_MISSING, rclpy_available
from anicov.runtime import LOG_FORMAT, add_logging_argument, stop_on_signals
from anicov.swarm import ConvergedHold, SimClock, SwarmView
from anicov.wire.session import make_config
from deploy import report, security
from deploy.feed import LiveFeed
from deploy.graph import RunGraph, agent_name, build, robot_of
from deploy.progress import AnnounceHandler, Progress, Snapshot
from deploy.recorder import RUN_END_EVENT
from deploy.router import OPEN_ATTEMPTS, free_loopback_endpoint, open_router
from deploy.run_folder import RunFolder, default_out
from deploy.scenario import Scenario, load_scenario
from deploy.schedule import Action, Schedule, chaos_actions
from deploy.supervisor import ProcessSpec, Supervisor
from deploy.topology import Topology, chain, is_router, router_index
from deploy.waiting import WaitTimeout, wait_for

log = logging.getLogger("anicov.run")
EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130
EXIT_KILLED = 3  # ended normally, but agents were killed from outside (see outcome)
OUTSIDE_SIGNALS = (signal.SIGHUP, signal.SIGINT, signal.SIGTERM, signal.SIGKILL)
"""Signals an agent that dies of them was killed with (``kill``, the OOM killer, a
terminal); any other signal (SIGSEGV, SIGABRT...) is a crash."""
WATCH_PERIOD_S = 0.05
AGENT_ACTIONS = ("kill", "restart", "hang", "resume")
"""The scheduled actions that act on one robot's agent."""
MAX_RESPAWNS = 3  # per process, so a crash loop ends
VIEW = "view"  # not essential: a live view that dies is announced, the run goes on
VIEW_HOST = "127.0.0.1"
DEFAULT_VIEW_PORT = 8765
LAYOUT = Path(__file__).resolve().parent / "foxglove" / "anicov-layout.json"


class StartupError(RuntimeError):
    """A process did not come up in time, or died while starting."""


class Launcher:
    """One run: its processes, its view of the swarm, its schedule.

    Parameters
    ----------
    scenario : Scenario
    graph : RunGraph
        The run's processes (:mod:`deploy.graph`).
    folder : RunFolder
    connect : list of str
        Existing router endpoints; empty to host the router in this process.
    progress : Progress
    credentials : SecurityFiles, optional
        A secured run's router config and per-process client configs.
    view_port : int, optional
        Serve the live view (``anicov view``) on this loopback port.
    allow_kills : bool
        Agents killed from outside by a signal do not fail the run (:func:`outcome`).
    routers : int, optional
        ``--routers K``: K router processes in a chain (:mod:`deploy.topology`).
    report : bool
        Build the report from ``run.mcap`` after the stop (``--no-report``: not).
    """

    def __init__(
        self,
        scenario: Scenario,
        graph: RunGraph,
        folder: RunFolder,
        connect: list[str],
        progress: Progress,
        credentials: security.SecurityFiles | None = None,
        view_port: int | None = None,
        allow_kills: bool = False,
        routers: int | None = None,
        report: bool = True,
    ) -> None:
        self.scenario = scenario
        self.graph = graph
        self.folder = folder
        self.swarm = graph.swarm
        self.connect = connect
        self.progress = progress
        self.credentials = credentials
        self.view_port = view_port
        self.allow_kills = allow_kills
        self.report = report
        self.supervisor = Supervisor(scenario.run.stop_timeout_s)
        self.view = SwarmView()
        self.clock = SimClock(scenario.run.time_scale)
        self.hold = ConvergedHold()
        self.schedule = Schedule(scenario.events, chaos_actions(scenario.chaos, scenario.n))
        self._killed: set[str] = set()
        self._hung: set[str] = set()  # SIGSTOPped by a hang, until its resume
        self._stopped: set[str] = set()
        self._reported: set[str] = set()
        self._lost: set[str] = set()  # gone before the stop, not by the launcher
        self._endpoints: list[str] = []
        self.feed: LiveFeed | None = None
        # --routers K: K router processes on loopback in a chain, each process a client of
        # its own host's (deploy.topology); else None (one router, hosted or --connect)
        self.topology: Topology | None = None if routers is None else chain(routers, scenario.n)
        self._router_endpoints: list[str] = []

    # -- zenoh ---------------------------------------------------------------------------

    def _start_routers(self) -> None:
        """Start the topology's routers in order, each waited for (:class:`StartupError`).

        Router ``k`` listens on a free loopback port and dials the routers before it in
        the chain. A router that exits while starting (its port was taken meanwhile) is
        tried again on another port.
        """
        timeout_s = self.scenario.run.startup_timeout_s
        scheme = self.credentials.scheme if self.credentials else "tcp"
        for name in self.topology.names:
            for attempt in range(1, OPEN_ATTEMPTS + 1):
                self._router_endpoints.append(free_loopback_endpoint(scheme))
                child = self.supervisor.start(self.spec(name))

                def gone(child=child, name=name) -> str | None:
                    return (
                        None
                        if child.exit_code is None
                        else f"{name} exited with code {child.exit_code} while starting (see "
                        f"{self.folder.log(name)})"
                    )

                try:
                    wait_for(child.is_ready, timeout_s, f"{name} ready", abort=gone)
                except WaitTimeout as exc:
                    if exc.abort_reason is None:
                        raise StartupError(
                            f"{name} not ready within {timeout_s:g} s (see {self.folder.log(name)})"
                        ) from None
                    self._router_endpoints.pop()  # e.g. its port was taken meanwhile
                    if attempt == OPEN_ATTEMPTS:
                        raise StartupError(exc.abort_reason) from None
                    continue
                break
        self._endpoints = list(self._router_endpoints)

    def _stop_routers(self) -> dict[str, int]:
        """Stop the routers (last of all: the recorder needs them until it is done)."""
        names = (
            [n for n in self.topology.names if n in self.supervisor.children]
            if self.topology
            else []
        )
        return self.supervisor.stop(names) if names else {}

    def _open_network(self) -> zenoh.Session:
        secured = self.credentials
        if self.topology is not None:  # the launcher is a client of router 0, on host 0
            self._start_routers()
            return zenoh.open(
                make_config(
                    "client",
                    connect=self._router_endpoints[:1],
                    config_file=secured.client("launcher") if secured else None,
                )
            )
        if self.connect:
            self._endpoints = list(self.connect)
            return zenoh.open(
                make_config(
                    "client",
                    connect=self.connect,
                    config_file=secured.client("launcher") if secured else None,
                )
            )
        # the router's own session is not subject to its access control
        session, self._endpoints = open_router(config_file=secured.router if secured else None)
        return session

    # -- processes -----------------------------------------------------------------------

    def _zenoh_flags(self, name: str) -> list[str]:
        flags = ["--mode", "client", "--swarm", self.swarm]
        endpoints = (
            [self._router_endpoints[self.topology.host(robot_of(name))]]
            if self.topology is not None
            else self._endpoints
        )
        for endpoint in endpoints:
            flags += ["--connect", endpoint]
        if self.credentials:
            flags += ["--config", str(self.credentials.client(name))]
        return flags

    def spec(self, name: str) -> ProcessSpec:
        """How to start process ``name``: a router of the topology, or a node of the graph."""
        python, folder = sys.executable, self.folder
        if is_router(name):  # the same port on a respawn, so its clients find it again
            k = router_index(name)
            argv = [python, "-m", "deploy.router", "--listen", self._router_endpoints[k]]
            for j in self.topology.dials(k):
                argv += ["--connect", self._router_endpoints[j]]
            if self.credentials:
                argv += ["--config", str(self.credentials.routers[k])]
            return ProcessSpec(name, tuple(argv), folder.log(name), r"router listening on ")
        node = self.graph.node(name)
        args = node.argv(
            config=str(folder.config(name)),
            scenario=str(folder.scenario),
            results=str(folder.root),
            view_host=VIEW_HOST,
            view_port=str(self.view_port),
        )
        return ProcessSpec(
            name,
            (python, "-m", node.module, *args, *self._zenoh_flags(name)),
            folder.log(name),
            nice=node.nice,
        )

    def _wait(self, what: str, predicate, names: list[str], interrupt) -> None:
        def give_up() -> str | None:
            if interrupt.is_set():
                return "interrupted"
            dead = [n for n in names if self.supervisor.children[n].exit_code is not None]
            return (
                f"{dead[0]} exited with code {self.supervisor.children[dead[0]].exit_code}"
                f" while starting (see {self.folder.log(dead[0])})"
                if dead
                else None
            )

        def ready() -> bool:
            self.feed.drain()
            return predicate()

        try:
            wait_for(ready, self.scenario.run.startup_timeout_s, what, abort=give_up)
        except WaitTimeout as exc:
            raise StartupError(
                exc.abort_reason
                or f"{what} not ready within {self.scenario.run.startup_timeout_s:g}"
                f" s (see the logs in {self.folder.root / 'logs'})"
            ) from None

    def start_all(self, interrupt) -> None:
        """Start the graph stage by stage, each stage waited for (the view with ``--view``).

        A node that declares readiness is waited for by its token (``anicov/<swarm>/ready/
        <name>``, :func:`anicov.wire.ready_key`); the agents by their liveliness
        tokens; the world (the last stage: the start gate) by its first status and the
        first camera frame; without a world (external robots), the run starts with the
        robots' first poses. Raises :class:`StartupError`.
        """
        for stage in self.graph.stages(optional=self.view_port is not None):
            names = [node.name for node in stage]
            for name in names:
                self.supervisor.start(self.spec(name))
            agents = [node.robot for node in stage if node.robot is not None]
            if agents:
                self._wait(
                    f"{len(agents)} agents",
                    lambda agents=agents: self.view.alive.issuperset(agents),
                    names,
                    interrupt,
                )
            for node in stage:
                if node.ready:  # its readiness token (anicov.wire.ready_key)
                    self._wait(
                        f"the {node.name}",
                        lambda name=node.name: name in self.feed.ready,
                        [node.name],
                        interrupt,
                    )
            if VIEW in names:
                self.progress.announce(
                    f"live view: ws://{VIEW_HOST}:{self.view_port} (Foxglove: Open "
                    f"connection > Foxglove WebSocket; layout {LAYOUT})"
                )
        has_world = "world" in self.graph
        self._wait(
            "the world and the first camera frame"
            if has_world
            else "the first poses of the external robots",
            lambda: self.feed.poses_seen and (self.feed.world_seen or not has_world),
            [n for n in ("world", "tracker") if n in self.graph],
            interrupt,
        )

    def _resolve(self, robot: int | str | None) -> int | None:
        """A robot id, or the alive robot picked by a selector (``"bottom"``...)."""
        if not isinstance(robot, str):
            return robot
        positions = self.view.positions_m()
        if not positions:
            return None
        axis, sign = {"bottom": (1, 1), "top": (1, -1), "left": (0, 1), "right": (0, -1)}[robot]
        return min(positions, key=lambda r: sign * positions[r][axis])

    def _skipped(self, action: Action, robot: int | None) -> str | None:
        """Why ``action`` cannot be done now (announced, and nothing done), or None."""
        if action.action in AGENT_ACTIONS and robot is None:
            return f"no alive robot matches {action.robot!r}"
        name = None if robot is None else agent_name(robot)
        child = self.supervisor.children.get(name) if name else None
        running = child is not None and child.exit_code is None
        if action.action in ("kill", "hang") and (not running or name in self._hung):
            return f"{name} is not running"
        if action.action == "resume" and name not in self._hung:
            return f"{name} is not hung"
        return None

    def apply(self, action: Action) -> None:
        """Do one scheduled action and announce it on ``anicov/{swarm}/event``.

        Each action is a method of its own (:meth:`_kill` ...): it does the action and
        returns the event's detail; an action that announces itself at the instant that
        matters (a kill when its signal goes, the camera when it goes dark) says so.
        """
        robot = self._resolve(action.robot)
        reason = self._skipped(action, robot)
        if reason is not None:
            self.progress.announce(f"event {action.action}: {reason}; skipped")
            return
        sim_s = self.clock.now(time.monotonic())
        detail: dict = {"trigger": action.trigger}
        name = None if robot is None else agent_name(robot)
        do = {
            "kill": self._kill,
            "restart": self._restart,
            "hang": self._hang,
            "resume": self._resume,
            "stop_tracker": self._stop_tracker,
            "kill_density": self._kill_density,
            "start_tracker": self._start_process,
            "start_density": self._start_process,
        }[action.action]
        if not do(action, robot, name, detail):  # True: it announced itself
            self.feed.publish(action.action, robot, **detail)
        self.schedule.undo_later(action, robot, sim_s)
        self.view.mark(time.monotonic())
        self.hold.reset()
        who = "" if robot is None else f" robot {robot}"
        self.progress.announce(f"t {sim_s:7.2f} s: {action.action}{who} ({action.trigger})")

    def _kill(self, action: Action, robot: int, name: str, detail: dict) -> bool:
        """SIGKILL agent ``name``; announced when the signal goes."""
        detail["pid"] = self.supervisor.children[name].pid
        self._killed.add(name)
        self.view.on_liveliness(robot, False)
        self.supervisor.kill(name)
        # announced when the signal goes: a busy agent at nice 19 can take a third of a
        # second to be scheduled, die and be reaped, and the report times the kill (and
        # the survivors' detection) from this event
        self.feed.publish(action.action, robot, **detail)
        self.supervisor.reap(name)
        return True

    def _restart(self, action: Action, robot: int, name: str, detail: dict) -> bool:
        """Start agent ``name`` again; a running one is stopped gracefully first."""
        child = self.supervisor.children.get(name)
        if child is not None and child.exit_code is None:
            if name in self._hung:
                child.signal_group(signal.SIGCONT)
                self._hung.discard(name)
            self._stopped.add(name)
            detail["stopped_pid"] = child.pid
            detail["exit_code"] = self.supervisor.stop([name])[name]
            self._stopped.discard(name)
        self._killed.discard(name)
        self._reported.discard(name)
        detail["pid"] = self.supervisor.start(self.spec(name)).pid
        return False

    def _hang(self, action: Action, robot: int, name: str, detail: dict) -> bool:
        """SIGSTOP agent ``name``'s process group: a hung robot."""
        child = self.supervisor.children[name]
        detail["pid"] = child.pid
        child.signal_group(signal.SIGSTOP)
        self._hung.add(name)
        return False

    def _resume(self, action: Action, robot: int, name: str, detail: dict) -> bool:
        """SIGCONT a hung agent."""
        child = self.supervisor.children[name]
        detail["pid"] = child.pid
        child.signal_group(signal.SIGCONT)
        self._hung.discard(name)
        return False

    def _stop_tracker(self, action: Action, robot: None, name: None, detail: dict) -> bool:
        """Stop the tracker gracefully; announced when the camera goes dark."""
        self._stopped.add("tracker")
        detail["pid"] = self.supervisor.children["tracker"].pid
        self.feed.publish(action.action, robot, **detail)
        code = self.supervisor.stop(["tracker"])["tracker"]
        log.info("tracker (pid %d) stopped with exit code %d", detail["pid"], code)
        return True

    def _kill_density(self, action: Action, robot: None, name: None, detail: dict) -> bool:
        """SIGKILL the density process (the agents keep extrapolating its last frame)."""
        self._stopped.add("density")
        detail["pid"] = self.supervisor.children["density"].pid
        self.supervisor.kill("density")
        self.feed.publish(action.action, robot, **detail)
        self.supervisor.reap("density")
        return True

    def _start_process(self, action: Action, robot: None, name: None, detail: dict) -> bool:
        """Start the tracker (``start_tracker``) or the density process again."""
        process = action.action.removeprefix("start_")
        self._stopped.discard(process)
        detail["pid"] = self.supervisor.start(self.spec(process)).pid
        return False

    def _respawns(self, name: str) -> bool:
        """Whether ``name`` is declared ``respawn`` and has respawns left.

        A router always is declared ``respawn``.
        """
        if is_router(name):  # the network: restarted on its port, its clients rejoin
            return self.supervisor.starts[name] <= MAX_RESPAWNS
        return self.graph.node(name).respawn and self.supervisor.starts[name] <= MAX_RESPAWNS

    def _joining(self) -> list[int]:
        """Robots whose agent runs, not hung, but whose token the swarm has not shown yet.

        A restarted or respawned agent at nice 19 on a busy machine can take seconds to
        import and claim its robot: until it is back, the swarm of the others converging
        is not the run converging.
        """
        return [
            node.robot
            for node in self.graph.role("agent")
            if (name := node.name) not in self._hung
            and (child := self.supervisor.children.get(name)) is not None
            and child.exit_code is None
            and node.robot not in self.view.alive
            and not self._robot_lost(node.robot)
        ]

    def _robot_lost(self, robot: int) -> bool:
        """Whether ``robot``'s agent left the swarm because its robot's poses stopped.

        With a ROS 2 pose source an agent drops its token while its own pose is stale
        (:class:`agents.policy.Presence`), and its last status says so: it waits for its
        robot, it is not joining.
        """
        status = self.view.statuses.get(robot)
        return self.scenario.camera.source == "ros2" and status is not None and status.stale

    def _unexpected_exit(self) -> str | None:
        """Respawn or report what exited by itself; a stop reason if it was essential."""
        for name, code in self.supervisor.exited().items():
            if name in self._killed or name in self._stopped or name in self._reported:
                continue
            if name == VIEW:
                self._reported.add(name)
                self.progress.announce(
                    f"the live view exited with code {code} (see "
                    f"{self.folder.log(name)}); the run goes on"
                )
                continue
            robot = robot_of(name)
            if self._respawns(name):
                pid = self.supervisor.start(self.spec(name)).pid
                self.feed.publish("respawn", robot, process=name, exit_code=code, pid=pid)
                self.progress.announce(f"{name} exited with code {code}; respawned")
                continue
            if not is_router(name) and self.graph.node(name).essential:
                return f"{name} exited with code {code} (see {self.folder.log(name)})"
            self._reported.add(name)  # once; the survivors carry on
            self.feed.publish("exit", robot, exit_code=code)
            self.progress.announce(
                f"{name} died of {_signal_name(code)}"
                if code < 0
                else f"{name} exited by itself with code {code}"
            )
        return None

    def watch(self, interrupt) -> str:
        """Run the schedule and the progress line until a stop condition; returns why."""
        run = self.scenario.run
        while True:
            self.feed.drain()
            sim_s = self.clock.now(time.monotonic())
            held_s = self.hold.update(self.view.converged, sim_s)
            settled = self.view.converged and held_s >= run.converged_for_s and not self._joining()
            for action in self.schedule.due(sim_s, settled):
                self.apply(action)
                settled = False
            self.progress.update(
                Snapshot(
                    sim_s,
                    self.view.cost,
                    len(self.view.alive),
                    self.scenario.n,
                    self.view.max_offset_m,
                    held_s if self.view.converged else None,
                )
            )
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
        if recorder is not None and recorder.exit_code is None:
            try:
                wait_for(
                    lambda: "recorded event run_stop" in recorder.output(),
                    self.scenario.run.stop_timeout_s,
                    "the recorder to confirm run_stop",
                )
            except WaitTimeout:
                log.warning(
                    "the recorder did not confirm run_stop;"
                    " the report may see the shutdown as failures"
                )
        for name in sorted(self._hung):  # a stopped process cannot stop gracefully
            self.supervisor.children[name].signal_group(signal.SIGCONT)
        self._hung.clear()
        names = self.supervisor.running()
        self._lost = {
            n for n in self.supervisor.exited() if n not in self._killed and n not in self._stopped
        }
        agents = [n for n in names if robot_of(n) is not None]
        others = [n for n in names if n not in agents and n != "recorder" and not is_router(n)]
        for group in (agents, others):  # the recorder, then the routers, last of all
            self.supervisor.stop(group)
        codes = {
            name: child.exit_code
            for name, child in self.supervisor.children.items()
            if name != "recorder" and not is_router(name)
        }
        self.feed.publish(
            RUN_END_EVENT, reason=reason, exit_codes=codes, events_before=self.feed.published
        )
        if recorder is not None:
            if recorder.wait(self.scenario.run.stop_timeout_s) is None:
                log.warning("the recorder did not finish after run_end; stopping it")
            codes["recorder"] = self.supervisor.stop(["recorder"])["recorder"]
        codes.update(self._stop_routers())  # --routers: the network goes last
        return codes

    def execute(self) -> int:
        """The whole run; returns the exit code of ``anicov run``."""
        try:
            session = self._open_network()
        except InputError as exc:  # e.g. a certificate file of --credentials gone missing
            log.error("%s", exc)
            self._stop_routers()
            return EXIT_BAD_INPUT
        except (zenoh.ZError, StartupError) as exc:
            where = " ".join(self.connect or self._router_endpoints) or "a free loopback port"
            log.error("cannot open the Zenoh network on %s: %s", where, exc)
            self._stop_routers()
            return EXIT_FAILED
        with stop_on_signals() as interrupt, session:
            self.feed = LiveFeed(session, self.swarm, self.view, self.clock)
            log.info(
                "run %r: swarm %r on %s, folder %s",
                self.scenario.name,
                self.swarm,
                " ".join(self._endpoints),
                self.folder.root,
            )
            started = time.monotonic()
            try:
                self.start_all(interrupt)
                self.feed.publish(
                    "run_start",
                    scenario=self.scenario.name,
                    n=self.scenario.n,
                    time_scale=self.scenario.run.time_scale,
                    endpoints=self._endpoints,
                )
                reason = self.watch(interrupt)
            except StartupError as exc:
                reason = f"startup failed: {exc}"
            finally:
                self.progress.close()
            log.info("stopping: %s", reason)
            codes = self.shutdown(reason)
            self.feed.close()
        wall_s = time.monotonic() - started
        log.info("all processes stopped after %.1f s wall; exit codes %s", wall_s, codes)
        if self.report and self.folder.mcap.exists():
            summary = report.build(self.folder.root)
            log.info(
                "report: final cost %s, converged %s, in %s",
                summary["final_cost"],
                summary["converged"],
                self.folder.root,
            )
        code, level, line = outcome(reason, codes, self._killed, self._lost, self.allow_kills)
        log.log(level, "%s", line)
        return code


def _signal_name(code: int) -> str:
    try:
        return signal.Signals(-code).name
    except ValueError:
        return f"signal {-code}"


def outcome(
    reason: str,
    codes: dict[str, int],
    scheduled: set[str],
    lost: set[str],
    allow_kills: bool = False,
) -> tuple[int, int, str]:
    """The exit code of ``anicov run``, and the level and text of its last line.

    Parameters
    ----------
    reason : str
        Why the run stopped (``converged``, ``max_time``, ``interrupted``, or what failed).
    codes : dict of str to int
        Last exit code of every process (negative: died of that signal).
    scheduled : set of str
        Processes a scheduled ``kill`` took down (their -9 is intended).
    lost : set of str
        Processes that were gone before the stop, neither killed by the schedule nor
        stopped by the launcher.
    allow_kills : bool
        Whether agents killed from outside count as intended.

    Returns
    -------
    (int, int, str)
        130 if interrupted; 1 if the run stopped for another reason than ``converged`` or
        ``max_time``, or a process failed (exited by itself with a non-zero code, died of
        a crash signal, or did not stop cleanly); else 3 if agents were killed from
        outside by a signal (:data:`OUTSIDE_SIGNALS`: the swarm went on without them),
        0 with ``allow_kills``; else 0. Only agents count as killed from outside: the
        run cannot go on without the others. The line says which processes did what.
    """
    lost = set(lost) - set(scheduled)
    killed = sorted(
        (
            n
            for n in lost
            if robot_of(n) is not None and codes.get(n, 0) < 0 and -codes[n] in OUTSIDE_SIGNALS
        ),
        key=_process_order,
    )
    left = sorted(
        (n for n in lost if robot_of(n) is not None and codes.get(n) == 0), key=_process_order
    )
    failed = {
        n: c
        for n, c in sorted(codes.items(), key=lambda item: _process_order(item[0]))
        if c != 0 and n not in scheduled and n not in killed
    }
    ended = reason in ("converged", "max_time")
    what = []
    if failed:
        what.append(
            ", ".join(
                f"{n} exited by itself with code {c}"
                if c > 0 and n in lost
                else f"{n} died of {_signal_name(c)}"
                if n in lost
                else f"{n} exited with code {c} at the stop"
                if c > 0
                else f"{n} had to be SIGKILLed at the stop"
                if -c == signal.SIGKILL
                else f"{n} died of {_signal_name(c)} at the stop"
                for n, c in failed.items()
            )
        )
    if killed:
        what.append(
            f"{_count(killed, 'agent')} killed from outside by a signal, not by the "
            f"schedule ({', '.join(f'{n} {_signal_name(codes[n])}' for n in killed)})"
            + ("; the survivors went on without them" if ended else "")
        )
    if left:
        what.append(f"{_count(left, 'agent')} exited by itself with code 0 ({', '.join(left)})")
    if reason == "interrupted":
        return EXIT_INTERRUPTED, logging.WARNING, "; ".join(["run interrupted", *what])
    if failed or not ended:
        sep = ", but " if ended else "; "
        return (
            EXIT_FAILED,
            logging.ERROR,
            f"run failed: {reason}" + (sep + "; ".join(what) if what else ""),
        )
    line = "; ".join([f"run ended: {reason}", *what])
    if killed and not allow_kills:
        return (
            EXIT_KILLED,
            logging.WARNING,
            (f"{line}; exit code {EXIT_KILLED} (with --allow-kills such kills count as intended)"),
        )
    if killed:
        return EXIT_OK, logging.INFO, f"{line}; allowed by --allow-kills"
    return EXIT_OK, logging.INFO, line if what else f"{line}; every process stopped cleanly"


def _process_order(name: str) -> tuple[int, str]:
    """Agents by id, then the other processes by name."""
    robot = robot_of(name)
    return (robot, "") if robot is not None else (1 << 30, name)


def _count(names: list[str], noun: str) -> str:
    return f"{len(names)} {noun}{'s' if len(names) != 1 else ''}"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``anicov run``."""
    parser.description = (
        "Run a scenario as separate processes (world, tracker, recorder, "
        "one agent per robot) over Zenoh, then write the report."
    )
    parser.add_argument(
        "scenario",
        metavar="SCENARIO",
        help="a name under deploy/scenarios/ (e.g. paper-5.1) or a TOML path",
    )
    parser.add_argument(
        "--out", type=Path, metavar="DIR", help="run folder (default: runs/<scenario>-<timestamp>)"
    )
    parser.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="use the router at ENDPOINT (e.g. tcp/127.0.0.1:7447) instead of "
        "hosting one on a free loopback port (repeatable)",
    )
    parser.add_argument(
        "--routers",
        type=int,
        metavar="K",
        help="start K router processes on loopback in a chain, one per "
        "simulated host: world, tracker, recorder on the first, the agents "
        "split evenly, each process a client of its own host's router "
        "(docs/routers.md)",
    )
    parser.add_argument(
        "--credentials",
        type=Path,
        metavar="DIR",
        help="for a scenario with [security] enabled: the credentials written "
        "by python -m deploy.security that the router (--connect) was "
        "started with (default: fresh ones in the run folder)",
    )
    parser.add_argument(
        "--view",
        action="store_true",
        help="serve the live view for Foxglove beside the swarm (anicov view; "
        "prints where to connect)",
    )
    parser.add_argument(
        "--view-port",
        type=int,
        default=DEFAULT_VIEW_PORT,
        metavar="PORT",
        help=f"the live view's WebSocket port on 127.0.0.1 (default {DEFAULT_VIEW_PORT})",
    )
    parser.add_argument(
        "--allow-kills",
        action="store_true",
        help="agents killed from outside by a signal (e.g. kill -9 by hand, to "
        "test failures) do not fail the run: exit code 0 instead of 3",
    )
    parser.add_argument(
        "--no-report",
        action="store_true",
        help="do not build the report after the run (anicov report RUN_DIR builds it later)",
    )
    parser.add_argument(
        "--no-progress",
        action="store_true",
        help="plain progress lines instead of a live terminal line",
    )
    parser.add_argument(
        "--time-scale",
        type=float,
        metavar="X",
        help="override run.time_scale (simulated seconds per wall second)",
    )
    parser.add_argument(
        "--max-time",
        type=float,
        metavar="SECONDS",
        help="override run.max_time_s (simulated seconds)",
    )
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


def _credentials(
    scenario: Scenario, graph: RunGraph, folder: RunFolder, args: argparse.Namespace
) -> security.SecurityFiles | None:
    """A secured run's credentials: given (``--credentials``), or fresh in ``security/``."""
    if not scenario.security.enabled:
        if args.credentials is not None:
            raise InputError("--credentials: the scenario has no [security] enabled = true")
        return None
    tls = scenario.security.tls
    if args.routers is not None:
        if args.credentials is not None:
            raise InputError(
                "--credentials: --routers starts its own routers, with fresh "
                "credentials in the run folder"
            )
        topology = chain(args.routers, scenario.n)
        return security.generate_routers(
            folder.root / "security",
            graph.swarm,
            graph.users(),
            topology,
            graph.hosts(topology.host),
            tls=tls,
        )
    if args.credentials is None:
        if args.connect:
            raise InputError(
                "--credentials: a secured scenario on an existing router needs "
                "the credentials that router was started with (python -m "
                "deploy.security --swarm NAME --scenario SCENARIO --out DIR, then anicov "
                "router --config DIR/router.json5)"
            )
        return security.generate(folder.root / "security", graph.swarm, graph.users(), tls=tls)
    if scenario.swarm is None:
        raise InputError(
            "swarm: a secured scenario with --credentials needs the swarm name "
            "the credentials were written for"
        )
    users = [user for user in graph.users() if user != VIEW or args.view]
    try:
        files = security.existing(args.credentials, users)
    except ValueError as exc:
        raise InputError(f"--credentials: {exc}") from None
    for endpoint in args.connect:
        if not endpoint.startswith(f"{files.scheme}/"):
            what = "mutual TLS (ca.pem)" if files.ca else "plain tcp/ (no ca.pem)"
            raise InputError(
                f"--connect: expected {files.scheme}/ endpoints, the credentials "
                f"in {files.folder} are for {what}; got {endpoint!r}"
            )
    return files


def _configure_logging(level: str, folder: RunFolder, progress: Progress, live: bool) -> None:
    """Log to stderr (through the live line when it is on) and to ``logs/launcher.log``."""
    root = logging.getLogger()
    root.setLevel(level)
    for handler in (
        AnnounceHandler(progress) if live else logging.StreamHandler(),
        logging.FileHandler(folder.log("launcher")),
    ):
        handler.setFormatter(logging.Formatter(LOG_FORMAT))
        root.addHandler(handler)


def run(args: argparse.Namespace) -> int:
    """Entry point of ``anicov run``: 0 done, 1 failed, 2 bad input, 130 interrupted."""
    try:
        scenario = _overridden(load_scenario(args.scenario), args)
        if scenario.ros2 and scenario.ros2.transport == "rclpy" and not rclpy_available():
            print(f"anicov run: {RCLPY_MISSING}", file=sys.stderr)
            return EXIT_BAD_INPUT
        if args.view and not 1 <= args.view_port <= 65535:
            raise InputError(
                f"--view-port: expected an integer in [1, 65535], got {args.view_port}"
            )
        if args.routers is not None:
            if args.connect:
                raise InputError(
                    "--routers: starts its own routers; it cannot be combined with --connect"
                )
            chain(args.routers, scenario.n)  # checks K against the robots
        folder = RunFolder(args.out or default_out(scenario.name))
    except InputError as exc:
        print(f"anicov run: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    swarm = scenario.swarm or f"{scenario.name}-{os.getpid()}-{time.strftime('%H%M%S')}"
    graph = build(scenario, swarm)
    try:
        credentials = _credentials(scenario, graph, folder, args)
    except InputError as exc:
        print(f"anicov run: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    folder.write_configs(scenario, graph)
    live = sys.stderr.isatty() and not args.no_progress
    progress = Progress(sys.stderr, live)
    _configure_logging(args.log_level, folder, progress, live)
    return Launcher(
        scenario,
        graph,
        folder,
        list(args.connect),
        progress,
        credentials,
        args.view_port if args.view else None,
        allow_kills=args.allow_kills,
        routers=args.routers,
        report=not args.no_report,
    ).execute()
