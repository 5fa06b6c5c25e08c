"""A userspace link emulator (what ``tc qdisc ... netem`` does), between pairs of TUN devices.

This machine's kernel has no ``sch_netem`` (``tc qdisc add ... netem`` answers
"Specified qdisc kind is unknown", and there is no module to load), so the impairments
are made here, packet by packet, in one process:

    root namespace                      this process                 namespace of agent i
    10.R.0.1 (tun <root_i>)  <-- read / loss, rate, delay / write -->  (tun <ns_i>) 10.R.x.y

Each link is two TUN devices created by this process; the caller moves the second one
into the agent's namespace (``ip link set <ns_i> netns NS``) and gives both their
addresses. Whatever enters one device leaves the other, after the link model of that
direction (:class:`Direction`), applied in this order:

1. **loss**: each packet is dropped with probability ``loss`` (independent, seeded);
2. **rate**: a bottleneck of ``rate_bit_s`` with a drop-tail FIFO of ``queue_bytes``
   (what ``tbf`` or netem's ``rate`` do): a packet leaves when the ones before it have
   been serialised; one that finds the queue full is dropped;
3. **delay**: a one-way delay drawn uniformly from ``delay_s +- jitter_s`` per packet
   (netem's ``delay 100ms 30ms`` without a distribution table), never earlier than the
   packet before it: the link keeps the order (like netem over a FIFO, or a radio link).

The devices vanish with this process (they are not persistent), so nothing outlives it.

``python -m tests.integration.linkem SPEC.json``: creates the devices of the spec, prints
``linkem ready`` and serves until SIGINT/SIGTERM; then writes the packet counts of every
link and direction to ``spec["stats"]`` (JSON), if given. The spec::

    {"seed": 0, "stats": "stats.json",
     "links": [{"name": "agent-0", "root": "acv1a2br0", "ns": "acv1a2ba0",
                "up":   {"loss": 0.1, "delay_s": 0.1, "jitter_s": 0.03,
                         "rate_bit_s": 250000, "queue_bytes": 8000},
                "down": {...}}]}

``up`` is from the namespace to the root (the agent's outbound traffic), ``down`` the
reverse. Standard library only (it runs before anything else of a test exists).
"""

from __future__ import annotations

import errno
import fcntl
import heapq
import json
import os
import random
import select
import signal
import struct
import sys
import time
from dataclasses import asdict, dataclass, field

TUNSETIFF = 0x400454CA
IFF_TUN = 0x0001
IFF_NO_PI = 0x1000
MTU_BYTES = 1500
READY_LINE = "linkem ready"
READS_PER_WAKEUP = 64  # packets taken from one device before looking at the others


@dataclass(frozen=True)
class Direction:
    """The impairments of one direction of one link.

    Attributes
    ----------
    loss : float
        Probability that a packet is dropped, in [0, 1).
    delay_s : float
        Mean one-way delay, seconds, >= 0.
    jitter_s : float
        Half-width of the uniform delay spread, seconds, in [0, delay_s].
    rate_bit_s : float or None
        Bottleneck rate, bits per second (IP packet bytes); None: unlimited.
    queue_bytes : int
        Drop-tail buffer in front of the bottleneck, bytes (only with ``rate_bit_s``).
    """

    loss: float = 0.0
    delay_s: float = 0.0
    jitter_s: float = 0.0
    rate_bit_s: float | None = None
    queue_bytes: int = 64 * 1024

    def __post_init__(self) -> None:
        if not 0.0 <= self.loss < 1.0:
            raise ValueError(f"loss: expected a probability in [0, 1), got {self.loss!r}")
        if not 0.0 <= self.jitter_s <= self.delay_s:
            raise ValueError(
                f"jitter_s: expected 0 <= jitter_s <= delay_s ({self.delay_s}), "
                f"got {self.jitter_s!r}"
            )
        if self.rate_bit_s is not None and self.rate_bit_s <= 0:
            raise ValueError(f"rate_bit_s: expected > 0 or None, got {self.rate_bit_s!r}")
        if self.queue_bytes < MTU_BYTES:
            raise ValueError(f"queue_bytes: expected >= {MTU_BYTES}, got {self.queue_bytes!r}")


@dataclass
class Counts:
    """Packets (and their bytes) of one direction, by fate."""

    packets: int = 0
    bytes: int = 0
    lost: int = 0
    queue_full: int = 0
    delivered: int = 0
    delivered_bytes: int = 0
    max_queue_bytes: int = 0


