"""``python -m tracker --tracker-config FILE [--mode ... --connect ... --swarm NAME]``."""

from __future__ import annotations

import argparse
import sys

import zenoh

from anicov.wire.runtime import add_logging_argument, configure_logging, stop_on_signals
from anicov.wire.session import add_zenoh_arguments, config_from_args
from tracker import node
from tracker.config import load_tracker_config


def main(argv: list[str] | None = None) -> int:
    """Parse the flags, load the config file and run the tracker until SIGINT/SIGTERM."""
    parser = argparse.ArgumentParser(prog="tracker", description=__doc__)
    parser.add_argument(
        "--tracker-config",
        required=True,
        metavar="FILE",
        help="tracker config JSON file (format: tracker.config)",
    )
    add_zenoh_arguments(parser)
    add_logging_argument(parser)
    args = parser.parse_args(argv)
    configure_logging(args.log_level)
    try:
        config = load_tracker_config(args.tracker_config)
        zenoh_config = config_from_args(args)
    except (ValueError, zenoh.ZError) as exc:
        parser.error(str(exc))
    with stop_on_signals() as stop:
        return node.main(config, zenoh_config, args.swarm, stop)


if __name__ == "__main__":
    sys.exit(main())
