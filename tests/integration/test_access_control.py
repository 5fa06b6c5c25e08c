"""Authentication and access control over real Zenoh sessions (:mod:`deploy.security`).

The router is a real process (:mod:`tests.integration.secure_router`) opened from the
generated ``router.json5``; every other session is a client with one user's generated
config, as a run's processes are. Every link is ``tls/`` with mutual TLS, as in a secured
run; a session given credentials by hand (a rogue, a wrong password) still shows a
certificate the run CA signed, so what refuses it is the password, and what refuses a
session without such a certificate is tested in ``test_encryption.py``. The last test
runs the real world, tracker and agent processes under the ACL while a session with agent
2's credentials attacks them.

How "never arrives" is shown without sleeping: a forbidden message is sent *before* an
allowed one from the same session, and the test waits until the allowed one has arrived
at the same receiving session. Messages from one session through the router to one
session keep their order (one reliable link each way), so a forbidden message that the
router had let through would have arrived first. When the forbidden and the allowed
message come from different sessions, the allowed one is sent only after the router has
visibly handled the forbidden one (a later message of its sender arrived elsewhere).
"""

from __future__ import annotations

import json
import threading
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pytest
import zenoh

from anicov.wire import (
    Command,
    SensorState,
    Status,
    TruthFrame,
    WorldStatus,
    alive_key,
    alive_wildcard,
    cmd_key,
    cmd_wildcard,
    decode_message,
    event_key,
    pose_key,
    pose_wildcard,
    sensor_key,
    sensor_tile_wildcard,
    sensor_wildcard,
    status_key,
    status_wildcard,
    truth_key,
    world_status_key,
)
from anicov.wire.session import make_config
from deploy.graph import agent_name, minimal
from deploy.router import free_loopback_port
from deploy.security import SecurityFiles, generate, swarm_wildcard
from deploy.waiting import wait_for

from .conftest import LOOPBACK, Inbox

pytestmark = pytest.mark.integration

ROBOTS = (2, 3)
STARTUP_S = 30.0  # interpreter start and imports on a loaded two-core machine
DELIVERY_S = 10.0
REFUSED_CONNECT_TIMEOUT_MS = 1000  # a refused client retries until this timeout
QUERY_TIMEOUT_S = 2.0  # a query ends earlier, once every queryable it reached has answered
ROUTER_ATTEMPTS = 3


def raw(payload: bytes) -> bytes:
    """Inbox decoder keeping the payload as bytes (the ACL does not look at payloads)."""
    return payload


@dataclass
class SecureNet:
    """A secured router process and the client sessions a test opened on it."""

    endpoint: str
    files: SecurityFiles
    swarm: str
    sessions: list[zenoh.Session] = field(default_factory=list)

    def config(
        self, user: str | None = None, password: str | None = None, mode: str = "client"
    ) -> zenoh.Config:
        """A session config on the router: ``user``'s generated file, or given credentials.

        With ``password`` (or no ``user``) the credentials are written in directly (a
        rogue, a wrong password), with the launcher's certificate (signed by the run CA),
        and a refused client gives up after :data:`REFUSED_CONNECT_TIMEOUT_MS`.
        """
        if user is not None and password is None:
            return make_config(mode, connect=[self.endpoint], config_file=self.files.client(user))
        config = make_config(mode, connect=[self.endpoint])
        link = json.loads(self.files.client("launcher").read_text())["transport"]["link"]
        for key, value in link.items():  # protocols and tls: a certificate, no password
            config.insert_json5(f"transport/link/{key}", json.dumps(value))
        if mode == "peer":
            config.insert_json5("listen/endpoints", "[]")  # a peer would listen on tcp/
        if user is not None:
            config.insert_json5(
                "transport/auth/usrpwd", json.dumps({"user": user, "password": password})
            )
        if mode == "client":
            config.insert_json5("connect/timeout_ms", str(REFUSED_CONNECT_TIMEOUT_MS))
        return config

    def open(self, config: zenoh.Config) -> zenoh.Session:
        """Open a session (closed at teardown)."""
        session = zenoh.open(config)
        self.sessions.append(session)
        return session

    def open_as(self, user: str) -> zenoh.Session:
        """A client session authenticated as ``user``."""
        return self.open(self.config(user))

    def password(self, user: str) -> str:
        """``user``'s generated password (from the router's dictionary)."""
        for line in self.files.dictionary.read_text().splitlines():
            name, _, password = line.partition(":")
            if name == user:
                return password
        raise KeyError(user)


