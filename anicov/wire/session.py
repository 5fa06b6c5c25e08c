"""The Zenoh session configuration every anicov process uses.

Every process takes the same flags (:func:`add_zenoh_arguments`) and builds its
``zenoh.Config`` with :func:`make_config`. Multicast scouting is always disabled: peers
find each other only through explicit ``--connect`` / ``--listen`` endpoints (e.g.
``tcp/127.0.0.1:7447``, or ``tls/127.0.0.1:7447`` with the mutual TLS of a secured run's
``--config``), so tests and runs on one machine never cross-talk.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Sequence
from pathlib import Path

import zenoh

from anicov.fields import PROSE, InputError
from anicov.wire.keys import validate_swarm

MODES = ("peer", "client", "router")
DEFAULT_SWARM = "default"
CLIENT_CONNECT_TIMEOUT_S = 10.0
#: Link lease, seconds. Zenoh's default is 10 s: a hung (SIGSTOPped) agent went unnoticed
#: that long. 2 s was too short for a lossy radio: with 10 % loss and 200 ms of round trip
#: a TCP retransmission backs off past 2 s now and then, and healthy robots lost their
#: liveliness over and over (bench/faults.md, "Lossy and slow links").
LEASE_S = 4.0
#: Largest Zenoh batch, bytes (Zenoh's default 65535; the smaller of the two ends' is used).
#: A receiver's lease restarts only when a whole batch has arrived, and a 64 KiB batch
#: takes 4 s over a 128 kbit/s radio: longer than the lease, so healthy robots lost their
#: liveliness (bench/faults.md, "Lossy and slow links").
BATCH_SIZE_BYTES = 4096
#: Kernel send buffer of every TCP link, bytes, unless the config file sets one (Linux
#: doubles it; its own default grows to megabytes; None: the kernel's). Under a bandwidth
#: cap the backlog waited in this buffer, in arrival order, where Zenoh can neither drop
#: it nor put a command before a status: the router's poses toward a robot arrived seconds
#: old, and a robot whose uplink was saturated lost its liveliness (bench/faults.md).
TCP_SNDBUF_BYTES: int | None = 4096
#: Linux's first retransmission timeout and the ceiling of its backoff, seconds (TCP_RTO_MIN,
#: TCP_RTO_MAX), from which ``net.ipv4.tcp_retries2`` becomes a time bound.
TCP_RTO_MIN_S, TCP_RTO_MAX_S = 0.2, 120.0


def tcp_retries_bound_s(retries: int) -> float:
    """How long Linux retransmits before it gives up, seconds, at ``tcp_retries2 = retries``.

    The kernel's ``tcp_model_timeout``: the time the oldest unacknowledged segment may
    wait, as if each timeout doubled from :data:`TCP_RTO_MIN_S` up to
    :data:`TCP_RTO_MAX_S`. At the default, 15, about 924.6 s.
    """
    doublings = int(math.log2(TCP_RTO_MAX_S / TCP_RTO_MIN_S))
    if retries <= doublings:
        return ((2 << retries) - 1) * TCP_RTO_MIN_S
    return ((2 << doublings) - 1) * TCP_RTO_MIN_S + (retries - doublings) * TCP_RTO_MAX_S


def tcp_retries_beyond(seconds: float) -> int:
    """The smallest ``net.ipv4.tcp_retries2`` whose time bound exceeds ``seconds``.

    Zenoh closes a link whose lease expired by flushing it, and over TLS that flush
    waits on a socket to a peer that is gone (a robot out of radio range, a container cut
    off by ``docker network disconnect``) until the kernel gives up
    (:func:`tcp_retries_bound_s`): until then the router keeps the peer's liveliness
    token, and the survivors keep it as a neighbour. Bounded just past :data:`LEASE_S`,
    a socket fails only once Zenoh's lease would have dropped the session anyway
    (docs/wire.md#session).
    """
    retries = 0
    while tcp_retries_bound_s(retries) <= seconds:
        retries += 1
    return retries


#: ``net.ipv4.tcp_retries2`` of every network namespace a deployment makes (compose), and
#: the value docs/routers.md asks of hosts: 4, a bound of 6.2 s, just past the lease.
TCP_RETRIES2 = tcp_retries_beyond(LEASE_S)
#: Batches a router queues per link at the priorities it forwards to the wired side only
#: (:data:`ROUTER_WIRED_PRIORITIES`: commands to the world, statuses and world statuses
#: to the launcher and the recorder; none of them goes to a robot), instead of Zenoh's 2.
#: Thirty agents' commands reach the router at once each tick: with 2 batches, whenever
#: the router's sending thread was not scheduled within Zenoh's 1 ms wait before a drop,
#: the recorder lost commands the world got (bench/results/chaos.md). The priorities that
#: do reach robots (poses, sensor states) keep 2, so a slow robot's queue stays short.
ROUTER_WIRED_QUEUE_BATCHES = 16
ROUTER_WIRED_PRIORITIES = ("interactive_high", "interactive_low", "data_low", "background")
#: The certificate and key files of ``transport/link/tls`` (what each must hold), checked
#: by :func:`make_config` so that a missing or wrong file is one line naming its field.
TLS_FILES = {
    "root_ca_certificate": "certificate",
    "listen_certificate": "certificate",
    "listen_private_key": "private key",
    "connect_certificate": "certificate",
    "connect_private_key": "private key",
}


def add_zenoh_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--mode``, ``--connect``, ``--listen``, ``--config`` and ``--swarm`` to ``parser``."""
    group = parser.add_argument_group("zenoh")
    group.add_argument("--mode", choices=MODES, default="peer", help="Zenoh session mode")
    group.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable)",
    )
    group.add_argument(
        "--listen",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="endpoint to listen on, e.g. tcp/127.0.0.1:7448 (repeatable)",
    )
    group.add_argument("--config", metavar="FILE", help="Zenoh json5 config file (flags override)")
    group.add_argument(
        "--swarm",
        type=validate_swarm,
        default=DEFAULT_SWARM,
        metavar="NAME",
        help=f"swarm/run name, the first key chunk after anicov/ (default {DEFAULT_SWARM!r})",
    )


