"""The world's command table and its config file."""

import json

import numpy as np
import pytest

from anicov.fields import InputError
from anicov.wire import Command
from sim_world.commands import CommandTable
from sim_world.config import load_world_config, world_config_from_dict


def _cmd(robot, seq, vx=0.1, vy=0.0, law="single_integrator", sensor_theta_rad=None):
    common = dict(
        robot=robot, seq=seq, stamp_s=0.0, pose_stamp_s=0.0, sensor_theta_rad=sensor_theta_rad
    )
    if law == "unicycle":
        return Command(**common, law=law, v_m_s=vx, omega_rad_s=vy)
    return Command(**common, law=law, vx_m_s=vx, vy_m_s=vy)


def test_robots_without_a_command_are_halted():
    table = CommandTable([4, 7], "single_integrator", timeout_s=0.5)
    controls, halted = table.controls(0.0)
    np.testing.assert_array_equal(controls, np.zeros((2, 2)))
    np.testing.assert_array_equal(halted, [True, True])
    assert table.offer(_cmd(7, 0, 0.2, -0.1), now_s=1.0) is None
    controls, halted = table.controls(1.2)
    np.testing.assert_array_equal(controls, [[0.0, 0.0], [0.2, -0.1]])
    np.testing.assert_array_equal(halted, [True, False])


def test_a_command_older_than_the_timeout_halts_its_robot():
    table = CommandTable([0], "single_integrator", timeout_s=0.5)
    table.offer(_cmd(0, 0), now_s=1.0)
    assert not table.controls(1.5)[1][0]
    controls, halted = table.controls(1.51)
    assert halted[0] and np.all(controls == 0)


def test_newest_by_seq_wins_and_unknown_or_wrong_law_is_refused():
    table = CommandTable([0, 1], "single_integrator", timeout_s=0.5)
    assert table.offer(_cmd(0, 5, 0.3), now_s=1.0) is None
    assert table.offer(_cmd(0, 4, 0.9), now_s=1.1) == "out_of_order"
    assert table.offer(_cmd(0, 5, 0.9), now_s=1.1) == "out_of_order"  # duplicate
    assert table.controls(1.2)[0][0, 0] == 0.3
    assert table.offer(_cmd(0, 6, 0.4), now_s=1.2) is None
    assert table.controls(1.2)[0][0, 0] == 0.4
    assert table.offer(_cmd(9, 0), now_s=1.2) == "unknown_robot"
    assert table.offer(_cmd(1, 0, law="unicycle"), now_s=1.2) == "wrong_law"


def test_a_restarted_agent_counting_from_zero_is_accepted_once_the_old_command_expired():
    table = CommandTable([0], "unicycle", timeout_s=0.5)
    table.offer(_cmd(0, 100, 0.2, 0.1, law="unicycle"), now_s=1.0)
    assert table.offer(_cmd(0, 0, 0.3, 0.0, law="unicycle"), now_s=1.4) == "out_of_order"
    assert table.offer(_cmd(0, 0, 0.3, 0.0, law="unicycle"), now_s=1.6) is None
    np.testing.assert_array_equal(table.controls(1.6)[0], [[0.3, 0.0]])


GOOD = {
    "region": [[0, 0], [4, 0], [4, 3], [0, 3]],
    "model": "unicycle",
    "robots": [{"id": 2, "x_m": 1.0, "y_m": 1.0, "theta_rad": 7.0}, {"id": 5, "x_m": 3, "y_m": 2}],
    "physics_rate_hz": 200,
    "truth_rate_hz": 50,
}


def test_world_config_defaults_and_derived_values(tmp_path):
    path = tmp_path / "world.json"
    path.write_text(json.dumps(GOOD))
    config = load_world_config(path)
    np.testing.assert_array_equal(config.initial.ids, [2, 5])
    np.testing.assert_allclose(config.initial.xy_m, [[1.0, 1.0], [3.0, 2.0]])
    assert -np.pi < config.initial.theta_rad[0] <= np.pi  # wrapped
    assert config.dt_s == 0.005 and config.truth_every_steps == 4
    assert config.command_timeout_s == 0.5 and config.time_scale == 1.0
    assert config.limits.max_speed_m_s == 0.5 and config.region.area == 12.0
    # no mount: the sensor is fixed in the world frame at 0 (the paper's case)
    assert config.mounts.kinds.tolist() == ["world", "world"]
    np.testing.assert_array_equal(config.mounts.theta_rad, [0.0, 0.0])
    np.testing.assert_array_equal(config.mounts.offset_rad, [0.0, 0.0])
    assert config.limits.max_sensor_rate_rad_s == 1.0


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"model": "car"}, "world-config.model"),
        ({"region": [[0, 0], [1, 1]]}, "world-config.region"),
        ({"region": [[0, 0], [2, 0], [1, 0.1], [2, 2], [0, 2]]}, "world-config.region"),
        ({"robots": []}, "world-config.robots"),
        ({"robots": [{"id": 1, "x_m": 9.0, "y_m": 1.0}]}, "world-config.robots[0]"),
        ({"robots": [{"id": -1, "x_m": 1.0, "y_m": 1.0}]}, "world-config.robots[0].id"),
        ({"robots": [{"id": 1, "x_m": 1.0}]}, "world-config.robots[0].y_m"),
        (
            {"robots": [{"id": 1, "x_m": 1, "y_m": 1}, {"id": 1, "x_m": 2, "y_m": 2}]},
            "world-config.robots[1].id",
        ),
        ({"robots": [{"id": 1, "x_m": 1, "y_m": 1, "speed": 2}]}, "world-config.robots[0]"),
        ({"command_timeout_s": 0}, "world-config.command_timeout_s"),
        ({"time_scale": "fast"}, "world-config.time_scale"),
        ({"truth_rate_hz": 500}, "world-config.truth_rate_hz"),
        ({"max_sped_m_s": 1.0}, "max_sped_m_s"),
        ({"max_sensor_rate_rad_s": 0.0}, "world-config.max_sensor_rate_rad_s"),
        ({"max_sensor_rate_rad_s": "fast"}, "world-config.max_sensor_rate_rad_s"),
        ({"max_sensor_rate_rad_s": float("inf")}, "world-config.max_sensor_rate_rad_s"),
    ],
)
def test_world_config_errors_name_the_field(change, field):
    with pytest.raises(InputError, match=field.replace("[", r"\[").replace("]", r"\]")):
        world_config_from_dict({**GOOD, **change})


