"""The centralized simulation of the paper's Section 5: positions in, histories out.

Pure: no files, no clocks, no global random state. Randomness comes in as a
``numpy.random.Generator`` argument; progress goes out through an optional callback.

One step at positions ``p_k`` and orientations ``theta_k``: partition, record
``H(p_k, theta_k)``, move (``lloyd``: ``p <- C``; ``euler``: ``p <- p - dt_s k (p - C)``,
eq. 20) and, with ``orientation = "optimise"`` (beyond the paper's Remark 4), turn:

- ``lloyd``: ``theta_i <- theta_i*``, the best orientation for the same cell's second
  moment about the *new* ``p_i`` (:func:`~anicov.geometry.orientation.optimal_orientation`);
  H never increases (see :mod:`anicov.geometry.orientation`);
- ``euler``: ``theta_i <- theta_i - dt_s k_theta dH/dtheta_i`` with
  ``dH/dtheta_i = trace(dL_i/dtheta M_i)``, ``M_i`` about the current ``p_i``.

Cells (``method``): the exact equal-orientation partition (Qhull) while every agent's
sensor is the same, otherwise the certified quadtree of
:func:`~anicov.geometry.general_partition` with finest box side ``resolution``; its cost
bound is recorded per step. The run stops after the first step whose largest
displacement is below ``tolerance`` and whose largest turn is below
``tolerance_theta_rad`` (``converged``) or after ``max_steps``. The final configuration is
partitioned once more, so ``costs`` has ``steps + 1`` entries and ``costs[0]`` is the cost
at the start, as :func:`~anicov.geometry.settling_step` expects.

A density that moves (:class:`~anicov.geometry.MovingMixture`), the tracking law ``tvd``
and the ``rk4`` integrator run in :func:`track` instead: continuous time ``t_k = k dt_s``,
the partition of ``phi(., t)`` at every evaluation, and ``p_dot = -k (p - C)`` (``euler``,
eq. 20, Lloyd's descent) or ``p_dot = k (C - p) + dC/dt`` (``tvd``) integrated by explicit
Euler or by classical Runge-Kutta (four partitions per step). Its run also records the
times, the centroids and so the tracking errors ``|C_i - p_i|`` at every step.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from anicov.geometry import (
    ConvexRegion,
    DensityState,
    MovingMixture,
    Sensor,
    general_partition,
    pairwise_distances,
    partition,
    settling_step,
)
from anicov.geometry.orientation import optimal_orientation, orientation_gradient

ORIENTATIONS = ("fixed", "optimise")
INTEGRATORS = ("euler", "rk4")


@dataclass(frozen=True)
class Snapshot:
    """The partition's moments at one configuration.

    Attributes
    ----------
    mass : (n,); centroids : (n, 2); cost : (n,)
        Per agent, physical space. An agent whose cell carries no mass has its own
        position as centroid (it has no reason to move).
    second : (n, 2, 2) or None
        ``M_i = int_{V_i} (q - p_i)(q - p_i)^T phi`` about each agent's position (only
        when asked for, or from the quadtree).
    cost_error : (n,)
        The stated bound on each agent's cost error (0 for the exact partition).
    method : {"exact", "quadtree"}
    """

    mass: np.ndarray
    centroids: np.ndarray
    cost: np.ndarray
    second: np.ndarray | None = None
    cost_error: np.ndarray | None = None
    method: str = "exact"

    @property
    def total_cost(self) -> float:
        """The coverage cost H: the agents' costs summed."""
        return float(np.sum(self.cost))

    @property
    def cost_bound(self) -> float:
        """Stated bound on the error of :attr:`total_cost`: the sum of the agents' bounds."""
        return 0.0 if self.cost_error is None else float(np.sum(self.cost_error))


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
        One per agent (quadtree partition of finest box side ``resolution``), if ``sensor``
        is None. If they are all equal the exact partition is used anyway.
    resolution : float or None
        Finest quadtree box side (length); needed for unequal sensors, and with a shared
        sensor whose orientations are optimised.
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
        """Whether the exact equal-orientation partition is used (for the initial sensors)."""
        return self.sensor is not None

    def initial_sensors(self, n: int) -> tuple[Sensor, ...]:
        """Every agent's sensor at the start, length ``n``."""
        if self.sensors is not None:
            if len(self.sensors) != n:
                raise ValueError(f"sensors: expected one per agent ({n}), got {len(self.sensors)}")
            return self.sensors
        return (self.sensor,) * n

    def evaluate(
        self, positions: np.ndarray, sensors: tuple[Sensor, ...] | None = None, second: bool = False
    ) -> Snapshot:
        """Moments of the anisotropic Voronoi partition of ``positions`` (n, 2).

        Parameters
        ----------
        sensors : tuple of Sensor, optional
            The agents' current sensors (default: the problem's own).
        second : bool
            Also compute the second moments about the positions for the exact partition
            (the quadtree always has them).
        """
        if sensors is None:
            shared = self.sensor
            sensors = self.sensors
        else:
            sensors = tuple(sensors)
            shared = sensors[0] if all(s == sensors[0] for s in sensors) else None
        moments = None
        cost_error = None
        if shared is not None:
            cells = partition(shared, self.region, positions, self.density)
            mass, centroids, cost = cells.mass, cells.centroids, cells.cost
            if second:
                moments = self.density.moments(cells.soup, origins=cells.positions).second
            method = "exact"
        else:
            if not (self.resolution and self.resolution > 0):
                raise ValueError("resolution: expected a number > 0 for unequal sensors")
            cells = general_partition(
                list(sensors), self.region, positions, self.density, self.resolution
            )
            mass, centroids, cost = cells.mass, cells.centroids, cells.cost
            moments, cost_error = cells.second, cells.cost_error
            method = "quadtree"
        empty = ~((mass > 0) & np.all(np.isfinite(centroids), axis=1))
        if np.any(empty):
            centroids = np.where(empty[:, None], positions, centroids)
            if moments is not None:
                moments = np.where(empty[:, None, None], 0.0, moments)
        return Snapshot(
            np.asarray(mass),
            np.asarray(centroids),
            np.asarray(cost),
            None if moments is None else np.asarray(moments),
            None if cost_error is None else np.asarray(cost_error),
            method,
        )

    @property
    def moving(self) -> bool:
        """Whether the density changes in time (a :class:`~anicov.geometry.MovingMixture`)."""
        return isinstance(self.density, MovingMixture)

    def density_at(self, t_s: float):
        """``phi(., t_s)``: the moving density's :class:`DensityState`, or the static one."""
        return self.density.state(t_s) if self.moving else self.density

    def tracking(self, positions: np.ndarray, t_s: float) -> tuple[Snapshot, np.ndarray]:
        """The exact partition of ``phi(., t_s)`` and each cell's centroid rate.

        Parameters
        ----------
        positions : (n, 2)
        t_s : float
            Seconds since the start.

        Returns
        -------
        snapshot : Snapshot
            As :meth:`evaluate` gives it at ``t_s``.
        centroid_rates : (n, 2)
            ``dC_i/dt`` of each cell held fixed, per second (0 for a static density and
            for a cell without mass).
        """
        if self.sensor is None:
            raise ValueError("sensor: tracking needs one shared sensor (exact cells)")
        density = self.density_at(t_s)
        cells = partition(self.sensor, self.region, positions, density)
        centroids = cells.centroids
        rates = np.zeros_like(centroids)
        if isinstance(density, DensityState):
            rates = density.moments_and_centroid_rates(cells.soup, cells.positions)[1]
        empty = ~((cells.mass > 0) & np.all(np.isfinite(centroids), axis=1))
        if np.any(empty):
            centroids = np.where(empty[:, None], positions, centroids)
            rates = np.where(empty[:, None], 0.0, rates)
        snapshot = Snapshot(np.asarray(cells.mass), np.asarray(centroids), np.asarray(cells.cost))
        return snapshot, rates

    def isotropic(self) -> Problem:
        """The same problem with circular sensors ``a = b = c = 1`` (paper Fig. 6c)."""
        return Problem(self.region, self.density, sensor=Sensor(1.0, 1.0, 1.0, 0.0))

    def with_orientation(self, theta_rad: float) -> Problem:
        """Every agent with the shared sensor turned to ``theta_rad`` (fixed, exact)."""
        if self.sensor is None or (
            self.sensors is not None and any(s != self.sensor for s in self.sensors)
        ):
            raise ValueError("problem: a common orientation needs one shared sensor")
        s = self.sensor
        return Problem(
            self.region,
            self.density,
            sensor=Sensor(s.a, s.b, s.c, theta_rad),
            resolution=self.resolution,
        )


