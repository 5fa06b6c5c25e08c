"""The world simulator process: integrates the robots from their commands, publishes truth.

Subscribes ``anicov/{swarm}/cmd/*`` (:class:`~anicov.wire.Command`), integrates the
dynamics at the fixed physics rate on a drift-free monotonic schedule (wall period
``dt_s / time_scale``; simulation time is exactly ``steps * dt_s`` from 0), publishes a
:class:`~anicov.wire.TruthFrame` on ``anicov/{swarm}/truth`` every ``truth_every_steps``
steps (and one at time 0) and a :class:`~anicov.wire.WorldStatus` on
``anicov/{swarm}/world/status`` every ``status_period_s`` of simulation time.

A robot whose newest command is older than ``command_timeout_s`` (world time since
receipt) is halted. Bad commands (bad payload, unknown robot, wrong law, key/robot
mismatch, out of order) are counted by kind and dropped. The config file format is in
:mod:`sim_world.config`; start with ``python -m sim_world --world-config FILE ...``.
"""

from __future__ import annotations

import argparse
import logging
import threading

import numpy as np
import zenoh

from anicov import wire
from anicov.wire import Command, DropCounter, TruthFrame, WireError, WorldStatus
from anicov.wire.runtime import Ticker, add_logging_argument, run_node
from anicov.wire.session import add_zenoh_arguments
from sim_world.commands import CommandTable
from sim_world.config import WorldConfig, load_world_config
from sim_world.dynamics import WorldState, collisions, step

log = logging.getLogger("sim_world")


class _Inbox:
    """Command intake shared by the Zenoh callback thread and the physics loop."""

    def __init__(self, config: WorldConfig, swarm: str, drops: DropCounter) -> None:
        self._swarm = swarm
        self._drops = drops
        self._lock = threading.Lock()
        self._table = CommandTable(config.initial.ids, config.model, config.command_timeout_s)
        self.now_s = 0.0
        self.accepted = 0

    def on_sample(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        try:
            key_robot = wire.robot_of_key(key, self._swarm, "cmd")
        except WireError as exc:
            self._drops.drop(exc.kind, str(exc))
            return
        command = self._drops.decode(Command, sample.payload.to_bytes(), key)
        if command is None:
            return
        if command.robot != key_robot:
            self._drops.drop("key_mismatch", f"{key}: carries a command for robot {command.robot}")
            return
        with self._lock:
            refused = self._table.offer(command, self.now_s)
            self.accepted += refused is None
        if refused:
            self._drops.drop(refused, f"{key}: seq {command.seq}, law {command.law!r}")

    def controls(self, now_s: float) -> tuple[np.ndarray, np.ndarray]:
        with self._lock:
            self.now_s = now_s
            return self._table.controls(now_s)


def _truth(state: WorldState, stamp_s: float, seq: int, radius_m: float) -> TruthFrame:
    return TruthFrame(
        stamp_s=stamp_s,
        seq=seq,
        radius_m=radius_m,
        ids=state.ids,
        x_m=state.xy_m[:, 0],
        y_m=state.xy_m[:, 1],
        theta_rad=state.theta_rad,
    )


def main(
    config: WorldConfig,
    zenoh_config: zenoh.Config,
    swarm: str,
    stop: threading.Event,
) -> int:
    """Run the world until ``stop`` is set; returns the exit code (0).

    Parameters
    ----------
    config : WorldConfig
        Validated scenario settings.
    zenoh_config : zenoh.Config
        From :func:`anicov.wire.session.make_config`.
    swarm : str
        Swarm/run name of the key expressions.
    stop : threading.Event
        Set (e.g. by SIGINT/SIGTERM) to stop cleanly.
    """
    drops = DropCounter(log)
    inbox = _Inbox(config, swarm, drops)
    state, steps, status_seq = config.initial, 0, 0
    every = config.truth_every_steps
    contacts: set[tuple[int, int]] = set()
    next_status_s = config.status_period_s
    with zenoh.open(zenoh_config) as session:
        truth_pub = session.declare_publisher(wire.truth_key(swarm))
        status_pub = session.declare_publisher(wire.world_status_key(swarm))
        subscriber = session.declare_subscriber(
            wire.cmd_wildcard(swarm), drops.guarded(inbox.on_sample)
        )
        log.info(
            "world %r: %d robots, %s, %.0f Hz physics, time scale %g",
            swarm,
            len(state.ids),
            config.model,
            config.physics_rate_hz,
            config.time_scale,
        )
        truth_pub.put(_truth(state, 0.0, 0, config.radius_m).encode())
        ticker = Ticker(config.dt_s / config.time_scale)
        while ticker.wait(stop):
            controls, halted = inbox.controls(steps * config.dt_s)
            state = step(state, controls, config.dt_s, config.model, config.limits, config.region)
            steps += 1
            now_s = steps * config.dt_s
            contacts.update(map(tuple, collisions(state, config.radius_m).tolist()))
            if steps % every == 0:
                truth_pub.put(_truth(state, now_s, steps // every, config.radius_m).encode())
            if now_s >= next_status_s - 1e-9:
                status = WorldStatus(
                    stamp_s=now_s,
                    seq=status_seq,
                    halted=state.ids[halted],
                    collisions=sorted(contacts),
                    drops=drops.snapshot(),
                    counters={
                        "steps": steps,
                        "commands": inbox.accepted,
                        "truth_frames": steps // every + 1,
                        "late_ticks": ticker.late_ticks,
                    },
                )
                status_pub.put(status.encode())
                status_seq += 1
                contacts.clear()
                next_status_s += config.status_period_s
        subscriber.undeclare()
    log.info(
        "world stopped at t = %.3f s after %d steps; drops %s",
        steps * config.dt_s,
        steps,
        drops.snapshot(),
    )
    return 0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``anicov world`` / ``python -m sim_world``."""
    parser.description = "The world simulator: integrates the robots from their commands."
    parser.add_argument(
        "--world-config",
        required=True,
        metavar="FILE",
        help="world config JSON file (format: sim_world.config)",
    )
    add_zenoh_arguments(parser)
    add_logging_argument(parser)


def run(args: argparse.Namespace) -> int:
    """Entry point of ``anicov world``: runs until SIGINT/SIGTERM; 0, or 2 on bad input."""
    return run_node(args, lambda: load_world_config(args.world_config), main, log)
