"""Exact anisotropic Voronoi partitions for equal orientations (Assumption 2, Lemma 2).

With one shared sensor ``F``, the anisotropic cells are ``F^-1`` of the ordinary Voronoi
cells of ``z_i = F p_i`` clipped to ``F Q`` (Proposition 1). Cells are convex polygons,
computed here exactly up to floating point: all of them at once with Qhull (generators
mirrored across every edge of ``F Q``, which makes the clipped cells exact for a convex
region), or one of them from a subset of agents by half-plane clipping, the way a robot
computes its own cell onboard.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from itertools import chain

import numpy as np

from .density import Density
from .moments import Moments, PolygonSoup, cell_centroids
from .region import ConvexRegion
from .sensor import Sensor

_MIRROR_ALL_BELOW = 160  # sites x edges under which mirroring everything beats two passes
_ON_BOUNDARY = 1e-9  # a site this close (relative to Q's diameter) to an edge line is on it


@dataclass(frozen=True, eq=False)
class Partition:
    """Per-agent cells and moments in physical space.

    Attributes
    ----------
    positions : ndarray, shape (n, 2)
        Generators p_i.
    soup : PolygonSoup
        Counter-clockwise cell polygons ``V_i*`` in physical space (see :attr:`cells`).
    mass : ndarray, shape (n,)
        ``int_{V_i*} phi dq``.
    centroids : ndarray, shape (n, 2)
        ``C_{V_i*}`` (equal to ``F^-1`` of the solution-space centroid).
    polar : ndarray, shape (n,)
        ``int_{V_i*} ||q - C_i||_L^2 phi dq``: the polar moment about the centroid.
    cost : ndarray, shape (n,)
        ``int_{V_i*} ||q - p_i||_L^2 phi dq`` = ``polar + mass ||p_i - C_i||_L^2``.
    """

    positions: np.ndarray
    soup: PolygonSoup
    mass: np.ndarray
    centroids: np.ndarray
    polar: np.ndarray
    cost: np.ndarray

    @cached_property
    def cells(self) -> list[np.ndarray]:
        """Cell polygons, one (k_i, 2) array per agent."""
        return self.soup.polygons()

    @property
    def total_cost(self) -> float:
        """The coverage cost H (eq. 10)."""
        return float(np.sum(self.cost))


def partition(sensor: Sensor, region: ConvexRegion, positions, density: Density) -> Partition:
    """The anisotropic Voronoi partition of ``region`` by ``positions`` (n, 2), n >= 1.

    Positions must be distinct and inside the region (a robot outside Q has no sensible
    cell); otherwise ``ValueError``.
    """
    positions = _checked_positions(positions, region)
    solution_region = region.transformed(sensor.F)
    z = sensor.to_solution(positions)
    cells = voronoi_cells(solution_region, z).transformed(sensor.F_inv)
    return measure(sensor, positions, cells, density)


def measure(sensor: Sensor, positions: np.ndarray, cells: PolygonSoup,
            density: Density) -> Partition:
    """Moments and costs of given physical cells (one per position)."""
    about_agent: Moments = density.moments(cells, origins=positions)
    offsets = cell_centroids(about_agent, cells, density.max_value, positions)
    cost = about_agent.metric_trace(sensor.L)
    polar = cost - about_agent.mass * np.einsum("ni,ij,nj->n", offsets, sensor.L, offsets)
    return Partition(positions, cells, about_agent.mass, positions + offsets, polar, cost)


def voronoi_cells(region: ConvexRegion, sites: np.ndarray) -> PolygonSoup:
    """Euclidean Voronoi cells of ``sites`` (n, 2) clipped to the convex ``region``.

    Each site is mirrored across the region's edge lines its cell crosses: the bisector
    of a site and its mirror is the edge line itself, and a mirror is never closer than
    its original to a point of the region, so the cells of the augmented Qhull diagram
    are exactly the clipped cells. With few sites, every site is mirrored across every
    edge in one pass; otherwise a first pass, with four far guard sites bounding every
    cell, finds which edges each cell crosses. A site on an edge line would coincide
    with its mirror; its cell is clipped directly (:func:`clip_cell`) instead.
    """
    n = len(sites)
    if n <= 2 or _collinear(sites):
        return PolygonSoup.from_polygons(
            [clip_cell(region, sites[i], np.delete(sites, i, axis=0)) for i in range(n)])
    signed = sites @ region.normals.T - region.offsets  # (n, k), <= 0 inside
    on_boundary = np.any(signed > -_ON_BOUNDARY * region.diameter, axis=1)
    far = 10.0 * (region.diameter + float(np.max(np.abs(region.vertices))))
    guards = np.array([[-far, -far], [far, -far], [far, far], [-far, far]])
    if n * len(region.offsets) <= _MIRROR_ALL_BELOW:
        crosses = np.ones_like(signed, dtype=bool)
    else:
        guarded = PolygonSoup(*_cells_of(np.concatenate([sites, guards]), n))
        outside = (guarded.vertices @ region.normals.T - region.offsets) > 0  # (V, k)
        crosses = guarded.sum_by_polygon(outside) > 0  # (n, k)
    site_idx, edge_idx = np.nonzero(crosses & ~on_boundary[:, None])
    mirrors = sites[site_idx] - 2 * signed[site_idx, edge_idx, None] * region.normals[edge_idx]
    cells = PolygonSoup.from_flat(*_cells_of(np.concatenate([sites, guards, mirrors]), n))
    if not np.any(on_boundary):
        return cells
    polygons = cells.polygons()
    for i in np.flatnonzero(on_boundary):
        polygons[i] = clip_cell(region, sites[i], np.delete(sites, i, axis=0))
    return PolygonSoup.from_polygons(polygons)


def _cells_of(points: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Voronoi cells of the first ``n`` points, as flat vertices and sizes (any orientation)."""
    # Imported here: a robot process only clips its own cell and is spared scipy.spatial.
    from scipy.spatial import Voronoi

    diagram = Voronoi(points)
    regions = [diagram.regions[r] for r in diagram.point_region[:n]]
    sizes = np.fromiter(map(len, regions), dtype=np.intp, count=n)
    index = np.fromiter(chain.from_iterable(regions), dtype=np.intp, count=int(sizes.sum()))
    return diagram.vertices[index], sizes


