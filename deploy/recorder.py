"""The recorder process: every message of a run into one MCAP file.

``python -m deploy.recorder --out run.mcap --scenario FILE --swarm NAME <zenoh flags>``

- Subscribes ``anicov/{swarm}/**`` and the liveliness tokens ``anicov/{swarm}/alive/*``
  (with history, so tokens that exist already are recorded as appearing).
- The format is :mod:`anicov.swarm.recording`'s. One MCAP channel per key expression
  (and per message kind seen on it), message encoding ``msgpack``, schema name = the
  wire message kind (``"poses"``, ``"status"``,
  ...; ``"invalid"`` for a payload that is not a wire message). The payload is stored
  exactly as received, unvalidated: once a key has carried a wire message, a payload
  that starts with the same head (map header, ``"v"``, ``"kind"``; see :meth:`McapLog.kind`)
  is filed under that kind without being unpacked, so one broken past its head is filed
  there too (the report's decoders refuse it). Liveliness changes are recorded on their
  token's key as the msgpack map ``{"v": 2, "kind": "liveliness", "alive": true | false}``
  (``v`` is :data:`~anicov.wire.WIRE_VERSION`).
- No Python runs on Zenoh's threads: Zenoh queues the samples in ring channels (data
  :data:`DATA_RING`, tokens :data:`TOKEN_RING` samples), and the main loop takes them in
  batches, every :data:`POLL_S` when idle. Every message is recorded, in arrival order
  per subscription (a batch's token changes are written before its data). Rings, not
  FIFO channels: a full FIFO channel blocks the session's reception (both subscriptions
  stall) and what follows is lost upstream, unseen, the newest first (``run_end``
  too); a full ring loses the oldest samples and keeps the newest. Only a recorder
  stalled for a ring's worth (about 10 s of a 60-robot run) loses any; a batch that
  takes a whole ring's worth is logged as possibly lossy.
- Log time and publish time are the receive time (Unix nanoseconds), read when the
  sample is taken from its channel: never before its arrival, and late by at most one
  loop cycle: :data:`POLL_S` plus the time to write the previous batch (at 3000
  messages/s about 0.1 ms, up to about 3 ms when it completes a compressed chunk). They
  increase in the order of the file. The sim time of a message is in its own
  ``stamp_s``.
- Every :data:`FLUSH_PERIOD_S` the chunk in progress is written out, so a recorder that
  dies (e.g. with a SIGKILLed launcher) leaves a readable file missing only the last
  seconds.
- The scenario file is attached (``scenario.toml``) and the run's identity is in the
  metadata record ``anicov.run``, so ``anicov report`` needs nothing but this file.
- The summary indexes the chunks, not each channel's messages in them: those message
  indexes would hold the writer's memory growing by about 5 KB per chunk for the whole
  run. A reader seeks by chunk (``make_reader(...).iter_messages`` works as before).

It prints ``recorded event NAME`` for every launcher event it has written (so the
launcher can wait until ``run_stop`` is on file before it stops the agents, whose
vanishing tokens would otherwise race the event), and stops, finishing the MCAP summary,
on SIGINT/SIGTERM or once it has recorded the ``run_end`` event.
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import msgpack
import zenoh
from mcap.writer import CompressionType, IndexType, Writer

from anicov.runtime import add_logging_argument, configure_logging, stop_on_signals
from anicov.swarm.recording import (
    ENCODING,
    INVALID_KIND,
    RUN_END_EVENT,
    RUN_METADATA,
    SCENARIO_ATTACHMENT,
    liveliness_payload,
    message_kind,
    wire_head,
)
from anicov.wire import WIRE_VERSION, alive_wildcard, ready_key
from anicov.wire.session import add_zenoh_arguments, config_from_args

log = logging.getLogger("anicov.recorder")
CHUNK_BYTES = 256 * 1024
DATA_RING = 1 << 15  # samples; about 10 s of a 60-robot run (3000 messages/s)
TOKEN_RING = 1 << 12  # liveliness changes
POLL_S = 0.01
FLUSH_PERIOD_S = 2.0


class Received(NamedTuple):
    """One sample as it arrived: key, payload bytes, receive time (Unix ns)."""

    key: str
    payload: bytes
    log_time_ns: int


class McapLog:
    """An MCAP file being written: one channel per (key, kind), schemas by kind.

    Parameters
    ----------
    path : Path
        Output file (created or truncated).
    metadata : dict of str to str
        Written as the metadata record :data:`RUN_METADATA`.
    scenario_text : str
        Attached as :data:`SCENARIO_ATTACHMENT`.
    """

    def __init__(self, path: Path, metadata: dict[str, str], scenario_text: str) -> None:
        self._stream = path.open("wb")
        # indexed by chunk only: the per-channel message indexes would cost the writer
        # about 5 KB of memory per chunk (the offset of each channel's index, kept for the
        # summary until close), +7.9 % RSS over a 20-minute soak (bench/results/chaos.md);
        # the report and the replay read the file sequentially
        self._writer = Writer(
            self._stream,
            chunk_size=CHUNK_BYTES,
            compression=CompressionType.ZSTD,
            index_types=IndexType.CHUNK,
        )
        self._writer.start(profile="", library="anicov-recorder")
        now = time.time_ns()
        self._writer.add_metadata(RUN_METADATA, metadata)
        self._writer.add_attachment(
            now, now, SCENARIO_ATTACHMENT, "application/toml", scenario_text.encode()
        )
        self._schemas: dict[str, int] = {}
        self._channels: dict[tuple[str, str], int] = {}
        self._sequence: dict[int, int] = {}
        self._heads: dict[str, tuple[bytes, str]] = {}
        self.count = 0

    def kind(self, key: str, payload: bytes) -> str:
        """The kind a message on ``key`` is filed under.

        A key carries one message type, but any payload may arrive on it: the kind of the
        last wire message seen on the key is reused, unpacking nothing, for a payload that
        starts with that message's :func:`wire_head`; any other payload is unpacked
        (:func:`message_kind`, "invalid" if it is not a wire message).
        """
        known = self._heads.get(key)
        if known is not None and payload.startswith(known[0]):
            return known[1]
        kind = message_kind(payload)
        head = None if kind == INVALID_KIND else wire_head(payload, kind)
        if head is not None:
            self._heads[key] = (head, kind)
        return kind

    def write(self, item: Received) -> str:
        """Append one message; returns its kind."""
        kind = self.kind(item.key, item.payload)
        channel = self._channels.get((item.key, kind))
        if channel is None:
            schema = self._schemas.get(kind)
            if schema is None:  # msgpack is self-describing: named schema, no schema data
                schema = self._schemas[kind] = self._writer.register_schema(kind, "", b"")
            channel = self._writer.register_channel(item.key, ENCODING, schema)
            self._channels[(item.key, kind)] = channel
        sequence = self._sequence.get(channel, 0)
        self._sequence[channel] = sequence + 1
        self._writer.add_message(
            channel,
            log_time=item.log_time_ns,
            data=item.payload,
            publish_time=item.log_time_ns,
            sequence=sequence,
        )
        self.count += 1
        return kind

    def flush(self) -> None:
        """Write the chunk in progress to the file (so a crash loses only what follows)."""
        self._writer.flush()

    def close(self) -> None:
        """Write the summary and footer and close the file."""
        self._writer.finish()
        self._stream.close()


def event_name(item: Received, kind: str) -> str | None:
    """The name of a launcher event (None for any other message)."""
    if kind != "event":
        return None
    name = msgpack.unpackb(item.payload, raw=False).get("name")
    return name if isinstance(name, str) else None


class _Intake:
    """One subscription's ring channel, taken from in batches.

    Parameters
    ----------
    subscriber : zenoh.Subscriber
        Declared with ``zenoh.handlers.RingChannel(capacity)``.
    capacity : int
        The ring's capacity, samples.
    payload : callable
        Sample -> the bytes to record.
    """

    def __init__(
        self, subscriber: zenoh.Subscriber, capacity: int, payload: Callable[[zenoh.Sample], bytes]
    ) -> None:
        self._subscriber = subscriber
        self._capacity = capacity
        self._payload = payload
        self.full = 0

    def take(self, batch: list[Received]) -> None:
        """Append what is queued to ``batch``, each stamped when taken.

        At most one ring's worth, so this ends even while samples arrive faster than
        they are taken; taking that many means the ring was, or became, full: its oldest
        samples may be lost (counted in :attr:`full`, the first time logged).
        """
        receive, payload = self._subscriber.try_recv, self._payload
        for _ in range(self._capacity):
            sample = receive()
            if sample is None:
                return
            batch.append(Received(str(sample.key_expr), payload(sample), time.time_ns()))
        self.full += 1
        if self.full == 1:
            log.warning(
                "%s: a whole ring of %d samples queued; older ones may be lost "
                "(further ones are only counted)",
                self._subscriber.key_expr,
                self._capacity,
            )

    def undeclare(self) -> None:
        """Undeclare the subscription (what is still queued is lost: take it first)."""
        self._subscriber.undeclare()


def main(out: Path, scenario: Path, swarm: str, zenoh_config: zenoh.Config, stop) -> int:
    """Record until ``stop`` is set or the ``run_end`` event arrives; exit code 0.

    Parameters
    ----------
    out : Path
        MCAP file to write.
    scenario : Path
        Scenario TOML to attach.
    swarm : str
        Swarm (run) name: records ``anicov/{swarm}/**``.
    zenoh_config : zenoh.Config
    stop : threading.Event
        Set by SIGINT/SIGTERM.
    """
    alive, gone = liveliness_payload(True), liveliness_payload(False)

    def token(sample: zenoh.Sample) -> bytes:
        return alive if sample.kind == zenoh.SampleKind.PUT else gone

    metadata = {
        "swarm": swarm,
        "wire_version": str(WIRE_VERSION),
        "started_unix_ns": str(time.time_ns()),
    }
    recording = McapLog(out, metadata, scenario.read_text(encoding="utf-8"))
    with zenoh.open(zenoh_config) as session:
        intakes = (  # a batch's token changes first: they are rare, and order the data
            _Intake(
                session.liveliness().declare_subscriber(
                    alive_wildcard(swarm), zenoh.handlers.RingChannel(TOKEN_RING), history=True
                ),
                TOKEN_RING,
                token,
            ),
            _Intake(
                session.declare_subscriber(
                    f"anicov/{swarm}/**", zenoh.handlers.RingChannel(DATA_RING)
                ),
                DATA_RING,
                lambda sample: sample.payload.to_bytes(),
            ),
        )
        ready = session.liveliness().declare_token(ready_key(swarm, "recorder"))
        print(f"recording anicov/{swarm}/** to {out}", flush=True)
        ended = False
        next_flush_s = time.monotonic() + FLUSH_PERIOD_S
        while not (ended or stop.is_set()):
            if time.monotonic() >= next_flush_s:
                recording.flush()
                next_flush_s += FLUSH_PERIOD_S
            batch: list[Received] = []
            for intake in intakes:
                intake.take(batch)
            if not batch:
                stop.wait(POLL_S)
            for item in batch:
                name = event_name(item, recording.write(item))
                if name is not None:
                    # the launcher waits for this line before it acts on what follows an event
                    print(f"recorded event {name}", flush=True)
                    ended |= name == RUN_END_EVENT
        batch = []
        for intake in intakes:
            intake.take(batch)
            intake.undeclare()
        for item in batch:
            recording.write(item)
        ready.undeclare()
    recording.close()
    full = sum(intake.full for intake in intakes)
    log.info(
        "recorded %d messages to %s (%s)%s",
        recording.count,
        out,
        "run ended" if ended else "stopped by signal",
        f"; {full} batches took a whole ring (possibly lossy)" if full else "",
    )
    return 0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of the recorder."""
    parser.description = "Record every message of one anicov run to an MCAP file."
    parser.add_argument("--out", required=True, type=Path, metavar="FILE.mcap")
    parser.add_argument(
        "--scenario",
        required=True,
        type=Path,
        metavar="FILE.toml",
        help="scenario file, attached to the recording",
    )
    add_zenoh_arguments(parser)
    add_logging_argument(parser)


def run(args: argparse.Namespace) -> int:
    """Entry point; exit code 0, or 2 on bad arguments."""
    configure_logging(args.log_level)
    try:
        zenoh_config = config_from_args(args)
    except ValueError as exc:
        log.error("%s", exc)
        return 2
    with stop_on_signals() as stop:
        return main(args.out, args.scenario, args.swarm, zenoh_config, stop)


if __name__ == "__main__":
    _parser = argparse.ArgumentParser(prog="python -m deploy.recorder")
    add_arguments(_parser)
    sys.exit(run(_parser.parse_args()))
