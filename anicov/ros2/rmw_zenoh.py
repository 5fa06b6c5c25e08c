"""rmw_zenoh's wire format, so a process can speak ROS 2 over its own Zenoh session (pure).

Written after ros2/rmw_zenoh ``docs/design.md`` at commit
``2feea92b2e423b74ae2a4c0171c56ac851db45af`` (sections *Topic and Service name mapping
to Zenoh key expressions*, *Graph Cache*, *Publishers*) and its
``rmw_zenoh_cpp/src/detail/liveliness_utils.cpp`` (``qos_to_keyexpr``, ``Entity``,
``mangle_name``) and ``qos.cpp`` (the defaults the QoS string omits), as on the Jazzy and
later (Kilted, Rolling) branches:

- **Topic key** (:func:`topic_key`): ``<domain_id>/<fully qualified name without its
  leading '/'>/<DDS type name>/<type hash>``, e.g.
  ``0/robot_1/cmd_vel/geometry_msgs::msg::dds_::Twist_/RIHS01_9c45...8d2a``.
- **Attachment** of every sample (:class:`Attachment`), 33 bytes: the publisher's sequence
  number (int64 little endian, from 1), the source timestamp (int64 ns since the UNIX
  epoch, little endian), the GID length (one byte, 16) and the 16-byte GID.
- **Liveliness tokens** (:func:`node_token`, :func:`endpoint_token`, parsed back by
  :func:`parse_token`): ``@ros2_lv/<domain_id>/<zid>/<node_id>/<entity_id>/<kind>/
  <enclave>/<namespace>/<node_name>`` for a node (``kind`` ``NN``, ``entity_id`` = its
  ``node_id``), followed by ``/<topic fqn>/<DDS type name>/<type hash>/<qos>`` for a
  publisher (``MP``), subscription (``MS``), service server (``SS``) or client (``SC``).
  Names are *mangled*: every ``/`` becomes ``%`` (so the empty namespace ``/`` is ``%``
  and ``/chatter`` is ``%chatter``). The QoS string (:func:`qos_keyexpr`) is
  ``<reliability>:<durability>:<history>,<depth>:<deadline s>,<ns>:<lifespan s>,<ns>:
  <liveliness>,<lease s>,<ns>`` where every value equal to rmw_zenoh's default (reliable,
  volatile, keep last, depth 42, infinite durations, automatic liveliness) is left empty
  and the others are rmw's enum numbers.
- **Payload**: CDR with the little-endian encapsulation header (:mod:`anicov.ros2.cdr`).

The ``zid`` is the Zenoh session id as text (``str(session.info.zid())``); node and
entity ids are integers unique within the session (rmw_zenoh counts them per context),
chosen by the caller. rmw_zenoh derives an entity's GID from an XXH3-128 hash of its
token; a subscriber uses it only to tell publishers apart, so :func:`make_gid` draws it
from the caller's random generator or takes given bytes instead.

**Humble** (not verified here: no rmw_zenoh host runs on this machine). ROS 2 Humble has
no type hashes (REP 2011 came with Iron): rmw_zenoh's ``humble`` branch writes the
placeholder :data:`HUMBLE_TYPE_HASH` (``TypeHashNotSupported``) in the hash segment of
topic keys and tokens, so a Jazzy-or-later key never matches a Humble one; pass
``type_hash=HUMBLE_TYPE_HASH`` to talk to Humble hosts.
"""

from __future__ import annotations

import random
import re
import struct
from dataclasses import dataclass

import numpy as np

from anicov.fields import LITERAL, InputError
from anicov.ros2.face import Qos, check_name

ADMIN_SPACE = "@ros2_lv"
"""First chunk of every liveliness token (a Zenoh hermetic namespace)."""
HUMBLE_TYPE_HASH = "TypeHashNotSupported"
"""What rmw_zenoh on Humble writes where later distributions write the RIHS01 hash."""
GID_SIZE = 16
ATTACHMENT_SIZE = 8 + 8 + 1 + GID_SIZE
NODE, PUBLISHER, SUBSCRIPTION, SERVICE, CLIENT = "NN", "MP", "MS", "SS", "SC"
ENTITY_KINDS = (NODE, PUBLISHER, SUBSCRIPTION, SERVICE, CLIENT)
ENDPOINT_KINDS = (PUBLISHER, SUBSCRIPTION, SERVICE, CLIENT)
DEFAULT_ENCLAVE = "/"
DEFAULT_DEPTH = 42
"""rmw_zenoh's default ``keep_last`` depth (``qos.cpp``), omitted from QoS strings."""

