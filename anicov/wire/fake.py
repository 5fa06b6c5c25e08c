"""A stand-in for ``zenoh.Session`` that a node's loop runs against without a router.

A seam of the wire, shipped with it: the unit tests and the bench's replay of an agent
(``bench/swarm/replay.py``) run the real nodes on it.

It implements what the processes use (publishers, ``put``, subscribers with a callback or
a ring/FIFO channel, liveliness subscribers, queryables and ``get``) and nothing else:

- :meth:`FakeSession.deliver` hands a sample to every subscriber whose key expression
  intersects its key, as the router would (a channel keeps all until taken);
- :attr:`FakeSession.puts` records every ``(key, payload)`` the node put, in order;
- :meth:`FakeSession.set_alive` makes a liveliness token appear or vanish;
- a ``get`` collects the replies of the queryables declared on this session (its own),
  and of :meth:`FakeSession.answer`; its channel is complete once taken empty;
- a ring channel keeps everything delivered until it is taken, unless the session was
  given ``ring_capacity`` (Zenoh's rings do not tell their capacity): then the ring of a
  subscriber on key ``k`` keeps the newest ``ring_capacity(k)`` samples, as Zenoh's would.

Key expressions match with Zenoh's own :meth:`zenoh.KeyExpr.intersects`.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import zenoh
from zenoh.handlers import Callback, FifoChannel, RingChannel


@dataclass(frozen=True)
class FakePayload:
    """The ``sample.payload`` of a fake sample."""

    data: bytes

    def to_bytes(self) -> bytes:
        """The payload bytes."""
        return self.data


class FakeSample:
    """What a subscriber receives: ``key_expr``, ``payload``, ``kind``."""

    def __init__(self, key_expr: str, payload: FakePayload, kind: zenoh.SampleKind) -> None:
        self.key_expr, self.payload, self.kind = key_expr, payload, kind


def sample(
    key: str, payload: bytes = b"", kind: zenoh.SampleKind = zenoh.SampleKind.PUT
) -> FakeSample:
    """A sample on ``key``."""
    return FakeSample(key, FakePayload(payload), kind)


@dataclass(frozen=True)
class FakeReply:
    """A query's reply: ``ok`` holds the sample."""

    ok: FakeSample


class _Declared:
    """Anything declared on the session: undeclaring removes it."""

    def __init__(self, session: FakeSession, key: str) -> None:
        self._session = session
        self.key = key
        self.declared = True

    def undeclare(self) -> None:
        self.declared = False
        self._session._declared.remove(self)


class FakeSubscriber(_Declared):
    """A subscriber: a callback (called at delivery) or a channel (``try_recv``).

    Zenoh's ring and FIFO channels do not tell their capacity, so a fake channel keeps
    everything delivered until it is taken; a ring given a ``capacity`` keeps the newest
    ``capacity`` samples (a delivery to a full ring drops its oldest).
    """

    def __init__(
        self, session: FakeSession, key: str, handler, capacity: int | None = None
    ) -> None:
        super().__init__(session, key)
        if isinstance(handler, Callback):
            self._callback = handler.callback
        elif isinstance(handler, RingChannel | FifoChannel):
            self._callback = None
        else:
            self._callback = handler  # a plain function
        ring = isinstance(handler, RingChannel)
        self._queue: deque[FakeSample] = deque(maxlen=capacity if ring else None)

    def offer(self, item: FakeSample) -> None:
        """A delivered sample: called back, or queued (a full ring drops its oldest)."""
        if self._callback is not None:
            self._callback(item)
        else:
            self._queue.append(item)

    def try_recv(self) -> FakeSample | None:
        """The oldest queued sample, or None."""
        return self._queue.popleft() if self._queue else None


class FakePublisher(_Declared):
    """A publisher: each ``put`` is recorded and delivered."""

    def put(self, payload: bytes, **_options) -> None:
        """Put ``payload`` on this publisher's key (recorded in the session's ``puts``)."""
        self._session.put(self.key, payload)


class FakeQueryable(_Declared):
    """A queryable: its callback answers the session's own queries."""

    def __init__(self, session: FakeSession, key: str, handler) -> None:
        super().__init__(session, key)
        self.callback = handler.callback if isinstance(handler, Callback) else handler


class FakeQuery:
    """What a queryable's callback receives: ``reply(key, payload)``."""

    def __init__(self, selector: str) -> None:
        self.selector = selector
        self.replies: list[FakeReply] = []

    def reply(self, key: str, payload: bytes, **_options) -> None:
        """Answer the query on ``key``."""
        self.replies.append(FakeReply(sample(key, payload)))


class FakeReplies:
    """A ``get``'s channel: its replies, then complete (``try_recv`` raises ZError)."""

    def __init__(self, replies: list[FakeReply]) -> None:
        self._replies = deque(replies)

    def try_recv(self):
        """The next reply, or None once every reply was taken."""
        if self._replies:
            return self._replies.popleft()
        raise zenoh.ZError("the query is complete")


