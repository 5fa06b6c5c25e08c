"""Study files: TOML that sets every parameter of a centralized study, validated.

A study is one run (``agents.n`` or ``agents.initial_positions``), optionally repeated
with isotropic sensors from the same start (``isotropic_comparison``), with the
orientations held and optimised from the same start (``orientation_comparison``), or
with Lloyd's descent and the tracking law on a moving density (``tracking_comparison``),
or a sweep over the number of agents (``sweep``) with seeded random starts. Every field is
checked and an unknown key is an error, so a typo never silently falls back to a default. The field
reference is in docs/studies.md (*Study files*), checked against this module by
tests/unit/test_docs.py.
"""

from __future__ import annotations

import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from anicov.fields import PROSE as check
from anicov.fields import InputError, density_to_dict, sensor_to_dict
from anicov.geometry import ConvexRegion, MovingMixture, Sensor

LAWS = ("lloyd", "euler", "tvd")
ORIENTATIONS = ("fixed", "optimise")
INTEGRATORS = ("euler", "rk4")
#: Default number of common orientations ``k pi / K`` an orientation comparison tries.
DEFAULT_COMMON_ORIENTATIONS = 12
NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")
#: Default finest quadtree box side (general case): this fraction of Q's longest side.
DEFAULT_RESOLUTION_FRACTION = 1.0 / 250
TOP_LEVEL_KEYS = (
    "name",
    "description",
    "region",
    "density",
    "sensor",
    "sensors",
    "resolution",
    "agents",
    "sweep",
    "law",
    "gain",
    "dt_s",
    "tolerance",
    "max_steps",
    "isotropic_comparison",
    "orientation",
    "gain_theta_1_s",
    "tolerance_theta_rad",
    "orientation_comparison",
    "common_orientations",
    "integrator",
    "tracking_comparison",
)


@dataclass(frozen=True, eq=False)
class AgentsConfig:
    """How the agents start.

    Attributes
    ----------
    n : int or None
        Number of agents (None when ``sweep`` gives it).
    seed : int or None
        Base seed of the random starts (None with explicit positions).
    start_box : ndarray, shape (2, 2), or None
        ``[[xmin, ymin], [xmax, ymax]]``: starts are uniform in this box.
    initial_positions : ndarray, shape (n, 2), or None
    """

    n: int | None
    seed: int | None
    start_box: np.ndarray | None
    initial_positions: np.ndarray | None


