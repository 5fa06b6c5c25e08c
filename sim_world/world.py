"""The simulated world from one physics step to the next: pure, no Zenoh and no clock.

:class:`World` holds the robots' state and sensor mounts, steps them from the controls
the shell hands it, collects the contacts between two statuses, and says when a truth
frame and a status are due: a truth frame every ``truth_every_steps`` steps (and one at
time 0), a status every ``status_period_s`` of simulated time. The shell
(:mod:`sim_world.node`) only takes the commands in and puts what is due out.
"""

from __future__ import annotations

import numpy as np

from anicov.wire import TruthFrame, WorldStatus
from sim_world.config import WorldConfig
from sim_world.dynamics import collisions, step, step_mounts

#: Slack when comparing the simulated time with the next status time, seconds.
_TIME_SLACK_S = 1e-9


class World:
    """The robots of ``config`` at simulated time :attr:`now_s`.

    Parameters
    ----------
    config : WorldConfig
        Validated settings (initial state, mounts, model, limits, rates).
    """

    def __init__(self, config: WorldConfig) -> None:
        self._config = config
        self.state = config.initial
        self.sensor_rad = config.mounts.theta_rad
        self.steps = 0
        self._status_seq = 0
        self._next_status_s = config.status_period_s
        self._contacts: set[tuple[int, int]] = set()

    @property
    def now_s(self) -> float:
        """Simulated time, seconds: exactly ``steps * dt_s``."""
        return self.steps * self._config.dt_s

    @property
    def truth_frames(self) -> int:
        """Truth frames due so far (the one at time 0 included)."""
        return self.steps // self._config.truth_every_steps + 1

    def advance(self, controls: np.ndarray, set_points: np.ndarray) -> None:
        """One physics step.

        ``controls`` (n, 2) in the model's units, sensor ``set_points`` (n,) radians
        (NaN: none).
        """
        config = self._config
        self.state = step(
            self.state, controls, config.dt_s, config.model, config.limits, config.region
        )
        self.sensor_rad = step_mounts(
            config.mounts.kinds,
            self.sensor_rad,
            set_points,
            self.state.theta_rad,
            config.mounts.offset_rad,
            config.limits.max_sensor_rate_rad_s,
            config.dt_s,
        )
        self.steps += 1
        self._contacts.update(map(tuple, collisions(self.state, config.radius_m).tolist()))

    def truth(self) -> TruthFrame | None:
        """The truth frame of this step, if one is due."""
        if self.steps % self._config.truth_every_steps:
            return None
        state = self.state
        return TruthFrame(
            stamp_s=self.now_s,
            seq=self.steps // self._config.truth_every_steps,
            radius_m=self._config.radius_m,
            ids=state.ids,
            x_m=state.xy_m[:, 0],
            y_m=state.xy_m[:, 1],
            theta_rad=state.theta_rad,
            sensor_theta_rad=self.sensor_rad,
        )

    def status(
        self, halted: np.ndarray, drops: dict[str, int], counters: dict[str, int]
    ) -> WorldStatus | None:
        """The status of this step, if one is due.

        The robots ``halted`` (bool, (n,)), the contacts since the last status, ``drops``
        and the shell's ``counters`` (the world's own ``steps`` and ``truth_frames`` added).
        The contacts then start over.
        """
        if self.now_s < self._next_status_s - _TIME_SLACK_S:
            return None
        status = WorldStatus(
            stamp_s=self.now_s,
            seq=self._status_seq,
            halted=self.state.ids[halted],
            collisions=sorted(self._contacts),
            drops=drops,
            counters={"steps": self.steps, **counters, "truth_frames": self.truth_frames},
        )
        self._status_seq += 1
        self._contacts.clear()
        self._next_status_s += self._config.status_period_s
        return status
