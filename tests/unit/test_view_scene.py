"""viewer.scene, viewer.config, viewer.layout: wire messages -> Foxglove messages, pure
(no Zenoh, no sockets, no clock: every time is an argument). What a client shows is what
it folded in from the deltas and keyframes (:class:`tests.foxglove_scene.ClientScene`)."""

from __future__ import annotations

import argparse
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from foxglove.messages import LinePrimitiveLineType, LogLevel
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms as FrameTransformsPb
from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive as LinePrimitivePb
from foxglove_schemas_protobuf.Log_pb2 import Log as LogPb
from foxglove_schemas_protobuf.PosesInFrame_pb2 import PosesInFrame as PosesInFramePb
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate as SceneUpdatePb
from foxglove_schemas_protobuf.TriangleListPrimitive_pb2 import (
    TriangleListPrimitive as TriangleListPrimitivePb,
)

from anicov.fields import InputError
from anicov.geometry import (
    ConvexRegion,
    DensityState,
    GaussianBump,
    GaussianMixture,
    Sensor,
    UniformDensity,
)
from anicov.wire import DensityFrame, Event, PoseFrame, SensorState, Status, TruthFrame
from deploy import process_configs
from deploy.scenario import load_scenario, scenario_names
from tests.foxglove_scene import ALL, ClientScene, yaw_of
from viewer import layout, outlet
from viewer.config import ViewConfig, view_config_from_dict
from viewer.node import add_arguments
from viewer.scene import (
    DENSITY_STALE_NS,
    ELLIPSE_BINS,
    KEYFRAME_PERIOD_NS,
    TRUTH_HOLD_NS,
    Frame,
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
CELLS = [
    [[0, 0], [1.25, 0], [1.25, 4], [0, 4]],
    [[1.25, 0], [2.5, 0], [2.5, 4], [1.25, 4]],
    [[2.5, 0], [3.75, 0], [3.75, 4], [2.5, 4]],
    [[3.75, 0], [5, 0], [5, 4], [3.75, 4]],
]
PARTS = ("", "/sensor", "/cell", "/centroid")  # a robot's entities before it has a trail


def truth(stamp_s: float = 1.0, xy=XY, heading: float = 0.3) -> TruthFrame:
    return TruthFrame(
        stamp_s=stamp_s,
        seq=int(stamp_s * 100),
        radius_m=0.05,
        ids=list(range(len(xy))),
        x_m=[p[0] for p in xy],
        y_m=[p[1] for p in xy],
        theta_rad=[heading] * len(xy),
    )


def status(
    robot: int, seq: int = 0, converged: bool = False, neighbours=None, cell=None, position=None
) -> Status:
    cell = CELLS[robot] if cell is None else cell
    centroid = np.mean(np.array(cell, dtype=float), axis=0) if len(cell) else XY[robot]
    return Status(
        robot=robot,
        seq=seq,
        stamp_s=1.0,
        position=XY[robot] if position is None else position,
        centroid=centroid,
        mass=polygon_area(np.array(cell, dtype=float)),
        cost=1.5,
        cell=cell,
        neighbours=[n for n in (robot - 1, robot + 1) if 0 <= n < 4]
        if neighbours is None
        else neighbours,
        certified=True,
        converged=converged,
        stale=False,
        drops={"bad_type": 2},
        rate_hz=20.0,
    )


def parsed(message, pb_class):
    """An SDK message (write-only) read back through its protobuf schema."""
    result = pb_class()
    result.ParseFromString(message.encode())
    return result


def logs(scene: SwarmScene) -> list:
    """The scene's new logs, decoded."""
    return [parsed(log, LogPb) for _, log in scene.take_logs()]


def shown(frame: Frame, client: ClientScene | None = None) -> ClientScene:
    """``client`` (a new one by default) with ``frame``'s scene and transforms folded in."""
    client = ClientScene() if client is None else client
    client.apply_scene(parsed(frame.scene, SceneUpdatePb))
    client.apply_transforms(parsed(frame.transforms, FrameTransformsPb))
    return client


def sent(frame: Frame) -> tuple[set, set, list]:
    """The entity ids, transform frames and deletions (type, id) of one frame."""
    scene = parsed(frame.scene, SceneUpdatePb)
    transforms = parsed(frame.transforms, FrameTransformsPb)
    return (
        {e.id for e in scene.entities},
        {t.child_frame_id for t in transforms.transforms},
        [(d.type, d.id) for d in scene.deletions],
    )


def metadata(entity) -> dict:
    return {pair.key: pair.value for pair in entity.metadata}


def loops(entity) -> list:
    return [line for line in entity.lines if line.type == LinePrimitiveLineType.LineLoop.value]


def fed(config: ViewConfig = CONFIG) -> SwarmScene:
    scene = SwarmScene(config)
    scene.on_truth(truth(), 1 * S)
    for robot in range(4):
        scene.on_liveliness(robot, True, 1 * S)
        scene.on_status(status(robot), 1 * S)
    return scene


def every_entity(robots=range(4), parts=PARTS) -> set:
    return {f"robot/{r}{part}" for r in robots for part in parts} | {"region"}


def test_robot_entities_stand_where_the_truth_puts_them_with_their_metadata():
    frame = fed().frame(1 * S)
    assert frame.keyframe  # the first frame
    client = shown(frame)
    assert set(client.entities) == every_entity()
    for robot, (x, y) in enumerate(XY):
        body = client.entities[f"robot/{robot}"]
        assert body.frame_id == f"robot/{robot}" and body.frame_locked
        assert metadata(body) == {"robot": str(robot), "source": "truth", "alive": "true"}
        assert client.to_world(body, body.cylinders[0].pose.position)[:2].tolist() == [x, y]
        heading = client.transforms[f"robot/{robot}"].rotation
        assert (heading.z, heading.w) == pytest.approx((math.sin(0.15), math.cos(0.15)))
        assert body.arrows and not body.lines
        centroid = client.entities[f"robot/{robot}/centroid"]
        assert centroid.frame_id == "world"
        (sphere,) = centroid.spheres
        assert (sphere.pose.position.x, sphere.pose.position.y) == pytest.approx(
            np.mean(CELLS[robot], axis=0)
        )
        (link,) = centroid.lines  # from the status's position to its centroid
        assert np.array([[p.x, p.y] for p in link.points]) == pytest.approx(
            np.array([XY[robot], np.mean(CELLS[robot], axis=0)])
        )
        label = client.entities[f"robot/{robot}/sensor"].texts[0]
        assert label.text == str(robot)
        above = client.to_world(client.entities[f"robot/{robot}/sensor"], label.pose.position)
        assert above[:2] == pytest.approx([x, y + 1.8 * 0.05], abs=0.05 * math.radians(5))
    region = client.entities["region"].lines[0]
    assert region.type == LinePrimitiveLineType.LineLoop.value
    assert [(p.x, p.y) for p in region.points] == [tuple(v) for v in CONFIG.region.vertices]


def test_the_cell_is_the_status_polygon_and_the_ellipse_has_its_area():
    client = shown(fed().frame(1 * S))
    (cell,) = loops(client.entities["robot/1/cell"])
    assert [(p.x, p.y) for p in cell.points] == [tuple(v) for v in CELLS[1]]
    (fill,) = client.entities["robot/1/cell"].triangles
    assert len(fill.points) == 6  # a fan of two triangles
    sensor = client.entities["robot/1/sensor"]
    assert sensor.frame_id == "robot/1/sensor" and sensor.frame_locked
    (ellipse,) = loops(sensor)
    points = client.to_world(sensor, ellipse.points)[:, :2]  # through the sensor's frame
    centre = np.array(XY[1])
    level = ellipse_level(SENSOR, 5.0)
    assert np.allclose(np.sqrt(SENSOR.distance_sq(points, centre)), level)
    area = math.pi * level**2 * SENSOR.a * SENSOR.b / SENSOR.c**2
    assert abs(math.log(area / 5.0)) <= 1 / ELLIPSE_BINS  # the cell's area, to a 2 % bin
    assert np.ptp(points[:, 1]) > np.ptp(points[:, 0])  # theta = -pi/2: the long axis is y


def test_transforms_and_detections():
    scene = fed()
    frame = scene.frame(1 * S)
    transforms = parsed(frame.transforms, FrameTransformsPb)
    assert [t.child_frame_id for t in transforms.transforms] == [
        f"robot/{r}{part}" for r in range(4) for part in ("", "/sensor")
    ]
    body, sensor = transforms.transforms[4:6]  # robot 2's
    assert body.parent_frame_id == "world" and sensor.parent_frame_id == "robot/2"
    assert (body.translation.x, body.translation.y) == XY[2]
    assert (sensor.translation.x, sensor.translation.y, sensor.translation.z) == (0, 0, 0)
    assert yaw_of(body.rotation) == pytest.approx(0.3)
    assert yaw_of(sensor.rotation) == pytest.approx(SENSOR.theta - 0.3)  # less the heading
    assert frame.detections is None  # no camera frame yet
    for tile, seq in (((0, 0), 7), ((1, 0), 7), ((0, 0), 6)):  # a late older frame is ignored
        scene.on_poses(
            PoseFrame(
                stamp_s=seq / 30,
                seq=seq,
                tile=tile,
                ids=[tile[0]],
                x_m=[1.0 + tile[0]],
                y_m=[2.0],
                theta_rad=[0.0],
            ),
            1 * S,
        )
    detections = parsed(scene.frame(1 * S).detections, PosesInFramePb)
    assert detections.frame_id == "world"
    assert sorted(p.position.x for p in detections.poses) == [1.0, 2.0]
    assert scene.frame(1 * S).detections is None  # nothing new


def test_a_robot_that_did_not_change_is_not_resent():
    scene = fed()
    shown(scene.frame(1 * S))
    assert sent(scene.frame(int(1.1 * S))) == (set(), set(), [])  # nothing changed
    moved = list(XY)
    moved[0] = (0.61, 2.0)  # within a trail step: only robot 0's transform
    scene.on_truth(truth(1.2, moved), int(1.2 * S))
    assert sent(scene.frame(int(1.2 * S))) == (set(), {"robot/0"}, [])
    scene.on_truth(truth(1.3, moved, heading=0.5), int(1.3 * S))  # every robot turns
    assert sent(scene.frame(int(1.3 * S))) == (
        set(),
        {f"robot/{r}{p}" for r in range(4) for p in ("", "/sensor")},
        [],
    )
    # a new status of robot 1 at another position: its centroid's link; a new cell: the
    # cell, and the ellipse once the area changed by more than its 2 % bin
    scene.on_status(status(1, seq=1, position=(1.95, 2.0)), int(1.4 * S))
    assert sent(scene.frame(int(1.4 * S)))[0] == {"robot/1/centroid"}
    scene.on_status(status(1, seq=2, cell=[[1.25, 0], [2.5, 0], [2.5, 4], [1.3, 4]]), int(1.5 * S))
    assert sent(scene.frame(int(1.5 * S)))[0] == {"robot/1/cell", "robot/1/centroid"}
    scene.on_status(status(1, seq=3, cell=[[1.25, 0], [2.5, 0], [2.5, 2], [1.25, 2]]), int(1.6 * S))
    frame = scene.frame(int(1.6 * S))
    assert sent(frame)[0] == {"robot/1/cell", "robot/1/centroid", "robot/1/sensor"}
    assert not frame.keyframe
    keyframe = scene.frame(int(1.7 * S), keyframe=True)  # asked for: a client joined
    assert keyframe.keyframe and sent(keyframe)[0] == every_entity()


def test_a_keyframe_holds_every_entity_and_shows_what_the_deltas_built():
    scene = fed()
    frames = [scene.frame(1 * S)]
    watching = shown(frames[0])
    t_ns = 1 * S
    for step in range(1, 30):  # 3 s at 10 Hz: the robots drift, statuses come and go
        t_ns += S // 10
        xy = [(x + 0.02 * step, y + 0.01 * step * robot) for robot, (x, y) in enumerate(XY)]
        scene.on_truth(truth(1 + step / 10, xy, heading=0.1 * step), t_ns)
        scene.on_status(status(step % 4, seq=step, position=xy[step % 4]), t_ns)
        if step == 15:
            scene.on_liveliness(2, False, t_ns)
        frame = scene.frame(t_ns)
        frames.append(frame)
        assert frame.keyframe == (step % 10 == 0)  # one every KEYFRAME_PERIOD_NS
        shown(frame, watching)
        if frame.keyframe:
            scene_pb = parsed(frame.scene, SceneUpdatePb)
            assert [(d.type, d.id) for d in scene_pb.deletions] == [(ALL, "")]
            dead = {"robot/2/cell", "robot/2/centroid"} if step > 15 else set()
            assert {e.id for e in scene_pb.entities} == every_entity(
                parts=(*PARTS, "/trail")
            ) - dead
            assert sent(frame)[1] == {f"robot/{r}{p}" for r in range(4) for p in ("", "/sensor")}
    assert KEYFRAME_PERIOD_NS == S

    def same(client: ClientScene) -> bool:
        return client.snapshot() == watching.snapshot() and {
            k: v.SerializeToString() for k, v in client.transforms.items()
        } == {k: v.SerializeToString() for k, v in watching.transforms.items()}

    # a client that starts at any keyframe (a late joiner, a seek in the replay) and
    # folds the deltas after it sees what the one watching from the start sees ...
    for start in (10, 20):
        late = ClientScene()
        for frame in frames[start:]:
            shown(frame, late)
        assert same(late)
    # ... and so does one that joins now, with the keyframe it asks for
    assert same(shown(scene.frame(t_ns, keyframe=True)))


def test_without_truth_the_camera_places_the_robots():
    scene = SwarmScene(CONFIG)
    scene.on_poses(
        PoseFrame(stamp_s=0.5, seq=15, tile=(0, 0), ids=[2], x_m=[1.0], y_m=[1.5], theta_rad=[0.0]),
        1 * S,
    )
    client = shown(scene.frame(1 * S))
    assert client.robots()[2][0]["source"] == "camera"
    assert scene.frame(1 * S).swarm["t_s"] == 0.5
    scene.on_truth(truth(2.0), 2 * S)
    assert shown(scene.frame(2 * S), client).robots()[2][0]["source"] == "truth"
    # the truth falls silent: the camera again (the body is resent with its new source)
    later = 2 * S + TRUTH_HOLD_NS + 1
    assert shown(scene.frame(later), client).robots()[2][0]["source"] == "camera"
    body = client.robots()[2][1]
    assert client.to_world(body, body.cylinders[0].pose.position)[:2].tolist() == [1.0, 1.5]


def test_a_lost_robot_is_marked_where_it_stopped_and_its_detection_logged():
    scene = fed()
    client = shown(scene.frame(1 * S))
    scene.take_logs()
    scene.on_event(Event(stamp_s=6.0, name="kill", robot=3, detail='{"trigger": "at_s=6"}'), 6 * S)
    scene.on_liveliness(3, False, 6 * S)
    (kill, lost) = logs(scene)
    assert (
        kill.level == LogLevel.Warning.value
        and kill.message == "kill robot 3 at t = 6.00 s: trigger at_s=6"
    )
    assert lost.level == LogLevel.Warning.value and lost.message.startswith("robot 3 lost")
    frame = scene.frame(int(1.5 * S))
    names, _, deletions = sent(frame)
    assert {"robot/3", "robot/3/sensor"} <= names
    assert sorted(deletions) == [(0, "robot/3/cell"), (0, "robot/3/centroid")]
    shown(frame, client)
    for later in (int(1.6 * S), int(2.0 * S)):  # a delta, then a keyframe: it stays
        shown(scene.frame(later), client)
        body = client.entities["robot/3"]
        assert metadata(body)["alive"] == "false"
        assert not body.arrows and "robot/3/cell" not in client.entities
        cross = [line for line in body.lines if line.type == LinePrimitiveLineType.LineList.value]
        assert len(cross) == 1 and len(cross[0].points) == 4
        assert client.entities["robot/3/sensor"].texts[0].text == "3 (lost)"
        assert not loops(client.entities["robot/3/sensor"])  # no ellipse
        assert client.to_world(body, body.cylinders[0].pose.position)[:2].tolist() == list(XY[3])
    # robot 2 (the only one that had 3 as a neighbour) still lists it: not detected yet;
    # then it has dropped it (the report's rule, anicov.swarm.detection)
    scene.on_status(status(2, seq=1), int(6.05 * S))
    scene.on_status(status(0, seq=1), int(6.06 * S))
    scene.on_status(status(1, seq=1), int(6.07 * S))
    assert scene.take_logs() == []
    scene.on_status(status(2, seq=2, neighbours=[1]), int(6.09 * S))
    (detected,) = [log.message for log in logs(scene)]
    assert (
        detected == "robot 3's failure (kill) detected: every survivor that had it as a "
        "neighbour (1) dropped it within 0.090 s (wall)"
    )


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
    assert shown(scene.frame(9 * S)).robots()[1][0]["alive"] == "true"


def test_swarm_and_robot_metrics():
    scene = fed()
    metrics = scene.on_status(status(1, seq=3), 2 * S)
    assert metrics == {
        "robot": 1,
        "t_s": 1.0,
        "offset_m": pytest.approx(0.025),
        "rate_hz": 20.0,
        "drops": 2,
        "neighbours": 2,
        "cost": 1.5,
        "mass": 5.0,
        "certified": True,
        "converged": False,
        "stale": False,
    }
    swarm = scene.frame(2 * S).swarm
    assert swarm == {
        "t_s": 1.0,
        "cost": 6.0,
        "alive": 4,
        "robots": 4,
        "max_offset_m": pytest.approx(0.025),
        "min_rate_hz": 20.0,
        "drops": 8,
        "mean_neighbours": 1.5,
        "converged": False,
    }
    json.dumps(swarm)  # JSON as it is logged


def test_without_a_config_the_region_is_the_hull_of_the_cells_and_no_ellipse_is_drawn():
    scene = fed(ViewConfig())
    client = shown(scene.frame(1 * S))
    corners = {(p.x, p.y) for p in client.entities["region"].lines[0].points}
    assert corners == {tuple(v) for v in REGION}
    assert not loops(client.entities["robot/0/sensor"])  # no sensor known, so no ellipse
    assert len(loops(client.entities["robot/0/cell"])) == 1
    assert yaw_of(client.transforms["robot/0/sensor"].rotation) == pytest.approx(-0.3)
    # (the world's axes: the robot's frame turned back by its heading)
    label = client.entities["robot/0/sensor"].texts[0]
    assert client.to_world(client.entities["robot/0/sensor"], label.pose.position)[
        :2
    ] == pytest.approx([XY[0][0], XY[0][1] + 1.8 * 0.05])
    # the hull, redone a second later, is the same: the region is not resent
    assert scene.frame(int(1.5 * S), keyframe=True).keyframe  # (keyframes now at 1.5, 2.5)
    assert "region" not in sent(scene.frame(2 * S))[0]


def test_a_sensor_state_gives_the_ellipse_and_the_truth_its_orientation():
    scene = fed(ViewConfig())
    scene.on_sensor(
        SensorState(robot=0, seq=1, stamp_s=1.0, a=2.0, b=1.0, c=1.0, theta_rad=0.0, mount="turret")
    )
    client = shown(scene.frame(1 * S))
    sensor = client.entities["robot/0/sensor"]
    points = client.to_world(sensor, loops(sensor)[0].points)
    assert np.ptp(points[:, 0]) == pytest.approx(2 * np.ptp(points[:, 1]))  # along x
    frame = truth()
    turned = TruthFrame(
        stamp_s=1.0,
        seq=1,
        radius_m=0.05,
        ids=frame.ids,
        x_m=frame.x_m,
        y_m=frame.y_m,
        theta_rad=frame.theta_rad,
        sensor_theta_rad=[math.pi / 2] * 4,
    )
    scene.on_truth(turned, int(1.1 * S))
    delta = scene.frame(int(1.1 * S))
    # the turret turned: its frame's transform, and the label (kept above the robot)
    assert sent(delta)[:2] == ({"robot/0/sensor"}, {"robot/0/sensor"})
    shown(delta, client)
    sensor = client.entities["robot/0/sensor"]
    points = client.to_world(sensor, loops(sensor)[0].points)
    assert np.ptp(points[:, 1]) == pytest.approx(2 * np.ptp(points[:, 0]))  # turned upright
    label = client.to_world(sensor, sensor.texts[0].pose.position)
    assert label[:2] == pytest.approx([XY[0][0], XY[0][1] + 1.8 * 0.05])


def test_general_cells_are_a_label_image_covering_the_region():
    sensors = (
        Sensor(2.0, 1.0, 1.0, 0.0),
        Sensor(1.0, 1.0),
        Sensor(2.0, 1.0, 1.0, 1.0),
        Sensor(1.5, 0.5, 1.0, -0.5),
    )
    config = ViewConfig(CONFIG.region, CONFIG.density, sensors, "general")
    scene = SwarmScene(config)
    scene.on_truth(truth(), 1 * S)
    for robot in range(4):
        scene.on_status(status(robot, cell=[]), 1 * S)  # general cells: no polygon
    client = shown(scene.frame(1 * S))
    area = 0.0
    for robot in range(4):
        (fill,) = client.entities[f"robot/{robot}/cell"].triangles
        points = np.array([[p.x, p.y] for p in fill.points]).reshape(-1, 3, 2)
        d1, d2 = points[:, 1] - points[:, 0], points[:, 2] - points[:, 0]
        area += float(np.sum(np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]))) / 2
    assert area == pytest.approx(20.0, rel=1e-9)  # the pixels of a 5 x 4 box tile it
    # redone a second later on the same poses: the same pixels, nothing resent
    assert scene.frame(int(1.5 * S), keyframe=True).keyframe  # (keyframes now at 1.5, 2.5)
    assert sent(scene.frame(2 * S))[0] == set()
    moved = list(XY)
    moved[0] = (0.9, 2.0)
    scene.on_truth(truth(2.0, moved), int(2.9 * S))
    assert scene.frame(int(2.9 * S)).keyframe
    scene.on_truth(truth(2.0, moved), int(3 * S))
    changed = sent(scene.frame(int(3 * S)))[0]
    assert {"robot/0/cell", "robot/1/cell"} <= changed  # robot 0 and its neighbour
    assert not changed & {"robot/3/cell", "robot/0", "robot/1"}


