"""The quality of service of the wire keys: one table in code, the same table in the docs,
and every publisher of the process packages declared with it.

- ``docs/wire.md`` "Quality of service" lists exactly the kinds of
  :data:`anicov.wire.qos.QOS` with their congestion control, priority, express and
  reliability;
- every ``declare_publisher`` and every ``session.put(key, payload)`` of ``agents``,
  ``tracker``, ``sim_world`` and ``deploy`` passes ``**QOS[kind].publisher()`` (or
  ``.put()``), so no publisher falls back to Zenoh's defaults unnoticed;
- the session config carries the batch size, socket buffer and lease of
  :mod:`anicov.wire.session`, and a config file's own socket buffer wins;
- ``tcp_retries_beyond`` is Linux's time bound of ``net.ipv4.tcp_retries2`` (the
  kernel's default, 15, about 924.6 s), and compose sets the one just past the lease.
"""

from __future__ import annotations

import ast
import json
import re
from pathlib import Path

import pytest
import zenoh
from hypothesis import given
from hypothesis import strategies as st

from anicov.wire.messages import MESSAGE_TYPES
from anicov.wire.qos import QOS
from anicov.wire.session import (
    BATCH_SIZE_BYTES,
    LEASE_S,
    ROUTER_WIRED_PRIORITIES,
    ROUTER_WIRED_QUEUE_BATCHES,
    TCP_RETRIES2,
    TCP_SNDBUF_BYTES,
    make_config,
    tcp_retries_beyond,
    tcp_retries_bound_s,
)

ROOT = Path(__file__).resolve().parents[2]
ROW = re.compile(
    r"^\| `(?P<kind>[a-z_]+)` \| (?P<cc>[A-Z]+) \| (?P<prio>[A-Z_]+) \| "
    r"(?P<express>yes|no) \| (?P<rel>reliable|best effort) \|"
)


def documented() -> dict[str, tuple[str, str, bool, str]]:
    text = (ROOT / "docs" / "wire.md").read_text(encoding="utf-8")
    section = text.split("## Quality of service", 1)[1].split("\n## ", 1)[0]
    return {
        m["kind"]: (m["cc"], m["prio"], m["express"] == "yes", m["rel"])
        for line in section.splitlines()
        if (m := ROW.match(line))
    }


def test_every_message_kind_has_its_qos():
    assert set(QOS) == set(MESSAGE_TYPES), sorted(set(QOS) ^ set(MESSAGE_TYPES))


def _name(value, enum, names: tuple[str, ...]) -> str:
    """The name of a Zenoh enum member (they are not hashable)."""
    return next(name for name in names if getattr(enum, name) == value)


def test_the_docs_table_is_the_code_table():
    priorities = (
        "REAL_TIME",
        "INTERACTIVE_HIGH",
        "INTERACTIVE_LOW",
        "DATA_HIGH",
        "DATA",
        "DATA_LOW",
        "BACKGROUND",
    )
    expected = {
        kind: (
            _name(q.congestion_control, zenoh.CongestionControl, ("DROP", "BLOCK")),
            _name(q.priority, zenoh.Priority, priorities),
            q.express,
            _name(q.reliability, zenoh.Reliability, ("RELIABLE", "BEST_EFFORT"))
            .lower()
            .replace("_", " "),
        )
        for kind, q in QOS.items()
    }
    assert documented() == expected


def _publishing_calls(path: Path) -> list[tuple[int, ast.Call]]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    calls = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
            name = node.func.attr
            if name == "declare_publisher" or (name == "put" and len(node.args) == 2):
                calls.append((node.lineno, node))
    return calls


def _uses_qos(call: ast.Call) -> bool:
    for keyword in call.keywords:
        value = keyword.value
        if (
            keyword.arg is None
            and isinstance(value, ast.Call)
            and isinstance(value.func, ast.Attribute)
            and isinstance(value.func.value, ast.Subscript)
            and isinstance(value.func.value.value, ast.Name)
            and value.func.value.value.id == "QOS"
        ):
            return True
    return False


def test_every_publisher_of_the_processes_is_declared_with_its_qos():
    files = [
        p
        for package in ("agents", "tracker", "sim_world", "deploy", "viewer", "density")
        for p in sorted((ROOT / package).rglob("*.py"))
    ]
    found, missing = 0, []
    for path in files:
        for lineno, call in _publishing_calls(path):
            found += 1
            if not _uses_qos(call):
                missing.append(f"{path.relative_to(ROOT)}:{lineno}")
    assert found >= 6  # tracker poses, world truth and status, agent cmd, status, sensor
    assert not missing, f"publishers without **QOS[...]: {missing}"


def test_the_session_config_carries_batch_size_socket_buffer_and_lease(tmp_path):
    router = make_config("router", listen=["tcp/127.0.0.1:7447"])
    client = make_config("client", connect=["tcp/127.0.0.1:7447"])
    for config in (router, client):
        assert json.loads(config.get_json("transport/link/tx/batch_size")) == BATCH_SIZE_BYTES
        assert json.loads(config.get_json("transport/link/tx/lease")) == int(LEASE_S * 1000)
        assert json.loads(config.get_json("transport/link/tcp/so_sndbuf")) == TCP_SNDBUF_BYTES
    queues = json.loads(router.get_json("transport/link/tx/queue/size"))
    assert {p: queues[p] for p in ROUTER_WIRED_PRIORITIES} == dict.fromkeys(
        ROUTER_WIRED_PRIORITIES, ROUTER_WIRED_QUEUE_BATCHES
    )
    assert queues["data"] == queues["data_high"] == 2  # poses and sensors reach the robots
    assert json.loads(client.get_json("transport/link/tx/queue/size"))["interactive_high"] == 2
    own = tmp_path / "own.json5"
    own.write_text("{transport: {link: {tcp: {so_sndbuf: 262144}}}}")
    config = make_config("router", listen=["tcp/127.0.0.1:7447"], config_file=own)
    assert json.loads(config.get_json("transport/link/tcp/so_sndbuf")) == 262144


#: Linux's tcp_model_timeout (net/ipv4/tcp_timer.c) at tcp_retries2 = n, seconds.
KERNEL_BOUNDS_S = {0: 0.2, 1: 0.6, 4: 6.2, 9: 204.6, 10: 324.6, 15: 924.6}


@pytest.mark.parametrize(("retries", "bound_s"), KERNEL_BOUNDS_S.items())
def test_the_retries_bound_is_the_kernels(retries, bound_s):
    assert tcp_retries_bound_s(retries) == pytest.approx(bound_s)
    assert tcp_retries_beyond(bound_s - 1e-6) == retries


@given(st.floats(0.0, 3000.0))
def test_the_retries_are_the_fewest_whose_bound_exceeds_the_time(seconds):
    retries = tcp_retries_beyond(seconds)
    assert tcp_retries_bound_s(retries) > seconds
    assert retries == 0 or tcp_retries_bound_s(retries - 1) <= seconds


def test_compose_bounds_tcp_just_past_the_lease():
    from deploy import compose

    assert TCP_RETRIES2 == 4  # 6.2 s, past the 4 s lease; 3 would be 3.0 s
    assert compose.SYSCTLS == {"net.ipv4.tcp_retries2": str(TCP_RETRIES2)}
