"""Mutual TLS on real links (:mod:`deploy.security`, :mod:`deploy.tls`).

The router is a real ``anicov router`` process (``python -m deploy.router``) opened from
the generated ``router.json5`` on an explicit ``tls/127.0.0.1`` endpoint.

- Only a certificate the run CA signed gets in: a client with the right user and
  password but no certificate, a self-signed one, one from another CA, or on a plain
  ``tcp/`` link to the same port is refused at connection; a peer with a self-signed
  certificate opens but stays alone and reads nothing of the swarm. The other way round,
  a process refuses a router whose certificate another CA signed (a man in the middle).
- Nothing of the swarm is readable on the wire: a packet capture of the router's port
  on ``lo`` while the real world, tracker and two agents run shows none of the swarm's
  key strings, user names or passwords; the same capture of the same swarm on a plain
  ``tcp/`` link (authentication and ACL, no TLS) shows the key strings, which proves
  the capture sees the traffic. The capture is an ``AF_PACKET`` socket with a kernel
  port filter (:mod:`tests.integration.capture`), so it needs root (CAP_NET_RAW) and is
  skipped without it.
"""

from __future__ import annotations

import datetime as dt
import json
from collections.abc import Callable
from pathlib import Path

import pytest
import zenoh
from cryptography import x509
from cryptography.hazmat.primitives import hashes
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from anicov.wire import Status, alive_key, alive_wildcard, pose_key, pose_wildcard, status_key
from anicov.wire.session import make_config
from deploy import tls
from deploy.graph import agent_name, minimal
from deploy.router import free_loopback_port
from deploy.security import SecurityFiles, generate, swarm_wildcard
from deploy.waiting import wait_for

from .capture import LoopbackCapture
from .conftest import LOOPBACK, Inbox

pytestmark = pytest.mark.integration

ROBOTS = (2, 3)
STARTUP_S = 30.0  # interpreter start and imports on a loaded two-core machine
DELIVERY_S = 10.0
REFUSED_CONNECT_TIMEOUT_MS = 1000
ROUTER_ATTEMPTS = 3
STATUSES = 5  # per agent, before the capture is read
REGION = [[0.0, 0.0], [3.0, 0.0], [3.0, 2.0], [0.0, 2.0]]


def raw(payload: bytes) -> bytes:
    return payload


def start_router(
    spawn, files: SecurityFiles, scheme: str, before: Callable[[int], None] = lambda port: None
) -> str:
    """``anicov router`` on ``<scheme>/127.0.0.1:<free port>`` with ``files.router``.

    ``before(port)`` runs before the router starts (e.g. a capture of its port).
    """
    for _ in range(ROUTER_ATTEMPTS):  # the free port may be taken before the router binds it
        port = free_loopback_port()
        before(port)
        endpoint = f"{scheme}/{LOOPBACK}:{port}"
        router = spawn(
            "deploy.router", "--listen", endpoint, "--config", files.router, name="router"
        )
        wait_for(
            lambda r=router: "router listening" in r.stdout() or not r.alive,
            STARTUP_S,
            "the secured router to listen",
        )
        if router.alive:
            return endpoint
    raise AssertionError(f"the secured router did not start:\n{router.tail()}")


def password(files: SecurityFiles, user: str) -> str:
    for line in files.dictionary.read_text().splitlines():
        name, _, secret = line.partition(":")
        if name == user:
            return secret
    raise KeyError(user)


def self_signed(folder: Path, common_name: str) -> tuple[Path, Path]:
    """A self-signed certificate (client and server use) and its key, as PEM files."""
    key = ec.generate_private_key(ec.SECP256R1())
    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, common_name)])
    now = dt.datetime.now(dt.UTC)
    certificate = (
        x509.CertificateBuilder()
        .subject_name(name)
        .issuer_name(name)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(hours=1))
        .not_valid_after(now + dt.timedelta(days=1))
        .add_extension(x509.SubjectAlternativeName([x509.DNSName(common_name)]), critical=False)
        .add_extension(
            x509.ExtendedKeyUsage(
                [ExtendedKeyUsageOID.CLIENT_AUTH, ExtendedKeyUsageOID.SERVER_AUTH]
            ),
            critical=False,
        )
        .sign(key, hashes.SHA256())
    )
    return write_pair(
        folder,
        f"self-signed-{common_name}",
        tls.Issued(tls.certificate_pem(certificate), tls.key_pem(key)),
    )


def write_pair(folder: Path, stem: str, issued: tls.Issued) -> tuple[Path, Path]:
    certificate, key = folder / f"{stem}.pem", folder / f"{stem}.key"
    certificate.write_text(issued.certificate)
    key.write_text(issued.key)
    return certificate, key


