"""deploy.traffic: counting the puts in a router's access-control trace (zenoh 1.10 lines).

The lines below are zenoh 1.10's, as a router logs them with
``RUST_LOG=zenoh::net::routing::interceptor::access_control=trace`` (colour codes
included); the tests of a real run are ``tests/integration/test_routers.py``.
"""

from __future__ import annotations

from datetime import datetime

import pytest

from deploy.traffic import TRACE_ENV, kind_of, parse_log, traffic

SWARM = "s1"
ROUTER_1, CLIENT = "e5a377486663355e8b7da374966fc98a", "c0450f9d9d40b02b4b13f5fbd332fd1b"
ZIDS = ["a1" + "0" * 30, ROUTER_1]
HEAD = (
    "\x1b[2m2026-12-17T13:07:{s}Z\x1b[0m \x1b[35mTRACE\x1b[0m rx-1 ThreadId({t}) "
    "\x1b[2mzenoh::net::routing::interceptor::access_control\x1b[0m\x1b[2m:\x1b[0m "
)


def line(second: str, text: str, thread: int = 9) -> str:
    return HEAD.format(s=second, t=f"{thread:02d}") + text


def burst(second: str, flow: str, zid: str, key: str) -> list[str]:
    """What a router logs when it fills its cache for a key on a face: no messages."""
    who = f"{zid} on Interface(lo)+Transport(Tcp)+{zid}"
    return [
        line(second, f"ACL ({flow}): caching permissions for `{key}` ..."),
        *(
            line(second, f"{who} is authorized to {action} ({flow}) on {key}")
            for action in ("Query", "Reply", "Put")
        ),
        line(second, f"{who} is unauthorized to Delete ({flow}) on {key}"),
        line(second, f"{who} is authorized to Declare/Undeclare Subscriber ({flow}) on {key}"),
    ]


def cached(second: str, flow: str, zid: str, key: str, verdict: str = "authorized") -> str:
    return line(second, f"Using cached result: {zid} is {verdict} to Put ({flow}) on {key}")


POSES, CMD = f"anicov/{SWARM}/poses/0/0", f"anicov/{SWARM}/cmd/2"
LOG = "\n".join(
    [
        "router listening on tcp/127.0.0.1:7447",
        *burst("03.760000", "ingress", CLIENT, POSES),
        *burst("03.760100", "egress", ROUTER_1, POSES),
        line(
            "03.760300",
            f"{CLIENT} on Interface(lo)+Transport(Tcp)+{CLIENT} is authorized to "
            f"Declare Subscriber (ingress) on anicov/{SWARM}/status/*",
        ),
        cached("04.000000", "ingress", CLIENT, POSES),
        cached("04.000010", "egress", ROUTER_1, POSES),
        cached("04.500000", "ingress", CLIENT, POSES),
        cached("04.500010", "egress", ROUTER_1, POSES),
        cached("04.600000", "ingress", ROUTER_1, CMD),
        cached("04.600010", "egress", CLIENT, CMD),
        cached("04.700000", "ingress", CLIENT, CMD, verdict="unauthorized"),  # dropped
        # a put on a key never declared on this face: decided on the spot, and counted
        line(
            "05.000000",
            f"{CLIENT} on Interface(lo)+Transport(Tcp)+{CLIENT} is authorized to "
            f"Put (ingress) on anicov/{SWARM}/event",
            thread=11,
        ),
    ]
)


def test_only_the_messages_are_counted_not_the_cache_bursts():
    puts = list(parse_log(LOG))
    assert [(p.flow, p.peer, p.key) for p in puts] == [
        ("ingress", CLIENT, POSES),
        ("egress", ROUTER_1, POSES),
        ("ingress", CLIENT, POSES),
        ("egress", ROUTER_1, POSES),
        ("ingress", ROUTER_1, CMD),
        ("egress", CLIENT, CMD),
        ("ingress", CLIENT, f"anicov/{SWARM}/event"),
    ]
    assert puts[1].t_s - puts[0].t_s == pytest.approx(10e-6, abs=1e-7)


def test_links_published_and_delivered_per_kind_and_window():
    counted = traffic({0: LOG}, ZIDS, SWARM)
    assert counted.window_s == pytest.approx(1.0)
    assert counted.links == {(0, 1): {"poses": 2}}
    assert counted.published == {0: {"poses": 2, "event": 1}}
    assert counted.delivered == {0: {"cmd": 1}}
    assert counted.rate(counted.total_crossing) == pytest.approx(2.0)
    assert "router 0 -> 1" in counted.table()
    window = traffic({0: LOG}, ZIDS, SWARM, start_s=puts_at("04.4"), end_s=puts_at("04.9"))
    assert window.links == {(0, 1): {"poses": 1}} and window.window_s == pytest.approx(0.5)


def puts_at(second: str) -> float:
    return datetime.fromisoformat(f"2026-12-17T13:07:{second}+00:00").timestamp()


def test_a_log_without_the_trace_says_how_to_get_it():
    with pytest.raises(ValueError, match=TRACE_ENV["RUST_LOG"]):
        traffic({0: "router listening on tcp/127.0.0.1:7447\n"}, ZIDS, SWARM)


@pytest.mark.parametrize(
    "key, kind",
    [
        (f"anicov/{SWARM}/poses/1/2", "poses"),
        (f"anicov/{SWARM}/world/status", "world_status"),
        (f"anicov/{SWARM}/truth", "truth"),
        (f"anicov/{SWARM}/sensor/0/0/3", "sensor"),
        ("anicov/other/truth", "other"),
        ("@/abc/router", "other"),
    ],
)
def test_kinds(key, kind):
    assert kind_of(key, SWARM) == kind
