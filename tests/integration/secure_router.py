"""A router process configured from a json5 file, for the access-control tests.

``python -m tests.integration.secure_router --config router.json5 --listen ENDPOINT``
opens a router-mode session from the file (user/password authentication and the ACL of
:mod:`deploy.security`) on the explicit endpoint, prints ``router listening on
ENDPOINT`` once it accepts connections, and serves until SIGINT/SIGTERM (exit code 0).

It exists because ``anicov router`` (:mod:`deploy.router`) takes no ``--config`` yet; the
ACL has to be enforced by a router in another process than the test's sessions, as it is
in a run.
"""

from __future__ import annotations

import argparse
import sys

import zenoh

from anicov.runtime import stop_on_signals
from anicov.wire.session import make_config


def main(argv: list[str] | None = None) -> int:
    """Serve the router until SIGINT/SIGTERM; 1 if the config or endpoint is refused."""
    parser = argparse.ArgumentParser(
        prog="python -m tests.integration.secure_router", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--config", required=True, help="router json5 config file")
    parser.add_argument("--listen", required=True, help="endpoint, e.g. tcp/127.0.0.1:7447")
    args = parser.parse_args(argv)
    try:
        session = zenoh.open(make_config("router", listen=[args.listen], config_file=args.config))
    except (zenoh.ZError, ValueError) as exc:
        print(f"cannot open the router: {exc}", file=sys.stderr)
        return 1
    with stop_on_signals() as stop, session:
        print(f"router listening on {args.listen}", flush=True)
        while not stop.wait(0.2):  # timed: a SIGINT a Zenoh thread took still gets handled
            pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
