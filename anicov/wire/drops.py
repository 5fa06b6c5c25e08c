"""Counting what a process drops: bad payloads, unknown robots, stale or late data."""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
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
        """``handler`` made safe as a Zenoh callback or per-sample step: an unexpected
        exception is counted as ``"handler_error"`` (the first one logged with its
        traceback) instead of escaping. The arguments are passed through."""

        def safe(*args: Any) -> None:
            try:
                handler(*args)
            except Exception:
                if self._count("handler_error") == 1:
                    self._logger.exception("handler error (further ones are only counted)")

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
