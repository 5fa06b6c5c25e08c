"""The coverage math: pure functions and frozen dataclasses, no I/O, no clocks.

- :class:`Sensor`: ``F``, ``L`` of eq. 2.
- :class:`ConvexRegion`: Q.
- :class:`UniformDensity`, :class:`GaussianMixture`: phi, with exact polygon moments.
- :mod:`motion <anicov.geometry.motion>`: densities that move (:class:`MovingMixture`);
  at any t a :class:`DensityState` (the mixture with its rates), which gives
  ``d phi / d t`` and each cell's exact centroid rate ``dC/dt``.
- :func:`partition`: the exact equal-orientation partition (all agents, Qhull).
- :func:`local_cell`: one agent's cell from its neighbours, with a certificate.
- :func:`general_cell`: one agent's general (unequal metrics) cell, certified, by an
  adaptive quadtree with a rigorous error bound; :func:`general_partition` for all.
- :func:`grid_partition`: the general partition on a pixel grid (label images).
- :mod:`orientation <anicov.geometry.orientation>`: dH/dtheta, the best orientation,
  rate-limited turns and orientation consensus (Remark 4).
- :mod:`buffered <anicov.geometry.buffered>`: buffered cells and targets, which keep
  robots of radius ``r`` at least ``2 r`` apart (finite-size robots).
- :mod:`control <anicov.geometry.control>`: eqs. 20, 24-25, Lloyd and Euler steps, and
  the time-varying-density tracking law (``tvd``) for single integrators and unicycles.
- :mod:`metrics <anicov.geometry.metrics>`: settling step, pairwise distances.
"""

from .control import euler_step, lloyd_step, single_integrator, tvd, tvd_unicycle, unicycle
from .density import Density, DensityState, GaussianBump, GaussianMixture, UniformDensity
from .general import GeneralCell, GeneralPartition, general_cell, general_partition, metric_floor
from .grid import GridPartition, grid_partition
from .local import LocalCell, local_cell
from .metrics import min_pairwise_distance, pairwise_distances, settling_step
from .moments import Moments, PolygonSoup
from .motion import Circle, Linear, MovingBump, MovingMixture, Pulse, Stationary, Waypoints
from .partition import Partition, partition
from .region import ConvexRegion
from .sensor import Sensor

__all__ = [
    "Circle",
    "ConvexRegion",
    "Density",
    "DensityState",
    "GaussianBump",
    "GaussianMixture",
    "GeneralCell",
    "GeneralPartition",
    "GridPartition",
    "Linear",
    "LocalCell",
    "Moments",
    "MovingBump",
    "MovingMixture",
    "Partition",
    "PolygonSoup",
    "Pulse",
    "Sensor",
    "Stationary",
    "UniformDensity",
    "Waypoints",
    "euler_step",
    "general_cell",
    "general_partition",
    "grid_partition",
    "local_cell",
    "lloyd_step",
    "metric_floor",
    "min_pairwise_distance",
    "pairwise_distances",
    "partition",
    "settling_step",
    "single_integrator",
    "tvd",
    "tvd_unicycle",
    "unicycle",
]
