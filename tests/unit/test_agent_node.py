"""The agent's node loop against a fake session: what it subscribes, takes and publishes."""

from __future__ import annotations

import logging
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from agents.config import parse_agent_config
from agents.node import AgentNode
from anicov.geometry import ConvexRegion, Sensor, UniformDensity, partition
from anicov.wire import (
    Command,
    PoseFrame,
    Status,
    TileGrid,
    alive_key,
    cmd_key,
    decode_message,
    pose_key,
    status_key,
)
from anicov.wire.fake import FakeSession, FakeSubscriber

ROOT = Path(__file__).resolve().parents[2]
LOG = logging.getLogger("test-agent-node")
SWARM = "fake"
REGION = [[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]]
SENSOR = {"a": 2.0, "b": 1.0, "c": 1.0, "theta": 0.4}
POSITIONS = np.array([[0.7, 0.6], [3.1, 0.9], [1.2, 3.2], [2.8, 2.7]])


class Clock:
    """A settable monotonic clock, seconds."""

    def __init__(self) -> None:
        self.now_s = 100.0

    def __call__(self) -> float:
        return self.now_s


def make_node(robot=0, **overrides):
    data = {
        "region": REGION,
        "density": {"kind": "uniform"},
        "sensor": SENSOR,
        "law": {"kind": "single_integrator", "k": 1.0},
        "tile_size_m": 2.0,
        "swarm": SWARM,
        "control_rate_hz": 10.0,
        "status_rate_hz": 5.0,
        **overrides,
    }
    config = parse_agent_config(data, robot=robot)
    session, clock = FakeSession(), Clock()
    node = AgentNode(session, config, LOG, clock)
    return node, session, clock, config


def film(session: FakeSession, config, seq: int, positions=POSITIONS) -> None:
    """One camera frame: every tile's pose frame, as the tracker puts them."""
    grid = TileGrid.from_region(config.region, config.tile_size_m)
    owner = grid.tiles_of(positions)
    for tile in grid.all_tiles():
        mine = np.flatnonzero(np.all(owner == tile, axis=1))
        frame = PoseFrame(
            stamp_s=seq / 30,
            seq=seq,
            tile=tile,
            ids=mine.tolist(),
            x_m=positions[mine, 0].tolist(),
            y_m=positions[mine, 1].tolist(),
            theta_rad=[0.0] * len(mine),
        )
        session.deliver(pose_key(SWARM, *tile), frame.encode())


def decoded(payloads):
    return [decode_message(p) for p in payloads]


def test_a_tick_takes_the_frame_and_commands_toward_the_exact_centroid():
    node, session, clock, config = make_node()
    for robot in range(len(POSITIONS)):
        session.set_alive(alive_key(SWARM, robot), True)
    film(session, config, seq=0)
    decision = node.tick(clock())
    expected = partition(
        Sensor(**{k: SENSOR[k] for k in ("a", "b", "c", "theta")}),
        ConvexRegion(REGION),
        POSITIONS,
        UniformDensity(),
    )
    commands = decoded(session.puts_on(cmd_key(SWARM, 0)))
    assert len(commands) == 1 and isinstance(commands[0], Command)
    np.testing.assert_allclose(
        [commands[0].vx_m_s, commands[0].vy_m_s], expected.centroids[0] - POSITIONS[0], atol=1e-12
    )
    assert decision.certified
    statuses = decoded(session.puts_on(status_key(SWARM, 0)))
    assert len(statuses) == 1 and isinstance(statuses[0], Status)  # the first tick reports
    assert statuses[0].mass == pytest.approx(expected.mass[0], rel=1e-12)


