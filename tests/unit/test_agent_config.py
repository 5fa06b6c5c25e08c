"""The agent config file: defaults, modes, and errors that name the field."""

from __future__ import annotations

import json
import math

import pytest

from agents.config import load_agent_config, parse_agent_config
from anicov.fields import InputError
from anicov.geometry import GaussianMixture, Sensor

BASE = {
    "region": [[0, 0], [4, 0], [4, 3], [0, 3]],
    "density": {"kind": "uniform"},
    "sensor": {"a": 2, "b": 1, "c": 1, "theta": 0},
    "law": {"kind": "single_integrator", "k": 1.0},
    "tile_size_m": 0.5,
}


def parse(cli_robot=1, cli_swarm=None, **changes):
    """Parse BASE with ``changes`` (None removes a field) and the CLI's --id / --swarm."""
    data = dict(BASE)
    for key, value in changes.items():
        if value is None:
            data.pop(key, None)
        else:
            data[key] = value
    return parse_agent_config(data, robot=cli_robot, swarm=cli_swarm)


def test_defaults():
    config = parse()
    assert (config.robot, config.swarm) == (1, "default")
    assert config.sensor == Sensor(2, 1, 1, 0) and not config.general
    assert (config.control_rate_hz, config.status_rate_hz) == (20.0, 5.0)
    assert parse(control_rate_hz=2.0).status_rate_hz == 2.0  # never above the control rate
    assert config.pose_queue_frames == 1
    assert config.initial_radius_m == 0.5
    assert config.max_speed_m_s == math.inf and config.max_turn_rate_rad_s == math.inf
    assert config.converge_threshold_m == 0.0 and config.time_scale == 1.0
    assert config.region_tolerance_m == pytest.approx(0.05)
    assert config.cell_resolution_m == pytest.approx(4 / 128)
    assert config.metric_floor == pytest.approx(0.25)  # own (c / max(a, b))^2
    assert (config.orientation.mode, config.mount.kind) == ("fixed", "world")
    assert not config.listen_all_tiles


def test_full_file_round_trip(tmp_path):
    data = dict(
        BASE,
        robot=3,
        swarm="run-1",
        density={
            "kind": "gaussian_mixture",
            "base": 0.1,
            "components": [{"weight": 1, "mean": [1, 1], "cov": [[0.2, 0], [0, 0.2]]}],
        },
        law={"kind": "unicycle", "k_v": 1.7, "k_omega": 0.5},
        control_rate_hz=30,
        status_rate_hz=10,
        pose_timeout_s=0.3,
        converge_threshold_m=0.02,
        converge_release_factor=3,
        max_speed_m_s=0.3,
        max_turn_rate_rad_s=None,
        initial_radius_m=1.5,
        radius_margin=0.2,
        radius_shrink_factor=3,
        region_tolerance_m=0.01,
        max_frame_lag=1,
        time_scale=2.0,
        listen_all_tiles=True,
    )
    path = tmp_path / "agent.json"
    path.write_text(json.dumps(data))
    config = load_agent_config(path, robot=3, swarm="run-1")
    assert isinstance(config.density, GaussianMixture)
    assert (config.law.kind, config.law.k_v, config.law.k_omega) == ("unicycle", 1.7, 0.5)
    assert config.max_speed_m_s == 0.3 and config.max_turn_rate_rad_s == math.inf
    assert (config.status_rate_hz, config.max_frame_lag, config.time_scale) == (10, 1, 2.0)
    assert config.listen_all_tiles
    assert load_agent_config(path).robot == 3


def test_general_cells_and_orientation_control():
    config = parse(
        cells="general",
        metric_floor=0.1,
        mount={"kind": "turret", "max_rate_rad_s": 0.5},
        orientation="optimise",
    )
    assert config.general and config.metric_floor == 0.1
    assert (config.orientation.mode, config.orientation.law) == ("optimise", "discrete")
    assert (config.mount.kind, config.mount.max_rate_rad_s) == ("turret", 0.5)
    gradient = parse(
        cells="general",
        mount={"kind": "turret"},
        orientation="optimise",
        orientation_law="gradient",
        gain_theta_1_s=2.0,
    )
    assert gradient.orientation.gain_theta_1_s == 2.0
    body = parse(cells="general", mount={"kind": "body", "offset_rad": 0.3})
    assert body.mount.offset_rad == 0.3 and body.orientation.mode == "fixed"


