"""The tracker process: films the world's truth and publishes tiled pose frames.

Subscribes ``anicov/{swarm}/truth`` (:class:`~anicov.wire.TruthFrame`), turns it into
camera frames on simulation time (:mod:`tracker.frames`) and publishes, for every frame,
one :class:`~anicov.wire.PoseFrame` per tile on ``anicov/{swarm}/poses/{tx}/{ty}``,
empty tiles included. Bad truth payloads are counted by kind and dropped. The config file
format is in :mod:`tracker.config`; start with ``python -m tracker --tracker-config FILE``.
"""

from __future__ import annotations

import argparse
import functools
import logging
import threading
import time
from collections.abc import Callable

import numpy as np
import zenoh

from anicov import wire
from anicov.fields import InputError
from anicov.ros2.face import POSE_QOS, pose_from_message
from anicov.ros2.transport import open_transport
from anicov.runtime import Ticker, add_node_arguments, run_swarm_node
from anicov.wire import DropCounter, TruthFrame
from anicov.wire.qos import QOS
from tracker.bridge import BridgedPose, PoseBridge
from tracker.config import TrackerConfig, load_tracker_config
from tracker.frames import FrameMaker

log = logging.getLogger("tracker")

_POLL_S = 0.1  # how often an idle loop looks at the stop event


class _NewestTruth:
    """The newest truth frame not yet filmed; older unfilmed ones are superseded.

    A camera films the present: when the tracker falls behind (an overloaded machine),
    a queue of old truth would make every pose late by the length of the queue. Keeping
    only the newest frame bounds the latency by one frame; the camera frames that fall
    between are counted as skipped by :class:`~tracker.frames.FrameMaker`.
    """

    def __init__(self) -> None:
        self._ready = threading.Condition()
        self._truth: TruthFrame | None = None
        self.superseded = 0

    def put(self, truth: TruthFrame) -> None:
        with self._ready:
            if self._truth is not None:
                self.superseded += 1
            self._truth = truth
            self._ready.notify()

    def take(self, timeout_s: float) -> TruthFrame | None:
        with self._ready:
            if self._truth is None:
                self._ready.wait(timeout_s)
            truth, self._truth = self._truth, None
            return truth


def main(
    config: TrackerConfig,
    zenoh_config: zenoh.Config,
    swarm: str,
    stop: threading.Event,
) -> int:
    """Run the tracker until ``stop`` is set; returns the exit code (0).

    Parameters
    ----------
    config : TrackerConfig
        Validated camera and tile settings.
    zenoh_config : zenoh.Config
        From :func:`anicov.wire.session.make_config`.
    swarm : str
        Swarm/run name of the key expressions.
    stop : threading.Event
        Set (e.g. by SIGINT/SIGTERM) to stop cleanly.
    """
    if config.source == "ros2":
        return bridge_main(config, zenoh_config, swarm, stop)
    drops = DropCounter(log)
    newest = _NewestTruth()
    truth_key = wire.truth_key(swarm)

    def on_truth(sample: zenoh.Sample) -> None:
        truth = drops.decode(TruthFrame, sample.payload.to_bytes(), truth_key)
        if truth is not None:
            newest.put(truth)

    maker = FrameMaker(config.camera, config.grid, np.random.default_rng(config.seed))
    frames = published = 0
    with zenoh.open(zenoh_config) as session:
        publishers = _pose_publishers(session, config, swarm)
        subscriber = session.declare_subscriber(truth_key, drops.guarded(on_truth))
        ready = session.liveliness().declare_token(wire.ready_key(swarm, "tracker"))
        log.info(
            "tracker %r: %d x %d tiles of %g m, %g frames/s, latency %g s",
            swarm,
            config.grid.nx,
            config.grid.ny,
            config.grid.tile_size_m,
            config.camera.frame_rate_hz,
            config.camera.latency_s,
        )
        while not stop.is_set():
            truth = newest.take(_POLL_S)
            if truth is None:
                continue
            for frame in maker.on_truth(truth):
                for pose_frame in frame:
                    publishers[pose_frame.tile].put(pose_frame.encode())
                    published += 1
                frames += 1
        subscriber.undeclare()
        ready.undeclare()
    log.info(
        "tracker stopped after %d frames, %d pose frames published (%d skipped, %d truth "
        "frames superseded, %d world restarts); drops %s",
        frames,
        published,
        maker.skipped_frames,
        newest.superseded,
        maker.restarts,
        drops.snapshot(),
    )
    return 0