@pytest.fixture
def net(tmp_path, swarm, spawn):
    """Credentials for robots 2 and 3 and a router process enforcing them."""
    files = generate(tmp_path / "security", swarm, minimal(swarm, max(ROBOTS) + 1).users())
    for _ in range(ROUTER_ATTEMPTS):  # the free port may be taken before the router binds it
        endpoint = f"{files.scheme}/{LOOPBACK}:{free_loopback_port()}"
        router = spawn(
            "tests.integration.secure_router",
            "--config",
            files.router,
            "--listen",
            endpoint,
            name="router",
        )
        wait_for(
            lambda r=router: "router listening" in r.stdout() or not r.alive,
            STARTUP_S,
            "the secured router to listen",
        )
        if router.alive:
            break
    else:
        raise AssertionError(f"the secured router did not start:\n{router.tail()}")
    secure = SecureNet(endpoint, files, swarm)
    try:
        yield secure
    finally:
        for session in reversed(secure.sessions):
            session.close()


def subscribe(session: zenoh.Session, key_expr: str) -> Inbox:
    """An :class:`Inbox` of raw payloads on ``key_expr`` (undeclared with its session)."""
    box = Inbox(raw)
    session.declare_subscriber(key_expr, box.on_sample)
    return box


def watch_tokens(session: zenoh.Session, key_expr: str) -> Inbox:
    """An :class:`Inbox` of liveliness samples (with history) on ``key_expr``."""
    box = Inbox(raw)
    session.liveliness().declare_subscriber(key_expr, box.on_sample, history=True)
    return box


def keys(box: Inbox) -> set[str]:
    """The keys of everything ``box`` received."""
    return {key for key, _ in box.snapshot()}


def delivered(box: Inbox, key: str, payload: bytes | None = None) -> bool:
    """Whether ``box`` received ``payload`` (or anything) on ``key``."""
    return any(k == key and (payload is None or p == payload) for k, p in box.snapshot())


def keep_sending(send: Callable[[], None], arrived: Callable[[], bool], what: str) -> None:
    """Call ``send`` until ``arrived`` (a lost first message must not fail the test)."""
    wait_for(lambda: (send(), arrived())[1], DELIVERY_S, what, interval_s=0.05)


def ask(session: zenoh.Session, selector: str) -> list[tuple[str, bytes]]:
    """``(key, payload)`` of every reply to one query (no consolidation: each one counts)."""
    replies = session.get(
        selector, timeout=QUERY_TIMEOUT_S, consolidation=zenoh.ConsolidationMode.NONE
    )
    return [(str(r.ok.key_expr), r.ok.payload.to_bytes()) for r in replies if r.ok is not None]


def sensor_state(robot: int, seq: int = 0) -> bytes:
    """An encoded :class:`SensorState` of ``robot``."""
    return SensorState(
        robot=robot, seq=seq, stamp_s=0.0, a=2.0, b=1.0, c=1.0, theta_rad=0.0, mount="world"
    ).encode()


def answer_with(*replies: tuple[str, bytes]) -> Callable[[zenoh.Query], None]:
    """A queryable callback sending ``replies`` ``(key, payload)`` in order."""

    def answer(query: zenoh.Query) -> None:
        for key, payload in replies:
            query.reply(key, payload)

    return answer


# -- authentication ------------------------------------------------------------------------


@pytest.mark.parametrize(
    "config",
    [
        pytest.param(lambda net: net.config(), id="no-credentials"),
        pytest.param(lambda net: net.config("agent-2", "not-the-password"), id="wrong-password"),
        pytest.param(lambda net: net.config("mallory", "whatever"), id="unknown-user"),
        pytest.param(
            lambda net: net.config("agent-3", net.password("agent-2")), id="another-users-password"
        ),
    ],
)
def test_a_client_without_valid_credentials_is_refused(net, config):
    with pytest.raises(zenoh.ZError):
        net.open(config(net))
    assert net.open_as("agent-2").info.routers_zid(), "the legitimate user is admitted"


