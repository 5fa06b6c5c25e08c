"""Messages across the router links of a swarm on several routers, counted by the routers.

Zenoh 1.10's admin space shows each router's links (``@/<zid>/router``) and which
routers are interested in which key expressions (``@/<zid>/router/subscriber/**``), but
no message counters (the Python wheel is built without Zenoh's ``stats``). What does count
every message is the access control of a secured router: started with

    RUST_LOG=zenoh::net::routing::interceptor::access_control=trace   (:data:`TRACE_ENV`)

each router logs one line for every message it lets through, per face and direction:

    2026-12-17T13:07:03.756Z TRACE ... access_control: Using cached result: <zid> is
        authorized to Put (egress) on anicov/<swarm>/poses/0/0

``<zid>`` is the Zenoh id of the session on the other end of that face. So on router
``k``, an *egress* ``Put`` towards peer router ``j``'s id is one message sent over the
link ``k -> j``, and an *ingress* ``Put`` from any other id is one message a client of
``k`` published. A message crosses a link only if a subscriber beyond it matches its key
(Zenoh routers forward what remote subscribers declared interest in), and at most once
per link whatever the number of such subscribers.

The format is Zenoh's log line, not an interface: it is pinned by the tests on zenoh
1.10 (``tests/integration/test_routers.py``, ``tests/deploy/test_multi_router.py``).
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import datetime

TRACE_ENV = {"RUST_LOG": "zenoh::net::routing::interceptor::access_control=trace"}
"""The environment that makes a router log every message its access control passes."""

_ANSI = re.compile(r"\x1b\[[0-9;]*m")
_DECISION = re.compile(
    r"^(?P<ts>\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d(?:\.\d+)?Z)\s.*?ThreadId\((?P<thread>\d+)\)"
    r".*?access_control: (?P<cached>Using cached result: )?(?P<zid>[0-9a-f]{1,32})"
    r"(?: on \S+)? is (?:un)?authorized to (?P<action>.+?) \((?P<flow>ingress|egress)\) "
    r"on (?P<key>\S+)\s*$"
)
_CACHING = re.compile(
    r"ThreadId\((?P<thread>\d+)\).*?access_control: ACL \((?:ingress|egress)\)"
    r": caching permissions for `(?P<key>[^`]+)`"
)


@dataclass(frozen=True)
class Put:
    """One ``Put`` a router let through.

    Attributes
    ----------
    t_s : float
        Unix time of the log line, seconds.
    peer : str
        Zenoh id of the session on the other end of the face.
    flow : str
        ``"ingress"`` (received from ``peer``) or ``"egress"`` (sent to ``peer``).
    key : str
    """

    t_s: float
    peer: str
    flow: str
    key: str


def parse_log(text: str) -> Iterator[Put]:
    """Every ``Put`` a router's log shows it let through (other lines are skipped).

    When a key expression is first declared on a face, the access control computes and
    logs its decision for every kind of message on it (after a line ``caching
    permissions for `KEY```); those lines are no messages and are left out. Every later
    message on that key is logged as ``Using cached result: ...``, and a message on an
    undeclared key as a decision of its own.
    """
    caching: dict[str, str] = {}  # thread -> the key whose permissions it is caching
    for raw in text.splitlines():
        line = _ANSI.sub("", raw).strip()
        if "access_control" not in line:
            continue
        found = _CACHING.search(line)
        if found is not None:
            caching[found["thread"]] = found["key"]
            continue
        found = _DECISION.match(line)
        if found is None:
            continue
        if found["cached"] is None and caching.get(found["thread"]) == found["key"]:
            continue  # part of the burst that fills the cache
        caching.pop(found["thread"], None)
        if found["action"] == "Put" and " is authorized " in line:
            stamp = datetime.fromisoformat(found["ts"].replace("Z", "+00:00"))
            yield Put(stamp.timestamp(), found["zid"], found["flow"], found["key"])


def kind_of(key: str, swarm: str) -> str:
    """The message kind of a key of ``swarm``; ``other`` outside the swarm.

    A kind is ``truth``, ``poses``, ``cmd``, ``status``, ``sensor``, ``event``,
    ``world_status``, ...
    """
    prefix = f"anicov/{swarm}/"
    if not key.startswith(prefix):
        return "other"
    rest = key.removeprefix(prefix)
    return "world_status" if rest == "world/status" else rest.split("/", 1)[0]


@dataclass
class Traffic:
    """Message counts of one window.

    Attributes
    ----------
    window_s : float
        Length of the window, seconds (rates are counts divided by it).
    links : dict of (int, int) to Counter
        ``(k, j)``: messages router ``k`` sent to router ``j``, by kind.
    published : dict of int to Counter
        Messages the clients of router ``k`` published, by kind.
    delivered : dict of int to Counter
        Messages router ``k`` delivered to its own clients, by kind.
    """

    window_s: float
    links: dict[tuple[int, int], Counter] = field(default_factory=dict)
    published: dict[int, Counter] = field(default_factory=dict)
    delivered: dict[int, Counter] = field(default_factory=dict)

    def rate(self, counts: Counter) -> float:
        """Messages per second of ``counts``."""
        return sum(counts.values()) / self.window_s

    @property
    def total_published(self) -> Counter:
        """Every client's publications, by kind."""
        return sum(self.published.values(), Counter())

    @property
    def total_crossing(self) -> Counter:
        """Every message sent over any router link (one per link crossed), by kind."""
        return sum(self.links.values(), Counter())

    def table(self) -> str:
        """Messages/s per link and per kind, against the total published (plain text)."""
        kinds = sorted(set(self.total_published) | set(self.total_crossing))
        head = f"{'':14s} {'msgs/s':>8s}  " + " ".join(f"{k:>12s}" for k in kinds)

        def row(label: str, counts: Counter) -> str:
            return f"{label:14s} {self.rate(counts):8.1f}  " + " ".join(
                f"{counts.get(k, 0) / self.window_s:12.1f}" for k in kinds
            )

        lines = [head, row("published", self.total_published)]
        lines += [row(f"router {k} -> {j}", c) for (k, j), c in sorted(self.links.items())]
        lines.append(row("all links", self.total_crossing))
        return "\n".join(lines)