@dataclass(frozen=True, eq=False)
class StudyConfig:
    """A validated study.

    Attributes
    ----------
    name : str
        Also the default output folder ``out/<name>``.
    region : ConvexRegion
    density : UniformDensity, GaussianMixture or MovingMixture
    sensor : Sensor or None
        The sensor every agent starts with (exact partition while they stay equal), or
        None when ``sensors`` is set.
    sensors : tuple of Sensor or None
        One sensor per agent (general case, quadtree of finest box side ``resolution``).
    resolution : float or None
        Finest quadtree box side (length units) whenever the sensors may differ
        (``sensors``, or orientations optimised); None otherwise.
    agents : AgentsConfig
    sweep : tuple of int or None
        Numbers of agents, one run each.
    law : {"lloyd", "euler", "tvd"}
        ``lloyd``: ``p <- C`` each step; ``euler``: ``p_dot = -k (p - C)`` (eq. 20);
        ``tvd``: ``p_dot = k (C - p) + dC/dt``.
    gain : float or None
        k (1/s), euler and tvd only.
    dt_s : float or None
        Time step (s), euler and tvd only.
    tolerance : float
        A run stops when the largest agent displacement of a step is below this (length).
    max_steps : int
    isotropic_comparison : bool
        Also run ``a = b = c = 1`` from the same start (paper Fig. 6c).
    region_vertices : tuple of (x, y)
        The region as the file gave it (``region.vertices`` is normalised to CCW order).
    orientation : {"fixed", "optimise"}
        Whether the sensors' orientations are control variables (beyond Remark 4).
    gain_theta_1_s : float or None
        ``k_theta`` of ``theta_dot = -k_theta dH/dtheta`` (euler with turning runs only),
        rad/s per (cost/rad).
    tolerance_theta_rad : float or None
        With turning runs, a run also needs its largest turn in a step below this.
    orientation_comparison : bool
        Run the same start with orientations fixed and optimised (and, with a shared
        sensor, every common fixed orientation of ``common_orientations``).
    common_orientations : int or None
        K: the comparison tries the common orientations ``k pi / K``, k = 0 .. K - 1.
    integrator : {"euler", "rk4"}
        How euler and tvd runs integrate ``p_dot`` ("euler" for lloyd, unused).
    tracking_comparison : bool
        Run the start with ``euler`` (Lloyd's descent, eq. 20) and ``tvd``.
    """

    name: str
    description: str
    region: ConvexRegion
    density: Any
    sensor: Sensor | None
    sensors: tuple[Sensor, ...] | None
    resolution: float | None
    agents: AgentsConfig
    sweep: tuple[int, ...] | None
    law: str
    gain: float | None
    dt_s: float | None
    tolerance: float
    max_steps: int
    isotropic_comparison: bool
    region_vertices: tuple[tuple[float, float], ...] = ()
    orientation: str = "fixed"
    gain_theta_1_s: float | None = None
    tolerance_theta_rad: float | None = None
    orientation_comparison: bool = False
    common_orientations: int | None = None
    integrator: str = "euler"
    tracking_comparison: bool = False

    @property
    def moving(self) -> bool:
        """Whether the density moves."""
        return isinstance(self.density, MovingMixture)

    @property
    def turning(self) -> bool:
        """Whether some run optimises the orientations."""
        return self.orientation == "optimise" or self.orientation_comparison

    @property
    def agent_counts(self) -> tuple[int, ...]:
        """The N of every (anisotropic) run, in order."""
        if self.sweep is not None:
            return self.sweep
        return (int(self.agents.n),)

    def to_dict(self) -> dict:
        """The normalised study as plain JSON-ready values (echoed in results.json)."""
        agents: dict[str, Any] = {}
        if self.agents.n is not None:
            agents["n"] = self.agents.n
        if self.agents.seed is not None:
            agents["seed"] = self.agents.seed
        if self.agents.start_box is not None:
            agents["start_box"] = self.agents.start_box.tolist()
        if self.agents.initial_positions is not None:
            agents["initial_positions"] = self.agents.initial_positions.tolist()
        out: dict[str, Any] = {
            "name": self.name,
            "description": self.description,
            "region": ([list(v) for v in self.region_vertices] or self.region.to_list()),
            "density": density_to_dict(self.density),
        }
        if self.sensor is not None:
            out["sensor"] = sensor_to_dict(self.sensor)
        else:
            out["sensors"] = [sensor_to_dict(s) for s in self.sensors]
        if self.resolution is not None:
            out["resolution"] = self.resolution
        out["agents"] = agents
        if self.sweep is not None:
            out["sweep"] = list(self.sweep)
        out["law"] = self.law
        if self.law in ("euler", "tvd"):
            out["gain"] = self.gain
            out["dt_s"] = self.dt_s
            out["integrator"] = self.integrator
        if self.tracking_comparison:
            out["tracking_comparison"] = True
        out.update(
            tolerance=self.tolerance,
            max_steps=self.max_steps,
            isotropic_comparison=self.isotropic_comparison,
        )
        if self.orientation_comparison:
            out["orientation_comparison"] = True
            if self.common_orientations is not None:
                out["common_orientations"] = self.common_orientations
        else:
            out["orientation"] = self.orientation
        if self.gain_theta_1_s is not None:
            out["gain_theta_1_s"] = self.gain_theta_1_s
        if self.tolerance_theta_rad is not None:
            out["tolerance_theta_rad"] = self.tolerance_theta_rad
        return out


def builtin_studies() -> list[str]:
    """Names of the studies shipped in ``anicov/studies``."""
    folder = resources.files("anicov").joinpath("studies")
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def load_study(source: str | Path) -> StudyConfig:
    """A study from a built-in name (``"paper-5.1"``) or a path to a TOML file."""
    text, label = read_study_text(source)
    return parse_study_text(text, label)