class _Liveliness:
    def __init__(self, session: FakeSession) -> None:
        self._session = session

    def declare_subscriber(self, key: str, handler, history: bool = False) -> FakeSubscriber:
        subscriber = FakeSubscriber(self._session, key, handler)
        subscriber.liveliness = True
        self._session._declared.append(subscriber)
        if history:
            for token in sorted(self._session.tokens):
                if _intersects(key, token):
                    subscriber.offer(sample(token))
        return subscriber

    def declare_token(self, key: str) -> _Declared:
        self._session.set_alive(key, True)
        token = _Declared(self._session, key)
        self._session._declared.append(token)
        return token

    def get(self, key: str, **_options) -> list:
        return [
            FakeReply(sample(token))
            for token in sorted(self._session.tokens)
            if _intersects(key, token)
        ]


def _intersects(a: str, b: str) -> bool:
    return zenoh.KeyExpr(a).intersects(zenoh.KeyExpr(b))


@dataclass
class FakeSession:
    """See the module docstring."""

    puts: list[tuple[str, bytes]] = field(default_factory=list)
    queries: list[str] = field(default_factory=list)
    #: Key -> the capacity of a ring channel declared on it (None: keep everything).
    ring_capacity: Callable[[str], int | None] | None = None
    tokens: set[str] = field(default_factory=set)
    _declared: list = field(default_factory=list)
    _answers: dict[str, list[FakeReply]] = field(default_factory=dict)

    # -- what a node calls ---------------------------------------------------------------

    def declare_publisher(self, key: str, **_options) -> FakePublisher:
        """A publisher on ``key``."""
        publisher = FakePublisher(self, str(key))
        self._declared.append(publisher)
        return publisher

    def declare_subscriber(self, key: str, handler, **_options) -> FakeSubscriber:
        """A subscriber on ``key``: ``handler`` is a callback or a ring / FIFO channel."""
        capacity = None if self.ring_capacity is None else self.ring_capacity(str(key))
        subscriber = FakeSubscriber(self, str(key), handler, capacity)
        self._declared.append(subscriber)
        return subscriber

    def declare_queryable(self, key: str, handler, **_options) -> FakeQueryable:
        """A queryable on ``key``, answering this session's own ``get``."""
        queryable = FakeQueryable(self, str(key), handler)
        self._declared.append(queryable)
        return queryable

    def put(self, key: str, payload: bytes, **_options) -> None:
        """Record ``(key, payload)`` in :attr:`puts`."""
        self.puts.append((str(key), bytes(payload)))
        self.deliver(str(key), bytes(payload))

    def get(self, selector: str, handler=None, **_options) -> FakeReplies:
        """Query ``selector``: the replies of the matching queryables and answers."""
        selector = str(selector)
        self.queries.append(selector)
        replies = list(self._answers.get(selector, []))
        for queryable in self.declared(FakeQueryable):
            if _intersects(selector, queryable.key):
                query = FakeQuery(selector)
                queryable.callback(query)
                replies += query.replies
        return FakeReplies(replies)

    def liveliness(self) -> _Liveliness:
        """The liveliness side: tokens and their subscribers."""
        return _Liveliness(self)

    def close(self) -> None:
        """Undeclare everything."""
        self._declared.clear()

    # -- what a test calls ---------------------------------------------------------------

    def deliver(self, key: str, payload: bytes = b"") -> int:
        """``payload`` on ``key`` to every matching data subscriber; how many got it."""
        targets = [
            s
            for s in self.declared(FakeSubscriber)
            if not getattr(s, "liveliness", False) and _intersects(s.key, key)
        ]
        for subscriber in targets:
            subscriber.offer(sample(key, payload))
        return len(targets)

    def set_alive(self, key: str, alive: bool) -> None:
        """A liveliness token ``key`` appears (``alive``) or vanishes."""
        (self.tokens.add if alive else self.tokens.discard)(key)
        kind = zenoh.SampleKind.PUT if alive else zenoh.SampleKind.DELETE
        for subscriber in self.declared(FakeSubscriber):
            if getattr(subscriber, "liveliness", False) and _intersects(subscriber.key, key):
                subscriber.offer(sample(key, kind=kind))

    def answer(self, selector: str, key: str, payload: bytes) -> None:
        """Let a later ``get(selector)`` receive a reply ``(key, payload)``."""
        self._answers.setdefault(selector, []).append(FakeReply(sample(key, payload)))

    def declared(self, kind: type = object) -> list:
        """What is declared now, of ``kind``."""
        return [d for d in self._declared if isinstance(d, kind)]

    def puts_on(self, key_expr: str) -> list[bytes]:
        """The payloads put on keys that ``key_expr`` intersects, in order."""
        return [payload for key, payload in self.puts if _intersects(key_expr, key)]
