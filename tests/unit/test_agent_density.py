"""The agent on a moving density: the density book, the tvd law, staleness, the node."""

from __future__ import annotations

import logging
import math

import msgpack
import numpy as np
import pytest

from agents.config import parse_agent_config
from agents.core import AgentCore
from agents.density_book import DensityBook, DensityReading
from agents.node import AgentNode
from agents.poses import OwnPose, PoseView
from anicov.fields import InputError
from anicov.geometry import (
    Circle,
    ConvexRegion,
    MovingBump,
    MovingMixture,
    Sensor,
    local_cell,
    tvd_unicycle,
)
from anicov.wire import (
    Command,
    DensityFrame,
    DropCounter,
    PoseFrame,
    Status,
    TileGrid,
    alive_key,
    cmd_key,
    decode_message,
    density_key,
    pose_key,
    status_key,
)
from anicov.wire.fake import FakeSession

LOG = logging.getLogger("test-agent-density")
SWARM = "fake"
REGION = [[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]]
SENSOR = {"a": 2.0, "b": 1.0, "c": 1.0, "theta": 0.5}
#: A Gaussian on a circle (the moving-target set-up), sigma small against Q.
MOVING = MovingMixture(
    0.01, (MovingBump(1.0, ((0.5, 0.0), (0.0, 0.5)), Circle((5.0, 5.0), 3.0, 0.3)),)
)
STATIC = {"kind": "uniform"}


def config(**overrides):
    data = {
        "robot": 0,
        "swarm": SWARM,
        "region": REGION,
        "density": STATIC,
        "sensor": SENSOR,
        "law": {"kind": "tvd", "k": 1.0},
        "tile_size_m": 10.0,
        "buffered": False,
        "density_source": "wire",
        "density_timeout_s": 0.5,
        "control_rate_hz": 10.0,
        "converge_threshold_m": 0.01,
        **overrides,
    }
    return parse_agent_config({k: v for k, v in data.items() if v is not None})  # None: left out


def frame(t_s: float, seq: int, jump: bool = False) -> DensityFrame:
    return DensityFrame.from_state(MOVING.state(t_s), seq, jump)


def view(xy=(2.0, 3.0), stamp_s=4.0, received_s=100.0) -> PoseView:
    own = OwnPose(np.array(xy), 0.3, stamp_s, int(stamp_s * 30), received_s)
    return PoseView(1, own, frozenset({(0, 0)}), np.zeros(0, np.int64), np.zeros((0, 2)))


# -- the book --------------------------------------------------------------------------


def test_the_book_keeps_the_newest_and_refuses_old_frames_until_stale():
    drops = DropCounter(LOG)
    book = DensityBook(1.0, drops, LOG)
    assert book.reading(0.0).stale and book.reading(0.0).state is None
    assert book.add(frame(0.0, 0, jump=True), 10.0)
    assert book.add(frame(0.1, 1), 10.1)
    assert not book.add(frame(0.1, 1), 10.2)  # a duplicate
    assert not book.add(frame(0.0, 0), 10.3)  # out of order
    assert drops.snapshot() == {"density_duplicate": 1, "density_out_of_order": 1}
    reading = book.reading(10.5)
    assert not reading.stale and reading.state.time_s == pytest.approx(0.1)
    assert reading.version == 2
    assert book.reading(11.2).stale  # 1.1 s after the newest frame came


def test_a_restarted_density_process_is_picked_up_by_its_jump_or_once_stale():
    book = DensityBook(1.0, DropCounter(LOG), LOG)
    for seq in range(50):
        book.add(frame(seq / 10, seq), 10.0 + seq / 10)
    assert book.add(frame(7.0, 0, jump=True), 15.0)  # restarted: counts from 0, says so
    assert book.reading(15.0).state.time_s == 7.0
    book.add(frame(7.1, 1), 15.1)
    # A restart whose jump was lost: frames 0, 1 are refused while the old state is fresh,
    # taken once it is stale.
    assert not book.add(frame(9.0, 1), 15.5)
    assert book.add(frame(9.6, 2), 16.2)
    assert book.reading(16.2).state.time_s == 9.6


# -- the decision ----------------------------------------------------------------------


def test_before_the_first_frame_the_agent_holds_and_says_its_density_is_stale():
    core = AgentCore(config(), TileGrid.from_region(ConvexRegion(REGION), 10.0), LOG)
    decision = core.decide(view(), 100.0, density=DensityReading(None, True, 0))
    assert decision.controls == (0.0, 0.0)
    assert decision.density_stale is True and decision.density_stamp_s is None
    assert decision.cell.mass > 0  # weighed by the config's density, for the status


