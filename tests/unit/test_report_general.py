"""``anicov report`` on a synthetic recording of robots with different, turning sensors.

Three robots with different sensors on turrets (general cells) move in straight lines and
turn their sensors at constant rates; robot 2 is killed at t = 2 s. The first truth frame
carries no ``sensor_theta_rad`` (as a version-1 world would send), so the report falls
back to the scenario's orientations there. Every figure is checked against
:func:`~anicov.geometry.general_partition` at the agents' resolution, fed by hand with
the sensors the truth states, and a lone robot's H against its closed form.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from anicov.geometry import Sensor, general_partition
from anicov.wire import Event, TruthFrame
from deploy import report
from deploy.recorder import McapLog, Received, liveliness_payload
from deploy.recording import read_recording
from deploy.scenario import parse_scenario

SCENARIO = """
name = "synthetic-turrets"
region = [[0, 0], [2, 0], [2, 2], [0, 2]]
sensors = [
    { a = 2.0, b = 1.0, theta = 0.3 },
    { a = 1.5, b = 1.0, c = 1.2, theta = -0.4 },
    { a = 1.0, b = 0.7, theta = 1.0 },
]
[robots]
poses = [[0.2, 0.2], [0.4, 0.3], [0.3, 0.6]]
[mount]
kind = "turret"
[agent]
gain_1_s = 1.0
orientation = "optimise"
cell_resolution_m = 0.05
"""
RESOLUTION_M = 0.05
SWARM = "synth"
BASE_NS = 1_800_000_000 * 10**9
FRAME_S = 0.1
FRAMES = 51  # 0 .. 5 s
KILL_S = 2.0
START = np.array([[0.2, 0.2], [0.4, 0.3], [0.3, 0.6]])
END = np.array([[0.5, 1.5], [1.5, 0.5], [0.3, 0.6]])
SCENARIO_THETA = np.array([0.3, -0.4, 1.0])
TURN_RAD_S = np.array([0.25, -0.3, 0.1])
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def ns(sim_s: float) -> int:
    return BASE_NS + round(sim_s * 1e9)


def positions(sim_s: float) -> np.ndarray:
    return START + min(sim_s / 4.0, 1.0) * (END - START)


def orientations(sim_s: float) -> np.ndarray:
    """The turrets' true orientations: the scenario's, turning at constant rates."""
    return SCENARIO_THETA + TURN_RAD_S * sim_s


def write_recording(path, scenario: str = SCENARIO, robots: int = 3) -> None:
    log = McapLog(path, {"swarm": SWARM}, scenario)
    ids = list(range(robots))

    def event(name, sim_s, robot=None, **detail):
        message = Event(stamp_s=sim_s, name=name, robot=robot, detail=json.dumps(detail))
        log.write(Received(f"anicov/{SWARM}/event", message.encode(), ns(sim_s)))

    for robot in ids:
        log.write(Received(f"anicov/{SWARM}/alive/{robot}", liveliness_payload(True), ns(-1)))
    event("run_start", 0.0)
    for k in range(FRAMES):
        t = k * FRAME_S
        xy = positions(t)[:robots]
        sensor = None if k == 0 else orientations(t)[:robots]
        frame = TruthFrame(
            stamp_s=t,
            seq=k,
            radius_m=0.05,
            ids=ids,
            x_m=xy[:, 0],
            y_m=xy[:, 1],
            theta_rad=[0.0] * robots,
            sensor_theta_rad=sensor,
        )
        log.write(Received(f"anicov/{SWARM}/truth", frame.encode(), ns(t + 0.001)))
        if t == KILL_S and robots == 3:
            event("kill", t + 0.003, robot=2, trigger="at_s=2")
            log.write(Received(f"anicov/{SWARM}/alive/2", liveliness_payload(False), ns(t + 0.01)))
    event("run_stop", 5.0, reason="converged")
    event("run_end", 5.1, exit_codes={})
    log.close()


def truth_sensors(scenario, sim_s: float, robots) -> list[Sensor]:
    """By hand: the scenario's a, b, c with the orientation the truth states at ``sim_s``."""
    theta = SCENARIO_THETA if sim_s == 0 else orientations(sim_s)
    return [
        Sensor(scenario.sensors[r].a, scenario.sensors[r].b, scenario.sensors[r].c, float(theta[r]))
        for r in robots
    ]


@pytest.fixture
def run_dir(tmp_path):
    write_recording(tmp_path / "run.mcap")
    return tmp_path


def test_the_summary_states_the_general_cells_and_the_orientations(run_dir):
    summary = report.build(run_dir)
    scenario = parse_scenario(SCENARIO)
    assert scenario.general_cells
    end_s = summary["final_time_s"]  # the last frame before run_stop
    assert end_s == pytest.approx(4.9)
    final = general_partition(
        truth_sensors(scenario, end_s, [0, 1]),
        scenario.region,
        positions(end_s)[:2],
        scenario.density,
        RESOLUTION_M,
    )
    assert summary["cells_method"] == "quadtree"
    assert summary["cell_resolution_m"] == RESOLUTION_M
    assert summary["final_cost"] == pytest.approx(final.total_cost, rel=1e-12)
    assert summary["final_cost_error"] == pytest.approx(np.sum(final.cost_error), rel=1e-12)
    assert 0 < summary["final_cost_error"] < 0.1 * summary["final_cost"]
    assert summary["final_orientations"] == pytest.approx(
        {"0": orientations(end_s)[0], "1": orientations(end_s)[1]}, abs=1e-12
    )
    assert summary["initial_orientations"] == pytest.approx(  # frame 0: the scenario's
        {"0": 0.3, "1": -0.4, "2": 1.0}, abs=1e-12
    )
    assert summary["failed_robots"] == [2]
    assert json.loads((run_dir / "summary.json").read_text()) == summary
    for name in ("trajectories.png", "cost.png", "min_distance.png"):
        assert (run_dir / name).read_bytes()[:8] == PNG_MAGIC


