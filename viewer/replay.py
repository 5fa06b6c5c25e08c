"""``run.mcap`` (the exact wire record, msgpack) -> ``foxglove.mcap`` (Foxglove's schemas).

The recording is read in one pass, in the order it was written (receive order), through
the same :class:`~viewer.scene.SwarmScene` and :class:`~viewer.outlet.Outlet` as the live
view, so the file has the live view's topics and schemas and opens in Foxglove with the
same layout. Time is the recorded receive time (Unix ns): a scene frame every
``1 / rate_hz`` seconds of it (the live view's default 10 Hz) from the first truth frame,
each made of what had arrived by then (deltas, and a keyframe every second of receive
time, the first frame included, so a seek shows the whole scene within a second); each
status gives its robot's metrics and each event its log at its own receive time. As
live, only the newest truth frame, pose tile and sensor state before a frame are decoded
(density frames, a few a second, each as it comes).

A recording cut short (a crashed recorder) is converted up to its last complete chunk.
Payloads that do not decode are counted and skipped (:class:`~anicov.wire.DropCounter`).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from pathlib import Path

import foxglove

from anicov.swarm.recording import (
    INVALID_KIND,
    LIVELINESS_KIND,
    RUN_METADATA,
    RecordReader,
    liveliness_change,
)
from anicov.wire import (
    DensityFrame,
    DropCounter,
    Event,
    PoseFrame,
    SensorState,
    Status,
    TruthFrame,
)
from viewer.config import view_config_from_dict
from viewer.outlet import Outlet
from viewer.scene import SwarmScene

log = logging.getLogger("anicov.view.replay")
FOXGLOVE_MCAP = "foxglove.mcap"
RATE_HZ = 10.0
_LATEST = {"truth": TruthFrame, "poses": PoseFrame, "sensor": SensorState}


class _Replay:
    """The conversion in progress: the scene, the outlet and the newest undecoded payloads."""

    def __init__(
        self, scene: SwarmScene, outlet: Outlet, period_ns: int, drops: DropCounter
    ) -> None:
        self.scene, self.outlet, self.period_ns, self.drops = scene, outlet, period_ns, drops
        self.latest: dict[str, tuple[str, bytes, int]] = {}  # topic -> (kind, payload, ns)
        self.next_ns: int | None = None
        self.frames = 0

    def _apply_latest(self) -> None:
        for topic, (kind, payload, time_ns) in self.latest.items():
            message = self.drops.decode(_LATEST[kind], payload, topic)
            if message is None:
                continue
            if kind == "truth":
                self.scene.on_truth(message, time_ns)
            elif kind == "poses":
                self.scene.on_poses(message, time_ns)
            else:
                self.scene.on_sensor(message)
        self.latest.clear()

    def frames_until(self, time_ns: int) -> None:
        """Emit every frame due before ``time_ns``."""
        while self.next_ns is not None and self.next_ns <= time_ns:
            self.frame(self.next_ns)
            self.next_ns += self.period_ns

    def frame(self, time_ns: int) -> None:
        self._apply_latest()
        self.outlet.frame(self.scene.frame(time_ns), time_ns)
        self.frames += 1

    def message(self, kind: str, topic: str, payload: bytes, time_ns: int) -> None:
        """One recorded message of wire kind ``kind`` on ``topic``."""
        self.frames_until(time_ns)
        if kind in _LATEST:
            self.latest[topic] = (kind, payload, time_ns)
            if kind == "truth" and self.next_ns is None:
                self.next_ns = time_ns
                self.frames_until(time_ns)
        elif kind == "status":
            status = self.drops.decode(Status, payload, topic)
            if status is not None:
                self.outlet.robot(self.scene.on_status(status, time_ns), time_ns)
        elif kind == "event":
            event = self.drops.decode(Event, payload, topic)
            if event is not None:
                self.scene.on_event(event, time_ns)
        elif kind == "density":  # each one: a jump must not hide behind a later frame
            density = self.drops.decode(DensityFrame, payload, topic)
            if density is not None:
                self.scene.on_density(density, time_ns)
        elif kind == INVALID_KIND:
            self.drops.drop("not_a_wire_message", f"{topic}: recorded as {INVALID_KIND!r}")
        elif kind == LIVELINESS_KIND:
            try:
                robot, alive = liveliness_change(topic, payload)
            except ValueError as exc:
                self.drops.drop("bad_liveliness", str(exc))
                return
            self.scene.on_liveliness(robot, alive, time_ns)
        for log_ns, entry in self.scene.take_logs():
            self.outlet.log(entry, log_ns)


def write(run_mcap: Path, out: Path, view_config: Mapping, rate_hz: float = RATE_HZ) -> dict:
    """Convert ``run_mcap`` into ``out`` (replaced if it exists).

    Parameters
    ----------
    run_mcap : Path
        A recording of :mod:`deploy.recorder`.
    out : Path
        The Foxglove MCAP to write.
    view_config : mapping
        The run's view config as :func:`viewer.config.view_config_from_dict` reads it
        (:func:`deploy.process_configs.view_config` of the recorded scenario).
    rate_hz : float
        Scene frames per second of receive time, > 0.

    Returns
    -------
    dict
        ``frames`` written, ``messages`` read, ``drops`` by kind; and the swarm model's
        verdict at the end (:class:`anicov.swarm.SwarmModel`, the report's rules):
        ``converged`` and ``detections``, each announced failure's ``robot``, ``event``,
        ``announced_ns`` and ``detection_s``.
    """
    scene = SwarmScene(view_config_from_dict(view_config))
    context = foxglove.Context()
    drops = DropCounter(log)
    messages, last_ns = 0, None
    with foxglove.open_mcap(out, allow_overwrite=True, context=context) as writer:
        replay = _Replay(scene, Outlet(context), round(1e9 / rate_hz), drops)
        with Path(run_mcap).open("rb") as stream:
            reader = RecordReader(stream)
            for record in reader:
                replay.message(record.kind, record.topic, record.payload, record.log_ns)
                messages += 1
                last_ns = record.log_ns
        if reader.metadata:
            writer.write_metadata(RUN_METADATA, reader.metadata)
        if last_ns is not None and replay.next_ns is not None:
            replay.frame(last_ns)
    return {
        "frames": replay.frames,
        "messages": messages,
        "drops": drops.snapshot(),
        "converged": scene.swarm.converged,
        "detections": [
            {"robot": f.robot, "event": f.name, "announced_ns": f.announced_ns, "detection_s": s}
            for f, s in scene.swarm.detections()
        ],
    }
