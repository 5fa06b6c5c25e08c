"""``python -m density --density-config FILE [--mode ... --connect ... --swarm NAME]``."""

from __future__ import annotations

import argparse
import sys

from density.node import add_arguments, run


def main(argv: list[str] | None = None) -> int:
    """Parse the flags and run the density process until SIGINT/SIGTERM; the exit code."""
    parser = argparse.ArgumentParser(prog="density", description=__doc__)
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