def test_label_image_fills_the_pixels_and_outlines_their_boundary():
    mask = np.array([[1, 1, 0], [1, 0, 0], [1, 1, 1]], dtype=bool)  # row 0 at the bottom
    fill, outline = label_image(mask, np.array([10.0, 20.0]), 0.5, 0.0, None, None)
    fill, outline = parsed(fill, TriangleListPrimitivePb), parsed(outline, LinePrimitivePb)
    corners = np.array([[p.x, p.y] for p in fill.points]).reshape(-1, 6, 2)
    assert len(corners) == 3  # one rectangle per row run
    ends = np.array([[p.x, p.y] for p in outline.points]).reshape(-1, 2, 2)
    assert np.sum(np.linalg.norm(ends[:, 1] - ends[:, 0], axis=1)) == pytest.approx(
        0.5 * 14
    )  # the perimeter, in pixel sides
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
    assert layout.SHIPPED.read_text(encoding="utf-8") == layout.layout_text(), (
        "deploy/foxglove/anicov-layout.json is out of date: python -m viewer.layout"
    )
    text = layout.layout_text()
    for topic in (
        outlet.SCENE_TOPIC,
        outlet.TF_TOPIC,
        outlet.DETECTIONS_TOPIC,
        outlet.SWARM_TOPIC,
        outlet.EVENTS_TOPIC,
        outlet.robot_topic(0),
    ):
        assert f'"{topic}' in text, topic
    panels = layout.layout()["configById"]
    assert {p.split("!")[0] for p in panels} == {"3D", "Plot", "RosOut"}


