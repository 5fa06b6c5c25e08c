"""A run read back from its MCAP file alone, with its scenario parsed.

The format and its reader are :mod:`anicov.swarm.recording`; this adds the scenario (a
deploy type) to what it reads.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from anicov.swarm import recording as swarm_recording
from deploy.scenario import Scenario, parse_scenario


@dataclasses.dataclass(frozen=True, eq=False)
class Recording(swarm_recording.Recording):
    """:class:`anicov.swarm.recording.Recording` and the scenario parsed from it."""

    scenario: Scenario


def read_recording(path: Path) -> Recording:
    """Read ``path`` (a ``run.mcap``); ``ValueError`` if it holds no scenario or no truth."""
    base = swarm_recording.read(path)
    fields = {f.name: getattr(base, f.name) for f in dataclasses.fields(base)}
    return Recording(**fields, scenario=parse_scenario(base.scenario_text))
