"""The agent's pure decision: pose book, cell, radius adaptation, law, stale and converged."""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agents.config import parse_agent_config
from agents.core import ORIENTATION_SETTLED_RAD, AgentCore
from agents.poses import PoseBook
from agents.sensors import SensorBook
from anicov.geometry import Sensor, general_partition, metric_floor, partition
from anicov.geometry.orientation import (
    axis_difference,
    consensus_state,
    optimal_orientation,
    orientation_gradient,
)
from anicov.wire import DropCounter, PoseFrame, SensorState, TileGrid, tiles_within

LOG = logging.getLogger("test-agent")
REGION = [[0.0, 0.0], [5.0, 0.0], [5.0, 4.0], [0.0, 4.0]]
SENSOR = {"a": 3.0, "b": 1.0, "c": 1.0, "theta": -math.pi / 2}
POSITIONS = np.array([[0.6, 0.5], [1.4, 0.9], [0.8, 1.7], [2.9, 2.2], [4.1, 3.3], [3.6, 0.7]])
# A wide arena where a robot needs only the tiles near it: 49 robots on a jittered grid.
WIDE = {
    "region": [[0.0, 0.0], [20.0, 0.0], [20.0, 20.0], [0.0, 20.0]],
    "sensor": {"a": 2.0, "b": 1.0, "c": 1.0, "theta": 0.3},
}
WIDE_POSITIONS = (
    np.stack(np.meshgrid(np.arange(7), np.arange(7)), -1).reshape(-1, 2) * 2.8
    + 1.6
    + np.random.default_rng(5).uniform(-0.5, 0.5, (49, 2))
)
MIDDLE = 24


def make_config(robot=0, **overrides):
    data = {
        "region": REGION,
        "density": {"kind": "uniform"},
        "sensor": SENSOR,
        "law": {"kind": "single_integrator", "k": 0.8},
        "tile_size_m": 1.0,
    }
    data.update(overrides)
    return parse_agent_config(data, robot=robot)


class Agent:
    """A core with its book, fed whole camera frames (every tile, as the tracker does)."""

    def __init__(self, config):
        self.config = config
        self.grid = TileGrid.from_region(config.region, config.tile_size_m)
        self.drops = DropCounter(LOG)
        self.book = PoseBook(
            config.robot,
            config.region,
            self.grid,
            config.region_tolerance_m,
            config.max_frame_lag,
            config.pose_timeout_s,
            self.drops,
            LOG,
        )
        self.core = AgentCore(config, self.grid, LOG)
        self.seq = 0

    def alive(self, *robots):
        for robot in robots:
            self.book.set_alive(robot, True)

    def frame(self, positions, headings=None, now_s=0.0, tiles=None, ids=None):
        """Publish one camera frame of ``positions`` (n, 2) of robots ``ids`` (0..n-1)."""
        positions = np.asarray(positions, dtype=float)
        ids = np.arange(len(positions)) if ids is None else np.asarray(ids)
        headings = np.zeros(len(positions)) if headings is None else np.asarray(headings)
        owner = self.grid.tiles_of(positions)
        for tile in self.grid.all_tiles() if tiles is None else tiles:
            mine = np.flatnonzero(np.all(owner == tile, axis=1))
            self.book.add(
                tile,
                PoseFrame(
                    stamp_s=self.seq / 30,
                    seq=self.seq,
                    tile=tile,
                    ids=ids[mine].tolist(),
                    x_m=positions[mine, 0].tolist(),
                    y_m=positions[mine, 1].tolist(),
                    theta_rad=headings[mine].tolist(),
                ),
                now_s,
            )
        self.seq += 1

    def decide(self, now_s=0.0):
        return self.core.decide(self.book.view(), now_s)


def swarm_agent(robot, positions=POSITIONS, **overrides):
    agent = Agent(make_config(robot, **overrides))
    agent.alive(*range(len(positions)))
    return agent