# rmw's enum numbers (rmw/types.h) of the policies :class:`Qos` names.
_RELIABILITY = {"reliable": 1, "best_effort": 2}
_DURABILITY = {"transient_local": 1, "volatile": 2}
_HISTORY = {"keep_last": 1, "keep_all": 2}
_DEFAULT_QOS = Qos("reliable", "volatile", "keep_last", DEFAULT_DEPTH)
_ATTACHMENT = struct.Struct("<qqB16s")
_ZID = re.compile(r"[0-9a-f]{1,32}")
_DECIMAL = re.compile(r"0|[1-9][0-9]*")
_TYPE_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(::[A-Za-z_][A-Za-z0-9_]*)+")
_TYPE_HASH = re.compile(rf"RIHS01_[0-9a-f]{{64}}|{HUMBLE_TYPE_HASH}")


def mangle(name: str) -> str:
    """``name`` with every ``/`` replaced by ``%`` (one key chunk)."""
    return name.replace("/", "%")


def demangle(chunk: str) -> str:
    """The inverse of :func:`mangle`."""
    return chunk.replace("%", "/")


def _domain(value, name: str = "domain_id") -> int:
    return LITERAL.integer(value, name, maximum=2**32 - 1)


def _type(dds_type_name, type_hash) -> tuple[str, str]:
    dds_type_name = LITERAL.text(dds_type_name, "dds_type_name")
    if not _TYPE_NAME.fullmatch(dds_type_name):
        raise InputError(
            f"dds_type_name: expected a DDS type name such as "
            f"'geometry_msgs::msg::dds_::Twist_', got {dds_type_name!r}"
        )
    type_hash = LITERAL.text(type_hash, "type_hash")
    if not _TYPE_HASH.fullmatch(type_hash):
        raise InputError(
            f"type_hash: expected 'RIHS01_' and 64 hex digits, or {HUMBLE_TYPE_HASH!r}, "
            f"got {type_hash!r}"
        )
    return dds_type_name, type_hash


def topic_key(domain_id: int, fqn: str, dds_type_name: str, type_hash: str) -> str:
    """The Zenoh key expression of topic ``fqn`` (or service) in ``domain_id``.

    Parameters
    ----------
    domain_id : int
        ``ROS_DOMAIN_ID``.
    fqn : str
        Fully qualified name, e.g. ``"/robot_1/cmd_vel"``.
    dds_type_name : str
        E.g. ``Twist.DDS_NAME`` (``"geometry_msgs::msg::dds_::Twist_"``).
    type_hash : str
        ``"RIHS01_<64 hex>"`` (e.g. ``Twist.TYPE_HASH``), or :data:`HUMBLE_TYPE_HASH`.
    """
    domain_id = _domain(domain_id)
    fqn = check_name(fqn, "fqn", absolute=True)
    dds_type_name, type_hash = _type(dds_type_name, type_hash)
    return f"{domain_id}/{fqn[1:]}/{dds_type_name}/{type_hash}"


# -- the attachment --------------------------------------------------------------------


def make_gid(source: bytes | np.random.Generator | random.Random) -> bytes:
    """A 16-byte GID, from ``source``: given bytes (16 of them) or a random generator.

    A :class:`numpy.random.Generator` or :class:`random.Random` gives 16 bytes drawn
    from it.
    """
    if isinstance(source, np.random.Generator):
        return source.bytes(GID_SIZE)
    if isinstance(source, random.Random):
        return source.randbytes(GID_SIZE)
    if isinstance(source, bytes | bytearray) and len(source) == GID_SIZE:
        return bytes(source)
    raise InputError(
        f"gid: expected {GID_SIZE} bytes or a random generator, got {LITERAL.found(source)}",
        kind="bad_type",
    )


@dataclass(frozen=True)
class Attachment:
    """The attachment rmw_zenoh puts on every published sample.

    Attributes
    ----------
    sequence_number : int
        The publisher's count of samples, from 1 (int64).
    source_timestamp_ns : int
        When the sample was published, ns since the UNIX epoch (int64).
    gid : bytes
        The publisher's 16-byte GID.
    """

    sequence_number: int
    source_timestamp_ns: int
    gid: bytes

    def __post_init__(self) -> None:
        LITERAL.integer(self.sequence_number, "attachment.sequence_number", minimum=-(2**63))
        LITERAL.integer(
            self.source_timestamp_ns, "attachment.source_timestamp_ns", minimum=-(2**63)
        )
        if not isinstance(self.gid, bytes) or len(self.gid) != GID_SIZE:
            raise InputError(
                f"attachment.gid: expected {GID_SIZE} bytes, got {LITERAL.found(self.gid)}",
                kind="bad_shape",
            )

    def encode(self) -> bytes:
        """The 33 bytes."""
        return _ATTACHMENT.pack(self.sequence_number, self.source_timestamp_ns, GID_SIZE, self.gid)

    @classmethod
    def decode(cls, data) -> Attachment:
        """The attachment in ``data``.

        :class:`InputError` unless it is 33 bytes with a GID length of 16.
        """
        if not isinstance(data, bytes | bytearray | memoryview):
            raise InputError(
                f"attachment: expected bytes, got {type(data).__name__}", kind="bad_type"
            )
        if len(data) != ATTACHMENT_SIZE:
            raise InputError(
                f"attachment: expected {ATTACHMENT_SIZE} bytes, got {len(data)}",
                kind="bad_shape",
            )
        sequence_number, stamp_ns, gid_size, gid = _ATTACHMENT.unpack(bytes(data))
        if gid_size != GID_SIZE:
            raise InputError(
                f"attachment: expected a GID length of {GID_SIZE}, got {gid_size}",
                kind="bad_shape",
            )
        return cls(sequence_number, stamp_ns, gid)