def test_the_docs_list_the_options_of_anicov_view():
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    options = {
        next(o for o in action.option_strings if o.startswith("--"))
        for action in parser._actions
        if not isinstance(action, argparse._HelpAction)
    }
    text = (Path(__file__).resolve().parents[2] / "docs" / "viewer.md").read_text()
    table = text.split("<!-- options: view -->", 1)[1].split("\n\n", 1)[0]
    documented = {
        name.split()[0]
        for row in table.splitlines()[2:]
        for name in re.findall(r"`(--[^`]+)`", row.split("|")[1])
    }
    assert documented == options


# -- a moving density: its components as 1 and 2 sigma ellipses, and their paths ----------

COV = ((0.5, 0.2), (0.2, 0.3))
VELOCITY = (0.6, -0.1)  # m/s of component 0; component 1 stays


def density_frame(stamp_s: float, seq: int, jump: bool = False, count: int = 2) -> DensityFrame:
    """Component 0 at (1, 2) at t = 1 s, moving at VELOCITY; component 1 still at (4, 3)."""
    means = [(1.0 + VELOCITY[0] * (stamp_s - 1), 2.0 + VELOCITY[1] * (stamp_s - 1)), (4.0, 3.0)]
    bumps = tuple(GaussianBump(1.0, means[k], COV) for k in range(count))
    velocities = [VELOCITY, (0.0, 0.0)][:count]
    state = DensityState(GaussianMixture(0.05, bumps), velocities, [0.0] * count, stamp_s)
    return DensityFrame.from_state(state, seq, jump)


