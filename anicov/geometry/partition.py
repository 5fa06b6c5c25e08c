"""Exact anisotropic Voronoi partitions for equal orientations (Assumption 2, Lemma 2).

With one shared sensor ``F``, the anisotropic cells are ``F^-1`` of the ordinary Voronoi
cells of ``z_i = F p_i`` clipped to ``F Q`` (Proposition 1). Cells are convex polygons,
computed here exactly up to floating point: all of them at once from one Delaunay
triangulation (Qhull), clipped to ``F Q``, or one of them from a subset of agents by
half-plane clipping, the way a robot computes its own cell onboard.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .density import Density
from .moments import Moments, PolygonSoup, Vertices, cell_centroids
from .region import ConvexRegion
from .sensor import Sensor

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


def measure(
    sensor: Sensor, positions: np.ndarray, cells: PolygonSoup, density: Density
) -> Partition:
    """Moments and costs of given physical cells (one per position)."""
    about_agent: Moments = density.moments(cells, origins=positions)
    offsets = cell_centroids(about_agent, cells, density.max_value, positions)
    cost = about_agent.metric_trace(sensor.L)
    polar = cost - about_agent.mass * np.einsum("ni,ij,nj->n", offsets, sensor.L, offsets)
    return Partition(positions, cells, about_agent.mass, positions + offsets, polar, cost)


def voronoi_cells(region: ConvexRegion, sites: np.ndarray) -> PolygonSoup:
    """Euclidean Voronoi cells of ``sites`` (n, 2) clipped to the convex ``region``.

    One Delaunay triangulation of the sites and four far guard sites, which bound every
    cell without touching the region (a guard is farther from any point of it than any
    site), gives every cell (:func:`_cells_of`). A cell with a vertex beyond an edge line
    of the region is then clipped to that edge's half-plane (Sutherland-Hodgman, in the
    site's frame): the result is ``V_i ∩ Q`` exactly, both being convex. Fewer than three
    sites, collinear ones (which Qhull cannot triangulate) and any site Qhull leaves out
    are clipped from the region by the bisectors instead (:func:`clip_cell`), and so is a
    cell that crosses two almost parallel edge lines (less than ~1e-2 rad apart, as at a
    vertex that barely turns): clipped by one line and then the other, its corner where
    they meet would be found only to ``~eps |z| / angle``, while clipping the region
    keeps that vertex as it is.
    """
    n = len(sites)
    if n <= 2 or _collinear(sites):
        return PolygonSoup.from_polygons([_clipped(region, sites, i) for i in range(n)])
    far = 10.0 * (region.diameter + float(np.max(np.abs(region.vertices))))
    guards = np.array([[-far, -far], [far, -far], [far, far], [-far, far]])
    cells = PolygonSoup(*_cells_of(np.concatenate([sites, guards]), n))
    outside = (cells.vertices @ region.normals.T - region.offsets) > 0  # (V, k)
    crosses = cells.sum_by_polygon(outside) > 0  # (n, k)
    parallel = _near_parallel_edges(region)
    whole = (cells.sizes == 0) | np.any(
        crosses[:, parallel[:, 0]] & crosses[:, parallel[:, 1]], axis=1
    )
    which = np.flatnonzero(np.any(crosses, axis=1) | whole)
    if not len(which):
        return cells
    # Plain floats from here: a few vertices per cell, where numpy's per-call cost dominates.
    owner = cells.owner
    mine = np.isin(owner, which)
    relative = (cells.vertices[mine] - sites.take(owner[mine], axis=0)).tolist()
    sizes = cells.sizes.take(which).tolist()
    edges = [np.flatnonzero(row).tolist() for row in crosses.take(which, axis=0)]
    own_offsets = (region.offsets - sites.take(which, axis=0) @ region.normals.T).tolist()
    normals = region.normals.tolist()
    flat, counts, start = [], [], 0  # the new cells' vertices, relative to their sites
    for i, size, cut, offsets in zip(which.tolist(), sizes, edges, own_offsets, strict=True):
        polygon, start = relative[start : start + size], start + size
        if whole[i]:
            polygon = (_clipped(region, sites, i) - sites[i]).tolist()
        else:
            for e in cut:
                polygon = _clip_halfplane(polygon, *normals[e], offsets[e])
        flat.extend(polygon)
        counts.append(len(polygon))
    counts = np.array(counts, dtype=np.intp)
    redone = np.array(flat, dtype=float).reshape(-1, 2) + np.repeat(
        sites.take(which, axis=0), counts, axis=0
    )
    return _replaced(cells, which, redone, counts)


def _replaced(
    soup: PolygonSoup, which: np.ndarray, vertices: np.ndarray, sizes: np.ndarray
) -> PolygonSoup:
    """``soup`` with its polygons ``which`` (ascending indices) replaced by new polygons.

    The new polygons are those of ``vertices`` (V, 2) with ``sizes``, one after another in
    the order of ``which``.
    """
    all_sizes = soup.sizes.copy()
    all_sizes[which] = sizes
    kept = np.ones(soup.count, dtype=bool)
    kept[which] = False
    keep = kept[soup.owner]
    owners = np.concatenate([soup.owner[keep], np.repeat(which, sizes)])
    order = np.argsort(owners, kind="stable")  # each polygon's vertices stay in order
    return PolygonSoup(
        np.concatenate([soup.vertices[keep], vertices]).take(order, axis=0), all_sizes
    )


def _near_parallel_edges(region: ConvexRegion) -> np.ndarray:
    """Pairs (p, 2) of edges ``i < j`` whose outward normals are less than ~1e-2 rad apart."""
    normals = region.normals
    cross = np.abs(
        normals[:, None, 0] * normals[None, :, 1] - normals[:, None, 1] * normals[None, :, 0]
    )
    close = (cross < _NEAR_PARALLEL) & (normals @ normals.T > 0)
    return np.argwhere(np.triu(close, 1))


def _clipped(region: ConvexRegion, sites: np.ndarray, i: int) -> np.ndarray:
    """The cell (k, 2) of ``sites[i]`` among ``sites`` (n, 2) by :func:`clip_cell`."""
    site = sites[i]
    cell = clip_cell((region.vertices - site).tolist(), np.delete(sites, i, axis=0) - site)
    return np.array(cell).reshape(-1, 2) + site


def _cells_of(points: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Voronoi cells of the first ``n`` points: flat vertices, counter-clockwise, and sizes.

    From one Delaunay triangulation (Qhull): a cell's vertices are the circumcentres of
    the triangles around its point, in the order of their angle about it (a point lies
    inside its own cell, so that order is the polygon's). Every cell of the first ``n``
    must be bounded, which the caller's guard sites ensure. Cocircular points give a
    repeated vertex, a zero-length edge that no moment sees. A point Qhull leaves out
    of the triangulation (closer to another than its precision) gets size 0.

    Building the cells here, vectorised, rather than by ``scipy.spatial.Voronoi`` (the
    same Qhull, then a Python list per region) takes a third of the time at n = 1000
    (``bench/bench_partition.py``).
    """
    # Imported here: a robot process only clips its own cell and is spared scipy.spatial.
    from scipy.spatial import Delaunay

    simplices = Delaunay(points).simplices  # (T, 3)
    corner = points.take(simplices[:, 0], axis=0)
    bx, by = (points.take(simplices[:, 1], axis=0) - corner).T
    cx, cy = (points.take(simplices[:, 2], axis=0) - corner).T
    # Circumcentre relative to the first corner (no cancellation with |points| large).
    twice_area = 2.0 * (bx * cy - by * cx)
    b_sq, c_sq = bx * bx + by * by, cx * cx + cy * cy
    centres = corner + np.column_stack(
        [(cy * b_sq - by * c_sq) / twice_area, (bx * c_sq - cx * b_sq) / twice_area]
    )
    site = simplices.ravel()
    triangle = np.repeat(np.arange(len(simplices)), 3)
    ours = site < n
    site, triangle = site[ours], triangle[ours]
    offset = centres.take(triangle, axis=0) - points.take(site, axis=0)
    order = np.lexsort((np.arctan2(offset[:, 1], offset[:, 0]), site))
    return centres.take(triangle.take(order), axis=0), np.bincount(site, minlength=n)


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
    return bool(
        np.all(np.abs(d[:, 0] * d[-1, 1] - d[:, 1] * d[-1, 0]) <= 1e-12 * scale * scale)
        and np.all(np.abs(d[1:, 0] * d[1, 1] - d[1:, 1] * d[1, 0]) <= 1e-12 * scale * scale)
    )


def _checked_positions(positions, region: ConvexRegion) -> np.ndarray:
    try:
        positions = np.array(positions, dtype=float)
    except (TypeError, ValueError):
        raise ValueError("positions: expected a list of [x, y] pairs") from None
    if positions.ndim != 2 or positions.shape[1] != 2 or len(positions) == 0:
        raise ValueError(
            f"positions: expected a non-empty list of [x, y], got shape {positions.shape}"
        )
    if not np.all(np.isfinite(positions)):
        raise ValueError("positions: expected finite numbers")
    outside = np.flatnonzero(~region.contains(positions, tol=1e-9 * max(region.diameter, 1.0)))
    if len(outside):
        raise ValueError(
            f"positions[{outside[0]}]: {positions[outside[0]].tolist()} is outside the region"
        )
    ordered = positions[np.lexsort(positions.T[::-1])]
    if np.any(np.all(ordered[1:] == ordered[:-1], axis=1)):
        raise ValueError("positions: two agents share one position")
    return positions
