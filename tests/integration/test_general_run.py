"""General cells as real processes: different sensors, and sensors the agents steer.

- hetero-6 (six different sensors, fixed): every agent computes its curved cell onboard
  from its neighbours' poses and published sensors; the swarm ends where the centralized
  continuous descent (eq. 20, the same quadtree cells) ends from the same start, within
  the cells' stated cost bound.
- remark-4 (the Sec. 5.1 set-up on turrets from theta = 0): the agents turn their own
  sensors, and the swarm ends below the cost of the best common fixed orientation of
  that set-up (the paper's theta = -pi/2, see ``anicov study remark-4``), with
  orientations no common one reaches.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from anicov.geometry import Sensor
from anicov.study.simulate import Law, Problem, simulate
from deploy.recording import read_recording
from deploy.run_child import start_run
from deploy.scenario import load_scenario

from .launch import RUN_TIMEOUT_S, assert_no_orphans

pytestmark = [pytest.mark.integration, pytest.mark.slow]

CENTRAL_DT_S = 0.05
CENTRAL_TOLERANCE_M = 1e-6


def finished(run, out_dir) -> dict:
    """Wait for the launcher, check a clean, converged stop; the summary."""
    code = run.wait(RUN_TIMEOUT_S)
    assert code == 0, run.output()[-4000:]
    assert_no_orphans(out_dir)
    summary = json.loads((out_dir / "summary.json").read_text())
    assert summary["converged"] and summary["stop_reason"] == "converged", summary
    assert summary["cells_method"] == "quadtree"
    return summary


def test_hetero_6_ends_where_the_centralized_descent_ends(tmp_path):
    out = tmp_path / "hetero-6"
    summary = finished(start_run("hetero-6", out), out)
    scenario = load_scenario("hetero-6")
    resolution_m = summary["cell_resolution_m"]
    problem = Problem(
        scenario.region, scenario.density, sensors=scenario.sensors, resolution=resolution_m
    )
    central = simulate(
        problem, scenario.robots.xy_m, Law("euler", 1.0, CENTRAL_DT_S), CENTRAL_TOLERANCE_M, 100_000
    )
    assert central.converged
    bound = summary["final_cost_error"] + central.final.cost_bound
    assert abs(summary["final_cost"] - central.final_cost) <= bound, (summary, central)
    # every agent published its sensor and computed certified cells from its neighbours
    recording = read_recording(out / "run.mcap")
    assert recording.counts.get("sensor", 0) >= scenario.n
    final = {}
    for _, status in recording.statuses:
        final[status.robot] = status
    assert all(
        final[r].certified and final[r].rx_messages.get("sensors", 0) > 0 for r in range(scenario.n)
    )


def test_remark_4_turrets_end_below_the_best_common_fixed_orientation(tmp_path):
    out = tmp_path / "remark-4"
    summary = finished(start_run("remark-4", out), out)
    scenario = load_scenario("remark-4")
    start = scenario.sensors[0]
    best_common = Sensor(start.a, start.b, start.c, -np.pi / 2)
    fixed = simulate(
        Problem(scenario.region, scenario.density, sensor=best_common),
        scenario.robots.xy_m,
        Law("euler", 1.0, CENTRAL_DT_S),
        CENTRAL_TOLERANCE_M,
        100_000,
    )
    assert summary["final_cost"] + summary["final_cost_error"] < fixed.final_cost, (
        summary,
        fixed.final_cost,
    )
    # the optimum mixes orientations (the study's: three strips along x, one across), which
    # no common orientation reaches
    turned = np.array(list(summary["final_orientations"].values()))
    axes = (turned + np.pi / 2) % np.pi - np.pi / 2
    assert np.ptp(np.abs(axes)) > 1.0, summary["final_orientations"]
