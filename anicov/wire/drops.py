"""Counting what a process drops: bad payloads, unknown robots, stale or late data."""

from __future__ import annotations

import logging
import threading
from typing import Any, TypeVar

from anicov.wire.messages import WireError

_M = TypeVar("_M")


class DropCounter:
    """Per-process drop counts by kind; the first drop of each kind is logged at WARNING.

    Thread-safe: Zenoh callbacks run on their own threads.

    Parameters
    ----------
    logger : logging.Logger
        Where the first drop of each kind is reported.
    """

    def __init__(self, logger: logging.Logger) -> None:
        self._logger = logger
        self._lock = threading.Lock()
        self._counts: dict[str, int] = {}

    def drop(self, kind: str, detail: str) -> None:
        """Count one dropped input of ``kind``; ``detail`` says what and why (logged once)."""
        with self._lock:
            count = self._counts.get(kind, 0) + 1
            self._counts[kind] = count
        if count == 1:
            self._logger.warning(
                "dropped %s: %s (further drops of this kind are only counted)", kind, detail
            )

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
