"""The swarm over lossy and slow links: every agent in its own network namespace, behind its
own emulated link to the router (``tests/integration/netns.py``, ``linkem.py``).

For each profile of :data:`~tests.integration.netns.PROFILES` (10 % loss; 100 +- 30 ms;
a per-agent bandwidth cap; the three combined, each way of every agent's link),
``anicov run`` of the 8-robot paper-5.2-like :data:`~tests.integration.netns.SCENARIO`
with the bottom robot SIGKILLed once the swarm has converged:

- the swarm converges, to within 2 % of the centralized descent of eq. 20 from the same
  start, with no collision;
- the network knows of the kill within the lease: the robot's liveliness token vanishes
  at the recorder, beside the router, at most :data:`~anicov.wire.session.LEASE_S` after
  the last message of the robot that got through (``silence_s``: Zenoh's lease runs from
  the last batch a link delivered, so this holds even when the socket's close is lost on
  the way), and so at most the lease plus the link's longest transit
  (:meth:`~tests.integration.netns.Profile.max_transit_s`: what was on the link at the
  kill still arrives) after the kill; and every survivor that had it as a neighbour
  drops it (``detection_s`` of the report);
- the survivors re-deploy: they converge again, to within 2 % of the centralized descent
  from their positions at the kill, with no collision;
- no healthy robot loses its liveliness on the way, under 10 % loss, 100 +- 30 ms or the
  bandwidth cap alone (the lease outlasts the links' stalls). Under the three together a
  healthy robot's link can stall past the lease now and then (TCP's retransmission
  backoff on the router's thin, capped downlink: ``bench/faults.md``); there every such
  loss must end with the robot back within :data:`REJOIN_S`, every agent but the killed
  one exits 0 at the stop, and the must-shows above still hold;
- nothing is left behind: no process, no namespace.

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

RUN_TIMEOUT_S = 180.0  # the runs take 40-70 s on a quiet machine; below pytest's timeout
TOLERANCE = 0.02
#: Beyond the lease: Zenoh's lease timer firing, the router undeclaring the token, the
#: recorder's 10 ms poll, on a loaded machine.
SLACK_S = 0.25
#: Profiles whose links may stall a healthy robot past the lease (measured: about one run
#: in four under ``combined``), and how soon such a robot must be back (its client
#: reconnects every 0.1 to 1 s; a SYN lost twice over the link costs 1 + 2 s more).
STALLING = ("combined",)
REJOIN_S = 10.0


@pytest.fixture(scope="module")
def links_available() -> None:
    reason = netns.unavailable()
    if reason:
        pytest.skip(reason)


def _f(value, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def figures(o: dict, links: dict) -> str:
    """The line ``bench/faults.md`` quotes (a figure the run lacks is ``-``)."""
    loop = links.get("loop_latency_s") or {}
    return (
        f"converged at {_f(o.get('converged_s'), '.1f')} s, H "
        f"{_f(o.get('error'), '+.2%')} of the centralized descent; robot "
        f"{o.get('killed', '-')} SIGKILLed: token gone after {_f(o.get('token_lost_s'), '.2f')}"
        f" s, {_f(o.get('silence_s'), '.2f')} s after its last message (lease {LEASE_S:g} "
        f"s), dropped by every survivor after {_f(o.get('detection_s'), '.2f')} s; "
        f"re-deployed in {_f(o.get('redeploy_s'), '.1f')} s, H "
        f"{_f(o.get('final_error'), '+.2%')}; loop latency p50 {_f(loop.get('p50'), '.3f')}"
        f" s, p99 {_f(loop.get('p99'), '.3f')} s; commands lost "
        f"{_f(links.get('commands_lost'), '.1%')}; spurious token losses "
        f"{links.get('spurious_outages')}; link failures {links.get('link_failures')}"
    )


@pytest.mark.parametrize("profile", ["loss", "delay", "rate", "combined"])
def test_over_impaired_links_the_swarm_converges_detects_a_kill_and_redeploys(
    profile, tmp_path, links_available
):
    out, tag = tmp_path / "run", uuid.uuid4().hex[:5]
    try:
        proc = subprocess.run(
            [
                sys.executable,
                "-m",
                "tests.integration.netns",
                "--kill",
                "--profile",
                profile,
                "--tag",
                tag,
                "--out",
                str(out),
            ],
            cwd=REPO_ROOT,
            capture_output=True,
            text=True,
            timeout=RUN_TIMEOUT_S,
        )
    finally:
        left = netns.remove_namespaces(tag)
    assert not left, f"namespaces left behind: {left}"
    assert_no_orphans(out)
    assert proc.returncode == 0, proc.stderr[-4000:]
    result = json.loads((out / "netns-result.json").read_text())
    o, links = result["outcome"], result["links"]
    print(f"\n{profile} ({netns.PROFILES[profile].what}): {figures(o, links)}")
    assert o["stop_reason"] == "converged", (o, result["summary"]["events"])
    assert o["collisions"] == [], o
    assert abs(o["error"]) <= TOLERANCE, o
    assert abs(o["final_error"]) <= TOLERANCE, o
    assert o["token_lost_s"] is not None and o["silence_s"] is not None, o
    assert o["silence_s"] <= LEASE_S + SLACK_S, o
    assert o["token_lost_s"] <= LEASE_S + netns.PROFILES[profile].max_transit_s() + SLACK_S, o
    assert o["detection_s"] is not None, o
    if profile in STALLING:
        assert all(
            x["back_s"] is not None and x["back_s"] <= REJOIN_S for x in links["spurious_outages"]
        ), links
    else:
        assert links["spurious_losses"] == [], links["link_failures"]
    codes = result["summary"]["exit_codes"]
    assert result["summary"]["failed_robots"] == [o["killed"]]
    assert codes[f"agent-{o['killed']}"] == -9
    assert all(code == 0 for name, code in codes.items() if name != f"agent-{o['killed']}"), codes
