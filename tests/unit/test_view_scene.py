"""viewer.scene, viewer.config, viewer.layout: wire messages -> Foxglove messages, pure
(no Zenoh, no sockets, no clock: every time is an argument)."""

from __future__ import annotations

import argparse
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from foxglove.messages import LinePrimitiveLineType, LogLevel, SceneUpdate
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms as FrameTransformsPb
from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive as LinePrimitivePb
from foxglove_schemas_protobuf.Log_pb2 import Log as LogPb
from foxglove_schemas_protobuf.PosesInFrame_pb2 import PosesInFrame as PosesInFramePb
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate as SceneUpdatePb
from foxglove_schemas_protobuf.TriangleListPrimitive_pb2 import (
    TriangleListPrimitive as TriangleListPrimitivePb,
)

from anicov.fields import InputError
from anicov.geometry import ConvexRegion, Sensor, UniformDensity
from anicov.wire import Event, PoseFrame, SensorState, Status, TruthFrame
from deploy import process_configs
from deploy.scenario import load_scenario, scenario_names
from viewer import layout, outlet
from viewer.config import ViewConfig, view_config_from_dict
from viewer.node import add_arguments
from viewer.scene import (
    ELLIPSE_BINS,
    TRUTH_HOLD_NS,
    SwarmScene,
    ellipse_level,
    label_image,
    polygon_area,
)

S = 1_000_000_000  # ns per second
SENSOR = Sensor(3.0, 1.0, 1.0, -math.pi / 2)
REGION = [[0.0, 0.0], [5.0, 0.0], [5.0, 4.0], [0.0, 4.0]]
CONFIG = ViewConfig(ConvexRegion(np.array(REGION)), UniformDensity(1.0), (SENSOR,) * 4)
XY = [(0.6, 2.0), (1.9, 2.0), (3.1, 2.0), (4.4, 2.0)]
CELLS = [[[0, 0], [1.25, 0], [1.25, 4], [0, 4]], [[1.25, 0], [2.5, 0], [2.5, 4], [1.25, 4]],
         [[2.5, 0], [3.75, 0], [3.75, 4], [2.5, 4]], [[3.75, 0], [5, 0], [5, 4], [3.75, 4]]]


def truth(stamp_s: float = 1.0, xy=XY, heading: float = 0.3) -> TruthFrame:
    return TruthFrame(stamp_s=stamp_s, seq=int(stamp_s * 100), radius_m=0.05,
                      ids=list(range(len(xy))), x_m=[p[0] for p in xy], y_m=[p[1] for p in xy],
                      theta_rad=[heading] * len(xy))


def status(robot: int, seq: int = 0, converged: bool = False, neighbours=None,
           cell=None) -> Status:
    cell = CELLS[robot] if cell is None else cell
    centroid = np.mean(np.array(cell, dtype=float), axis=0) if len(cell) else XY[robot]
    return Status(robot=robot, seq=seq, stamp_s=1.0, position=XY[robot], centroid=centroid,
                  mass=polygon_area(np.array(cell, dtype=float)), cost=1.5, cell=cell,
                  neighbours=[n for n in (robot - 1, robot + 1) if 0 <= n < 4]
                  if neighbours is None else neighbours,
                  certified=True, converged=converged, stale=False, drops={"bad_type": 2},
                  rate_hz=20.0)


def decoded(scene_update: SceneUpdate) -> SceneUpdatePb:
    message = SceneUpdatePb()
    message.ParseFromString(scene_update.encode())
    return message


def parsed(message, pb_class):
    """An SDK message (write-only) read back through its protobuf schema."""
    result = pb_class()
    result.ParseFromString(message.encode())
    return result


def logs(scene: SwarmScene) -> list:
    """The scene's new logs, decoded."""
    return [parsed(log, LogPb) for _, log in scene.take_logs()]


def entities(scene_update: SceneUpdate) -> dict:
    return {e.id: e for e in decoded(scene_update).entities}


def metadata(entity) -> dict:
    return {pair.key: pair.value for pair in entity.metadata}


def fed(config: ViewConfig = CONFIG) -> SwarmScene:
    scene = SwarmScene(config)
    scene.on_truth(truth(), 1 * S)
    for robot in range(4):
        scene.on_liveliness(robot, True, 1 * S)
        scene.on_status(status(robot), 1 * S)
    return scene


