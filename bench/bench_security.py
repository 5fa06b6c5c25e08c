"""Benchmark of a secured network: what user/password authentication, the ACL and TLS cost.

Five routers, each a real ``anicov router`` process on a free loopback port, side by side
in one run:

- *open*: no authentication, no access control (an ordinary run);
- *usrpwd*: the dictionary of :mod:`deploy.security`, no access control;
- *usrpwd + ACL*: the ``router.json5`` of :mod:`deploy.security` for N robots without
  TLS (``tls=False``), on ``tcp/``;
- *mTLS*: mutual TLS alone (the run CA and certificates of :mod:`deploy.tls`), on
  ``tls/``, no authentication, no access control;
- *mTLS + usrpwd + ACL*: the full ``router.json5`` of a secured run (the default), on
  ``tls/``.

For each: the time ``zenoh.open`` takes to open a router-mode session with that config
(in this process, ``--router-repeats`` times), the time a client session takes to open
(connect and authenticate as ``agent-7``), and the latency from ``put`` on a declared
publisher (agent 7's ``cmd/7``) to the callback of a subscriber (the world's ``cmd/*``),
both clients in this process, one sample in flight at a time, 100-byte payloads. The
variants are measured in turn, ``--rounds`` times, and each one's samples pooled, so a
change in the machine's load falls on all of them alike.

Run from the repository root::

    .venv/bin/python bench/bench_security.py

It prints the machine and a table, and writes ``bench/results/security.json`` and
``bench/results/security.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import zenoh
from common import machine_info

from anicov.wire.session import make_config
from deploy.graph import agent_name, minimal
from deploy.router import free_loopback_endpoint
from deploy.security import (
    CA_FILE,
    DICTIONARY_FILE,
    client_tls_config,
    generate,
    router_tls_config,
    secured_router_config,
)
from deploy.waiting import WaitTimeout, wait_for

ROOT = Path(__file__).resolve().parents[1]
READY_TIMEOUT_S = 60.0
DELIVERY_TIMEOUT_S = 1.0
PAYLOAD = b"x" * 100


def quantiles_ms(samples_s: list[float]) -> dict:
    """Median, 99th percentile and maximum, milliseconds."""
    ordered = sorted(samples_s)
    return {
        "p50_ms": 1e3 * statistics.median(ordered),
        "p99_ms": 1e3 * ordered[min(len(ordered) - 1, int(0.99 * len(ordered)))],
        "max_ms": 1e3 * ordered[-1],
        "n": len(ordered),
    }


def router_open_s(config_file: Path | None, repeats: int, scheme: str = "tcp") -> list[float]:
    """Seconds to open (and then close) a router-mode session with ``config_file``."""
    samples = []
    for _ in range(repeats):
        config = make_config(
            "router", listen=[free_loopback_endpoint(scheme)], config_file=config_file
        )
        start = time.perf_counter()
        session = zenoh.open(config)
        samples.append(time.perf_counter() - start)
        session.close()
    return samples


def start_router(
    config_file: Path | None, log: Path, scheme: str = "tcp"
) -> tuple[subprocess.Popen, str]:
    """An ``anicov router`` process with ``config_file`` on ``<scheme>/``.

    Returns it and its endpoint.
    """
    endpoint = free_loopback_endpoint(scheme)
    argv = [sys.executable, "-m", "deploy.cli", "router", "--listen", endpoint]
    if config_file is not None:
        argv += ["--config", str(config_file)]
    with log.open("wb") as out:
        router = subprocess.Popen(argv, stdout=out, stderr=subprocess.STDOUT, cwd=ROOT)
    try:
        wait_for(
            lambda: "router listening" in log.read_text(),
            READY_TIMEOUT_S,
            "the router to listen",
            abort=lambda: router.poll() is not None and "it exited",
        )
    except WaitTimeout as exc:
        router.kill()
        raise RuntimeError(f"the router did not start ({exc}):\n{log.read_text()}") from None
    return router, endpoint


def measure(endpoint: str, client_files: dict[str, Path] | None, opens: int, messages: int) -> dict:
    """Client open times and put -> subscriber latency on the router at ``endpoint``.

    Returns ``{"client_open": seconds, "latency": seconds, "lost": count}``.
    """

    def config(user: str) -> zenoh.Config:
        return make_config(
            "client", connect=[endpoint], config_file=client_files[user] if client_files else None
        )

    open_s = []
    for _ in range(opens):
        start = time.perf_counter()
        session = zenoh.open(config(agent_name(7)))
        open_s.append(time.perf_counter() - start)
        session.close()
    arrived = threading.Event()
    with zenoh.open(config("world")) as world, zenoh.open(config(agent_name(7))) as agent:
        world.declare_subscriber("anicov/bench/cmd/*", lambda _: arrived.set())
        publisher = agent.declare_publisher("anicov/bench/cmd/7")
        wait_for(
            lambda: publisher.matching_status.matching,
            READY_TIMEOUT_S,
            "the publisher to see its subscriber",
            interval_s=0.01,
        )
        latency_s, lost = [], 0
        for _ in range(messages):
            arrived.clear()
            start = time.perf_counter()
            publisher.put(PAYLOAD)
            if arrived.wait(DELIVERY_TIMEOUT_S):
                latency_s.append(time.perf_counter() - start)
            else:
                lost += 1
    return {"client_open": open_s, "latency": latency_s, "lost": lost}


def main() -> int:
    """Measure every security variant from the command line; the exit status, 0.

    Variants: open, usrpwd, usrpwd + ACL, mTLS, mTLS + usrpwd + ACL, each ``--rounds``
    times in turn with the samples pooled. Prints the table (router and client open, put
    -> callback latency, ms) and writes ``security.json`` and ``security.md`` to
    ``--out-dir``.
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, default=60, help="agents in the ACL (60)")
    parser.add_argument("--router-repeats", type=int, default=5)
    parser.add_argument("--opens", type=int, default=50)
    parser.add_argument("--messages", type=int, default=1000)
    parser.add_argument(
        "--rounds",
        type=int,
        default=3,
        help="times every variant is measured, in turn (the samples are "
        "pooled: a change of the machine's load hits all variants)",
    )
    parser.add_argument("--out-dir", type=Path, default=ROOT / "bench" / "results")
    args = parser.parse_args()
    results = {
        "machine": machine_info(),
        "command": " ".join(sys.argv),
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
        "robots": args.robots,
        "rounds": args.rounds,
        "variants": {},
    }
    users = minimal("bench", args.robots).users()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        files = generate(folder / "security", "bench", users, tls=False)
        usrpwd_only = folder / "usrpwd-only.json5"
        usrpwd_only.write_text(
            json.dumps(
                {
                    "transport": secured_router_config(folder / "security" / DICTIONARY_FILE, {})[
                        "transport"
                    ]
                }
            )
        )
        secured = generate(folder / "secured", "bench", users)  # with TLS
        tls_only = {}  # the same certificates, without usrpwd and ACL
        for user in ("router", "world", agent_name(7)):
            path = tls_only[user] = folder / f"tls-only-{user}.json5"
            fragment = router_tls_config if user == "router" else client_tls_config
            path.write_text(
                json.dumps(fragment(secured.folder / CA_FILE, *secured.tls_files(user)))
            )
        variants = {
            "open": (None, None, "tcp"),
            "usrpwd": (usrpwd_only, files.clients, "tcp"),
            f"usrpwd + ACL ({args.robots} robots)": (files.router, files.clients, "tcp"),
            "mTLS": (tls_only.pop("router"), tls_only, "tls"),
            f"mTLS + usrpwd + ACL ({args.robots} robots)": (secured.router, secured.clients, "tls"),
        }
        samples = {
            name: {"client_open": [], "latency": [], "lost": 0, "router_open": []}
            for name in variants
        }
        for _ in range(args.rounds):
            for name, (router_file, clients, scheme) in variants.items():
                router, endpoint = start_router(router_file, folder / "router.log", scheme)
                try:
                    figures = measure(endpoint, clients, args.opens, args.messages)
                finally:
                    router.terminate()
                    router.wait(timeout=10)
                pooled = samples[name]
                pooled["client_open"] += figures["client_open"]
                pooled["latency"] += figures["latency"]
                pooled["lost"] += figures["lost"]
                pooled["router_open"] += router_open_s(router_file, args.router_repeats, scheme)
        for name, pooled in samples.items():
            results["variants"][name] = {
                "scheme": variants[name][2],
                "lost": pooled["lost"],
                **{
                    what: quantiles_ms(pooled[what])
                    for what in ("client_open", "latency", "router_open")
                },
            }
    m = results["machine"]
    results["load_average_end"] = list(os.getloadavg())
    lines = [
        f"Machine: {m['cpu']}, {m['logical_cpus']} logical CPUs, {m['platform']}, "
        f"Python {m['python']}, load average {m['load_average'][0]:.1f} at the start, "
        f"{results['load_average_end'][0]:.1f} at the end",
        f"Command: {results['command']} ({results['date']})",
        "",
        "| router | router open p50 (ms) | client open p50 / p99 (ms) | "
        "put -> callback p50 / p99 (ms) | lost |",
        "|---|---|---|---|---|",
    ]
    for name, f in results["variants"].items():
        lines.append(
            f"| {name} | {f['router_open']['p50_ms']:.1f} | "
            f"{f['client_open']['p50_ms']:.2f} / {f['client_open']['p99_ms']:.2f} | "
            f"{f['latency']['p50_ms']:.3f} / {f['latency']['p99_ms']:.3f} | "
            f"{f['lost']} |"
        )
    table = "\n".join(lines)
    print(table)
    args.out_dir.mkdir(parents=True, exist_ok=True)
    (args.out_dir / "security.json").write_text(json.dumps(results, indent=1) + "\n")
    (args.out_dir / "security.md").write_text(table + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