def test_statuses_follow_the_schedule_and_frames_never_taken_are_counted():
    node, session, clock, config = make_node()
    for robot in range(len(POSITIONS)):
        session.set_alive(alive_key(SWARM, robot), True)

    def run(ticks: int, first: int) -> None:
        for tick in range(first, first + ticks):  # the camera skips two frames per tick
            film(session, config, seq=3 * tick)
            node.tick(clock())
            clock.now_s += 0.1

    run(3, 0)  # sees itself, scopes its tiles (a re-declared tile starts its count over)
    superseded = node.inbound.snapshot()[0].get("poses_superseded", 0)
    tiles = [s for s in session.declared(FakeSubscriber) if "/poses/" in s.key]
    run(5, 3)
    assert node.inbound.snapshot()[0]["poses_superseded"] - superseded == 5 * 2 * len(tiles)
    statuses = decoded(session.puts_on(status_key(SWARM, 0)))
    assert 4 <= len(statuses) <= 6  # 5 Hz over 0.8 s, plus changes of flags
    assert len(decoded(session.puts_on(cmd_key(SWARM, 0)))) == 8


def test_a_vanished_token_drops_the_robot_from_the_cell():
    node, session, clock, config = make_node()
    for robot in range(len(POSITIONS)):
        session.set_alive(alive_key(SWARM, robot), True)
    film(session, config, seq=0)
    before = node.tick(clock())
    session.set_alive(alive_key(SWARM, 1), False)
    clock.now_s += 0.1
    film(session, config, seq=1)
    after = node.tick(clock())
    assert 1 in before.cell.neighbours.tolist() or before.cell.mass < after.cell.mass
    assert after.cell.mass > before.cell.mass  # robot 1's share is now covered by others
    assert math.isclose(
        after.cell.mass,
        partition(
            Sensor(**{k: SENSOR[k] for k in ("a", "b", "c", "theta")}),
            ConvexRegion(REGION),
            np.delete(POSITIONS, 1, axis=0),
            UniformDensity(),
        ).mass[0],
        rel_tol=1e-12,
    )


def test_the_agent_process_gets_its_zenoh_runtime_before_its_session(monkeypatch):
    import argparse

    from agents import node as agent_node

    monkeypatch.setenv("ZENOH_RUNTIME", "unset below; restored after the test")
    monkeypatch.delenv("ZENOH_RUNTIME")
    seen = []
    monkeypatch.setattr(
        agent_node, "run_node", lambda *_: seen.append(os.environ.get("ZENOH_RUNTIME")) or 0
    )
    assert agent_node.run(argparse.Namespace(agent_config="a.json", id=0, swarm=None)) == 0
    assert seen == [agent_node.AGENT_ZENOH_RUNTIME]
    # an operator's own ZENOH_RUNTIME wins
    assert agent_node.use_agent_runtime({"ZENOH_RUNTIME": "()"}) == "()"


AGENT_THREADS = """
import os
import zenoh
from agents.node import use_agent_runtime
from anicov.wire.session import make_config
from deploy.waiting import WaitTimeout, wait_for

use_agent_runtime()
def names():
    tasks = os.listdir("/proc/self/task")
    return [open(f"/proc/self/task/{t}/comm").read().strip() for t in tasks]

with zenoh.open(make_config("peer", listen=["tcp/127.0.0.1:0"])):
    try:  # the worker starts after open() returns, at times
        wait_for(lambda: any(n.startswith("app-") for n in names()), 10.0, "an app- thread")
    except WaitTimeout:
        pass  # the names say what is missing
    print(" ".join(names()))
"""


@pytest.mark.skipif(not os.path.isdir("/proc/self/task"), reason="needs Linux /proc")
def test_an_agent_session_runs_every_zenoh_pool_on_one_app_worker():
    env = {k: v for k, v in os.environ.items() if k != "ZENOH_RUNTIME"}
    out = subprocess.run(
        [sys.executable, "-c", AGENT_THREADS],
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
        cwd=ROOT,
        check=True,
    ).stdout.split()
    pools = {name.rsplit("-", 1)[0] for name in out if name[-1].isdigit() and "-" in name}
    assert pools == {"app"}, out  # no rx-*, tx-*, net-*, acc-* threads