def mahalanobis(points: np.ndarray, mean) -> np.ndarray:
    d = points - np.array(mean)
    return np.sqrt(np.einsum("ni,ij,nj->n", d, np.linalg.inv(np.array(COV)), d))


def test_density_components_are_ellipses_at_1_and_2_sigma_extrapolated_to_the_poses():
    scene = fed()  # truth at t = 1 s
    scene.on_density(density_frame(0.5, 0), 1 * S)  # half a second older than the poses
    client = shown(scene.frame(1 * S))
    for k, mean in enumerate([(1.0, 2.0), (4.0, 3.0)]):  # both where they are at t = 1 s
        entity = client.entities[f"density/{k}"]
        assert entity.frame_id == "world"
        assert metadata(entity) == {"component": str(k), "weight": "1", "stale": "false"}
        one, two = loops(entity)
        for line, sigmas in ((one, 1.0), (two, 2.0)):
            points = np.array([[p.x, p.y] for p in line.points])
            assert mahalanobis(points, mean) == pytest.approx(np.full(len(points), sigmas))
        (sphere,) = entity.spheres
        assert (sphere.pose.position.x, sphere.pose.position.y) == pytest.approx(mean)
    assert "density/0/path" not in client.entities  # one point is no path yet


def test_a_density_path_grows_with_the_frames_and_a_still_component_is_not_resent():
    scene = fed()
    scene.on_density(density_frame(1.0, 0), 1 * S)
    client = shown(scene.frame(1 * S))
    for step in range(1, 6):
        t_s = 1 + step / 10
        scene.on_truth(truth(t_s), round(t_s * S))
        scene.on_density(density_frame(t_s, step), round(t_s * S))
        frame = scene.frame(round(t_s * S))
        ids = sent(frame)[0]
        assert "density/0" in ids and "density/1" not in ids  # only the moving one
        shown(frame, client)
    path = client.entities["density/0/path"].lines[0]
    assert path.type == LinePrimitiveLineType.LineStrip.value
    xy = np.array([[p.x, p.y] for p in path.points])
    expected = np.array([[1 + VELOCITY[0] * s / 10, 2 + VELOCITY[1] * s / 10] for s in range(6)])
    assert xy == pytest.approx(expected)  # 6 cm steps: above the trail spacing (4.3 cm)


