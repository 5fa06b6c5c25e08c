"""``python -m agents --id I --agent-config FILE.json [zenoh flags]``: run one agent."""

import argparse
import sys

from agents.node import add_arguments, run


def main() -> int:
    """Parse the command line and run the agent; returns the exit code."""
    parser = argparse.ArgumentParser(prog="python -m agents")
    add_arguments(parser)
    return run(parser.parse_args())


if __name__ == "__main__":
    sys.exit(main())
