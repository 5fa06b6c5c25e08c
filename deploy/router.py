"""``anicov router``: a router-mode Zenoh session on explicit endpoints, and nothing else.

The hub of a run: every anicov process connects to it as a client (``--mode client
--connect tcp/HOST:PORT``), with multicast scouting off. ``anicov run`` opens the same
kind of session inside the launcher on a free loopback port (:func:`open_router`), so a
run needs no server installed; this command is for runs spread over several launchers
or machines (``anicov run --connect ...``), and for a swarm on several routers, one per
host (``--connect`` to the other routers: ``anicov run --routers K``, ``anicov compose
--routers K``, docs/routers.md). With the ``router.json5`` of :mod:`deploy.security` it
listens on ``tls/`` endpoints only, with mutual TLS (docs/security.md).

Zenoh's own log goes to stderr at level ``error``, or as the environment variable
``RUST_LOG`` says (e.g. ``RUST_LOG=zenoh::net::routing::interceptor::access_control=trace``
logs every message the access control passes, which :mod:`deploy.traffic` counts).
"""

from __future__ import annotations

import argparse
import json
import logging
import socket
import sys
from collections.abc import Sequence
from pathlib import Path

import zenoh

from anicov.fields import InputError
from anicov.runtime import add_logging_argument, configure_logging, stop_on_signals
from anicov.wire.session import make_config

log = logging.getLogger("anicov.router")
LOOPBACK = "127.0.0.1"
OPEN_ATTEMPTS = 5
WAKE_S = 0.2  # how often the main thread wakes to run a pending signal handler


def free_loopback_port() -> int:
    """A TCP port on the loopback interface that the kernel just reported free."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind((LOOPBACK, 0))
        return probe.getsockname()[1]


def free_loopback_endpoint(scheme: str = "tcp") -> str:
    """``<scheme>/127.0.0.1:PORT`` (``tcp`` or ``tls``), a loopback endpoint to listen on.

    PORT is :func:`free_loopback_port`.
    """
    return f"{scheme}/{LOOPBACK}:{free_loopback_port()}"


def config_scheme(config_file: str | Path | None) -> str:
    """The protocol a router opened from ``config_file`` listens with by default.

    ``tls`` when its ``transport/link/protocols`` admits no ``tcp`` (the configs of
    :mod:`deploy.security`), else ``tcp``.
    """
    if not config_file:
        return "tcp"
    protocols = json.loads(
        zenoh.Config.from_file(str(config_file)).get_json("transport/link/protocols")
    )
    return protocols[0] if protocols and "tcp" not in protocols else "tcp"


def open_router(
    listen: Sequence[str] = (), config_file: str | Path | None = None, connect: Sequence[str] = ()
) -> tuple[zenoh.Session, list[str]]:
    """A router-mode session listening on ``listen``, or on a free loopback port.

    ``config_file`` is a json5 Zenoh config loaded first (e.g. the authentication, access
    control and mutual TLS of :mod:`deploy.security`); the endpoints still come from
    ``listen``. The free port is a ``tls/`` endpoint if the file allows only TLS links
    (:func:`config_scheme`), else ``tcp/``.
    ``connect`` are other routers to link to; the session opens whether or not they are
    up yet, and Zenoh keeps dialling them (and dials again after a link is lost).

    The free port is probed, then bound by Zenoh; should another process take it in
    between, a new port is tried (up to :data:`OPEN_ATTEMPTS` times).

    Returns
    -------
    session : zenoh.Session
        Open router session (close it, or use it as a context manager).
    endpoints : list of str
        The endpoints it listens on, for the clients' ``--connect``.
    """

    def config(endpoints: list[str]) -> zenoh.Config:
        return make_config("router", connect=connect, listen=endpoints, config_file=config_file)

    if listen:
        return zenoh.open(config(list(listen))), list(listen)
    scheme = config_scheme(config_file)
    for _ in range(OPEN_ATTEMPTS - 1):
        endpoint = free_loopback_endpoint(scheme)
        try:
            return zenoh.open(config([endpoint])), [endpoint]
        except zenoh.ZError:
            log.info("port of %s was taken meanwhile; trying another", endpoint)
    endpoint = free_loopback_endpoint(scheme)
    return zenoh.open(config([endpoint])), [endpoint]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``anicov router``."""
    parser.description = __doc__.splitlines()[0]
    parser.add_argument(
        "--listen",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="endpoint to listen on, e.g. tcp/0.0.0.0:7447, or tls/0.0.0.0:7447 "
        "with a secured --config (repeatable; default: a free port on "
        "127.0.0.1)",
    )
    parser.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="another router to link to, e.g. tcp/router-0:7447 (repeatable; "
        "dialled until it answers, and again after a lost link)",
    )
    parser.add_argument(
        "--config",
        metavar="FILE",
        help="json5 Zenoh config loaded first, e.g. router.json5 of "
        "python -m deploy.security (authentication, access control, "
        "mutual TLS)",
    )
    add_logging_argument(parser)


def run(args: argparse.Namespace) -> int:
    """Serve until SIGINT/SIGTERM; the exit code.

    0, 2 on bad input (a field of the config or an endpoint, named), or 1 if the endpoints
    cannot be bound.
    """
    configure_logging(args.log_level)
    zenoh.init_log_from_env_or("error")
    try:
        session, endpoints = open_router(args.listen, args.config, args.connect)
    except InputError as exc:
        log.error("%s", exc)
        return 2
    except (zenoh.ZError, ValueError) as exc:
        log.error("cannot open the router on %s: %s", args.listen or "loopback", exc)
        return 1
    with stop_on_signals() as stop, session:
        # The launcher and the tests wait for this line (the ros2 launch habit).
        print(f"router listening on {' '.join(endpoints)}", flush=True)
        # A timed wait, not stop.wait(): the kernel may hand SIGINT to one of Zenoh's
        # threads, and Python runs its handler only when the main thread wakes up; blocked
        # in an untimed wait it did not, and the router ignored SIGINT (1 stop in 10 hung).
        while not stop.wait(WAKE_S):
            pass
    log.info("router stopped")
    return 0


if __name__ == "__main__":
    _parser = argparse.ArgumentParser(prog="python -m deploy.router")
    add_arguments(_parser)
    sys.exit(run(_parser.parse_args()))