def test_robot_entities_stand_where_the_truth_puts_them_with_their_metadata():
    frame = fed().frame(1 * S)
    drawn = entities(frame.scene)
    assert set(drawn) == {"robot/0", "robot/1", "robot/2", "robot/3", "region"}
    for robot, (x, y) in enumerate(XY):
        entity = drawn[f"robot/{robot}"]
        assert entity.frame_id == "world"
        assert metadata(entity) == {"robot": str(robot), "stamp_s": "1.0", "source": "truth",
                                    "alive": "true"}
        body = entity.cylinders[0].pose
        assert (body.position.x, body.position.y) == (x, y)
        assert body.orientation.z == pytest.approx(math.sin(0.15))
        assert body.orientation.w == pytest.approx(math.cos(0.15))
        (sphere,) = entity.spheres
        assert (sphere.pose.position.x, sphere.pose.position.y) == pytest.approx(
            np.mean(CELLS[robot], axis=0))
        assert entity.arrows and entity.texts[0].text == str(robot)
    region = drawn["region"].lines[0]
    assert region.type == LinePrimitiveLineType.LineLoop.value
    assert [(p.x, p.y) for p in region.points] == [tuple(v) for v in CONFIG.region.vertices]


def test_the_cell_is_the_status_polygon_and_the_ellipse_has_its_area():
    entity = entities(fed().frame(1 * S).scene)["robot/1"]
    loops = [line for line in entity.lines if line.type == LinePrimitiveLineType.LineLoop.value]
    cell, ellipse = loops
    assert [(p.x, p.y) for p in cell.points] == [tuple(v) for v in CELLS[1]]
    (fill,) = entity.triangles
    assert len(fill.points) == 6  # a fan of two triangles
    centre = np.array([ellipse.pose.position.x, ellipse.pose.position.y])
    assert centre.tolist() == list(XY[1])
    points = np.array([[p.x, p.y] for p in ellipse.points])
    level = ellipse_level(SENSOR, 5.0)
    assert np.allclose(np.sqrt(SENSOR.distance_sq(points + centre, centre)), level)
    area = math.pi * level ** 2 * SENSOR.a * SENSOR.b / SENSOR.c ** 2
    assert abs(math.log(area / 5.0)) <= 1 / ELLIPSE_BINS  # the cell's area, to a 2 % bin
    assert np.ptp(points[:, 1]) > np.ptp(points[:, 0])  # theta = -pi/2: the long axis is y


def test_transforms_and_detections():
    scene = fed()
    frame = scene.frame(1 * S)
    transforms = FrameTransformsPb()
    transforms.ParseFromString(frame.transforms.encode())
    assert [t.child_frame_id for t in transforms.transforms] == [f"robot/{r}" for r in range(4)]
    assert all(t.parent_frame_id == "world" for t in transforms.transforms)
    assert transforms.transforms[2].translation.x == XY[2][0]
    assert frame.detections is None  # no camera frame yet
    for tile, seq in (((0, 0), 7), ((1, 0), 7), ((0, 0), 6)):  # a late older frame is ignored
        scene.on_poses(PoseFrame(stamp_s=seq / 30, seq=seq, tile=tile, ids=[tile[0]],
                                 x_m=[1.0 + tile[0]], y_m=[2.0], theta_rad=[0.0]), 1 * S)
    detections = PosesInFramePb()
    detections.ParseFromString(scene.frame(1 * S).detections.encode())
    assert detections.frame_id == "world"
    assert sorted(p.position.x for p in detections.poses) == [1.0, 2.0]
    assert scene.frame(1 * S).detections is None  # nothing new


def test_without_truth_the_camera_places_the_robots():
    scene = SwarmScene(CONFIG)
    scene.on_poses(PoseFrame(stamp_s=0.5, seq=15, tile=(0, 0), ids=[2], x_m=[1.0], y_m=[1.5],
                             theta_rad=[0.0]), 1 * S)
    entity = entities(scene.frame(1 * S).scene)["robot/2"]
    assert metadata(entity)["source"] == "camera"
    scene.on_truth(truth(2.0), 2 * S)
    assert metadata(entities(scene.frame(2 * S).scene)["robot/2"])["source"] == "truth"
    # the truth falls silent: the camera again
    later = 2 * S + TRUTH_HOLD_NS + 1
    assert metadata(entities(scene.frame(later).scene)["robot/2"])["source"] == "camera"