@pytest.mark.parametrize(
    "changes, field",
    [
        ({"law": {"kind": "single_integrator"}}, "law.k: required"),
        (
            {"law": {"kind": "unicycle", "k_v": 1, "k_omega": -1}},
            "law.k_omega: expected a number > 0",
        ),
        ({"law": {"kind": "pid", "k": 1}}, "law.kind: expected one of"),
        ({"law": {"kind": "unicycle", "k": 1, "k_v": 1, "k_omega": 1}}, "law.k: unknown field"),
        ({"tile_size_m": None}, "tile_size_m: required field is missing"),
        ({"tile_size_m": 0}, "tile_size_m: expected a number > 0"),
        ({"control_rate_hz": "fast"}, "control_rate_hz: expected a number"),
        ({"speed": 1}, "speed: unknown field"),
        ({"region": [[0, 0], [1, 1]]}, "region: expected a list of at least 3"),
        (
            {"region": [[0, 0], [2, 0], [1, 0.5], [2, 2], [0, 2]]},
            "region: the polygon is not convex",
        ),
        (
            {
                "density": {
                    "kind": "gaussian_mixture",
                    "base": 0,
                    "components": [{"weight": 1, "mean": [0, 0], "cov": [[1, 0], [0, -1]]}],
                }
            },
            "density.components[0].cov: expected a positive definite",
        ),
        ({"sensor": {"a": 2, "b": 0}}, "sensor.b: expected a number > 0"),
        ({"sensors": {"4": {"a": 1}}}, "sensors: unknown field"),
        ({"cells": "curved"}, "cells: expected one of 'exact', 'general'"),
        ({"cells": "general", "metric_floor": 0.5}, "metric_floor: expected at most"),
        ({"orientation": "optimise"}, "orientation: 'optimise' needs cells = 'general'"),
        (
            {"cells": "general", "orientation": "consensus"},
            "orientation: 'consensus' needs mount.kind = 'turret'",
        ),
        (
            {"cells": "general", "mount": {"kind": "body"}, "orientation": "optimise"},
            "orientation: 'optimise' needs mount.kind = 'turret', got 'body'",
        ),
        ({"mount": {"kind": "gimbal"}}, "mount.kind: expected one of"),
        ({"mount": {"max_rate_rad_s": 0}}, "mount.max_rate_rad_s: expected a number > 0"),
        ({"mount": {"speed": 1}}, "mount.speed: unknown field"),
        ({"orientation_law": "gradient"}, "orientation_law: only used with orientation"),
        (
            {
                "cells": "general",
                "mount": {"kind": "turret"},
                "orientation": "optimise",
                "orientation_law": "gradient",
            },
            "gain_theta_1_s: required with orientation_law",
        ),
        ({"gain_theta_1_s": 1}, "gain_theta_1_s: only used with orientation_law"),
        ({"converge_release_factor": 0.5}, "converge_release_factor: expected a number >= 1"),
        ({"max_speed_m_s": -1}, "max_speed_m_s: expected a number > 0"),
        ({"max_frame_lag": 1.5}, "max_frame_lag: expected an integer"),
        ({"pose_queue_frames": 0}, "pose_queue_frames: expected an integer >= 1"),
        ({"listen_all_tiles": "yes"}, "listen_all_tiles: expected true or false"),
        ({"robot": 2}, "robot: the file says 2 but --id says 1"),
        ({"swarm": "a/b"}, "swarm: expected 1-64 characters"),
    ],
)
def test_errors_name_the_field(changes, field):
    with pytest.raises(InputError, match="^" + field.replace("[", r"\[").replace("(", r"\(")):
        parse(**changes)


def test_robot_and_swarm_from_either_side():
    with pytest.raises(InputError, match="^robot: required field is missing"):
        parse(cli_robot=None)
    assert parse_agent_config(dict(BASE, robot=4)).robot == 4
    assert parse(cli_swarm="s1").swarm == "s1"
    assert parse_agent_config(dict(BASE, swarm="s2"), robot=0).swarm == "s2"
    with pytest.raises(InputError, match="^swarm: the file says 's2' but --swarm says 's1'"):
        parse_agent_config(dict(BASE, swarm="s2"), robot=0, swarm="s1")
    with pytest.raises(InputError, match="^--id: expected an integer >= 0"):
        parse(cli_robot=-1)


def test_unreadable_and_invalid_files(tmp_path):
    with pytest.raises(InputError, match="^agent-config: cannot read"):
        load_agent_config(tmp_path / "missing.json", robot=0)
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(InputError, match="^agent-config: not valid JSON"):
        load_agent_config(bad, robot=0)
    bad.write_text("[1, 2]")
    with pytest.raises(InputError, match="expected a table/object"):
        load_agent_config(bad, robot=0)
