"""The ``rmw_zenoh`` transport: ROS 2 traffic written over the process's own Zenoh session.

What rmw_zenoh itself puts on Zenoh (:mod:`anicov.ros2.rmw_zenoh`): each topic on its key
``<domain>/<fqn>/<type>/<hash>``, every sample with its 33-byte attachment (sequence
number from 1, source timestamp, the publisher's GID), and liveliness tokens for the node
and for each publisher and subscription, so the ROS 2 graph of an rmw_zenoh host (``ros2
topic list``, ``ros2 node list``) sees this process as node ``node_name``. No ROS 2
install is needed; the robots' hosts need rmw_zenoh and a route to our router.

An endpoint's GID is the first 16 bytes of a BLAKE2b hash of its liveliness token: fixed
by what the endpoint is, as rmw_zenoh derives it from a hash of the token too.
"""

from __future__ import annotations

import hashlib
import itertools
import threading
import time
from collections.abc import Callable

import zenoh

from anicov.ros2 import rmw_zenoh
from anicov.ros2.face import Qos

#: The node's namespace in the graph: the robots' namespaces are in the topic names.
NODE_NAMESPACE = "/"


def _gid(token: str) -> bytes:
    return rmw_zenoh.make_gid(hashlib.blake2b(token.encode(), digest_size=16).digest())


class ZenohTransport:
    """ROS 2 node ``node_name`` in ``domain_id``, on ``session``.

    Parameters
    ----------
    session : zenoh.Session
        The process's session; it stays open after :meth:`close`.
    node_name : str
    domain_id : int
    clock_ns : callable
        Source timestamps of the attachments, ns since the UNIX epoch.
    """

    def __init__(
        self,
        session: zenoh.Session,
        node_name: str,
        domain_id: int,
        clock_ns: Callable[[], int] = time.time_ns,
    ) -> None:
        self._session = session
        self._node_name = node_name
        self._domain_id = domain_id
        self._clock_ns = clock_ns
        self._zid = str(session.info.zid())
        self._node_id = 0
        self._entity_ids = itertools.count(1)
        liveliness = session.liveliness()
        self._declared: list = [
            liveliness.declare_token(
                rmw_zenoh.node_token(domain_id, self._zid, self._node_id, NODE_NAMESPACE, node_name)
            )
        ]

    def _token(self, kind: str, topic: str, message_type: type, qos: Qos) -> str:
        token = rmw_zenoh.endpoint_token(
            kind,
            self._domain_id,
            self._zid,
            self._node_id,
            next(self._entity_ids),
            NODE_NAMESPACE,
            self._node_name,
            topic,
            message_type.DDS_NAME,
            message_type.TYPE_HASH,
            qos,
        )
        self._declared.append(self._session.liveliness().declare_token(token))
        return token

    def _key(self, topic: str, message_type: type) -> str:
        return rmw_zenoh.topic_key(
            self._domain_id, topic, message_type.DDS_NAME, message_type.TYPE_HASH
        )

    def publisher(self, topic: str, message_type: type, qos: Qos) -> Callable[[bytes], None]:
        """A function publishing one CDR payload on ``topic``, with its attachment."""
        gid = _gid(self._token(rmw_zenoh.PUBLISHER, topic, message_type, qos))
        reliable = qos.reliability == "reliable"
        publisher = self._session.declare_publisher(
            self._key(topic, message_type),
            reliability=zenoh.Reliability.RELIABLE if reliable else zenoh.Reliability.BEST_EFFORT,
            congestion_control=zenoh.CongestionControl.DROP,
        )
        self._declared.append(publisher)
        sequence = itertools.count(1)
        lock = threading.Lock()  # the sequence numbers of one publisher stay in order

        def publish(payload: bytes) -> None:
            with lock:
                attachment = rmw_zenoh.Attachment(next(sequence), self._clock_ns(), gid)
                publisher.put(payload, attachment=attachment.encode())

        return publish

    def subscribe(
        self, topic: str, message_type: type, qos: Qos, callback: Callable[[bytes], None]
    ) -> None:
        """Call ``callback(cdr_bytes)`` on a Zenoh thread for every sample of ``topic``."""
        self._token(rmw_zenoh.SUBSCRIPTION, topic, message_type, qos)

        def received(sample: zenoh.Sample) -> None:
            callback(sample.payload.to_bytes())

        self._declared.append(
            self._session.declare_subscriber(self._key(topic, message_type), received)
        )

    def close(self) -> None:
        """Undeclare the subscribers, publishers and tokens (not the session)."""
        for declared in reversed(self._declared):
            declared.undeclare()
        self._declared.clear()
