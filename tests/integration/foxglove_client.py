"""A minimal client of Foxglove's WebSocket protocol, as the Foxglove app speaks it.

It connects with the SDK's subprotocol, reads the ``serverInfo`` and ``advertise`` JSON
messages, sends ``subscribe``, and decodes the binary ``messageData`` frames: opcode 1,
subscription id (uint32 LE), log time (uint64 LE, ns), then the payload, decoded with
``foxglove-schemas-protobuf`` for Foxglove's schemas and as JSON for JSON channels.
"""

from __future__ import annotations

import contextlib
import importlib
import json
import struct
import time
from collections.abc import Iterator
from typing import Any

from websockets.sync.client import connect

SUBPROTOCOL = "foxglove.sdk.v1"
MESSAGE_DATA = 1
_HEADER = struct.Struct("<BIQ")


def protobuf_class(schema_name: str) -> type:
    """The ``foxglove-schemas-protobuf`` class of a Foxglove schema (``foxglove.Log``)."""
    package, name = schema_name.rsplit(".", 1)
    assert package == "foxglove", schema_name
    return getattr(importlib.import_module(f"foxglove_schemas_protobuf.{name}_pb2"), name)


class FoxgloveClient:
    """One connection to ``url`` (``ws://HOST:PORT``); use as a context manager.

    Attributes
    ----------
    server_info : dict
        The server's first message.
    channels : dict of str to dict
        Advertised channels by topic (``id``, ``encoding``, ``schemaName``, ...).
    """

    def __init__(self, url: str, timeout_s: float = 10.0) -> None:
        self._stack = contextlib.ExitStack()
        self._socket = self._stack.enter_context(
            connect(url, subprotocols=[SUBPROTOCOL], open_timeout=timeout_s)
        )
        self.server_info = json.loads(self._socket.recv(timeout=timeout_s))
        assert self.server_info["op"] == "serverInfo", self.server_info
        self.channels: dict[str, dict] = {}
        self._subscriptions: dict[int, dict] = {}

    def __enter__(self) -> FoxgloveClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self._stack.close()

    def _take(self, raw: str | bytes) -> tuple[str, int, Any] | None:
        if isinstance(raw, str):
            message = json.loads(raw)
            if message["op"] == "advertise":
                self.channels.update({c["topic"]: c for c in message["channels"]})
            return None
        opcode, subscription, log_time_ns = _HEADER.unpack_from(raw)
        assert opcode == MESSAGE_DATA, opcode
        channel = self._subscriptions[subscription]
        payload = raw[_HEADER.size :]
        if channel["encoding"] == "json":
            return channel["topic"], log_time_ns, json.loads(payload)
        decoded = protobuf_class(channel["schemaName"])()
        decoded.ParseFromString(payload)
        return channel["topic"], log_time_ns, decoded

    def wait_for_channels(self, topics: set[str], timeout_s: float) -> None:
        """Read until every topic of ``topics`` is advertised."""
        deadline = time.monotonic() + timeout_s
        while not topics <= set(self.channels):
            self._take(self._socket.recv(timeout=max(0.01, deadline - time.monotonic())))

    def subscribe(self, topics: list[str]) -> None:
        """Subscribe to ``topics`` (advertised already)."""
        subscriptions = []
        for topic in topics:
            channel = self.channels[topic]
            subscription = len(self._subscriptions) + 1
            self._subscriptions[subscription] = channel
            subscriptions.append({"id": subscription, "channelId": channel["id"]})
        self._socket.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))

    def messages(self, timeout_s: float) -> Iterator[tuple[str, int, Any]]:
        """``(topic, log_time_ns, decoded)`` of the subscribed channels until ``timeout_s``
        passes (then ``TimeoutError``)."""
        deadline = time.monotonic() + timeout_s
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise TimeoutError(f"no end within {timeout_s} s")
            item = self._take(self._socket.recv(timeout=remaining))
            if item is not None:
                yield item