def test_a_rogue_peer_without_credentials_neither_publishes_nor_reads(net):
    swarm = net.swarm
    world, tracker, agent = net.open_as("world"), net.open_as("tracker"), net.open_as("agent-2")
    commands = subscribe(world, cmd_wildcard(swarm))
    truths = subscribe(tracker, truth_key(swarm))
    rogue = net.open(net.config(mode="peer"))  # a peer session opens even when refused
    seen_by_rogue = subscribe(rogue, swarm_wildcard(swarm))
    tokens_seen_by_rogue = watch_tokens(rogue, alive_wildcard(swarm))
    token = agent.liveliness().declare_token(alive_key(swarm, 2))  # kept: dropped = undeclared

    def send() -> None:
        rogue.put(cmd_key(swarm, 2), b"rogue")
        agent.put(cmd_key(swarm, 2), b"legit")
        world.put(truth_key(swarm), b"truth")

    keep_sending(
        send,
        lambda: (
            delivered(commands, cmd_key(swarm, 2), b"legit") and delivered(truths, truth_key(swarm))
        ),
        "legitimate traffic",
    )
    assert not delivered(commands, cmd_key(swarm, 2), b"rogue")
    # the rogue hears only itself (a session delivers its own puts locally)
    assert {payload for _, payload in seen_by_rogue.snapshot()} <= {b"rogue"}
    assert not tokens_seen_by_rogue.snapshot()
    assert not rogue.info.routers_zid() and not rogue.info.peers_zid()
    token.undeclare()


# -- what agent 2's credentials allow ------------------------------------------------------


def test_agent_2_commands_robot_2_only(net):
    swarm = net.swarm
    world, observer = net.open_as("world"), net.open_as("launcher")
    tracker, agent_3 = net.open_as("tracker"), net.open_as("agent-3")
    commands = subscribe(world, cmd_wildcard(swarm))
    everything = subscribe(observer, swarm_wildcard(swarm))
    truths = subscribe(tracker, truth_key(swarm))
    poses = subscribe(agent_3, pose_wildcard(swarm))
    agent_2 = net.open_as("agent-2")
    forbidden = [
        cmd_key(swarm, 3),
        status_key(swarm, 3),
        pose_key(swarm, 0, 0),
        truth_key(swarm),
        world_status_key(swarm),
        event_key(swarm),
    ]

    def send() -> None:
        for key in forbidden:  # plain puts: they leave the client, the router must drop them
            agent_2.put(key, b"forged")
        agent_2.put(cmd_key(swarm, 2), b"legit")
        agent_2.put(status_key(swarm, 2), b"legit")

    keep_sending(
        send,
        lambda: (
            delivered(commands, cmd_key(swarm, 2)) and delivered(everything, status_key(swarm, 2))
        ),
        "agent 2's own command",
    )
    assert keys(commands) == {cmd_key(swarm, 2)}
    assert keys(everything) == {cmd_key(swarm, 2), status_key(swarm, 2)}
    # agent 2's forged truth and poses were handled by the router before its legit messages
    # arrived; what the world and the tracker send now reaches the same receivers after it
    keep_sending(
        lambda: world.put(truth_key(swarm), b"world"),
        lambda: delivered(truths, truth_key(swarm), b"world"),
        "the world's truth",
    )
    keep_sending(
        lambda: tracker.put(pose_key(swarm, 0, 0), b"tracker"),
        lambda: delivered(poses, pose_key(swarm, 0, 0), b"tracker"),
        "the tracker's poses",
    )
    assert {p for _, p in truths.snapshot()} == {b"world"}
    assert {p for _, p in poses.snapshot()} == {b"tracker"}


