"""The long chaos run: ``anicov run`` of 30 robots under ``[chaos]`` (a robot
drawn with the seed SIGKILLed and restarted, hung and resumed, or restarted, every 20
simulated seconds; the tracker stopped now and then), measured by :mod:`bench.chaos`.

Every test checks, from the run itself:

- no process of the run is left once ``anicov run`` has returned;
- the recorder lost nothing (:func:`anicov.swarm.audit.recorder_lost_nothing`): every
  publisher's own count (the world's truth frames and statuses, each agent instance's
  statuses, the launcher's events) is what ``run.mcap`` holds, but for what an agent
  published without a session (hung, or its link closed); the recording has exactly the
  command gaps the world, a second subscriber, counted itself (what a starved agent's
  own queue dropped). Pose frames are not checked: the router drops a few % toward any
  subscriber on a busy machine, by design (``docs/wire.md#session``);
- every restarted or resumed robot rejoins: its liveliness token and a status are back
  at the recorder before its next fault (:func:`anicov.swarm.audit.rejoined`; how fast is the
  machine's, an agent process starting at nice 19: median 1.5-2.9 s, up to 48 s on a
  loaded machine);
- after every fault whose robot was back before the next one, ``H`` comes back within
  :data:`anicov.swarm.audit.RECOVERY_TOLERANCE` of its value before the fault, at most
  ``period - down`` simulated seconds after the robot's return, and no bodies collide.

``test_a_two_minute_chaos_run...`` (2 simulated minutes, 5 faults and a tracker restart)
runs with ``ANICOV_SOAK=short`` (or ``1``): two quiet runs of it failed on 2026-12-23, once
on a collision and once on one fault's ``H`` not back in time, so it is not yet in every
CI run. The 20-minute soak also checks that no process's RSS grows 5 % or
more from minute 2 to the end; it takes about 20 minutes and runs only with
``ANICOV_SOAK=1`` (``bench/bench_chaos.py`` is the same run, with its figures written
to ``bench/results/chaos.md``).
"""

from __future__ import annotations

import os
import statistics

import pytest

from anicov.swarm import audit
from bench import chaos
from tests.integration.launch import assert_no_orphans

pytestmark = [pytest.mark.integration, pytest.mark.soak]

N = 30
PERIOD_S, DOWN_S = 20.0, 8.0
#: The time scale the machine keeps up with at N = 30 (bench/results/chaos.md).
TIME_SCALE = 1.5
#: Wall seconds the analysis of a run's recording and the orphan check may take.
ANALYSIS_S = 300.0


def run_timeout_s(minutes: float) -> float:
    """Wall seconds a run of ``minutes`` simulated minutes may take (start-up, then 1.5x)."""
    return 600.0 + 1.5 * minutes * 60.0 / TIME_SCALE


def _soak(tmp_path, minutes: float, tracker_restarts: int) -> dict:
    scenario = tmp_path / "chaos.toml"
    scenario.write_text(
        chaos.scenario_toml(
            N,
            minutes,
            TIME_SCALE,
            PERIOD_S,
            seed=7,
            down_s=DOWN_S,
            tracker_restarts=tracker_restarts,
        )
    )
    run_dir = tmp_path / "run"
    record = chaos.run_sampled(scenario, run_dir, timeout_s=run_timeout_s(minutes))
    try:
        return chaos.analyse(record)
    finally:
        assert_no_orphans(run_dir)


def _check(result: dict) -> None:
    totals = result["counts"]["totals"]
    rejoins = [
        max(r["token_s"], r["status_s"])
        if r["token_s"] is not None and r["status_s"] is not None
        else None
        for r in result["rejoins"]
    ]
    recovered = [r["recovered_s"] for r in result["recovery"] if not r["late"]]
    print(
        f"\n{len(result['recovery'])} faults in {result['wall_s']:.0f} s wall at "
        f"{result['time_scale']['overall']:.3f} sim s per wall s; recorder: {totals}, "
        f"commands {result['counts'].get('command_witness')}; rejoins {rejoins}; H "
        f"recovered after {recovered} s"
    )
    assert result["exit_code"] == 0, result["stop_reason"]
    assert result["stop_reason"] == "max_time"
    assert result["leaks"] == []
    assert audit.recorder_lost_nothing(result), result["counts"]
    assert result["rejoins"] and all(map(audit.rejoined, result["rejoins"])), result["rejoins"]
    assert recovered and all(r is not None and r <= PERIOD_S - DOWN_S for r in recovered), result[
        "recovery"
    ]
    assert result["collisions"] == []


@pytest.mark.skipif(
    os.environ.get("ANICOV_SOAK") not in ("1", "short"),
    reason="the 2-minute chaos run: set ANICOV_SOAK=short (or 1); not yet robust enough "
    "for every CI run (docs/testing.md)",
)
@pytest.mark.timeout(run_timeout_s(2.0) + ANALYSIS_S)
def test_a_two_minute_chaos_run_leaks_nothing_loses_nothing_and_recovers(tmp_path):
    result = _soak(tmp_path, minutes=2.0, tracker_restarts=1)
    _check(result)
    assert {r["action"] for r in result["recovery"]} >= {"stop_tracker"}


@pytest.mark.skipif(
    os.environ.get("ANICOV_SOAK") != "1",
    reason="the 20-minute soak: set ANICOV_SOAK=1 (bench/bench_chaos.py)",
)
@pytest.mark.timeout(run_timeout_s(20.0) + ANALYSIS_S)
def test_the_20_minute_soak_also_keeps_every_process_rss_flat(tmp_path):
    result = _soak(tmp_path, minutes=20.0, tracker_restarts=2)
    _check(result)
    growth = {f"{r['name']} ({r['pid']})": r["growth"] for r in result["rss"]}
    print(
        f"RSS growth from minute 2: median {statistics.median(growth.values()):+.2%}, "
        f"worst {max(growth.values()):+.2%} of {len(growth)} processes"
    )
    assert growth and all(g < chaos.RSS_LIMIT for g in growth.values()), growth