def config_with(
    files: SecurityFiles,
    endpoint: str,
    user: str,
    pair: tuple[Path, Path] | None,
    mode: str = "client",
) -> zenoh.Config:
    """A session config with ``user``'s real password, trusting the run CA, showing ``pair``
    (a certificate and key; None: none) on a ``tls/`` endpoint, nothing on ``tcp/``."""
    config = make_config(mode, connect=[endpoint])
    config.insert_json5(
        "transport/auth/usrpwd", json.dumps({"user": user, "password": password(files, user)})
    )
    if endpoint.startswith("tls/"):
        block = {"root_ca_certificate": str(files.ca), "enable_mtls": pair is not None}
        if pair is not None:
            block.update(connect_certificate=str(pair[0]), connect_private_key=str(pair[1]))
        config.insert_json5("transport/link/tls", json.dumps(block))
        config.insert_json5("transport/link/protocols", '["tls"]')
    if mode == "client":
        config.insert_json5("connect/timeout_ms", str(REFUSED_CONNECT_TIMEOUT_MS))
    else:
        config.insert_json5("listen/endpoints", "[]")
    return config


class Sessions:
    """Zenoh sessions opened by a test, closed at teardown."""

    def __init__(self) -> None:
        self.opened: list[zenoh.Session] = []

    def open(self, config: zenoh.Config) -> zenoh.Session:
        session = zenoh.open(config)
        self.opened.append(session)
        return session

    def close(self) -> None:
        for session in reversed(self.opened):
            session.close()


@pytest.fixture
def sessions():
    opened = Sessions()
    try:
        yield opened
    finally:
        opened.close()


@pytest.fixture
def secured(tmp_path, swarm, spawn):
    """Credentials with mutual TLS for robots 2 and 3, and a router enforcing them, stopped
    with SIGINT at teardown (exit code 0); a test asks for it before ``sessions``, so its
    sessions are closed first."""
    files = generate(tmp_path / "security", swarm, minimal(swarm, max(ROBOTS) + 1).users())
    endpoint = start_router(spawn, files, "tls")
    yield files, endpoint
    router = spawn.children[-1]
    assert (router.stop(), router.stopped_by) == (0, "SIGINT"), router.tail()


def subscribe(session: zenoh.Session, key_expr: str) -> Inbox:
    box = Inbox(raw)
    session.declare_subscriber(key_expr, box.on_sample)
    return box


# -- who gets in -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "certificate",
    [
        pytest.param(lambda files, folder: None, id="no-certificate"),
        pytest.param(lambda files, folder: self_signed(folder, "agent-2"), id="self-signed"),
        pytest.param(
            lambda files, folder: write_pair(
                folder, "other-ca", tls.issue(tls.new_ca("another CA"), "agent-2")
            ),
            id="another-ca",
        ),
        pytest.param("tcp", id="plain-tcp-to-the-tls-port"),
    ],
)
def test_a_client_without_a_certificate_of_the_run_ca_is_refused(
    secured, sessions, tmp_path, certificate
):
    files, endpoint = secured
    if certificate == "tcp":
        config = config_with(files, endpoint.replace("tls/", "tcp/", 1), "agent-2", None)
    else:
        config = config_with(files, endpoint, "agent-2", certificate(files, tmp_path))
    with pytest.raises(zenoh.ZError):
        sessions.open(config)
    # the same user and password with the run's certificate: admitted
    admitted = config_with(files, endpoint, "agent-2", files.tls_files("agent-2"))
    assert sessions.open(admitted).info.routers_zid()


def test_a_peer_with_a_self_signed_certificate_reads_nothing_of_the_swarm(
    secured, sessions, tmp_path, swarm
):
    files, endpoint = secured
    tracker = sessions.open(
        make_config("client", connect=[endpoint], config_file=files.client("tracker"))
    )
    agent = sessions.open(
        make_config("client", connect=[endpoint], config_file=files.client("agent-3"))
    )
    poses = subscribe(agent, pose_wildcard(swarm))
    rogue = sessions.open(
        config_with(files, endpoint, "recorder", self_signed(tmp_path, "recorder"), mode="peer")
    )
    spied = subscribe(rogue, swarm_wildcard(swarm))
    token = agent.liveliness().declare_token(alive_key(swarm, 3))
    tokens = Inbox(raw)
    rogue.liveliness().declare_subscriber(alive_wildcard(swarm), tokens.on_sample, history=True)
    wait_for(
        lambda: (tracker.put(pose_key(swarm, 0, 0), b"pose"), poses.items)[1],
        DELIVERY_S,
        "the tracker's poses at agent 3",
        interval_s=0.05,
    )
    assert not spied.items and not tokens.items
    assert not rogue.info.routers_zid() and not rogue.info.peers_zid()
    token.undeclare()


