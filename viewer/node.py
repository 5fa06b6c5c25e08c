"""``anicov view``: join a swarm over Zenoh and serve it live to Foxglove over WebSocket.

``anicov view [--connect ENDPOINT] [--swarm NAME] [--host 127.0.0.1] [--port 8765]
[--credentials DIR] [--view-config FILE] [--rate HZ] [--join-timeout S]``

A read-only Zenoh client (default ``--connect tcp/127.0.0.1:7447``) of
``anicov/{swarm}/``: ``truth``, ``poses/*/*``, ``status/*``, ``sensor/*/*/*``, ``event``,
``density`` (a moving density's frames) and the liveliness tokens ``alive/*``. It serves
the topics of :mod:`viewer.outlet` with the Foxglove SDK's WebSocket server (the SDK
speaks the protocol; in Foxglove: *Open connection* > *Foxglove WebSocket* >
``ws://HOST:PORT``).

No Python runs on Zenoh's threads for the frequent messages: Zenoh keeps them in ring
channels and the main loop takes them at the scene rate (``--rate``, default 10 Hz),
decoding only the newest truth frame, the newest frame of each pose tile and the newest
status and sensor state of each robot and the newest density frame. The camera's tiles,
the busiest stream, are subscribed only while a client subscribes to ``/detections`` or
the truth is silent (then the camera places the robots). Liveliness changes and launcher
events are rare and must not be lost: callbacks queue them in order. Each tick applies
what arrived to the :class:`~viewer.scene.SwarmScene` and, while a client subscribes,
logs one frame: what changed since the last one, and a keyframe of the whole scene every
second and as soon as a client subscribes to ``/scene`` or ``/tf`` (the server tells the
loop). Bad payloads are counted by kind (:class:`~anicov.wire.DropCounter`, the first of each
kind logged) and dropped.

Failures print one line on stderr: bad input (an unreadable config, a wrong swarm: nothing
heard within ``--join-timeout``) exits 2; a port in use or an unreachable router exits 1.
SIGINT/SIGTERM stop it cleanly (exit 0).
"""

from __future__ import annotations

import argparse
import gc
import logging
import queue
import sys
import threading
import time
from pathlib import Path

import foxglove
import zenoh

from anicov.fields import InputError
from anicov.runtime import Ticker, add_logging_argument, configure_logging, stop_on_signals
from anicov.wire import (
    DensityFrame,
    DropCounter,
    Event,
    PoseFrame,
    SensorState,
    Status,
    TruthFrame,
    WireError,
    alive_wildcard,
    density_key,
    event_key,
    pose_wildcard,
    ready_key,
    robot_of_key,
    sensor_wildcard,
    status_wildcard,
    truth_key,
)
from anicov.wire.session import add_zenoh_arguments, make_config
from viewer.config import load_view_config
from viewer.outlet import SCENE_TOPIC, TF_TOPIC, Outlet
from viewer.scene import SwarmScene

log = logging.getLogger("anicov.view")
PROGRAM = "anicov view"
DEFAULT_CONNECT = "tcp/127.0.0.1:7447"
DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
SCENE_RATE_HZ = 10.0
JOIN_TIMEOUT_S = 10.0
CREDENTIALS_USER = "view"
"""The viewer's user in a secured swarm's credentials: ``DIR/view.json5``."""
RING = 4096  # samples per subscription between two ticks (poses, statuses, sensor states)
EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


class ViewError(Exception):
    """A failure to report in one line, with the exit code."""

    def __init__(self, message: str, code: int) -> None:
        super().__init__(message)
        self.code = code


class _Subscriptions(foxglove.websocket.ServerListener):
    """The WebSocket server's listener: flags a keyframe when a client subscribes.

    A subscription to the scene or the transforms sets the flag (called on the server's
    thread; the loop takes the flag). The SDK calls every callback of its
    ``ServerListener`` protocol; the base class answers the others (unsubscribes,
    parameters, ...) by doing nothing.
    """

    def __init__(self) -> None:
        self._keyframe = threading.Event()

    def on_subscribe(
        self, client: foxglove.websocket.Client, channel: foxglove.websocket.ChannelView
    ) -> None:
        if channel.topic in (SCENE_TOPIC, TF_TOPIC):
            self._keyframe.set()

    def keyframe_wanted(self) -> bool:
        """Whether a client subscribed to the scene or the transforms since the last call."""
        if not self._keyframe.is_set():
            return False
        self._keyframe.clear()
        return True


