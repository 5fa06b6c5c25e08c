"""Suite-wide: a test fails if our own code raised inside a guarded handler.

:meth:`anicov.wire.DropCounter.guarded` keeps a Zenoh thread alive when a per-sample
handler raises, logging the traceback (:data:`~anicov.wire.drops.HANDLER_ERROR_LOG`).
That is a bug, not bad input, so here it fails the test that caused it: a log record in
this process, or such a line in any file the test's processes wrote under its
``tmp_path`` (their logs, run folders). A test of the guard itself marks itself
``handler_errors_expected``.

Suite-wide too: the default run (``pytest`` with no path and no ``-m``, the README's
test command) leaves out the tests marked with one of :data:`OPT_IN_MARKERS`, the slow
and the environment-bound suites; ``.ci/run`` runs them after it, by marker. Naming a
path or giving ``-m`` selects what you named (docs/testing.md).
"""

from __future__ import annotations

import logging
from pathlib import Path

import pytest

from anicov.wire.drops import HANDLER_ERROR_LOG

#: Markers whose tests only run when asked for, by ``-m`` or by path: the slow suites,
#: those that need a Docker engine or root, and those that need the ROS 2 extra.
OPT_IN_MARKERS = ("slow", "docker", "netns", "soak", "ros2")

#: Files under a test's tmp_path that can hold a process's log lines.
LOG_SUFFIXES = (".log", ".stderr", ".stdout")


class _HandlerErrors(logging.Handler):
    """Collects the handler-error records logged in this process."""

    def __init__(self) -> None:
        super().__init__(logging.ERROR)
        self.messages: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        message = record.getMessage()
        if message.startswith(HANDLER_ERROR_LOG):
            self.messages.append(message)


def _logged_in_files(root: Path) -> list[str]:
    """``path: line`` for every handler-error line in the log files under ``root``."""
    found = []
    for path in sorted(root.rglob("*")):
        if path.suffix in LOG_SUFFIXES and path.is_file():
            for line in path.read_text(errors="replace").splitlines():
                if HANDLER_ERROR_LOG in line:
                    found.append(f"{path}: {line.strip()}")
    return found


def _default_run(config: pytest.Config) -> bool:
    """Whether pytest runs its ``testpaths`` with no ``-m`` (no path on the command line)."""
    return not config.option.markexpr and config.args_source is pytest.Config.ArgsSource.TESTPATHS


def pytest_report_header(config: pytest.Config) -> str | None:
    if _default_run(config):
        return f"default run: tests marked {', '.join(OPT_IN_MARKERS)} are deselected"
    return None


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if not _default_run(config):
        return
    kept: list[pytest.Item] = []
    opt_in: list[pytest.Item] = []
    for item in items:
        marked = any(item.get_closest_marker(name) for name in OPT_IN_MARKERS)
        (opt_in if marked else kept).append(item)
    if opt_in:
        config.hook.pytest_deselected(items=opt_in)
        items[:] = kept


@pytest.fixture(autouse=True)
def _no_handler_errors(request: pytest.FixtureRequest):
    catch = _HandlerErrors()
    root = logging.getLogger()
    root.addHandler(catch)
    try:
        yield
    finally:
        root.removeHandler(catch)
    if request.node.get_closest_marker("handler_errors_expected"):
        return
    found = list(catch.messages)
    tmp_path = request.node.funcargs.get("tmp_path")
    if isinstance(tmp_path, Path) and tmp_path.exists():
        found += _logged_in_files(tmp_path)
    if found:
        pytest.fail(
            "our own code raised in a guarded handler (a bug, see the traceback in "
            "the log):\n" + "\n".join(found[:10]),
            pytrace=False,
        )