def second_about(
    second: np.ndarray,
    mass: np.ndarray,
    centroids: np.ndarray,
    positions: np.ndarray,
    new_positions: np.ndarray,
) -> np.ndarray:
    """Second moments (n, 2, 2) of the same cells about ``new_positions`` (n, 2).

    ``M_u = int (q - u)(q - u)^T phi = M_p - m (d_c d_u^T + d_u d_c^T) + m d_u d_u^T`` with
    ``d_c = C - p``, ``d_u = u - p``, from ``M_p`` (about ``positions``), the masses (n,)
    and the centroids (n, 2). For ``u = C`` it is ``M_p - m d_c d_c^T``.
    """
    d_c = centroids - positions
    d_u = new_positions - positions
    cross = np.einsum("ni,nj->nij", d_c, d_u)
    return (
        second
        - mass[:, None, None] * (cross + np.swapaxes(cross, 1, 2))
        + mass[:, None, None] * np.einsum("ni,nj->nij", d_u, d_u)
    )


@dataclass(frozen=True)
class Law:
    """How agents move towards their centroids, and whether they turn.

    Parameters
    ----------
    kind : {"lloyd", "euler", "tvd"}
        ``tvd``: ``p_dot = k (C - p) + dC/dt`` (:func:`~anicov.geometry.tvd`), run by
        :func:`track`.
    gain : float
        k of eq. 20 (1/s); euler and tvd only.
    dt_s : float
        Time step (s); euler and tvd only. ``gain * dt_s <= 1`` keeps each agent in its
        cell.
    orientation : {"fixed", "optimise"}
        ``optimise``: lloyd turns every sensor to its cell's best orientation each step;
        euler descends ``theta_dot = -k_theta dH/dtheta``.
    gain_theta_1_s : float or None
        ``k_theta`` (euler + optimise only), rad/s per (cost/rad): ``theta_dot`` in rad/s
        per unit of ``dH/dtheta``.
    integrator : {"euler", "rk4"}
        How :func:`track` integrates ``p_dot`` (euler and tvd only): explicit Euler, or
        classical Runge-Kutta.
    """

    kind: str
    gain: float | None = None
    dt_s: float | None = None
    orientation: str = "fixed"
    gain_theta_1_s: float | None = None
    integrator: str = "euler"

    def __post_init__(self) -> None:
        if self.orientation not in ORIENTATIONS:
            raise ValueError(
                f"law: expected orientation 'fixed' or 'optimise', got {self.orientation!r}"
            )
        turning = self.kind == "euler" and self.orientation == "optimise"
        if turning and not (self.gain_theta_1_s and self.gain_theta_1_s > 0):
            raise ValueError("law: euler with orientation 'optimise' needs gain_theta_1_s > 0")
        if not turning and self.gain_theta_1_s is not None:
            raise ValueError(
                "law: gain_theta_1_s is only used by euler with orientation 'optimise'"
            )
        if self.integrator not in INTEGRATORS:
            raise ValueError(f"law: expected integrator 'euler' or 'rk4', got {self.integrator!r}")
        if self.kind == "lloyd":
            if self.integrator != "euler":
                raise ValueError("law: lloyd jumps to the centroid; it has no integrator")
            return
        if self.kind not in ("euler", "tvd"):
            raise ValueError(f"law: expected 'lloyd', 'euler' or 'tvd', got {self.kind!r}")
        if self.kind == "tvd" and self.orientation != "fixed":
            raise ValueError("law: tvd holds the orientations (orientation 'fixed')")
        if not (self.gain and self.gain > 0 and self.dt_s and self.dt_s > 0):
            raise ValueError(f"law: {self.kind} needs gain > 0 and dt_s > 0")

    @property
    def optimises(self) -> bool:
        """Whether the law turns the sensors (orientation ``optimise``)."""
        return self.orientation == "optimise"

    @property
    def fixed(self) -> Law:
        """The same law with the orientations held."""
        return Law(self.kind, self.gain, self.dt_s, integrator=self.integrator)

    @property
    def tracks(self) -> bool:
        """Whether the law runs in :func:`track` (``tvd``, or integrated by ``rk4``)."""
        return self.kind == "tvd" or self.integrator == "rk4"

    def velocity(
        self, positions: np.ndarray, centroids: np.ndarray, centroid_rates: np.ndarray
    ) -> np.ndarray:
        """``p_dot`` (n, 2): ``k (C - p)``, plus ``dC/dt`` for ``tvd`` (euler and tvd only)."""
        velocity = self.gain * (centroids - positions)
        return velocity + centroid_rates if self.kind == "tvd" else velocity

    def apply(self, positions: np.ndarray, centroids: np.ndarray) -> np.ndarray:
        """Next positions (n, 2)."""
        if self.kind == "lloyd":
            return centroids.copy()
        return positions - self.dt_s * self.gain * (positions - centroids)

    def turn(
        self,
        sensors: tuple[Sensor, ...],
        positions: np.ndarray,
        moved: np.ndarray,
        snapshot: Snapshot,
    ) -> np.ndarray:
        """Next orientations (n,), radians (the current ones when fixed)."""
        thetas = np.array([s.theta for s in sensors])
        if not self.optimises:
            return thetas
        if self.kind == "lloyd":
            about = second_about(
                snapshot.second, snapshot.mass, snapshot.centroids, positions, moved
            )
            return np.array(
                [optimal_orientation(s, m) for s, m in zip(sensors, about, strict=True)]
            )
        gradient = np.array(
            [orientation_gradient(s, m) for s, m in zip(sensors, snapshot.second, strict=True)]
        )
        return thetas - self.dt_s * self.gain_theta_1_s * gradient


