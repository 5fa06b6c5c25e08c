"""Credentials and access control for a run whose router admits only the run's own processes.

``python -m deploy.security --swarm NAME --scenario SCENARIO --out DIR`` writes, into ``DIR``
(mode 0700, every file 0600):

- ``users.txt``: the router's ``transport.auth.usrpwd.dictionary_file``, one
  ``user:password`` line per process. Zenoh 1.x reads this file in clear text only (a
  hashed entry is refused), so the file mode is the protection.
- ``router.json5``: ``transport.auth.usrpwd`` with that dictionary and an
  ``access_control`` block (default deny, then per user exactly what its role needs).
- ``<user>.json5`` per process: its own ``transport.auth.usrpwd {user, password}``, to be
  given as ``--config`` (it is merged into the session config, the flags still decide the
  mode and endpoints).
- mutual TLS (:mod:`deploy.tls`; unless ``--no-tls``): ``ca.pem``, the run CA's
  certificate (its key is never written); ``router.pem`` and ``router.key``, the router's
  certificate (``127.0.0.1``, ``localhost``, ``::1`` and every ``--host``) and key;
  ``<user>.pem`` and ``<user>.key`` per process. ``router.json5`` and each ``<user>.json5``
  then also set ``transport.link.tls`` (:func:`router_tls_config`,
  :func:`client_tls_config`) and ``transport.link.protocols: ["tls"]``: every link is
  ``tls/``, both ends show a certificate the run CA signed, and a secured process cannot
  open a plaintext link at all.

Users (one per process instance): ``world``, ``tracker``, ``launcher``, ``recorder``,
``view`` (the live view, ``anicov view``: read-only, like the recorder) and ``agent-<i>``
for each robot id. Passwords are 32 random URL-safe characters from
:mod:`secrets`, new on every call.

The ACL is enforced by the router per connection (per authenticated user), on what it
receives from that client (ingress) and what it sends to it (egress); a message between
two clients passes the sender's ingress rules and the receiver's egress rules. Each role
is granted capabilities (:class:`Grant`) and each capability becomes these
(message, flow) entries, found necessary by ablation against zenoh 1.10
(docs/security.md; ``tests/integration/test_access_control.py``):

=================  ======================================  ==============================
capability         ingress (from this user)                egress (to this user)
=================  ======================================  ==============================
publish K          ``put`` on K                            ``declare_subscriber`` on the
                                                           swarm (``anicov/{swarm}/**``)
subscribe K        ``declare_subscriber`` on K             ``put`` on K
token K            ``liveliness_token`` on K               -
watch_tokens K     ``declare_liveliness_subscriber`` on K  ``liveliness_token`` on K
query_tokens K     ``liveliness_query`` on K               ``liveliness_token`` on K
queryable K for Q  ``declare_queryable`` on K,             ``query`` on Q
                   ``reply`` on K
query K            ``query`` on K                          ``reply`` on K
=================  ======================================  ==============================

The egress ``declare_subscriber`` of *publish* is not optional: a declared Zenoh publisher
sends only while it knows a matching subscriber (write-side filtering), and the router
filters the subscriber declarations it forwards with the rule key *including* the
subscriber's own key expression (e.g. ``cmd/*``, ``anicov/{swarm}/**``), not the
publisher's key; without it a publisher goes silent once its subscriber list is known.
It reveals which key expressions are subscribed in the swarm, never any data.

Queries (the agents' sensor states, ``sensor/{tx}/{ty}/{robot}``) are filtered the same
way. The router checks a query against the querier's ingress ``query`` rules and the
egress ``query`` rules of each queryable's user, both with the *query's* key expression
(``sensor/3/1/*``, ``sensor/*/*/*``). So a queryable on the own key ``sensor/*/*/2``
needs egress ``query`` on Q, the key expressions its queriers use (``sensor/*/*/*``):
with Q = K it would be sent only the queries within its own keys (an exact-key one),
never a tile's. A reply is checked against the replier's ingress ``reply`` rules and the
querier's egress ``reply`` rules with the *reply's* key. The ingress ``reply`` on K is
needed besides ``declare_queryable`` on K: a session that holds one allowed queryable is
sent the queries on it, and hands each to every matching queryable of its own (a refused
one included) and any of them may reply with any key the query matches; only the reply
rule stops those replies for another robot's key. Egress ``declare_queryable`` is not
needed: ``session.get`` and a declared querier both send their queries to the router
whether or not they know of a queryable.

Several routers (:func:`generate_routers`, one router per host, :mod:`deploy.topology`):
each router ``router-<k>`` gets its own user and password, a fixed random Zenoh id and
its own files ``router-<k>.json5`` and ``users-<k>.txt``. Its dictionary holds only the
users of its own host's processes and of the routers that dial it, so an agent's
credentials open no session on another host's router. Zenoh's user/password exchange
authenticates the *dialling* side only, so the two ends of a router link see each other
differently, and both ACLs need a subject for the peer router (found by testing zenoh
1.10: without one, default deny drops everything on the link):

- the dialled router sees the dialler's user: subject ``usernames [router-k]`` *and*
  ``zids [<k's id>]`` (both must match);
- the dialler sees no user on the link it opened, only the peer's Zenoh id: subject
  ``zids [<j's id>]``. The ids are random, written only into the routers' own configs
  (0600) and never shown to clients, which in any case hold no credentials for another
  host's router.

A peer router may do, both flows, on the swarm's keys (:data:`ROUTER_PEER_MESSAGES`):
``put``, ``declare_subscriber``, ``liveliness_token``, ``declare_queryable``, ``query`` and
``reply``; each was shown necessary by removing it alone (``put`` or
``declare_subscriber``: no sample crosses; ``liveliness_token``: no token; any of the
other three: no query is answered). ``declare_liveliness_subscriber`` and
``liveliness_query`` never cross a router link (routers propagate every token to each
other and answer liveliness from their own tables), ``delete`` is used by nobody. Each
router applies its own clients' rules, so a peer is trusted with what it relays.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import secrets
import sys
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

from anicov.fields import InputError
from anicov.ros2.rmw_zenoh import ADMIN_SPACE as ROS2_ADMIN_SPACE
from anicov.wire.keys import (
    PREFIX,
    alive_key,
    alive_wildcard,
    claim_wildcard,
    cmd_key,
    cmd_wildcard,
    density_key,
    event_key,
    ready_key,
    ready_wildcard,
    sensor_wildcard,
    status_key,
    truth_key,
    validate_swarm,
    world_status_key,
)
from anicov.wire.messages import MAX_ROBOT_ID
from deploy import tls as certs
from deploy.topology import Topology, router_name

WORLD, TRACKER, LAUNCHER, RECORDER, VIEW = "world", "tracker", "launcher", "recorder", "view"
DICTIONARY_FILE = "users.txt"
ROUTER_FILE = "router.json5"
ROUTER = "router"
"""Name of the router's certificate and key files, and its CN (one router)."""
CA_FILE = "ca.pem"
CERTIFICATE_SUFFIX, KEY_SUFFIX = ".pem", ".key"
TLS, TCP = "tls", "tcp"
PASSWORD_BYTES = 24  # 32 URL-safe characters, never ':' (the dictionary's separator)
FILE_MODE = 0o600
FOLDER_MODE = 0o700
INGRESS, EGRESS = "ingress", "egress"
ROUTER_PEER_MESSAGES = (
    "put",
    "declare_subscriber",
    "liveliness_token",
    "declare_queryable",
    "query",
    "reply",
)
"""What a router lets a peer router do, both flows, on the swarm's keys (module docstring)."""