def make_config(
    mode: str = "peer",
    connect: Sequence[str] = (),
    listen: Sequence[str] = (),
    config_file: str | Path | None = None,
) -> zenoh.Config:
    """A Zenoh config with explicit endpoints and multicast scouting disabled.

    Parameters
    ----------
    mode : {"peer", "client", "router"}
    connect, listen : sequence of str
        Zenoh endpoints (``tcp/HOST:PORT``); they replace the file's lists when non-empty.
        A client given ``connect`` endpoints waits up to :data:`CLIENT_CONNECT_TIMEOUT_S`
        for one to accept (retrying every 0.1 to 1 s) instead of failing at once.
        Every session uses a link lease of :data:`LEASE_S` (keep-alives every quarter of
        it), so a peer that stops answering (a SIGSTOPped agent) loses its session, and
        with it its liveliness token, within about ``LEASE_S``; batches of at most
        :data:`BATCH_SIZE_BYTES` and, unless the file sets ``so_sndbuf`` in
        ``transport/link/tcp`` (``tcp/`` links) or ``transport/link/tls`` (``tls/``),
        TCP send buffers of :data:`TCP_SNDBUF_BYTES`, so a slow link neither starves the
        lease nor hoards stale samples (``docs/wire.md#session``); a router's queues of
        :data:`ROUTER_WIRED_QUEUE_BATCHES` at :data:`ROUTER_WIRED_PRIORITIES`.
    config_file : path, optional
        A json5 Zenoh config loaded first.

    Raises
    ------
    ValueError
        On an unknown mode, or a client with nowhere to connect to; an
        :class:`~anicov.fields.InputError` naming the field for an endpoint whose protocol
        the file's ``transport/link/protocols`` excludes, a TLS certificate or key file
        (:data:`TLS_FILES`) that is missing or holds no PEM block of its kind, or mutual
        TLS without the files it needs.
    """
    if mode not in MODES:
        raise ValueError(f"mode: expected one of {list(MODES)}, got {mode!r}")
    config = zenoh.Config.from_file(str(config_file)) if config_file else zenoh.Config()
    config.insert_json5("mode", json.dumps(mode))
    if connect:
        config.insert_json5("connect/endpoints", json.dumps(list(connect)))
        if mode == "client":  # wait for a router that is still starting, but not forever
            config.insert_json5("connect/timeout_ms", str(int(CLIENT_CONNECT_TIMEOUT_S * 1000)))
            config.insert_json5(
                "connect/retry",
                "{period_init_ms: 100, period_max_ms: 1000, period_increase_factor: 2}",
            )
    if listen:
        config.insert_json5("listen/endpoints", json.dumps(list(listen)))
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("transport/link/tx/lease", str(int(LEASE_S * 1000)))
    config.insert_json5("transport/link/tx/batch_size", str(BATCH_SIZE_BYTES))
    queues = _get(config, "transport/link/tx/queue/size")
    if mode == "router" and queues == _DEFAULT_QUEUE_SIZES:  # unless the file sets them
        config.insert_json5(
            "transport/link/tx/queue/size",
            json.dumps(
                {**queues, **dict.fromkeys(ROUTER_WIRED_PRIORITIES, ROUTER_WIRED_QUEUE_BATCHES)}
            ),
        )
    for link in ("tcp", "tls"):
        if TCP_SNDBUF_BYTES and _get(config, f"transport/link/{link}/so_sndbuf") is None:
            config.insert_json5(f"transport/link/{link}/so_sndbuf", str(TCP_SNDBUF_BYTES))
    if mode == "client" and not connect and not config_file:
        raise ValueError("connect: a client needs at least one --connect endpoint")
    try:
        _check_links(config, mode)
    except InputError as exc:
        raise InputError(
            f"{exc} (config file {config_file})" if config_file else str(exc), exc.kind
        ) from None
    return config


