"""The agent with a body: buffered cells on by default, targets, dead robots as obstacles.

The geometry is tested in test_buffered.py; here the agent's use of it: which robots cut
the buffered cell (the alive ones) and which are obstacles (seen, no token), the target
the law drives to, the certificate, the held robot with no room, and the scenario
fields that reach the agent config.
"""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from agents.config import parse_agent_config
from anicov.geometry import partition
from anicov.geometry.buffered import contains
from deploy import process_configs
from deploy.scenario import load_scenario, scenario_path

from .test_agent_core import (
    POSITIONS,
    Agent,
    general_agent,
    make_config,
    sensor_book,
    swarm_agent,
)

RADIUS_M = 0.05
BODY = {"radius_m": RADIUS_M, "initial_radius_m": 100.0}


def test_the_buffer_is_on_for_a_robot_with_a_radius_and_off_on_request():
    assert make_config().buffer_m == 0.0  # a point robot: the paper's law
    assert make_config(radius_m=0.1).buffer_m == 0.1
    assert make_config(radius_m=0.1, buffer_margin_m=0.02).buffer_m == pytest.approx(0.12)
    assert make_config(radius_m=0.1, buffered=False).buffer_m == 0.0
    with pytest.raises(ValueError, match="buffer_margin_m"):
        make_config(buffer_margin_m=-0.1)
    with pytest.raises(ValueError, match="buffer_horizon_s"):
        make_config(buffer_horizon_s=0.0)


def test_robots_well_apart_drive_to_their_centroids_as_without_a_body():
    config = make_config(**BODY)
    expected = partition(config.sensor, config.region, POSITIONS, config.density)
    for robot in range(len(POSITIONS)):
        agent = swarm_agent(robot, **BODY)
        agent.frame(POSITIONS)
        decision = agent.decide()
        cell = decision.cell
        assert decision.certified and len(cell.buffered_m) >= 3
        np.testing.assert_array_equal(cell.target_m, cell.centroid_m)
        np.testing.assert_allclose(
            decision.controls, -0.8 * (POSITIONS[robot] - expected.centroids[robot]), atol=1e-9
        )
        # the certificate covers the buffered cell: everyone within 2 (reach + r) known
        reach = np.max(np.hypot(*(cell.buffered_m - POSITIONS[robot]).T))
        assert cell.required_radius_m >= 2 * (reach + RADIUS_M) - 1e-12


def test_a_robot_next_to_another_stops_short_of_its_body():
    positions = POSITIONS.copy()
    # 2.6 r up and to the right: the anisotropic bisector leans over robot 0's centroid,
    # which lies within r of the Euclidean one
    heading = np.array([np.cos(0.86), np.sin(0.86)])
    positions[1] = positions[0] + 2.6 * RADIUS_M * heading
    agent = swarm_agent(0, positions, **BODY, buffer_horizon_s=0.5)
    agent.frame(positions)
    decision = agent.decide()
    cell = decision.cell
    own = positions[0]
    assert not np.array_equal(cell.target_m, cell.centroid_m)
    ahead = own + 0.4 * (cell.target_m - own)  # s = k horizon = 0.8 x 0.5
    assert contains(cell.buffered_m.tolist(), ahead, tol=1e-12)
    middle = 0.5 * (own + positions[1])  # r short of the bisector of the two
    assert (ahead - middle) @ heading <= -RADIUS_M + 1e-12
    np.testing.assert_allclose(decision.controls, 0.8 * (cell.target_m - own), atol=1e-12)


def test_a_dead_robot_is_an_obstacle_and_its_cell_is_re_covered():
    agent = swarm_agent(0, **BODY)
    agent.frame(POSITIONS)
    agent.book.set_alive(1, False)  # its controller died; the camera still sees its body
    agent.frame(POSITIONS)
    view = agent.book.view()
    assert 1 not in view.ids.tolist()
    np.testing.assert_array_equal(view.obstacles_xy_m, POSITIONS[[1]])
    decision = agent.decide()
    config = agent.config
    survivors = np.delete(POSITIONS, 1, axis=0)
    expected = partition(config.sensor, config.region, survivors, config.density)
    np.testing.assert_allclose(decision.cell.centroid_m, expected.centroids[0], atol=1e-9)
    assert 1 not in decision.cell.neighbours
    body = shapely.Point(POSITIONS[1])
    assert shapely.Polygon(decision.cell.buffered_m).distance(body) >= 2 * RADIUS_M - 1e-12
    # its body drifts on its last command up to robot 0: the obstacle takes the whole gap
    drifted = POSITIONS.copy()
    drifted[1] = POSITIONS[0] + [3 * RADIUS_M, 0.0]
    agent.frame(drifted)
    buffered = shapely.Polygon(agent.decide().cell.buffered_m)
    assert buffered.distance(shapely.Point(drifted[1])) == pytest.approx(2 * RADIUS_M)


def test_a_robot_never_started_is_an_obstacle_until_its_token_appears():
    agent = Agent(make_config(**BODY))
    agent.alive(0, 2, 3, 4, 5)
    agent.frame(POSITIONS)
    np.testing.assert_array_equal(agent.book.view().obstacles_xy_m, POSITIONS[[1]])
    agent.alive(1)
    assert len(agent.book.view().obstacles_xy_m) == 0


def test_a_squeezed_robot_holds_and_is_not_converged():
    own = np.array([2.0, 2.0])
    around = own + 0.1 * np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
    positions = np.concatenate([[own], around, [[4.5, 3.5]]])
    agent = swarm_agent(0, positions, radius_m=0.2, initial_radius_m=100.0)
    agent.frame(positions)
    decision = agent.decide()
    assert len(decision.cell.buffered_m) == 0
    assert decision.controls == (0.0, 0.0) and not decision.converged


def test_general_cells_buffer_within_the_square_of_their_reach():
    agent = general_agent(0, **BODY)
    agent.frame(POSITIONS)
    decision = agent.core.decide(agent.book.view(), 0.0, sensor_book(0))
    cell = decision.cell
    assert decision.certified and len(cell.buffered_m) >= 3
    assert np.all(np.isfinite(cell.target_m))
    # robot 0's tall cell reaches past the Euclidean bisector with robot 2 (0.8, 1.7): the
    # first fraction s = 0.4 of the way to the centroid is cut back to the buffered cell
    own = POSITIONS[0]
    assert not np.array_equal(cell.target_m, cell.centroid_m)
    assert contains(cell.buffered_m.tolist(), own + 0.4 * (cell.target_m - own), tol=1e-12)
    reach = np.max(np.hypot(*(cell.buffered_m - own).T))
    assert np.all(np.abs(cell.buffered_m - own) <= reach + 1e-12)


def test_the_scenario_fields_reach_the_agent_config():
    scenario = load_scenario("crowded-start")
    config = process_configs.agent_config(scenario, 0, "probe")
    assert (
        config["radius_m"],
        config["buffered"],
        config["buffer_margin_m"],
        config["buffer_horizon_s"],
    ) == (0.1, True, 0.01, scenario.world.command_timeout_s)
    assert parse_agent_config(config).buffer_m == pytest.approx(0.11)
    text = scenario_path("crowded-start").read_text().replace("buffered = true", "buffered = false")
    from deploy.scenario import parse_scenario

    unbuffered = parse_scenario(text)
    assert parse_agent_config(process_configs.agent_config(unbuffered, 0, "p")).buffer_m == 0
    paper = load_scenario("paper-5.1")  # on by default: robots have bodies
    assert parse_agent_config(process_configs.agent_config(paper, 0, "p")).buffer_m == 0.05