def swarm_wildcard(swarm: str) -> str:
    """``anicov/{swarm}/**``: every key of the swarm."""
    return f"{PREFIX}/{validate_swarm(swarm)}/**"


def own_sensor_keys(swarm: str, robot: int) -> str:
    """``anicov/{swarm}/sensor/*/*/{robot}``: agent ``robot``'s sensor state, in any tile."""
    return f"{PREFIX}/{validate_swarm(swarm)}/sensor/*/*/{robot}"


def pose_keys(swarm: str) -> str:
    """``anicov/{swarm}/poses/**``: every pose tile (and any wildcard over them)."""
    return f"{PREFIX}/{validate_swarm(swarm)}/poses/**"


@dataclass(frozen=True)
class Grant:
    """What one user may do: key expressions per capability (see the module table).

    A key expression of a rule covers a message when it *includes* the message's key
    expression, so ``poses/**`` covers a subscription on ``poses/*/*`` or ``poses/1/2``.
    """

    publish: tuple[str, ...] = ()
    subscribe: tuple[str, ...] = ()
    tokens: tuple[str, ...] = ()
    watch_tokens: tuple[str, ...] = ()
    query_tokens: tuple[str, ...] = ()
    #: Keys it may declare queryables on and reply with (K of *queryable K for Q*).
    queryable: tuple[str, ...] = ()
    #: The queries its queryables receive (Q: the queriers' key expressions).
    incoming_queries: tuple[str, ...] = ()
    #: Keys it may query (and receive the replies of).
    query: tuple[str, ...] = ()
    #: Key spaces beyond the swarm's it publishes in (rmw_zenoh's ROS 2 topics): the
    #: subscribers' declarations there reach it too.
    spaces: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if bool(self.queryable) != bool(self.incoming_queries):
            raise ValueError(
                "incoming_queries: expected key expressions exactly when "
                f"queryable is given, got queryable={self.queryable!r}, "
                f"incoming_queries={self.incoming_queries!r}"
            )

    def entries(self, swarm: str) -> dict[tuple[str, str], tuple[str, ...]]:
        """``{(flow, message): key expressions}`` this grant allows, in a stable order."""
        wanted: list[tuple[str, str, Iterable[str]]] = [
            (INGRESS, "put", self.publish),
            (
                EGRESS,
                "declare_subscriber",
                (swarm_wildcard(swarm), *self.spaces) if self.publish else (),
            ),
            (INGRESS, "declare_subscriber", self.subscribe),
            (EGRESS, "put", self.subscribe),
            (INGRESS, "liveliness_token", self.tokens),
            (INGRESS, "declare_liveliness_subscriber", self.watch_tokens),
            (INGRESS, "liveliness_query", self.query_tokens),
            (EGRESS, "liveliness_token", (*self.watch_tokens, *self.query_tokens)),
            (INGRESS, "declare_queryable", self.queryable),
            (INGRESS, "reply", self.queryable),
            (EGRESS, "query", self.incoming_queries),
            (INGRESS, "query", self.query),
            (EGRESS, "reply", self.query),
        ]
        entries: dict[tuple[str, str], tuple[str, ...]] = {}
        for flow, message, keys in wanted:
            unique = tuple(dict.fromkeys(keys))
            if unique:
                entries[(flow, message)] = unique
        return entries


