"""Key expressions and spatial tiles of the wire contract."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from anicov.fields import InputError
from anicov.wire import (
    TileGrid,
    WireError,
    alive_key,
    alive_wildcard,
    cmd_key,
    cmd_wildcard,
    event_key,
    pose_key,
    pose_wildcard,
    robot_of_key,
    sensor_key,
    sensor_key_parts,
    sensor_tile_wildcard,
    sensor_wildcard,
    status_key,
    status_wildcard,
    tile_of_key,
    tiles_within,
    truth_key,
    validate_swarm,
    world_status_key,
)


def test_keys_are_scoped_by_swarm():
    assert truth_key("run-1") == "anicov/run-1/truth"
    assert pose_key("s", 2, 3) == "anicov/s/poses/2/3"
    assert pose_wildcard("s") == "anicov/s/poses/*/*"
    assert cmd_key("s", 7) == "anicov/s/cmd/7"
    assert cmd_wildcard("s") == "anicov/s/cmd/*"
    assert status_key("s", 7) == "anicov/s/status/7"
    assert status_wildcard("s") == "anicov/s/status/*"
    assert alive_key("s", 7) == "anicov/s/alive/7"
    assert alive_wildcard("s") == "anicov/s/alive/*"
    assert event_key("s") == "anicov/s/event"
    assert world_status_key("s") == "anicov/s/world/status"
    assert sensor_key("s", 2, 3, 7) == "anicov/s/sensor/2/3/7"
    assert sensor_tile_wildcard("s", 2, 3) == "anicov/s/sensor/2/3/*"
    assert sensor_wildcard("s") == "anicov/s/sensor/*/*/*"


@pytest.mark.parametrize("swarm", ["", "a/b", "a*", "$x", "a?", "a#", "a b", "x" * 65, None])
def test_bad_swarm_names_are_refused(swarm):
    with pytest.raises(ValueError, match="swarm"):
        validate_swarm(swarm)
    with pytest.raises(ValueError, match="swarm"):
        truth_key(swarm)


@pytest.mark.parametrize("robot", [-1, 1.0, True, "3", 2**31])
def test_bad_robot_ids_are_refused(robot):
    with pytest.raises(ValueError, match="robot"):
        cmd_key("s", robot)


def test_keys_parse_back():
    assert robot_of_key(cmd_key("s", 42), "s", "cmd") == 42
    assert tile_of_key(pose_key("s", 4, 0), "s") == (4, 0)
    for key in ["anicov/s/cmd/x", "anicov/t/cmd/1", "anicov/s/cmd/1/2", "anicov/s/status/1"]:
        with pytest.raises(WireError) as info:
            robot_of_key(key, "s", "cmd")
        assert info.value.kind == "bad_key"
    with pytest.raises(WireError):
        tile_of_key("anicov/s/poses/1/-2", "s")


def test_grid_covers_the_bounds_exactly():
    grid = TileGrid.from_bounds((0.0, 0.0, 5.0, 4.0), 1.0)
    assert (grid.nx, grid.ny) == (5, 4)
    assert TileGrid.from_bounds((0.0, 0.0, 5.01, 4.0), 1.0).nx == 6
    assert TileGrid.from_bounds((1.0, 1.0, 1.5, 1.2), 10.0).nx == 1
    assert len(grid.all_tiles()) == 20
    assert grid.tile_bounds(2, 1) == (2.0, 1.0, 3.0, 2.0)


def test_tile_of_is_relative_to_lower_left_and_clamped():
    grid = TileGrid.from_bounds((-2.0, 10.0, 2.0, 12.0), 0.5)
    assert grid.tile_of(-2.0, 10.0) == (0, 0)
    assert grid.tile_of(-1.49, 10.51) == (1, 1)
    assert grid.tile_of(2.0, 12.0) == (7, 3)  # the upper edge belongs to the last tile
    assert grid.tile_of(-100.0, 100.0) == (0, 3)
    np.testing.assert_array_equal(grid.tiles_of([[0.1, 11.0], [5.0, 9.0]]), [[4, 2], [7, 0]])


def test_grid_refuses_bad_parameters():
    with pytest.raises(InputError, match="tile_size_m"):
        TileGrid.from_bounds((0, 0, 1, 1), 0.0)
    with pytest.raises(InputError, match="4096"):
        TileGrid.from_bounds((0, 0, 100, 100), 1.0)
    with pytest.raises(InputError, match="nx"):
        TileGrid((0.0, 0.0), 1.0, 0, 1)


def test_tiles_within_small_and_infinite_radius():
    grid = TileGrid.from_bounds((0.0, 0.0, 4.0, 4.0), 1.0)
    assert tiles_within((1.5, 1.5), 0.0, grid) == [(1, 1)]
    assert tiles_within((1.5, 1.5), 0.6, grid) == [(1, 0), (0, 1), (1, 1), (2, 1), (1, 2)]
    assert tiles_within((1.0, 1.0), 0.1, grid) == [(0, 0), (1, 0), (0, 1), (1, 1)]
    # Robots measured outside the grid are published in the (clamped) edge tiles.
    assert tiles_within((-5.0, -5.0), 1.0, grid) == [(0, 0)]
    assert tiles_within((2.5, 9.0), 1.0, grid) == [(1, 3), (2, 3), (3, 3)]
    assert tiles_within((2.0, 2.0), math.inf, grid) == grid.all_tiles()
    with pytest.raises(ValueError, match="radius_m"):
        tiles_within((0.0, 0.0), -1.0, grid)


@settings(max_examples=200, deadline=None)
@given(
    st.floats(-3, 8),
    st.floats(-3, 8),
    st.floats(0, 6),
    st.floats(0.3, 2.0),
    st.lists(st.tuples(st.floats(0, 1), st.floats(0, 1)), min_size=1, max_size=20),
)
def test_tiles_within_is_exactly_the_tiles_of_points_in_the_disk(cx, cy, radius, size, samples):
    """A point of the disk is published in a returned tile, and every returned tile holds
    a point of the disk (its point nearest to the centre, edge tiles extended outwards)."""
    grid = TileGrid.from_bounds((0.0, 0.0, 5.0, 4.0), size)
    tiles = set(tiles_within((cx, cy), radius, grid))
    for r, a in samples:
        x = cx + radius * math.sqrt(r) * math.cos(2 * math.pi * a)
        y = cy + radius * math.sqrt(r) * math.sin(2 * math.pi * a)
        assert grid.tile_of(x, y) in tiles
    for tx, ty in tiles:
        xmin, ymin, xmax, ymax = grid.tile_bounds(tx, ty)
        xmin, ymin = (-math.inf if tx == 0 else xmin), (-math.inf if ty == 0 else ymin)
        xmax = math.inf if tx == grid.nx - 1 else xmax
        ymax = math.inf if ty == grid.ny - 1 else ymax
        nearest = (min(max(cx, xmin), xmax), min(max(cy, ymin), ymax))
        assert math.dist(nearest, (cx, cy)) <= radius + 1e-9


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(0, 2**31 - 1), st.integers(0, 2**31 - 1))
def test_sensor_keys_parse_back(tx, ty, robot):
    key = sensor_key("run.1", tx, ty, robot)
    assert sensor_key_parts(key, "run.1") == (tx, ty, robot)
    assert key.startswith(sensor_tile_wildcard("run.1", tx, ty)[:-1])


@pytest.mark.parametrize(
    "key",
    [
        "anicov/s/sensor/1/2",  # too few chunks
        "anicov/s/sensor/1/2/3/4",  # too many
        "anicov/t/sensor/1/2/3",  # another swarm
        "anicov/s/poses/1/2/3",  # another channel
        "anicov/s/sensor/-1/2/3",
        "anicov/s/sensor/1/x/3",
        "anicov/s/sensor/1/2/1.5",
        "anicov/s/sensor/1/2/*",
        "anicov/s/sensor/1/2/",
        "anicov/s/sensor/1/2/2147483648",  # robot over MAX_ROBOT_ID
        "anicov/s/sensor/2147483648/0/0",  # tile over MAX_TILE_INDEX
        "anicov/s/sensor/\u0661/0/0",  # a non-ASCII digit
        "sensor/1/2/3",
        "",
    ],
)
def test_bad_sensor_keys_are_refused(key):
    with pytest.raises(WireError) as info:
        sensor_key_parts(key, "s")
    assert info.value.kind == "bad_key"


@pytest.mark.parametrize(
    ("args", "field"),
    [((-1, 0, 0), "tx"), ((0, 1.0, 0), "ty"), ((0, 0, True), "robot"), ((0, 0, 2**31), "robot")],
)
def test_bad_sensor_key_parts_are_refused(args, field):
    with pytest.raises(ValueError, match=field):
        sensor_key("s", *args)
    if field != "robot":
        with pytest.raises(ValueError, match=field):
            sensor_tile_wildcard("s", *args[:2])


def test_claim_keys_carry_the_session_id_and_parse_back():
    from anicov.wire import claim_key, claim_wildcard, session_of_claim

    key = claim_key("s", 3, "f1c8c879bf0f6e1174b6f5ba368c0a0a")
    assert key == "anicov/s/claim/3/f1c8c879bf0f6e1174b6f5ba368c0a0a"
    assert claim_wildcard("s", 3) == "anicov/s/claim/3/*"
    assert session_of_claim(key, "s", 3) == "f1c8c879bf0f6e1174b6f5ba368c0a0a"
    for bad in (
        "anicov/s/claim/4/ab",
        "anicov/s/claim/3/AB",
        "anicov/s/claim/3",
        "anicov/s/alive/3/ab",
        "anicov/t/claim/3/ab",
    ):
        with pytest.raises(WireError):
            session_of_claim(bad, "s", 3)
    for session in ("", "*", "G1", "a" * 33, 17):
        with pytest.raises(ValueError, match="session"):
            claim_key("s", 3, session)
