"""The scenario schema: shipped scenarios, field-naming errors, and per-process configs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.config import parse_agent_config
from anicov.fields import InputError
from deploy import process_configs
from deploy.scenario import load_scenario, parse_scenario, scenario_names, scenario_path
from sim_world.config import world_config_from_dict
from tracker.config import tracker_config_from_dict

SHIPPED = ("paper-5.1", "paper-5.2", "experiment-6.2", "experiment-6.3")

MINIMAL = """
region = [[0, 0], [4, 0], [4, 3], [0, 3]]
sensor = { a = 2.0, b = 1.0 }
[robots]
poses = [[1.0, 1.0], [3.0, 2.0, 0.5]]
[agent]
gain_1_s = 1.0
"""


def with_lines(*lines: str) -> str:
    """MINIMAL with ``lines`` appended (later tables may extend or repeat earlier ones)."""
    return MINIMAL + "\n".join(lines) + "\n"


def test_the_shipped_scenarios_are_the_paper_set_ups():
    assert set(SHIPPED) <= set(scenario_names())
    s51, s52 = load_scenario("paper-5.1"), load_scenario("paper-5.2")
    assert (s51.n, s51.region.area, s51.shared_sensor.a, s51.shared_sensor.b) == (4, 20.0, 3, 1)
    assert s51.shared_sensor.theta == pytest.approx(-math.pi / 2)
    assert not s51.camera.noise and s51.dynamics.model == "single_integrator"
    assert np.all(s51.robots.xy_m < 1.0)  # bottom-left corner
    assert s52.n == 60 and s52.region.area == 100.0
    assert s52.shared_sensor.theta == pytest.approx(-math.pi / 6)
    assert np.all((s52.robots.xy_m >= 3.25) & (s52.robots.xy_m <= 6.75))  # middle square
    for name in ("experiment-6.2", "experiment-6.3"):
        s = load_scenario(name)
        assert s.n == 3 and s.dynamics.model == "unicycle"
        assert (s.camera.width_px, s.camera.height_px, s.camera.frame_rate_hz) == (470, 570, 30)
        # k_v = 0.006 (m/s)/px at 3.5 mm/px
        assert s.agent.gain_v_1_s == pytest.approx(0.006 / 0.0035, rel=1e-3)
    (event,) = load_scenario("experiment-6.3").events
    assert (event.action, event.at_converged, event.robot) == ("kill", True, "bottom")


def test_random_starts_are_seeded_separated_and_inside_the_box():
    text = with_lines("").replace(
        "poses = [[1.0, 1.0], [3.0, 2.0, 0.5]]", "n = 20\nseed = 7\nbox_m = [[1, 1], [3, 2]]"
    )
    first, again = parse_scenario(text), parse_scenario(text)
    assert first.robots.poses == again.robots.poses
    other = parse_scenario(text.replace("seed = 7", "seed = 8"))
    assert other.robots.poses != first.robots.poses
    xy = first.robots.xy_m
    assert np.all((xy >= 1) & (xy <= [3, 2]))
    gaps = np.linalg.norm(xy[:, None] - xy[None], axis=-1)[np.triu_indices(20, 1)]
    assert gaps.min() >= 2 * first.dynamics.radius_m


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("colour = 'red'\n" + MINIMAL, "colour: unknown field"),
        (with_lines("[agent]", "gain_1_s = 1.0", "gain = 2"), "toml"),
        (
            MINIMAL.replace("gain_1_s = 1.0", "gain_1_s = -1.0"),
            "agent.gain_1_s: expected a finite number > 0, got -1.0",
        ),
        (MINIMAL.replace("gain_1_s = 1.0", "gain_1_s = 'fast'"), "agent.gain_1_s: expected"),
        (MINIMAL.replace("gain_1_s = 1.0", ""), "agent.gain_1_s: required field is missing"),
        (
            MINIMAL.replace("gain_1_s = 1.0", "gain_1_s = 1.0\ngain_v_1_s = 1.0"),
            "agent.gain_v_1_s: only for law 'unicycle'",
        ),
        (
            MINIMAL.replace("gain_1_s", "law = 'single_integrator'\ngain_1_s")
            + "[dynamics]\nmodel = 'unicycle'\n",
            "agent.law: expected 'unicycle'",
        ),
        (with_lines("[dynamics]", "model = 'hovercraft'"), "dynamics.model: expected one of"),
        (
            MINIMAL.replace("[3.0, 2.0, 0.5]", "[5.0, 2.0]"),
            "robots.poses[1]: [5.0, 2.0] is outside",
        ),
        (MINIMAL.replace("[3.0, 2.0, 0.5]", "[1.05, 1.0]"), "robots 0 and 1 start"),
        (MINIMAL.replace("[3.0, 2.0, 0.5]", "[3.0]"), "robots.poses[1]: expected"),
        (MINIMAL.replace("sensor = { a = 2.0, b = 1.0 }", "sensor = { a = 2.0 }"), "sensor.b"),
        (MINIMAL.replace("[[0, 0], [4, 0], [4, 3], [0, 3]]", "[[0, 0], [4, 0]]"), "region"),
        (with_lines("[tracker]", "miss_probability = 1.5"), "tracker.miss_probability"),
        (with_lines("[run]", "time_scale = 0"), "run.time_scale: expected a finite number > 0"),
        (with_lines("[[events]]", "action = 'kill'", "robot = 0"), "give exactly one of at_s"),
        (
            with_lines(
                "[[events]]", "at_s = 1.0", "at = 'converged'", "action = 'kill'", "robot = 0"
            ),
            "give exactly one of at_s",
        ),
        (with_lines("[[events]]", "at_s = 1.0", "action = 'explode'"), "events[0].action"),
        (
            with_lines("[[events]]", "at_s = 1.0", "action = 'kill'", "robot = 2"),
            "events[0].robot: expected an integer >= 0 and <= 1, got 2",
        ),
        (
            with_lines("[[events]]", "at_s = 1.0", "action = 'kill'", "robot = 'middle'"),
            "events[0].robot",
        ),
        (
            with_lines("[[events]]", "at_s = 1.0", "action = 'restart'", "robot = 'bottom'"),
            "events[0].robot",
        ),
        (
            with_lines("[[events]]", "at_s = 1.0", "action = 'stop_tracker'", "robot = 0"),
            "events[0].robot: not used by action 'stop_tracker'",
        ),
        (
            with_lines(
                "[[events]]", "at_s = 1.0", "action = 'restart'", "robot = 0", "duration_s = 2.0"
            ),
            "events[0].duration_s: only for",
        ),
        (with_lines("[[events]]", "at = 'soon'", "action = 'start_tracker'"), "events[0].at"),
        (with_lines("[[events]]", "at_s = 1.0", "action = 'hang'"), "events[0].robot: required"),
        (
            with_lines(
                "[[events]]", "at_s = 1.0", "action = 'resume'", "robot = 0", "duration_s = 2.0"
            ),
            "events[0].duration_s: only for",
        ),
        (with_lines("[chaos]", "seed = 1"), "chaos.period_s: required"),
        (
            with_lines("[chaos]", "period_s = 10.0", "down_s = 10.0"),
            "chaos.down_s: expected a number < period_s",
        ),
        (
            with_lines("[chaos]", "period_s = 10.0", "faults = ['kill', 'explode']"),
            "chaos.faults: expected a non-empty list of distinct names",
        ),
        (with_lines("[chaos]", "period_s = 10.0", "faults = []"), "chaos.faults"),
        (
            with_lines(
                "[chaos]", "period_s = 10.0", "tracker_restarts = 1", "tracker_down_s = 6.0"
            ),
            "chaos.tracker_down_s: expected a number < period_s / 2",
        ),
        (with_lines("[chaos]", "period_s = 10.0", "every = 3"), "chaos.every: unknown field"),
        ("swarm = 'a/b'\n" + MINIMAL, "swarm: expected"),
        ("sensors = [{ a = 1.0, b = 1.0 }]\n" + MINIMAL, "sensors: give sensor"),
        ("region = [[0, 0], [1, 0], [1, 1]\n", "not valid TOML"),
    ],
)
def test_a_bad_field_is_an_error_that_names_it(text, message):
    with pytest.raises(InputError) as error:
        parse_scenario(text)
    assert message.lower() in str(error.value).lower()


def test_per_robot_sensors_need_one_per_robot():
    text = MINIMAL.replace(
        "sensor = { a = 2.0, b = 1.0 }",
        "sensors = [{ a = 2.0, b = 1.0 }, { a = 2.0, b = 1.0, theta = 1.0 }]",
    )
    scenario = parse_scenario(text)
    assert scenario.shared_sensor is None and scenario.sensors[1].theta == 1.0
    with pytest.raises(InputError, match="sensors: expected a list of 2 sensor tables"):
        parse_scenario(text.replace(", { a = 2.0, b = 1.0, theta = 1.0 }", ""))


def test_an_unknown_scenario_name_lists_the_shipped_ones():
    with pytest.raises(InputError, match="paper-5.1"):
        scenario_path("no-such-scenario")


@pytest.mark.parametrize("name", SHIPPED)
def test_process_configs_are_accepted_by_the_processes(name):
    scenario = load_scenario(name)
    world = world_config_from_dict(process_configs.world_config(scenario))
    tracker = tracker_config_from_dict(process_configs.tracker_config(scenario))
    agent = parse_agent_config(process_configs.agent_config(scenario, scenario.n - 1, "s"))
    assert world.model == scenario.dynamics.model and len(world.initial.ids) == scenario.n
    assert tracker.grid.tile_size_m == agent.tile_size_m
    assert agent.robot == scenario.n - 1 and agent.law.kind == scenario.agent.law
    assert tracker.camera.width_px == 470 and tracker.camera.height_px == 570
    if not scenario.camera.noise:
        assert tracker.camera.pixel_noise_std_px == 0.0


def test_agents_run_on_the_wall_clock_so_their_rates_follow_the_time_scale():
    fast = parse_scenario(with_lines("[run]", "time_scale = 4.0"))
    config = process_configs.agent_config(fast, 0, "s")
    assert config["control_rate_hz"] == 4 * fast.agent.control_rate_hz
    assert config["pose_timeout_s"] == fast.agent.pose_timeout_s / 4
    assert process_configs.world_config(fast)["time_scale"] == 4.0
    # unlimited speed in the scenario: never binding in the world, null for the agent
    assert config["max_speed_m_s"] is None
    world = process_configs.world_config(fast)
    assert world["max_speed_m_s"] >= fast.region.diameter * fast.world.physics_rate_hz