def test_a_lost_robot_is_marked_where_it_stopped_and_its_detection_logged():
    scene = fed()
    scene.take_logs()
    scene.on_event(Event(stamp_s=6.0, name="kill", robot=3, detail='{"trigger": "at_s=6"}'),
                   6 * S)
    scene.on_liveliness(3, False, 6 * S)
    (kill, lost) = logs(scene)
    assert kill.level == LogLevel.Warning.value and kill.message == "kill robot 3 at t = 6.00 s: " \
        "trigger at_s=6"
    assert lost.level == LogLevel.Warning.value and lost.message.startswith("robot 3 lost")
    entity = entities(scene.frame(6 * S).scene)["robot/3"]
    assert metadata(entity)["alive"] == "false"
    assert not entity.spheres and not entity.arrows and not entity.triangles
    cross = [line for line in entity.lines if line.type == LinePrimitiveLineType.LineList.value]
    assert len(cross) == 1 and len(cross[0].points) == 4
    assert entity.texts[0].text == "3 (lost)"
    assert (entity.cylinders[0].pose.position.x, entity.cylinders[0].pose.position.y) == XY[3]
    # robot 2 still lists 3: not detected yet; then every survivor has dropped it
    scene.on_status(status(2, seq=1), int(6.05 * S))
    scene.on_status(status(0, seq=1), int(6.06 * S))
    scene.on_status(status(1, seq=1), int(6.07 * S))
    assert scene.take_logs() == []
    scene.on_status(status(2, seq=2, neighbours=[1]), int(6.09 * S))
    (detected,) = [log.message for log in logs(scene)]
    assert detected == "robot 3's failure detected: every survivor (3) dropped it within " \
        "0.090 s (wall)"


def test_convergence_is_logged_once_and_the_stop_is_no_failure():
    scene = fed()
    scene.take_logs()
    for robot in range(4):
        scene.on_status(status(robot, seq=1, converged=True), 2 * S)
    scene.on_status(status(0, seq=2, converged=True), 3 * S)
    (converged,) = [log.message for log in logs(scene)]
    assert converged == "swarm converged: 4 robots at their centroids, H = 6 (t = 1.00 s)"
    assert scene.frame(3 * S).swarm["converged"] is True
    scene.on_event(Event(stamp_s=9.0, name="run_stop"), 9 * S)
    scene.on_liveliness(1, False, 9 * S)
    stop, gone = logs(scene)
    assert stop.level == LogLevel.Info.value and gone.message.startswith("robot 1 stopped")
    assert metadata(entities(scene.frame(9 * S).scene)["robot/1"])["alive"] == "true"


def test_swarm_and_robot_metrics():
    scene = fed()
    metrics = scene.on_status(status(1, seq=3), 2 * S)
    assert metrics == {"robot": 1, "t_s": 1.0, "offset_m": pytest.approx(0.025), "rate_hz": 20.0,
                       "drops": 2, "neighbours": 2, "cost": 1.5, "mass": 5.0,
                       "certified": True, "converged": False, "stale": False}
    swarm = scene.frame(2 * S).swarm
    assert swarm == {"t_s": 1.0, "cost": 6.0, "alive": 4, "robots": 4,
                     "max_offset_m": pytest.approx(0.025), "min_rate_hz": 20.0, "drops": 8,
                     "mean_neighbours": 1.5, "converged": False}
    json.dumps(swarm)  # JSON as it is logged


def test_without_a_config_the_region_is_the_hull_of_the_cells_and_no_ellipse_is_drawn():
    scene = fed(ViewConfig())
    drawn = entities(scene.frame(1 * S).scene)
    corners = {(p.x, p.y) for p in drawn["region"].lines[0].points}
    assert corners == {tuple(v) for v in REGION}
    loops = [line for line in drawn["robot/0"].lines
             if line.type == LinePrimitiveLineType.LineLoop.value]
    assert len(loops) == 1  # the cell; no sensor known, so no ellipse