def test_an_older_density_frame_is_ignored_a_jump_is_taken_and_an_old_one_goes_stale():
    scene = fed()
    scene.on_density(density_frame(1.0, 5), 1 * S)
    scene.on_density(density_frame(0.8, 4), 1 * S)  # late: dropped, else drawn 12 cm back
    client = shown(scene.frame(1 * S))
    assert client.entities["density/0"].spheres[0].pose.position.x == pytest.approx(1.0)
    # silent for longer than DENSITY_STALE_NS: drawn as stale, still extrapolated
    late_ns = 1 * S + DENSITY_STALE_NS + S // 10
    scene.on_truth(truth(2.1), late_ns)
    shown(scene.frame(late_ns), client)
    entity = client.entities["density/0"]
    assert metadata(entity)["stale"] == "true"
    assert (entity.spheres[0].pose.position.x, entity.spheres[0].pose.position.y) == pytest.approx(
        (1 + VELOCITY[0] * 1.1, 2 + VELOCITY[1] * 1.1)
    )
    # a restarted process jumps to a mixture of one component: the other one is deleted
    scene.on_density(density_frame(2.1, 0, jump=True, count=1), late_ns)
    frame = scene.frame(late_ns + 1)
    shown(frame, client)
    assert metadata(client.entities["density/0"])["stale"] == "false"
    assert "density/1" not in client.entities
    assert (0, "density/1") in sent(frame)[2]  # deleted by id (MATCHING_ID)