@dataclass
class Pipe:
    """One direction of a link: reads ``src``, writes ``dst`` after :class:`Direction`."""

    name: str
    src: int
    dst: int
    model: Direction
    rng: random.Random
    counts: Counts = field(default_factory=Counts)
    busy_until_s: float = 0.0  # when the bottleneck has serialised what it holds
    last_delivery_s: float = 0.0  # the order is kept

    def admit(self, packet: bytes, now_s: float) -> float | None:
        """The delivery time of ``packet`` arriving at ``now_s``, or None if dropped."""
        model, counts = self.model, self.counts
        counts.packets += 1
        counts.bytes += len(packet)
        if model.loss and self.rng.random() < model.loss:
            counts.lost += 1
            return None
        depart_s = now_s
        if model.rate_bit_s is not None:
            start_s = max(now_s, self.busy_until_s)
            backlog_bytes = (start_s - now_s) * model.rate_bit_s / 8.0
            if backlog_bytes + len(packet) > model.queue_bytes:
                counts.queue_full += 1
                return None
            counts.max_queue_bytes = max(counts.max_queue_bytes, int(backlog_bytes + len(packet)))
            self.busy_until_s = depart_s = start_s + len(packet) * 8.0 / model.rate_bit_s
        delay_s = model.delay_s
        if model.jitter_s:
            delay_s += self.rng.uniform(-model.jitter_s, model.jitter_s)
        self.last_delivery_s = max(depart_s + delay_s, self.last_delivery_s)
        return self.last_delivery_s


def open_tun(name: str) -> int:
    """A non-blocking file descriptor of a new TUN device ``name`` (no packet info)."""
    if not 0 < len(name) <= 15:
        raise ValueError(f"device name: expected 1 to 15 characters, got {name!r}")
    fd = os.open("/dev/net/tun", os.O_RDWR | os.O_NONBLOCK)
    try:
        fcntl.ioctl(fd, TUNSETIFF, struct.pack("16sH", name.encode(), IFF_TUN | IFF_NO_PI))
    except OSError:
        os.close(fd)
        raise
    return fd


def direction(spec: dict | None) -> Direction:
    """A :class:`Direction` from its JSON form (None: an unimpaired direction)."""
    return Direction(**(spec or {}))


def serve(spec: dict, stop: list[bool]) -> dict[str, dict]:
    """Create the spec's devices, forward until ``stop[0]``; the counts by pipe name."""
    rng = random.Random(spec.get("seed", 0))
    pipes: dict[int, Pipe] = {}
    fds = []
    for link in spec["links"]:
        root, ns = open_tun(link["root"]), open_tun(link["ns"])
        fds += [root, ns]
        label = link.get("name", link["ns"])
        for src, dst, key in ((ns, root, "up"), (root, ns, "down")):
            pipes[src] = Pipe(
                f"{label}:{key}", src, dst, direction(link.get(key)), random.Random(rng.random())
            )
    print(READY_LINE, flush=True)
    poller = select.poll()
    for fd in pipes:
        poller.register(fd, select.POLLIN)
    due: list[tuple[float, int, int, bytes]] = []  # (time, order, dst, packet)
    order = 0
    while not stop[0]:
        now_s = time.monotonic()
        while due and due[0][0] <= now_s:
            _, _, dst, packet = heapq.heappop(due)
            try:
                os.write(dst, packet)
            except OSError as exc:  # the device is down (a namespace going away)
                if exc.errno not in (errno.EIO, errno.EAGAIN, errno.ENOBUFS, errno.EINVAL):
                    raise
        timeout_ms = -1 if not due else max(0.0, (due[0][0] - time.monotonic()) * 1000.0)
        try:
            ready = poller.poll(min(timeout_ms, 200.0) if timeout_ms >= 0 else 200.0)
        except InterruptedError:
            continue
        now_s = time.monotonic()
        for fd, _ in ready:
            pipe = pipes[fd]
            for _ in range(READS_PER_WAKEUP):
                try:
                    packet = os.read(fd, 65535)
                except BlockingIOError:
                    break
                except OSError as exc:
                    if exc.errno in (errno.EIO, errno.EBADFD):
                        break
                    raise
                at_s = pipe.admit(packet, now_s)
                if at_s is None:
                    continue
                pipe.counts.delivered += 1
                pipe.counts.delivered_bytes += len(packet)
                order += 1
                heapq.heappush(due, (at_s, order, pipe.dst, packet))
    for fd in fds:
        os.close(fd)
    return {
        pipe.name: {**asdict(pipe.counts), "model": asdict(pipe.model)} for pipe in pipes.values()
    }


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: python -m tests.integration.linkem SPEC.json", file=sys.stderr)
        return 2
    with open(argv[0], encoding="utf-8") as spec_file:
        spec = json.load(spec_file)
    stop = [False]

    def on_signal(signum, frame) -> None:
        stop[0] = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    counts = serve(spec, stop)
    if spec.get("stats"):
        with open(spec["stats"], "w", encoding="utf-8") as out:
            json.dump(counts, out, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