def _robot_ids(robots: Iterable[int]) -> list[int]:
    ids = list(robots)
    for robot in ids:
        if isinstance(robot, bool) or not isinstance(robot, int) or not 0 <= robot <= MAX_ROBOT_ID:
            raise ValueError(f"robots: expected integers in [0, {MAX_ROBOT_ID}], got {robot!r}")
    if len(set(ids)) != len(ids):
        raise ValueError(f"robots: expected unique ids, got {ids}")
    return ids


@dataclass(frozen=True)
class Ros2Keys:
    """The key spaces rmw_zenoh uses in ROS 2 domain ``domain_id``: topics and tokens.

    A process that speaks ROS 2 over the swarm's Zenoh (``[ros2] transport =
    "rmw_zenoh"``) publishes or subscribes ``<domain>/**`` and declares graph tokens on
    ``@ros2_lv/<domain>/**`` (:mod:`anicov.ros2.rmw_zenoh`). The robots' namespaces are a
    pattern of the scenario, so the grant covers the whole domain.
    """

    domain_id: int

    @property
    def topics(self) -> str:
        """Every topic key of the domain."""
        return f"{self.domain_id}/**"

    @property
    def tokens(self) -> str:
        """Every graph token of the domain."""
        return f"{ROS2_ADMIN_SPACE}/{self.domain_id}/**"


def _with_ros2(grant: Grant, ros2: Ros2Keys | None, publish: bool, subscribe: bool) -> Grant:
    """``grant`` plus rmw_zenoh's topics (to publish and/or subscribe) and its tokens."""
    if ros2 is None:
        return grant
    return dataclasses.replace(
        grant,
        publish=(*grant.publish, ros2.topics) if publish else grant.publish,
        subscribe=(*grant.subscribe, ros2.topics) if subscribe else grant.subscribe,
        tokens=(*grant.tokens, ros2.tokens),
        spaces=(*grant.spaces, ros2.topics),
    )


def world_grant(swarm: str, ros2: Ros2Keys | None = None) -> Grant:
    """The world: truth and status out, commands in (with ROS 2: Twists in, poses out)."""
    grant = Grant(
        publish=(truth_key(swarm), world_status_key(swarm)), subscribe=(cmd_wildcard(swarm),)
    )
    return _with_ros2(grant, ros2, publish=True, subscribe=True)


def tracker_grant(swarm: str, ros2: Ros2Keys | None = None) -> Grant:
    """The tracker: pose tiles out, truth in (with ROS 2: the robots' poses in)."""
    grant = Grant(
        publish=(pose_keys(swarm),),
        subscribe=(truth_key(swarm),),
        tokens=(ready_key(swarm, TRACKER),),
    )
    return _with_ros2(grant, ros2, publish=False, subscribe=True)


