"""``anicov run`` with ROS 2 robots: ros2-6.2 over both transports, and external robots.

- ``ros2-6.2`` (experiment 6.2 with every command and pose crossing ROS 2) converges to
  the final ``H`` of ``experiment-6.2`` within 1 %, over rclpy (Fast DDS, in a
  loopback-only network namespace) and over rmw_zenoh's wire format.
- Five unicycles simulated by a separate rclpy program (``ros2_unicycle.py``, no anicov
  code), driven by ``anicov run`` with ``[world] external = true``: the swarm converges;
  one robot's process is killed; its agent leaves the swarm, the survivors drop it and
  re-deploy to the centralized configuration of the four.
"""

from __future__ import annotations

import json
import re
import signal

import numpy as np
import pytest

from anicov.geometry import ConvexRegion, Sensor, UniformDensity, partition
from deploy.run_child import LoopbackNamespace, start_run
from deploy.scenario import scenario_path
from deploy.waiting import wait_for
from tests.integration.ros2kit import start_unicycle, unavailable

pytestmark = [
    pytest.mark.integration,
    pytest.mark.ros2,
    pytest.mark.skipif(unavailable() is not None, reason=unavailable() or ""),
]
RUN_TIMEOUT_S = 180.0


def final_cost(run, out_dir) -> float:
    assert run.wait(RUN_TIMEOUT_S) == 0, run.output()[-3000:]
    summary = json.loads((out_dir / "summary.json").read_text())
    assert summary["converged"], summary
    return summary["final_cost"]


@pytest.fixture(scope="module")
def experiment_6_2_cost(tmp_path_factory) -> float:
    out = tmp_path_factory.mktemp("e62") / "run"
    return final_cost(start_run("experiment-6.2", out), out)


def test_ros2_6_2_over_rclpy_reaches_the_cost_of_experiment_6_2(tmp_path, experiment_6_2_cost):
    out = tmp_path / "run"
    with LoopbackNamespace() as namespace:
        cost = final_cost(start_run("ros2-6.2", out, prefix=namespace.prefix), out)
    print(f"ros2-6.2 over rclpy: H {cost:.5f}, experiment-6.2: H {experiment_6_2_cost:.5f}")
    assert cost == pytest.approx(experiment_6_2_cost, rel=0.01)
    world_log = (out / "logs" / "world.log").read_text()
    assert "interface ros2" in world_log and "drops {}" in world_log


def test_ros2_6_2_over_rmw_zenoh_reaches_the_cost_of_experiment_6_2(tmp_path, experiment_6_2_cost):
    text = scenario_path("ros2-6.2").read_text()
    assert 'transport = "rclpy"' in text
    scenario = tmp_path / "ros2-6.2-zenoh.toml"
    scenario.write_text(text.replace('transport = "rclpy"', 'transport = "rmw_zenoh"'))
    out = tmp_path / "run"
    cost = final_cost(start_run(scenario, out), out)
    print(f"ros2-6.2 over rmw_zenoh: H {cost:.5f}, experiment-6.2: H {experiment_6_2_cost:.5f}")
    assert cost == pytest.approx(experiment_6_2_cost, rel=0.01)


POSES = [(0.3, 1.7, 0.0), (0.6, 1.5, -1.5708), (0.3, 1.3, 0.7854), (0.8, 1.8, 3.0), (0.5, 1.0, 1.0)]
EXTERNAL = f"""
name = "external-5"
region = [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]]
sensor = {{ a = 2.0, b = 1.0, c = 1.0, theta = 0.0 }}
[robots]
poses = {[list(p) for p in POSES]}
[dynamics]
model = "unicycle"
max_speed_m_s = 0.3
max_turn_rate_rad_s = 3.0
radius_m = 0.05
[agent]
law = "unicycle"
gain_v_1_s = 1.5
gain_omega_1_s = 1.0
control_rate_hz = 30.0
pose_timeout_s = 0.5
converge_threshold_m = 0.02
actuator = "ros2"
[tracker]
source = "ros2"
frame_rate_hz = 30.0
[world]
external = true
[ros2]
transport = "rclpy"
[run]
max_time_s = 120.0
converged_for_s = 6.0
"""
KILLED = 4


def test_external_ros2_robots_converge_and_survive_a_robot_killed(tmp_path):
    scenario = tmp_path / "external-5.toml"
    scenario.write_text(EXTERNAL)
    out = tmp_path / "run"
    with LoopbackNamespace() as namespace:
        robots = [
            start_unicycle(namespace, i, pose, tmp_path / f"robot-{i}.log")
            for i, pose in enumerate(POSES)
        ]
        try:
            run = start_run(scenario, out, prefix=namespace.prefix)
            # the launcher's progress line shows the hold once the five have converged
            wait_for(
                lambda: re.search(r"\| converged [1-9][0-9]*\.[0-9] s", run.output()),
                RUN_TIMEOUT_S,
                "convergence of 5",
                abort=lambda: None if run.popen.poll() is None else run.output()[-3000:],
            )
            robots[KILLED].send_signal(signal.SIGKILL)
            assert run.wait(RUN_TIMEOUT_S) == 0, run.output()[-3000:]
        finally:
            for robot in robots:
                robot.kill()
                robot.wait()
    summary = json.loads((out / "summary.json").read_text())
    print(json.dumps({k: summary[k] for k in ("final_cost", "converged", "pose_source")}))
    assert summary["converged"] and summary["pose_source"] == "tracked"
    lost = [e for e in summary["events"] if e["action"] == "lost" and e["robot"] == KILLED]
    assert lost and lost[0]["detection_s"] is not None, summary["events"]
    assert lost[0]["detection_s"] < 2.0
    agent_log = (out / "logs" / f"agent-{KILLED}.log").read_text()
    assert "robot lost" in agent_log
    final = {int(r): np.array(p) for r, p in summary["final_positions"].items()}
    assert sorted(final) == [i for i in range(len(POSES)) if i != KILLED]
    survivors = np.array([final[r] for r in sorted(final)])
    region = ConvexRegion.rectangle(2.0, 2.0)
    sensor = Sensor(2.0, 1.0, 1.0, 0.0)
    cells = partition(sensor, region, survivors, UniformDensity(1.0))
    distance = np.linalg.norm(survivors - cells.centroids, axis=1)
    assert distance.max() < 0.05, distance  # each survivor at its centroid of the four
