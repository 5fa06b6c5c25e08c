"""The world simulator process: integrates the robots from their commands, publishes truth.

The Zenoh shell of :class:`sim_world.world.World` (the physics, the truth and status
schedules and the contacts, pure and unit-tested).

Subscribes ``anicov/{swarm}/cmd/*`` (:class:`~anicov.wire.Command`), integrates the
dynamics at the fixed physics rate on a drift-free monotonic schedule (wall period
``dt_s / time_scale``; simulation time is exactly ``steps * dt_s`` from 0), publishes a
:class:`~anicov.wire.TruthFrame` on ``anicov/{swarm}/truth`` every ``truth_every_steps``
steps (and one at time 0) and a :class:`~anicov.wire.WorldStatus` on
``anicov/{swarm}/world/status`` every ``status_period_s`` of simulation time.

Zenoh queues the commands in a ring channel (no Python runs on its threads); the physics
loop takes them at the start of each step, so a command counts as received at the world
time of the first step it drives. A robot whose newest command is older than
``command_timeout_s`` (world time since receipt) is halted. Bad commands (bad payload,
unknown robot, wrong law, key/robot mismatch, out of order) are counted by kind and
dropped. An accepted command's ``sensor_theta_rad`` becomes the robot's turret set point
(:mod:`sim_world.dynamics`: the mounts are stepped with the robots every physics step,
and every truth frame carries their ``sensor_theta_rad``); for a robot without a turret
the set point is counted as dropped, kind ``no_turret``, and the velocity still applies.
The status counters are ``steps``, ``commands`` (accepted), ``commands_lost``
(missing from the ``seq`` run of a robot's accepted commands), ``command_ring_full``
(steps that found the ring full: its oldest commands may be lost, see :class:`_Inbox`),
``truth_frames`` and ``late_ticks``. The config file format is in
:mod:`sim_world.config`; start with ``python -m sim_world --world-config FILE ...``.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import threading
from collections.abc import Iterator

import numpy as np
import zenoh

from anicov import wire
from anicov.ros2.transport import open_transport
from anicov.runtime import Ticker, add_node_arguments, run_swarm_node
from anicov.wire import Command, DropCounter, WireError
from anicov.wire.qos import QOS
from sim_world.commands import CommandTable
from sim_world.config import WorldConfig, load_world_config
from sim_world.ros2_robots import Ros2Robots
from sim_world.world import World

log = logging.getLogger("sim_world")
COMMAND_RING = 1 << 14  # commands; about 3.4 s of 60 robots at 80 Hz (20 Hz at time scale 4)


class _Inbox:
    """The command intake of the physics loop: drained from a ring channel once per step.

    Every sample is examined, in arrival order: bad ones are counted by drop kind and
    :class:`~sim_world.commands.CommandTable` refuses the out-of-order ones, so the drop
    counts are exact per sample. Commands are not coalesced per robot before decoding: at
    the shipped rates a step almost never holds two commands of one robot (physics runs
    at 5 to 20 times the control rate), and older ones skipped undecoded would leave the
    bad ones among them uncounted.

    A command is received at the world time of the step that drains it, the first step it
    drives (its timeout runs from there). The ring keeps the newest :data:`COMMAND_RING`
    samples and never blocks the Zenoh threads: a world stalled for more than that many
    commands loses the oldest (bad ones among them go uncounted). :attr:`ring_full`
    counts the steps that took a whole ring's worth (it was, or became, full: possibly
    lost), :attr:`lost` the ``seq`` numbers skipped between two accepted commands of a
    robot (lost on the way, or in the ring; one overtaken by a newer command counts here
    and, when it comes, as ``out_of_order``); :attr:`accepted` the commands the table
    took.

    Parameters
    ----------
    config : WorldConfig
    swarm : str
    drops : DropCounter
        Where bad commands are counted, by kind.
    """

    def __init__(self, config: WorldConfig, swarm: str, drops: DropCounter) -> None:
        self._swarm = swarm
        self._drops = drops
        self._table = CommandTable(config.initial.ids, config.model, config.command_timeout_s)
        self._turrets = set(config.initial.ids[config.mounts.turret].tolist())
        self._last_seq: dict[int, int] = {}
        self._take = drops.guarded(self._offer)
        self.accepted = 0
        self.lost = 0
        self.ring_full = 0

    def _offer(self, sample: zenoh.Sample, now_s: float) -> None:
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
        self.accept(command, key, now_s)

    def accept(self, command: Command, key: str, now_s: float) -> None:
        """Offer a decoded ``command`` from ``key`` to the table, counting the outcome."""
        refused = self._table.offer(command, now_s)
        if refused:
            self._drops.drop(refused, f"{key}: seq {command.seq}, law {command.law!r}")
            return
        self.accepted += 1
        last = self._last_seq.get(command.robot, command.seq - 1)
        self.lost += max(0, command.seq - last - 1)  # (a restarted agent counts from 0)
        self._last_seq[command.robot] = command.seq
        if command.sensor_theta_rad is not None and command.robot not in self._turrets:
            self._drops.drop(
                "no_turret", f"{key}: a sensor set point for robot {command.robot}, no turret"
            )

    def controls(
        self, commands: zenoh.Subscriber | None, now_s: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Take the commands queued in ``commands``' channel, then the controls at ``now_s``.

        Takes at most :data:`COMMAND_RING` samples, so the drain ends even while commands
        arrive faster than they are taken (the rest waits for the next step). ``None``:
        the commands came by :meth:`accept` (ROS 2 robots).

        Returns
        -------
        controls : ndarray, shape (n, 2)
        halted : ndarray of bool, shape (n,)
            As :meth:`~sim_world.commands.CommandTable.controls`.
        """
        if commands is not None:
            for _ in range(COMMAND_RING):
                sample = commands.try_recv()
                if sample is None:
                    break
                self._take(sample, now_s)
            else:
                self.ring_full += 1
        return self._table.controls(now_s)

    def set_points(self) -> np.ndarray:
        """Sensor set points, radians, shape (n,), NaN: none.

        As :meth:`~sim_world.commands.CommandTable.set_points`.
        """
        return self._table.set_points()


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
    world = World(config)
    with zenoh.open(zenoh_config) as session, _ros2_robots(config, session, drops) as robots:
        # Wire QoS (anicov.wire.qos): truth is superseded every frame (DROP); a world
        # status carries the collisions since the last one, so it must arrive (BLOCK).
        truth_pub = session.declare_publisher(wire.truth_key(swarm), **QOS["truth"].publisher())
        status_pub = session.declare_publisher(
            wire.world_status_key(swarm), **QOS["world_status"].publisher()
        )
        commands = (
            session.declare_subscriber(
                wire.cmd_wildcard(swarm), zenoh.handlers.RingChannel(COMMAND_RING)
            )
            if robots is None
            else None
        )
        log.info(
            "world %r: %d robots, %s, %.0f Hz physics, time scale %g, interface %s",
            swarm,
            len(world.state.ids),
            config.model,
            config.physics_rate_hz,
            config.time_scale,
            config.interface,
        )
        truth = world.truth()
        truth_pub.put(truth.encode())
        published = {"truth": 1, "world_status": 0, "ros2_poses": 0}
        if robots is not None:
            published["ros2_poses"] += robots.publish_poses(truth)
        ticker = Ticker(config.dt_s / config.time_scale)
        while ticker.wait(stop):
            if robots is not None:
                for command in robots.commands(world.state, world.now_s):
                    inbox.accept(command, f"ros2 cmd_vel of robot {command.robot}", world.now_s)
            controls, halted = inbox.controls(commands, world.now_s)
            world.advance(controls, inbox.set_points())
            truth = world.truth()
            if truth is not None:
                truth_pub.put(truth.encode())
                published["truth"] += 1
                if robots is not None:
                    published["ros2_poses"] += robots.publish_poses(truth)
            status = world.status(
                halted,
                drops.snapshot(),
                {
                    "commands": inbox.accepted,
                    "commands_lost": inbox.lost,
                    "command_ring_full": inbox.ring_full,
                    "late_ticks": ticker.late_ticks,
                },
            )
            if status is not None:
                status_pub.put(status.encode())
                published["world_status"] += 1
        if commands is not None:
            commands.undeclare()
    log.info(
        "world stopped at t = %.3f s after %d steps, %d truth frames, %d statuses and %d "
        "ROS 2 poses published; drops %s",
        world.now_s,
        world.steps,
        published["truth"],
        published["world_status"],
        published["ros2_poses"],
        drops.snapshot(),
    )
    return 0


@contextlib.contextmanager
def _ros2_robots(
    config: WorldConfig, session: zenoh.Session, drops: DropCounter
) -> Iterator[Ros2Robots | None]:
    """The robots' ROS 2 faces with ``interface = "ros2"`` (closed after), else None."""
    if config.interface != "ros2":
        yield None
        return
    transport = open_transport(
        config.ros2.transport, "anicov_world", config.ros2.domain_id, session
    )
    try:
        yield Ros2Robots(
            transport, config.ros2, config.initial.ids, config.model, config.pose_rate_hz, drops
        )
    finally:
        transport.close()


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``anicov world`` / ``python -m sim_world``."""
    add_node_arguments(
        parser,
        "The world simulator: integrates the robots from their commands.",
        "--world-config",
        "world config JSON file (format: sim_world.config)",
    )


def run(args: argparse.Namespace) -> int:
    """Entry point of ``anicov world``: runs until SIGINT/SIGTERM (:func:`run_node`)."""
    return run_swarm_node(args, lambda: load_world_config(args.world_config), main, log)
