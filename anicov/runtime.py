"""What every anicov process does the same way: log format, clean stop, steady schedule."""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator

LOG_FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"


def add_logging_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``--log-level {DEBUG,INFO,WARNING,ERROR}`` (default INFO)."""
    parser.add_argument(
        "--log-level",
        default="INFO",
        choices=("DEBUG", "INFO", "WARNING", "ERROR"),
        help="logging level (default INFO)",
    )


def configure_logging(level: str) -> None:
    """The project's standard log format on stderr."""
    logging.basicConfig(level=level, format=LOG_FORMAT)


@contextlib.contextmanager
def stop_on_signals(
    signals: tuple[signal.Signals, ...] = (signal.SIGINT, signal.SIGTERM),
) -> Iterator[threading.Event]:
    """An event set by SIGINT or SIGTERM, so a main loop can stop as an ordinary event.

    The previous handlers are restored on exit. Must be entered from the main thread.

    The handler only writes a byte to a pipe; a relay thread reads it and sets the event.
    A Python signal handler runs in the main thread between two bytecodes, possibly while
    that thread holds the event's own lock (inside ``stop.wait``, between two ticks):
    calling ``stop.set()`` there would wait for that lock forever, and the process would
    ignore every further SIGINT and SIGTERM (seen with 55 agents stopped at once).
    """
    stop = threading.Event()
    read_fd, write_fd = os.pipe()
    os.set_blocking(write_fd, False)

    def relay() -> None:
        while os.read(read_fd, 64):  # b"" once the write end is closed
            stop.set()

    def on_signal(*_) -> None:
        with contextlib.suppress(OSError):  # a full pipe already holds a wake-up
            os.write(write_fd, b"\0")

    relay_thread = threading.Thread(target=relay, name="signal-relay", daemon=True)
    relay_thread.start()
    previous = {sig: signal.signal(sig, on_signal) for sig in signals}
    try:
        yield stop
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        os.close(write_fd)
        relay_thread.join(timeout=5.0)
        if not relay_thread.is_alive():
            os.close(read_fd)


class Ticker:
    """A fixed-rate schedule on a monotonic clock, without drift.

    Tick ``k`` is due at ``start + k * period_s``; lateness does not shift later ticks. If
    the caller falls more than ``max_lag_ticks`` behind (a stall), the schedule restarts
    from now instead of bursting to catch up, and ``late_ticks`` counts the ticks skipped.

    Parameters
    ----------
    period_s : float
        Wall-clock period, seconds, > 0.
    max_lag_ticks : int
        Ticks the caller may fall behind before the schedule is reset.
    clock : callable
        Monotonic clock in seconds (``time.monotonic``; injectable for tests).
    """

    def __init__(
        self,
        period_s: float,
        max_lag_ticks: int = 10,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if not period_s > 0:
            raise ValueError(f"period_s: expected a number > 0, got {period_s!r}")
        self.period_s = float(period_s)
        self._max_lag_ticks = max_lag_ticks
        self._clock = clock
        self._start_s = clock()
        self._tick = 0
        self.late_ticks = 0

    def wait(self, stop: threading.Event) -> bool:
        """Block until the next tick is due; ``False`` if ``stop`` was set meanwhile."""
        self._tick += 1
        due_s = self._start_s + self._tick * self.period_s
        lag_s = self._clock() - due_s
        if lag_s > self._max_lag_ticks * self.period_s:
            skipped = int(lag_s / self.period_s)
            self.late_ticks += skipped
            self._start_s += skipped * self.period_s
            due_s = self._start_s + self._tick * self.period_s
        return not stop.wait(max(0.0, due_s - self._clock()))


def add_node_arguments(
    parser: argparse.ArgumentParser, description: str, config_option: str, config_help: str
) -> None:
    """Add the arguments of a node process (``anicov world``, ``anicov tracker``) to ``parser``.

    They are its required config file ``config_option``, the Zenoh flags and
    ``--log-level``; ``description`` becomes the parser's description.
    """
    from anicov.wire.session import add_zenoh_arguments  # here: this module imports no Zenoh

    parser.description = description
    parser.add_argument(config_option, required=True, metavar="FILE", help=config_help)
    add_zenoh_arguments(parser)
    add_logging_argument(parser)


def run_swarm_node(
    args: argparse.Namespace,
    load_config: Callable[[], object],
    node_main: Callable[..., int],
    log: logging.Logger,
) -> int:
    """:func:`run_node` for a process of one swarm: ``node_main(config, zenoh, swarm, stop)``.

    The world, the tracker and the density process take the swarm from ``--swarm``.
    """
    return run_node(
        args,
        load_config,
        lambda config, zenoh_config, stop: node_main(config, zenoh_config, args.swarm, stop),
        log,
    )


def run_node(
    args: argparse.Namespace,
    load_config: Callable[[], object],
    node_main: Callable[..., int],
    log: logging.Logger,
) -> int:
    """The one entry point of every process (``anicov agent``, ``world``, ``tracker``).

    Configures logging from ``args.log_level``, loads the process's config with
    ``load_config()`` and the Zenoh config from ``args``: a bad one (a missing file, a
    field that fails validation) is one logged line and exit code 2. Then runs
    ``node_main(config, zenoh_config, stop)`` until SIGINT/SIGTERM sets ``stop``, and
    returns its exit code; a Zenoh failure on the way (no router to connect to, say) is
    one logged line and exit code 1.
    """
    import zenoh  # here, so that the clock and signal helpers above import no Zenoh

    from anicov.ros2.transport import Ros2Unavailable
    from anicov.wire.session import config_from_args

    configure_logging(args.log_level)
    try:
        config = load_config()
        zenoh_config = config_from_args(args)
    except (OSError, ValueError, zenoh.ZError) as exc:
        log.error("%s", exc)
        return 2
    try:
        with stop_on_signals() as stop:
            return node_main(config, zenoh_config, stop)
    except zenoh.ZError as exc:
        log.error("zenoh: %s", exc)
        return 1
    except Ros2Unavailable as exc:  # the config asks for rclpy, which is not installed
        log.error("%s", exc)
        return 2