def traffic(
    logs: Mapping[int, str],
    zids: Sequence[str],
    swarm: str,
    start_s: float | None = None,
    end_s: float | None = None,
) -> Traffic:
    """Count the puts of the routers' logs in the window ``[start_s, end_s)``.

    Parameters
    ----------
    logs : mapping of int to str
        Each router's log (stderr), by router index.
    zids : sequence of str
        Each router's Zenoh id, by router index (``SecurityFiles.zids``).
    swarm : str
    start_s, end_s : float, optional
        Unix times; default: from the first to the last put seen.

    Raises
    ------
    ValueError
        If no put is in the window (was the router started with :data:`TRACE_ENV`?).
    """
    index = {zid: k for k, zid in enumerate(zids)}
    puts = {
        k: [
            p
            for p in parse_log(text)
            if (start_s is None or p.t_s >= start_s) and (end_s is None or p.t_s < end_s)
        ]
        for k, text in logs.items()
    }
    times = [p.t_s for found in puts.values() for p in found]
    if not times:
        raise ValueError(
            "no Put in the routers' logs in the window: start the routers with "
            f"{' '.join(f'{k}={v}' for k, v in TRACE_ENV.items())} and the "
            "access control on (a secured run)"
        )
    first = min(times) if start_s is None else start_s
    last = max(times) if end_s is None else end_s
    result = Traffic(max(last - first, 1e-9))
    for k, found in puts.items():
        result.published.setdefault(k, Counter())
        result.delivered.setdefault(k, Counter())
        for put in found:
            kind = kind_of(put.key, swarm)
            peer = index.get(put.peer)
            if peer is not None:
                if put.flow == "egress":
                    result.links.setdefault((k, peer), Counter())[kind] += 1
            elif put.flow == "ingress":
                result.published[k][kind] += 1
            else:
                result.delivered[k][kind] += 1
    return result