def test_agent_2_cannot_declare_the_liveliness_of_agent_3(net):
    swarm = net.swarm
    launcher = net.open_as("launcher")
    tokens = watch_tokens(launcher, alive_wildcard(swarm))
    agent_2 = net.open_as("agent-2")
    forged = agent_2.liveliness().declare_token(alive_key(swarm, 3))
    own = agent_2.liveliness().declare_token(alive_key(swarm, 2))
    wait_for(lambda: delivered(tokens, alive_key(swarm, 2)), DELIVERY_S, "agent 2's token")
    assert keys(tokens) == {alive_key(swarm, 2)}
    # the real agent 3's duplicate-id check finds no robot 3, while agent 2's twin sees robot 2
    agent_3, twin = net.open_as("agent-3"), net.open_as("agent-2")
    assert [
        r.ok for r in twin.liveliness().get(alive_key(swarm, 2), timeout=2.0) if r.ok is not None
    ], "a liveliness query of one's own id is answered"
    assert not [
        r.ok for r in agent_3.liveliness().get(alive_key(swarm, 3), timeout=2.0) if r.ok is not None
    ]
    own.undeclare()
    forged.undeclare()


def test_agent_2_reads_poses_but_not_truth_or_commands(net):
    swarm = net.swarm
    world, tracker = net.open_as("world"), net.open_as("tracker")
    truths = subscribe(tracker, truth_key(swarm))
    agent_2 = net.open_as("agent-2")
    spied = [
        subscribe(agent_2, key)
        for key in (truth_key(swarm), cmd_wildcard(swarm), swarm_wildcard(swarm))
    ]
    poses = subscribe(agent_2, pose_wildcard(swarm))
    agent_3 = net.open_as("agent-3")

    def send() -> None:
        world.put(truth_key(swarm), b"truth")
        agent_3.put(cmd_key(swarm, 3), b"cmd")

    keep_sending(send, lambda: delivered(truths, truth_key(swarm)), "the truth at the tracker")
    # the router routed that truth before the tracker got it, so it was routed before this
    keep_sending(
        lambda: tracker.put(pose_key(swarm, 1, 0), b"poses"),
        lambda: delivered(poses, pose_key(swarm, 1, 0)),
        "poses at agent 2",
    )
    truth_spy, cmd_spy, swarm_spy = spied
    assert not truth_spy.snapshot() and not cmd_spy.snapshot()
    # the session hands the poses it may receive to every matching subscriber of its own,
    # the denied ``anicov/{swarm}/**`` one included; nothing else reaches it
    assert keys(swarm_spy) <= {pose_key(swarm, 1, 0)}


# -- sensor states (general cells) ---------------------------------------------------------


def test_agent_2s_sensor_state_reaches_agent_3_the_launcher_and_the_recorder(net):
    swarm = net.swarm
    own = sensor_key(swarm, 1, 1, 2)
    boxes = {
        "agent-3": subscribe(net.open_as("agent-3"), sensor_tile_wildcard(swarm, 1, 1)),
        "agent-3 every tile": subscribe(net.open_as("agent-3"), sensor_wildcard(swarm)),
        "launcher": subscribe(net.open_as("launcher"), swarm_wildcard(swarm)),
        "recorder": subscribe(net.open_as("recorder"), swarm_wildcard(swarm)),
    }
    agent_2 = net.open_as("agent-2")
    state = sensor_state(2)
    for who, box in boxes.items():
        keep_sending(
            lambda: agent_2.put(own, state),
            lambda b=box: delivered(b, own, state),
            f"agent 2's sensor state at {who}",
        )
    states = [SensorState.decode(p) for k, p in boxes["agent-3"].snapshot()]
    assert {k for k, _ in boxes["agent-3"].snapshot()} == {own}
    assert {s.robot for s in states} == {2}


def test_agent_2_cannot_put_agent_3s_sensor_state(net):
    swarm = net.swarm
    everything = subscribe(net.open_as("recorder"), swarm_wildcard(swarm))
    sensors = subscribe(net.open_as("agent-3"), sensor_wildcard(swarm))
    agent_2 = net.open_as("agent-2")
    forged = [sensor_key(swarm, 1, 1, 3), sensor_key(swarm, 0, 0, 3), sensor_key(swarm, 1, 1, 0)]
    own = sensor_key(swarm, 1, 1, 2)

    def send() -> None:
        for key in forged:  # before the legit one, on the same session (module docstring)
            agent_2.put(key, sensor_state(2))
        agent_2.put(own, sensor_state(2))

    keep_sending(
        send,
        lambda: delivered(everything, own) and delivered(sensors, own),
        "agent 2's own sensor state",
    )
    assert keys(everything) == keys(sensors) == {own}