def test_cost_uses_the_sensors_the_truth_states_at_each_frame(run_dir):
    recording = read_recording(run_dir / "run.mcap")
    run = report.series(recording)
    scenario = recording.scenario
    assert run.method == "quadtree" and run.resolution_m == RESOLUTION_M
    assert len(run.cost_index) >= 10
    for index, cost, error in zip(run.cost_index, run.cost, run.cost_error, strict=True):
        t = recording.truth.sim_s[index]
        alive = [0, 1] if recording.truth.log_ns[index] > ns(KILL_S + 0.01) else [0, 1, 2]
        cells = general_partition(
            truth_sensors(scenario, t, alive),
            scenario.region,
            positions(t)[alive],
            scenario.density,
            RESOLUTION_M,
        )
        assert cost == pytest.approx(cells.total_cost, rel=1e-12)
        assert error == pytest.approx(np.sum(cells.cost_error), rel=1e-12)
    fixed = general_partition(
        list(scenario.sensors[:2]),
        scenario.region,
        positions(5.0)[:2],
        scenario.density,
        RESOLUTION_M,
    )
    assert abs(run.cost[-1] - fixed.total_cost) > 10 * (
        run.cost_error[-1] + np.sum(fixed.cost_error)
    )


def test_a_lone_robot_costs_its_closed_form_with_its_turned_sensor(tmp_path):
    """One robot owns all of Q = [0, 2]^2: H = int_Q (q - p)^T L (q - p) dq, by hand."""
    scenario_text = """
name = "synthetic-lone-turret"
region = [[0, 0], [2, 0], [2, 2], [0, 2]]
sensor = { a = 2.0, b = 1.0, theta = 0.3 }
[robots]
poses = [[0.2, 0.2]]
[mount]
kind = "turret"
[agent]
gain_1_s = 1.0
orientation = "optimise"
cell_resolution_m = 0.05
"""
    write_recording(tmp_path / "run.mcap", scenario_text, robots=1)
    recording = read_recording(tmp_path / "run.mcap")
    run = report.series(recording)
    assert run.method == "quadtree"
    for index, cost in zip(run.cost_index, run.cost, strict=True):
        t = recording.truth.sim_s[index]
        theta = 0.3 if index == 0 else orientations(t)[0]
        cos, sin = np.cos(theta), np.sin(theta)
        f = np.diag([1 / 2.0, 1 / 1.0]) @ np.array([[cos, sin], [-sin, cos]])
        metric = f.T @ f
        px, py = positions(t)[0]
        # int_0^2 (x - p)^2 dx = ((2 - p)^3 + p^3) / 3; int_0^2 (x - p) dx = 2 (1 - p)
        xx, yy = ((2 - px) ** 3 + px**3) / 3, ((2 - py) ** 3 + py**3) / 3
        expected = (
            metric[0, 0] * xx * 2
            + metric[1, 1] * yy * 2
            + 2 * metric[0, 1] * 2 * (1 - px) * 2 * (1 - py)
        )
        assert cost == pytest.approx(expected, rel=1e-10)


def test_equal_fixed_sensors_keep_the_exact_partition_even_when_the_truth_wraps_them(tmp_path):
    """A world-fixed shared sensor stated by the truth as theta - 2 pi is still exact."""
    scenario = parse_scenario("""
name = "synthetic"
region = [[0, 0], [2, 0], [2, 2], [0, 2]]
sensor = { a = 2.0, b = 1.0, theta = 3.5 }
[robots]
poses = [[0.2, 0.2], [0.4, 0.3], [0.3, 0.6]]
[agent]
gain_1_s = 1.0
""")
    recording = read_recording(_one_frame(tmp_path, scenario.source, [3.5 - 2 * np.pi] * 3))
    assert report.cells_method(recording) == "exact"
    recording = read_recording(_one_frame(tmp_path, scenario.source, [3.5, 3.6, 3.5]))
    assert report.cells_method(recording) == "quadtree"  # the world says one turned


def test_a_body_mount_without_a_sensor_column_points_along_the_heading(tmp_path):
    source = """
name = "synthetic-body"
region = [[0, 0], [2, 0], [2, 2], [0, 2]]
sensor = { a = 2.0, b = 1.0, theta = 0.0 }
[robots]
poses = [[0.2, 0.2], [0.4, 0.3], [0.3, 0.6]]
[dynamics]
model = "unicycle"
[mount]
kind = "body"
offset_rad = 0.5
[agent]
law = "unicycle"
gain_v_1_s = 0.5
gain_omega_1_s = 0.5
"""
    recording = read_recording(_one_frame(tmp_path, source, None, heading=[0.1, -0.2, 1.0]))
    assert report.sensor_orientations(recording)[0] == pytest.approx([0.6, 0.3, 1.5])
    assert report.cells_method(recording) == "quadtree"


def _one_frame(tmp_path, source: str, sensor, heading=(0.0, 0.0, 0.0)):
    path = tmp_path / "one.mcap"
    log = McapLog(path, {"swarm": SWARM}, source)
    frame = TruthFrame(
        stamp_s=0.0,
        seq=0,
        radius_m=0.05,
        ids=[0, 1, 2],
        x_m=START[:, 0],
        y_m=START[:, 1],
        theta_rad=list(heading),
        sensor_theta_rad=sensor,
    )
    log.write(Received(f"anicov/{SWARM}/truth", frame.encode(), ns(0.0)))
    log.close()
    return path