def test_world_config_file_errors(tmp_path):
    with pytest.raises(InputError, match="cannot read"):
        load_world_config(tmp_path / "missing.json")
    (tmp_path / "bad.json").write_text("{nope")
    with pytest.raises(InputError, match="not valid JSON"):
        load_world_config(tmp_path / "bad.json")
    missing = dict(GOOD)
    del missing["model"]
    with pytest.raises(InputError, match="world-config.model: required"):
        world_config_from_dict(missing)


def test_set_points_of_accepted_commands_are_kept_and_do_not_expire():
    table = CommandTable([4, 7], "single_integrator", timeout_s=0.5)
    assert np.isnan(table.set_points()).all()
    assert table.offer(_cmd(7, 0, sensor_theta_rad=1.25), now_s=1.0) is None
    np.testing.assert_array_equal(table.set_points(), [np.nan, 1.25])
    assert table.offer(_cmd(7, 0, sensor_theta_rad=-1.0), now_s=1.1) == "out_of_order"
    assert table.offer(_cmd(7, 1), now_s=1.1) is None  # no set point: the last one holds
    np.testing.assert_array_equal(table.set_points(), [np.nan, 1.25])
    assert table.controls(5.0)[1][1]  # the velocity expired, the set point did not
    np.testing.assert_array_equal(table.set_points(), [np.nan, 1.25])
    table.set_points()[1] = 0.0  # a copy
    assert table.set_points()[1] == 1.25
    unicycle = CommandTable([0], "unicycle", timeout_s=0.5)
    assert unicycle.offer(_cmd(0, 0, law="unicycle", sensor_theta_rad=0.5), now_s=0.0) is None
    np.testing.assert_array_equal(unicycle.set_points(), [0.5])


def test_world_config_mounts():
    robots = [
        {"id": 0, "x_m": 1, "y_m": 1, "mount": {"kind": "world", "theta_rad": 0.4}},
        {"id": 1, "x_m": 1, "y_m": 1, "mount": {"kind": "turret", "theta_rad": 7.0}},
        {
            "id": 2,
            "x_m": 1,
            "y_m": 1,
            "theta_rad": 3.0,
            "mount": {"kind": "body", "offset_rad": 1.0},
        },
        {"id": 3, "x_m": 1, "y_m": 1, "theta_rad": 0.5, "mount": {"kind": "body"}},
        {"id": 4, "x_m": 1, "y_m": 1, "mount": {"kind": "turret"}},
        {"id": 5, "x_m": 1, "y_m": 1, "mount": {"theta_rad": -0.3}},
        {"id": 6, "x_m": 1, "y_m": 1, "mount": {}},
    ]
    config = world_config_from_dict({**GOOD, "robots": robots, "max_sensor_rate_rad_s": 0.25})
    mounts = config.mounts
    assert mounts.kinds.tolist() == ["world", "turret", "body", "body", "turret", "world", "world"]
    np.testing.assert_allclose(
        mounts.theta_rad, [0.4, 7.0 - 2 * np.pi, 4.0 - 2 * np.pi, 0.5, 0.0, -0.3, 0.0]
    )
    np.testing.assert_array_equal(mounts.offset_rad, [0, 0, 1.0, 0, 0, 0, 0])
    np.testing.assert_array_equal(mounts.turret, [False, True, False, False, True, False, False])
    assert config.limits.max_sensor_rate_rad_s == 0.25


@pytest.mark.parametrize(
    ("mount", "field"),
    [
        (
            {"kind": "gimbal"},
            "world-config.robots[0].mount.kind: expected one of "
            "['world', 'turret', 'body'], got 'gimbal'",
        ),
        ({"kind": 2}, "world-config.robots[0].mount.kind: expected a string"),
        ({"kind": "turret", "theta_rad": "up"}, "world-config.robots[0].mount.theta_rad"),
        ({"kind": "world", "theta_rad": float("nan")}, "world-config.robots[0].mount.theta_rad"),
        ({"kind": "body", "offset_rad": None}, "world-config.robots[0].mount.offset_rad"),
        (
            {"kind": "turret", "offset_rad": 0.1},
            "world-config.robots[0].mount (kind 'turret'): unknown field(s) ['offset_rad']",
        ),
        (
            {"kind": "body", "theta_rad": 0.1},
            "world-config.robots[0].mount (kind 'body'): unknown field(s) ['theta_rad']",
        ),
        (
            {"kind": "world", "rate": 1},
            "world-config.robots[0].mount (kind 'world'): unknown field(s) ['rate']",
        ),
        ("turret", "world-config.robots[0].mount: expected a map"),
        (None, "world-config.robots[0].mount: expected a map"),
    ],
)
def test_world_config_mount_errors_name_the_field(mount, field):
    robots = [{"id": 1, "x_m": 1, "y_m": 1, "mount": mount}]
    with pytest.raises(InputError) as info:
        world_config_from_dict({**GOOD, "robots": robots})
    assert field in str(info.value)
