"""Benchmark of the live view (``anicov view``): its own CPU, and what it costs a swarm.

1. **The viewer alone at N robots** (default 100). The benchmark process hosts a Zenoh
   router on a free loopback port; one publisher process (this script, ``--child-publish``)
   sends a swarm's wire traffic at the rates of a real run: the world's truth at 100 Hz,
   the camera's pose tiles at 30 frames/s (tiles of about four robots), every agent's
   status at 5 Hz (a six-vertex cell each), N liveliness tokens; the robots circle, so
   every frame moves and turns every robot (its two transforms) and every status moves
   the line from its position to its centroid (an entity). ``python -m viewer`` joins
   with the view config of that region and sensor at ``--rate`` (default 10 Hz) while a
   Foxglove client in this process (:class:`ViewClient`: the SDK's WebSocket protocol,
   counting what it receives) watches. The viewer's CPU (utime + stime from
   ``/proc/PID/stat``, % of one core) is measured over three windows, each after a
   warm-up: the client subscribed to what the shipped layout shows (:data:`LAYOUT_TOPICS`:
   the scene, transforms, detections, swarm metrics, events and robots 0-3, as the
   Foxglove app subscribes to what its panels use), then to every channel (each robot's
   metrics too: the worst case), then no client at all (the viewer then builds no frames).
   The publisher isolates the viewer's own cost: no agent, world or tracker competes.
   The viewer's main-thread work is also timed in this process (:func:`main_thread_cost`,
   thread CPU time, less sensitive to the machine's other load), split into decoding,
   applying, building the frame and logging it.
2. **A swarm with and without the viewer** (``--swarm-n``, default 60): ``bench_swarm.py
   --sizes N`` twice, without and with ``--view`` (the launcher's ``anicov run --view``
   and a :class:`ViewClient` subscribed to every channel), each writing its own results
   (``bench/results/view-swarm-off.*``, ``view-swarm-on.*``); their control rates, p99
   frame-to-command latencies and the viewer's CPU are summarised here.

The machine is shared with other work: the load average and the CPU used outside the
measured processes are reported with every window.

Run from the repository root (about 5 minutes with the swarm part)::

    .venv/bin/python bench/bench_view.py

It prints the figures and writes ``bench/results/view.json`` and ``bench/results/view.md``.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import json
import logging
import math
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # run as a script from anywhere
    sys.path.insert(0, str(ROOT))

from bench.common import machine_info  # noqa: E402
from bench.swarm import procfs  # noqa: E402
from deploy.router import free_loopback_port  # noqa: E402
from deploy.waiting import wait_for  # noqa: E402

SWARM = "bench-view"
DENSITY_PER_M2 = 0.6  # bench_swarm's
SENSOR = {"a": 2.0, "b": 1.0, "c": 1.0, "theta": -math.pi / 6}
TRUTH_HZ, CAMERA_HZ, STATUS_HZ = 100.0, 30.0, 5.0
ORBIT_M, ORBIT_PERIOD_S = 0.2, 20.0
SUBPROTOCOL = "foxglove.sdk.v1"
LAYOUT_TOPICS = frozenset(
    {"/scene", "/tf", "/detections", "/swarm", "/events", *(f"/robot/{r}" for r in range(4))}
)


# -- the publisher (child process) -------------------------------------------------------------


def layout(n: int) -> tuple[float, np.ndarray, float]:
    """Region side (m), the robots' orbit centres (n, 2) on a grid, grid spacing (m)."""
    side = math.sqrt(n / DENSITY_PER_M2)
    per_row = math.ceil(math.sqrt(n))
    spacing = side / per_row
    grid = (np.arange(per_row) + 0.5) * spacing
    centres = np.array([(x, y) for y in grid for x in grid])[:n]
    return side, centres, spacing


def cell_around(x: float, y: float, half: float) -> list[list[float]]:
    """A six-vertex cell of half-width ``half`` (m) around (x, y)."""
    return [
        [x - half, y - half],
        [x, y - half],
        [x + half, y - half],
        [x + half, y + half],
        [x, y + half],
        [x - half, y + half],
    ]