# -- QoS -------------------------------------------------------------------------------


def qos_keyexpr(qos: Qos) -> str:
    """The QoS chunk of an endpoint token (deadline, lifespan, liveliness: defaults)."""
    reliability = _policy(qos.reliability, _RELIABILITY, "qos.reliability")
    durability = _policy(qos.durability, _DURABILITY, "qos.durability")
    history = _policy(qos.history, _HISTORY, "qos.history")
    depth = LITERAL.integer(qos.depth, "qos.depth", minimum=1, maximum=2**31 - 1)

    def shown(value, default) -> str:
        return "" if value == default else str(value)

    return (
        f"{shown(reliability, _RELIABILITY[_DEFAULT_QOS.reliability])}:"
        f"{shown(durability, _DURABILITY[_DEFAULT_QOS.durability])}:"
        f"{shown(history, _HISTORY[_DEFAULT_QOS.history])},{shown(depth, DEFAULT_DEPTH)}:"
        ",:,:,,"
    )


def _policy(value, table: dict[str, int], name: str) -> int:
    return table[LITERAL.text(value, name, choices=tuple(table))]


def parse_qos_keyexpr(chunk: str) -> Qos:
    """The :class:`Qos` of a token's QoS chunk.

    Deadline, lifespan and liveliness are checked to be numbers (or empty) and dropped:
    anicov uses none of them.
    """
    parts = chunk.split(":")
    if len(parts) != 6 or [p.count(",") for p in parts] != [0, 0, 1, 1, 1, 2]:
        raise InputError(f"token qos: expected rmw_zenoh's QoS format, got {chunk!r}")
    values = [value for part in parts for value in part.split(",")]
    if not all(value == "" or _DECIMAL.fullmatch(value) for value in values):
        raise InputError(f"token qos: expected decimal numbers, got {chunk!r}")
    reliability, durability, history, depth = values[:4]

    def policy(value: str, table: dict[str, int], default: str, name: str) -> str:
        if not value:
            return default
        names = {number: key for key, number in table.items()}
        if int(value) not in names:
            raise InputError(f"token qos: unsupported {name} {value} in {chunk!r}")
        return names[int(value)]

    return Qos(
        policy(reliability, _RELIABILITY, _DEFAULT_QOS.reliability, "reliability"),
        policy(durability, _DURABILITY, _DEFAULT_QOS.durability, "durability"),
        policy(history, _HISTORY, _DEFAULT_QOS.history, "history"),
        int(depth) if depth else DEFAULT_DEPTH,
    )


# -- liveliness tokens -----------------------------------------------------------------


@dataclass(frozen=True)
class Token:
    """A liveliness token, parsed (:func:`parse_token`).

    Attributes
    ----------
    domain_id : int
    zid : str
        The Zenoh session id (hex).
    node_id, entity_id : int
        Ids within the session; equal for a node.
    kind : str
        ``NN``, ``MP``, ``MS``, ``SS`` or ``SC``.
    enclave, namespace, node_name : str
        Demangled: ``"/"``, ``"/robot_1"``, ``"anicov_agent_1"``.
    topic, dds_type_name, type_hash : str or None
        The endpoint's fully qualified name, type and hash; None for a node.
    qos : Qos or None
        The endpoint's QoS; None for a node.
    """

    domain_id: int
    zid: str
    node_id: int
    entity_id: int
    kind: str
    enclave: str
    namespace: str
    node_name: str
    topic: str | None = None
    dds_type_name: str | None = None
    type_hash: str | None = None
    qos: Qos | None = None