class _Intake:
    """The viewer's subscriptions on ``session`` and what they queued since the last take.

    Parameters
    ----------
    session : zenoh.Session
    swarm : str
    drops : DropCounter
    """

    def __init__(self, session: zenoh.Session, swarm: str, drops: DropCounter) -> None:
        self._swarm = swarm
        self._drops = drops
        self._tokens: queue.SimpleQueue[tuple[int, bool]] = queue.SimpleQueue()
        self._events: queue.SimpleQueue[bytes] = queue.SimpleQueue()
        ring = zenoh.handlers.RingChannel
        self._session = session
        self._truth = session.declare_subscriber(truth_key(swarm), ring(1))
        self._poses: zenoh.Subscriber | None = None  # declared while the camera is wanted
        self._rings = [
            (session.declare_subscriber(key, ring(RING)), kind)
            for key, kind in (
                (sensor_wildcard(swarm), SensorState),
                (status_wildcard(swarm), Status),
                (density_key(swarm), DensityFrame),
            )
        ]
        self._event_sub = session.declare_subscriber(
            event_key(swarm), drops.guarded(lambda s: self._events.put(s.payload.to_bytes()))
        )
        self._liveliness = session.liveliness().declare_subscriber(
            alive_wildcard(swarm), drops.guarded(self._on_token), history=True
        )
        self.heard = False

    def _on_token(self, sample: zenoh.Sample) -> None:
        try:
            robot = robot_of_key(str(sample.key_expr), self._swarm, "alive")
        except WireError as exc:
            self._drops.drop(exc.kind, str(exc))
            return
        self._tokens.put((robot, sample.kind == zenoh.SampleKind.PUT))

    def _decode(self, kind: type, sample: zenoh.Sample):
        return self._drops.decode(kind, sample.payload.to_bytes(), str(sample.key_expr))

    def _want_camera(self, wanted: bool) -> list:
        """The pose subscription while ``wanted`` (declared or undeclared as needed).

        The camera's frames are the busiest stream, and only detections (or a world
        without truth) need them. Returns ``[(subscriber, PoseFrame)]``, or ``[]``.
        """
        if wanted and self._poses is None:
            self._poses = self._session.declare_subscriber(
                pose_wildcard(self._swarm), zenoh.handlers.RingChannel(RING)
            )
        elif not wanted and self._poses is not None:
            self._poses.undeclare()
            self._poses = None
        return [] if self._poses is None else [(self._poses, PoseFrame)]

    def take(self, scene: SwarmScene, outlet: Outlet, now_ns: int) -> None:
        """Apply what arrived to ``scene`` (robot metrics and events go to ``outlet``)."""
        camera = self._want_camera(outlet.detections.has_sinks() or scene.camera_needed(now_ns))
        while True:
            try:
                robot, alive = self._tokens.get_nowait()
            except queue.Empty:
                break
            self.heard = True
            scene.on_liveliness(robot, alive, now_ns)
        while True:
            try:
                payload = self._events.get_nowait()
            except queue.Empty:
                break
            self.heard = True
            event = self._drops.decode(Event, payload, event_key(self._swarm))
            if event is not None:
                scene.on_event(event, now_ns)
        for subscriber, kind in (*camera, *self._rings):
            newest: dict[str, zenoh.Sample] = {}
            for _ in range(RING):  # bounded: ends even under a flood
                sample = subscriber.try_recv()
                if sample is None:
                    break
                newest[str(sample.key_expr)] = sample
            self.heard |= bool(newest)
            for sample in newest.values():
                message = self._decode(kind, sample)
                if message is None:
                    continue
                if kind is Status:
                    outlet.robot(scene.on_status(message, now_ns), now_ns)
                elif kind is PoseFrame:
                    scene.on_poses(message, now_ns)
                elif kind is DensityFrame:
                    scene.on_density(message, now_ns)
                else:
                    scene.on_sensor(message)
        sample = self._truth.try_recv()
        if sample is not None:
            self.heard = True
            truth = self._decode(TruthFrame, sample)
            if truth is not None:
                scene.on_truth(truth, now_ns)
        for time_ns, entry in scene.take_logs():
            outlet.log(entry, time_ns)

    def undeclare(self) -> None:
        """Undeclare every subscription."""
        self._want_camera(False)
        for subscription in (
            self._truth,
            *(s for s, _ in self._rings),
            self._event_sub,
            self._liveliness,
        ):
            subscription.undeclare()