def traffic(n: int):
    """The wire traffic of N robots, one truth period (10 ms) at a time.

    Yields lists of ``(key, payload)``: the truth frame, every pose tile of a camera frame
    when one is due, and the statuses due (robots staggered so that each reports at 5 Hz).
    """
    from anicov.wire import PoseFrame, Status, TileGrid, TruthFrame, pose_key, status_key, truth_key

    side, centres, spacing = layout(n)
    grid = TileGrid.from_bounds((0.0, 0.0, side, side), side / max(1, round(math.sqrt(n) / 2)))
    phases = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    every = round(TRUTH_HZ / STATUS_HZ)
    step = frame = 0
    while True:
        t_s = step / TRUTH_HZ
        angle = phases + 2 * math.pi * t_s / ORBIT_PERIOD_S
        xy = centres + ORBIT_M * np.column_stack([np.cos(angle), np.sin(angle)])
        heading = angle + math.pi / 2
        out = [
            (
                truth_key(SWARM),
                TruthFrame(
                    stamp_s=t_s,
                    seq=step,
                    radius_m=0.05,
                    ids=list(range(n)),
                    x_m=xy[:, 0],
                    y_m=xy[:, 1],
                    theta_rad=heading,
                ).encode(),
            )
        ]
        if t_s * CAMERA_HZ >= frame:
            owner = grid.tiles_of(xy)
            for tile in grid.all_tiles():
                here = np.flatnonzero((owner[:, 0] == tile[0]) & (owner[:, 1] == tile[1]))
                out.append(
                    (
                        pose_key(SWARM, *tile),
                        PoseFrame(
                            stamp_s=t_s,
                            seq=frame,
                            tile=tile,
                            ids=here.tolist(),
                            x_m=xy[here, 0],
                            y_m=xy[here, 1],
                            theta_rad=heading[here],
                        ).encode(),
                    )
                )
            frame += 1
        for robot in range(step % every, n, every):
            x, y = centres[robot]
            out.append(
                (
                    status_key(SWARM, robot),
                    Status(
                        robot=robot,
                        seq=step,
                        stamp_s=t_s,
                        position=xy[robot],
                        centroid=(x, y),
                        mass=spacing**2,
                        cost=0.1,
                        cell=cell_around(x, y, spacing / 2),
                        neighbours=[(robot + k) % n for k in (1, 2, 3, 4, 5, 6)],
                        certified=True,
                        converged=False,
                        stale=False,
                        drops={},
                        rate_hz=12.0,
                    ).encode(),
                )
            )
        yield out
        step += 1


def publish(endpoint: str, n: int, duration_s: float) -> int:
    """Send N robots' wire traffic (:func:`traffic`) for ``duration_s`` (the child)."""
    import zenoh

    from anicov.runtime import Ticker
    from anicov.wire import alive_key
    from anicov.wire.session import make_config

    stop = threading.Event()
    with zenoh.open(make_config("client", connect=[endpoint])) as session:
        tokens = [session.liveliness().declare_token(alive_key(SWARM, r)) for r in range(n)]
        publishers: dict = {}
        print("publishing", flush=True)
        ticker = Ticker(1 / TRUTH_HZ)
        start = time.monotonic()
        for messages in traffic(n):
            if not ticker.wait(stop) or time.monotonic() - start >= duration_s:
                break
            for key, payload in messages:
                if key not in publishers:
                    publishers[key] = session.declare_publisher(key)
                publishers[key].put(payload)
        for token in tokens:
            token.undeclare()
    return 0


