"""The density process's config file (JSON), validated with errors naming the field.

Format (``--density-config FILE``; fields with a default may be left out)::

    {
      "density": {"kind": "gaussian_mixture", "base": 0.1,   // phi, as in scenario files,
                  "components": [{"weight": 1.0,            // moving components allowed
                                  "mean": [5, 5],           // a still one's, metres
                                  "cov": [[0.3, 0.0], [0.0, 0.3]],
                                  "motion": {"kind": "circle", "center": [5, 5],
                                             "radius_m": 3, "omega_rad_s": 0.2,
                                             "phase_rad": 0.0},
                                  "modulation": {"kind": "pulse", "period_s": 10,
                                                 "width_s": 4}}]},
      "publish_rate_hz": 10.0,    // frames per simulated second (default 10)
      "time_scale": 1.0,          // simulated seconds per wall-clock second (default 1)
      "truth_timeout_s": 1.0      // no truth this long (simulated): the clock is lost
    }

The density table is the scenario's (docs/studies.md: every ``motion`` kind and the
``modulation``). Times are the world's simulated time: the process takes its clock from
the truth stamps (:mod:`density.schedule`). ``publish_rate_hz`` and ``truth_timeout_s``
are simulated; ``time_scale`` converts them to the process's wall clock and extrapolates the world's
time between two truth frames. A uniform or static mixture is accepted (it is published
as a density whose rates are 0). Unknown fields are refused (they are usually typos).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from anicov.fields import LITERAL as f
from anicov.geometry import GaussianMixture, MovingMixture, UniformDensity
from anicov.geometry.motion import MovingBump, Stationary

_FIELDS = ("density", "publish_rate_hz", "time_scale", "truth_timeout_s")


@dataclass(frozen=True)
class DensityConfig:
    """Validated settings of the density process.

    Attributes
    ----------
    mixture : MovingMixture
        phi(q, t) (a static density as one whose components stand still; a uniform one
        as its base).
    publish_rate_hz : float
        Frames per simulated second.
    time_scale : float
        Simulated seconds per wall-clock second.
    truth_timeout_s : float
        Simulated seconds without a truth frame after which the world's clock counts as
        lost (publishing pauses until it comes back).
    """

    mixture: MovingMixture
    publish_rate_hz: float = 10.0
    time_scale: float = 1.0
    truth_timeout_s: float = 1.0


def as_moving(density: UniformDensity | GaussianMixture | MovingMixture) -> MovingMixture:
    """``density`` as a :class:`MovingMixture` (a static one stands still)."""
    if isinstance(density, MovingMixture):
        return density
    if isinstance(density, UniformDensity):
        return MovingMixture(density.value, ())
    return MovingMixture(
        density.base,
        tuple(MovingBump(b.weight, b.cov, Stationary(b.mean)) for b in density.bumps),
    )


def density_config_from_dict(data: Any, name: str = "density-config") -> DensityConfig:
    """Validate a parsed density config; raises :class:`~anicov.fields.InputError`."""
    data = f.mapping(data, name)
    f.keys(data, name, required=("density",), optional=_FIELDS[1:])
    density = f.density(data["density"], f"{name}.density", moving=True)
    rate = f.number(data.get("publish_rate_hz", 10.0), f"{name}.publish_rate_hz", positive=True)
    scale = f.number(data.get("time_scale", 1.0), f"{name}.time_scale", positive=True)
    timeout = f.number(data.get("truth_timeout_s", 1.0), f"{name}.truth_timeout_s", positive=True)
    return DensityConfig(as_moving(density), rate, scale, timeout)


def load_density_config(path: str | Path) -> DensityConfig:
    """Read and validate a density config file."""
    return density_config_from_dict(f.load_json(path, "density-config"), "density-config")
