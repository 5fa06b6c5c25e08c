"""The viewer's optional config file (JSON): what the wire does not say about a run.

The wire carries poses, statuses, sensor states (general cells only) and events, but not
the region, the density or, with one shared sensor, the sensors. The launcher and
``anicov compose`` write this file from the scenario (``config/view.json``,
:func:`deploy.process_configs.view_config`); without it the viewer draws what the wire
gives: the region as the hull of the agents' cells, ellipses for the robots whose sensor
state it hears.

Format (``--view-config FILE``; every field required, unknown ones refused)::

    {
      "region": [[0, 0], [5, 0], [5, 4], [0, 4]],     // convex polygon Q, metres
      "density": {"kind": "uniform", "value": 1.0},     // phi, as in scenario files
      "sensors": [{"a": 3, "b": 1, "c": 1, "theta": -1.5708}, ...],  // robot i: row i
      "cells": "exact"                                  // or "general" (curved cells)
    }

With ``"cells": "general"`` the agents publish no cell polygons (their cells may be
curved), so the viewer computes the general partition itself on a pixel grid.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from anicov.fields import LITERAL as f
from anicov.geometry import ConvexRegion, Density, Sensor

EXACT, GENERAL = "exact", "general"


@dataclass(frozen=True)
class ViewConfig:
    """What the viewer knows of a run besides the wire.

    Attributes
    ----------
    region : ConvexRegion or None
        Q, metres (None: unknown, drawn as the hull of the agents' cells).
    density : Density or None
        phi (needed for general cells).
    sensors : tuple of Sensor
        Robot ``i``'s sensor as configured (``a, b`` metres, ``theta`` radians); the
        actual orientation comes from the world's truth when it carries one.
    cells : str
        ``"exact"`` (the agents publish their cell polygons) or ``"general"``.
    """

    region: ConvexRegion | None = None
    density: Density | None = None
    sensors: tuple[Sensor, ...] = ()
    cells: str = EXACT

    @property
    def general(self) -> bool:
        """Whether the viewer computes the (curved) cells itself."""
        return self.cells == GENERAL


def view_config_from_dict(data: Any, name: str = "view-config") -> ViewConfig:
    """Validate a parsed view config; raises :class:`~anicov.fields.InputError`."""
    data = f.mapping(data, name)
    f.keys(data, name, required=("region", "density", "sensors", "cells"))
    sensors = f.sequence(data["sensors"], f"{name}.sensors", min_length=1)
    return ViewConfig(
        region=f.region(data["region"], f"{name}.region"),
        density=f.density(data["density"], f"{name}.density"),
        sensors=tuple(f.sensor(s, f"{name}.sensors[{i}]") for i, s in enumerate(sensors)),
        cells=f.text(data["cells"], f"{name}.cells", choices=(EXACT, GENERAL)),
    )


def load_view_config(path: str | Path | None) -> ViewConfig:
    """The config in file ``path``, or the empty config (everything from the wire)."""
    if path is None:
        return ViewConfig()
    return view_config_from_dict(f.load_json(path, "view-config"), "view-config")
