"""A scenario turned into the JSON config of each process: world, tracker, agents.

All times and rates in a scenario are on the simulated clock. The world and the tracker
run on it already (the world steps ``dt_s`` of sim time per ``dt_s / time_scale`` of
wall time, the tracker is clocked by the truth stamps). The agents run on their wall
clock, so their control rate is multiplied and their pose timeout divided by
``time_scale``: at any time scale an agent ticks ``control_rate_hz`` times per simulated
second, and a pose goes stale after ``pose_timeout_s`` of simulated time. Likewise its
turret rate and orientation gain are multiplied and its sensor period divided.

A moving density is the density process's (:func:`density_config`, clocked by the
truth like the tracker); the agents then read it from the wire, with the density at
``t = 0`` as the weight of their cells until its first frame.

Formats: :mod:`sim_world.config`, :mod:`tracker.config`, :mod:`agents.config`,
:mod:`viewer.config`, :mod:`density.config`.
"""

from __future__ import annotations

import math

from anicov.fields import density_to_dict, sensor_to_dict
from anicov.geometry import metric_floor
from deploy.scenario import Scenario

#: A ROS 2 robot whose newest pose is this many camera frames old leaves the frames.
ROS2_POSE_TIMEOUT_FRAMES = 3


def tile_size_m(scenario: Scenario) -> float:
    """Side of the pose tiles, metres: the scenario's, or about ``sqrt(n) / 2`` per side.

    The default gives one tile for a handful of robots and a few robots per tile for many,
    so each agent listens to the tiles near it and not to the whole swarm.
    """
    if scenario.camera.tile_size_m is not None:
        return scenario.camera.tile_size_m
    xmin, ymin, xmax, ymax = scenario.region.bounds
    per_side = max(1, round(math.sqrt(scenario.n) / 2))
    return max(xmax - xmin, ymax - ymin) / per_side


def world_config(scenario: Scenario) -> dict:
    """The world simulator's config (:mod:`sim_world.config`).

    The world takes only finite limits; an unlimited one becomes a bound that cannot
    bind: crossing Q (speed) or half a turn (turn rate) within one physics step.
    """
    dynamics, world = scenario.dynamics, scenario.world
    speed = dynamics.max_speed_m_s
    turn = dynamics.max_turn_rate_rad_s
    return {
        "region": scenario.region.to_list(),
        "model": dynamics.model,
        "robots": [
            {"id": i, "x_m": x, "y_m": y, "theta_rad": theta, "mount": _mount(scenario, i)}
            for i, (x, y, theta) in enumerate(scenario.robots.poses)
        ],
        "radius_m": dynamics.radius_m,
        "max_sensor_rate_rad_s": scenario.mount.max_sensor_rate_rad_s,
        "max_speed_m_s": speed
        if math.isfinite(speed)
        else scenario.region.diameter * world.physics_rate_hz,
        "max_turn_rate_rad_s": turn if math.isfinite(turn) else math.pi * world.physics_rate_hz,
        "physics_rate_hz": world.physics_rate_hz,
        "truth_rate_hz": world.truth_rate_hz,
        "command_timeout_s": world.command_timeout_s,
        "time_scale": scenario.run.time_scale,
        **(
            {
                "interface": "ros2",
                "ros2": scenario.ros2.to_dict(),
                "pose_rate_hz": world.pose_rate_hz,
            }
            if world.interface == "ros2"
            else {}
        ),
    }


def _mount(scenario: Scenario, robot: int) -> dict:
    """Robot ``robot``'s sensor mount in the world's format (:mod:`sim_world.config`)."""
    mount = scenario.mount
    if mount.kind == "body":
        return {"kind": "body", "offset_rad": mount.offset_rad}
    return {"kind": mount.kind, "theta_rad": scenario.sensors[robot].theta}


def tracker_config(scenario: Scenario) -> dict:
    """The tracker's config (:mod:`tracker.config`); ``noise = false`` zeroes the noise.

    A ROS 2 source stamps its frames with the robots' header stamps when the world runs
    (its clock is the run's) and with its own clock for external robots.
    """
    camera = scenario.camera
    ros2 = (
        {
            "source": "ros2",
            "ros2": scenario.ros2.to_dict(),
            "robots": list(range(scenario.n)),
            "stamps": "receipt" if scenario.world.external else "header",
            "pose_timeout_s": ROS2_POSE_TIMEOUT_FRAMES / camera.frame_rate_hz,
            "time_scale": scenario.run.time_scale,
        }
        if camera.source == "ros2"
        else {}
    )
    return {
        **ros2,
        "region": scenario.region.to_list(),
        "tile_size_m": tile_size_m(scenario),
        "seed": camera.seed,
        "express_poses": camera.express_poses,
        "camera": {
            "width_px": camera.width_px,
            "height_px": camera.height_px,
            "frame_rate_hz": camera.frame_rate_hz,
            "quantise": camera.quantise,
            "pixel_noise_std_px": camera.pixel_noise_px if camera.noise else 0.0,
            "heading_noise_std_rad": camera.heading_noise_rad if camera.noise else 0.0,
            "latency_s": camera.latency_s,
            "miss_probability": camera.miss_probability,
        },
    }