def launcher_grant(swarm: str) -> Grant:
    """The launcher: events out; everything of the swarm in, and the agents' tokens."""
    return Grant(
        publish=(event_key(swarm),),
        subscribe=(swarm_wildcard(swarm),),
        watch_tokens=(alive_wildcard(swarm), ready_wildcard(swarm)),
    )


def observer_grant(swarm: str, name: str) -> Grant:
    """The recorder and the live view (``name``): everything of the swarm in, read only.

    Its one token says it is ready.
    """
    return Grant(
        subscribe=(swarm_wildcard(swarm),),
        tokens=(ready_key(swarm, name),),
        watch_tokens=(alive_wildcard(swarm),),
    )


def density_grant(swarm: str) -> Grant:
    """The density process: the moving density out, clocked by the world's truth."""
    return Grant(
        publish=(density_key(swarm),),
        subscribe=(truth_key(swarm),),
        tokens=(ready_key(swarm, "density"),),
    )


def agent_grant(
    swarm: str, robot: int, ros2: Ros2Keys | None = None, density: bool = False
) -> Grant:
    """Agent ``robot``: its command, status and sensor out; poses and sensors in.

    With a moving density it also reads the density process's frames; with ROS 2 it
    publishes its robot's Twists. Its tokens: its ``alive`` and its claims;
    it watches the others' and queries its own id's at start-up (the duplicate-id check),
    and answers queries for its sensor state.
    """
    (robot,) = _robot_ids([robot])
    own_sensor = own_sensor_keys(swarm, robot)
    sensors = sensor_wildcard(swarm)  # every tile's: what the agents subscribe and query
    grant = Grant(
        publish=(cmd_key(swarm, robot), status_key(swarm, robot), own_sensor),
        subscribe=(pose_keys(swarm), sensors, *([density_key(swarm)] if density else [])),
        tokens=(alive_key(swarm, robot), claim_wildcard(swarm, robot)),
        watch_tokens=(alive_wildcard(swarm), claim_wildcard(swarm, robot)),
        query_tokens=(alive_key(swarm, robot), claim_wildcard(swarm, robot)),
        queryable=(own_sensor,),  # a newcomer to a tile asks for the sensors there
        incoming_queries=(sensors,),
        query=(sensors,),
    )
    return _with_ros2(grant, ros2, publish=True, subscribe=False)


def access_control(
    swarm: str, users: Mapping[str, Grant], peers: Mapping[str, dict] | None = None
) -> dict:
    """The router's ``access_control`` block: default deny, one subject and policy per user.

    Each user gets one rule per (flow, message) it needs, with id
    ``"<user> <flow> <message>"``, so a denial in the router's log names who and what.
    ``peers`` maps each peer router's name to its subject (``usernames`` and/or ``zids``,
    :func:`peer_subject`); each gets :data:`ROUTER_PEER_MESSAGES` in both flows on
    ``anicov/{swarm}/**``, as rules ``"<router> <flow> <message>"``.
    """
    rules, subjects, policies = [], [], []
    entries = {user: grant.entries(swarm) for user, grant in users.items()}
    for router in peers or {}:
        entries[router] = {
            (flow, message): (swarm_wildcard(swarm),)
            for flow in (INGRESS, EGRESS)
            for message in ROUTER_PEER_MESSAGES
        }
    for user, allowed in entries.items():
        rule_ids = []
        for (flow, message), keys in allowed.items():
            rule_id = f"{user} {flow} {message}"
            rules.append(
                {
                    "id": rule_id,
                    "permission": "allow",
                    "flows": [flow],
                    "messages": [message],
                    "key_exprs": list(keys),
                }
            )
            rule_ids.append(rule_id)
        subject = (peers or {}).get(user, {"usernames": [user]})
        subjects.append({"id": user, **subject})
        policies.append({"id": user, "rules": rule_ids, "subjects": [user]})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def peer_subject(router: str, zid: str, dials_us: bool) -> dict:
    """The ACL subject of peer router ``router`` (Zenoh id ``zid``) on one end of a link.

    The dialled end knows the dialler's user: ``usernames`` and ``zids`` must both match.
    The dialler sees no user on the link it opened (Zenoh authenticates the dialling side
    only), so there the subject is the peer's Zenoh id alone.
    """
    return {"usernames": [router], "zids": [zid]} if dials_us else {"zids": [zid]}


def new_zid() -> str:
    """A random Zenoh id: 32 hex digits, the first not 0 (Zenoh refuses leading zeros)."""
    return f"{secrets.randbelow(15) + 1:x}{secrets.token_hex(16)[1:]}"


