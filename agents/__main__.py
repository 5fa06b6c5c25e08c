"""``python -m agents --id I --agent-config FILE.json [zenoh flags]``: run one agent."""

import argparse
import signal
import sys


def _exit_during_startup(signum: int, _frame) -> None:
    """SIGINT/SIGTERM before the agent runs: nothing to clean up yet, so exit 0 at once."""
    raise SystemExit(0)


def main() -> int:
    """Parse the command line and run the agent; returns the exit code."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _exit_during_startup)
    from agents.node import add_arguments, run  # heavy imports (numpy, scipy, zenoh)

    parser = argparse.ArgumentParser(prog="python -m agents")
    add_arguments(parser)
    return run(parser.parse_args())


if __name__ == "__main__":
    sys.exit(main())