@dataclass(frozen=True, eq=False)
class Run:
    """The history of one simulation.

    Attributes
    ----------
    positions : ndarray, shape (steps + 1, n, 2)
        ``positions[k]`` are the positions after k steps.
    costs : ndarray, shape (steps + 1,)
        ``H`` at ``positions[k]`` (and ``orientations[k]``).
    final : Snapshot
        The partition at the final configuration.
    converged : bool
        Whether the last step moved every agent by less than the tolerance (and turned
        every sensor by less than the angular tolerance).
    orientations : ndarray, shape (steps + 1, n), or None
        Every agent's orientation per step, radians (None: all held at the start's).
    cost_bounds : ndarray, shape (steps + 1,), or None
        The stated bound on the error of each ``costs[k]`` (None: all exact, 0).
    sensors : tuple of Sensor
        The agents' sensors at the end (orientations included); empty if not recorded.
    methods : tuple of str
        The partition methods the run used, in the order first used.
    times_s : ndarray, shape (steps + 1,), or None
        ``t_k`` of each configuration, seconds (runs of :func:`track` only).
    centroids : ndarray, shape (steps + 1, n, 2), or None
        ``C_i(p(t_k), t_k)`` at each configuration (runs of :func:`track` only).
    """

    positions: np.ndarray
    costs: np.ndarray
    final: Snapshot
    converged: bool
    orientations: np.ndarray | None = None
    cost_bounds: np.ndarray | None = None
    sensors: tuple[Sensor, ...] = field(default=())
    methods: tuple[str, ...] = ("exact",)
    times_s: np.ndarray | None = None
    centroids: np.ndarray | None = None

    @property
    def tracking_errors(self) -> np.ndarray | None:
        """``|C_i - p_i|`` per configuration and agent, shape (steps + 1, n), or None."""
        if self.centroids is None:
            return None
        gap = self.centroids - self.positions
        return np.hypot(gap[..., 0], gap[..., 1])

    @property
    def mean_tracking_error_last_half(self) -> float | None:
        """The mean of :attr:`tracking_errors` over agents and ``t >= t_end / 2``."""
        errors = self.tracking_errors
        if errors is None:
            return None
        return float(np.mean(errors[self.times_s >= self.times_s[-1] / 2]))

    @property
    def steps(self) -> int:
        """The number of steps the run took (one fewer than the configurations)."""
        return len(self.costs) - 1

    @property
    def n(self) -> int:
        """The number of agents."""
        return self.positions.shape[1]

    @property
    def method(self) -> str:
        """``exact`` when every partition of the run was exact, else ``quadtree``."""
        return "quadtree" if "quadtree" in self.methods else "exact"

    @property
    def initial_positions(self) -> np.ndarray:
        """The start's positions, shape (n, 2)."""
        return self.positions[0]

    @property
    def final_positions(self) -> np.ndarray:
        """The positions after the last step, shape (n, 2)."""
        return self.positions[-1]

    @property
    def initial_orientations(self) -> np.ndarray:
        """The start's orientations, shape (n,), radians (the sensors' if none recorded)."""
        if self.orientations is not None:
            return self.orientations[0]
        return np.array([s.theta for s in self.sensors])

    @property
    def final_orientations(self) -> np.ndarray:
        """The final orientations, shape (n,), radians (the sensors' if none recorded)."""
        if self.orientations is not None:
            return self.orientations[-1]
        return np.array([s.theta for s in self.sensors])

    @property
    def final_cost(self) -> float:
        """H at the final configuration: the last of :attr:`costs`."""
        return float(self.costs[-1])

    @property
    def bounds(self) -> np.ndarray:
        """:attr:`cost_bounds`, zeros when the run was exact, shape (steps + 1,)."""
        return np.zeros(len(self.costs)) if self.cost_bounds is None else self.cost_bounds

    @property
    def final_cost_bound(self) -> float:
        """Stated bound on the error of :attr:`final_cost` (sum over the agents)."""
        return float(self.bounds[-1])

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
        """Whether H never increased by more than round-off plus the stated bound.

        ``H_{k+1} - H_k <= B_{k+1} + 1e-12 max |H|`` with ``B`` the cost bound of the
        partition at step k + 1 (0 when exact): the descent argument holds for the cells
        as computed, and only their cost can be off by ``B``.
        """
        scale = max(float(np.max(np.abs(self.costs))), 1e-300)
        return bool(np.all(np.diff(self.costs) <= self.bounds[1:] + 1e-12 * scale))


