"""``anicov view``: a real Foxglove WebSocket client on a running swarm, the replay file,
a secured swarm, and the viewer's bad input.

- ``anicov run --view`` of paper-5.1 (4 robots) with a kill of robot 3 at t = 4 s, on the
  test's router: a client (:mod:`.foxglove_client`) reads the advertised channels,
  subscribes, decodes with ``foxglove-schemas-protobuf`` and folds the scene's deltas and
  keyframes and the transforms in as Foxglove does (:class:`tests.foxglove_scene.ClientScene`):
  the four robot bodies, placed through their frames' transforms, stand where a truth frame
  within one camera frame of the frame's simulated time (``/swarm``'s ``t_s``) put them
  (the test hears the truth on its router); it receives the ``foxglove.Log`` of the kill,
  and then robot 3 drawn as lost. The run's ``foxglove.mcap`` reads back with
  ``mcap-protobuf-support`` with Foxglove's schema names.
- The server tells the viewer when a client subscribes to the scene: a keyframe is due.
- A secured swarm (its own router with the ACL): the viewer joins with ``--credentials``
  as the read-only ``view`` user and serves the robots.
- Bad input: a wrong swarm (exit 2), an unreachable router, a port in use (exit 1), each
  one line on stderr.
"""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys

import foxglove
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from anicov.wire import TruthFrame, truth_key
from deploy.router import free_loopback_port
from deploy.run_child import start_run
from deploy.scenario import scenario_path
from deploy.waiting import wait_for
from tests.foxglove_scene import ClientScene
from viewer.node import _Subscriptions
from viewer.outlet import Outlet

from .conftest import LOOPBACK, REPO_ROOT
from .foxglove_client import FoxgloveClient
from .launch import RUN_TIMEOUT_S, assert_no_orphans

pytestmark = pytest.mark.integration

KILLED = 3
KILL_AT_S = 4.0
FRAME_PERIOD_S = 1 / 30.0  # paper-5.1's camera
FOXGLOVE_SCHEMAS = {
    "foxglove.SceneUpdate",
    "foxglove.FrameTransforms",
    "foxglove.PosesInFrame",
    "foxglove.Log",
}
TOPICS = {"/scene", "/tf", "/detections", "/swarm", "/events"}
DEADLINE_S = 240.0


def scenario_file(tmp_path, swarm: str, extra: str = "") -> str:
    """paper-5.1 on the test's swarm name, with ``extra`` appended.

    The agents get 15 s per stage of the stop instead of 5: at nice 19 on a loaded
    machine an agent can take longer than 5 s to see its SIGINT, and the run then fails
    its clean stop for reasons that have nothing to do with the view.
    """
    text = (
        scenario_path("paper-5.1")
        .read_text()
        .replace('name = "paper-5.1"', f'name = "view-test"\nswarm = "{swarm}"', 1)
        .replace("[run]\n", "[run]\nstop_timeout_s = 15.0\n", 1)
    )
    path = tmp_path / "scenario.toml"
    path.write_text(text + extra)
    return str(path)


def matches_truth(client: ClientScene, stamp_s: float, truths: list[TruthFrame]) -> bool:
    """The robots' bodies, placed through their frames' transforms, stand where a truth
    frame within one camera frame of ``stamp_s`` put every robot (to 1 um)."""
    robots = client.robots()
    if (
        len(robots) != 4
        or any(m["source"] != "truth" for m, _ in robots.values())
        or not all(client.has_frame(e.frame_id) for _, e in robots.values())
    ):
        return False
    drawn = {
        r: tuple(client.to_world(e, e.cylinders[0].pose.position)[:2])
        for r, (_, e) in robots.items()
    }
    for truth in truths:
        if abs(truth.stamp_s - stamp_s) <= FRAME_PERIOD_S:
            true = dict(zip(truth.ids.tolist(), truth.xy_m.tolist(), strict=True))
            if set(true) == set(drawn) and all(
                np.hypot(true[r][0] - x, true[r][1] - y) < 1e-6 for r, (x, y) in drawn.items()
            ):
                return True
    return False