def _get(config: zenoh.Config, key: str):
    return json.loads(config.get_json(key))


_DEFAULT_QUEUE_SIZES = _get(zenoh.Config(), "transport/link/tx/queue/size")


def _check_links(config: zenoh.Config, mode: str) -> None:
    """The endpoints fit ``transport/link/protocols``; the TLS files are there and PEM."""
    protocols = _get(config, "transport/link/protocols")
    endpoints = {}
    for flow in ("connect", "listen"):
        listed = _get(config, f"{flow}/endpoints")
        default = isinstance(listed, dict)  # Zenoh's per-mode defaults (a peer listens)
        endpoints[flow] = [str(e) for e in ((listed.get(mode) if default else listed) or [])]
        for endpoint in endpoints[flow] if protocols else ():
            if endpoint.partition("/")[0] not in protocols:
                hint = f" (Zenoh's default for a {mode}; use --mode client)" if default else ""
                raise InputError(
                    f"{flow}: expected {' or '.join(f'{p}/' for p in protocols)} "
                    f"endpoints (transport.link.protocols is {protocols}), got "
                    f"{endpoint!r}{hint}"
                )
    tls = _get(config, "transport/link/tls")
    for field, what in TLS_FILES.items():
        if tls.get(field) is not None:
            PROSE.pem_file(tls[field], f"transport.link.tls.{field}", what)
    mutual = bool(tls.get("enable_mtls"))
    needed = {
        "listen": (
            "listen_certificate",
            "listen_private_key",
            *(("root_ca_certificate",) if mutual else ()),
        ),
        "connect": ("connect_certificate", "connect_private_key") if mutual else (),
    }
    for flow, fields in needed.items():
        if any(e.startswith("tls/") for e in endpoints[flow]):
            for field in fields:
                if tls.get(field) is None:
                    why = "mutual TLS (enable_mtls)" if mutual or flow == "connect" else "TLS"
                    raise InputError(
                        f"transport.link.tls.{field}: required for {why} on "
                        f"{flow} endpoints tls/..., missing",
                        kind="missing_field",
                    )


def router_config(listen: Sequence[str]) -> zenoh.Config:
    """Config of a router-mode session listening on ``listen`` (e.g. in tests, or a hub)."""
    if not listen:
        raise ValueError("listen: a router needs at least one endpoint to listen on")
    return make_config("router", listen=listen)


def config_from_args(args: argparse.Namespace) -> zenoh.Config:
    """:func:`make_config` from the flags of :func:`add_zenoh_arguments`."""
    return make_config(args.mode, args.connect, args.listen, args.config)
