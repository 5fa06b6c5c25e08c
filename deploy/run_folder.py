"""The folder of one run: scenario copy, process configs, logs, recording, report."""

from __future__ import annotations

import json
import time
from pathlib import Path

from anicov.fields import InputError
from deploy.graph import RunGraph
from deploy.scenario import Scenario


class RunFolder:
    """The files of one run under ``root``.

    Parameters
    ----------
    root : Path
        Created if missing; refused if it already holds a recording.
    """

    def __init__(self, root: Path) -> None:
        self.root = root
        if self.mcap.exists():
            raise InputError(
                f"--out: {str(root)!r} already holds a run (run.mcap); choose a new folder"
            )
        (root / "config").mkdir(parents=True, exist_ok=True)
        (root / "logs").mkdir(exist_ok=True)

    @property
    def mcap(self) -> Path:
        """The recording."""
        return self.root / "run.mcap"

    @property
    def scenario(self) -> Path:
        """Copy of the scenario file."""
        return self.root / "scenario.toml"

    def config(self, name: str) -> Path:
        """Config file of process ``name``."""
        return self.root / "config" / f"{name}.json"

    def log(self, name: str) -> Path:
        """Log file of process ``name``."""
        return self.root / "logs" / f"{name}.log"

    def write_configs(self, scenario: Scenario, graph: RunGraph) -> None:
        """The scenario copy and the JSON config of every node of ``graph``."""
        self.scenario.write_text(scenario.source, encoding="utf-8")
        for name, config in graph.configs().items():
            self.config(name).write_text(json.dumps(config, indent=1) + "\n", encoding="utf-8")


def default_out(name: str) -> Path:
    """``runs/<scenario>-<YYYYmmdd-HHMMSS>``, unique."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    path = Path("runs") / f"{name}-{stamp}"
    suffix = 1
    while path.exists():
        suffix += 1
        path = Path("runs") / f"{name}-{stamp}-{suffix}"
    return path
