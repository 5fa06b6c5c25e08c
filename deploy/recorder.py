"""The recorder process: every message of a run into one MCAP file.

``python -m deploy.recorder --out run.mcap --scenario FILE --swarm NAME <zenoh flags>``

- Subscribes ``anicov/{swarm}/**`` and the liveliness tokens ``anicov/{swarm}/alive/*``
  (with history, so tokens that exist already are recorded as appearing).
- One MCAP channel per key expression (and per message kind seen on it), message
  encoding ``msgpack``, schema name = the wire message kind (``"poses"``, ``"status"``,
  ...; ``"invalid"`` for a payload that is not a wire message). The payload is stored
  exactly as received. Liveliness changes are recorded on their token's key as the
  msgpack map ``{"v": 1, "kind": "liveliness", "alive": true | false}``.
- Log time and publish time are the receive time (Unix nanoseconds); the sim time of a
  message is in its own ``stamp_s``.
- Every :data:`FLUSH_PERIOD_S` the chunk in progress is written out, so a recorder that
  dies (e.g. with a SIGKILLed launcher) leaves a readable file missing only the last
  seconds.
- The scenario file is attached (``scenario.toml``) and the run's identity is in the
  metadata record ``anicov.run``, so ``anicov report`` needs nothing but this file.

It prints ``recorded event NAME`` for every launcher event it has written (so the
launcher can wait until ``run_stop`` is on file before it stops the agents, whose
vanishing tokens would otherwise race the event), and stops, finishing the MCAP summary,
on SIGINT/SIGTERM or once it has recorded the ``run_end`` event.
"""

from __future__ import annotations

import argparse
import logging
import queue
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import msgpack
import zenoh
from mcap.writer import CompressionType, Writer

from anicov.wire import WIRE_VERSION, alive_wildcard
from anicov.wire.runtime import add_logging_argument, configure_logging, stop_on_signals
from anicov.wire.session import add_zenoh_arguments, config_from_args

log = logging.getLogger("anicov.recorder")
ENCODING = "msgpack"
LIVELINESS_KIND = "liveliness"
INVALID_KIND = "invalid"
RUN_END_EVENT = "run_end"
RUN_METADATA = "anicov.run"
SCENARIO_ATTACHMENT = "scenario.toml"
CHUNK_BYTES = 256 * 1024
QUEUE_POLL_S = 0.1
FLUSH_PERIOD_S = 2.0


@dataclass(frozen=True)
class Received:
    """One sample as it arrived: key, payload bytes, receive time (Unix ns)."""

    key: str
    payload: bytes
    log_time_ns: int


def message_kind(payload: bytes) -> str:
    """The ``kind`` field of a msgpack wire message, or ``"invalid"``."""
    try:
        body = msgpack.unpackb(payload, raw=False)
    except Exception:  # noqa: BLE001 - any corrupt payload is just "invalid"
        return INVALID_KIND
    kind = body.get("kind") if isinstance(body, dict) else None
    return kind if isinstance(kind, str) and kind else INVALID_KIND


def liveliness_payload(alive: bool) -> bytes:
    """The recorded form of a liveliness change."""
    return msgpack.packb({"v": WIRE_VERSION, "kind": LIVELINESS_KIND, "alive": alive})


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
        self._writer = Writer(self._stream, chunk_size=CHUNK_BYTES,
                              compression=CompressionType.ZSTD)
        self._writer.start(profile="", library="anicov-recorder")
        now = time.time_ns()
        self._writer.add_metadata(RUN_METADATA, metadata)
        self._writer.add_attachment(now, now, SCENARIO_ATTACHMENT, "application/toml",
                                    scenario_text.encode())
        self._schemas: dict[str, int] = {}
        self._channels: dict[tuple[str, str], int] = {}
        self._sequence: dict[int, int] = {}
        self.count = 0

    def write(self, item: Received) -> str:
        """Append one message; returns its kind."""
        kind = message_kind(item.payload)
        channel = self._channels.get((item.key, kind))
        if channel is None:
            schema = self._schemas.get(kind)
            if schema is None:  # msgpack is self-describing: named schema, no schema data
                schema = self._schemas[kind] = self._writer.register_schema(kind, "", b"")
            channel = self._writer.register_channel(item.key, ENCODING, schema)
            self._channels[(item.key, kind)] = channel
        sequence = self._sequence.get(channel, 0)
        self._sequence[channel] = sequence + 1
        self._writer.add_message(channel, log_time=item.log_time_ns, data=item.payload,
                                 publish_time=item.log_time_ns, sequence=sequence)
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


def main(out: Path, scenario: Path, swarm: str, zenoh_config: zenoh.Config,
         stop) -> int:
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
    inbox: queue.SimpleQueue[Received] = queue.SimpleQueue()

    def on_sample(sample: zenoh.Sample) -> None:
        inbox.put(Received(str(sample.key_expr), sample.payload.to_bytes(), time.time_ns()))

    def on_token(sample: zenoh.Sample) -> None:
        alive = sample.kind == zenoh.SampleKind.PUT
        inbox.put(Received(str(sample.key_expr), liveliness_payload(alive), time.time_ns()))

    metadata = {"swarm": swarm, "wire_version": str(WIRE_VERSION),
                "started_unix_ns": str(time.time_ns())}
    recording = McapLog(out, metadata, scenario.read_text(encoding="utf-8"))
    with zenoh.open(zenoh_config) as session:
        subscriber = session.declare_subscriber(f"anicov/{swarm}/**", on_sample)
        tokens = session.liveliness().declare_subscriber(alive_wildcard(swarm), on_token,
                                                         history=True)
        print(f"recording anicov/{swarm}/** to {out}", flush=True)
        ended = False
        next_flush_s = time.monotonic() + FLUSH_PERIOD_S
        while not (ended or stop.is_set()):
            if time.monotonic() >= next_flush_s:
                recording.flush()
                next_flush_s += FLUSH_PERIOD_S
            try:
                item = inbox.get(timeout=QUEUE_POLL_S)
            except queue.Empty:
                continue
            name = event_name(item, recording.write(item))
            if name is not None:
                # the launcher waits for this line before it acts on what follows an event
                print(f"recorded event {name}", flush=True)
            ended = name == RUN_END_EVENT
        subscriber.undeclare()
        tokens.undeclare()
    while not inbox.empty():
        recording.write(inbox.get())
    recording.close()
    log.info("recorded %d messages to %s (%s)", recording.count, out,
             "run ended" if ended else "stopped by signal")
    return 0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of the recorder."""
    parser.description = "Record every message of one anicov run to an MCAP file."
    parser.add_argument("--out", required=True, type=Path, metavar="FILE.mcap")
    parser.add_argument("--scenario", required=True, type=Path, metavar="FILE.toml",
                        help="scenario file, attached to the recording")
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