@pytest.mark.parametrize(
    "density",
    [
        {"kind": "uniform"},
        {
            "kind": "gaussian_mixture",
            "base": 0.2,
            "components": [{"weight": 1.5, "mean": [3.5, 2.5], "cov": [[0.6, 0.1], [0.1, 0.4]]}],
        },
    ],
)
def test_decision_equals_centralized_partition(density):
    config = make_config(density=density)
    expected = partition(config.sensor, config.region, POSITIONS, config.density)
    for robot in range(len(POSITIONS)):
        agent = swarm_agent(robot, density=density, initial_radius_m=100.0)
        agent.frame(POSITIONS)
        decision = agent.decide()
        assert decision.certified and not decision.stale
        np.testing.assert_allclose(decision.cell.centroid_m, expected.centroids[robot], atol=1e-9)
        np.testing.assert_allclose(
            decision.controls, -0.8 * (POSITIONS[robot] - expected.centroids[robot]), atol=1e-9
        )
        assert decision.cell.mass == pytest.approx(expected.mass[robot], rel=1e-9)
        assert decision.cell.cost == pytest.approx(expected.cost[robot], rel=1e-9)


def test_neighbours_are_the_voronoi_neighbours():
    config = make_config()
    cells = partition(config.sensor, config.region, POSITIONS, config.density).cells
    agent = swarm_agent(0)
    agent.frame(POSITIONS)
    neighbours = agent.decide().cell.neighbours.tolist()
    shared = [
        j
        for j in range(1, len(POSITIONS))
        if sum(np.min(np.linalg.norm(cells[j] - v, axis=1)) < 1e-9 for v in cells[0]) >= 2
    ]
    assert neighbours == shared and neighbours


def test_a_frame_where_nobody_moved_reuses_the_cell():
    agent = swarm_agent(MIDDLE, WIDE_POSITIONS, initial_radius_m=100.0, **WIDE)
    agent.frame(WIDE_POSITIONS)
    first = agent.decide()
    agent.frame(WIDE_POSITIONS)  # a new frame (new version), the same poses
    again = agent.decide()
    assert again.cell is first.cell
    assert again.tiles == first.tiles and again.controls == first.controls
    moved = WIDE_POSITIONS.copy()
    moved[first.cell.neighbours[0]] += [0.05, 0.0]
    agent.frame(moved)
    after = agent.decide()
    assert after.cell is not first.cell and after.cell.mass != first.cell.mass
    # Its own position unchanged, a wider cell widens the radius, and the tiles follow.
    for robot in after.cell.neighbours[:3].tolist():
        agent.book.set_alive(robot, False)
    agent.frame(moved)
    wider = agent.decide()
    assert wider.radius_m > after.radius_m
    assert wider.tiles == frozenset(tiles_within(moved[MIDDLE], wider.radius_m, agent.grid))
    assert wider.tiles != after.tiles


@settings(max_examples=40, deadline=None)
@given(
    st.integers(0, 2**32 - 1),
    st.lists(st.sampled_from(["same", "neighbour moves", "own moves"]), min_size=1, max_size=6),
    st.sampled_from(["single_integrator", "unicycle"]),
)
def test_content_cache_decides_as_a_recompute(seed, steps, law):
    """Fed the same frames, an agent that reuses its cell decides as one that recomputes."""
    rng = np.random.default_rng(seed)
    positions = WIDE_POSITIONS + rng.uniform(-0.3, 0.3, WIDE_POSITIONS.shape)
    robot = int(rng.integers(len(positions)))
    laws = {
        "single_integrator": {"kind": "single_integrator", "k": 0.8},
        "unicycle": {"kind": "unicycle", "k_v": 0.5, "k_omega": 0.5},
    }
    cached, recomputed = (
        swarm_agent(robot, positions, initial_radius_m=3.0, law=laws[law], **WIDE) for _ in range(2)
    )
    tiles = None
    for step in ["same", *steps]:
        if step != "same":
            mover = robot if step == "own moves" else int(rng.integers(len(positions)))
            positions[mover] = np.clip(positions[mover] + rng.uniform(-0.2, 0.2, 2), 0.1, 19.9)
        for agent in (cached, recomputed):
            agent.frame(positions, tiles=None if tiles is None else sorted(tiles))
        recomputed.core._cache = None  # forget the last cell and scope: recompute both
        recomputed.core._scoped_for = None
        mine, expected = cached.decide(), recomputed.decide()
        for field in ("controls", "stale", "certified", "converged", "tiles", "radius_m"):
            assert getattr(mine, field) == getattr(expected, field), field
        for field in ("cell_m", "centroid_m", "neighbours"):
            np.testing.assert_array_equal(getattr(mine.cell, field), getattr(expected.cell, field))
        for field in ("mass", "cost", "certified", "required_radius_m", "known_radius_m"):
            assert getattr(mine.cell, field) == getattr(expected.cell, field), field
        tiles = mine.tiles


