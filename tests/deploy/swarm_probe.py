"""A watcher of a running swarm, run *inside* a container on the compose network.

``python -c "$(cat swarm_probe.py)" ENDPOINT SWARM [CONFIG]``: a Zenoh client of the
router (with the json5 credentials CONFIG of a secured router: the recorder's, which may
subscribe to everything and publish nothing, is enough) that prints, every
:data:`PERIOD_S`, one line ``probe {json}`` with what the tests decide on:

- ``alive``: robots whose liveliness token is present;
- ``converged``: :class:`anicov.swarm.SwarmView`'s test (every alive agent converged,
  none counting a dead robot as a neighbour), the one ``anicov run`` stops on;
- ``neighbours``: each alive agent's neighbours in its newest status;
- ``halted``: robots the world halts (no fresh command), from its newest status;
- ``positions``: ground-truth positions (metres) of every robot, from the newest truth;
- ``t_s``: when the line was printed (Unix seconds), to time what it shows.

It stops (exit 0) on SIGTERM. It is a test tool, so it lives here and not in the image.
"""

import json
import signal
import sys
import threading
import time

import zenoh

from anicov.swarm import SwarmView
from anicov.wire import (
    Status,
    TruthFrame,
    WorldStatus,
    alive_wildcard,
    robot_of_key,
    status_wildcard,
    truth_key,
    world_status_key,
)
from anicov.wire.session import make_config

PERIOD_S = 0.25


def main(endpoint: str, swarm: str, config_file: str | None = None) -> int:
    """Print the swarm's state every :data:`PERIOD_S` until SIGTERM."""
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    lock = threading.Lock()
    view = SwarmView()
    latest: dict = {"halted": [], "positions": {}}

    def on_status(sample: zenoh.Sample) -> None:
        status = Status.decode(sample.payload.to_bytes())
        with lock:
            view.on_status(status, time.monotonic())

    def on_token(sample: zenoh.Sample) -> None:
        robot = robot_of_key(str(sample.key_expr), swarm, "alive")
        with lock:
            view.on_liveliness(robot, sample.kind == zenoh.SampleKind.PUT)

    def on_world(sample: zenoh.Sample) -> None:
        world = WorldStatus.decode(sample.payload.to_bytes())
        with lock:
            latest["halted"] = [int(r) for r in world.halted]

    def on_truth(sample: zenoh.Sample) -> None:
        truth = TruthFrame.decode(sample.payload.to_bytes())
        with lock:
            latest["positions"] = {
                int(r): [float(x), float(y)]
                for r, x, y in zip(truth.ids, truth.x_m, truth.y_m, strict=True)
            }

    with zenoh.open(make_config("client", connect=[endpoint], config_file=config_file)) as session:
        subscribers = [
            session.declare_subscriber(status_wildcard(swarm), on_status),
            session.declare_subscriber(world_status_key(swarm), on_world),
            session.declare_subscriber(truth_key(swarm), on_truth),
            session.liveliness().declare_subscriber(alive_wildcard(swarm), on_token, history=True),
        ]
        while not stop.wait(PERIOD_S):
            with lock:
                line = {
                    "t_s": time.time(),  # the host's clock (containers share its kernel)
                    "alive": sorted(view.alive),
                    "converged": view.converged,
                    "neighbours": {
                        r: view.statuses[r].neighbours.tolist()
                        for r in sorted(view.alive)
                        if r in view.statuses
                    },
                    **latest,
                }
            print("probe", json.dumps(line), flush=True)
        for subscriber in subscribers:
            subscriber.undeclare()
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:4]))