@pytest.mark.slow
def test_a_foxglove_client_watches_a_4_robot_swarm_and_its_kill(
    tmp_path, zenoh_router, swarm, inbox
):
    truths = inbox(truth_key(swarm), TruthFrame.decode)
    port = free_loopback_port()
    out = tmp_path / "run"
    scenario = scenario_file(
        tmp_path, swarm, f'\n[[events]]\naction = "kill"\nrobot = {KILLED}\nat_s = {KILL_AT_S}\n'
    )
    run = start_run(
        scenario,
        out,
        "--connect",
        zenoh_router.endpoint,
        "--view",
        "--view-port",
        str(port),
        "--time-scale",
        "2",
    )
    try:
        wait_for(
            lambda: f"live view: ws://127.0.0.1:{port}" in run.output(),
            DEADLINE_S,
            "the launcher's live view line",
            abort=lambda: run.popen.poll(),
        )
        matched = kill_logged = lost_drawn = False
        shown = ClientScene()
        with FoxgloveClient(f"ws://127.0.0.1:{port}") as client:
            assert client.server_info["name"] == f"anicov {swarm}"
            client.wait_for_channels(TOPICS, 30.0)
            schemas = {client.channels[t]["schemaName"] for t in TOPICS}
            assert schemas == FOXGLOVE_SCHEMAS | {"anicov.SwarmMetrics"}
            client.subscribe(sorted(TOPICS))
            for topic, _, message in client.messages(DEADLINE_S):
                if topic == "/scene":
                    shown.apply_scene(message)
                    robots = shown.robots()
                    lost_drawn = lost_drawn or (
                        kill_logged and KILLED in robots and robots[KILLED][0]["alive"] == "false"
                    )
                elif topic == "/tf":
                    shown.apply_transforms(message)
                elif topic == "/swarm":  # the frame's last message: its scene is complete
                    matched = matched or matches_truth(shown, message["t_s"], truths.messages())
                elif topic == "/events":
                    kill_logged = kill_logged or message.message.startswith(f"kill robot {KILLED}")
                if matched and kill_logged and lost_drawn:
                    break
    finally:
        code = run.wait(RUN_TIMEOUT_S)
    assert code == 0, run.output()[-4000:]
    assert_no_orphans(out)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["exit_codes"]["view"] == 0
    assert summary["failed_robots"] == [KILLED]
    view_log = (out / "logs" / "view.log").read_text()
    assert " ERROR " not in view_log, view_log[-4000:]  # e.g. a server callback that failed

    with (out / "foxglove.mcap").open("rb") as stream:  # the replay, written by the report
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        channels = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        assert {
            channels[t] for t in ("/scene", "/tf", "/detections", "/events")
        } == FOXGLOVE_SCHEMAS
        assert channels["/robot/0"] == "anicov.RobotMetrics"
        logs = [m.message for _, _, _, m in reader.iter_decoded_messages(topics=["/events"])]
        replayed = ClientScene()
        for _, _, _, scene in reader.iter_decoded_messages(topics=["/scene"]):
            replayed.apply_scene(scene)
    assert any(text.startswith(f"kill robot {KILLED}") for text in logs), logs
    assert replayed.robots()[KILLED][0]["alive"] == "false"


