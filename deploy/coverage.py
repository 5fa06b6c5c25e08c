"""The exact partition of recorded positions, guarded for robots on the boundary of Q.

Recorded truth can put a robot exactly on the boundary of Q (the world keeps bodies in
Q by projecting them onto it). :func:`anicov.geometry.partition` builds its cells by
mirroring generators across the edges of Q, which gives wrong cells for a generator *on*
an edge (its mirror is itself: cells then overlap or leave Q; their masses no longer add
up to Q's). The report checks that sum and, when it fails, clips every cell against the
bisectors instead (:func:`~anicov.geometry.partition.clip_cell`, exact for any position
in Q).
"""

from __future__ import annotations

import numpy as np

from anicov.geometry import ConvexRegion, Partition, PolygonSoup, Sensor, partition
from anicov.geometry.density import Density
from anicov.geometry.partition import clip_cell, measure

MASS_TOLERANCE = 1e-9


def exact_partition(sensor: Sensor, region: ConvexRegion, positions_m: np.ndarray,
                    density: Density) -> Partition:
    """The anisotropic partition of ``positions_m`` (n, 2), valid on the boundary too."""
    cells = partition(sensor, region, positions_m, density)
    whole = float(density.moments(PolygonSoup.from_polygons([region.vertices])).mass[0])
    if abs(float(np.sum(cells.mass)) - whole) <= MASS_TOLERANCE * whole:
        return cells
    solution_region = region.transformed(sensor.F)
    z = sensor.to_solution(cells.positions)
    clipped = [clip_cell(solution_region, z[i], np.delete(z, i, axis=0)) for i in range(len(z))]
    soup = PolygonSoup.from_polygons(clipped).transformed(sensor.F_inv)
    return measure(sensor, cells.positions, soup, density)
