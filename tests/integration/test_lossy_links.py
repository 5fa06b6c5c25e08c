"""The swarm over lossy and slow links: every agent in its own network namespace, behind its
own emulated link to the router (``tests/integration/netns.py``, ``linkem.py``).

For each profile of :data:`~tests.integration.netns.PROFILES` (10 % loss; 100 +- 30 ms;
a per-agent bandwidth cap; the three combined, each way of every agent's link),
``anicov run`` of the 8-robot paper-5.2-like :data:`~tests.integration.netns.SCENARIO`
with the bottom robot SIGKILLed once the swarm has converged:

- the swarm converges, to within 2 % of the centralized descent of eq. 20 from the same
  start, with no collision;
- the network knows of the kill within the lease (the robot's liveliness token vanishes
  at the recorder, beside the router, within :data:`~anicov.wire.session.LEASE_S`), and
  every survivor that had it as a neighbour drops it (``detection_s`` of the report);
- the survivors re-deploy: they converge again, to within 2 % of the centralized descent
  from their positions at the kill, with no collision;
- no healthy robot loses its liveliness on the way (the lease outlasts the links'
  stalls), and nothing is left behind: no process, no namespace.

Each test prints the figures that ``bench/faults.md`` quotes. Skipped without root, the
``ip`` command or ``/dev/net/tun`` (:func:`~tests.integration.netns.unavailable`).
"""

from __future__ import annotations

import json
import subprocess
import sys
import uuid

import pytest

from anicov.wire.session import LEASE_S

from . import netns
from .conftest import REPO_ROOT
from .launch import assert_no_orphans

pytestmark = [pytest.mark.integration, pytest.mark.netns]

RUN_TIMEOUT_S = 420.0  # the runs take 40-120 s; two cores shared with other jobs
TOLERANCE = 0.02


@pytest.fixture(scope="module")
def links_available() -> None:
    reason = netns.unavailable()
    if reason:
        pytest.skip(reason)


@pytest.mark.parametrize("profile", ["loss", "delay", "rate", "combined"])
def test_over_impaired_links_the_swarm_converges_detects_a_kill_and_redeploys(
        profile, tmp_path, links_available):
    out, tag = tmp_path / "run", uuid.uuid4().hex[:5]
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "tests.integration.netns", "--kill", "--profile", profile,
             "--tag", tag, "--out", str(out)],
            cwd=REPO_ROOT, capture_output=True, text=True, timeout=RUN_TIMEOUT_S)
    finally:
        left = netns.remove_namespaces(tag)
    assert not left, f"namespaces left behind: {left}"
    assert_no_orphans(out)
    assert proc.returncode == 0, proc.stderr[-4000:]
    result = json.loads((out / "netns-result.json").read_text())
    o, links = result["outcome"], result["links"]
    print(f"\n{profile} ({netns.PROFILES[profile].what}): converged at {o['converged_s']:.1f} s, "
          f"H {o['error']:+.2%} of the centralized descent; robot {o['killed']} SIGKILLed: "
          f"token gone after {o['token_lost_s']:.2f} s (lease {LEASE_S:g} s), dropped by "
          f"every survivor after {o['detection_s']:.2f} s; re-deployed in "
          f"{o['redeploy_s']:.1f} s, H {o['final_error']:+.2%}; loop latency p50 "
          f"{links['loop_latency_s']['p50']:.3f} s, p99 {links['loop_latency_s']['p99']:.3f} s; "
          f"commands lost {links['commands_lost']:.1%}; spurious token losses "
          f"{links['spurious_losses']}")
    assert o["stop_reason"] == "converged", result["summary"]
    assert o["collisions"] == [], o
    assert abs(o["error"]) <= TOLERANCE, o
    assert abs(o["final_error"]) <= TOLERANCE, o
    assert o["token_lost_s"] is not None and o["token_lost_s"] <= LEASE_S, o
    assert o["detection_s"] is not None, o
    assert links["spurious_losses"] == [], links
    assert result["summary"]["failed_robots"] == [o["killed"]]
    assert result["summary"]["exit_codes"][f"agent-{o['killed']}"] == -9
