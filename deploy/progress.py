r"""The live progress line of ``anicov run``.

On a terminal it is one line redrawn in place (``\r`` and erase-to-end-of-line) a few
times a second; otherwise, or with ``--no-progress``, it is a plain line every few wall
seconds, fit for a log file or CI. Announcements (events, and log records through
:class:`AnnounceHandler`) are printed on a line of their own without breaking the live
line.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from typing import TextIO

TTY_PERIOD_S = 0.2
PLAIN_PERIOD_S = 2.0
_ERASE = "\x1b[K"


@dataclass(frozen=True)
class Snapshot:
    """What the progress line shows.

    Attributes
    ----------
    sim_s : float
        Simulated time, seconds.
    cost : float
        Sum of the alive agents' reported cost terms (nan before the first status).
    alive, total : int
        Agents alive / robots in the scenario.
    max_offset_m : float
        Largest distance from an agent to its centroid, metres (nan if unknown).
    converged_for_s : float or None
        For how long the swarm has been converged, sim seconds; None when it is not.
    """

    sim_s: float
    cost: float
    alive: int
    total: int
    max_offset_m: float
    converged_for_s: float | None


def format_snapshot(snap: Snapshot) -> str:
    """``t 12.3 s | H 1.2346 | alive 3/3 | max|p-C| 0.012 m | converged 0.8 s``."""
    cost = "-" if math.isnan(snap.cost) else f"{snap.cost:.5g}"
    offset = "-" if math.isnan(snap.max_offset_m) else f"{snap.max_offset_m:.3f} m"
    state = "moving" if snap.converged_for_s is None else f"converged {snap.converged_for_s:.1f} s"
    return (
        f"t {snap.sim_s:7.2f} s | H {cost} | alive {snap.alive}/{snap.total} | "
        f"max|p-C| {offset} | {state}"
    )


class Progress:
    """Writes snapshots to ``stream``, live on a TTY, as periodic plain lines otherwise.

    Parameters
    ----------
    stream : text stream
        Usually ``sys.stderr``.
    live : bool
        Redraw one line in place (only sensible on a terminal).
    """

    def __init__(self, stream: TextIO, live: bool) -> None:
        self._stream = stream
        self._live = live
        self._period_s = TTY_PERIOD_S if live else PLAIN_PERIOD_S
        self._last_s = -math.inf
        self._line = ""

    def update(self, snap: Snapshot, force: bool = False) -> None:
        """Show ``snap`` if the refresh period has passed (or ``force``)."""
        now = time.monotonic()
        if not force and now - self._last_s < self._period_s:
            return
        self._last_s = now
        self._line = format_snapshot(snap)
        if self._live:
            self._stream.write(f"\r{self._line}{_ERASE}")
        else:
            self._stream.write(f"{self._line}\n")
        self._stream.flush()

    def announce(self, text: str) -> None:
        """Print ``text`` on its own line (the live line is redrawn below it)."""
        if self._live:
            self._stream.write(f"\r{text}{_ERASE}\n{self._line}")
        else:
            self._stream.write(f"{text}\n")
        self._stream.flush()

    def close(self) -> None:
        """End the live line."""
        if self._live and self._line:
            self._stream.write("\n")
            self._stream.flush()
        self._line = ""  # later announcements no longer redraw it


class AnnounceHandler(logging.Handler):
    """A logging handler that prints through :meth:`Progress.announce`.

    Installed instead of the plain stderr handler while the live line is on, so a log
    record never lands in the middle of the line.
    """

    def __init__(self, progress: Progress) -> None:
        super().__init__()
        self._progress = progress

    def emit(self, record: logging.LogRecord) -> None:
        """Announce the formatted ``record`` on its own line; failures go to :meth:`handleError`."""
        try:
            self._progress.announce(self.format(record))
        except Exception:  # logging must never raise
            self.handleError(record)