def main_thread_cost(n: int, rate_hz: float, ticks: int) -> dict:
    """The viewer's main-thread work per scene tick, in this process, in thread CPU time.

    Thread CPU time is less sensitive to the machine's other load than the process's
    CPU. The same steps as :mod:`viewer.node` (the newest payload of each key decoded,
    applied, a frame built and logged, here into an in-memory MCAP), on :func:`traffic`.
    Not counted: Zenoh's receiving threads and the WebSocket server's.
    """
    import io

    import foxglove

    from anicov.wire import DropCounter, PoseFrame, Status, TruthFrame
    from viewer.config import view_config_from_dict
    from viewer.outlet import Outlet
    from viewer.scene import SwarmScene

    side, _, _ = layout(n)
    scene = SwarmScene(view_config_from_dict(view_config(n, side)))
    context = foxglove.Context()
    outlet = Outlet(context)
    writer = foxglove.open_mcap(io.BytesIO(), context=context)
    drops = DropCounter(logging.getLogger("bench"))
    kinds = {"truth": TruthFrame, "poses": PoseFrame, "status": Status}
    stream = traffic(n)
    per_tick = round(TRUTH_HZ / rate_hz)
    batches = []
    for _ in range(ticks + 50):
        newest: dict[str, bytes] = {}
        for _ in range(per_tick):
            newest.update(next(stream))
        batches.append(newest)
    parts = ("decode", "apply", "frame", "log")
    cpu = {part: [] for part in parts}
    for tick, newest in enumerate(batches):
        time_ns = tick * round(1e9 / rate_hz)
        clock = [time.thread_time()]
        messages = [
            drops.decode(kinds[key.split("/")[2]], payload, key) for key, payload in newest.items()
        ]
        clock.append(time.thread_time())
        for message in messages:
            if isinstance(message, Status):
                outlet.robot(scene.on_status(message, time_ns), time_ns)
            elif isinstance(message, PoseFrame):
                scene.on_poses(message, time_ns)
            else:
                scene.on_truth(message, time_ns)
        scene.take_logs()
        clock.append(time.thread_time())
        frame = scene.frame(time_ns)
        clock.append(time.thread_time())
        outlet.frame(frame, time_ns)
        clock.append(time.thread_time())
        for part, t0, t1 in zip(parts, clock, clock[1:], strict=False):
            cpu[part].append(1e3 * (t1 - t0))
    writer.close()
    # after 50 ticks: the trails and caches are full
    ms = {part: float(np.median(values[50:])) for part, values in cpu.items()}
    total = np.sum([values[50:] for values in cpu.values()], axis=0)
    return {
        "n": n,
        "rate_hz": rate_hz,
        "ticks": ticks,
        "ms_per_tick": ms,
        "total_ms_per_tick": {
            "median": float(np.median(total)),
            "p90": float(np.percentile(total, 90)),
        },
        "cpu_pct_at_rate": float(np.median(total)) * rate_hz / 10,
        "load_average": list(os.getloadavg()),
    }


def view_config(n: int, side: float) -> dict:
    """The view config of the synthetic swarm (:mod:`viewer.config`)."""
    return {
        "region": [[0, 0], [side, 0], [side, side], [0, side]],
        "density": {"kind": "uniform", "value": 1.0},
        "sensors": [SENSOR] * n,
        "cells": "exact",
    }


# -- a Foxglove client ------------------------------------------------------------------------


class ViewClient:
    """A Foxglove WebSocket client in a thread, counting the messages and bytes received.

    It subscribes to the channels the viewer advertises (also those advertised later).

    Parameters
    ----------
    url : str
        ``ws://HOST:PORT``; connection attempts are retried until :meth:`stop`.
    topics : set of str, optional
        Subscribe to these topics only (default: every channel).
    """

    def __init__(self, url: str, topics: frozenset[str] | None = None) -> None:
        self.url = url
        self.topics = topics
        self.messages = 0
        self.bytes = 0
        self.connected = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="view-client", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        from websockets.exceptions import ConnectionClosed
        from websockets.sync.client import connect

        while not self._stop.is_set():
            try:
                with connect(self.url, subprotocols=[SUBPROTOCOL], open_timeout=5) as socket:
                    self.connected.set()
                    subscribed = 0
                    while not self._stop.is_set():
                        try:
                            raw = socket.recv(timeout=0.2)
                        except TimeoutError:
                            continue
                        if isinstance(raw, bytes):
                            self.messages += 1
                            self.bytes += len(raw)
                            continue
                        message = json.loads(raw)
                        if message.get("op") == "advertise":
                            subscriptions = []
                            for channel in message["channels"]:
                                if self.topics is not None and channel["topic"] not in self.topics:
                                    continue
                                subscribed += 1
                                subscriptions.append({"id": subscribed, "channelId": channel["id"]})
                            if subscriptions:
                                socket.send(
                                    json.dumps({"op": "subscribe", "subscriptions": subscriptions})
                                )
                return
            except (OSError, ConnectionClosed, TimeoutError):
                self._stop.wait(0.5)

    def stop(self) -> None:
        """Disconnect and end the thread."""
        self._stop.set()
        self._thread.join(timeout=10)


