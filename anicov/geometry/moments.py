"""Exact polygon moments: mass, first and second moments of a density over polygons.

Many polygons are handled at once as a *polygon soup*: a flat array of edges and, for
each edge, the index of the polygon it belongs to. Every moment is a sum of per-edge
terms (Green's theorem), so a whole partition costs a few vectorised passes.

Moments of a polygon P under density phi:
``mass = int_P phi``, ``first = int_P q phi`` (2,), ``second = int_P q q^T phi`` (2, 2).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

#: One small polygon (or point set) as plain floats: a list of ``(x, y)`` pairs.
Vertices = list[Sequence[float]]


@dataclass(frozen=True, eq=False)
class PolygonSoup:
    """Many simple polygons stored flat, each counter-clockwise.

    Attributes
    ----------
    vertices : ndarray, shape (V, 2)
        The vertices of polygon 0, then of polygon 1, and so on.
    sizes : ndarray of int, shape (n,)
        Vertex count of each polygon (0 for an empty cell).
    """

    vertices: np.ndarray
    sizes: np.ndarray

    @classmethod
    def from_polygons(cls, polygons: list[np.ndarray]) -> PolygonSoup:
        """Build from a list of counter-clockwise (k_i, 2) vertex arrays (k_i may be 0)."""
        sizes = np.array([len(p) for p in polygons], dtype=np.intp)
        parts = [np.asarray(p, dtype=float).reshape(-1, 2) for p in polygons]
        vertices = np.concatenate(parts) if parts else np.zeros((0, 2))
        return cls(vertices, sizes)

    @property
    def count(self) -> int:
        """The number of polygons, n."""
        return len(self.sizes)

    @cached_property
    def owner(self) -> np.ndarray:
        """Polygon index of each vertex (and of the edge that starts there), shape (V,)."""
        return np.repeat(np.arange(self.count), self.sizes)

    @cached_property
    def _first(self) -> np.ndarray:
        return np.cumsum(self.sizes) - self.sizes

    @cached_property
    def _local(self) -> np.ndarray:
        return np.arange(len(self.vertices)) - self._first[self.owner]

    @property
    def start(self) -> np.ndarray:
        """Start point of each edge, shape (V, 2)."""
        return self.vertices

    @cached_property
    def end(self) -> np.ndarray:
        """End point of each edge (the next vertex of the same polygon), shape (V, 2)."""
        first, owner = self._first[self.owner], self.owner
        return self.vertices[first + (self._local + 1) % self.sizes[owner]]

    def _reversed_index(self, which: np.ndarray) -> np.ndarray:
        flip = which[self.owner]
        local = np.where(flip, self.sizes[self.owner] - 1 - self._local, self._local)
        return self._first[self.owner] + local

    def signed_areas(self) -> np.ndarray:
        """Signed area of each polygon (positive when counter-clockwise), shape (n,)."""
        s, e = self.start, self.end
        return 0.5 * self.sum_by_polygon(s[:, 0] * e[:, 1] - e[:, 0] * s[:, 1])

    def polygons(self) -> list[np.ndarray]:
        """The polygons as a list of (k_i, 2) arrays."""
        return np.split(self.vertices, np.cumsum(self.sizes)[:-1])

    def transformed(self, matrix: np.ndarray, offset: np.ndarray | None = None) -> PolygonSoup:
        """Image under ``q -> M q + offset``; orientation is kept counter-clockwise."""
        matrix = np.asarray(matrix, dtype=float)
        vertices = self.vertices @ matrix.T
        if offset is not None:
            vertices = vertices + offset
        if np.linalg.det(matrix) < 0:
            vertices = vertices[self._reversed_index(np.ones(self.count, dtype=bool))]
        return PolygonSoup(vertices, self.sizes)

    def sum_by_polygon(self, values: np.ndarray, axis: int = 0) -> np.ndarray:
        """Sum per-edge values along ``axis`` (length V) into per-polygon values (length n)."""
        values = np.asarray(values, dtype=float)
        axis = axis % values.ndim
        shape = list(values.shape)
        shape[axis] = self.count
        out = np.zeros(shape)
        filled = self.sizes > 0
        if np.any(filled):  # edges of a polygon are contiguous: one reduceat does it
            index = [slice(None)] * values.ndim
            index[axis] = filled
            out[tuple(index)] = np.add.reduceat(values, self._first[filled], axis=axis)
        return out


@dataclass(frozen=True)
class Moments:
    """Moments of a density over each of ``n`` polygons.

    Attributes
    ----------
    mass : ndarray, shape (n,)
        ``int phi``.
    first : ndarray, shape (n, 2)
        ``int q phi``.
    second : ndarray, shape (n, 2, 2)
        ``int q q^T phi``.
    """

    mass: np.ndarray
    first: np.ndarray
    second: np.ndarray

    def __add__(self, other: Moments) -> Moments:
        return Moments(self.mass + other.mass, self.first + other.first, self.second + other.second)

    def scaled(self, factor: float) -> Moments:
        """The moments of ``factor`` times the density: every moment times ``factor``."""
        return Moments(factor * self.mass, factor * self.first, factor * self.second)

    def centroids(self) -> np.ndarray:
        """``first / mass``, shape (n, 2); NaN where the mass is zero."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.first / self.mass[:, None]

    def metric_trace(self, metric: np.ndarray) -> np.ndarray:
        """``int q^T L q phi`` for each polygon, shape (n,): the cost about the origin."""
        return np.einsum("nij,ij->n", self.second, metric)


