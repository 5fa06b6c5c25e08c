"""The general anisotropic partition (Definition 1) on a pixel grid.

With unequal orientations the cell boundaries are conics (Lemma 1) and a cell may be
curved, non-convex or disconnected, with parts that hold no generator (Fig. 2b). No
closed form is used here: Q's bounding box is cut into square pixels of side
``resolution``; each pixel whose centre lies in Q goes to the agent that minimises
``||q - p_i||_{L_i}^2`` at the centre, and moments are midpoint sums.

Error bound. A pixel can be misassigned only if a cell boundary or Q's boundary crosses
it, and then, when boundaries are resolved (curvature radius and cell features larger
than a few pixels), its 3 x 3 neighbourhood holds two labels (outside Q counts as a
label). With ``M_i`` such mixed pixels next to agent i, ``A`` the pixel area,
``phi_max`` the density's maximum and ``kappa`` its curvature bound:

- mass:      ``|dm_i| <= phi_max A M_i + (kappa h^2 / 12) area_i``, the second term
  bounding the midpoint rule on a smooth phi (``mass_error``);
- centroid:  ``|dC_i| <= phi_max A M_i * D_i / m_i``, with ``D_i`` the largest distance
  from the centroid to a mixed pixel of i (plus a pixel diagonal) (``centroid_error``);
- cost:      ``|dH_i| <= phi_max A M_i * max ||q - p_i||_{L_i}^2`` over those pixels, plus
  the midpoint term (``cost_error``).

The bound is a worst case (errors of neighbouring pixels do not cancel in it); in
practice the error is 100 to 1000 times smaller. It shrinks linearly with the
resolution; the tests check it against the exact equal-orientation method.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .density import Density
from .region import ConvexRegion
from .sensor import Sensor

_CHUNK_PIXELS = 1 << 18


@dataclass(frozen=True, eq=False)
class GridPartition:
    """Per-agent moments of the general anisotropic partition on a grid.

    Attributes
    ----------
    labels : ndarray of int, shape (ny, nx)
        Owner of each pixel (-1 outside Q); row 0 is the bottom row.
    origin : ndarray, shape (2,)
        Lower-left corner of pixel (0, 0).
    resolution : float
        Pixel side h.
    mass, cost : (n,); centroids : (n, 2)
    mass_error, centroid_error, cost_error : (n,)
        The stated bounds (module docstring).
    """

    labels: np.ndarray
    origin: np.ndarray
    resolution: float
    mass: np.ndarray
    centroids: np.ndarray
    cost: np.ndarray
    mass_error: np.ndarray
    centroid_error: np.ndarray
    cost_error: np.ndarray

    @property
    def total_cost(self) -> float:
        """The coverage cost summed over the agents: ``sum(cost)``."""
        return float(np.sum(self.cost))


def grid_partition(
    sensors: list[Sensor], region: ConvexRegion, positions, density: Density, resolution: float
) -> GridPartition:
    """The anisotropic partition of Definition 1 for one sensor per agent.

    Parameters
    ----------
    sensors : list of Sensor, length n (orientations may differ)
    positions : array_like, shape (n, 2)
    resolution : float
        Pixel side, same unit as positions; must give at most ~50 million pixels.
    """
    positions = np.asarray(positions, dtype=float).reshape(-1, 2)
    n = len(positions)
    if len(sensors) != n:
        raise ValueError(f"sensors: expected one per agent ({n}), got {len(sensors)}")
    if not (resolution > 0 and np.isfinite(resolution)):
        raise ValueError(f"resolution: expected a number > 0, got {resolution!r}")
    xmin, ymin, xmax, ymax = region.bounds
    nx, ny = int(np.ceil((xmax - xmin) / resolution)), int(np.ceil((ymax - ymin) / resolution))
    if nx * ny > 50_000_000:
        raise ValueError(
            f"resolution: {resolution} gives {nx * ny} pixels; expected at most 50 million"
        )
    origin = np.array([xmin, ymin])
    xs = xmin + (np.arange(nx) + 0.5) * resolution
    ys = ymin + (np.arange(ny) + 0.5) * resolution
    metrics = np.stack([s.L for s in sensors])  # (n, 2, 2)

    labels = np.full(ny * nx, -1, dtype=np.intp)
    best = np.zeros(ny * nx)
    for start in range(0, ny * nx, _CHUNK_PIXELS):
        flat = np.arange(start, min(start + _CHUNK_PIXELS, ny * nx))
        centres = np.column_stack([xs[flat % nx], ys[flat // nx]])
        inside = region.contains(centres, tol=0.0)
        d = centres[:, None, :] - positions[None, :, :]  # (P, n, 2)
        dist = np.einsum("pni,nij,pnj->pn", d, metrics, d)
        owner = np.argmin(dist, axis=1)
        labels[flat] = np.where(inside, owner, -1)
        best[flat] = dist[np.arange(len(flat)), owner]
    labels = labels.reshape(ny, nx)

    area = resolution * resolution
    owned = labels.ravel() >= 0
    idx = labels.ravel()[owned]
    pix_y, pix_x = np.divmod(np.flatnonzero(owned), nx)
    q = np.column_stack([xs[pix_x], ys[pix_y]])
    weight = density(q) * area
    mass = np.bincount(idx, weight, minlength=n)
    first = np.column_stack([np.bincount(idx, weight * q[:, k], minlength=n) for k in (0, 1)])
    cost = np.bincount(idx, weight * best.ravel()[np.flatnonzero(owned)], minlength=n)
    with np.errstate(invalid="ignore", divide="ignore"):
        centroids = first / mass[:, None]

    band_owner, band_xy = _mixed_pixels(labels, xs, ys)
    band_count = np.bincount(band_owner, minlength=n)
    misassigned = density.max_value * area * band_count
    smooth = density.curvature_bound * resolution**2 / 12 * np.bincount(idx, minlength=n) * area
    mass_error = misassigned + smooth
    reach = np.zeros(n)
    reach_cost = np.zeros(n)
    if len(band_owner):
        gap = np.linalg.norm(band_xy - centroids[band_owner], axis=1) + resolution * np.sqrt(2)
        np.maximum.at(reach, band_owner, np.nan_to_num(gap))
        d = band_xy - positions[band_owner]
        band_cost = np.einsum("pi,pij,pj->p", d, metrics[band_owner], d)
        np.maximum.at(reach_cost, band_owner, band_cost)
    with np.errstate(invalid="ignore", divide="ignore"):
        centroid_error = misassigned * reach / mass
    cost_error = misassigned * reach_cost + smooth * np.max(reach_cost, initial=0.0)
    return GridPartition(
        labels,
        origin,
        float(resolution),
        mass,
        centroids,
        cost,
        mass_error,
        centroid_error,
        cost_error,
    )


def _mixed_pixels(labels: np.ndarray, xs: np.ndarray, ys: np.ndarray):
    """(agent, pixel centre) pairs for pixels whose 3 x 3 block mixes labels, agent in it."""
    padded = np.pad(labels, 1, constant_values=-1)
    ny, nx = labels.shape
    shifts = [
        padded[1 + dy : 1 + dy + ny, 1 + dx : 1 + dx + nx] for dy in (-1, 0, 1) for dx in (-1, 0, 1)
    ]
    block = np.stack(shifts)  # (9, ny, nx)
    mixed = np.any(block != labels[None], axis=0)
    my, mx = np.nonzero(mixed)
    present = block[:, my, mx]  # (9, M)
    pixel = np.broadcast_to(np.arange(len(my)), present.shape)
    keep = present >= 0
    pairs = np.unique(np.column_stack([pixel[keep], present[keep]]), axis=0)
    xy = np.column_stack([xs[mx[pairs[:, 0]]], ys[my[pairs[:, 0]]]])
    return pairs[:, 1], xy
