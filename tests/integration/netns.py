"""Lossy and slow links for integration tests and benchmarks: every agent in its own
network namespace, behind its own emulated link to the root namespace.

    root namespace: router (tcp/127.0.0.1:P and tcp/10.R.0.1:P), launcher, recorder,
                    world, tracker                      (loopback: the lab's wired side)
          |  one link per agent, impaired by tests/integration/linkem.py
    namespace acv-<tag>-<i>: agent i, connecting to tcp/10.R.0.1:P   (the robot's radio)

What the link model does, in which order, and why it is a userspace emulator and not
``tc netem`` (this kernel has no ``sch_netem``): :mod:`tests.integration.linkem`. The
profiles (:data:`PROFILES`) impair both directions of every agent's link alike (but
``one-slow``, where only robot 0's is). ``ANICOV_NETNS_RATE_BIT_S`` changes the cap of the
rate profiles (default 64 kbit/s), to explore.

- :class:`Network`: the namespaces, devices, addresses and router, as a context manager
  that always removes them (namespaces of the tag are deleted even after a crash: a
  later :func:`remove_namespaces` with the same tag finds them).
- :func:`run_scenario`: ``anicov run`` itself (:class:`deploy.launcher.Launcher`), with
  each agent started as ``ip netns exec acv-<tag>-<i> python -m agents ...`` and
  connecting to the router's address on its link; everything else is the launcher's
  (start order, schedule, kills, stop, recording, ``summary.json``).
- :func:`link_figures`: what the links did to the messages, from ``run.mcap``: control
  loop latency (camera exposure to the command's arrival), status latency, lost
  commands, spurious liveliness losses.

- :func:`outcome`: a run of :data:`SCENARIO` against the centralized math.

``python -m tests.integration.netns [SCENARIO] [--kill] --profile NAME --out DIR`` does one
run (default: :data:`SCENARIO`, with ``--kill`` its robot 5 SIGKILLed at convergence),
writes ``DIR/netns-result.json`` and prints its figures (the tests and
``bench/bench_faults.py`` run it). Needs root, ``ip`` (iproute2) and ``/dev/net/tun``:
:func:`unavailable` says what is missing.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import time
import uuid
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from deploy.waiting import wait_for
from tests.integration.linkem import READY_LINE, Direction

REPO_ROOT = Path(__file__).resolve().parents[2]
NETNS_PREFIX = "acv-"
ROUTER_READY = "router listening on"
READY_TIMEOUT_S = 30.0
#: The router's log filter (unless ``RUST_LOG`` is set): Zenoh's one DEBUG line per link
#: that fails ("RX task failed: ... expired after 4000 milliseconds" for a lease, "...
#: Connection reset by peer" for a closed socket), which :func:`link_closures` reads.
ROUTER_LOG = "error,zenoh_transport::unicast::universal::link=debug"


@dataclass(frozen=True)
class Profile:
    """The impairments of every agent's link, each direction alike (robot 0's may differ)."""

    name: str
    link: Direction
    what: str
    robot_0: Direction | None = None

    def spec(self, robot: int) -> dict:
        """The JSON form of one direction of ``robot``'s link, for
        :mod:`~tests.integration.linkem`."""
        link = self.robot_0 if robot == 0 and self.robot_0 is not None else self.link
        return dataclasses.asdict(link)

    def max_transit_s(self) -> float:
        """The longest a packet that entered a link can still take to leave it, seconds:
        a full drop-tail buffer at the bottleneck rate, then the longest delay."""
        longest = 0.0
        for link in filter(None, (self.link, self.robot_0)):
            queue_s = link.queue_bytes * 8.0 / link.rate_bit_s if link.rate_bit_s else 0.0
            longest = max(longest, queue_s + link.delay_s + link.jitter_s)
        return longest


#: Per-agent bottleneck of the ``rate`` profiles, each direction (bench/faults.md has what
#: an agent of the test scenario sends and receives unimpaired).
RATE_BIT_S = int(os.environ.get("ANICOV_NETNS_RATE_BIT_S", 64_000))
#: Its drop-tail buffer: 0.5 s at that rate.
QUEUE_BYTES = RATE_BIT_S // 16

PROFILES = {
    profile.name: profile
    for profile in (
        Profile("clean", Direction(), "no impairment (the namespaces and the emulator only)"),
        Profile("loss", Direction(loss=0.10), "10 % packet loss each way"),
        Profile(
            "delay",
            Direction(delay_s=0.100, jitter_s=0.030),
            "100 +- 30 ms one-way delay each way (uniform, order kept)",
        ),
        Profile(
            "rate",
            Direction(rate_bit_s=RATE_BIT_S, queue_bytes=QUEUE_BYTES),
            f"{RATE_BIT_S // 1000} kbit/s per agent each way, {QUEUE_BYTES} B drop-tail buffer",
        ),
        Profile(
            "combined",
            Direction(
                loss=0.10,
                delay_s=0.100,
                jitter_s=0.030,
                rate_bit_s=RATE_BIT_S,
                queue_bytes=QUEUE_BYTES,
            ),
            "the three together",
        ),
        Profile(
            "one-slow",
            Direction(),
            f"robot 0 alone behind {RATE_BIT_S // 2000} kbit/s each way, the others unimpaired",
            Direction(rate_bit_s=RATE_BIT_S // 2, queue_bytes=QUEUE_BYTES // 2),
        ),
    )
}


#: The scenario of the tests and the benchmark: paper-5.2 cut to 8 robots over an 8 x 8
#: square with 2 x 2 pose tiles, starts spread over the square (seeded), so that a run
#: converges in about 10 simulated seconds unimpaired; the stop threshold is 2 cm.
SCENARIO = """\
# Impaired links (tests/integration/test_lossy_links.py, bench/bench_faults.py)
name = "lossy-links"
description = "paper-5.2 cut to 8 sensors (2, 1, 1, -pi/6) over an 8 x 8 square, 2 x 2 tiles"
region = [[0.0, 0.0], [8.0, 0.0], [8.0, 8.0], [0.0, 8.0]]
density = { kind = "uniform", value = 1.0 }
sensor = { a = 2.0, b = 1.0, c = 1.0, theta = -0.5235987755982988 }