def _pose_publishers(session: zenoh.Session, config: TrackerConfig, swarm: str) -> dict:
    """One publisher per tile of the grid (the wire's pose QoS)."""
    return {
        # Wire QoS (anicov.wire.qos): a stale pose is worth nothing, so DROP and best
        # effort; express over radio links, so a slow robot loses frames, not freshness.
        tile: session.declare_publisher(
            wire.pose_key(swarm, *tile),
            **QOS["poses"].publisher(express=config.express_poses or None),
        )
        for tile in config.grid.all_tiles()
    }


def bridge_main(
    config: TrackerConfig,
    zenoh_config: zenoh.Config,
    swarm: str,
    stop: threading.Event,
    clock: Callable[[], float] = time.monotonic,
) -> int:
    """Run the tracker as a bridge of the robots' ROS 2 poses (``source = "ros2"``).

    Subscribes to each robot's pose topic (:class:`~anicov.ros2.face.Ros2Face`) and,
    every frame period (``frame_rate_hz`` simulated), publishes the fresh poses as tiled
    frames (:class:`tracker.bridge.PoseBridge`). A pose that is not a valid message of
    the face's type, or is in another frame, is counted and dropped. Returns 0.
    """
    drops = DropCounter(log)
    face = config.ros2
    pose_class = face.pose_class
    bridge = PoseBridge(
        config.robots, config.grid, config.pose_timeout_s / config.time_scale, config.stamps
    )
    lock = threading.Lock()

    def on_pose(robot: int, payload: bytes) -> None:
        try:
            x_m, y_m, yaw_rad, stamp_s = pose_from_message(
                pose_class.from_cdr(payload), face.frame(robot)
            )
        except InputError as exc:
            drops.drop(exc.kind, f"{face.pose_fqn(robot)}: {exc}")
            return
        with lock:
            bridge.on_pose(robot, BridgedPose(x_m, y_m, yaw_rad, stamp_s, clock()))

    frames = published = 0
    with zenoh.open(zenoh_config) as session:
        transport = open_transport(face.transport, "anicov_tracker", face.domain_id, session)
        try:
            publishers = _pose_publishers(session, config, swarm)
            for robot in config.robots:
                transport.subscribe(
                    face.pose_fqn(robot),
                    pose_class,
                    POSE_QOS,
                    drops.guarded(functools.partial(on_pose, robot)),
                )
            ready = session.liveliness().declare_token(wire.ready_key(swarm, "tracker"))
            log.info(
                "tracker %r: bridging the ROS 2 poses of %d robots (%s, %s) into %d x %d "
                "tiles of %g m, %g frames/s",
                swarm,
                len(config.robots),
                face.transport,
                face.pose_type,
                config.grid.nx,
                config.grid.ny,
                config.grid.tile_size_m,
                config.camera.frame_rate_hz,
            )
            start_s = clock()
            ticker = Ticker(1.0 / (config.camera.frame_rate_hz * config.time_scale), clock=clock)
            while ticker.wait(stop):
                now_s = clock()
                with lock:
                    frame = bridge.frame(now_s, (now_s - start_s) * config.time_scale)
                if frame is None:
                    continue
                for pose_frame in frame:
                    publishers[pose_frame.tile].put(pose_frame.encode())
                    published += 1
                frames += 1
            ready.undeclare()
        finally:
            transport.close()
    log.info(
        "tracker stopped after %d bridged frames, %d pose frames published; drops %s",
        frames,
        published,
        drops.snapshot(),
    )
    return 0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``anicov tracker`` / ``python -m tracker``."""
    add_node_arguments(
        parser,
        "The camera tracker: films the world's truth, publishes tiled pose frames.",
        "--tracker-config",
        "tracker config JSON file (format: tracker.config)",
    )


def run(args: argparse.Namespace) -> int:
    """Entry point of ``anicov tracker``: runs until SIGINT/SIGTERM; 0, or 2 on bad input."""
    return run_swarm_node(args, lambda: load_tracker_config(args.tracker_config), main, log)
