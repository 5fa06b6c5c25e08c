"""The world's pure core: stepping, truth and status schedules, contacts."""

from __future__ import annotations

import numpy as np
import pytest

from sim_world.config import world_config_from_dict
from sim_world.world import World

CONFIG = {
    "region": [[0, 0], [4, 0], [4, 3], [0, 3]],
    "model": "single_integrator",
    "robots": [{"id": 2, "x_m": 1.0, "y_m": 1.0}, {"id": 5, "x_m": 1.25, "y_m": 1.0}],
    "physics_rate_hz": 100,
    "truth_rate_hz": 25,
    "status_period_s": 0.1,
    "radius_m": 0.1,
}


def test_truth_every_few_steps_and_status_every_period_in_simulated_time():
    config = world_config_from_dict(CONFIG)
    world = World(config)
    first = world.truth()
    assert first.seq == 0 and first.stamp_s == 0.0 and first.ids.tolist() == [2, 5]
    truths, statuses = [], []
    still = np.zeros((2, 2))
    halted = np.zeros(2, dtype=bool)
    for _ in range(50):  # 0.5 s
        world.advance(still, np.full(2, np.nan))
        if (truth := world.truth()) is not None:
            truths.append((truth.seq, truth.stamp_s))
        if (status := world.status(halted, {}, {"commands": 0})) is not None:
            statuses.append((status.seq, status.stamp_s, status.counters))
    assert [seq for seq, _ in truths] == list(range(1, 13))  # every 4 steps
    assert truths[0][1] == pytest.approx(0.04)
    assert [(seq, round(t, 9)) for seq, t, _ in statuses] == [
        (k, round(0.1 * (k + 1), 9)) for k in range(5)
    ]
    assert statuses[-1][2] == {"steps": 50, "commands": 0, "truth_frames": 13}


def test_contacts_are_collected_between_statuses_then_start_over():
    world = World(world_config_from_dict(CONFIG))
    closing = np.array([[0.5, 0.0], [-0.5, 0.0]])  # 1 m/s apart: they touch at 2 r = 0.2 m
    halted = np.zeros(2, dtype=bool)
    collided = []
    for _ in range(30):
        world.advance(closing, np.full(2, np.nan))
        if (status := world.status(halted, {}, {})) is not None:
            collided.append(np.asarray(status.collisions).tolist())
            closing = np.zeros((2, 2))  # stop: apart or not, no new contact begins
    assert collided[0] == [[2, 5]]  # (ids) met within the first status period
    assert all(c in ([[2, 5]], []) for c in collided[1:])
    halted[1] = True
    world.advance(np.zeros((2, 2)), np.full(2, np.nan))
    for _ in range(9):
        world.advance(np.zeros((2, 2)), np.full(2, np.nan))
    assert world.status(halted, {"x": 1}, {}).halted.tolist() == [5]