@dataclass(frozen=True)
class Credentials:
    """One user's name and password (the password never appears in ``repr``)."""

    user: str
    password: str

    def __repr__(self) -> str:
        return f"Credentials(user={self.user!r}, password=<hidden>)"


def new_credentials(users: Iterable[str]) -> dict[str, Credentials]:
    """A fresh random password (:func:`secrets.token_urlsafe`) for each user."""
    return {user: Credentials(user, secrets.token_urlsafe(PASSWORD_BYTES)) for user in users}


def dictionary_text(credentials: Iterable[Credentials]) -> str:
    """The router's ``dictionary_file``: ``user:password`` lines."""
    return "".join(f"{c.user}:{c.password}\n" for c in credentials)


def secured_router_config(dictionary_file: str | Path, acl: dict) -> dict:
    """Router session config: user/password authentication against ``dictionary_file``, ACL.

    Endpoints and mode come from the router's flags; the router has no credentials of its
    own (it only accepts connections).
    """
    return {
        "transport": {"auth": {"usrpwd": {"dictionary_file": str(dictionary_file)}}},
        "access_control": acl,
    }


def client_credentials_config(credentials: Credentials) -> dict:
    """Client session config fragment: this process's own user and password."""
    return {
        "transport": {
            "auth": {"usrpwd": {"user": credentials.user, "password": credentials.password}}
        }
    }


def certificate_file(name: str) -> str:
    """File name of ``name``'s certificate (a user, ``router`` or ``router-<k>``)."""
    return f"{name}{CERTIFICATE_SUFFIX}"


def key_file(name: str) -> str:
    """File name of ``name``'s private key."""
    return f"{name}{KEY_SUFFIX}"


def client_tls_config(ca: str | Path, certificate: str | Path, key: str | Path) -> dict:
    """Client session config fragment: mutual TLS with this certificate, trusting ``ca``.

    ``protocols: ["tls"]`` makes Zenoh refuse any other link (a ``tcp/`` endpoint fails
    instead of talking in the clear); ``verify_name_on_connect`` checks that the router's
    certificate names the host of the endpoint dialled.
    """
    return {
        "transport": {
            "link": {
                "protocols": [TLS],
                "tls": {
                    "root_ca_certificate": str(ca),
                    "connect_certificate": str(certificate),
                    "connect_private_key": str(key),
                    "enable_mtls": True,
                    "verify_name_on_connect": True,
                },
            }
        }
    }


def router_tls_config(ca: str | Path, certificate: str | Path, key: str | Path) -> dict:
    """Router session config fragment: listens with mutual TLS, dials with the same certificate.

    Listening, a client must show a certificate ``ca`` signed; it dials other routers
    with the same certificate.
    """
    config = client_tls_config(ca, certificate, key)
    config["transport"]["link"]["tls"].update(
        listen_certificate=str(certificate), listen_private_key=str(key)
    )
    return config


def merged(*configs: dict) -> dict:
    """The configs merged key by key (a later value wins; nested maps are merged)."""
    result: dict = {}
    for config in configs:
        for key, value in config.items():
            if isinstance(value, dict) and isinstance(result.get(key), dict):
                result[key] = merged(result[key], value)
            else:
                result[key] = value
    return result


@dataclass(frozen=True)
class SecurityFiles:
    """Where :func:`generate` wrote a run's credentials.

    Attributes
    ----------
    folder : Path
    router : Path
        The router's json5 config (auth + ACL).
    dictionary : Path
        ``user:password`` lines.
    clients : dict of str to Path
        Each user's json5 client config.
    """

    folder: Path
    router: Path
    dictionary: Path
    clients: dict[str, Path]
    #: With several routers (:func:`generate_routers`): each router's config and dictionary,
    #: by router index (``router`` and ``dictionary`` are router 0's).
    routers: tuple[Path, ...] = ()
    dictionaries: tuple[Path, ...] = ()
    #: Each router's Zenoh id, by router index.
    zids: tuple[str, ...] = ()
    #: The run CA's certificate with mutual TLS (every link ``tls/``); None: plain ``tcp/``.
    ca: Path | None = None

    @property
    def scheme(self) -> str:
        """The endpoints' protocol these credentials are for: ``tls`` or ``tcp``."""
        return TCP if self.ca is None else TLS

    def tls_files(self, name: str) -> tuple[Path, Path]:
        """``name``'s certificate and key (a user, ``router`` or ``router-<k>``)."""
        return self.folder / certificate_file(name), self.folder / key_file(name)

    def client(self, user: str) -> Path:
        """The client config of ``user`` (``KeyError`` naming the known users otherwise)."""
        try:
            return self.clients[user]
        except KeyError:
            raise KeyError(f"user {user!r}: expected one of {sorted(self.clients)}") from None