def test_a_process_refuses_a_router_another_ca_vouches_for(tmp_path, swarm, sessions):
    """A man in the middle with a certificate for 127.0.0.1 from another CA gets nobody."""
    files = generate(tmp_path / "security", swarm, minimal(swarm, max(ROBOTS) + 1).users())
    pair = write_pair(
        tmp_path,
        "fake-router",
        tls.issue(tls.new_ca("another CA"), "router", tls.LOOPBACK_NAMES, server=True),
    )
    endpoint = f"tls/{LOOPBACK}:{free_loopback_port()}"
    fake = tmp_path / "fake-router.json5"
    fake.write_text(
        json.dumps(
            {
                "transport": {
                    "link": {
                        "tls": {
                            "listen_certificate": str(pair[0]),
                            "listen_private_key": str(pair[1]),
                        }
                    }
                }
            }
        )
    )
    impostor = sessions.open(make_config("router", listen=[endpoint], config_file=fake))
    config = make_config("client", connect=[endpoint], config_file=files.client("agent-2"))
    config.insert_json5("connect/timeout_ms", str(REFUSED_CONNECT_TIMEOUT_MS))
    with pytest.raises(zenoh.ZError):
        sessions.open(config)
    assert not impostor.info.peers_zid()


# -- what the wire shows ----------------------------------------------------------------------


def swarm_configs(tmp_path: Path, swarm: str) -> dict[str, Path]:
    """The world's, tracker's and agents' JSON configs of a two-robot swarm."""
    configs = {
        "world": {
            "region": REGION,
            "model": "single_integrator",
            "robots": [
                {"id": 2, "x_m": 0.7, "y_m": 0.6, "theta_rad": 0.0},
                {"id": 3, "x_m": 2.2, "y_m": 1.3, "theta_rad": 0.0},
            ],
            "max_speed_m_s": 1.0,
            "command_timeout_s": 0.5,
            "status_period_s": 0.25,
        },
        "tracker": {"region": REGION, "tile_size_m": 1.0},
        "agent": {
            "swarm": swarm,
            "region": REGION,
            "density": {"kind": "uniform"},
            "sensor": {"a": 2.0, "b": 1.0, "c": 1.0, "theta": 0.0},
            "law": {"kind": "single_integrator", "k": 0.5},
            "tile_size_m": 1.0,
            "control_rate_hz": 20,
            "pose_timeout_s": 0.5,
        },
    }
    paths = {}
    for name, config in configs.items():
        paths[name] = tmp_path / f"{name}.json"
        paths[name].write_text(json.dumps(config))
    return paths


@pytest.mark.parametrize("scheme", ["tls", "tcp"])
def test_a_capture_of_the_routers_link_shows_the_swarm_only_without_tls(
    scheme, tmp_path, swarm, spawn, sessions
):
    files = generate(
        tmp_path / "security", swarm, minimal(swarm, max(ROBOTS) + 1).users(), tls=scheme == "tls"
    )
    captures: list[LoopbackCapture] = []

    def capture(port: int) -> None:
        for earlier in captures:
            earlier.stop()
        try:
            captures.append(LoopbackCapture(port).__enter__())
        except PermissionError:
            pytest.skip("a packet capture needs CAP_NET_RAW (root)")

    try:
        endpoint = start_router(spawn, files, scheme, before=capture)
        paths = swarm_configs(tmp_path, swarm)

        def flags(user: str) -> list:
            return [
                "--mode",
                "client",
                "--connect",
                endpoint,
                "--swarm",
                swarm,
                "--config",
                files.client(user),
            ]

        observer = sessions.open(
            make_config("client", connect=[endpoint], config_file=files.client("recorder"))
        )
        everything = subscribe(observer, swarm_wildcard(swarm))
        spawn("sim_world", "--world-config", paths["world"], *flags("world"), name="world")
        spawn("tracker", "--tracker-config", paths["tracker"], *flags("tracker"), name="tracker")
        for robot in ROBOTS:
            spawn(
                "agents",
                "--id",
                robot,
                "--agent-config",
                paths["agent"],
                *flags(agent_name(robot)),
                name=agent_name(robot),
            )

        def statuses(robot: int) -> int:
            return sum(
                1
                for key, payload in everything.snapshot()
                if key == status_key(swarm, robot) and Status.decode(payload)
            )

        wait_for(
            lambda: all(statuses(robot) >= STATUSES for robot in ROBOTS),
            STARTUP_S,
            f"{STATUSES} statuses of each agent through the router",
            abort=spawn.died,
        )
    finally:
        for taken in captures:
            taken.stop()
    taken = captures[-1]
    assert taken.drops == 0, f"the kernel dropped {taken.drops} packets of the capture"
    streams = taken.streams()
    clients = [flow for flow in streams if flow[3] == taken.port]  # client -> router
    assert len(clients) >= 5, streams.keys()  # world, tracker, two agents, the observer
    assert sum(map(len, streams.values())) > 10_000, "the swarm's traffic was captured"
    key = f"anicov/{swarm}/".encode()
    if scheme == "tcp":  # the control: the capture sees the swarm in the clear
        assert len(taken.contains(key)) >= 5, "the key strings on a plain tcp/ link"
        return
    secrets = [
        key,
        swarm.encode(),
        b"anicov/",
        b"agent-2",
        b"tracker",
        *(password(files, user).encode() for user in ("world", "agent-2", "recorder")),
    ]
    for secret in secrets:
        assert not taken.contains(secret), f"{secret!r} readable on the tls/ link"
    for flow in clients:
        assert streams[flow][:2] == b"\x16\x03", f"{flow}: not a TLS handshake"
