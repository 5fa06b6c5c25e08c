"""The density process as a real process over Zenoh, clocked by a truth stream the test plays.

The test is the world: it publishes truth frames whose stamps are its own clock since a
start it chooses, restarts that clock (a restarted world), and reads what the density
process publishes on ``anicov/<swarm>/density``.
"""

from __future__ import annotations

import json
import math
import threading
import time

import numpy as np
import pytest

from anicov import wire
from anicov.wire import DensityFrame, TruthFrame
from density.config import density_config_from_dict
from deploy.waiting import wait_for

pytestmark = pytest.mark.integration

STARTUP_S = 30.0  # interpreter start, imports and session set-up on a loaded machine
RATE_HZ = 2.0  # slow, so that a jump announced at once cannot pass for a periodic frame
RADIUS_M, OMEGA_RAD_S = 3.0, 0.4
CONFIG = {
    "density": {
        "kind": "gaussian_mixture",
        "base": 0.05,
        "components": [
            {
                "weight": 1.0,
                "cov": [[0.5, 0.0], [0.0, 0.5]],
                "motion": {
                    "kind": "circle",
                    "center": [5.0, 5.0],
                    "radius_m": RADIUS_M,
                    "omega_rad_s": OMEGA_RAD_S,
                },
            }
        ],
    },
    "publish_rate_hz": RATE_HZ,
    "truth_timeout_s": 0.5,
}
MIXTURE = density_config_from_dict(CONFIG).mixture


class World:
    """Truth frames at 50 Hz stamped with the seconds since :meth:`restart` (a thread)."""

    def __init__(self, session, swarm: str) -> None:
        self._publisher = session.declare_publisher(wire.truth_key(swarm))
        self._lock = threading.Lock()
        self._start_s = time.monotonic()
        self._seq = 0
        self._stop = threading.Event()
        self.restarted_at_s: float | None = None
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self) -> World:
        self._start_s = time.monotonic()
        self._thread.start()
        return self

    def now_s(self) -> float:
        """The world's time now, simulated seconds (time scale 1)."""
        with self._lock:
            return time.monotonic() - self._start_s

    def restart(self) -> None:
        with self._lock:
            self._start_s = time.monotonic()
            self.restarted_at_s = self._start_s

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()
        self._publisher.undeclare()

    def _run(self) -> None:
        while not self._stop.wait(0.02):  # the truth rate, not a wait for a condition
            frame = TruthFrame(
                stamp_s=self.now_s(),
                seq=self._seq,
                radius_m=0.05,
                ids=[0],
                x_m=[1.0],
                y_m=[1.0],
                theta_rad=[0.0],
            )
            self._publisher.put(frame.encode())
            self._seq += 1


class Frames:
    """The density frames received, each with the wall time it came at."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.items: list[tuple[float, DensityFrame]] = []

    def on_sample(self, sample) -> None:
        frame = DensityFrame.decode(sample.payload.to_bytes())
        with self._lock:
            self.items.append((time.monotonic(), frame))

    def snapshot(self) -> list[tuple[float, DensityFrame]]:
        with self._lock:
            return list(self.items)


def test_the_density_process_publishes_the_moving_mixture_on_the_worlds_clock(
    zenoh_router, swarm, spawn, tmp_path
):
    path = tmp_path / "density.json"
    path.write_text(json.dumps(CONFIG))
    frames = Frames()
    subscriber = zenoh_router.session.declare_subscriber(wire.density_key(swarm), frames.on_sample)
    process = spawn(
        "density", "--density-config", path, "--swarm", swarm, *zenoh_router.client_args
    )
    wait_for(
        lambda: f"density '{swarm}': 1 components" in process.stderr(),
        STARTUP_S,
        "the density process's ready line",
        abort=spawn.died,
    )
    assert frames.snapshot() == []  # no world yet: no time, nothing published
    world = World(zenoh_router.session, swarm).start()
    try:
        wait_for(
            lambda: len(frames.snapshot()) >= 7, 15.0, "seven density frames", abort=spawn.died
        )
        received = frames.snapshot()
        first_wall_s, first = received[0]
        assert first.jump and first.seq == 0 and first.stamp_s < 0.5  # at once, at the start
        assert not any(frame.jump for _, frame in received[1:])
        assert [frame.seq for _, frame in received] == list(range(len(received)))
        stamps = np.array([frame.stamp_s for _, frame in received])
        gaps = np.diff(stamps)
        assert np.median(gaps) == pytest.approx(1 / RATE_HZ, rel=0.05)  # the rate, simulated
        for _, frame in received:  # each frame is the mixture at its stamp, with its rates
            truth = MIXTURE.state(frame.stamp_s)
            np.testing.assert_allclose(frame.mean, [truth.mixture.bumps[0].mean], atol=1e-12)
            np.testing.assert_allclose(frame.velocity_m_s, truth.velocities_m_s, atol=1e-12)
        # Extrapolated to the next frame's stamp, a frame misses the circle by at most
        # R w^2 dt^2 / 2 (the first-order term is exact).
        for (_, now), (_, then) in zip(received, received[1:], strict=False):
            dt = then.stamp_s - now.stamp_s
            ahead = now.state.extrapolated(then.stamp_s).mixture.bumps[0].mean
            miss = math.dist(ahead, then.state.mixture.bumps[0].mean)
            assert miss <= 0.5 * RADIUS_M * OMEGA_RAD_S**2 * dt**2 * (1 + 1e-9)
            assert miss > 0.1 * 0.5 * RADIUS_M * OMEGA_RAD_S**2 * dt**2  # it does move
        # The stamps are the world's time: the last frame's, against the world's clock.
        last_wall_s, last = received[-1]
        assert abs(last.stamp_s - (last_wall_s - first_wall_s + first.stamp_s)) < 0.2

        count = len(received)
        world.restart()  # the world restarts: its time begins again from 0
        jump = wait_for(
            lambda: next((item for item in frames.snapshot()[count:] if item[1].jump), None),
            10.0,
            "the jump of the restarted world",
            abort=spawn.died,
        )
        wall_s, frame = jump
        # At once: well within a publish period (0.5 s) of the first truth after the restart.
        assert wall_s - world.restarted_at_s < 0.35 and frame.stamp_s < 0.35
        np.testing.assert_allclose(
            frame.mean, [MIXTURE.state(frame.stamp_s).mixture.bumps[0].mean], atol=1e-12
        )
    finally:
        world.stop()
        subscriber.undeclare()
    assert process.stop() == 0 and process.stopped_by == "SIGINT"
    assert "1 world restarts" in process.stderr() and "drops {}" in process.stderr()


def test_a_bad_config_is_refused_with_exit_code_2_naming_the_field(zenoh_router, spawn, tmp_path):
    path = tmp_path / "density.json"
    bad = {**CONFIG, "publish_rate_hz": -1.0}
    path.write_text(json.dumps(bad))
    process = spawn("density", "--density-config", path, *zenoh_router.client_args)
    assert process.wait(STARTUP_S) == 2
    assert "density-config.publish_rate_hz: expected" in process.stderr()
    cov = {**CONFIG["density"]["components"][0], "cov": [[1.0, 2.0], [2.0, 1.0]]}
    path.write_text(json.dumps({**CONFIG, "density": {**CONFIG["density"], "components": [cov]}}))
    process = spawn("density", "--density-config", path, *zenoh_router.client_args)
    assert process.wait(STARTUP_S) == 2
    assert "density-config.density.components[0].cov" in process.stderr()