def test_a_query_on_a_tile_gets_agent_2s_own_state(net):
    swarm = net.swarm
    own, state = sensor_key(swarm, 1, 1, 2), sensor_state(2, seq=7)
    agent_2 = net.open_as("agent-2")
    agent_2.declare_queryable(own, answer_with((own, state)))
    agent_3 = net.open_as("agent-3")
    for selector in (sensor_tile_wildcard(swarm, 1, 1), sensor_wildcard(swarm), own):
        # the queryable is known to the router a moment after its declaration
        replies = wait_for(
            lambda s=selector: ask(agent_3, s),
            DELIVERY_S,
            f"agent 2's reply to a query on {selector}",
        )
        assert replies == [(own, state)]
        assert SensorState.decode(replies[0][1]).robot == 2
    assert ask(agent_3, sensor_tile_wildcard(swarm, 0, 1)) == []  # another tile: nobody there


def test_agent_2_cannot_answer_for_agent_3s_sensor_key(net):
    """A queryable on agent 3's key is refused, and so is a reply with agent 3's key.

    The forger's queryable replies with agent 2's own key too, which agent 2 may reply
    with: had the router accepted the declaration, that reply would arrive.
    """
    swarm = net.swarm
    theirs, own, tile = (
        sensor_key(swarm, 1, 1, 3),
        sensor_key(swarm, 1, 1, 2),
        sensor_tile_wildcard(swarm, 1, 1),
    )
    agent_3 = net.open_as("agent-3")
    sensors = subscribe(agent_3, tile)
    forger = net.open_as("agent-2")
    forger.declare_queryable(theirs, answer_with((theirs, b"forged"), (own, b"forged")))
    forger.declare_queryable(tile, answer_with((theirs, b"forged"), (own, b"forged")))
    # the router handled both declarations before this later put of the same session
    keep_sending(
        lambda: forger.put(own, b"marker"),
        lambda: delivered(sensors, own, b"marker"),
        "the forger's put after its declarations",
    )
    agent_2 = net.open_as("agent-2")  # its own queryable, replying for agent 3 first
    state = sensor_state(2)
    agent_2.declare_queryable(own, answer_with((theirs, b"forged"), (own, state)))
    replies = []
    wait_for(
        lambda: replies.extend(ask(agent_3, tile)) or (own, state) in replies,
        DELIVERY_S,
        "agent 2's own reply",
    )
    assert set(replies) == {(own, state)}


def test_a_rogue_without_credentials_neither_answers_nor_learns_sensor_states(net):
    swarm = net.swarm
    own, theirs, tile = (
        sensor_key(swarm, 1, 1, 2),
        sensor_key(swarm, 1, 1, 3),
        sensor_tile_wildcard(swarm, 1, 1),
    )
    agent_2, agent_3 = net.open_as("agent-2"), net.open_as("agent-3")
    state = sensor_state(2)
    agent_2.declare_queryable(own, answer_with((own, state)))
    sensors = subscribe(agent_3, sensor_wildcard(swarm))
    rogue = net.open(net.config(mode="peer"))  # a peer session opens even when refused
    rogue.declare_queryable(theirs, answer_with((theirs, b"rogue")))
    seen_by_rogue = subscribe(rogue, sensor_wildcard(swarm))

    def send() -> None:
        rogue.put(theirs, b"rogue")
        agent_2.put(own, state)

    keep_sending(send, lambda: delivered(sensors, own, state), "agent 2's sensor state")
    assert keys(sensors) == {own}
    assert wait_for(lambda: ask(agent_3, tile), DELIVERY_S, "agent 2's reply") == [(own, state)]
    # the rogue hears and is answered only by itself (a session serves itself locally)
    assert {payload for _, payload in seen_by_rogue.snapshot()} <= {b"rogue"}
    assert {payload for _, payload in ask(rogue, tile)} <= {b"rogue"}
    assert not rogue.info.routers_zid() and not rogue.info.peers_zid()