def clip_cell(region: ConvexRegion, site: np.ndarray, others: np.ndarray) -> np.ndarray:
    """The Voronoi cell of ``site`` against ``others`` (m, 2), clipped to ``region``.

    Half-plane clipping (Sutherland-Hodgman against each bisector); (k, 2) vertices,
    counter-clockwise, or an empty (0, 2) array if a coincident site leaves nothing.
    """
    polygon = region.vertices
    others = np.asarray(others, dtype=float).reshape(-1, 2)
    gap = np.linalg.norm(others - site, axis=1)
    order = np.argsort(gap)
    for other, distance in zip(others[order], gap[order], strict=True):
        if distance > 2 * np.max(np.linalg.norm(polygon - site, axis=1)):
            break  # this bisector, and every farther one, misses the cell
        normal = other - site
        offset = 0.5 * (other @ other - site @ site)  # keep {q : normal . q <= offset}
        polygon = _clip_halfplane(polygon, normal, offset)
        if len(polygon) == 0:
            break
    return polygon


def _clip_halfplane(polygon: np.ndarray, normal: np.ndarray, offset: float) -> np.ndarray:
    side = polygon @ normal - offset
    inside = side <= 0
    if np.all(inside):
        return polygon
    if not np.any(inside):
        return np.zeros((0, 2))
    nxt = np.roll(np.arange(len(polygon)), -1)
    out = []
    for i, j in zip(range(len(polygon)), nxt, strict=True):
        if inside[i]:
            out.append(polygon[i])
        if inside[i] != inside[j]:
            t = side[i] / (side[i] - side[j])
            out.append(polygon[i] + t * (polygon[j] - polygon[i]))
    return np.array(out)


def _collinear(sites: np.ndarray) -> bool:
    d = sites - sites[0]
    scale = float(np.max(np.abs(d))) or 1.0
    return bool(np.all(np.abs(d[:, 0] * d[-1, 1] - d[:, 1] * d[-1, 0]) <= 1e-12 * scale * scale)
                and np.all(np.abs(d[1:, 0] * d[1, 1] - d[1:, 1] * d[1, 0])
                           <= 1e-12 * scale * scale))


def _checked_positions(positions, region: ConvexRegion) -> np.ndarray:
    try:
        positions = np.array(positions, dtype=float)
    except (TypeError, ValueError):
        raise ValueError("positions: expected a list of [x, y] pairs") from None
    if positions.ndim != 2 or positions.shape[1] != 2 or len(positions) == 0:
        raise ValueError(f"positions: expected a non-empty list of [x, y], got shape "
                         f"{positions.shape}")
    if not np.all(np.isfinite(positions)):
        raise ValueError("positions: expected finite numbers")
    outside = np.flatnonzero(~region.contains(positions, tol=1e-9 * max(region.diameter, 1.0)))
    if len(outside):
        raise ValueError(f"positions[{outside[0]}]: {positions[outside[0]].tolist()} is outside "
                         "the region")
    ordered = positions[np.lexsort(positions.T[::-1])]
    if np.any(np.all(ordered[1:] == ordered[:-1], axis=1)):
        raise ValueError("positions: two agents share one position")
    return positions
