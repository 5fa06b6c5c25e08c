"""Shared fixtures for integration tests: real processes over a real Zenoh session.

- ``zenoh_router``: a router-mode Zenoh session in the test process, listening on a free
  explicit loopback endpoint (``router.endpoint == "tcp/127.0.0.1:PORT"``); spawned
  processes join it with ``--mode client --connect <endpoint>`` (see ``router.client_args``).
- ``swarm``: a swarm name unique to the test, so runs never see each other's keys.
- ``spawn``: ``spawn("sim_world", "--world-config", path, ...)`` starts
  ``python -m sim_world ...`` in its own process group with stdout/stderr in files under
  the test's tmp dir, returning a :class:`Child`. At teardown every child still running
  gets SIGINT, then SIGTERM, then SIGKILL (each after a grace period), and the test fails
  if any process of their groups is left behind (no orphans).
- ``inbox``: ``inbox(key_expr)`` subscribes on the router session and collects decoded
  messages (an :class:`Inbox`).
Tests poll with :func:`deploy.waiting.wait_for` (never a fixed sleep) and take ports from
:func:`deploy.router.free_loopback_port`, as the launcher does.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import zenoh

from anicov.wire import WireError, decode_message
from anicov.wire.session import router_config
from deploy.router import free_loopback_endpoint
from deploy.waiting import wait_for

REPO_ROOT = Path(__file__).resolve().parents[2]
LOOPBACK = "127.0.0.1"
INTERRUPT_GRACE_S = 10.0
TERMINATE_GRACE_S = 5.0


@dataclass
class Router:
    """A router-mode Zenoh session of the test process."""

    endpoint: str
    session: zenoh.Session

    @property
    def client_args(self) -> list[str]:
        """Flags for a spawned process to join as a client."""
        return ["--mode", "client", "--connect", self.endpoint]


@pytest.fixture
def zenoh_router():
    """A router on ``tcp/127.0.0.1:<free port>``, closed at teardown."""
    for attempt in range(3):
        endpoint = free_loopback_endpoint()
        try:
            session = zenoh.open(router_config([endpoint]))
            break
        except zenoh.ZError:  # the port was taken between probe and bind
            if attempt == 2:
                raise
    try:
        yield Router(endpoint, session)
    finally:
        session.close()


@pytest.fixture
def swarm() -> str:
    """A swarm name unique to this test."""
    return f"test-{uuid.uuid4().hex[:10]}"


class Child:
    """A spawned ``python -m <module>`` process with its output in files."""

    def __init__(self, name: str, argv: list[str], log_dir: Path, env: dict[str, str]):
        self.name = name
        self.argv = argv
        self.stdout_path = log_dir / f"{name}.stdout"
        self.stderr_path = log_dir / f"{name}.stderr"
        self.stopped_by: str | None = None
        with open(self.stdout_path, "wb") as out, open(self.stderr_path, "wb") as err:
            self.popen = subprocess.Popen(
                argv,
                stdout=out,
                stderr=err,
                stdin=subprocess.DEVNULL,
                cwd=REPO_ROOT,
                env=env,
                start_new_session=True,
            )

    @property
    def pid(self) -> int:
        return self.popen.pid

    @property
    def alive(self) -> bool:
        return self.popen.poll() is None

    @property
    def returncode(self) -> int | None:
        return self.popen.poll()

    def stdout(self) -> str:
        return self.stdout_path.read_text(errors="replace")

    def stderr(self) -> str:
        return self.stderr_path.read_text(errors="replace")

    def tail(self, lines: int = 30) -> str:
        """The last lines of stderr then stdout, for failure messages."""
        text = []
        for label, content in (("stderr", self.stderr()), ("stdout", self.stdout())):
            if content.strip():
                body = "\n".join(content.splitlines()[-lines:])
                text.append(f"--- {self.name} {label} ---\n{body}")
        return "\n".join(text) or f"--- {self.name}: no output ---"

    def send(self, sig: signal.Signals) -> None:
        """Send ``sig`` to the process itself (not its group), if it still runs."""
        if self.alive:
            self.popen.send_signal(sig)

    def wait(self, timeout_s: float) -> int:
        """Wait for the process to end by itself (e.g. after :meth:`send`); its exit code.

        Raises ``subprocess.TimeoutExpired`` if it still runs after ``timeout_s``.
        """
        code = self.popen.wait(timeout=timeout_s)
        self.stopped_by = self.stopped_by or "exited"
        return code

    def stop(
        self,
        interrupt_grace_s: float = INTERRUPT_GRACE_S,
        terminate_grace_s: float = TERMINATE_GRACE_S,
    ) -> int:
        """SIGINT, then SIGTERM, then SIGKILL the group, each after a grace period.

        Returns the exit code; :attr:`stopped_by` records what ended it ("exited" if it had
        already ended, else the signal name).
        """
        if not self.alive:
            self.stopped_by = self.stopped_by or "exited"
            return self.popen.returncode
        for sig, grace_s in (
            (signal.SIGINT, interrupt_grace_s),
            (signal.SIGTERM, terminate_grace_s),
        ):
            self.send(sig)
            try:
                self.popen.wait(timeout=grace_s)
            except subprocess.TimeoutExpired:
                continue
            self.stopped_by = sig.name
            return self.popen.returncode
        self._kill_group()
        self.popen.wait()
        self.stopped_by = "SIGKILL"
        return self.popen.returncode

    def group_alive(self) -> bool:
        """Whether any process of the child's process group (e.g. its children) remains."""
        try:
            os.killpg(self.pid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:
            return True
        return True

    def _kill_group(self) -> None:
        try:
            os.killpg(self.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


class Spawner:
    """Starts children; at teardown stops them all and checks nothing is left behind."""

    def __init__(self, log_dir: Path) -> None:
        self.log_dir = log_dir
        self.children: list[Child] = []

    def __call__(
        self, module: str, *args: Any, name: str | None = None, env: dict[str, str] | None = None
    ) -> Child:
        """Start ``python -m module *args`` (``args`` are turned into strings)."""
        name = name or module.replace(".", "_")
        if any(child.name == name for child in self.children):
            name = f"{name}-{len(self.children)}"
        child_env = {**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})}
        argv = [sys.executable, "-m", module, *map(str, args)]
        child = Child(name, argv, self.log_dir, child_env)
        self.children.append(child)
        return child

    def died(self) -> str | None:
        """A description of the children that exited on their own, with their output."""
        dead = [c for c in self.children if not c.alive and c.stopped_by is None]
        if not dead:
            return None
        return "\n".join(f"{c.name} exited with {c.returncode}\n{c.tail()}" for c in dead)

    def logs(self) -> str:
        return "\n".join(child.tail() for child in self.children)

    def close(self) -> list[str]:
        """Stop every child; returns the problems found (orphans left behind)."""
        for child in self.children:
            child.stop()
        orphans = []
        for child in self.children:
            try:
                wait_for(lambda c=child: not c.group_alive(), 2.0, f"group of {child.name}")
            except AssertionError:
                child._kill_group()
                orphans.append(f"{child.name} (pgid {child.pid}) left processes behind")
        return orphans