def default_tolerance_theta(tolerance: float, region: ConvexRegion) -> float:
    """The turn, radians, that moves a point one Q-diameter away by ``tolerance``."""
    return tolerance / region.diameter


def simulate(
    problem: Problem,
    initial_positions,
    law: Law,
    tolerance: float,
    max_steps: int,
    on_step: Callable[[int, float], None] | None = None,
    tolerance_theta_rad: float | None = None,
) -> Run:
    """Run the coverage law from ``initial_positions`` (n, 2) until it settles.

    Parameters
    ----------
    tolerance : float
        Stop after a step whose largest displacement (length units) is below this...
    max_steps : int
    on_step : callable(step, cost), optional
        Called after every step with the step number (1-based) and ``H`` before it.
    tolerance_theta_rad : float, optional
        ... and, when orientations are optimised, whose largest turn is below this
        (radians; default :func:`default_tolerance_theta`).
    """
    if not (tolerance > 0):
        raise ValueError(f"tolerance: expected a number > 0, got {tolerance!r}")
    if max_steps < 1:
        raise ValueError(f"max_steps: expected an integer >= 1, got {max_steps!r}")
    if tolerance_theta_rad is None:
        tolerance_theta_rad = default_tolerance_theta(tolerance, problem.region)
    if not (tolerance_theta_rad > 0):
        raise ValueError(f"tolerance_theta_rad: expected a number > 0, got {tolerance_theta_rad!r}")
    current = np.array(initial_positions, dtype=float).reshape(-1, 2)
    sensors = problem.initial_sensors(len(current))
    if law.optimises and not (problem.resolution and problem.resolution > 0):
        raise ValueError(
            "resolution: expected a number > 0 when orientations are optimised "
            "(their cells need the quadtree)"
        )
    history, turns, costs, bounds, methods = [current], [], [], [], []
    thetas = np.array([s.theta for s in sensors])
    turns.append(thetas)
    converged = False
    for step in range(1, max_steps + 1):
        snapshot = problem.evaluate(current, sensors, second=law.optimises)
        costs.append(snapshot.total_cost)
        bounds.append(snapshot.cost_bound)
        if snapshot.method not in methods:
            methods.append(snapshot.method)
        moved = law.apply(current, snapshot.centroids)
        new_thetas = law.turn(sensors, current, moved, snapshot)
        displacement = float(np.max(np.hypot(*(moved - current).T)))
        turned = float(np.max(np.abs(new_thetas - thetas), initial=0.0))
        current, thetas = moved, new_thetas
        if law.optimises:
            sensors = tuple(
                Sensor(s.a, s.b, s.c, float(t)) for s, t in zip(sensors, thetas, strict=True)
            )
        history.append(current)
        turns.append(thetas)
        if on_step is not None:
            on_step(step, costs[-1])
        if displacement < tolerance and turned < tolerance_theta_rad:
            converged = True
            break
    final = problem.evaluate(current, sensors, second=law.optimises)
    costs.append(final.total_cost)
    bounds.append(final.cost_bound)
    if final.method not in methods:
        methods.append(final.method)
    exact = methods == ["exact"]
    return Run(
        np.stack(history),
        np.array(costs),
        final,
        converged,
        np.stack(turns) if law.optimises else None,
        None if exact else np.array(bounds),
        sensors,
        tuple(methods),
    )