def test_a_secured_swarm_admits_the_view_as_its_read_only_user(tmp_path, spawn):
    swarm = "secured-view"
    endpoint = f"tls/{LOOPBACK}:{free_loopback_port()}"  # deploy.security's configs: mutual TLS
    credentials = tmp_path / "credentials"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "deploy.security",
            "--swarm",
            swarm,
            "--scenario",
            "paper-5.1",  # 4 robots: one user per process of its run
            "--out",
            str(credentials),
        ],
        check=True,
        cwd=REPO_ROOT,
        capture_output=True,
    )
    router = spawn(
        "deploy.cli",
        "router",
        "--listen",
        endpoint,
        "--config",
        credentials / "router.json5",
        name="router",
    )
    wait_for(
        lambda: "router listening" in router.stdout(), 30.0, "the secured router", abort=spawn.died
    )
    out = tmp_path / "run"
    run = start_run(
        scenario_file(tmp_path, swarm, "\n[security]\nenabled = true\n"),
        out,
        "--connect",
        endpoint,
        "--credentials",
        str(credentials),
        "--time-scale",
        "1",
    )
    try:
        port = free_loopback_port()
        view = spawn(
            "viewer",
            "--connect",
            endpoint,
            "--swarm",
            swarm,
            "--credentials",
            credentials,
            "--port",
            port,
            "--join-timeout",
            "0",
            name="view",
        )
        wait_for(lambda: "serving swarm" in view.stdout(), 60.0, "the viewer", abort=spawn.died)
        shown = ClientScene()
        with FoxgloveClient(f"ws://127.0.0.1:{port}") as client:
            client.wait_for_channels({"/scene"}, 30.0)
            client.subscribe(["/scene"])
            for _, _, scene in client.messages(DEADLINE_S):
                shown.apply_scene(scene)
                robots = shown.robots()
                if len(robots) == 4 and all(m["source"] == "truth" for m, _ in robots.values()):
                    break
    finally:
        run.signal(signal.SIGINT)  # Ctrl-C: the run stops cleanly
        run.wait(RUN_TIMEOUT_S)
    assert_no_orphans(out)
    assert view.stop() == 0


class _SeenSubscriptions(_Subscriptions):
    """The viewer's listener, also recording every topic a client subscribed to."""

    def __init__(self) -> None:
        super().__init__()
        self.seen: set[str] = set()

    def on_subscribe(self, client, channel) -> None:
        super().on_subscribe(client, channel)
        self.seen.add(channel.topic)


def test_a_client_subscribing_to_the_scene_asks_for_a_keyframe():
    context = foxglove.Context()
    outlet = Outlet(context)
    subscriptions = _SeenSubscriptions()
    server = foxglove.start_server(
        name="keyframes", host=LOOPBACK, port=0, context=context, server_listener=subscriptions
    )
    try:
        with FoxgloveClient(f"ws://{LOOPBACK}:{server.port}") as client:
            client.wait_for_channels({"/scene", "/tf", "/swarm"}, 10.0)
            client.subscribe(["/swarm"])  # no scene: no keyframe needed
            wait_for(lambda: "/swarm" in subscriptions.seen, 10.0, "the /swarm subscription")
            assert not subscriptions.keyframe_wanted()
            for topic in ("/scene", "/tf"):
                client.subscribe([topic])
                wait_for(subscriptions.keyframe_wanted, 10.0, f"the keyframe on {topic}")
                assert not subscriptions.keyframe_wanted()  # taken once
    finally:
        server.stop()
        outlet.close()


def one_line_failure(child, timeout_s: float) -> tuple[int, str]:
    """The viewer's exit code and its one line of stderr."""
    code = child.wait(timeout_s)
    lines = child.stderr().strip().splitlines()
    assert len(lines) == 1, child.stderr()
    return code, lines[0]


def test_a_wrong_swarm_is_bad_input(zenoh_router, spawn):
    view = spawn(
        "viewer",
        *zenoh_router.client_args,
        "--swarm",
        "nobody-here",
        "--port",
        free_loopback_port(),
        "--join-timeout",
        "2",
    )
    code, line = one_line_failure(view, 60.0)
    assert code == 2
    assert line.startswith("anicov view: nothing heard from swarm 'nobody-here'"), line


def test_an_unreachable_router_fails(spawn):
    endpoint = f"tcp/{LOOPBACK}:{free_loopback_port()}"
    view = spawn("viewer", "--connect", endpoint, "--port", free_loopback_port())
    code, line = one_line_failure(view, 60.0)
    assert code == 1
    assert line.startswith(f"anicov view: cannot reach the Zenoh network at {endpoint}"), line


def test_a_port_in_use_fails(zenoh_router, spawn):
    with socket.socket() as taken:
        taken.bind((LOOPBACK, 0))
        taken.listen()
        port = taken.getsockname()[1]
        view = spawn("viewer", *zenoh_router.client_args, "--port", port)
        code, line = one_line_failure(view, 60.0)
    assert code == 1
    assert line.startswith(f"anicov view: cannot serve on 127.0.0.1:{port}: "), line