def _node_chunks(domain_id, zid, node_id, entity_id, kind, namespace, node_name, enclave):
    domain_id = _domain(domain_id)
    zid = LITERAL.text(zid, "zid")
    if not _ZID.fullmatch(zid):
        raise InputError(f"zid: expected 1 to 32 lowercase hex digits, got {zid!r}")
    node_id = LITERAL.integer(node_id, "node_id")
    entity_id = LITERAL.integer(entity_id, "entity_id")
    namespace = check_name(namespace, "namespace", absolute=True) if namespace != "/" else "/"
    node_name = check_name(node_name, "node_name", absolute=False)
    if "/" in node_name:
        raise InputError(f"node_name: expected a single token, got {node_name!r}")
    enclave = check_name(enclave, "enclave", absolute=True) if enclave != "/" else "/"
    return [
        ADMIN_SPACE,
        str(domain_id),
        zid,
        str(node_id),
        str(entity_id),
        kind,
        mangle(enclave),
        mangle(namespace),
        node_name,
    ]


def node_token(
    domain_id: int,
    zid: str,
    node_id: int,
    namespace: str,
    node_name: str,
    enclave: str = DEFAULT_ENCLAVE,
) -> str:
    """The liveliness token of a node.

    Parameters
    ----------
    domain_id : int
    zid : str
        The session id, ``str(session.info.zid())``.
    node_id : int
        The node's id within the session.
    namespace : str
        Absolute: ``"/"`` (none) or ``"/robot_1"``.
    node_name : str
        One token: ``"listener"``.
    enclave : str
        The SROS enclave, ``"/"`` when not set.
    """
    chunks = _node_chunks(domain_id, zid, node_id, node_id, NODE, namespace, node_name, enclave)
    return "/".join(chunks)


def endpoint_token(
    kind: str,
    domain_id: int,
    zid: str,
    node_id: int,
    entity_id: int,
    namespace: str,
    node_name: str,
    topic: str,
    dds_type_name: str,
    type_hash: str,
    qos: Qos,
    enclave: str = DEFAULT_ENCLAVE,
) -> str:
    """The liveliness token of an endpoint of a node (see :func:`node_token`).

    ``kind`` is ``"MP"`` (publisher), ``"MS"`` (subscription), ``"SS"`` (service server)
    or ``"SC"`` (service client).

    ``topic`` is the fully qualified name (``"/robot_1/cmd_vel"``), ``entity_id`` the
    endpoint's id within the session, ``qos`` as the endpoint was created.
    """
    kind = LITERAL.text(kind, "kind", choices=ENDPOINT_KINDS)
    chunks = _node_chunks(domain_id, zid, node_id, entity_id, kind, namespace, node_name, enclave)
    topic = check_name(topic, "topic", absolute=True)
    dds_type_name, type_hash = _type(dds_type_name, type_hash)
    if not isinstance(qos, Qos):
        raise InputError(f"qos: expected a Qos, got {type(qos).__name__}", kind="bad_type")
    return "/".join([*chunks, mangle(topic), dds_type_name, type_hash, qos_keyexpr(qos)])


def liveliness_key(domain_id: int) -> str:
    """The key expression matching every token of ``domain_id``: ``@ros2_lv/<d>/**``."""
    return f"{ADMIN_SPACE}/{_domain(domain_id)}/**"


def parse_token(key: str) -> Token:
    """The entity a liveliness token key expression describes.

    Raises
    ------
    InputError
        If ``key`` is not a token of the format above (wrong admin space, number of
        chunks, kind, ids, names or QoS).
    """
    key = LITERAL.text(key, "token")
    chunks = key.split("/")
    if chunks[0] != ADMIN_SPACE or len(chunks) not in (9, 13) or "" in chunks:
        raise InputError(
            f"token: expected '{ADMIN_SPACE}/' and 9 (node) or 13 (endpoint) chunks, got {key!r}"
        )
    domain, zid, node_id, entity_id, kind, enclave, namespace, node_name = chunks[1:9]
    for text, name in ((domain, "domain_id"), (node_id, "node_id"), (entity_id, "entity_id")):
        if not _DECIMAL.fullmatch(text):
            raise InputError(f"token {name}: expected a decimal number, got {text!r} in {key!r}")
    expected = (NODE,) if len(chunks) == 9 else ENDPOINT_KINDS
    if kind not in expected:
        raise InputError(f"token kind: expected one of {list(expected)}, got {kind!r} in {key!r}")
    node = dict(
        domain_id=int(domain),
        zid=zid,
        node_id=int(node_id),
        entity_id=int(entity_id),
        kind=kind,
        enclave=demangle(enclave),
        namespace=demangle(namespace),
        node_name=node_name,
    )
    _node_chunks(**node)  # checks every field as a token of ours would have it
    if len(chunks) == 9:
        return Token(**node)
    topic, dds_type_name, type_hash, qos = chunks[9:]
    topic = check_name(demangle(topic), "token topic", absolute=True)
    dds_type_name, type_hash = _type(dds_type_name, type_hash)
    return Token(
        **node,
        topic=topic,
        dds_type_name=dds_type_name,
        type_hash=type_hash,
        qos=parse_qos_keyexpr(qos),
    )
