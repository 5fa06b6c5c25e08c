"""The tracker process: films the world's truth and publishes tiled pose frames.

Subscribes ``anicov/{swarm}/truth`` (:class:`~anicov.wire.TruthFrame`), turns it into
camera frames on simulation time (:mod:`tracker.frames`) and publishes, for every frame,
one :class:`~anicov.wire.PoseFrame` per tile on ``anicov/{swarm}/poses/{tx}/{ty}``,
empty tiles included. Bad truth payloads are counted by kind and dropped. The config file
format is in :mod:`tracker.config`; start with ``python -m tracker --tracker-config FILE``.
"""

from __future__ import annotations

import argparse
import logging
import threading

import numpy as np
import zenoh

from anicov import wire
from anicov.runtime import add_node_arguments, run_node
from anicov.wire import DropCounter, TruthFrame
from anicov.wire.qos import QOS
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
        publishers = {
            # Wire QoS (anicov.wire.qos): a stale pose is worth nothing, so DROP and best
            # effort; express over radio links, so a slow robot loses frames, not freshness.
            tile: session.declare_publisher(
                wire.pose_key(swarm, *tile),
                **QOS["poses"].publisher(express=config.express_poses or None),
            )
            for tile in config.grid.all_tiles()
        }
        subscriber = session.declare_subscriber(truth_key, drops.guarded(on_truth))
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
    return run_node(
        args,
        lambda: load_tracker_config(args.tracker_config),
        lambda config, zenoh_config, stop: main(config, zenoh_config, args.swarm, stop),
        log,
    )