def test_never_seen_is_stale_and_listens_everywhere():
    agent = swarm_agent(9)  # robot 9 is not in the frames
    agent.frame(POSITIONS)
    decision = agent.decide()
    assert decision.stale and decision.position_m is None and decision.tiles is None
    assert decision.controls == (0.0, 0.0)


def test_stale_pose_commands_zero_and_listens_everywhere():
    agent = swarm_agent(0)
    agent.frame(POSITIONS, now_s=10.0)
    assert agent.decide(now_s=10.0 + 0.4).controls != (0.0, 0.0)
    late = agent.decide(now_s=10.0 + 0.6)
    assert late.stale and late.controls == (0.0, 0.0) and late.tiles is None
    np.testing.assert_allclose(late.position_m, POSITIONS[0])


def test_time_scale_converts_the_pose_timeout():
    agent = swarm_agent(0, time_scale=4.0)  # 0.5 sim s = 0.125 agent s
    agent.frame(POSITIONS, now_s=0.0)
    assert not agent.decide(now_s=0.1).stale
    decision = agent.decide(now_s=0.2)
    assert decision.stale and decision.pose_age_s == pytest.approx(0.8)


def test_failed_neighbour_is_dropped_from_the_cell():
    agent = swarm_agent(0)
    agent.frame(POSITIONS)
    before = agent.decide()
    assert 1 in before.cell.neighbours
    agent.book.set_alive(1, False)
    after = agent.decide()
    assert 1 not in after.cell.neighbours
    config = agent.config
    survivors = np.delete(POSITIONS, 1, axis=0)
    expected = partition(config.sensor, config.region, survivors, config.density)
    np.testing.assert_allclose(after.cell.centroid_m, expected.centroids[0], atol=1e-9)
    assert after.cell.mass > before.cell.mass


def test_pose_of_a_robot_without_token_is_ignored():
    agent = Agent(make_config())
    agent.alive(0, 2, 3, 4, 5)  # robot 1 has a body but no controller
    agent.frame(POSITIONS)
    view = agent.book.view()
    assert 1 not in view.ids.tolist()
    assert agent.drops.total == 0


def test_a_missed_detection_keeps_the_neighbour_for_max_frame_lag_frames():
    agent = swarm_agent(0, max_frame_lag=2)
    agent.frame(POSITIONS)
    full = agent.decide().cell
    others = [0, 2, 3, 4, 5]  # the camera misses robot 1
    for _ in range(2):
        agent.frame(POSITIONS[others], ids=others)
        assert 1 in agent.book.view().ids.tolist()
        np.testing.assert_allclose(agent.decide().cell.centroid_m, full.centroid_m)
    agent.frame(POSITIONS[others], ids=others)
    assert 1 not in agent.book.view().ids.tolist()
    assert 1 not in agent.decide().cell.neighbours


def test_radius_widens_until_certified():
    agent = swarm_agent(MIDDLE, WIDE_POSITIONS, initial_radius_m=3.0, **WIDE)
    own = WIDE_POSITIONS[MIDDLE]
    agent.frame(WIDE_POSITIONS, tiles=tiles_within(own, 3.0, agent.grid))
    first = agent.decide()
    assert not first.certified and first.controls == (0.0, 0.0)
    assert first.cell.known_radius_m < first.cell.required_radius_m
    assert first.radius_m == pytest.approx(first.cell.required_radius_m * 1.1)
    assert first.tiles == frozenset(tiles_within(own, first.radius_m, agent.grid))
    decision, frames = first, 1
    while not decision.certified:
        assert frames < 4, "the radius should settle within a few frames"
        agent.frame(WIDE_POSITIONS, tiles=sorted(decision.tiles))
        decision, frames = agent.decide(), frames + 1
    assert decision.controls != (0.0, 0.0)
    assert decision.cell.known_radius_m >= decision.cell.required_radius_m
    config = agent.config
    expected = partition(config.sensor, config.region, WIDE_POSITIONS, config.density)
    np.testing.assert_allclose(decision.cell.centroid_m, expected.centroids[MIDDLE], atol=1e-9)
    assert len(decision.tiles) < agent.grid.nx * agent.grid.ny / 2