def cell_centroids(
    moments: Moments, soup: PolygonSoup, max_density: float, origins: np.ndarray | None = None
) -> np.ndarray:
    """Centroids ``first / mass``, shape (n, 2), falling back to the area centroid.

    Where a cell's mass is below ``1e-13 * max_density * area`` (a Gaussian-mixture cell
    in a far tail with no base level), ``first / mass`` is rounding noise; such a cell
    then uses its area centroid, the limit for a density that is flat across it. Empty
    cells get NaN. With ``origins``, moments and the result are relative to them.
    """
    negligible = moments.mass <= 1e-13 * max_density * soup.signed_areas()
    centroids = moments.centroids()
    if np.any(negligible):
        centroids[negligible] = uniform_moments(soup, origins).centroids()[negligible]
    return centroids


def uniform_moments(soup: PolygonSoup, origins: np.ndarray | None = None) -> Moments:
    """Exact moments of the unit density over each polygon (Green's theorem).

    With ``origins`` (n, 2), the moments of ``q - origins[i]`` over polygon i: computing
    them in each polygon's own frame keeps the second moments free of cancellation.
    """
    start, end = soup.start, soup.end
    if origins is not None:
        start, end = start - origins[soup.owner], end - origins[soup.owner]
    sums = soup.sum_by_polygon(
        np.column_stack(edge_terms(start[:, 0], start[:, 1], end[:, 0], end[:, 1]))
    )
    second = np.stack(
        [np.stack([sums[:, 3], sums[:, 4]], axis=-1), np.stack([sums[:, 4], sums[:, 5]], axis=-1)],
        axis=-2,
    )
    return Moments(sums[:, 0], sums[:, 1:3], second)


def polygon_moments(polygon: Vertices) -> tuple[float, ...]:
    """Exact moments of the unit density over one counter-clockwise polygon, plain floats.

    The single-polygon counterpart of :func:`uniform_moments`, for the one small cell a
    robot measures per tick, where numpy's per-call overhead would dominate.

    Parameters
    ----------
    polygon : list of (x, y)
        Vertices (k >= 1), in the frame the moments are taken about.

    Returns
    -------
    (mass, first_x, first_y, second_xx, second_xy, second_yy)
        ``int 1``, ``int q`` and the entries of ``int q q^T`` over the polygon.
    """
    ends = polygon[1:] + polygon[:1]
    terms = [edge_terms(x0, y0, x1, y1) for (x0, y0), (x1, y1) in zip(polygon, ends, strict=True)]
    return tuple(map(sum, zip(*terms, strict=True)))


def edge_terms(x0, y0, x1, y1):
    """Green's theorem terms of the edge ``(x0, y0) -> (x1, y1)`` (floats or arrays).

    Its shares of the area, of ``int x``, ``int y`` and of ``int x^2``, ``int x y``,
    ``int y^2``; summed over a closed polygon's edges they are its moments.
    """
    cross = x0 * y1 - x1 * y0
    return (
        cross / 2,
        (x0 + x1) * cross / 6,
        (y0 + y1) * cross / 6,
        (x0 * x0 + x0 * x1 + x1 * x1) * cross / 12,
        (x0 * y1 + 2 * x0 * y0 + 2 * x1 * y1 + x1 * y0) * cross / 24,
        (y0 * y0 + y0 * y1 + y1 * y1) * cross / 12,
    )