[robots]
n = 8
seed = 3
box_m = [[0.5, 0.5], [7.5, 7.5]]
min_separation_m = 0.15

[dynamics]
model = "single_integrator"
radius_m = 0.05
max_speed_m_s = 1.0

[agent]
law = "single_integrator"
gain_1_s = 1.0
control_rate_hz = 10.0
pose_timeout_s = 1.0
converge_threshold_m = 0.02

[tracker]
frame_rate_hz = 30.0
noise = false
tile_size_m = 4.0
express_poses = true

[world]
physics_rate_hz = 100.0
truth_rate_hz = 50.0
command_timeout_s = 0.3

[run]
time_scale = 1.0
max_time_s = 120.0
stop_when_converged = true
converged_for_s = 2.0
startup_timeout_s = 180.0
"""
#: Appended to :data:`SCENARIO`: robot 5, in the middle, SIGKILLed once the swarm has
#: converged (as experiment-6.3); the run stops when the survivors have converged again.
#: Robot 5 because the survivors' descent ends in the same configuration from anywhere
#: within 15 cm of the converged one (checked centrally); without robot 0 or 3 (the bottom
#: ones) it ends in one of two local minima 2.7 % apart, depending on centimetres.
KILLED = 5
KILL_AT_CONVERGENCE = f"""
[[events]]
action = "kill"
robot = {KILLED}
at = "converged"
"""


def unavailable() -> str | None:
    """Why impaired links cannot be made here (a reason to skip), or None."""
    if not sys.platform.startswith("linux"):
        return "network namespaces need Linux"
    if os.geteuid() != 0:
        return "network namespaces need root"
    if shutil.which("ip") is None:
        return "no ip command (apt-get install iproute2)"
    try:
        os.close(os.open("/dev/net/tun", os.O_RDWR))
    except OSError as exc:
        return f"no usable /dev/net/tun ({exc})"
    probe = f"{NETNS_PREFIX}probe-{os.getpid()}"
    made = subprocess.run(["ip", "netns", "add", probe], capture_output=True, text=True)
    if made.returncode != 0:
        return f"cannot create a network namespace: {made.stderr.strip()}"
    subprocess.run(["ip", "netns", "del", probe], capture_output=True)
    return None


def _ip(*args: str) -> None:
    result = subprocess.run(["ip", *args], capture_output=True, text=True)
    if result.returncode != 0:
        raise RuntimeError(f"ip {' '.join(args)}: {result.stderr.strip()}")


def namespaces(tag: str) -> list[str]:
    """The namespaces of ``tag`` that exist now."""
    listed = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
    return [
        line.split()[0] for line in listed.splitlines() if line.startswith(f"{NETNS_PREFIX}{tag}-")
    ]


def remove_namespaces(tag: str) -> list[str]:
    """Delete the namespaces of ``tag``, SIGKILLing whatever still runs in them; their names.

    Only processes inside a namespace of this tag are signalled: nothing else on the
    machine is touched.
    """
    removed = []
    for name in namespaces(tag):
        pids = subprocess.run(
            ["ip", "netns", "pids", name], capture_output=True, text=True
        ).stdout.split()
        for pid in pids:
            try:
                os.kill(int(pid), signal.SIGKILL)
            except ProcessLookupError:
                pass
        subprocess.run(["ip", "netns", "del", name], capture_output=True)
        removed.append(name)
    return removed


def _free_subnet() -> int:
    """R of a 10.R.0.0/16 no interface uses (R in 200..254)."""
    used = subprocess.run(["ip", "-o", "-4", "addr"], capture_output=True, text=True).stdout
    free = [r for r in range(200, 255) if f" 10.{r}." not in used]
    if not free:
        raise RuntimeError("no free 10.R.0.0/16 for the links (R in 200..254)")
    return random.choice(free)


def _spawn(args: list[str], log_path: Path):
    from deploy.supervisor import Child, ProcessSpec  # dies with this process (PDEATHSIG)

    return Child(ProcessSpec(log_path.stem, tuple(args), log_path))


def _wait_for_line(child, line: str, timeout_s: float) -> None:
    wait_for(
        lambda: line in child.output(),
        timeout_s,
        f"{child.spec.name} to print {line!r}",
        abort=lambda: child.exit_code is not None and f"it exited with {child.exit_code}",
        details=lambda: child.output()[-2000:],
    )


class Network:
    """``n`` agent namespaces behind emulated links, and a router both sides can reach.

    Parameters
    ----------
    n : int
        Agents (one namespace and one link each).
    profile : Profile
    workdir : Path
        Where the emulator's spec, counts and the logs go.
    tag : str, optional
        Names the namespaces ``acv-<tag>-<i>`` and devices ``acv<tag>r<i>`` / ``a<i>``;
        at most 5 characters. Default: random.
    seed : int
        Seed of the emulator's losses and delays.
    router_config : Path, optional
        A json5 Zenoh config for the router (``anicov router --config``).
    listen_config : str
        Endpoint configuration of the router's listener on the agents' side, e.g.
        ``"so_sndbuf=4096"`` (``tcp/10.R.0.1:P#so_sndbuf=4096``); the agents' side only.

    Attributes (once entered)
    -------------------------
    router_local : str
        ``tcp/127.0.0.1:P``, for the processes of the root namespace.
    router_remote : str
        ``tcp/10.R.0.1:P``, for the agents.
    counts : dict
        After exit: the emulator's packet counts by ``<device>:<up|down>``.
    """

    def __init__(
        self,
        n: int,
        profile: Profile,
        workdir: Path,
        tag: str | None = None,
        seed: int = 0,
        router_config: Path | None = None,
        listen_config: str = "",
    ) -> None:
        self.n = n
        self.profile = profile
        self.workdir = Path(workdir)
        self.tag = tag or uuid.uuid4().hex[:5]
        if not re.fullmatch(r"[0-9a-z]{1,5}", self.tag):
            raise ValueError(f"tag: expected 1 to 5 of [0-9a-z], got {self.tag!r}")
        self.seed = seed
        self.router_config = router_config
        self.listen_config = listen_config
        self.counts: dict = {}
        self._emulator = None
        self._router = None
        self.router_local = self.router_remote = ""

    def namespace(self, robot: int) -> str:
        return f"{NETNS_PREFIX}{self.tag}-{robot}"

    def prefix(self, robot: int) -> list[str]:
        """The command prefix that runs a command in agent ``robot``'s namespace."""
        return ["ip", "netns", "exec", self.namespace(robot)]

    def device(self, robot: int, side: str) -> str:
        return f"acv{self.tag}{side}{robot}"

    def __enter__(self) -> Network:
        try:
            self._open()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _open(self) -> None:
        self.workdir.mkdir(parents=True, exist_ok=True)
        subnet = _free_subnet()
        root_ip = f"10.{subnet}.0.1"
        spec_path = self.workdir / "linkem-spec.json"
        spec_path.write_text(
            json.dumps(
                {
                    "seed": self.seed,
                    "stats": str(self.workdir / "linkem-counts.json"),
                    "links": [
                        {
                            "name": f"agent-{i}",
                            "root": self.device(i, "r"),
                            "ns": self.device(i, "a"),
                            "up": self.profile.spec(i),
                            "down": self.profile.spec(i),
                        }
                        for i in range(self.n)
                    ],
                },
                indent=1,
            )
        )
        self._emulator = _spawn(
            [sys.executable, "-m", "tests.integration.linkem", str(spec_path)],
            self.workdir / "linkem.log",
        )
        _wait_for_line(self._emulator, READY_LINE, READY_TIMEOUT_S)
        for i in range(self.n):
            ns, host = self.namespace(i), i + 2
            agent_ip = f"10.{subnet}.{host // 256}.{host % 256}"
            _ip("netns", "add", ns)
            _ip("-n", ns, "link", "set", "lo", "up")
            _ip("link", "set", self.device(i, "a"), "netns", ns)
            _ip(
                "-n",
                ns,
                "addr",
                "add",
                f"{agent_ip}/32",
                "peer",
                f"{root_ip}/32",
                "dev",
                self.device(i, "a"),
            )
            _ip("-n", ns, "link", "set", self.device(i, "a"), "up")
            _ip(
                "addr", "add", f"{root_ip}/32", "peer", f"{agent_ip}/32", "dev", self.device(i, "r")
            )
            _ip("link", "set", self.device(i, "r"), "up")
        from deploy.router import free_loopback_port

        port = free_loopback_port()
        self.router_local, self.router_remote = f"tcp/127.0.0.1:{port}", f"tcp/{root_ip}:{port}"
        config = ["--config", str(self.router_config)] if self.router_config else []
        remote = (
            f"{self.router_remote}#{self.listen_config}"
            if self.listen_config
            else self.router_remote
        )
        self._router = _spawn(
            [
                "env",
                f"RUST_LOG={os.environ.get('RUST_LOG', ROUTER_LOG)}",
                sys.executable,
                "-m",
                "deploy.cli",
                "router",
                "--listen",
                self.router_local,
                "--listen",
                remote,
                *config,
            ],
            self.workdir / "router.log",
        )
        _wait_for_line(self._router, ROUTER_READY, READY_TIMEOUT_S)

    def close(self) -> None:
        """Stop the router and the emulator, delete the namespaces (idempotent)."""
        for child in (self._router, self._emulator):
            if child is not None and child.exit_code is None:
                child.signal_group(signal.SIGINT)
                if child.wait(10.0) is None:
                    child.signal_group(signal.SIGKILL)
                    child.wait(5.0)
        self._router = self._emulator = None
        remove_namespaces(self.tag)
        counts = self.workdir / "linkem-counts.json"
        if counts.exists():
            self.counts = json.loads(counts.read_text())


def run_scenario(
    scenario_file: Path,
    out: Path,
    profile: Profile,
    tag: str | None = None,
    seed: int = 0,
    time_scale: float | None = None,
    max_time_s: float | None = None,
) -> tuple[int, dict | None, dict]:
    """``anicov run SCENARIO --out OUT`` with every agent behind a link of ``profile``.

    Returns
    -------
    (int, dict or None, dict)
        The launcher's exit code, ``summary.json`` (None if there is none) and the
        emulator's packet counts (also in ``OUT/links/``).
    """
    from deploy.graph import build, robot_of
    from deploy.launcher import Launcher
    from deploy.progress import Progress
    from deploy.run_folder import RunFolder
    from deploy.scenario import load_scenario

    scenario = load_scenario(scenario_file)
    changes = {
        key: value
        for key, value in (("time_scale", time_scale), ("max_time_s", max_time_s))
        if value is not None
    }
    if changes:
        scenario = dataclasses.replace(scenario, run=dataclasses.replace(scenario.run, **changes))
    folder = RunFolder(Path(out))
    swarm = scenario.swarm or f"{scenario.name}-{os.getpid()}-{time.strftime('%H%M%S')}"
    graph = build(scenario, swarm)
    folder.write_configs(scenario, graph)
    handler = logging.FileHandler(folder.log("launcher"))
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    logging.getLogger().addHandler(handler)
    logging.getLogger().setLevel(logging.INFO)
    try:
        with Network(scenario.n, profile, folder.root / "links", tag, seed) as network:

            class ImpairedLauncher(Launcher):
                def spec(self, name):
                    spec = super().spec(name)
                    robot = robot_of(name)
                    if robot is None:
                        return spec
                    argv = [
                        network.router_remote if arg == network.router_local else arg
                        for arg in spec.argv
                    ]
                    return dataclasses.replace(spec, argv=(*network.prefix(robot), *argv))

            code = ImpairedLauncher(
                scenario, graph, folder, [network.router_local], Progress(sys.stderr, False)
            ).execute()
    finally:
        logging.getLogger().removeHandler(handler)
        handler.close()
    summary_path = folder.root / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else None
    return code, summary, network.counts


def _percentiles(values, qs=(50, 99)) -> dict[str, float | None]:
    values = np.asarray(values, dtype=float)
    return {f"p{q}": (float(np.percentile(values, q)) if len(values) else None) for q in qs}


_ANSI = re.compile(r"\x1b\[[0-9;]*m")
_RX_FAILED = re.compile(r"^(\S+Z) .*RX task failed: (.*?)(?: at /\S+)?$")
_AGENT_ADDRESS = re.compile(r"10\.\d+\.(\d+)\.(\d+):\d+")


def link_closures(router_log: Path) -> list[dict]:
    """The agents' links the router saw fail, from its log (:data:`ROUTER_LOG`): each
    ``{"unix_s", "robot", "reason"}``, ``reason`` Zenoh's (``"expired after 4000
    milliseconds"``: the lease; ``"Connection reset by peer ..."``: the socket closed)."""
    import datetime

    closures = []
    text = Path(router_log).read_text(errors="replace") if Path(router_log).exists() else ""
    for line in text.splitlines():
        match = _RX_FAILED.match(_ANSI.sub("", line))
        if not match:
            continue
        stamp, what = match.groups()
        hosts = [int(a) * 256 + int(b) for a, b in _AGENT_ADDRESS.findall(what)]
        agents = [host - 2 for host in hosts if host >= 2]  # 10.R.0.1 is the router's
        if not agents:
            continue  # a loopback link (world, tracker, recorder, launcher)
        unix_s = datetime.datetime.fromisoformat(stamp.replace("Z", "+00:00")).timestamp()
        reason = "lease expired" if "expired after" in what else what.rsplit(": ", 1)[-1]
        closures.append({"unix_s": unix_s, "robot": agents[0], "reason": reason})
    return closures


def link_figures(run_dir: Path) -> dict:
    """What the links did to a run, from its ``run.mcap`` (simulated seconds).

    - ``loop_latency_s``: p50/p99 of (receive time of a command at the recorder, next to
      the world) - (exposure time of the camera frame it was computed from): camera,
      downlink, the wait for the agent's tick, its work and the uplink, in one figure;
      ``loop_latency_by_robot_s`` the same per robot.
    - ``status_latency_s``: the same for statuses (their ``stamp_s`` is the pose's).
    - ``commands_lost``: fraction of command sequence numbers that never arrived.
    - ``stale_fraction``: fraction of statuses that say ``stale``.
    - ``spurious_losses``: liveliness tokens that vanished without a kill event
      (a robot dropped by the swarm although its agent ran); ``spurious_outages`` the
      same with the time ``t_s`` and ``back_s``, wall seconds until its token was back
      (None: never before the end of the recording).
    - ``link_failures``: every agent link the router saw fail before the stop
      (:func:`link_closures`), with its simulated time ``t_s``: why a token vanished.
    """
    import msgpack
    from mcap.reader import make_reader

    from deploy.recording import read_recording

    run_dir = Path(run_dir)
    recording = read_recording(run_dir / "run.mcap")
    stop_ns = next(
        (t for t, e in recording.events if e.name == "run_stop"), int(recording.truth.log_ns[-1])
    )
    swarm = recording.metadata["swarm"]
    cmd_ns, cmd_pose_s, cmd_robot, seqs = [], [], [], {}
    with (run_dir / "run.mcap").open("rb") as stream:
        for _, channel, message in make_reader(stream).iter_messages():
            if not channel.topic.startswith(f"anicov/{swarm}/cmd/") or message.log_time > stop_ns:
                continue
            command = msgpack.unpackb(message.data)
            cmd_ns.append(message.log_time)
            cmd_pose_s.append(command["pose_stamp_s"])
            cmd_robot.append(command["robot"])
            seqs.setdefault(command["robot"], []).append(command["seq"])
    loop_s = recording.to_sim_s(np.array(cmd_ns, dtype=np.int64)) - np.array(cmd_pose_s)
    statuses = [(t, s) for t, s in recording.statuses if t <= stop_ns]
    status_s = recording.to_sim_s(np.array([t for t, _ in statuses], dtype=np.int64)) - np.array(
        [s.stamp_s for _, s in statuses]
    )
    sent = sum(max(s) - min(s) + 1 for s in seqs.values())
    arrived = sum(len(set(s)) for s in seqs.values())
    killed = {e.robot for _, e in recording.events if e.name in ("kill", "exit")}
    spurious = [
        robot
        for t, robot, alive in recording.liveliness
        if not alive and t < stop_ns and robot not in killed
    ]
    outages = []  # each spurious loss: when, and how long until the token was back
    for k, (t, robot, alive) in enumerate(recording.liveliness):
        if alive or t >= stop_ns or robot in killed:
            continue
        back = next((u for u, r, up in recording.liveliness[k + 1 :] if r == robot and up), None)
        outages.append(
            {
                "robot": robot,
                "t_s": float(recording.to_sim_s(t)),
                "back_s": None if back is None else (back - t) * 1e-9,
            }
        )
    robots = np.array(cmd_robot)
    failures = [
        {
            "t_s": float(recording.to_sim_s(int(c["unix_s"] * 1e9))),
            "robot": c["robot"],
            "reason": c["reason"],
        }
        for c in link_closures(run_dir / "links" / "router.log")
        if c["unix_s"] * 1e9 <= stop_ns
    ]
    return {
        "loop_latency_s": _percentiles(loop_s),
        "loop_latency_by_robot_s": {
            str(r): _percentiles(loop_s[robots == r]) for r in sorted(set(cmd_robot))
        },
        "status_latency_s": _percentiles(status_s),
        "commands_lost": (1.0 - arrived / sent) if sent else None,
        "stale_fraction": (sum(s.stale for _, s in statuses) / len(statuses) if statuses else None),
        "spurious_losses": spurious,
        "spurious_outages": outages,
        "link_failures": failures,
    }


CENTRAL_DT_S = 0.02  # the Euler step of the centralized reference (k dt = 0.02, as test_run)
CENTRAL_TOLERANCE_M = 1e-7


def centralized_cost(scenario, positions_m, law: str) -> float:
    """Final H of the centralized descent (``"euler"``: eq. 20 with k dt = 0.02, as the
    agents run it; ``"lloyd"``) from ``positions_m`` (n, 2)."""
    from anicov.study.simulate import Law, Problem, simulate

    problem = Problem(scenario.region, scenario.density, sensor=scenario.shared_sensor)
    chosen = Law("euler", scenario.agent.gain_1_s, CENTRAL_DT_S) if law == "euler" else Law("lloyd")
    result = simulate(problem, positions_m, chosen, CENTRAL_TOLERANCE_M, 100_000)
    if not result.converged:
        raise RuntimeError("the centralized reference did not converge")
    return result.final_cost


def outcome(run_dir: Path) -> dict:
    """A run of :data:`SCENARIO` (with or without :data:`KILL_AT_CONVERGENCE`) against the
    centralized math, from its ``summary.json`` and ``run.mcap``.

    - ``converged_s``: simulated time at which the swarm had converged (the kill's time,
      or the stop, less ``run.converged_for_s``); ``cost``: the true H then (all robots),
      ``reference``: the centralized Euler descent from the same start, ``error`` the
      relative difference.
    - With a kill: ``killed``; ``token_lost_s``: wall seconds from the kill event until
      the recorder (beside the router) saw the robot's liveliness token vanish, i.e. until
      the network knew (0 if it vanished before the event, which the launcher publishes
      once the process is reaped); ``silence_s``: from the last message of the robot the
      recorder got (its last command or status, through the router) until then: the lease
      runs from the last batch a link delivered, so this is at most the lease even when
      the socket's close never reached the router; ``detection_s``: the report's (until
      every survivor that had it as a neighbour had dropped it, which crosses each
      survivor's link twice more);
      ``redeploy_s``: from the kill until the survivors had converged again;
      ``final_cost``, ``final_reference`` (the centralized Euler descent from the
      survivors' true positions at the kill: with seven robots Lloyd's iteration may end
      in another local minimum than the continuous law) and ``final_error``.
    - ``collisions`` and ``stop_reason`` from the summary.
    """
    from deploy.recording import read_recording
    from deploy.report import coverage_cost

    run_dir = Path(run_dir)
    summary = json.loads((run_dir / "summary.json").read_text())
    recording = read_recording(run_dir / "run.mcap")
    scenario, truth = recording.scenario, recording.truth
    hold_s = scenario.run.converged_for_s
    kill = next(((t, e) for t, e in recording.events if e.name == "kill"), None)
    result = {
        "stop_reason": summary["stop_reason"],
        "converged": summary["converged"],
        "collisions": summary["collisions"],
        "min_distance_m": summary["min_distance_m"],
    }
    if kill is None:
        at = len(truth.log_ns) - 1
        result["converged_s"] = summary["final_time_s"] - hold_s
    else:
        at = int(np.searchsorted(truth.log_ns, kill[0]))
        result["converged_s"] = float(recording.to_sim_s(kill[0])) - hold_s
    alive = np.ones(len(truth.ids), dtype=bool)
    result["cost"] = coverage_cost(recording, truth.xy_m[at], alive)
    result["reference"] = centralized_cost(scenario, scenario.robots.xy_m, "euler")
    result["error"] = result["cost"] / result["reference"] - 1.0
    if kill is None:
        return result
    kill_ns, event = kill
    dead = event.robot
    # its token's last disappearance not followed by a return before the kill: the kill
    # event is published once the SIGKILLed process is reaped, so this may come first
    lost = None
    for t, robot, up in recording.liveliness:
        if robot == dead and (t <= kill_ns or lost is None):
            lost = None if up else t
    heard = _last_heard_ns(run_dir, recording.metadata["swarm"], dead, lost)
    entry = next(e for e in summary["events"] if e["action"] == "kill")
    survivors = np.delete(truth.xy_m[at], int(np.flatnonzero(truth.ids == dead)[0]), axis=0)
    result.update(
        {
            "killed": dead,
            "token_lost_s": max(0.0, (lost - kill_ns) * 1e-9) if lost is not None else None,
            "silence_s": (lost - heard) * 1e-9 if lost is not None and heard is not None else None,
            "detection_s": entry["detection_s"],
            "redeploy_s": (
                summary["final_time_s"] - hold_s - float(recording.to_sim_s(kill_ns))
                if summary["stop_reason"] == "converged"
                else None
            ),
            "final_cost": summary["final_cost"],
            "final_reference": centralized_cost(scenario, survivors, "euler"),
        }
    )
    result["final_error"] = result["final_cost"] / result["final_reference"] - 1.0
    return result


def _last_heard_ns(run_dir: Path, swarm: str, robot: int, until_ns: int | None) -> int | None:
    """Receive time of the last command or status of ``robot`` recorded up to ``until_ns``."""
    from mcap.reader import make_reader

    topics = {f"anicov/{swarm}/cmd/{robot}", f"anicov/{swarm}/status/{robot}"}
    last = None
    with (Path(run_dir) / "run.mcap").open("rb") as stream:
        for _, _, message in make_reader(stream).iter_messages(topics=list(topics)):
            if until_ns is None or message.log_time <= until_ns:
                last = message.log_time if last is None else max(last, message.log_time)
    return last


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m tests.integration.netns",
        description="One anicov run with every agent behind an impaired link.",
    )
    parser.add_argument(
        "scenario",
        type=Path,
        nargs="?",
        help="scenario file (default: SCENARIO, with --kill its kill event)",
    )
    parser.add_argument(
        "--kill",
        action="store_true",
        help="with the default scenario: kill the bottom robot at convergence",
    )
    parser.add_argument("--profile", choices=sorted(PROFILES), default="combined")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--tag")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--time-scale", type=float)
    parser.add_argument("--max-time", type=float)
    parser.add_argument(
        "--batched-poses",
        action="store_true",
        help="with the default scenario: the tracker batches its poses (express_poses = false)",
    )
    args = parser.parse_args(argv)
    reason = unavailable()
    if reason:
        print(f"netns: {reason}", file=sys.stderr)
        return 2
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    if args.scenario is None:
        args.out.mkdir(parents=True, exist_ok=True)
        args.scenario = args.out.parent / f"{args.out.name}.toml"
        text = SCENARIO
        if args.batched_poses:
            text = text.replace("express_poses = true", "express_poses = false")
        args.scenario.write_text(text + (KILL_AT_CONVERGENCE if args.kill else ""))
    code, summary, counts = run_scenario(
        args.scenario,
        args.out,
        PROFILES[args.profile],
        args.tag,
        args.seed,
        args.time_scale,
        args.max_time,
    )
    recorded = summary is not None and (args.out / "run.mcap").exists()
    figures = link_figures(args.out) if recorded else {}
    checked = (
        outcome(args.out)
        if recorded and args.scenario.read_text().startswith(SCENARIO.splitlines()[0])
        else {}
    )
    result = {
        "profile": args.profile,
        "exit_code": code,
        "outcome": checked,
        "links": figures,
        "packets": counts,
        "summary": summary,
    }
    (args.out / "netns-result.json").write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps({"exit_code": code, **checked, **figures}, indent=1))
    return code


if __name__ == "__main__":
    sys.exit(main())
