"""When the density process publishes, and for which instant: pure, clocked by the truth.

Simulated time is the world's: the process reads it from the truth stamps
(``anicov/{swarm}/truth``), as the tracker does, so ``t = 0`` is the world's start and
the agents, whose clock is their own pose's stamp plus its age, read the same ``t``.
Between two truth frames the world's time is the newest stamp plus the wall time since it
came, times ``time_scale``.

- Before the first truth frame there is no time: nothing is published (the agents see
  no poses either, since the camera films the truth).
- The first truth frame, and a stamp that goes back (the world restarted: its time began
  again from 0), is a *jump*: a frame goes out at once, flagged, and the periodic
  schedule starts from there. So a restarted world's agents drop the old state at once.
- Then a frame every ``1 / publish_rate_hz`` simulated seconds: the mixture's state at
  the world's time, with its rates. Stamps never go back between two jumps (the wall
  clock's jitter between truth frames is absorbed).
- No truth for ``truth_timeout_s`` (simulated, on the wall clock: the world hangs or
  died): the clock is lost and nothing is published until the truth comes back (the
  agents flag their density stale and keep extrapolating the last frame); a truth that
  continues the old time resumes the schedule without a jump.

Times here are the caller's monotonic clock, seconds, passed as arguments.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from anicov.geometry import DensityState, MovingMixture


@dataclass(frozen=True, eq=False)
class Publication:
    """One frame to publish: the state at the world's time, and whether it is a jump."""

    state: DensityState
    jump: bool


class DensitySchedule:
    """The density process's clock and publication schedule.

    Parameters
    ----------
    mixture : MovingMixture
        phi(q, t), t in the world's simulated seconds.
    publish_rate_hz : float
        Frames per simulated second, > 0.
    time_scale : float
        Simulated seconds per second of the caller's clock, > 0.
    truth_timeout_s : float
        Simulated seconds without truth after which the clock is lost, > 0.
    """

    def __init__(
        self,
        mixture: MovingMixture,
        publish_rate_hz: float,
        time_scale: float,
        truth_timeout_s: float,
    ) -> None:
        self._mixture = mixture
        self._scale = float(time_scale)
        self._period_s = 1.0 / (publish_rate_hz * time_scale)
        self._timeout_s = truth_timeout_s / time_scale
        self._anchor: tuple[float, float] | None = None  # newest (stamp_s, received at)
        self._jump = False
        self._next_s = math.inf
        self._last_t_s = -math.inf
        #: Times the truth's stamps went back (the world restarted).
        self.restarts = 0

    @property
    def jump_pending(self) -> bool:
        """Whether a jump waits to be published (publish at once)."""
        return self._jump

    def on_truth(self, stamp_s: float, now_s: float) -> None:
        """Take a truth frame's ``stamp_s`` (simulated s) received at ``now_s``."""
        anchor = self._anchor
        if anchor is None or stamp_s < anchor[0]:
            self.restarts += anchor is not None
            self._jump = True
            self._last_t_s = -math.inf
        self._anchor = (float(stamp_s), float(now_s))

    def world_time(self, now_s: float) -> float | None:
        """The world's time at ``now_s``, simulated seconds; None without a clock."""
        anchor = self._anchor
        if anchor is None or now_s - anchor[1] > self._timeout_s:
            return None
        return anchor[0] + (now_s - anchor[1]) * self._scale

    def next_s(self, now_s: float) -> float:
        """When :meth:`due` may next give a frame (``now_s`` if a jump waits), caller's s."""
        if self._jump:
            return now_s
        return self._next_s

    def due(self, now_s: float) -> Publication | None:
        """The frame to publish at ``now_s``, if one is due and the world's clock runs.

        A due frame moves the schedule on by one period (from now after a stall or a
        jump, without bursts to catch up).
        """
        t_s = self.world_time(now_s)
        if t_s is None:
            return None
        # A wake-up a hair early (the waits' rounding) counts as on time.
        if not self._jump and now_s < self._next_s - 1e-3 * self._period_s:
            return None
        jump, self._jump = self._jump, False
        following = self._next_s + self._period_s
        self._next_s = now_s + self._period_s if jump or following <= now_s else following
        t_s = max(t_s, self._last_t_s)
        self._last_t_s = t_s
        return Publication(self._mixture.state(t_s), jump)