# -- every role can do its job -------------------------------------------------------------


def test_each_role_publishes_what_it_owns_to_whoever_needs_it(net):
    """Declared publishers, as the processes use: each one must learn its subscribers.

    (A publisher sends only while it knows a matching subscriber, so
    ``matching_status`` is what the publish grant's egress ``declare_subscriber`` buys.)
    """
    swarm = net.swarm
    sessions = {user: net.open_as(user) for user in net.files.clients}
    inboxes = {
        "world cmd": subscribe(sessions["world"], cmd_wildcard(swarm)),
        "tracker truth": subscribe(sessions["tracker"], truth_key(swarm)),
        "agent-3 poses": subscribe(sessions["agent-3"], pose_wildcard(swarm)),
        "launcher status": subscribe(sessions["launcher"], status_wildcard(swarm)),
        "launcher world": subscribe(sessions["launcher"], world_status_key(swarm)),
        "recorder": subscribe(sessions["recorder"], swarm_wildcard(swarm)),
    }
    flows = [  # publisher, key, receivers
        ("agent-2", cmd_key(swarm, 2), ["world cmd", "recorder"]),
        ("agent-2", status_key(swarm, 2), ["launcher status", "recorder"]),
        ("world", truth_key(swarm), ["tracker truth", "recorder"]),
        ("world", world_status_key(swarm), ["launcher world", "recorder"]),
        ("tracker", pose_key(swarm, 1, 1), ["agent-3 poses", "recorder"]),
        ("launcher", event_key(swarm), ["recorder"]),
    ]
    for user, key, receivers in flows:
        publisher = sessions[user].declare_publisher(key)
        wait_for(
            lambda p=publisher: p.matching_status.matching,
            DELIVERY_S,
            f"{user}'s publisher on {key} to see its subscribers",
        )
        for receiver in receivers:
            keep_sending(
                lambda p=publisher: p.put(b"x"),
                lambda b=inboxes[receiver], k=key: delivered(b, k),
                f"{key} from {user} at {receiver}",
            )


def test_liveliness_reaches_the_agents_the_launcher_and_the_recorder(net):
    swarm = net.swarm
    watchers = {
        user: watch_tokens(net.open_as(user), alive_wildcard(swarm))
        for user in ("agent-3", "launcher", "recorder")
    }
    agent_2 = net.open_as("agent-2")
    token = agent_2.liveliness().declare_token(alive_key(swarm, 2))
    for user, box in watchers.items():
        wait_for(
            lambda b=box: delivered(b, alive_key(swarm, 2)),
            DELIVERY_S,
            f"agent 2's token at {user}",
        )
    token.undeclare()
    for user, box in watchers.items():
        wait_for(lambda b=box: len(b) >= 2, DELIVERY_S, f"agent 2's token gone at {user}")


# -- the real processes under the ACL ------------------------------------------------------


REGION = [[0.0, 0.0], [3.0, 0.0], [3.0, 2.0], [0.0, 2.0]]
FORGED_SEQ = 2**30  # above any real sequence number, so the world would take it
FLOOD_PERIOD_S = 0.02


class Flood:
    """Forged commands for robot 3, truth and poses from ``session``, every 20 ms."""

    def __init__(self, session: zenoh.Session, swarm: str) -> None:
        self._session = session
        self._swarm = swarm
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self.sent = 0

    def _run(self) -> None:
        swarm = self._swarm
        while not self._stop.wait(FLOOD_PERIOD_S):
            command = Command(
                robot=3,
                seq=FORGED_SEQ + self.sent,
                stamp_s=0.0,
                pose_stamp_s=0.0,
                law="single_integrator",
                vx_m_s=-1.0,
                vy_m_s=-1.0,
            )
            self._session.put(cmd_key(swarm, 3), command.encode())
            self._session.put(truth_key(swarm), b"forged")
            self._session.put(pose_key(swarm, 0, 0), b"forged")
            self.sent += 1

    def __enter__(self) -> Flood:
        self._thread.start()
        return self

    def __exit__(self, *_) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)


