"""Scenarios with a moving density: the density process's config and the agents' fields."""

import pytest

from agents.config import parse_agent_config
from anicov.fields import InputError
from density.config import density_config_from_dict
from deploy import process_configs
from deploy.scenario import load_scenario, parse_scenario, scenario_path

SHIPPED = scenario_path("moving-target").read_text(encoding="utf-8")
STATIC = """
region = [[0, 0], [4, 0], [4, 3], [0, 3]]
sensor = { a = 2.0, b = 1.0 }
[robots]
poses = [[1.0, 1.0], [3.0, 2.0]]
[agent]
gain_1_s = 1.0
"""


def test_moving_target_is_ten_robots_tracking_a_gaussian_on_a_circle_with_tvd():
    scenario = load_scenario("moving-target")
    assert scenario.n == 10 and scenario.density_moves and scenario.agent.law == "tvd"
    sensor = scenario.shared_sensor
    assert sensor is not None and sensor.a != sensor.b and not scenario.general_cells
    (bump,) = scenario.density.bumps
    assert type(bump.path).__name__ == "Circle"


def test_the_agents_read_the_density_from_the_wire_and_the_process_publishes_it():
    scenario = load_scenario("moving-target")
    config = parse_agent_config(process_configs.agent_config(scenario, 3, "probe"))
    assert config.density_source == "wire" and config.density_timeout_s == 1.0
    assert config.law.tracking and config.law.model == "single_integrator"
    assert config.density.bumps[0].mean == scenario.density.at(0.0).bumps[0].mean
    density = density_config_from_dict(process_configs.density_config(scenario))
    assert density.publish_rate_hz == 10.0 and density.time_scale == 1.0
    for t_s in (0.0, 7.5):
        assert density.mixture.state(t_s).mixture.bumps[0].mean == pytest.approx(
            scenario.density.state(t_s).mixture.bumps[0].mean
        )


def test_the_agents_clock_follows_the_time_scale_and_a_static_density_stays_in_the_config():
    faster = parse_scenario(SHIPPED.replace("time_scale = 1.0", "time_scale = 4.0"))
    assert process_configs.agent_config(faster, 0, "probe")["density_timeout_s"] == 0.25
    assert process_configs.density_config(faster)["time_scale"] == 4.0
    static = process_configs.agent_config(parse_scenario(STATIC), 0, "probe")
    assert "density_source" not in static and "density_timeout_s" not in static


def test_tvd_on_a_unicycle_takes_the_unicycle_gains():
    text = STATIC.replace("gain_1_s = 1.0", 'law = "tvd"\ngain_v_1_s = 0.5\ngain_omega_1_s = 0.4')
    text += '[dynamics]\nmodel = "unicycle"\n'
    scenario = parse_scenario(text.replace("[agent]", "[agent]\nbuffered = false"))
    law = process_configs.agent_config(scenario, 0, "probe")["law"]
    assert law == {"kind": "tvd", "k_v": 0.5, "k_omega": 0.4, "model": "unicycle"}


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (SHIPPED.replace("buffered = false", "buffered = true"), "agent.buffered: expected false"),
        (
            SHIPPED.replace("sensor = { a = 2.0, b = 1.0, c = 1.0, theta = 0.5 }", "")
            + "\n[random_sensors]\na = [1.0, 2.0]\nb = [1.0, 1.5]\n",
            "agent.law: 'tvd' needs exact cells",
        ),
        (STATIC + "[density_process]\npublish_rate_hz = 5.0\n", "density_process: only with"),
        (SHIPPED.replace("publish_rate_hz = 10.0", "publish_rate_hz = 0"), "publish_rate_hz"),
        (SHIPPED.replace("[density_process]", "[density_process]\nrate = 1"), "rate"),
        (
            SHIPPED.replace('law = "tvd"', 'law = "unicycle"'),
            "agent.law: expected 'single_integrator' or 'tvd'",
        ),
    ],
)
def test_bad_moving_density_settings_are_refused(text, message):
    with pytest.raises(InputError) as info:
        parse_scenario(text)
    assert message in str(info.value)


def test_a_moving_density_needs_the_worlds_clock():
    text = (
        SHIPPED.replace("[world]\n", "[world]\nexternal = true\n")
        .replace("[agent]\n", '[agent]\nactuator = "ros2"\n')
        .replace("[tracker]\n", '[tracker]\nsource = "ros2"\n')
    )
    with pytest.raises(InputError) as info:
        parse_scenario(text)
    assert "needs the world's clock" in str(info.value)


def test_the_viewer_gets_the_density_at_the_start():
    scenario = load_scenario("moving-target")
    density = process_configs.view_config(scenario)["density"]
    assert density["components"][0]["mean"] == [8.0, 5.0] and "motion" not in str(density)