def _extrapolated_cell(state, t_s, xy):
    return local_cell(
        Sensor(**SENSOR),
        ConvexRegion(REGION),
        np.array(xy),
        np.zeros((0, 2)),
        state.extrapolated(t_s),
        math.inf,
    )


def test_the_density_is_the_newest_state_extrapolated_to_the_own_pose_stamp_plus_its_age():
    core = AgentCore(config(), TileGrid.from_region(ConvexRegion(REGION), 10.0), LOG)
    state = frame(3.0, 7).state
    # Pose stamped 4.0 s, received 0.05 s ago on the agent's clock: t = 4.05 s.
    decision = core.decide(
        view(stamp_s=4.0, received_s=100.0), 100.05, density=DensityReading(state, False, 1)
    )
    expected = _extrapolated_cell(state, 4.05, (2.0, 3.0))
    np.testing.assert_allclose(decision.cell.centroid_m, expected.centroid, rtol=1e-12)
    assert decision.density_stale is False and decision.density_stamp_s == 3.0


def test_tvd_feeds_the_centroid_rate_forward_checked_by_a_central_difference():
    core = AgentCore(config(), TileGrid.from_region(ConvexRegion(REGION), 10.0), LOG)
    state = frame(3.0, 7).state
    decision = core.decide(view(), 100.0, density=DensityReading(state, False, 1))
    h = 1e-4
    ahead = _extrapolated_cell(state, 4.0 + h, (2.0, 3.0)).centroid
    behind = _extrapolated_cell(state, 4.0 - h, (2.0, 3.0)).centroid
    rate = (ahead - behind) / (2 * h)  # one robot: its cell is Q, fixed
    np.testing.assert_allclose(decision.centroid_rate_m_s, rate, rtol=1e-6)
    expected = (decision.cell.centroid_m - [2.0, 3.0]) + rate  # k = 1
    np.testing.assert_allclose(decision.controls, expected, rtol=1e-6)
    assert np.linalg.norm(rate) > 0.1  # the feed-forward term is not negligible here
    # The same inputs again: the cell comes from the cache, its rate is computed afresh.
    again = core.decide(view(), 100.0, density=DensityReading(state, False, 1))
    assert again.cell is decision.cell
    np.testing.assert_allclose(again.centroid_rate_m_s, decision.centroid_rate_m_s, rtol=1e-12)


def test_tvd_on_a_unicycle_is_the_geometry_law():
    law = {"kind": "tvd", "model": "unicycle", "k_v": 0.8, "k_omega": 0.5}
    core = AgentCore(config(law=law), TileGrid.from_region(ConvexRegion(REGION), 10.0), LOG)
    decision = core.decide(view(), 100.0, density=DensityReading(frame(3.0, 7).state, False, 1))
    v, omega = tvd_unicycle(
        np.array([[2.0, 3.0]]),
        np.array([0.3]),
        decision.cell.centroid_m.reshape(1, 2),
        decision.centroid_rate_m_s.reshape(1, 2),
        0.8,
        0.5,
    )
    assert decision.controls == pytest.approx((float(v[0]), float(omega[0])), rel=1e-12)


def test_a_stale_density_keeps_extrapolating_and_says_so():
    core = AgentCore(config(), TileGrid.from_region(ConvexRegion(REGION), 10.0), LOG)
    state = frame(1.0, 3).state
    decision = core.decide(view(stamp_s=4.0), 100.0, density=DensityReading(state, True, 1))
    assert decision.density_stale is True and decision.controls != (0.0, 0.0)
    expected = _extrapolated_cell(state, 4.0, (2.0, 3.0))
    np.testing.assert_allclose(decision.cell.centroid_m, expected.centroid, rtol=1e-12)


def test_on_a_moving_density_the_converged_stop_does_not_zero_the_command():
    core = AgentCore(config(), TileGrid.from_region(ConvexRegion(REGION), 10.0), LOG)
    state = frame(3.0, 7).state
    at = _extrapolated_cell(state, 4.0, (2.0, 3.0)).centroid
    decision = core.decide(view(xy=at), 100.0, density=DensityReading(state, False, 1))
    assert decision.converged
    np.testing.assert_allclose(decision.controls, decision.centroid_rate_m_s, atol=1e-6)
    assert math.hypot(*decision.controls) > 0.1


def test_on_a_static_density_tvd_is_lloyd_and_computes_no_rate():
    static = config(density_source="config", density_timeout_s=None)
    assert static.density_source == "config"
    core = AgentCore(static, TileGrid.from_region(ConvexRegion(REGION), 10.0), LOG)
    decision = core.decide(view(), 100.0)
    assert decision.density_stale is None and decision.density_stamp_s is None
    np.testing.assert_array_equal(decision.centroid_rate_m_s, [0.0, 0.0])
    np.testing.assert_allclose(decision.controls, decision.cell.centroid_m - [2.0, 3.0])


