"""Wait on a condition with a deadline: the one polling loop of the launcher, tests and benches.

A fixed sleep is never a synchronisation (a busy machine makes it too short, an idle one
too long); poll the condition instead, with a deadline that says what was awaited.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

POLL_PERIOD_S = 0.02


class WaitTimeout(AssertionError):
    """:func:`wait_for` gave up: the deadline passed, or its ``abort`` said why.

    An ``AssertionError`` so that a test waiting on a condition fails as a failed
    assertion, not as an error of the test's own code.

    Attributes
    ----------
    abort_reason : str or None
        What ``abort`` returned, or None when the deadline passed.
    """

    def __init__(self, message: str, abort_reason: str | None = None) -> None:
        super().__init__(message)
        self.abort_reason = abort_reason


def wait_for(
    predicate: Callable[[], Any],
    timeout_s: float,
    what: str = "a condition",
    interval_s: float = POLL_PERIOD_S,
    abort: Callable[[], Any] | None = None,
    details: Callable[[], str] | None = None,
) -> Any:
    """Poll ``predicate`` until it returns a truthy value, and return that value.

    Parameters
    ----------
    predicate : callable
        Checked every ``interval_s`` seconds; its exceptions propagate.
    timeout_s : float
        Deadline, seconds from the call.
    what : str
        What is awaited, for the failure message.
    interval_s : float
        Poll period, seconds.
    abort : callable, optional
        Checked after each miss; returns a reason to give up early (e.g. that a child
        exited), or a falsy value.
    details : callable, optional
        Text appended to the failure message (e.g. a container's logs).

    Raises
    ------
    WaitTimeout
        On the deadline or an abort, naming ``what`` (and the abort's reason).
    """
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        reason = abort() if abort is not None else None
        if reason or time.monotonic() >= deadline:
            message = (
                f"gave up waiting for {what}: {reason}"
                if reason
                else f"timed out after {timeout_s:g} s waiting for {what}"
            )
            if details is not None:
                message += f"\n{details()}"
            raise WaitTimeout(message, str(reason) if reason else None)
        time.sleep(interval_s)  # ok: poll interval inside a deadline loop