def agent_config(scenario: Scenario, robot: int, swarm: str) -> dict:
    """Agent ``robot``'s config (:mod:`agents.config`), with its rates on the wall clock."""
    agent, dynamics, mount = scenario.agent, scenario.dynamics, scenario.mount
    model = dynamics.model
    if model == "single_integrator":
        law = {"kind": agent.law, "k": agent.gain_1_s}
    else:
        law = {"kind": agent.law, "k_v": agent.gain_v_1_s, "k_omega": agent.gain_omega_1_s}
    if agent.law == "tvd":
        law["model"] = model
    config = {
        "robot": robot,
        "swarm": swarm,
        "region": scenario.region.to_list(),
        "density": density_to_dict(_density_at_start(scenario)),
        "sensor": sensor_to_dict(scenario.sensors[robot]),
        "law": law,
        "control_rate_hz": agent.control_rate_hz * scenario.run.time_scale,
        "status_rate_hz": agent.status_rate_hz * scenario.run.time_scale,
        "pose_queue_frames": agent.pose_queue_frames,
        "pose_timeout_s": agent.pose_timeout_s / scenario.run.time_scale,
        "converge_threshold_m": agent.converge_threshold_m,
        "max_speed_m_s": _finite_or_none(dynamics.max_speed_m_s),
        "max_turn_rate_rad_s": _finite_or_none(dynamics.max_turn_rate_rad_s),
        "tile_size_m": tile_size_m(scenario),
        "radius_m": dynamics.radius_m,
        "buffered": agent.buffered,
        "buffer_margin_m": agent.buffer_margin_m,
        "buffer_horizon_s": scenario.buffer_horizon_s,
    }
    if scenario.density_moves:  # the density process's, from the wire
        config.update(
            density_source="wire",
            density_timeout_s=agent.density_timeout_s / scenario.run.time_scale,
        )
    if agent.actuator == "ros2":
        config.update(actuator="ros2", ros2=scenario.ros2.to_dict())
    if scenario.camera.source == "ros2":  # poses that stop are a robot that stopped
        config["leave_when_lost"] = True
    if scenario.general_cells:
        config.update(
            cells="general",
            metric_floor=metric_floor(scenario.sensors),
            mount={
                "kind": mount.kind,
                "offset_rad": mount.offset_rad,
                "max_rate_rad_s": mount.max_sensor_rate_rad_s * scenario.run.time_scale,
            },
            orientation=agent.orientation,
            sensor_period_s=agent.sensor_period_s / scenario.run.time_scale,
        )
        if agent.orientation == "optimise":
            config["orientation_law"] = agent.orientation_law
        if agent.gain_theta_1_s is not None:
            config["gain_theta_1_s"] = agent.gain_theta_1_s * scenario.run.time_scale
        config["cell_resolution_m"] = scenario.cell_resolution_m
    return config


def density_config(scenario: Scenario) -> dict:
    """The density process's config (:mod:`density.config`): the moving density, its rate.

    Its times are simulated: it is clocked by the world's truth, like the tracker.
    """
    return {
        "density": density_to_dict(scenario.density),
        "publish_rate_hz": scenario.density_process.publish_rate_hz,
        "time_scale": scenario.run.time_scale,
    }


def _density_at_start(scenario: Scenario):
    """The scenario's density, a moving one at ``t = 0`` (a static mixture)."""
    return scenario.density.at(0.0) if scenario.density_moves else scenario.density


def view_config(scenario: Scenario) -> dict:
    """The viewer's config (:mod:`viewer.config`): what the wire does not carry.

    A moving density is given at ``t = 0`` (the viewer draws a static one).
    """
    return {
        "region": scenario.region.to_list(),
        "density": density_to_dict(_density_at_start(scenario)),
        "sensors": [sensor_to_dict(sensor) for sensor in scenario.sensors],
        "cells": "general" if scenario.general_cells else "exact",
    }


def _finite_or_none(value: float) -> float | None:
    return value if math.isfinite(value) else None