def test_the_swarm_runs_under_the_acl_while_agent_2s_credentials_attack(net, spawn, tmp_path):
    """World, tracker and agents 2 and 3 as real processes, each with its own credentials.

    Meanwhile a second session with agent 2's credentials forges robot 3's commands (with
    sequence numbers the world would prefer), the ground truth and a pose tile.
    """
    swarm = net.swarm
    world_config = {
        "region": REGION,
        "model": "single_integrator",
        "robots": [
            {"id": 2, "x_m": 0.7, "y_m": 0.6, "theta_rad": 0.0},
            {"id": 3, "x_m": 2.2, "y_m": 1.3, "theta_rad": 0.0},
        ],
        "max_speed_m_s": 1.0,
        "command_timeout_s": 0.5,
        "status_period_s": 0.25,
    }
    tracker_config = {"region": REGION, "tile_size_m": 1.0}
    agent_config = {
        "swarm": swarm,
        "region": REGION,
        "density": {"kind": "uniform"},
        "sensor": {"a": 2.0, "b": 1.0, "c": 1.0, "theta": 0.0},
        "law": {"kind": "single_integrator", "k": 0.5},
        "tile_size_m": 1.0,
        "control_rate_hz": 20,
        "pose_timeout_s": 0.5,
    }
    paths = {}
    for name, config in (
        ("world", world_config),
        ("tracker", tracker_config),
        ("agent", agent_config),
    ):
        paths[name] = tmp_path / f"{name}.json"
        paths[name].write_text(json.dumps(config))

    def flags(user: str) -> list:
        return [
            "--mode",
            "client",
            "--connect",
            net.endpoint,
            "--swarm",
            swarm,
            "--config",
            net.files.client(user),
        ]

    observer = net.open_as("recorder")
    everything = subscribe(observer, swarm_wildcard(swarm))
    tokens = watch_tokens(observer, alive_wildcard(swarm))

    def received(key: str, decoder: Callable[[bytes], object]) -> list:
        return [decoder(p) for k, p in everything.snapshot() if k == key]

    def distance_to_centroid_m(robot: int) -> list[float]:
        return [
            float(np.linalg.norm(s.position - s.centroid))
            for s in received(status_key(swarm, robot), Status.decode)
        ]

    with Flood(net.open_as("agent-2"), swarm) as flood:
        children = [
            spawn("sim_world", "--world-config", paths["world"], *flags("world"), name="world"),
            spawn(
                "tracker", "--tracker-config", paths["tracker"], *flags("tracker"), name="tracker"
            ),
            *(
                spawn(
                    "agents",
                    "--id",
                    robot,
                    "--agent-config",
                    paths["agent"],
                    *flags(agent_name(robot)),
                    name=agent_name(robot),
                )
                for robot in ROBOTS
            ),
        ]
        for what, condition in [
            (
                "both agents' liveliness tokens",
                lambda: {alive_key(swarm, r) for r in ROBOTS} <= keys(tokens),
            ),
            ("the world's status", lambda: received(world_status_key(swarm), WorldStatus.decode)),
            (
                "both robots halfway to their centroids",
                lambda: all(
                    (d := distance_to_centroid_m(robot)) and d[-1] < 0.5 * d[0] for robot in ROBOTS
                ),
            ),
        ]:
            wait_for(condition, STARTUP_S, what, abort=spawn.died)
    assert flood.sent > 0
    forged_commands = [
        c for c in received(cmd_key(swarm, 3), Command.decode) if c.seq >= FORGED_SEQ
    ]
    assert received(cmd_key(swarm, 2), Command.decode) and not forged_commands
    assert all(isinstance(t, TruthFrame) for t in received(truth_key(swarm), decode_message))
    assert b"forged" not in {p for _, p in everything.snapshot()}
    twin = spawn(
        "agents",
        "--id",
        2,
        "--agent-config",
        paths["agent"],
        *flags("agent-2"),
        name="agent-2-twin",
    )
    assert twin.wait(timeout_s=STARTUP_S) == 2, twin.tail()
    assert "refusing to start" in twin.stderr()
    stopped = {child.name: (child.stop(), child.stopped_by) for child in children}
    assert stopped == {child.name: (0, "SIGINT") for child in children}