def read_study_text(source: str | Path) -> tuple[str, str]:
    """(TOML text, label for messages) of a built-in name or a file path."""
    source = str(source)
    path = Path(source)
    if path.suffix == ".toml" or path.exists():
        try:
            return path.read_text(encoding="utf-8"), str(path)
        except (OSError, UnicodeDecodeError) as exc:
            raise InputError(
                f"study: cannot read {source!r}: {getattr(exc, 'strerror', None) or exc}"
            ) from None
    names = builtin_studies()
    if source not in names:
        raise InputError(
            f"study: expected a built-in study ({', '.join(names)}) or a .toml file, got {source!r}"
        )
    text = resources.files("anicov").joinpath("studies", f"{source}.toml").read_text("utf-8")
    return text, source


def parse_study_text(text: str, label: str = "study") -> StudyConfig:
    """Parse TOML text and validate it (:class:`InputError` on the first bad field)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{label}: not valid TOML ({exc})") from None
    return parse_study(data)


def parse_study(data: Mapping) -> StudyConfig:
    """Validate a decoded study table."""
    source = check.mapping(data, "")
    check.keys(
        source,
        "",
        required=("name", "region", "density", "agents", "law", "tolerance", "max_steps"),
        optional=tuple(k for k in TOP_LEVEL_KEYS),
    )
    name = check.text(source["name"], "name")
    if not NAME_PATTERN.match(name):
        raise InputError(
            f"name: expected letters, digits, '.', '_' or '-' (it names the "
            f"output folder), got {name!r}"
        )
    description = check.text(source.get("description", ""), "description")
    region = check.region(source["region"], "region")
    region_vertices = check.points(source["region"], "region")
    density = check.density(source["density"], "density", moving=True)

    sweep = None
    if "sweep" in source:
        raw = check.sequence(source["sweep"], "sweep", min_length=1)
        sweep = tuple(check.integer(v, f"sweep[{i}]", minimum=1) for i, v in enumerate(raw))
        if len(set(sweep)) != len(sweep):
            raise InputError(f"sweep: expected distinct numbers of agents, got {list(sweep)}")

    agents = _agents(source["agents"], region, sweep)

    if ("sensor" in source) == ("sensors" in source):
        raise InputError(
            "sensor: expected exactly one of 'sensor' (shared by all agents) "
            "or 'sensors' (one per agent), got " + ("both" if "sensor" in source else "neither")
        )
    orientation, comparison = _orientation(source, sweep)
    turning = orientation == "optimise" or comparison
    sensor, sensors, resolution = None, None, None
    if "sensor" in source:
        sensor = check.sensor(source["sensor"], "sensor")
        if "resolution" in source and not turning:
            raise InputError(
                "resolution: only used with 'sensors' (the general case) or "
                "orientation = \"optimise\"; a shared 'sensor' with fixed "
                "orientations is computed exactly"
            )
    else:
        if sweep is not None:
            raise InputError(
                "sensors: one sensor per agent cannot go with 'sweep' (N "
                "varies); use a shared 'sensor'"
            )
        raw = check.sequence(source["sensors"], "sensors", min_length=1)
        if len(raw) != agents.n:
            raise InputError(f"sensors: expected one per agent ({agents.n}), got {len(raw)}")
        sensors = tuple(check.sensor(s, f"sensors[{i}]") for i, s in enumerate(raw))
    if sensors is not None or turning:
        if "resolution" in source:
            resolution = check.number(source["resolution"], "resolution", positive=True)
        else:
            xmin, ymin, xmax, ymax = region.bounds
            resolution = DEFAULT_RESOLUTION_FRACTION * max(xmax - xmin, ymax - ymin)

    law = check.text(source["law"], "law", choices=LAWS)
    gain = dt_s = None
    if law in ("euler", "tvd"):
        for key in ("gain", "dt_s"):
            if key not in source:
                raise InputError(f'{key}: required field is missing (law = "{law}")')
        gain = check.number(source["gain"], "gain", positive=True)
        dt_s = check.number(source["dt_s"], "dt_s", positive=True)
        if gain * dt_s > 1:
            raise InputError(
                f"dt_s: expected gain * dt_s <= 1 (an Euler step must not "
                f"overshoot the centroid), got {gain} * {dt_s} = {gain * dt_s}"
            )
    else:
        for key in ("gain", "dt_s", "integrator"):
            if key in source:
                raise InputError(
                    f'{key}: only used with law = "euler" or "tvd" (law = "lloyd" jumps '
                    "to the centroid)"
                )
    integrator = check.text(source.get("integrator", "euler"), "integrator", choices=INTEGRATORS)
    tracking = _tracking(source, law, density, sensor, turning, comparison, sweep)
    gain_theta = _gain_theta(source, law, orientation, comparison)
    tolerance = check.number(source["tolerance"], "tolerance", positive=True)
    max_steps = check.integer(source["max_steps"], "max_steps", minimum=1)
    tolerance_theta = None
    if "tolerance_theta_rad" in source:
        if not turning:
            raise InputError(
                'tolerance_theta_rad: only used with orientation = "optimise" '
                "or orientation_comparison = true (fixed orientations do not "
                "turn)"
            )
        tolerance_theta = check.number(
            source["tolerance_theta_rad"], "tolerance_theta_rad", positive=True
        )
    elif turning:
        tolerance_theta = tolerance / region.diameter
    common = None
    if "common_orientations" in source:
        if not comparison:
            raise InputError("common_orientations: only used with orientation_comparison = true")
        if sensor is None:
            raise InputError(
                "common_orientations: only used with a shared 'sensor' (every "
                "agent turned to one common orientation), not with 'sensors'"
            )
        common = check.integer(
            source["common_orientations"], "common_orientations", minimum=1, maximum=360
        )
    elif comparison and sensor is not None:
        common = DEFAULT_COMMON_ORIENTATIONS
    isotropic = check.boolean(source.get("isotropic_comparison", False), "isotropic_comparison")
    return StudyConfig(
        name,
        description,
        region,
        density,
        sensor,
        sensors,
        resolution,
        agents,
        sweep,
        law,
        gain,
        dt_s,
        tolerance,
        max_steps,
        isotropic,
        tuple(map(tuple, region_vertices.tolist())),
        orientation,
        gain_theta,
        tolerance_theta,
        comparison,
        common,
        integrator,
        tracking,
    )


def _tracking(
    source: Mapping,
    law: str,
    density: Any,
    sensor: Sensor | None,
    turning: bool,
    comparison: bool,
    sweep: tuple[int, ...] | None,
) -> bool:
    """``tracking_comparison``, after the checks a moving density or ``tvd`` needs."""
    tracking = check.boolean(source.get("tracking_comparison", False), "tracking_comparison")
    moving = isinstance(density, MovingMixture)
    if tracking and law == "lloyd":
        raise InputError(
            'tracking_comparison: needs law = "euler" or "tvd" (it runs both, with the '
            "same gain and dt_s)"
        )
    if tracking and (sweep is not None or comparison):
        other = "sweep" if sweep is not None else "orientation_comparison"
        raise InputError(f"tracking_comparison: cannot go with '{other}'; remove one")
    if moving and law == "lloyd":
        raise InputError(
            'law: a moving density needs time: law = "euler" (eq. 20) or "tvd", with '
            'gain and dt_s (law = "lloyd" jumps, it has no time)'
        )
    if (moving or law == "tvd" or tracking) and (sensor is None or turning):
        why = "a moving density" if moving else ('law = "tvd"' if law == "tvd" else "tracking")
        raise InputError(
            f"sensor: {why} needs one shared 'sensor' with fixed orientations (exact "
            "cells, whose centroid rates are exact)"
        )
    return tracking


def _orientation(source: Mapping, sweep: tuple[int, ...] | None) -> tuple[str, bool]:
    """(``orientation``, ``orientation_comparison``) of a study table."""
    comparison = check.boolean(
        source.get("orientation_comparison", False), "orientation_comparison"
    )
    if comparison and sweep is not None:
        raise InputError(
            "orientation_comparison: cannot go with 'sweep' (N varies); compare "
            "one set of starts at a time"
        )
    if "orientation" in source and comparison:
        raise InputError(
            "orientation: not used with orientation_comparison = true (it runs "
            "both 'fixed' and 'optimise'); remove one"
        )
    orientation = check.text(
        source.get("orientation", "fixed"), "orientation", choices=ORIENTATIONS
    )
    return orientation, comparison


def _gain_theta(source: Mapping, law: str, orientation: str, comparison: bool) -> float | None:
    """``gain_theta_1_s``: required by euler runs that turn, refused everywhere else."""
    turning = orientation == "optimise" or comparison
    if law == "euler" and turning:
        if "gain_theta_1_s" not in source:
            why = "orientation_comparison = true" if comparison else 'orientation = "optimise"'
            raise InputError(
                f'gain_theta_1_s: required field is missing (law = "euler" '
                f"with {why}: k_theta of theta_dot = -k_theta dH/dtheta, "
                "rad/s per (cost/rad))"
            )
        return check.number(source["gain_theta_1_s"], "gain_theta_1_s", positive=True)
    if "gain_theta_1_s" in source:
        if law != "euler":
            raise InputError(
                'gain_theta_1_s: only used with law = "euler" (law = '
                '"lloyd" turns each sensor straight to its cell\'s best '
                "orientation)"
            )
        raise InputError(
            'gain_theta_1_s: only used with orientation = "optimise" or '
            'orientation_comparison = true (orientation = "fixed" holds '
            "theta)"
        )
    return None


def _agents(value: Any, region: ConvexRegion, sweep: tuple[int, ...] | None) -> AgentsConfig:
    source = check.mapping(value, "agents")
    check.keys(source, "agents", optional=("n", "seed", "start_box", "initial_positions"))
    has_box, has_list = "start_box" in source, "initial_positions" in source
    if has_box == has_list:
        raise InputError(
            "agents.start_box: expected exactly one of 'start_box' (random "
            "starts) or 'initial_positions', got " + ("both" if has_box else "neither")
        )
    n = None
    if "n" in source:
        n = check.integer(source["n"], "agents.n", minimum=1)
        if sweep is not None:
            raise InputError("agents.n: not used with 'sweep' (the sweep gives N); remove one")
    if has_list:
        if sweep is not None:
            raise InputError(
                "agents.initial_positions: cannot go with 'sweep' (N varies); use 'start_box'"
            )
        if "seed" in source:
            raise InputError("agents.seed: only used with 'start_box' (random starts)")
        positions = check.positions(source["initial_positions"], "agents.initial_positions", region)
        if n is not None and n != len(positions):
            raise InputError(
                f"agents.n: expected {len(positions)} (the number of initial_positions), got {n}"
            )
        positions.setflags(write=False)
        return AgentsConfig(len(positions), None, None, positions)
    if "seed" not in source:
        raise InputError("agents.seed: required field is missing (random starts need a seed)")
    seed = check.integer(source["seed"], "agents.seed", minimum=0, maximum=2**63 - 1)
    if n is None and sweep is None:
        raise InputError("agents.n: required field is missing (or give 'sweep')")
    box = check.points(source["start_box"], "agents.start_box", min_length=2)
    if len(box) != 2:
        raise InputError(
            f"agents.start_box: expected [[xmin, ymin], [xmax, ymax]], got {len(box)} points"
        )
    if not np.all(box[0] < box[1]):
        raise InputError(
            f"agents.start_box: expected xmin < xmax and ymin < ymax, got {box.tolist()}"
        )
    corners = np.array(
        [
            [box[0, 0], box[0, 1]],
            [box[1, 0], box[0, 1]],
            [box[1, 0], box[1, 1]],
            [box[0, 0], box[1, 1]],
        ]
    )
    if not np.all(region.contains(corners, tol=0.0)):
        raise InputError(f"agents.start_box: expected a box inside the region, got {box.tolist()}")
    box.setflags(write=False)
    return AgentsConfig(n, seed, box, None)