def serve(
    scene: SwarmScene,
    zenoh_config: zenoh.Config,
    swarm: str,
    where: str,
    server_address: tuple[str, int],
    rate_hz: float,
    join_timeout_s: float,
    stop: threading.Event,
) -> int:
    """Serve the swarm until ``stop`` is set; exit code 0 (raises :class:`ViewError`).

    Parameters
    ----------
    scene : SwarmScene
    zenoh_config : zenoh.Config
    swarm : str
    where : str
        The Zenoh endpoints, for messages.
    server_address : (str, int)
        Host and port of the WebSocket server (port 0: a free one).
    rate_hz : float
        Scene frames per wall second, > 0.
    join_timeout_s : float
        Give up (exit 2) if nothing of the swarm is heard within this many wall seconds
        after joining; 0: wait for ever.
    stop : threading.Event
        Set by SIGINT/SIGTERM.
    """
    host, port = server_address
    context = foxglove.Context()
    outlet = Outlet(context)
    subscriptions = _Subscriptions()
    try:
        server = foxglove.start_server(
            name=f"anicov {swarm}",
            host=host,
            port=port,
            context=context,
            server_listener=subscriptions,
        )
    except RuntimeError as exc:
        raise ViewError(
            f"cannot serve on {host}:{port}: {str(exc).removeprefix('FoxgloveError: ')}"
            f" (is another viewer running? choose another --port)",
            EXIT_FAILED,
        ) from None
    drops = DropCounter(log)
    frames = 0
    try:
        try:
            session = zenoh.open(zenoh_config)
        except zenoh.ZError as exc:
            reason = str(exc).split(" at /", 1)[0]  # not the Rust source location
            raise ViewError(
                f"cannot reach the Zenoh network at {where}: {reason}", EXIT_FAILED
            ) from None
        with session:
            intake = _Intake(session, swarm, drops)
            # held for the session's life: the launcher waits for it (anicov.wire.ready_key)
            _ready = session.liveliness().declare_token(ready_key(swarm, "view"))
            print(
                f"{PROGRAM}: serving swarm {swarm!r} on ws://{host}:{server.port} "
                f"(Foxglove: Open connection > Foxglove WebSocket)",
                flush=True,
            )
            joined_s = time.monotonic()
            ticker = Ticker(1.0 / rate_hz)
            # What was made before the loop lives as long as it: the cyclic collector then
            # walks only what the loop makes (a third of a frame's CPU at N = 100).
            gc.freeze()
            while ticker.wait(stop):
                now_ns = time.time_ns()
                intake.take(scene, outlet, now_ns)
                if (
                    not intake.heard
                    and join_timeout_s > 0
                    and time.monotonic() - joined_s > join_timeout_s
                ):
                    raise ViewError(
                        f"nothing heard from swarm {swarm!r} at {where} within "
                        f"{join_timeout_s:g} s: is the swarm name right (anicov run logs it) "
                        f"and the swarm running?",
                        EXIT_BAD_INPUT,
                    )
                if outlet.wanted:
                    outlet.frame(scene.frame(now_ns, subscriptions.keyframe_wanted()), now_ns)
                    frames += 1
            intake.undeclare()
    finally:
        outlet.close()
        server.stop()
    log.info(
        "view stopped after %d frames (%d late ticks); drops %s",
        frames,
        ticker.late_ticks,
        drops.snapshot(),
    )
    return EXIT_OK


