"""The density process: publishes a scenario's moving density, clocked by the world.

Subscribes ``anicov/{swarm}/truth`` (:class:`~anicov.wire.TruthFrame`: only its stamp is
used, as the world's clock) and publishes :class:`~anicov.wire.DensityFrame` on
``anicov/{swarm}/density``: the mixture's state at the world's time with its rates,
every ``1 / publish_rate_hz`` simulated seconds and at once on a jump (the first truth
frame, a restarted world): :mod:`density.schedule`. Nothing is published before the
world's first truth frame, nor while the truth is silent for ``truth_timeout_s``. Bad
truth payloads are counted by kind and dropped. The config file format is in
:mod:`density.config`; start with ``python -m density --density-config FILE``. Once its
publisher and subscriber are declared it logs its ready line, ``density '<swarm>': ...``.
"""

from __future__ import annotations

import argparse
import logging
import threading
import time
from collections.abc import Callable

import zenoh

from anicov import wire
from anicov.runtime import add_node_arguments, run_swarm_node
from anicov.wire import DensityFrame, DropCounter, TruthFrame
from anicov.wire.qos import QOS
from density.config import DensityConfig, load_density_config
from density.schedule import DensitySchedule

log = logging.getLogger("density")

_POLL_S = 0.1  # the longest a wait lasts before it looks at the stop event again


def main(
    config: DensityConfig,
    zenoh_config: zenoh.Config,
    swarm: str,
    stop: threading.Event,
    clock: Callable[[], float] = time.monotonic,
) -> int:
    """Run the density process until ``stop`` is set; returns the exit code (0).

    Parameters
    ----------
    config : DensityConfig
    zenoh_config : zenoh.Config
        From :func:`anicov.wire.session.make_config`.
    swarm : str
        Swarm/run name of the key expressions.
    stop : threading.Event
        Set (e.g. by SIGINT/SIGTERM) to stop cleanly.
    clock : callable
        Monotonic clock, seconds.
    """
    drops = DropCounter(log)
    schedule = DensitySchedule(
        config.mixture, config.publish_rate_hz, config.time_scale, config.truth_timeout_s
    )
    lock = threading.Lock()
    wake = threading.Event()  # set by a truth frame that makes a jump
    truth_key = wire.truth_key(swarm)

    def on_truth(sample: zenoh.Sample) -> None:
        truth = drops.decode(TruthFrame, sample.payload.to_bytes(), truth_key)
        if truth is None:
            return
        with lock:
            schedule.on_truth(truth.stamp_s, clock())
            if schedule.jump_pending:
                wake.set()

    published = jumps = 0
    clock_running = False
    with zenoh.open(zenoh_config) as session:
        # Wire QoS (anicov.wire.qos): a whole state superseded by the next, so DROP;
        # express, so a jump goes at once.
        publisher = session.declare_publisher(wire.density_key(swarm), **QOS["density"].publisher())
        subscriber = session.declare_subscriber(truth_key, drops.guarded(on_truth))
        ready = session.liveliness().declare_token(wire.ready_key(swarm, "density"))
        log.info(
            "density %r: %d components, %g frames/s (simulated), clocked by %s",
            swarm,
            len(config.mixture.bumps),
            config.publish_rate_hz,
            truth_key,
        )
        while not stop.is_set():
            wake.clear()
            with lock:
                now_s = clock()
                publication = schedule.due(now_s)
                running = schedule.world_time(now_s) is not None
                wait_s = schedule.next_s(now_s) - now_s
            if running != clock_running:
                clock_running = running
                if running:
                    log.info("the world's clock runs: publishing")
                elif published:
                    log.warning(
                        "no truth for %g s (simulated): the world's clock is lost; "
                        "publishing paused",
                        config.truth_timeout_s,
                    )
            if publication is not None:
                frame = DensityFrame.from_state(publication.state, published, publication.jump)
                publisher.put(frame.encode())
                published += 1
                if publication.jump:
                    jumps += 1
                    log.info("jump announced at t = %.3f s (seq %d)", frame.stamp_s, frame.seq)
            wake.wait(min(max(wait_s, 0.0), _POLL_S))
        subscriber.undeclare()
        ready.undeclare()
        publisher.undeclare()
    log.info(
        "density stopped after %d frames (%d jumps, %d world restarts); drops %s",
        published,
        jumps,
        schedule.restarts,
        drops.snapshot(),
    )
    return 0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``anicov density`` / ``python -m density``."""
    add_node_arguments(
        parser,
        "The density process: publishes the scenario's moving density, clocked by the world.",
        "--density-config",
        "density config JSON file (format: density.config)",
    )


def run(args: argparse.Namespace) -> int:
    """Entry point of ``anicov density``: runs until SIGINT/SIGTERM; 0, or 2 on bad input."""
    return run_swarm_node(args, lambda: load_density_config(args.density_config), main, log)
