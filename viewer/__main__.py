"""``python -m viewer [--connect ENDPOINT] [--swarm NAME] [--port 8765] ...``."""

from __future__ import annotations

import argparse
import sys

from viewer.node import add_arguments, run


def main(argv: list[str] | None = None) -> int:
    """Parse the flags and serve the swarm until SIGINT/SIGTERM; the exit code."""
    parser = argparse.ArgumentParser(prog="anicov view", description=__doc__)
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