@pytest.fixture
def spawn(tmp_path: Path, request: pytest.FixtureRequest):
    """A :class:`Spawner` whose children are stopped (and checked for orphans) at teardown."""
    spawner = Spawner(tmp_path)
    try:
        yield spawner
    finally:
        orphans = spawner.close()
        failed = getattr(request.node, "rep_call", None)
        if failed is not None and failed.failed:
            sys.stderr.write(f"\nlogs of spawned processes:\n{spawner.logs()}\n")
        assert not orphans, f"orphan processes: {orphans}"


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """Keep each phase's report on the item, so fixtures can tell the test failed."""
    outcome = yield
    report = outcome.get_result()
    setattr(item, f"rep_{report.when}", report)


class Inbox:
    """Decoded messages received on one key expression, in arrival order (thread-safe).

    Attributes
    ----------
    items : list of (str, message)
        ``(key, decoded message)``; payloads that fail to decode go to ``errors``.
    """

    def __init__(self, decoder: Callable[[bytes], Any]) -> None:
        self._decoder = decoder
        self._lock = threading.Lock()
        self.items: list[tuple[str, Any]] = []
        self.errors: list[tuple[str, WireError]] = []

    def on_sample(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        try:
            message = self._decoder(sample.payload.to_bytes())
        except WireError as exc:
            with self._lock:
                self.errors.append((key, exc))
            return
        with self._lock:
            self.items.append((key, message))

    def snapshot(self) -> list[tuple[str, Any]]:
        """A copy of the items received so far."""
        with self._lock:
            return list(self.items)

    def messages(self) -> list[Any]:
        """The decoded messages received so far."""
        return [message for _, message in self.snapshot()]

    def latest(self) -> Any | None:
        """The last message received, or None."""
        items = self.snapshot()
        return items[-1][1] if items else None

    def __len__(self) -> int:
        with self._lock:
            return len(self.items)


@pytest.fixture
def inbox(zenoh_router: Router):
    """``inbox(key_expr, decoder=decode_message) -> Inbox`` on the router session."""
    subscribers = []

    def subscribe(key_expr: str, decoder: Callable[[bytes], Any] = decode_message) -> Inbox:
        box = Inbox(decoder)
        subscribers.append(zenoh_router.session.declare_subscriber(key_expr, box.on_sample))
        return box

    yield subscribe
    for subscriber in subscribers:
        subscriber.undeclare()
