"""Run metrics of the paper's Section 5: settling step, pairwise distances."""

from __future__ import annotations

import numpy as np


def settling_step(costs, band: float = 0.1) -> int:
    """Smallest n with ``H_m <= (1 + band) H_final`` for every m >= n.

    ``costs[0]`` is the cost at the initial positions and ``costs[-1]`` the final one
    (the paper's "steps needed to reach 10% of the final cost", Sec. 5.2).
    """
    costs = np.asarray(costs, dtype=float)
    if costs.ndim != 1 or len(costs) == 0:
        raise ValueError("costs: expected a non-empty 1-D sequence")
    above = np.flatnonzero(costs > (1 + band) * costs[-1])
    return 0 if len(above) == 0 else int(above[-1] + 1)


def pairwise_distances(positions) -> np.ndarray:
    """Distances between all pairs i < j, shape (n (n - 1) / 2,), in the order of triu."""
    positions = np.asarray(positions, dtype=float)
    i, j = np.triu_indices(len(positions), k=1)
    return np.linalg.norm(positions[i] - positions[j], axis=1)


def min_pairwise_distance(positions) -> float:
    """Smallest distance between two agents (inf for fewer than two)."""
    d = pairwise_distances(positions)
    return float(d.min()) if len(d) else float("inf")
