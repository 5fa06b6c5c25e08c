"""``anicov cells CASE.json``: the partition of one configuration, JSON in, JSON out.

Input (one JSON object)::

    {"region": [[x, y], ...],                      # convex polygon, >= 3 vertices
     "sensor": {"a": 3, "b": 1, "c": 1, "theta": -1.5707963267948966},  # shared, or
     "sensors": [{"a": .., "b": .., "c": .., "theta": ..}, ...],         # one per agent
     "positions": [[x, y], ...],                   # distinct, inside the region
     "density": {"kind": "uniform", "value": 1.0} |
                {"kind": "gaussian_mixture", "base": 0.1,
                 "components": [{"weight": 1.0, "mean": [x, y],
                                 "cov": [[sxx, sxy], [sxy, syy]]}]},
     "resolution": 0.005}                          # optional, "sensors" only

Output: ``{"method": "exact" | "grid", "agents": [{"mass", "centroid", "cost", ...}],
"total_cost"}``, all in physical space. With one shared sensor (or ``sensors`` all
equal) the exact equal-orientation partition is used and each agent carries its ``cell``
polygon; otherwise the grid partition of Definition 1, with ``mass_error``,
``centroid_error`` and ``cost_error`` bounds per agent and the ``resolution`` used.

Bad input exits with code 2 and one line on stderr naming the field.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from anicov.fields import PROSE as check
from anicov.fields import InputError
from anicov.geometry import ConvexRegion, Sensor, grid_partition, partition

#: Default grid resolution for the general case: this fraction of Q's longest side.
DEFAULT_RESOLUTION_FRACTION = 1e-3


@dataclass(frozen=True, eq=False)
class Case:
    """One validated configuration.

    Attributes
    ----------
    region : ConvexRegion
    sensors : tuple of Sensor
        Length 1 when one sensor is shared (``"sensor"``), else one per agent.
    positions : ndarray, shape (n, 2)
    density : UniformDensity or GaussianMixture
    resolution : float or None
        Grid pixel side, used only by the general (grid) method.
    """

    region: ConvexRegion
    sensors: tuple[Sensor, ...]
    positions: np.ndarray
    density: Any
    resolution: float | None

    @property
    def exact(self) -> bool:
        """Whether every agent has the same sensor, so the exact partition applies."""
        return all(s == self.sensors[0] for s in self.sensors)

    @property
    def grid_resolution(self) -> float:
        """The pixel side the grid method uses (given, or the default)."""
        if self.resolution is not None:
            return self.resolution
        xmin, ymin, xmax, ymax = self.region.bounds
        return DEFAULT_RESOLUTION_FRACTION * max(xmax - xmin, ymax - ymin)


def parse_case(data: Any) -> Case:
    """Validate a decoded JSON object; :class:`InputError` names the first bad field."""
    source = check.mapping(data, "")
    check.keys(
        source,
        "",
        required=("region", "positions", "density"),
        optional=("sensor", "sensors", "resolution"),
    )
    region = check.region(source["region"], "region")
    positions = check.positions(source["positions"], "positions", region)
    density = check.density(source["density"], "density")
    if ("sensor" in source) == ("sensors" in source):
        raise InputError(
            "sensor: expected exactly one of 'sensor' (shared by all agents) "
            "or 'sensors' (one per agent), got " + ("both" if "sensor" in source else "neither")
        )
    resolution = None
    if "sensor" in source:
        sensors = (check.sensor(source["sensor"], "sensor"),)
        if "resolution" in source:
            raise InputError(
                "resolution: only used with 'sensors' (the general, grid case); "
                "a shared 'sensor' is computed exactly"
            )
    else:
        raw = check.sequence(source["sensors"], "sensors")
        if len(raw) != len(positions):
            raise InputError(
                f"sensors: expected one per position ({len(positions)}), got {len(raw)}"
            )
        sensors = tuple(check.sensor(s, f"sensors[{i}]") for i, s in enumerate(raw))
        if "resolution" in source:
            resolution = check.number(source["resolution"], "resolution", positive=True)
    return Case(region, sensors, positions, density, resolution)


def compute(case: Case) -> dict:
    """The partition's per-agent mass, centroid and cost as a JSON-ready dict."""
    if case.exact:
        try:
            result = partition(case.sensors[0], case.region, case.positions, case.density)
        except ValueError as exc:  # geometry errors name the field already
            raise InputError(str(exc)) from None
        agents = [
            {
                "mass": float(result.mass[i]),
                "centroid": _point(result.centroids[i]),
                "cost": float(result.cost[i]),
                "cell": result.cells[i].tolist(),
            }
            for i in range(len(case.positions))
        ]
        return {"method": "exact", "agents": agents, "total_cost": result.total_cost}
    resolution = case.grid_resolution
    sensors = list(case.sensors)
    try:
        result = grid_partition(sensors, case.region, case.positions, case.density, resolution)
    except ValueError as exc:
        raise InputError(str(exc)) from None
    agents = [
        {
            "mass": float(result.mass[i]),
            "centroid": _point(result.centroids[i]),
            "cost": float(result.cost[i]),
            "mass_error": _float(result.mass_error[i]),
            "centroid_error": _float(result.centroid_error[i]),
            "cost_error": _float(result.cost_error[i]),
        }
        for i in range(len(case.positions))
    ]
    return {
        "method": "grid",
        "resolution": resolution,
        "agents": agents,
        "total_cost": result.total_cost,
    }


def cells_from_text(text: str) -> dict:
    """Decode, validate and compute one case given as JSON text."""
    return compute(parse_case(decode_json(text)))


def decode_json(text: str) -> Any:
    """JSON text -> Python objects; duplicate keys and invalid JSON are :class:`InputError`."""
    try:
        return json.loads(text, object_pairs_hook=_unique_keys)
    except json.JSONDecodeError as exc:
        raise InputError(
            f"input: not valid JSON ({exc.msg} at line {exc.lineno}, column {exc.colno})"
        ) from None


def _unique_keys(pairs: list[tuple[str, Any]]) -> Mapping:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise InputError(f"{key}: the key appears twice in one object")
        out[key] = value
    return out


def _float(value: float) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


def _point(value: np.ndarray) -> list[float | None]:
    return [_float(v) for v in value]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``anicov cells``."""
    parser.description = (
        "Compute the anisotropic Voronoi partition of one configuration: "
        "per-agent mass, centroid and cost (JSON on stdout)."
    )
    parser.add_argument(
        "case", metavar="CASE.json", help="the configuration file, or '-' to read standard input"
    )
    parser.add_argument(
        "--indent",
        type=int,
        default=None,
        metavar="N",
        help="pretty-print the JSON output with N spaces (default: one line)",
    )


def run(args: argparse.Namespace) -> int:
    """Entry point of ``anicov cells``; 0 on success, 2 on bad input."""
    try:
        if args.case == "-":
            text = sys.stdin.read()
        else:
            with open(args.case, encoding="utf-8") as handle:
                text = handle.read()
    except (OSError, UnicodeDecodeError) as exc:
        print(
            f"anicov cells: CASE: cannot read {args.case!r}: "
            f"{getattr(exc, 'strerror', None) or exc}",
            file=sys.stderr,
        )
        return 2
    try:
        result = cells_from_text(text)
    except InputError as exc:
        print(f"anicov cells: {exc}", file=sys.stderr)
        return 2
    json.dump(result, sys.stdout, indent=args.indent, allow_nan=False)
    sys.stdout.write("\n")
    return 0