def test_radius_shrinks_with_hysteresis():
    agent = swarm_agent(MIDDLE, WIDE_POSITIONS, initial_radius_m=100.0, **WIDE)
    agent.frame(WIDE_POSITIONS)
    decision = agent.decide()
    assert decision.certified
    assert decision.radius_m == pytest.approx(decision.cell.required_radius_m * 1.1)
    assert len(decision.tiles) < agent.grid.nx * agent.grid.ny / 2
    # A need somewhat smaller (the neighbours came closer) does not shrink it again.
    moved = WIDE_POSITIONS.copy()
    for robot in decision.cell.neighbours:
        moved[robot] -= 0.2 * (moved[robot] - moved[MIDDLE])
    agent.frame(moved, tiles=sorted(decision.tiles))
    again = agent.decide()
    assert again.certified
    assert again.cell.required_radius_m > decision.cell.required_radius_m / 2
    assert again.cell.required_radius_m != decision.cell.required_radius_m
    assert again.radius_m == decision.radius_m


def test_listen_all_tiles_keeps_every_tile_and_the_same_cell():
    scoped = swarm_agent(MIDDLE, WIDE_POSITIONS, **WIDE)
    unscoped = swarm_agent(MIDDLE, WIDE_POSITIONS, listen_all_tiles=True, **WIDE)
    for _ in range(2):  # the scoped one widens its radius after the first frame
        scoped.frame(WIDE_POSITIONS)
        unscoped.frame(WIDE_POSITIONS)
        mine, everyone = scoped.decide(), unscoped.decide()
    assert everyone.tiles is None and everyone.certified and not everyone.stale
    assert mine.certified and len(mine.tiles) < scoped.grid.nx * scoped.grid.ny / 2
    np.testing.assert_allclose(everyone.cell.centroid_m, mine.cell.centroid_m, atol=1e-12)
    assert everyone.controls == pytest.approx(mine.controls, abs=1e-12)


def test_tiles_do_not_flap_while_the_position_wobbles():
    agent = swarm_agent(MIDDLE, WIDE_POSITIONS, initial_radius_m=100.0, **WIDE)
    agent.frame(WIDE_POSITIONS)
    tiles = agent.decide().tiles
    wobble = WIDE_POSITIONS.copy()
    for step in range(6):
        wobble[MIDDLE] = WIDE_POSITIONS[MIDDLE] + [0.08 * (-1) ** step, 0.0]
        agent.frame(wobble)
        decision = agent.decide()
        assert decision.tiles >= tiles  # nothing dropped, at most added
        tiles = decision.tiles
    far = WIDE_POSITIONS.copy()
    far[MIDDLE] += [1.2, 0.0]
    agent.frame(far)
    assert not agent.decide().tiles >= tiles


def test_old_tiles_do_not_count_as_known():
    agent = swarm_agent(0, max_frame_lag=1, initial_radius_m=100.0)
    agent.frame(POSITIONS)
    far_tiles = [t for t in agent.grid.all_tiles() if t != (0, 0)]
    agent.seq += 1  # frames 1 lost; frame 2 only reaches the own tile
    agent.frame(POSITIONS, tiles=[(0, 0)])
    view = agent.book.view()
    assert view.fresh_tiles == frozenset({(0, 0)})
    assert not set(far_tiles) & view.fresh_tiles
    assert not agent.decide().certified


