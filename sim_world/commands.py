"""The robots' newest commands, halts and sensor set points (pure).

The newest velocity command of each robot, which robots are halted, and the newest
sensor set point of each robot.
"""

from __future__ import annotations

import numpy as np

from anicov.wire import Command


class CommandTable:
    """Holds the newest command per robot; a robot without a fresh one is halted.

    A command is "fresh" while its age (world time since it was received) is at most
    ``timeout_s``; a dead controller must not leave its robot driving. Commands may arrive
    out of order: one whose ``seq`` is not newer than the held one is refused, unless the
    held one has expired (a restarted agent counts from 0 again).

    An accepted command carrying ``sensor_theta_rad`` replaces the robot's sensor set
    point, which, unlike the velocity, does not expire: a turret whose controller died
    completes its last slew and holds there. Whether the robot has a turret is not the
    table's business (see :func:`~sim_world.dynamics.step_mounts`).

    Not thread-safe: the caller serialises :meth:`offer` and :meth:`controls`.

    Parameters
    ----------
    ids : array_like of int, shape (n,)
        The robots of the world, in state order.
    law : str
        The only law accepted (the world's model).
    timeout_s : float
        Command timeout, seconds of world time, > 0.
    """

    def __init__(self, ids, law: str, timeout_s: float) -> None:
        self._row = {int(robot): row for row, robot in enumerate(np.asarray(ids).reshape(-1))}
        self._law = law
        self._timeout_s = float(timeout_s)
        n = len(self._row)
        self._seq = np.full(n, -1, dtype=np.int64)
        self._received_s = np.full(n, -np.inf)
        self._controls = np.zeros((n, 2))
        self._set_points = np.full(n, np.nan)

    def offer(self, command: Command, now_s: float) -> str | None:
        """Take ``command`` received at world time ``now_s``, seconds.

        Returns
        -------
        str or None
            ``None`` if accepted, else the drop kind: ``"unknown_robot"``, ``"wrong_law"``
            or ``"out_of_order"``.
        """
        row = self._row.get(command.robot)
        if row is None:
            return "unknown_robot"
        if command.law != self._law:
            return "wrong_law"
        fresh = now_s - self._received_s[row] <= self._timeout_s
        if fresh and command.seq <= self._seq[row]:
            return "out_of_order"
        self._seq[row] = command.seq
        self._received_s[row] = now_s
        self._controls[row] = command.controls
        if command.sensor_theta_rad is not None:
            self._set_points[row] = command.sensor_theta_rad
        return None

    def set_points(self) -> np.ndarray:
        """Newest sensor set point of each robot (a copy), radians, shape (n,); NaN: none yet."""
        return self._set_points.copy()

    def controls(self, now_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Controls to apply at world time ``now_s``.

        Returns
        -------
        controls : ndarray, shape (n, 2)
            The held command of each fresh robot, zeros for halted ones.
        halted : ndarray of bool, shape (n,)
            Robots without a fresh command.
        """
        halted = now_s - self._received_s > self._timeout_s
        return np.where(halted[:, None], 0.0, self._controls), halted