def track(
    problem: Problem,
    initial_positions,
    law: Law,
    tolerance: float,
    max_steps: int,
    on_step: Callable[[int, float], None] | None = None,
) -> Run:
    """Run ``law`` (euler or tvd) in continuous time on a density that may move.

    Step k goes from ``t_k = k dt_s`` to ``t_k + dt_s``; every evaluation partitions
    ``phi(., t)`` exactly (:meth:`Problem.tracking`). Positions that an integration stage
    would take outside Q are projected back onto it. The run stops after the first step
    whose largest displacement is below ``tolerance`` (only a density that stops can
    allow it) or after ``max_steps``; the final configuration is partitioned once more.

    Parameters
    ----------
    problem : Problem
        One shared sensor, orientations held.
    initial_positions : (n, 2)
    law : Law
        ``euler`` or ``tvd``, with its ``integrator``.
    tolerance : float
        Length units per step.
    max_steps : int
    on_step : callable(step, cost), optional
        Called after every step with the step number (1-based) and ``H`` before it.

    Returns
    -------
    Run
        With :attr:`Run.times_s` and :attr:`Run.centroids` filled in.
    """
    if law.kind not in ("euler", "tvd"):
        raise ValueError(f"law: tracking needs 'euler' or 'tvd', got {law.kind!r}")
    if law.optimises:
        raise ValueError("law: tracking holds the orientations (orientation 'fixed')")
    if not (tolerance > 0):
        raise ValueError(f"tolerance: expected a number > 0, got {tolerance!r}")
    if max_steps < 1:
        raise ValueError(f"max_steps: expected an integer >= 1, got {max_steps!r}")
    dt = law.dt_s
    region = problem.region

    def slope(positions: np.ndarray, t_s: float) -> np.ndarray:
        snapshot, rates = problem.tracking(positions, t_s)
        return law.velocity(positions, snapshot.centroids, rates)

    current = np.array(initial_positions, dtype=float).reshape(-1, 2)
    history, centroids, costs, times = [current], [], [], [0.0]
    converged = False
    for step in range(1, max_steps + 1):
        t = (step - 1) * dt
        snapshot, rates = problem.tracking(current, t)
        costs.append(snapshot.total_cost)
        centroids.append(snapshot.centroids)
        k1 = law.velocity(current, snapshot.centroids, rates)
        if law.integrator == "euler":
            moved = region.project(current + dt * k1)
        else:
            k2 = slope(region.project(current + 0.5 * dt * k1), t + 0.5 * dt)
            k3 = slope(region.project(current + 0.5 * dt * k2), t + 0.5 * dt)
            k4 = slope(region.project(current + dt * k3), t + dt)
            moved = region.project(current + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4))
        displacement = float(np.max(np.hypot(*(moved - current).T)))
        current = moved
        history.append(current)
        times.append(step * dt)
        if on_step is not None:
            on_step(step, costs[-1])
        if displacement < tolerance:
            converged = True
            break
    final, _ = problem.tracking(current, times[-1])
    costs.append(final.total_cost)
    centroids.append(final.centroids)
    return Run(
        np.stack(history),
        np.array(costs),
        final,
        converged,
        sensors=problem.initial_sensors(len(current)),
        times_s=np.array(times),
        centroids=np.stack(centroids),
    )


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


def evenly_spaced_orientations(count: int) -> np.ndarray:
    """``count`` orientations ``k pi / count``, k = 0 .. count - 1, in [0, pi), radians."""
    return np.arange(count) * (math.pi / count)
