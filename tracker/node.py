"""The tracker process: films the world's truth and publishes tiled pose frames.

Subscribes ``anicov/{swarm}/truth`` (:class:`~anicov.wire.TruthFrame`), turns it into
camera frames on simulation time (:mod:`tracker.frames`) and publishes, for every frame,
one :class:`~anicov.wire.PoseFrame` per tile on ``anicov/{swarm}/poses/{tx}/{ty}``,
empty tiles included. Bad truth payloads are counted by kind and dropped. The config file
format is in :mod:`tracker.config`; start with ``python -m tracker --tracker-config FILE``.
"""

from __future__ import annotations

import logging
import queue
import threading

import numpy as np
import zenoh

from anicov import wire
from anicov.wire import DropCounter, TruthFrame
from tracker.config import TrackerConfig
from tracker.frames import FrameMaker

log = logging.getLogger("tracker")

INBOX_FRAMES = 1000
_POLL_S = 0.1  # how often an idle loop looks at the stop event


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
    inbox: queue.Queue[TruthFrame] = queue.Queue(maxsize=INBOX_FRAMES)
    truth_key = wire.truth_key(swarm)

    def on_truth(sample: zenoh.Sample) -> None:
        truth = drops.decode(TruthFrame, sample.payload.to_bytes(), truth_key)
        if truth is None:
            return
        try:
            inbox.put_nowait(truth)
        except queue.Full:
            drops.drop("overflow", f"{INBOX_FRAMES} truth frames waiting: the tracker is late")

    maker = FrameMaker(config.camera, config.grid, np.random.default_rng(config.seed))
    frames = 0
    with zenoh.open(zenoh_config) as session:
        publishers = {
            tile: session.declare_publisher(wire.pose_key(swarm, *tile))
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
            try:
                truth = inbox.get(timeout=_POLL_S)
            except queue.Empty:
                continue
            for frame in maker.on_truth(truth):
                for pose_frame in frame:
                    publishers[pose_frame.tile].put(pose_frame.encode())
                frames += 1
        subscriber.undeclare()
    log.info(
        "tracker stopped after %d frames (%d skipped, %d world restarts); drops %s",
        frames,
        maker.skipped_frames,
        maker.restarts,
        drops.snapshot(),
    )
    return 0