# -- the config ------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"law": {"kind": "tvd", "model": "car", "k": 1}}, "law.model: expected one of"),
        ({"law": {"kind": "tvd", "k_v": 1, "k_omega": 1}}, "law.k_v: unknown field"),
        ({"law": {"kind": "unicycle", "model": "unicycle", "k_v": 1, "k_omega": 1}}, "model"),
        ({"buffered": True, "radius_m": 0.1}, "law.kind: 'tvd' needs buffered = false"),
        ({"sensor": {"a": 2, "b": 1}, "cells": "general"}, "law.kind: 'tvd' needs cells"),
        ({"density_source": "radio"}, "density_source: expected one of"),
        ({"density_timeout_s": 0}, "density_timeout_s: expected"),
        ({"density_source": "config"}, 'density_timeout_s: only with density_source "wire"'),
    ],
)
def test_bad_tracking_settings_are_refused(changes, message):
    with pytest.raises(InputError) as info:
        config(**changes)
    assert message in str(info.value)


# -- the node --------------------------------------------------------------------------


class Clock:
    def __init__(self) -> None:
        self.now_s = 100.0

    def __call__(self) -> float:
        return self.now_s


def _node(**overrides):
    session, clock = FakeSession(), Clock()
    node = AgentNode(session, config(**overrides), LOG, clock)
    session.set_alive(alive_key(SWARM, 0), True)
    return node, session, clock


def _film(session, seq, xy=(2.0, 3.0)):
    pose = PoseFrame(
        stamp_s=seq / 30, seq=seq, tile=(0, 0), ids=[0], x_m=[xy[0]], y_m=[xy[1]], theta_rad=[0.0]
    )
    session.deliver(pose_key(SWARM, 0, 0), pose.encode())


def test_an_agent_with_a_static_density_does_not_subscribe_to_it():
    node, session, clock = _node(
        density_source="config", density_timeout_s=None, law={"kind": "single_integrator", "k": 1.0}
    )
    assert session.deliver(density_key(SWARM), frame(0.0, 0, jump=True).encode()) == 0
    _film(session, 0)
    node.tick(clock())
    (status,) = [decode_message(p) for p in session.puts_on(status_key(SWARM, 0))]
    assert status.density_stale is None and status.density_stamp_s is None


def test_the_node_takes_the_newest_frame_refuses_bad_ones_and_reports_staleness():
    node, session, clock = _node()
    _film(session, 0)
    node.tick(clock())
    first = decode_message(session.puts_on(status_key(SWARM, 0))[-1])
    assert first.density_stale is True and first.density_stamp_s is None
    (hold,) = [decode_message(p) for p in session.puts_on(cmd_key(SWARM, 0))]
    assert (hold.vx_m_s, hold.vy_m_s) == (0.0, 0.0)  # no density yet: hold still

    bad = msgpack_frame(cov=[[1.0, 2.0, 1.0]])
    session.deliver(density_key(SWARM), bad)
    session.deliver(density_key(SWARM), frame(0.0, 0, jump=True).encode())
    clock.now_s += 0.1
    _film(session, 3)
    decision = node.tick(clock())
    assert node.drops.snapshot() == {"bad_value": 1}
    assert decision.density_stale is False and decision.density_stamp_s == 0.0
    command = decode_message(session.puts_on(cmd_key(SWARM, 0))[-1])
    assert isinstance(command, Command) and math.hypot(command.vx_m_s, command.vy_m_s) > 0

    clock.now_s += 0.6  # density_timeout_s = 0.5 (time scale 1): stale, still moving
    _film(session, 21)
    decision = node.tick(clock())
    status = decode_message(session.puts_on(status_key(SWARM, 0))[-1])
    assert isinstance(status, Status) and status.density_stale is True
    assert status.density_stamp_s == 0.0 and decision.controls != (0.0, 0.0)
    node.close()
    assert not [s for s in session.declared() if getattr(s, "key", "") == density_key(SWARM)]


def msgpack_frame(**changes) -> bytes:
    """A one-component density frame's payload with ``changes`` to its fields."""
    body = msgpack.unpackb(frame(0.0, 0).encode())
    body.update({"weight": [1.0], "mean": [[1.0, 1.0]], "velocity_m_s": [[0.0, 0.0]]})
    body["weight_rate_per_s"] = [0.0]
    body.update(changes)
    return msgpack.packb(body)
