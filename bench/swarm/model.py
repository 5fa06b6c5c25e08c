"""The traffic model: which tiles an agent needs, asked of the agent's own core.

No processes and no clock: the robots are moved near the configuration the swarm
converges to, then each agent's :class:`~agents.core.AgentCore` (with the config the
launcher writes for it) is fed whole camera frames until its listening radius has adapted;
the tiles of its decision are what it subscribes to. Those counts times the camera rate
(and the tiles' payload sizes) are the pose traffic delivered to it when the pipeline
keeps up, whatever the load of the machine, also for sizes no machine here can run as
processes.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from .scenario import RunSettings, scenario_of


@dataclass(frozen=True)
class ModelRates:
    """Inbound pose traffic per agent implied by a :class:`TileModel`, per second.

    The samples (``*_msgs``) and payload bytes (``*_bytes``) delivered, every frame of each
    tile listened to (what the agent takes of them: :func:`~bench.swarm.report.demand`).
    """

    scoped_msgs: float
    scoped_msgs_max: float
    scoped_bytes: float
    all_msgs: float
    all_bytes: float


@dataclass(frozen=True)
class TileModel:
    """The tiles the asked agents need at ``n`` robots, of ``tiles`` in all.

    Per agent asked, how many (``scoped_tiles``) and their payload bytes per camera frame
    (``scoped_bytes_per_frame``); ``all_bytes_per_frame``: every tile's.
    """

    n: int
    tiles: int
    agents_asked: int
    scoped_tiles: list[int]
    scoped_bytes_per_frame: list[int]
    all_bytes_per_frame: int
    frames_per_s: float

    def rates(self) -> ModelRates:
        """The traffic per agent at :attr:`frames_per_s` (median and max over agents)."""
        fps = self.frames_per_s
        return ModelRates(
            fps * float(np.median(self.scoped_tiles)),
            fps * max(self.scoped_tiles),
            fps * float(np.median(self.scoped_bytes_per_frame)),
            fps * self.tiles,
            fps * self.all_bytes_per_frame,
        )


def scoping_model(
    scenario, frames: int = 3, lloyd_steps: int = 30, max_agents: int = 60, seed: int = 0
) -> TileModel:
    """Which tiles the agents of ``scenario`` ask for (see the module docstring).

    The robots are first moved by ``lloyd_steps`` centralized Lloyd steps from their start
    (with general cells, the exact Lloyd steps of robot 0's sensor stand in for the
    configuration, and every agent knows every sensor). Then each agent's core gets
    ``frames`` camera frames of every tile. At most ``max_agents`` agents (seeded choice)
    are asked.
    """
    from agents.config import parse_agent_config
    from agents.core import AgentCore
    from agents.poses import PoseBook
    from agents.sensors import SensorBook
    from anicov.geometry import lloyd_step
    from anicov.wire import DropCounter, PoseFrame, SensorState, TileGrid
    from deploy import process_configs

    logger = logging.getLogger("bench.model")
    logger.setLevel(logging.ERROR)
    grid = TileGrid.from_region(scenario.region, process_configs.tile_size_m(scenario))
    xy = scenario.robots.xy_m
    for _ in range(lloyd_steps):
        xy, _ = lloyd_step(scenario.sensors[0], scenario.region, xy, scenario.density)
    owner = grid.tiles_of(xy)

    def frame(tile, seq):
        mine = np.flatnonzero(np.all(owner == tile, axis=1))
        return PoseFrame(
            stamp_s=seq / scenario.camera.frame_rate_hz,
            seq=seq,
            tile=tile,
            ids=mine.tolist(),
            x_m=xy[mine, 0].tolist(),
            y_m=xy[mine, 1].tolist(),
            theta_rad=[0.0] * len(mine),
        )

    size = {tile: len(frame(tile, 0).encode()) for tile in grid.all_tiles()}
    counts, sizes = [], []
    robots = (
        range(scenario.n)
        if scenario.n <= max_agents
        else sorted(
            np.random.default_rng(seed).choice(scenario.n, max_agents, replace=False).tolist()
        )
    )
    for robot in robots:
        config = parse_agent_config(process_configs.agent_config(scenario, robot, "model"))
        book = PoseBook(
            robot,
            config.region,
            grid,
            config.region_tolerance_m,
            config.max_frame_lag,
            config.pose_timeout_s,
            DropCounter(logger),
            logger,
        )
        core = AgentCore(config, grid, logger)
        sensors = SensorBook(robot)
        for other, sensor in enumerate(scenario.sensors):
            book.set_alive(other, True)
            sensors.add(
                SensorState(
                    robot=other,
                    seq=0,
                    stamp_s=0.0,
                    a=sensor.a,
                    b=sensor.b,
                    c=sensor.c,
                    theta_rad=sensor.theta,
                    mount="world",
                )
            )
        for seq in range(frames):
            for tile in grid.all_tiles():
                book.add(tile, frame(tile, seq), 0.0)
            decision = core.decide(book.view(), 0.0, sensors)
        tiles = grid.all_tiles() if decision.tiles is None else sorted(decision.tiles)
        counts.append(len(tiles))
        sizes.append(sum(size[tile] for tile in tiles))
    return TileModel(
        scenario.n,
        len(size),
        len(counts),
        counts,
        sizes,
        sum(size.values()),
        scenario.camera.frame_rate_hz,
    )


def model_of(n: int, settings: RunSettings) -> TileModel:
    """:func:`scoping_model` of the scenario of ``n`` robots, at the run's camera rate."""
    from deploy.scenario import parse_scenario

    return scoping_model(parse_scenario(scenario_of(n, settings)), seed=settings.seed)
