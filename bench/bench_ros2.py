"""ROS 2 robots: pose-to-command latency on the robot side, and an agent's CPU per actuator.

1. **Latency** (``latency``): five static ROS 2 robots (``bench/ros2_fleet.py``) that jump
   between two configurations every half second and time the first changed Twist after
   each jump, driven by ``anicov run`` with ``[world] external = true``, over each
   transport. Beside it, the same loop over anicov's own wire: ``frame_to_command_s`` of a
   five-robot run with the world and the camera (a command's arrival minus its camera
   frame's, at the recorder), at the same tracker and control rates.
2. **CPU** (``cpu``): ``experiment-6.2`` (commands to the world on anicov's wire) and
   ``ros2-6.2`` over rclpy and over rmw_zenoh (commands as Twists), the same three
   robots at the same 30 Hz: each agent's CPU over the same window of the run, from
   ``/proc``.

Every rclpy process runs in a loopback-only network namespace. Needs root, ``ip`` and the
``ros2`` extra. Writes ``bench/results/ros2.json`` and ``ros2.md``::

    .venv/bin/python bench/bench_ros2.py
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from common import ROOT, git_state, machine_info  # puts the repository on sys.path

from bench.swarm import procfs
from deploy.router import free_loopback_endpoint
from deploy.run_child import LoopbackNamespace, start_run
from deploy.scenario import scenario_path
from deploy.waiting import wait_for

FLEET = Path(__file__).with_name("ros2_fleet.py")
CONFIGURATIONS = [  # (x, y, yaw) of the five robots in A and B: never at their centroids
    [[0.4, 0.4, 0.0], [1.6, 0.4, 1.0], [1.6, 1.6, 2.0], [0.4, 1.6, 3.0], [1.0, 1.0, 0.5]],
    [[0.6, 0.3, 0.2], [1.7, 0.7, 1.2], [1.3, 1.7, 2.2], [0.3, 1.3, 2.8], [1.1, 0.8, 0.7]],
]
SCENARIO = """
name = "bench-ros2-{transport}"
region = [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]]
sensor = {{ a = 2.0, b = 1.0, c = 1.0, theta = 0.0 }}
[robots]
poses = {poses}
[dynamics]
model = "single_integrator"
radius_m = 0.05
[agent]
gain_1_s = 1.0
control_rate_hz = {control_rate_hz}
pose_timeout_s = 0.5
converge_threshold_m = 0.001
buffered = false
actuator = "{actuator}"
[tracker]
frame_rate_hz = {frame_rate_hz}
{tracker}
[world]
{world}
{ros2}
[run]
max_time_s = {max_time_s}
stop_when_converged = false
agent_nice = 0
"""


def scenario_text(transport: str | None, rates: tuple[float, float], max_time_s: float) -> str:
    """The five-robot scenario: external ROS 2 robots over ``transport``, or (None) the world."""
    ros2 = transport is not None
    return SCENARIO.format(
        transport=transport or "wire",
        poses=[[x, y, yaw] for x, y, yaw in CONFIGURATIONS[0]],
        control_rate_hz=rates[1],
        frame_rate_hz=rates[0],
        actuator="ros2" if ros2 else "anicov",
        tracker='source = "ros2"' if ros2 else "noise = false",
        world="external = true" if ros2 else "physics_rate_hz = 200.0",
        ros2=f'[ros2]\ntransport = "{transport}"' if ros2 else "",
        max_time_s=max_time_s,
    )


def percentiles(values) -> dict:
    """p50, p99 and max of ``values`` (seconds) in milliseconds, and how many."""
    values = np.asarray(values, dtype=float)
    if not len(values):
        return {"p50_ms": None, "p99_ms": None, "max_ms": None, "samples": 0}
    return {
        "p50_ms": float(np.percentile(values, 50) * 1e3),
        "p99_ms": float(np.percentile(values, 99) * 1e3),
        "max_ms": float(values.max() * 1e3),
        "samples": int(len(values)),
    }


def latency_over_ros2(transport: str, rates, duration_s: float, folder: Path) -> dict:
    """Robot-side latencies of the jumping fleet driven over ``transport``."""
    folder.mkdir(parents=True)
    with LoopbackNamespace() as namespace:
        endpoint = free_loopback_endpoint()
        router = subprocess.Popen(
            [*namespace.prefix, sys.executable, "-m", "deploy.router", "--listen", endpoint],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        try:
            wait_for(lambda: "listening" in router.stdout.readline(), 30, "the bench router")
            scenario = folder / f"{transport}.toml"
            scenario.write_text(scenario_text(transport, rates, duration_s + 30))
            run = start_run(
                scenario, folder / transport, "--connect", endpoint, prefix=namespace.prefix
            )
            fleet = subprocess.run(
                [
                    *namespace.prefix,
                    sys.executable,
                    str(FLEET),
                    "--transport",
                    transport,
                    "--connect",
                    endpoint,
                    "--configurations",
                    json.dumps(CONFIGURATIONS),
                    "--duration-s",
                    str(duration_s),
                ],
                capture_output=True,
                text=True,
                check=True,
                cwd=ROOT,
                env={**os.environ, "PYTHONPATH": str(ROOT)},
            )
            run.stop(60)
        finally:
            router.send_signal(signal.SIGINT)
            router.wait(30)
    latencies = json.loads(fleet.stdout.strip().splitlines()[-1])["latencies_s"]
    return {"all": percentiles([x for robot in latencies for x in robot])} | {
        f"robot_{i}": percentiles(robot) for i, robot in enumerate(latencies)
    }


def latency_over_the_wire(rates, duration_s: float, folder: Path) -> dict:
    """``frame_to_command_s`` of the same five robots with the world and the camera."""
    folder.mkdir(parents=True)
    scenario = folder / "wire.toml"
    scenario.write_text(scenario_text(None, rates, duration_s))
    out = folder / "wire"
    run = start_run(scenario, out)
    assert run.wait(duration_s * 4 + 120) == 0, run.output()[-2000:]
    figures = json.loads((out / "summary.json").read_text())["frame_to_command_s"]
    return {
        "p50_ms": figures["p50"] * 1e3,
        "p99_ms": figures["p99"] * 1e3,
        "max_ms": figures["max"] * 1e3,
        "samples": figures["commands"],
    }


def agent_cpu(name: str, scenario: Path, folder: Path, window_s: tuple[float, float], prefix):
    """Mean CPU % of one core per agent over ``window_s`` (wall seconds after the start)."""
    out = folder / name
    run = start_run(scenario, out, "--max-time", str(window_s[1] + 5), prefix=prefix)
    wait_for(lambda: "started world" in run.output(), 120, f"{name}: the world")
    time.sleep(window_s[0])  # bench: a fixed window of the run, not a test condition
    pids = {k: v for k, v in procfs.find_processes(out).items() if k.startswith("agent")}
    print(name, "agents found:", sorted(pids), flush=True)
    before = procfs.cpu_snapshot(pids)
    time.sleep(window_s[1] - window_s[0])
    after = procfs.cpu_snapshot(pids)
    run.wait(300)
    use = procfs.cpu_percent(before, after)
    return {
        "agents": len(use),
        "cpu_pct_per_agent": float(np.mean([u.cpu_pct for u in use.values()])),
    }


def main(argv: list[str] | None = None) -> int:
    """Run the benchmarks and write their results."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration-s", type=float, default=30.0)
    parser.add_argument("--out-dir", type=Path, default=ROOT / "bench" / "results")
    parser.add_argument(
        "--rates",
        type=float,
        nargs="*",
        default=[30.0, 100.0],
        metavar="HZ",
        help="tracker and control rates of the latency runs, one run each",
    )
    args = parser.parse_args(argv)
    results = {
        "machine": machine_info(),
        "git": git_state(),
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
        "command": " ".join(["python", *sys.argv]),
        "latency": {},
        "cpu": {},
    }
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for rates in ((hz, hz) for hz in args.rates):
            key = f"tracker {rates[0]:g} Hz, control {rates[1]:g} Hz"
            results["latency"][key] = {
                "anicov wire (frame to command, recorder)": latency_over_the_wire(
                    rates, args.duration_s, folder / f"wire-{rates[0]:g}"
                ),
                **{
                    f"ROS 2 {t} (pose to Twist, robot)": latency_over_ros2(
                        t, rates, args.duration_s, folder / f"{t}-{rates[0]:g}"
                    )["all"]
                    for t in ("rclpy", "rmw_zenoh")
                },
            }
            print(json.dumps({key: results["latency"][key]}, indent=1), flush=True)
        runs = {}  # the shipped scenarios, run for the whole window (no stop at convergence)
        for name, shipped, transport in (
            ("experiment-6.2 (anicov actuator)", "experiment-6.2", None),
            ("ros2-6.2 (rclpy actuator)", "ros2-6.2", "rclpy"),
            ("ros2-6.2 (rmw_zenoh actuator)", "ros2-6.2", "rmw_zenoh"),
        ):
            text = scenario_path(shipped).read_text()
            text = text.replace("stop_when_converged = true", "stop_when_converged = false")
            if transport is not None:
                text = text.replace('transport = "rclpy"', f'transport = "{transport}"')
            runs[name] = folder / f"cpu-{shipped}-{transport}.toml"
            runs[name].write_text(text)
        for name, scenario in runs.items():
            with LoopbackNamespace() as namespace:
                results["cpu"][name] = agent_cpu(
                    name.split()[0] + name.split()[1],
                    scenario,
                    folder,
                    (3.0, 13.0),
                    namespace.prefix,
                )
            print(name, results["cpu"][name], flush=True)
    text = markdown(results)
    print(text)
    (args.out_dir / "ros2.json").write_text(json.dumps(results, indent=1) + "\n", encoding="utf-8")
    (args.out_dir / "ros2.md").write_text(text, encoding="utf-8")
    return 0


