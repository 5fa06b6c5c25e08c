"""viewer.replay: a recorded run.mcap (made here with the recorder's writer) becomes a
foxglove.mcap that mcap-protobuf-support reads back, with Foxglove's schema names, a
keyframe every second and deltas between them (a seek is complete within a second)."""

from __future__ import annotations

import json
import math

import msgpack
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from anicov.wire import Event, PoseFrame, Status, TruthFrame
from deploy import process_configs
from deploy.recorder import McapLog, Received, liveliness_payload
from deploy.scenario import load_scenario, scenario_path
from tests.foxglove_scene import ALL, ClientScene
from viewer import replay

SWARM = "replay-test"
T0_NS = 1_700_000_000 * 1_000_000_000
TRUTH_PERIOD_NS = 10_000_000  # the world at 100 Hz
STEPS = 300  # 3 s
KILL_STEP = 200


def xy_at(step: int) -> np.ndarray:
    """Positions of the 4 robots at truth frame ``step`` (a slow drift), metres, (4, 2)."""
    base = np.array([[0.6, 2.0], [1.9, 2.0], [3.1, 2.0], [4.4, 2.0]])
    return base + 0.001 * step * np.array([[1.0, 0.5]])


@pytest.fixture(scope="module")
def run_mcap(tmp_path_factory):
    """A run.mcap of paper-5.1 over 3 s: truth, camera, statuses, a kill of robot 3."""
    path = tmp_path_factory.mktemp("replay") / "run.mcap"
    recording = McapLog(
        path, {"swarm": SWARM, "wire_version": "2"}, scenario_path("paper-5.1").read_text()
    )

    def put(key: str, payload: bytes, step: int, offset_ns: int = 0) -> None:
        recording.write(
            Received(f"anicov/{SWARM}/{key}", payload, T0_NS + step * TRUTH_PERIOD_NS + offset_ns)
        )

    for robot in range(4):
        put(f"alive/{robot}", liveliness_payload(True), 0)
    for step in range(STEPS):
        xy = xy_at(step)
        ids = list(range(4))  # the world keeps a killed robot's body (halted)
        put(
            "truth",
            TruthFrame(
                stamp_s=step / 100,
                seq=step,
                radius_m=0.05,
                ids=ids,
                x_m=xy[:, 0],
                y_m=xy[:, 1],
                theta_rad=[0.0] * 4,
            ).encode(),
            step,
        )
        if step % 3 == 0:
            put(
                "poses/0/0",
                PoseFrame(
                    stamp_s=step / 100,
                    seq=step // 3,
                    tile=(0, 0),
                    ids=ids,
                    x_m=xy[:, 0],
                    y_m=xy[:, 1],
                    theta_rad=[0.0] * 4,
                ).encode(),
                step,
                1000,
            )
        if step % 20 == 0:
            for robot in range(4 if step < KILL_STEP else 3):
                put(
                    f"status/{robot}",
                    Status(
                        robot=robot,
                        seq=step,
                        stamp_s=step / 100,
                        position=xy[robot],
                        centroid=xy[robot] + 0.01,
                        mass=5.0,
                        cost=1.4,
                        cell=[[0, 0], [1, 0], [1, 4]],
                        neighbours=[],
                        certified=True,
                        converged=False,
                        stale=False,
                        drops={},
                        rate_hz=20.0,
                    ).encode(),
                    step,
                    2000,
                )
        if step == KILL_STEP:
            put(
                "event",
                Event(
                    stamp_s=2.0, name="kill", robot=3, detail=json.dumps({"trigger": "at_s=2"})
                ).encode(),
                step,
                3000,
            )
            put("alive/3", liveliness_payload(False), step, 4000)
        if step == 50:  # recorded as they came
            put("status/0", b"\xc1 not msgpack", step, 5000)
            put("status/1", msgpack.packb({"v": 2, "kind": "status", "robot": 1}), step, 6000)
        if step == STEPS // 2:
            recording.flush()  # a chunk on file, as the recorder writes every 2 s
    recording.close()
    return path


def converted(run_mcap, tmp_path):
    out = tmp_path / replay.FOXGLOVE_MCAP
    result = replay.write(run_mcap, out, process_configs.view_config(load_scenario("paper-5.1")))
    return out, result