def test_converged_hysteresis():
    # A lone robot's cell is all of Q whatever its position: the centroid stays put.
    agent = swarm_agent(0, POSITIONS[:1], converge_threshold_m=0.05, converge_release_factor=2.0)
    centroid = agent.config.region.centroid
    for offset_m, converged in [
        (0.2, False),
        (0.04, True),
        (0.09, True),
        (0.11, False),
        (0.06, False),
        (0.05, True),
    ]:
        agent.frame([centroid + [offset_m, 0.0]])
        decision = agent.decide()
        assert decision.converged == converged, offset_m
        assert (decision.controls == (0.0, 0.0)) == converged


def test_speed_limit_keeps_the_direction():
    agent = swarm_agent(0, max_speed_m_s=0.01, initial_radius_m=100.0)
    agent.frame(POSITIONS)
    decision = agent.decide()
    direction = decision.cell.centroid_m - POSITIONS[0]
    assert np.hypot(*decision.controls) == pytest.approx(0.01)
    np.testing.assert_allclose(
        np.array(decision.controls) / 0.01, direction / np.linalg.norm(direction), atol=1e-12
    )


@pytest.mark.parametrize("heading, forward", [(None, True), ("away", False)])
def test_unicycle_drives_toward_the_centroid(heading, forward):
    law = {"kind": "unicycle", "k_v": 0.5, "k_omega": 0.5}
    agent = swarm_agent(0, law=law, initial_radius_m=100.0)
    agent.frame(POSITIONS)
    centroid = agent.decide().cell.centroid_m
    toward = math.atan2(*(centroid - POSITIONS[0])[::-1])
    # Facing 0.3 rad to the right of the centroid (or of its opposite): turn left.
    theta = toward - 0.3 + (0.0 if heading is None else math.pi)
    headings = np.zeros(len(POSITIONS))
    headings[0] = theta
    agent.frame(POSITIONS, headings)
    v, omega = agent.decide().controls
    assert (v > 0) == forward and v != 0
    assert omega > 0
    # One small step of eq. 23 gets closer to C.
    dt = 0.05
    step = POSITIONS[0] + dt * v * np.array([math.cos(theta), math.sin(theta)])
    assert np.linalg.norm(step - centroid) < np.linalg.norm(POSITIONS[0] - centroid)


def test_unicycle_turn_rate_limit():
    law = {"kind": "unicycle", "k_v": 0.5, "k_omega": 5.0}
    agent = swarm_agent(
        0, law=law, max_turn_rate_rad_s=0.2, max_speed_m_s=0.01, initial_radius_m=100.0
    )
    headings = np.zeros(len(POSITIONS))
    headings[0] = 2.0
    agent.frame(POSITIONS, headings)
    v, omega = agent.decide().controls
    assert abs(omega) == pytest.approx(0.2) and abs(v) <= 0.01


HETERO = [
    Sensor(3.0, 1.0, 1.0, -math.pi / 2),
    Sensor(2.0, 1.0, 1.0, 0.4),
    Sensor(1.5, 0.8, 1.0, 1.1),
    Sensor(2.5, 1.2, 1.0, -0.3),
    Sensor(1.0, 1.0, 1.0, 0.0),
    Sensor(2.0, 0.7, 1.0, 2.0),
]
FLOOR = metric_floor(HETERO)
GENERAL = {"cells": "general", "metric_floor": FLOOR, "cell_resolution_m": 0.02}
TURRET = dict(GENERAL, mount={"kind": "turret", "max_rate_rad_s": 0.5})


def sensor_book(robot, sensors=HETERO, robots=None, consensus=None):
    book = SensorBook(robot)
    for other in range(len(sensors)) if robots is None else robots:
        s = sensors[other]
        book.add(
            SensorState(
                robot=other,
                seq=0,
                stamp_s=0.0,
                a=s.a,
                b=s.b,
                c=s.c,
                theta_rad=s.theta,
                mount="turret",
                consensus=None if consensus is None else consensus[other],
            )
        )
    return book


def general_agent(robot, **overrides):
    s = HETERO[robot]
    settings = {
        **GENERAL,
        "initial_radius_m": 100.0,
        "sensor": {"a": s.a, "b": s.b, "c": s.c, "theta": s.theta},
        **overrides,
    }
    return swarm_agent(robot, **settings)


