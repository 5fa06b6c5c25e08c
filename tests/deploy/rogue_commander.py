"""A stranger on the compose network trying to steer robot 0, run *inside* a container.

``python -c "$(cat rogue_commander.py)" ENDPOINT SWARM LAW``: a Zenoh client with no
credentials that, until SIGTERM, tries to open a session with the router and, whenever it
gets one, publishes on ``anicov/{SWARM}/cmd/0`` a full-speed command (sequence numbers far
ahead of the agent's) that would drive the robot away. Each attempt prints one line:
``rogue refused ...`` (no session) or ``rogue published N`` (the attack got a session).
It is a test tool, so it lives here and not in the image.
"""

import json
import signal
import sys
import threading

import zenoh

from anicov.wire import Command, cmd_key

CONNECT_TIMEOUT_MS = 2000
BURST = 50


def command(law: str, seq: int) -> Command:
    """Robot 0 at full speed towards +x, whatever its agent says."""
    controls = (
        {"vx_m_s": 1.0, "vy_m_s": 0.0}
        if law == "single_integrator"
        else {"v_m_s": 1.0, "omega_rad_s": 0.0}
    )
    return Command(robot=0, seq=seq, stamp_s=1e6, pose_stamp_s=1e6, law=law, **controls)


def main(endpoint: str, swarm: str, law: str) -> int:
    """Attack until SIGTERM."""
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    config = zenoh.Config()
    config.insert_json5("mode", '"client"')
    config.insert_json5("connect/endpoints", json.dumps([endpoint]))
    config.insert_json5("connect/timeout_ms", str(CONNECT_TIMEOUT_MS))
    config.insert_json5("scouting/multicast/enabled", "false")
    seq = 10**9
    while not stop.is_set():
        try:
            session = zenoh.open(config)
        except Exception as exc:
            print("rogue refused", type(exc).__name__, str(exc)[:200], flush=True)
            stop.wait(0.5)
            continue
        with session:
            publisher = session.declare_publisher(cmd_key(swarm, 0))
            for _ in range(BURST):
                seq += 1
                publisher.put(command(law, seq).encode())
                stop.wait(0.02)
            print("rogue published", BURST, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:4]))