def _write_private(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` with mode 0600, whatever the umask or a previous file."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, FILE_MODE)
    with os.fdopen(fd, "w", encoding="utf-8") as file:
        os.fchmod(file.fileno(), FILE_MODE)
        file.write(text)


def _json5(config: dict) -> str:
    return json.dumps(config, indent=2) + "\n"  # JSON is json5


class _Tls:
    """Writes a run's certificates into ``folder`` and the TLS fragments that name them.

    ``router_dir`` and ``client_dir``: where the routers and the other processes will find
    the files (e.g. the mount points in their containers); default: ``folder`` itself.
    """

    def __init__(
        self,
        folder: Path,
        swarm: str,
        ca: certs.Authority | None,
        router_dir: str | None,
        client_dir: str | None,
    ) -> None:
        """Write the CA certificate (``ca``, or a fresh run CA whose key stays in memory)."""
        self.folder = folder
        self.authority = ca or certs.new_ca(f"anicov run CA {swarm}")
        self.router_dir, self.client_dir = router_dir, client_dir
        _write_private(folder / CA_FILE, self.authority.pem)

    @staticmethod
    def forget(folder: Path) -> None:
        """Without TLS: remove an earlier call's CA certificate from ``folder``.

        So :func:`existing` does not take the folder for a TLS one.
        """
        (folder / CA_FILE).unlink(missing_ok=True)

    def _at(self, directory: str | None, name: str) -> str:
        return f"{directory.rstrip('/')}/{name}" if directory else str(self.folder / name)

    def _issue(
        self, name: str, hosts: Iterable[str], server: bool, directory: str | None
    ) -> tuple[str, str, str]:
        issued = certs.issue(self.authority, name, hosts, server)
        _write_private(self.folder / certificate_file(name), issued.certificate)
        _write_private(self.folder / key_file(name), issued.key)
        return (
            self._at(directory, CA_FILE),
            self._at(directory, certificate_file(name)),
            self._at(directory, key_file(name)),
        )

    def router(self, name: str, hosts: Iterable[str]) -> dict:
        """Issue router ``name``'s certificate for ``hosts``; its config fragment."""
        return router_tls_config(*self._issue(name, hosts, True, self.router_dir))

    def client(self, user: str) -> dict:
        """Issue ``user``'s client certificate; its config fragment."""
        return client_tls_config(*self._issue(user, (user,), False, self.client_dir))


def _router_hosts(name: str | None, hosts: Iterable[str]) -> tuple[str, ...]:
    """The router certificate's names: loopback, its own name (a compose service), ``hosts``."""
    names = (*certs.LOOPBACK_NAMES, *([name] if name else []), *hosts)
    for host in names:
        certs.subject_name(host)  # InputError naming ``hosts`` if it is no host name
    return tuple(dict.fromkeys(names))


def generate(
    out: str | Path,
    swarm: str,
    users: Mapping[str, Grant],
    dictionary_path: str | None = None,
    *,
    tls: bool = True,
    hosts: Iterable[str] = (),
    ca: certs.Authority | None = None,
    router_dir: str | None = None,
    client_dir: str | None = None,
) -> SecurityFiles:
    """Write fresh credentials, the router config and one client config per user.

    Parameters
    ----------
    out : path
        Folder to write into (created with mode 0700; existing files are replaced).
    swarm : str
        Swarm (run) name.
    users : mapping of str to Grant
        Every user of the run and its grant (:meth:`deploy.graph.RunGraph.users`).
    dictionary_path : str, optional
        The dictionary's path as the router will open it (e.g. where it is mounted in the
        router's container); default: its absolute path here.
    tls : bool
        Mutual TLS too (the default): the run CA, a certificate and key per process and
        for the router, and the ``transport.link.tls`` of every config (module docstring).
    hosts : iterable of str
        More names (IP addresses or DNS names) the router is dialled by, for its
        certificate; ``127.0.0.1``, ``localhost`` and ``::1`` always.
    ca : deploy.tls.Authority, optional
        Your own CA to sign with (:func:`deploy.tls.load_ca`); default: a fresh run CA,
        whose key is dropped once the certificates are signed.
    router_dir, client_dir : str, optional
        Where the router and the other processes will find the certificate files (their
        mount points in containers); default: their absolute paths here.

    Returns
    -------
    SecurityFiles
        Absolute paths of the files written.

    Raises
    ------
    InputError
        A host that is neither an IP address nor a DNS name.
    """
    router_hosts = _router_hosts(None, hosts) if tls else ()
    folder = Path(out).resolve()
    folder.mkdir(mode=FOLDER_MODE, parents=True, exist_ok=True)
    folder.chmod(FOLDER_MODE)
    credentials = new_credentials(users)
    secured = _Tls(folder, swarm, ca, router_dir, client_dir) if tls else _Tls.forget(folder)
    dictionary = folder / DICTIONARY_FILE
    _write_private(dictionary, dictionary_text(credentials.values()))
    router = folder / ROUTER_FILE
    acl = access_control(swarm, users)
    config = secured_router_config(dictionary_path or dictionary, acl)
    if secured:
        config = merged(config, secured.router(ROUTER, router_hosts))
    _write_private(router, _json5(config))
    clients = {}
    for user, creds in credentials.items():
        clients[user] = folder / f"{user}.json5"
        config = client_credentials_config(creds)
        if secured:
            config = merged(config, secured.client(user))
        _write_private(clients[user], _json5(config))
    return SecurityFiles(
        folder, router, dictionary, clients, ca=folder / CA_FILE if secured else None
    )


def router_file(router: int) -> str:
    """File name of router ``router``'s config with several routers: ``router-<k>.json5``."""
    return f"{router_name(router)}.json5"


def dictionary_file(router: int) -> str:
    """File name of router ``router``'s dictionary with several routers: ``users-<k>.txt``."""
    return f"users-{router}.txt"


def generate_routers(
    out: str | Path,
    swarm: str,
    users: Mapping[str, Grant],
    topology: Topology,
    hosts_of_users: Mapping[str, int],
    dictionary_path: str | None = None,
    *,
    tls: bool = True,
    hosts: Iterable[str] = (),
    ca: certs.Authority | None = None,
    router_dir: str | None = None,
    client_dir: str | None = None,
) -> SecurityFiles:
    """Fresh credentials for a swarm on several routers (module docstring, *Several routers*).

    Writes the client configs ``<user>.json5`` of every process (as :func:`generate`), and
    per router ``k``: ``router-<k>.json5`` (its Zenoh id, its own user and password for the
    routers it dials, its dictionary, and an ACL with its own host's users and its peer
    routers) and ``users-<k>.txt`` (its host's users and the routers that dial it).

    Parameters
    ----------
    out : path
        Folder to write into (mode 0700; every file 0600).
    swarm : str
    users : mapping of str to Grant
        Every user of the run and its grant (:meth:`deploy.graph.RunGraph.users`).
    topology : Topology
    hosts_of_users : mapping of str to int
        The host (router) of every user (:meth:`deploy.graph.RunGraph.hosts`).
    dictionary_path : str, optional
        Where every router will open its dictionary (e.g. the mount point in its
        container); default: the absolute path of its ``users-<k>.txt`` here.
    tls, hosts, ca, router_dir, client_dir
        As for :func:`generate`; router ``k``'s certificate (``router-<k>.pem``) also names
        ``router-<k>`` (its compose service), and it dials the other routers with it.
    """
    for name in topology.names:
        _router_hosts(name, hosts)
    folder = Path(out).resolve()
    folder.mkdir(mode=FOLDER_MODE, parents=True, exist_ok=True)
    folder.chmod(FOLDER_MODE)
    credentials = new_credentials([*users, *topology.names])
    secured = _Tls(folder, swarm, ca, router_dir, client_dir) if tls else _Tls.forget(folder)
    zids = tuple(new_zid() for _ in range(topology.routers))
    routers, dictionaries = [], []
    for k, name in enumerate(topology.names):
        local = [user for user in users if hosts_of_users[user] == k]
        dictionary = folder / dictionary_file(k)
        _write_private(
            dictionary,
            dictionary_text(
                [credentials[u] for u in local]
                + [credentials[router_name(j)] for j in topology.dialled_by(k)]
            ),
        )
        peers = {
            router_name(j): peer_subject(router_name(j), zids[j], dials_us=True)
            for j in topology.dialled_by(k)
        }
        peers.update(
            {
                router_name(j): peer_subject(router_name(j), zids[j], dials_us=False)
                for j in topology.dials(k)
            }
        )
        config = secured_router_config(
            dictionary_path or dictionary,
            access_control(swarm, {u: users[u] for u in local}, peers),
        )
        config["id"] = zids[k]
        config["transport"]["auth"]["usrpwd"].update(user=name, password=credentials[name].password)
        if secured:
            config = merged(config, secured.router(name, _router_hosts(name, hosts)))
        routers.append(folder / router_file(k))
        _write_private(routers[-1], _json5(config))
        dictionaries.append(dictionary)
    clients = {}
    for user in users:
        clients[user] = folder / f"{user}.json5"
        config = client_credentials_config(credentials[user])
        if secured:
            config = merged(config, secured.client(user))
        _write_private(clients[user], _json5(config))
    return SecurityFiles(
        folder,
        routers[0],
        dictionaries[0],
        clients,
        tuple(routers),
        tuple(dictionaries),
        zids,
        ca=folder / CA_FILE if secured else None,
    )


def existing(folder: str | Path, users: Iterable[str] = ()) -> SecurityFiles:
    """The files :func:`generate` wrote into ``folder`` earlier (e.g. for a shared router).

    Parameters
    ----------
    folder : path
    users : iterable of str
        Users that must have a client config there.

    With a ``ca.pem`` there (mutual TLS), each of ``users`` must also have its certificate
    and key, the certificate signed by that CA, valid now, and the key its own.

    Raises
    ------
    ValueError
        Naming the folder and what is missing or wrong (:class:`InputError`).
    """
    folder = Path(folder).resolve()
    router, dictionary = folder / ROUTER_FILE, folder / DICTIONARY_FILE
    if not router.is_file() or not dictionary.is_file():
        raise InputError(
            f"{folder}: expected {ROUTER_FILE} and {DICTIONARY_FILE} written by "
            "python -m deploy.security"
        )
    names = [line.partition(":")[0] for line in dictionary.read_text().splitlines() if line]
    clients = {name: folder / f"{name}.json5" for name in names}
    missing = sorted({*users} - {name for name, path in clients.items() if path.is_file()})
    if missing:
        raise InputError(f"{folder}: no credentials for {missing}")
    ca = folder / CA_FILE
    files = SecurityFiles(folder, router, dictionary, clients, ca=ca if ca.is_file() else None)
    if files.ca is not None:
        for user in users:
            certs.check_issued(ca, *files.tls_files(user), field=str(folder))
    return files


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``python -m deploy.security``."""
    parser.description = __doc__.splitlines()[0]
    parser.add_argument(
        "--swarm",
        required=True,
        type=validate_swarm,
        metavar="NAME",
        help="swarm (run) name the ACL is written for",
    )
    parser.add_argument(
        "--scenario",
        required=True,
        metavar="SCENARIO",
        help="the scenario (a shipped name or a file): one user per process of its run",
    )
    parser.add_argument(
        "--out",
        required=True,
        type=Path,
        metavar="DIR",
        help="folder to write the credentials and configs into",
    )
    parser.add_argument(
        "--host",
        action="append",
        default=[],
        metavar="NAME",
        help="a name or IP address the clients dial the router by, for its "
        "certificate (repeatable; 127.0.0.1, localhost, ::1 always)",
    )
    parser.add_argument(
        "--ca-cert",
        type=Path,
        metavar="FILE",
        help="sign with your own CA (PEM certificate; with --ca-key) instead of a fresh run CA",
    )
    parser.add_argument(
        "--ca-key",
        type=Path,
        metavar="FILE",
        help="the private key of --ca-cert (PEM, unencrypted)",
    )
    parser.add_argument(
        "--no-tls",
        action="store_true",
        help="no certificates: authentication and access control on plain "
        "tcp/ endpoints (readable by anyone on the path)",
    )


def run(args: argparse.Namespace) -> int:
    """Generate the files; exit code 0, or 2 on bad input."""
    # here: the run graph knows the users, and it renders its grants from this module
    from deploy.graph import build
    from deploy.scenario import load_scenario

    try:
        users = build(load_scenario(args.scenario), args.swarm).users()
        if (args.ca_cert is None) != (args.ca_key is None):
            raise InputError("--ca-key: expected --ca-cert and --ca-key together, or neither")
        if args.no_tls and (args.ca_cert or args.host):
            raise InputError("--no-tls: expected no --ca-cert, --ca-key or --host with it")
        for host in args.host:
            certs.subject_name(host, "--host")
        ca = certs.load_ca(args.ca_cert, args.ca_key) if args.ca_cert else None
        files = generate(args.out, args.swarm, users, tls=not args.no_tls, hosts=args.host, ca=ca)
    except InputError as exc:
        print(f"python -m deploy.security: {exc}", file=sys.stderr)
        return 2
    print(f"router config {files.router}")
    if files.ca is not None:
        print(f"CA certificate {files.ca} (every link tls/, mutual TLS)")
    for user, path in files.clients.items():
        print(f"{user} {path}")
    return 0


if __name__ == "__main__":
    _parser = argparse.ArgumentParser(prog="python -m deploy.security")
    add_arguments(_parser)
    sys.exit(run(_parser.parse_args()))