# -- measuring ----------------------------------------------------------------------------------


def window(pids: dict[str, int], seconds: float) -> dict:
    """CPU % of one core of each of ``pids`` over ``seconds``, and the machine's."""
    machine_before = procfs.machine_cpu()
    before = procfs.cpu_snapshot(pids)
    time.sleep(seconds)  # the measurement window itself
    after = procfs.cpu_snapshot(pids)
    machine_after = procfs.machine_cpu()
    use = procfs.cpu_percent(before, after)
    cpu = {name: process.cpu_pct for name, process in use.items()}
    busy = procfs.busy_pct(machine_before, machine_after)
    return {
        "cpu_pct": cpu,
        "viewer_threads_pct": use["viewer"].threads_pct if "viewer" in use else {},
        "machine_busy_pct": busy,
        "foreign_cpu_pct": busy - sum(cpu.values()),
        "load_average": list(os.getloadavg()),
        "seconds": machine_after[0] - machine_before[0],
    }


def viewer_alone(n: int, rate_hz: float, warmup_s: float, window_s: float, log) -> dict:
    """Part 1: the viewer on N robots' synthetic traffic; its CPU with and without a client."""
    from deploy.router import open_router

    side, _, _ = layout(n)
    session, (endpoint,) = open_router()
    port = free_loopback_port()
    with (
        tempfile.TemporaryDirectory(prefix="bench-view-") as scratch,
        session,
        contextlib.ExitStack() as stack,
    ):
        config = Path(scratch) / "view.json"
        config.write_text(json.dumps(view_config(n, side)))
        duration_s = 30 + 3 * warmup_s + 3 * window_s
        publisher = subprocess.Popen(
            [
                sys.executable,
                str(Path(__file__).resolve()),
                "--child-publish",
                endpoint,
                "--n",
                str(n),
                "--duration",
                str(duration_s),
            ],
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        stack.callback(publisher.wait, 30)
        stack.callback(publisher.terminate)
        assert publisher.stdout.readline().strip() == "publishing", "publisher did not start"
        viewer = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "viewer",
                "--connect",
                endpoint,
                "--swarm",
                SWARM,
                "--port",
                str(port),
                "--rate",
                str(rate_hz),
                "--view-config",
                str(config),
            ],
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        stack.callback(viewer.wait, 30)
        stack.callback(viewer.terminate)
        assert "serving swarm" in viewer.stdout.readline(), "viewer did not start"
        log(
            f"  viewer at N = {n}, {rate_hz:g} Hz: three windows of {window_s:g} s (layout "
            f"topics, every channel, no client), each after {warmup_s:g} s"
        )
        pids = {"viewer": viewer.pid, "publisher": publisher.pid, "bench": os.getpid()}
        windows = {}
        for label, topics in (("layout", LAYOUT_TOPICS), ("every_channel", None)):
            client = ViewClient(f"ws://127.0.0.1:{port}", topics)
            wait_for(client.connected.is_set, 30, "the client's connection")
            time.sleep(warmup_s)  # the trails fill, the caches settle
            received0 = (client.messages, client.bytes)
            watched = windows[label] = window(pids, window_s)
            watched["client_messages_per_s"] = (client.messages - received0[0]) / watched["seconds"]
            watched["client_kbytes_per_s"] = (
                (client.bytes - received0[1]) / watched["seconds"] / 1e3
            )
            client.stop()
        time.sleep(warmup_s)
        windows["no_client"] = window(pids, window_s)
    return {"n": n, "rate_hz": rate_hz, "region_side_m": side, "windows": windows}