def zenoh_config_of(args: argparse.Namespace) -> tuple[zenoh.Config, str]:
    """The viewer's Zenoh config and the endpoints as text; :class:`ViewError` on bad flags.

    The config is a client of ``--connect``, by default the local router's standard port;
    the error carries exit code 2.
    """
    if args.credentials is not None and args.config is not None:
        raise ViewError("give --credentials or --config, not both", EXIT_BAD_INPUT)
    config_file = args.config
    if args.credentials is not None:
        config_file = Path(args.credentials) / f"{CREDENTIALS_USER}.json5"
        if not config_file.is_file():
            raise ViewError(
                f"--credentials: {args.credentials} has no {config_file.name} "
                "(written by python -m deploy.security for a secured swarm)",
                EXIT_BAD_INPUT,
            )
    connect = args.connect or ([] if config_file else [DEFAULT_CONNECT])
    try:
        config = make_config(args.mode, connect, args.listen, config_file)
    except (ValueError, zenoh.ZError) as exc:
        raise ViewError(str(exc), EXIT_BAD_INPUT) from None
    return config, " ".join(connect) or f"the endpoints of {config_file}"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``anicov view`` / ``python -m viewer``."""
    parser.description = "Serve a running swarm live to Foxglove (WebSocket)."
    parser.add_argument(
        "--host",
        default=DEFAULT_HOST,
        help=f"address the WebSocket server binds (default {DEFAULT_HOST}; "
        "0.0.0.0 for every interface)",
    )
    parser.add_argument(
        "--port",
        type=int,
        default=DEFAULT_PORT,
        help=f"WebSocket port (default {DEFAULT_PORT}; 0 picks a free one)",
    )
    parser.add_argument(
        "--credentials",
        type=Path,
        metavar="DIR",
        help=f"a secured swarm's credentials (python -m deploy.security): "
        f"joins as the read-only user {CREDENTIALS_USER!r}",
    )
    parser.add_argument(
        "--view-config",
        type=Path,
        metavar="FILE",
        help="region, density and sensors of the run (config/view.json of a "
        "run folder; format: viewer.config)",
    )
    parser.add_argument(
        "--rate",
        type=float,
        default=SCENE_RATE_HZ,
        metavar="HZ",
        help=f"scene frames per second (default {SCENE_RATE_HZ:g})",
    )
    parser.add_argument(
        "--join-timeout",
        type=float,
        default=JOIN_TIMEOUT_S,
        metavar="S",
        help=f"fail if nothing of the swarm is heard within S seconds "
        f"(default {JOIN_TIMEOUT_S:g}; 0 waits for ever)",
    )
    add_zenoh_arguments(parser)
    parser.set_defaults(mode="client")
    add_logging_argument(parser)


def run(args: argparse.Namespace) -> int:
    """Entry point of ``anicov view``: 0 after SIGINT/SIGTERM, 2 bad input, 1 failure."""
    try:
        if not args.rate > 0:
            raise ViewError(f"--rate: expected a number > 0, got {args.rate!r}", EXIT_BAD_INPUT)
        if not 0 <= args.port <= 65535:
            raise ViewError(
                f"--port: expected an integer in [0, 65535], got {args.port}", EXIT_BAD_INPUT
            )
        try:
            config = load_view_config(args.view_config)
        except InputError as exc:
            raise ViewError(str(exc), EXIT_BAD_INPUT) from None
        zenoh_config, where = zenoh_config_of(args)
        configure_logging(args.log_level)
        if args.log_level != "DEBUG":  # the SDK's server start and stop are no news
            logging.getLogger("foxglove").setLevel(logging.WARNING)
        with stop_on_signals() as stop:
            return serve(
                SwarmScene(config),
                zenoh_config,
                args.swarm,
                where,
                (args.host, args.port),
                args.rate,
                args.join_timeout,
                stop,
            )
    except ViewError as exc:
        print(f"{PROGRAM}: {exc}", file=sys.stderr, flush=True)
        return exc.code