def test_general_cells_equal_the_centralized_general_partition():
    expected = general_partition(
        HETERO, make_config().region, POSITIONS, make_config().density, 0.02
    )
    for robot in range(len(POSITIONS)):
        agent = general_agent(robot)
        agent.frame(POSITIONS)
        decision = agent.core.decide(agent.book.view(), 0.0, sensor_book(robot))
        assert decision.certified and decision.tiles is not None
        np.testing.assert_allclose(decision.cell.centroid_m, expected.centroids[robot], atol=1e-12)
        assert decision.cell.cost == pytest.approx(expected.cost[robot], rel=1e-12)
        assert decision.cell.cost_error == expected.cells[robot].cost_error
        np.testing.assert_allclose(
            decision.controls, -0.8 * (POSITIONS[robot] - expected.centroids[robot]), atol=1e-12
        )


def test_a_known_robot_without_its_sensor_voids_the_certificate():
    agent = general_agent(0)
    agent.frame(POSITIONS)
    decision = agent.core.decide(agent.book.view(), 0.0, sensor_book(0, robots=[2, 3, 4, 5]))
    assert not decision.certified and decision.controls == (0.0, 0.0)


def test_general_cells_wait_for_the_tiles_they_need():
    agent = general_agent(0, initial_radius_m=0.5)
    agent.frame(POSITIONS, tiles=[(0, 0)])
    decision = agent.core.decide(agent.book.view(), 0.0, sensor_book(0))
    assert not decision.certified and decision.controls == (0.0, 0.0)


def test_discrete_orientation_law_turns_toward_theta_star_at_the_rate_limit():
    agent = general_agent(0, **TURRET, orientation="optimise")
    agent.frame(POSITIONS)
    book = sensor_book(0)
    first = agent.core.decide(agent.book.view(), 0.0, book)
    assert first.sensor.theta == HETERO[0].theta  # no time has passed yet
    target = optimal_orientation(first.sensor, first.cell.second)
    second = agent.core.decide(agent.book.view(), 0.05, book)  # one period at 20 Hz
    step = second.sensor.theta - first.sensor.theta
    assert abs(step) == pytest.approx(
        min(0.5 * 0.05, abs(axis_difference(target, first.sensor.theta)))
    )
    assert np.sign(step) == np.sign(axis_difference(target, first.sensor.theta))
    assert not second.converged  # still turning


def test_an_optimising_agent_holds_an_orientation_within_the_settled_band():
    book = sensor_book(0)

    def start(theta):
        """An agent pointed at ``theta`` after its first tick, and its gap to theta*."""
        sensor = HETERO[0]
        agent = general_agent(
            0,
            **TURRET,
            orientation="optimise",
            sensor={"a": sensor.a, "b": sensor.b, "c": sensor.c, "theta": theta},
        )
        agent.frame(POSITIONS)
        first = agent.core.decide(agent.book.view(), 0.0, book)
        target = optimal_orientation(first.sensor, first.cell.second)
        return agent, first, axis_difference(target, first.sensor.theta)

    theta = HETERO[0].theta
    for _ in range(50):  # theta* depends on theta through the cell: its fixed point
        _, _, gap = start(theta)
        theta += gap
    assert abs(gap) < 1e-6
    held = set()
    for offset in (0.2 * ORIENTATION_SETTLED_RAD, 5 * ORIENTATION_SETTLED_RAD):
        agent, first, gap = start(theta + offset)
        decision = agent.core.decide(agent.book.view(), 0.05, book)
        settled = abs(gap) <= ORIENTATION_SETTLED_RAD
        assert (decision.sensor.theta == first.sensor.theta) is settled
        assert decision.sensor.theta == pytest.approx(first.sensor.theta + (0 if settled else gap))
        held.add(settled)
    assert held == {True, False}


def test_gradient_orientation_law_steps_down_dh_dtheta():
    agent = general_agent(
        0, **TURRET, orientation="optimise", orientation_law="gradient", gain_theta_1_s=0.01
    )
    agent.frame(POSITIONS)
    book = sensor_book(0)
    first = agent.core.decide(agent.book.view(), 0.0, book)
    second = agent.core.decide(agent.book.view(), 0.05, book)
    gradient = orientation_gradient(first.sensor, first.cell.second)
    expected = -0.05 * 0.01 * gradient
    assert second.sensor.theta - first.sensor.theta == pytest.approx(
        max(min(expected, 0.025), -0.025), rel=1e-12
    )


