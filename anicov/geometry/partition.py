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
from .moments import Moments, PolygonSoup, Vertices, cell_centroids
from .region import ConvexRegion
from .sensor import Sensor

_MIRROR_ALL_BELOW = 160  # sites x edges under which mirroring everything beats two passes
_ON_BOUNDARY = 1e-9  # a site this close (relative to Q's diameter) to an edge line is on it
_NEAR_PARALLEL = 1e-2  # sine of the angle under which two edge lines are almost parallel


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
    cell, finds which edges each cell crosses. Only a site's own mirrors bound its cell.

    Two cases are ill-conditioned for Qhull, and those cells are clipped directly
    (:func:`clip_cell`, exact in the site's frame) instead, their sites mirrored nowhere:
    a site on an edge line (it would coincide with its mirror), and a cell that crosses
    two almost parallel edge lines (less than ~1e-2 rad apart, as at a vertex that barely
    turns). Its two mirrors then almost coincide, and the cell's corner where the lines
    meet is their intersection at that small angle, found by Qhull only to
    ``~eps |z| / angle``; Qhull may even merge the two mirrors and lose one line. Such
    regions take the two-pass route, to know which cells cross which edges.
    """
    n = len(sites)
    if n <= 2 or _collinear(sites):
        return PolygonSoup.from_polygons([_clipped(region, sites, i) for i in range(n)])
    signed = sites @ region.normals.T - region.offsets  # (n, k), <= 0 inside
    exact = np.any(signed > -_ON_BOUNDARY * region.diameter, axis=1)  # on an edge line
    parallel = _near_parallel_edges(region)
    far = 10.0 * (region.diameter + float(np.max(np.abs(region.vertices))))
    guards = np.array([[-far, -far], [far, -far], [far, far], [-far, far]])
    if n * len(region.offsets) <= _MIRROR_ALL_BELOW and not len(parallel):
        crosses = np.ones_like(signed, dtype=bool)
    else:
        guarded = PolygonSoup(*_cells_of(np.concatenate([sites, guards]), n))
        outside = (guarded.vertices @ region.normals.T - region.offsets) > 0  # (V, k)
        crosses = guarded.sum_by_polygon(outside) > 0  # (n, k)
        # Two almost coincident mirrors (see above): clip that cell instead.
        exact |= np.any(crosses[:, parallel[:, 0]] & crosses[:, parallel[:, 1]], axis=1)
    site_idx, edge_idx = np.nonzero(crosses & ~exact[:, None])
    mirrors = sites[site_idx] - 2 * signed[site_idx, edge_idx, None] * region.normals[edge_idx]
    cells = PolygonSoup.from_flat(*_cells_of(np.concatenate([sites, guards, mirrors]), n))
    if not np.any(exact):
        return cells
    polygons = cells.polygons()
    for i in np.flatnonzero(exact):
        polygons[i] = _clipped(region, sites, i)
    return PolygonSoup.from_polygons(polygons)


def _near_parallel_edges(region: ConvexRegion) -> np.ndarray:
    """Pairs (p, 2) of edges ``i < j`` whose outward normals are less than ~1e-2 rad apart."""
    normals = region.normals
    cross = np.abs(normals[:, None, 0] * normals[None, :, 1]
                   - normals[:, None, 1] * normals[None, :, 0])
    close = (cross < _NEAR_PARALLEL) & (normals @ normals.T > 0)
    return np.argwhere(np.triu(close, 1))


def _clipped(region: ConvexRegion, sites: np.ndarray, i: int) -> np.ndarray:
    """The cell (k, 2) of ``sites[i]`` among ``sites`` (n, 2) by :func:`clip_cell`."""
    site = sites[i]
    cell = clip_cell((region.vertices - site).tolist(), np.delete(sites, i, axis=0) - site)
    return np.array(cell).reshape(-1, 2) + site


def _cells_of(points: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Voronoi cells of the first ``n`` points, as flat vertices and sizes (any orientation)."""
    # Imported here: a robot process only clips its own cell and is spared scipy.spatial.
    from scipy.spatial import Voronoi

    diagram = Voronoi(points)
    regions = [diagram.regions[r] for r in diagram.point_region[:n]]
    sizes = np.fromiter(map(len, regions), dtype=np.intp, count=n)
    index = np.fromiter(chain.from_iterable(regions), dtype=np.intp, count=int(sizes.sum()))
    return diagram.vertices[index], sizes


def clip_cell(polygon: Vertices, others: np.ndarray) -> Vertices:
    """The Voronoi cell of the origin against the sites ``others``, within ``polygon``.

    Coordinates are relative to the cell's own site, which keeps the bisectors
    ``{q : o . q <= |o|^2 / 2}`` free of cancellation. Sutherland-Hodgman against each
    bisector, nearest first; once a site is farther than twice the cell's reach, its
    bisector and every farther one miss the cell. The clipping runs on plain floats: a
    robot clips one small cell per tick, where numpy's per-call overhead would dominate.

    Parameters
    ----------
    polygon : list of (x, y)
        Counter-clockwise convex polygon (the region), k >= 3 vertices.
    others : ndarray, shape (m, 2)
        The other sites, any order (m may be 0).

    Returns
    -------
    list of (x, y)
        The counter-clockwise cell, or an empty list if nothing is left.
    """
    distance_sq = np.einsum("ij,ij->i", others, others)
    order = distance_sq.argsort()
    coordinates = iter(others.take(order, axis=0).ravel().tolist())  # x0, y0, x1, y1, ...
    reach_sq = _reach_sq(polygon)
    nearest_first = zip(distance_sq.take(order).tolist(), coordinates, coordinates, strict=True)
    for other_sq, x, y in nearest_first:
        if other_sq > 4 * reach_sq:
            break  # this bisector, and every farther one, misses the cell
        clipped = _clip_halfplane(polygon, x, y, 0.5 * other_sq)
        if clipped is not polygon:
            if not clipped:
                return clipped
            polygon, reach_sq = clipped, _reach_sq(clipped)
    return polygon


def _reach_sq(polygon: Vertices) -> float:
    """Largest squared distance from the origin to a vertex of ``polygon``."""
    return max([x * x + y * y for x, y in polygon])


def _clip_halfplane(polygon: Vertices, nx: float, ny: float, offset: float) -> Vertices:
    """``polygon`` cut to ``{q : (nx, ny) . q <= offset}``; the same list if it is inside."""
    sides = [x * nx + y * ny - offset for x, y in polygon]
    if max(sides) <= 0:
        return polygon
    if min(sides) > 0:
        return []
    out = []
    count = len(polygon)
    for i in range(count):  # edge i -> j
        side_i = sides[i]
        if side_i <= 0:
            out.append(polygon[i])
        j = i + 1 if i + 1 < count else 0
        side_j = sides[j]
        if (side_i <= 0) != (side_j <= 0):
            (xi, yi), (xj, yj) = polygon[i], polygon[j]
            t = side_i / (side_i - side_j)
            out.append((xi + t * (xj - xi), yi + t * (yj - yi)))
    return out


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