def test_a_sensor_state_gives_the_ellipse_and_the_truth_its_orientation():
    scene = fed(ViewConfig())
    scene.on_sensor(SensorState(robot=0, seq=1, stamp_s=1.0, a=2.0, b=1.0, c=1.0,
                                theta_rad=0.0, mount="turret"))
    frame = truth()
    turned = TruthFrame(stamp_s=1.0, seq=1, radius_m=0.05, ids=frame.ids, x_m=frame.x_m,
                        y_m=frame.y_m, theta_rad=frame.theta_rad,
                        sensor_theta_rad=[math.pi / 2] * 4)
    scene.on_truth(turned, 1 * S)
    loops = [line for line in entities(scene.frame(1 * S).scene)["robot/0"].lines
             if line.type == LinePrimitiveLineType.LineLoop.value]
    points = np.array([[p.x, p.y] for p in loops[1].points])
    assert np.ptp(points[:, 1]) == pytest.approx(2 * np.ptp(points[:, 0]))  # turned upright


def test_general_cells_are_a_label_image_covering_the_region():
    sensors = (Sensor(2.0, 1.0, 1.0, 0.0), Sensor(1.0, 1.0), Sensor(2.0, 1.0, 1.0, 1.0),
               Sensor(1.5, 0.5, 1.0, -0.5))
    config = ViewConfig(CONFIG.region, CONFIG.density, sensors, "general")
    scene = SwarmScene(config)
    scene.on_truth(truth(), 1 * S)
    for robot in range(4):
        scene.on_status(status(robot, cell=[]), 1 * S)  # general cells: no polygon
    drawn = entities(scene.frame(1 * S).scene)
    area = 0.0
    for robot in range(4):
        (fill,) = drawn[f"robot/{robot}"].triangles
        points = np.array([[p.x, p.y] for p in fill.points]).reshape(-1, 3, 2)
        d1, d2 = points[:, 1] - points[:, 0], points[:, 2] - points[:, 0]
        area += float(np.sum(np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]))) / 2
    assert area == pytest.approx(20.0, rel=1e-9)  # the pixels of a 5 x 4 box tile it


def test_label_image_fills_the_pixels_and_outlines_their_boundary():
    mask = np.array([[1, 1, 0], [1, 0, 0], [1, 1, 1]], dtype=bool)  # row 0 at the bottom
    fill, outline = label_image(mask, np.array([10.0, 20.0]), 0.5, 0.0, None, None)
    fill, outline = parsed(fill, TriangleListPrimitivePb), parsed(outline, LinePrimitivePb)
    corners = np.array([[p.x, p.y] for p in fill.points]).reshape(-1, 6, 2)
    assert len(corners) == 3  # one rectangle per row run
    ends = np.array([[p.x, p.y] for p in outline.points]).reshape(-1, 2, 2)
    assert np.sum(np.linalg.norm(ends[:, 1] - ends[:, 0], axis=1)) == pytest.approx(
        0.5 * 14)  # the perimeter, in pixel sides
    assert ends.min(axis=(0, 1)).tolist() == [10.0, 20.0]


def test_the_view_config_of_every_shipped_scenario_reads_back():
    for name in scenario_names():
        scenario = load_scenario(name)
        config = view_config_from_dict(process_configs.view_config(scenario))
        assert config.sensors == tuple(scenario.sensors)
        assert config.general == scenario.general_cells
    bad = {**process_configs.view_config(load_scenario("paper-5.1")), "cells": "curved"}
    with pytest.raises(InputError, match="view-config.cells: expected one of"):
        view_config_from_dict(bad)


def test_the_shipped_layout_is_the_generated_one_and_uses_the_outlets_topics():
    assert layout.SHIPPED.read_text(encoding="utf-8") == layout.layout_text(), \
        "deploy/foxglove/anicov-layout.json is out of date: python -m viewer.layout"
    text = layout.layout_text()
    for topic in (outlet.SCENE_TOPIC, outlet.TF_TOPIC, outlet.DETECTIONS_TOPIC,
                  outlet.SWARM_TOPIC, outlet.EVENTS_TOPIC, outlet.robot_topic(0)):
        assert f'"{topic}' in text, topic
    panels = layout.layout()["configById"]
    assert {p.split("!")[0] for p in panels} == {"3D", "Plot", "RosOut"}


def test_the_docs_list_the_options_of_anicov_view():
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    options = {next(o for o in action.option_strings if o.startswith("--"))
               for action in parser._actions if not isinstance(action, argparse._HelpAction)}
    text = (Path(__file__).resolve().parents[2] / "docs" / "viewer.md").read_text()
    table = text.split("<!-- options: view -->", 1)[1].split("\n\n", 1)[0]
    documented = {name.split()[0] for row in table.splitlines()[2:]
                  for name in re.findall(r"`(--[^`]+)`", row.split("|")[1])}
    assert documented == options