def test_consensus_averages_the_neighbours_doubled_angles():
    states = [consensus_state(s.theta) for s in HETERO]
    agent = general_agent(0, **TURRET, orientation="consensus")
    agent.frame(POSITIONS)
    book = sensor_book(0, consensus=states)
    agent.core.decide(agent.book.view(), 0.0, book)
    decision = agent.core.decide(agent.book.view(), 0.05, book)
    neighbours = decision.cell.neighbours.tolist()
    assert neighbours
    # Two updates: s <- mean(s, s_j), then again with the same neighbour states.
    once = np.mean([states[0], *[states[j] for j in neighbours]], axis=0)
    np.testing.assert_allclose(
        decision.consensus, np.mean([once, *[states[j] for j in neighbours]], axis=0)
    )


def test_a_body_mount_points_with_the_heading():
    agent = general_agent(0, mount={"kind": "body", "offset_rad": 0.25})
    agent.frame(POSITIONS, headings=np.full(len(POSITIONS), 1.0))
    decision = agent.core.decide(agent.book.view(), 0.0, sensor_book(0))
    assert decision.sensor.theta == pytest.approx(1.25)


def test_book_drops_duplicates_old_frames_out_of_region_and_mismatched_tiles():
    agent = swarm_agent(0)
    frame = PoseFrame(
        stamp_s=0.0, seq=5, tile=(0, 0), ids=[0], x_m=[0.5], y_m=[0.5], theta_rad=[0.0]
    )
    agent.book.add((0, 0), frame, 0.0)
    agent.book.add((0, 0), frame, 0.0)
    older = PoseFrame(stamp_s=0.0, seq=4, tile=(0, 0), ids=[], x_m=[], y_m=[], theta_rad=[])
    agent.book.add((0, 0), older, 0.0)
    agent.book.add((1, 0), older, 0.0)
    outside = PoseFrame(
        stamp_s=0.1,
        seq=6,
        tile=(0, 0),
        ids=[0, 1],
        x_m=[0.5, -3.0],
        y_m=[0.6, 0.5],
        theta_rad=[0.0, 0.0],
    )
    agent.book.add((0, 0), outside, 0.0)
    beyond = PoseFrame(stamp_s=0.1, seq=6, tile=(9, 9), ids=[], x_m=[], y_m=[], theta_rad=[])
    agent.book.add((9, 9), beyond, 0.0)
    assert agent.drops.snapshot() == {
        "duplicate": 1,
        "out_of_order": 1,
        "tile_mismatch": 1,
        "out_of_region": 1,
        "tile_outside_grid": 1,
    }
    view = agent.book.view()
    np.testing.assert_allclose(view.own.xy_m, [0.5, 0.6])
    assert view.own.seq == 6 and view.ids.tolist() == []


def test_pose_just_outside_the_region_is_projected_in():
    agent = swarm_agent(0, region_tolerance_m=0.05)
    frame = PoseFrame(
        stamp_s=0.0, seq=0, tile=(0, 0), ids=[0], x_m=[-0.02], y_m=[0.5], theta_rad=[0.0]
    )
    agent.book.add((0, 0), frame, 0.0)
    np.testing.assert_allclose(agent.book.view().own.xy_m, [0.0, 0.5])
    assert agent.drops.total == 0


def test_a_restarted_stream_is_taken_after_the_pose_timeout():
    agent = swarm_agent(0)
    agent.seq = 100
    agent.frame(POSITIONS, now_s=1.0)
    agent.seq = 0  # the world restarted: frame numbers begin again
    agent.frame(POSITIONS, now_s=1.1)
    assert agent.drops.snapshot() == {"out_of_order": agent.grid.nx * agent.grid.ny}
    agent.seq = 1
    moved = POSITIONS + [0.1, 0.1]
    agent.frame(moved, now_s=2.0)
    view = agent.book.view()
    assert view.own.seq == 1
    np.testing.assert_allclose(view.own.xy_m, moved[0])
    assert agent.decide(now_s=2.0).certified