def read_back(path) -> tuple[dict, dict]:
    """Channel schema names by topic, and the decoded messages by topic."""
    messages: dict[str, list] = {}
    with path.open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        schemas = {
            c.topic: (summary.schemas[c.schema_id].name, c.message_encoding)
            for c in summary.channels.values()
        }
        protobuf = [t for t, (_, encoding) in schemas.items() if encoding == "protobuf"]
        for _, channel, message, decoded in reader.iter_decoded_messages(topics=protobuf):
            messages.setdefault(channel.topic, []).append((message.log_time, decoded))
    return schemas, messages


def test_the_replay_has_the_live_topics_with_foxgloves_schema_names(run_mcap, tmp_path):
    out, result = converted(run_mcap, tmp_path)
    assert result["drops"] == {"not_a_wire_message": 1, "missing_field": 1}
    schemas, messages = read_back(out)
    assert schemas == {
        "/scene": ("foxglove.SceneUpdate", "protobuf"),
        "/tf": ("foxglove.FrameTransforms", "protobuf"),
        "/detections": ("foxglove.PosesInFrame", "protobuf"),
        "/events": ("foxglove.Log", "protobuf"),
        "/swarm": ("anicov.SwarmMetrics", "json"),
        **{f"/robot/{r}": ("anicov.RobotMetrics", "json") for r in range(4)},
    }
    scenes = messages["/scene"]
    # a frame every 100 ms of receive time from the first truth frame, and one at the end
    assert len(scenes) == result["frames"] == STEPS // 10 + 1
    assert all(
        b - a == 100_000_000 for (a, _), (b, _) in zip(scenes[:-2], scenes[1:-1], strict=True)
    )


def folded(messages: dict, start: int = 0) -> ClientScene:
    """What a client shows after the frames from ``start`` on (scene and transforms)."""
    client = ClientScene()
    for (_, scene), (_, transforms) in zip(
        messages["/scene"][start:], messages["/tf"][start:], strict=True
    ):
        client.apply_scene(scene)
        client.apply_transforms(transforms)
    return client


def test_the_replayed_scene_is_the_recorded_truth_and_the_kill_is_logged(run_mcap, tmp_path):
    out, _ = converted(run_mcap, tmp_path)
    _, messages = read_back(out)
    log_ns, _ = messages["/scene"][-1]
    client = folded(messages)
    final = xy_at(STEPS - 1)
    robots = client.robots()
    for robot in range(4):
        body = robots[robot][1]
        drawn = client.to_world(body, body.cylinders[0].pose.position)
        assert tuple(drawn[:2]) == pytest.approx(tuple(final[robot]), abs=1e-12)
    assert {r: m["alive"] for r, (m, _) in robots.items()} == {
        0: "true",
        1: "true",
        2: "true",
        3: "false",
    }
    kill = [(t, m) for t, m in messages["/events"] if m.message.startswith("kill robot 3")]
    assert len(kill) == 1
    assert kill[0][0] == T0_NS + KILL_STEP * TRUTH_PERIOD_NS + 3000
    assert math.isclose(log_ns, T0_NS + (STEPS - 1) * TRUTH_PERIOD_NS + 2000, abs_tol=5000)
    detections = messages["/detections"][-1][1]
    assert len(detections.poses) == 4


def test_a_keyframe_every_second_makes_a_seek_complete(run_mcap, tmp_path):
    out, _ = converted(run_mcap, tmp_path)
    _, messages = read_back(out)
    scenes = messages["/scene"]
    keyframes = [
        i for i, (_, scene) in enumerate(scenes) if [d.type for d in scene.deletions] == [ALL]
    ]
    # every 10th frame of 100 ms (the last, at the recording's end, is 0.99 s after one)
    assert keyframes == list(range(0, len(scenes) - 1, 10))
    assert {e.id for e in scenes[0][1].entities} >= {f"robot/{r}" for r in range(4)}
    deltas = [len(scene.entities) for i, (_, scene) in enumerate(scenes) if i not in keyframes]
    assert max(deltas) < len(scenes[keyframes[-1]][1].entities)  # deltas are smaller
    everything = folded(messages)
    for start in keyframes[1:]:  # from any keyframe on, the same scene as from the start
        late = folded(messages, start)
        assert late.snapshot() == everything.snapshot()
        assert late.transforms.keys() == everything.transforms.keys()


def test_a_recording_cut_short_converts_up_to_its_last_chunk(run_mcap, tmp_path):
    cut = tmp_path / "cut.mcap"
    data = run_mcap.read_bytes()
    cut.write_bytes(data[: len(data) * 2 // 3])
    out, result = converted(cut, tmp_path)
    assert result["frames"] > 0
    assert read_back(out)[1]["/scene"]
