"""Counting what a process drops: bad payloads, unknown robots, stale or late data."""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable
from typing import Any, TypeVar

from anicov.wire.messages import WireError

_M = TypeVar("_M")

#: The drop kind of an exception from our own per-sample code (a bug, not bad input).
HANDLER_ERROR = "handler_error"
#: How its log line starts; the tests fail on any such line (``tests/conftest.py``).
HANDLER_ERROR_LOG = "handler error"
#: At most one traceback per this many seconds; the others are counted into the next one.
HANDLER_ERROR_LOG_PERIOD_S = 1.0


class DropCounter:
    """Per-process drop counts by kind; the first drop of each kind is logged at WARNING.

    Thread-safe: Zenoh callbacks run on their own threads.

    Parameters
    ----------
    logger : logging.Logger
        Where the first drop of each kind is reported.
    clock : callable
        Monotonic clock, seconds (rate-limits the tracebacks of :meth:`guarded`).
    """

    def __init__(self, logger: logging.Logger, clock: Callable[[], float] = time.monotonic) -> None:
        self._logger = logger
        self._clock = clock
        self._lock = threading.Lock()
        self._counts: dict[str, int] = {}
        self._next_traceback_s = -math.inf
        self._untold = 0  # handler errors since the last traceback, not logged

    def _count(self, kind: str) -> int:
        with self._lock:
            count = self._counts.get(kind, 0) + 1
            self._counts[kind] = count
        return count

    def drop(self, kind: str, detail: str) -> None:
        """Count one dropped input of ``kind``; ``detail`` says what and why (logged once)."""
        if self._count(kind) == 1:
            self._logger.warning(
                "dropped %s: %s (further drops of this kind are only counted)", kind, detail
            )

    def guarded(self, handler: Callable[..., object]) -> Callable[..., None]:
        """``handler`` made safe as a Zenoh callback or per-sample step.

        Bad input is the handler's to count (:meth:`drop`, :meth:`decode`). An exception
        that escapes it is a bug in our own code: it is counted as
        :data:`HANDLER_ERROR` and logged at ERROR with its traceback, every time but at
        most once per :data:`HANDLER_ERROR_LOG_PERIOD_S` (the next line says how many
        were not shown), instead of killing the Zenoh thread. The arguments are passed
        through.
        """

        def safe(*args: Any) -> None:
            try:
                handler(*args)
            except Exception:
                self._count(HANDLER_ERROR)
                now_s = self._clock()
                with self._lock:
                    if now_s < self._next_traceback_s:
                        self._untold += 1
                        return
                    self._next_traceback_s = now_s + HANDLER_ERROR_LOG_PERIOD_S
                    untold, self._untold = self._untold, 0
                self._logger.exception(
                    "%s in %s%s",
                    HANDLER_ERROR_LOG,
                    getattr(handler, "__qualname__", handler),
                    f" ({untold} more since the last traceback)" if untold else "",
                )

        return safe

    def decode(self, message_type: type[_M], payload: Any, source: str) -> _M | None:
        """``message_type.decode(payload)``, or ``None`` after counting the drop.

        Parameters
        ----------
        message_type : type
            A message class of :mod:`anicov.wire.messages`.
        payload : bytes
            The raw payload.
        source : str
            Where it came from (a key expression), for the log.
        """
        try:
            return message_type.decode(payload)
        except WireError as exc:
            self.drop(exc.kind, f"{source}: {exc}")
            return None

    def snapshot(self) -> dict[str, int]:
        """A copy of the counts, kind -> number dropped so far."""
        with self._lock:
            return dict(self._counts)

    @property
    def total(self) -> int:
        """Number of drops of all kinds so far."""
        with self._lock:
            return sum(self._counts.values())