def swarm_pair(n: int, log) -> dict:
    """Part 2: bench_swarm at N without and with the viewer; their figures."""
    figures = {}
    for label, flags in (("off", []), ("on", ["--view"])):
        name = f"view-swarm-{label}"
        command = [
            sys.executable,
            str(ROOT / "bench" / "bench_swarm.py"),
            "--sizes",
            str(n),
            "--profile-sizes",
            "--model-sizes",
            "--results-name",
            name,
            *flags,
        ]
        log(f"  swarm N = {n}, viewer {label}: {' '.join(command[1:])}")
        subprocess.run(command, cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
        report = json.loads((ROOT / "bench" / "results" / f"{name}.json").read_text())
        (run,) = report["runs"]
        if "error" in run:
            figures[label] = {"error": run["error"]}
            continue
        scoped = run["groups"]["scoped"]
        figures[label] = {
            "command": report["command"],
            "rate_hz": scoped["rate_hz"],
            "latency_ms": scoped["latency_ms"],
            "healthy": run["healthy"],
            "frames_per_s": run["tracker_stream"]["frames_per_s"],
            "view_cpu_pct": run["others"].get("view", {}).get("cpu_pct"),
            "machine_busy_pct": run["machine_busy_pct"],
            "foreign_cpu_pct": run["foreign_cpu_pct"],
            "load_average": run["load_average_window_end"],
        }
    return figures


def format_report(report: dict) -> str:
    """The Markdown of ``report`` (what :func:`main` builds).

    The viewer alone (CPU in % of one core per window), its main-thread cost per scene
    tick (ms), and, if run, the swarm with and without the viewer (rates in Hz, latency in
    ms, CPU in %).
    """
    m, alone = report["machine"], report["viewer"]
    lines = [
        "# Live view benchmark (`anicov view`)",
        "",
        f"Command: `{report['command']}`  ",
        f"Date (UTC): {report['date_utc']}  ",
        f"Machine: {m['cpu']}, {m['logical_cpus']} logical CPUs, {m['platform']}, Python "
        f"{m['python']}, foxglove-sdk {m['versions']['foxglove-sdk']}, eclipse-zenoh "
        f"{m['versions']['eclipse-zenoh']}; shared with other work (load averages below).",
        "",
        f"## The viewer alone: N = {alone['n']}, scene at {alone['rate_hz']:g} Hz",
        "",
        f"Synthetic traffic from one publisher process (truth {TRUTH_HZ:g} Hz, camera "
        f"{CAMERA_HZ:g} frames/s, statuses {STATUS_HZ:g} Hz per robot, every robot moving), "
        f"region {alone['region_side_m']:.1f} m square. CPU in % of one core (goal: the "
        "viewer <= 10 %); the machine's busy CPU is the scheduler's count of every task "
        "(`bench.swarm.procfs.machine_cpu`), other CPU what the three processes did not use.",
        "",
        "| window | viewer CPU % | viewer by thread % | publisher CPU % | client received "
        "| machine busy % | other CPU % | load average (1, 5, 15 min) |",
        "|---|---:|---|---:|---|---:|---:|---|",
    ]
    for label, key in (
        ("client subscribed to the layout's topics", "layout"),
        ("client subscribed to every channel", "every_channel"),
        ("no client (no frames built)", "no_client"),
    ):
        w = alone["windows"][key]
        received = (
            f"{w['client_messages_per_s']:.0f} msg/s, {w['client_kbytes_per_s']:.0f} kB/s"
            if "client_messages_per_s" in w
            else "-"
        )
        threads = ", ".join(
            f"{group} {pct:.1f}"
            for group, pct in sorted(w.get("viewer_threads_pct", {}).items(), key=lambda g: -g[1])
            if pct >= 0.05
        )
        lines.append(
            f"| {label} | {w['cpu_pct']['viewer']:.1f} | {threads or '-'}"
            f" | {w['cpu_pct']['publisher']:.1f}"
            f" | {received} | {w['machine_busy_pct']:.0f} | {w['foreign_cpu_pct']:.0f} "
            f"| {', '.join(f'{x:.1f}' for x in w['load_average'])} |"
        )
    cost = report["main_thread"]
    parts = ", ".join(f"{part} {ms:.2f} ms" for part, ms in cost["ms_per_tick"].items())
    lines += [
        "",
        f"The viewer's main-thread work per scene tick, in one process and in thread "
        f"CPU time (the same steps on the same traffic: the newest payload of each key "
        f"decoded, applied, a frame built and logged; without Zenoh's receiving threads "
        f"and the WebSocket server's), median of {cost['ticks']} ticks: {parts}; total "
        f"{cost['total_ms_per_tick']['median']:.1f} ms (p90 "
        f"{cost['total_ms_per_tick']['p90']:.1f} ms), {cost['cpu_pct_at_rate']:.1f} % of "
        f"a core at {cost['rate_hz']:g} Hz (load average "
        f"{', '.join(f'{x:.1f}' for x in cost['load_average'])}).",
    ]
    swarm = report.get("swarm")
    if swarm:
        lines += [
            "",
            f"## A swarm of N = {report['swarm_n']} with and without the viewer",
            "",
            "`bench/bench_swarm.py` (its README: agents at 12 Hz, camera 30 frames/s); "
            "rate median / min over the agents, frame-to-command latency over all their "
            "commands. With the viewer: `anicov run --view` and a Foxglove client "
            "subscribed to every channel.",
            "",
            "| viewer | rate Hz med / min | latency ms p50 / p99 | camera frames/s "
            "| viewer CPU % | machine busy % | other CPU % | load average |",
            "|---|---|---|---:|---:|---:|---:|---|",
        ]
        for label in ("off", "on"):
            s = swarm[label]
            if "error" in s:
                lines.append(f"| {label} | failed: {s['error']} | | | | | | |")
                continue
            view = "-" if s["view_cpu_pct"] is None else f"{s['view_cpu_pct']:.1f}"
            lines.append(
                f"| {label} | {s['rate_hz']['median']:.1f} / {s['rate_hz']['min']:.1f} | "
                f"{s['latency_ms']['p50']:.0f} / {s['latency_ms']['p99']:.0f} | "
                f"{s['frames_per_s']:.1f} | {view} | {s['machine_busy_pct']:.0f} | "
                f"{s['foreign_cpu_pct']:.0f} | "
                f"{', '.join(f'{x:.1f}' for x in s['load_average'])} |"
            )
        lines += [
            "",
            "Commands: "
            + "; ".join(f"`{swarm[k]['command']}`" for k in ("off", "on") if "command" in swarm[k]),
        ]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark with the command-line arguments ``argv``; the exit status.

    Measures the viewer alone, its main-thread cost and (unless ``--swarm-n 0``) the
    swarm with and without it; prints the report and writes ``view.json`` and ``view.md``
    to ``--out-dir``. With ``--child-publish ENDPOINT`` it is instead the publisher
    process of the synthetic traffic, for ``--duration`` seconds.
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=100, help="robots of the viewer-alone part")
    parser.add_argument("--rate", type=float, default=10.0, help="scene frames per second")
    parser.add_argument("--warmup", type=float, default=10.0, help="wall s before a window")
    parser.add_argument("--window", type=float, default=20.0, help="measurement window, s")
    parser.add_argument(
        "--swarm-n", type=int, default=60, help="robots of the swarm part (0: skip it)"
    )
    parser.add_argument("--out-dir", type=Path, default=ROOT / "bench" / "results")
    parser.add_argument("--child-publish", metavar="ENDPOINT", help=argparse.SUPPRESS)
    parser.add_argument("--duration", type=float, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child_publish:
        return publish(args.child_publish, args.n, args.duration)

    command = " ".join([".venv/bin/python", "bench/bench_view.py", *(argv or sys.argv[1:])])
    info = machine_info(("foxglove-sdk", "eclipse-zenoh"))
    print(
        f"machine: {info['cpu']}, {info['logical_cpus']} CPUs; load {os.getloadavg()[0]:.2f}",
        flush=True,
    )
    report = {
        "benchmark": "view",
        "command": command,
        "date_utc": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "machine": info,
        "viewer": viewer_alone(
            args.n, args.rate, args.warmup, args.window, lambda text: print(text, flush=True)
        ),
        "main_thread": main_thread_cost(args.n, args.rate, 200),
        "swarm_n": args.swarm_n,
    }
    if args.swarm_n:
        report["swarm"] = swarm_pair(args.swarm_n, lambda text: print(text, flush=True))
    text = format_report(report)
    print(text)
    args.out_dir.mkdir(parents=True, exist_ok=True)
    (args.out_dir / "view.json").write_text(json.dumps(report, indent=1) + "\n", encoding="utf-8")
    (args.out_dir / "view.md").write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
