"""The ``anicov`` command: one subcommand per job, each living in its own module.

Every module named here provides ``add_arguments(parser)`` and ``run(args) -> int``; the
module is imported only when its subcommand runs, so ``anicov cells`` never loads Zenoh.
Exit codes: 0 success, 2 bad input (the message names the field), 1 anything else.
"""

from __future__ import annotations

import argparse
import importlib
import sys

SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "cells": ("anicov.cases", "compute the partition of one configuration (JSON in, JSON out)"),
    "study": ("anicov.study.cli", "run a centralized numerical study (paper Sec. 5)"),
    "run": ("deploy.launcher", "run a scenario as processes over Zenoh, then report it"),
    "report": ("deploy.report", "rebuild a run's summary and figures from its run.mcap"),
    "router": ("deploy.router", "serve a Zenoh router on explicit endpoints"),
    "agent": ("agents.node", "run one robot's onboard controller"),
    "world": ("sim_world.node", "run the world simulator (the robots' dynamics)"),
    "tracker": ("tracker.node", "run the camera tracker (poses from the world's truth)"),
    "density": ("density.node", "run the density process (a moving density, on the wire)"),
    "recorder": ("deploy.recorder", "record every message of a run to an MCAP file"),
    "view": ("viewer.node", "serve a running swarm live to Foxglove (WebSocket)"),
    "compose": ("deploy.compose", "write a scenario's docker-compose folder"),
}


def main(argv: list[str] | None = None) -> int:
    """Parse ``argv`` (default: ``sys.argv[1:]``) and run the chosen subcommand; the exit code.

    Only the chosen subcommand's module (:data:`SUBCOMMANDS`) is imported, for its flags
    and its ``run(args)``; a ``run`` returning None counts as exit code 0.
    """
    parser = argparse.ArgumentParser(
        prog="anicov",
        description="Voronoi coverage control with anisotropic sensors, as processes over Zenoh.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    chosen = (argv if argv is not None else sys.argv[1:])[:1]
    for name, (module_name, help_text) in SUBCOMMANDS.items():
        command = sub.add_parser(name, help=help_text)
        if chosen == [name]:
            module = importlib.import_module(module_name)
            module.add_arguments(command)
            command.set_defaults(handler=module.run)
    args = parser.parse_args(argv)
    return int(args.handler(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
