"""The centralized simulation of the paper's Section 5: positions in, histories out.

Pure: no files, no clocks, no global random state. Randomness comes in as a
``numpy.random.Generator`` argument; progress goes out through an optional callback.

One step at positions ``p_k``: partition (exact when the agents share one sensor, grid
otherwise), record ``H(p_k)``, move (``lloyd``: ``p <- C``; ``euler``:
``p <- p - dt_s k (p - C)``, eq. 20). The run stops after the first step whose largest
displacement is below ``tolerance`` (``converged``) or after ``max_steps``. The final
positions are partitioned once more, so ``costs`` has ``steps + 1`` entries and
``costs[0]`` is the cost at the start, as :func:`~anicov.geometry.settling_step` expects.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from anicov.geometry import (
    ConvexRegion,
    Sensor,
    grid_partition,
    pairwise_distances,
    partition,
    settling_step,
)


@dataclass(frozen=True)
class Snapshot:
    """The partition's moments at one configuration.

    Attributes
    ----------
    mass : (n,); centroids : (n, 2); cost : (n,)
        Per agent, physical space. An agent whose cell carries no mass has its own
        position as centroid (it has no reason to move).
    """

    mass: np.ndarray
    centroids: np.ndarray
    cost: np.ndarray

    @property
    def total_cost(self) -> float:
        return float(np.sum(self.cost))


@dataclass(frozen=True, eq=False)
class Problem:
    """Region, density and sensors: everything a step needs except the positions.

    Parameters
    ----------
    region : ConvexRegion
    density : UniformDensity or GaussianMixture
    sensor : Sensor or None
        Shared by every agent (exact partition).
    sensors : tuple of Sensor or None
        One per agent (grid partition of pixel side ``resolution``), if ``sensor`` is None.
        If they are all equal the exact partition is used anyway.
    resolution : float or None
    """

    region: ConvexRegion
    density: Any
    sensor: Sensor | None = None
    sensors: tuple[Sensor, ...] | None = None
    resolution: float | None = None

    def __post_init__(self) -> None:
        if (self.sensor is None) == (self.sensors is None):
            raise ValueError("problem: expected exactly one of sensor and sensors")
        if self.sensors is not None:
            object.__setattr__(self, "sensors", tuple(self.sensors))
            if all(s == self.sensors[0] for s in self.sensors):
                object.__setattr__(self, "sensor", self.sensors[0])
            elif not (self.resolution and self.resolution > 0):
                raise ValueError("resolution: expected a number > 0 for unequal sensors")

    @property
    def exact(self) -> bool:
        """Whether the exact equal-orientation partition is used."""
        return self.sensor is not None

    def evaluate(self, positions: np.ndarray) -> Snapshot:
        """Moments of the anisotropic Voronoi partition of ``positions`` (n, 2)."""
        if self.exact:
            cells = partition(self.sensor, self.region, positions, self.density)
            mass, centroids, cost = cells.mass, cells.centroids, cells.cost
        else:
            grid = grid_partition(list(self.sensors), self.region, positions, self.density,
                                  self.resolution)
            mass, centroids, cost = grid.mass, grid.centroids, grid.cost
        empty = ~((mass > 0) & np.all(np.isfinite(centroids), axis=1))
        if np.any(empty):
            centroids = np.where(empty[:, None], positions, centroids)
        return Snapshot(np.asarray(mass), np.asarray(centroids), np.asarray(cost))

    def isotropic(self) -> Problem:
        """The same problem with circular sensors ``a = b = c = 1`` (paper Fig. 6c)."""
        return Problem(self.region, self.density, sensor=Sensor(1.0, 1.0, 1.0, 0.0))


@dataclass(frozen=True)
class Law:
    """How agents move towards their centroids.

    Parameters
    ----------
    kind : {"lloyd", "euler"}
    gain : float
        k of eq. 20 (1/s); euler only.
    dt_s : float
        Time step (s); euler only. ``gain * dt_s <= 1`` keeps each agent in its cell.
    """

    kind: str
    gain: float | None = None
    dt_s: float | None = None

    def __post_init__(self) -> None:
        if self.kind == "lloyd":
            return
        if self.kind != "euler":
            raise ValueError(f"law: expected 'lloyd' or 'euler', got {self.kind!r}")
        if not (self.gain and self.gain > 0 and self.dt_s and self.dt_s > 0):
            raise ValueError("law: euler needs gain > 0 and dt_s > 0")

    def apply(self, positions: np.ndarray, centroids: np.ndarray) -> np.ndarray:
        """Next positions (n, 2)."""
        if self.kind == "lloyd":
            return centroids.copy()
        return positions - self.dt_s * self.gain * (positions - centroids)


@dataclass(frozen=True, eq=False)
class Run:
    """The history of one simulation.

    Attributes
    ----------
    positions : ndarray, shape (steps + 1, n, 2)
        ``positions[k]`` are the positions after k steps.
    costs : ndarray, shape (steps + 1,)
        ``H`` at ``positions[k]``.
    final : Snapshot
        The partition at the final positions.
    converged : bool
        Whether the last step moved every agent by less than the tolerance.
    """

    positions: np.ndarray
    costs: np.ndarray
    final: Snapshot
    converged: bool

    @property
    def steps(self) -> int:
        return len(self.costs) - 1

    @property
    def n(self) -> int:
        return self.positions.shape[1]

    @property
    def initial_positions(self) -> np.ndarray:
        return self.positions[0]

    @property
    def final_positions(self) -> np.ndarray:
        return self.positions[-1]

    @property
    def final_cost(self) -> float:
        return float(self.costs[-1])

    @property
    def settling_step(self) -> int:
        """Steps until H stays within 10 % of its final value (paper Sec. 5.2)."""
        return settling_step(self.costs)

    @cached_property
    def distances(self) -> np.ndarray:
        """Pairwise distances per step, shape (steps + 1, n (n - 1) / 2), triu order."""
        return np.stack([pairwise_distances(p) for p in self.positions])

    @property
    def min_distance(self) -> float:
        """Smallest distance between two agents over the whole run (inf if n < 2)."""
        return float(self.distances.min()) if self.distances.size else float("inf")

    @property
    def centroid_gap(self) -> float:
        """``max_i |p_i - C_i|`` at the end: 0 at a centroidal Voronoi configuration."""
        gap = self.final_positions - self.final.centroids
        return float(np.max(np.hypot(gap[:, 0], gap[:, 1])))

    @property
    def monotone(self) -> bool:
        """Whether H never increased by more than round-off along the run."""
        scale = max(float(np.max(np.abs(self.costs))), 1e-300)
        return bool(np.all(np.diff(self.costs) <= 1e-12 * scale))


def simulate(problem: Problem, initial_positions, law: Law, tolerance: float,
             max_steps: int, on_step: Callable[[int, float], None] | None = None) -> Run:
    """Run the coverage law from ``initial_positions`` (n, 2) until it settles.

    Parameters
    ----------
    tolerance : float
        Stop after a step whose largest displacement (length units) is below this.
    max_steps : int
    on_step : callable(step, cost), optional
        Called after every step with the step number (1-based) and ``H`` before it.
    """
    if not (tolerance > 0):
        raise ValueError(f"tolerance: expected a number > 0, got {tolerance!r}")
    if max_steps < 1:
        raise ValueError(f"max_steps: expected an integer >= 1, got {max_steps!r}")
    current = np.array(initial_positions, dtype=float).reshape(-1, 2)
    history = [current]
    costs = []
    converged = False
    for step in range(1, max_steps + 1):
        snapshot = problem.evaluate(current)
        costs.append(snapshot.total_cost)
        moved = law.apply(current, snapshot.centroids)
        displacement = float(np.max(np.hypot(*(moved - current).T)))
        current = moved
        history.append(current)
        if on_step is not None:
            on_step(step, costs[-1])
        if displacement < tolerance:
            converged = True
            break
    final = problem.evaluate(current)
    costs.append(final.total_cost)
    return Run(np.stack(history), np.array(costs), final, converged)


def random_start(rng: np.random.Generator, box, n: int) -> np.ndarray:
    """``n`` distinct positions uniform in ``box`` = [[xmin, ymin], [xmax, ymax]]."""
    box = np.asarray(box, dtype=float)
    positions = rng.uniform(box[0], box[1], size=(n, 2))
    while len(np.unique(positions, axis=0)) < n:  # probability zero, but be exact
        positions = rng.uniform(box[0], box[1], size=(n, 2))
    return positions


def derive_seed(base_seed: int, n: int) -> int:
    """The seed of the run with ``n`` agents: deterministic in (base seed, n), 0..2^32-1."""
    return int(np.random.SeedSequence([base_seed, n]).generate_state(1)[0])
