"""``anicov report`` of a run on a moving density, from a synthetic recording.

Three robots move slowly while one Gaussian circles Q; the density process's frames are
recorded with a gap (an outage). ``H(t)`` and the tracking error are checked against the
exact partition of ``phi(., t)`` at each frame, and every summary field is documented.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from anicov.geometry import partition
from anicov.wire import DensityFrame, Event, TruthFrame
from deploy import report
from deploy.recorder import McapLog, Received, liveliness_payload
from deploy.recording import read_recording
from deploy.scenario import parse_scenario

from .test_report import run_dir as static_run_dir  # noqa: F401 (a fixture)

SCENARIO = """
name = "synthetic-moving"
region = [[0, 0], [4, 0], [4, 4], [0, 4]]
sensor = { a = 2.0, b = 1.0, theta = 0.3 }
[density]
kind = "gaussian_mixture"
base = 0.05
[[density.components]]
weight = 1.0
cov = [[0.3, 0.0], [0.0, 0.3]]
motion = { kind = "circle", center = [2.0, 2.0], radius_m = 1.0, omega_rad_s = 0.5 }
[robots]
poses = [[1.0, 1.0], [3.0, 1.2], [2.0, 3.0]]
[agent]
law = "tvd"
gain_1_s = 1.0
buffered = false
"""
SWARM = "synth-moving"
BASE_NS = 1_800_000_000 * 10**9
FRAME_S = 0.1
FRAMES = 41  # 0 .. 4 s
OUTAGE_S = (1.0, 2.0)  # no density frame in between
START = np.array([[1.0, 1.0], [3.0, 1.2], [2.0, 3.0]])
VELOCITY = np.array([[0.1, 0.05], [-0.05, 0.1], [0.0, -0.1]])  # m/s
DOCS = Path(__file__).resolve().parents[2] / "docs" / "scenarios.md"


def ns(sim_s: float) -> int:
    return BASE_NS + round(sim_s * 1e9)


def write(path) -> None:
    log = McapLog(path, {"swarm": SWARM}, SCENARIO)

    def put(key, message, sim_s):
        log.write(Received(f"anicov/{SWARM}/{key}", message.encode(), ns(sim_s)))

    density = parse_scenario(SCENARIO).density
    for robot in range(3):
        log.write(Received(f"anicov/{SWARM}/alive/{robot}", liveliness_payload(True), ns(-1)))
    put("event", Event(stamp_s=0.0, name="run_start", robot=None, detail="{}"), 0.0)
    for k in range(FRAMES):
        t = k * FRAME_S
        xy = START + t * VELOCITY
        truth = TruthFrame(
            stamp_s=t,
            seq=k,
            radius_m=0.05,
            ids=[0, 1, 2],
            x_m=xy[:, 0],
            y_m=xy[:, 1],
            theta_rad=[0, 0, 0],
        )
        put("truth", truth, t + 0.001)
        if not OUTAGE_S[0] < t < OUTAGE_S[1]:
            put("density", DensityFrame.from_state(density.state(t), k, jump=k == 0), t + 0.002)
    put("event", Event(stamp_s=4.05, name="run_stop", robot=None, detail="{}"), 4.05)
    put("event", Event(stamp_s=4.1, name="run_end", robot=None, detail="{}"), 4.1)
    log.close()


@pytest.fixture
def moving_dir(tmp_path):
    write(tmp_path / "run.mcap")
    return tmp_path


def test_the_recording_keeps_the_density_frames_in_order(moving_dir):
    recording = read_recording(moving_dir / "run.mcap")
    stamps = [frame.stamp_s for _, frame in recording.densities]
    assert stamps == sorted(stamps) and len(stamps) == FRAMES - 9  # 1.1 .. 1.9 s missing
    assert recording.densities[0][1].jump
    assert recording.counts["density"] == len(stamps)


def test_cost_and_tracking_error_use_phi_at_each_frames_time(moving_dir):
    summary = report.build(moving_dir)
    recording = read_recording(moving_dir / "run.mcap")
    scenario, truth = recording.scenario, recording.truth
    run = report.series(recording)
    assert len(run.cost_index) == FRAMES
    means = []
    for k, frame in enumerate(run.cost_index):
        t_s, xy = truth.sim_s[frame], truth.xy_m[frame]
        cells = partition(scenario.shared_sensor, scenario.region, xy, scenario.density.at(t_s))
        assert run.cost[k] == pytest.approx(cells.total_cost, rel=1e-12)
        gap = np.hypot(*(cells.centroids - xy).T)
        assert run.tracking_error_m[k] == pytest.approx(gap, rel=1e-12)
        means.append(gap.mean())
    # phi moves: the same positions at another time cost something else
    assert run.cost[0] != pytest.approx(
        partition(
            scenario.shared_sensor, scenario.region, truth.xy_m[0], scenario.density.at(1.0)
        ).total_cost
    )
    assert summary["tracking_error"]["t_s"] == pytest.approx(truth.sim_s.tolist())
    assert summary["tracking_error"]["mean_m"] == pytest.approx(means, rel=1e-12)
    # the last half, 2 .. 4 s, on evenly spaced frames: the trapezoidal rule
    half = np.array(means[20:])
    expected = (half.sum() - 0.5 * (half[0] + half[-1])) / (len(half) - 1)
    assert summary["tracking_error_m"] == pytest.approx(expected, rel=1e-12)
    assert summary["final_cost"] == pytest.approx(run.cost[-1])
    for name in ("trajectories.png", "cost.png", "tracking_error.png"):
        assert (moving_dir / name).stat().st_size > 10_000, name


def test_a_static_density_has_no_tracking_figures(static_run_dir):  # noqa: F811
    summary = report.build(static_run_dir)
    assert summary["tracking_error"] is None and summary["tracking_error_m"] is None
    assert not (static_run_dir / "tracking_error.png").exists()


def test_the_last_half_mean_is_a_time_average():
    t = np.array([0.0, 1.0, 2.0, 3.0, 5.0])
    values = np.array([9.0, 9.0, 1.0, 3.0, 3.0])
    assert report.last_half_mean(t, values) == pytest.approx(3.0)  # 2.5 .. 5 s: samples 3, 5
    assert report.last_half_mean(t, np.array([9, 9, np.nan, np.nan, 2.0])) == 2.0
    assert np.isnan(report.last_half_mean(t, np.full(5, np.nan)))


def test_every_summary_field_is_documented(moving_dir):
    summary = report.build(moving_dir)
    text = DOCS.read_text()
    table = text[text.index("`summary.json`:") :]
    table = table[: table.index("\n\n", table.index("| field |"))]
    documented = {name for row in table.splitlines() for name in re.findall(r"`(\w+)`", row[:200])}
    missing = set(summary) - documented
    assert not missing, f"docs/scenarios.md's summary table lacks {sorted(missing)}"
    json.dumps(summary)  # JSON as it is (no nan)