def markdown(results: dict) -> str:
    """The results as the tables of ``bench/results/ros2.md``."""
    lines = [
        "# ROS 2 robots: latency and CPU (`bench/bench_ros2.py`)",
        "",
        f"Command: `{results['command']}`, {results['date']}; machine: "
        f"{results['machine']['cpu']}, {results['machine']['usable_cpus']} CPUs, load "
        f"{results['machine']['load_average']}.",
        "",
    ]
    for key, rows in results["latency"].items():
        lines += [
            f"## Pose to command, N = 5, {key}",
            "",
            "| path | p50 ms | p99 ms | max ms | samples |",
            "|---|---:|---:|---:|---:|",
        ]
        for path, f in rows.items():
            figures = " | ".join(f"{f[k]:.1f}" for k in ("p50_ms", "p99_ms", "max_ms"))
            lines.append(f"| {path} | {figures} | {f['samples']} |")
        lines.append("")
    lines += [
        "## An agent's CPU, 3 robots at 30 Hz",
        "",
        "| run | CPU % of a core per agent | ratio |",
        "|---|---:|---:|",
    ]
    base = next(iter(results["cpu"].values()))["cpu_pct_per_agent"]
    for name, f in results["cpu"].items():
        lines.append(
            f"| {name} | {f['cpu_pct_per_agent']:.2f} | {f['cpu_pct_per_agent'] / base:.2f} |"
        )
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    raise SystemExit(main())
