"""Convex polygonal region of interest Q (paper Sec. 2)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

_REL_TOL = 1e-12
_COLLINEAR_RAD = 1e-8  # a vertex turning less than this is dropped as collinear


@dataclass(frozen=True, eq=False)
class ConvexRegion:
    """A convex polygon given by its vertices.

    The vertices are normalised to counter-clockwise order; collinear middle vertices are
    removed (a turn of less than 1e-8 rad counts as collinear: such a vertex only makes
    the partition ill-conditioned). Non-convex, self-intersecting or degenerate
    (zero-area) input is refused with a ``ValueError`` that says why.

    Attributes
    ----------
    vertices : ndarray, shape (k, 2)
        Counter-clockwise vertices, k >= 3, in metres (or the scenario's unit).
    normals : ndarray, shape (k, 2)
        Outward unit normal of edge ``vertices[i] -> vertices[i+1]``.
    offsets : ndarray, shape (k,)
        Half-plane offsets: Q = {x : normals @ x <= offsets}.
    """

    vertices: np.ndarray
    normals: np.ndarray = field(init=False, repr=False)
    offsets: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._set_vertices(_validated_vertices(self.vertices))

    def _set_vertices(self, vertices: np.ndarray) -> None:
        edges = np.roll(vertices, -1, axis=0) - vertices
        lengths = np.hypot(edges[:, 0], edges[:, 1])
        normals = np.column_stack([edges[:, 1], -edges[:, 0]]) / lengths[:, None]
        offsets = np.einsum("ij,ij->i", normals, vertices)
        for name, value in (("vertices", vertices), ("normals", normals), ("offsets", offsets)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @classmethod
    def rectangle(cls, width: float, height: float, origin=(0.0, 0.0)) -> ConvexRegion:
        """Axis-aligned rectangle ``[x0, x0 + width] x [y0, y0 + height]``."""
        x0, y0 = float(origin[0]), float(origin[1])
        return cls(
            np.array([[x0, y0], [x0 + width, y0], [x0 + width, y0 + height], [x0, y0 + height]])
        )

    @property
    def area(self) -> float:
        """Area of Q (square units)."""
        x, y = self.vertices[:, 0], self.vertices[:, 1]
        return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """``(xmin, ymin, xmax, ymax)``."""
        lo, hi = self.vertices.min(axis=0), self.vertices.max(axis=0)
        return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])

    @property
    def diameter(self) -> float:
        """Largest distance between two vertices."""
        d = self.vertices[:, None, :] - self.vertices[None, :, :]
        return float(np.sqrt(np.max(np.einsum("ijk,ijk->ij", d, d))))

    @property
    def centroid(self) -> np.ndarray:
        """Area centroid, shape (2,)."""
        x, y = self.vertices[:, 0], self.vertices[:, 1]
        xn, yn = np.roll(x, -1), np.roll(y, -1)
        cross = x * yn - xn * y
        return np.array([np.sum((x + xn) * cross), np.sum((y + yn) * cross)]) / (6 * self.area)

    def contains(self, points, tol: float = 1e-9) -> np.ndarray:
        """Whether each point (..., 2) lies in Q, allowing ``tol`` outside the boundary."""
        points = np.asarray(points, dtype=float)
        return np.all(points @ self.normals.T <= self.offsets + tol, axis=-1)

    def project(self, points) -> np.ndarray:
        """The nearest point of Q to each point, shape (..., 2) -> (..., 2)."""
        points = np.asarray(points, dtype=float)
        flat = points.reshape(-1, 2)
        inside = self.contains(flat, tol=0.0)
        out = flat.copy()
        if not np.all(inside):
            start = self.vertices
            edge = np.roll(self.vertices, -1, axis=0) - start
            outside = flat[~inside]
            rel = outside[:, None, :] - start[None, :, :]
            t = np.clip(
                np.einsum("pkj,kj->pk", rel, edge) / np.einsum("kj,kj->k", edge, edge), 0.0, 1.0
            )
            nearest = start[None, :, :] + t[..., None] * edge[None, :, :]
            gap = np.einsum(
                "pkj,pkj->pk", nearest - outside[:, None, :], nearest - outside[:, None, :]
            )
            out[~inside] = nearest[np.arange(len(outside)), np.argmin(gap, axis=1)]
        return out.reshape(points.shape)

    def transformed(self, matrix) -> ConvexRegion:
        """The image ``{M q : q in Q}`` under an invertible 2x2 linear map.

        The image keeps every vertex (a stretch can flatten a turn below the collinearity
        tolerance, and dropping it would change the region).
        """
        matrix = np.asarray(matrix, dtype=float)
        vertices = self.vertices @ matrix.T
        return _exact(vertices if np.linalg.det(matrix) > 0 else vertices[::-1].copy())

    def translated(self, offset) -> ConvexRegion:
        """Q shifted by ``offset`` (2,)."""
        return _exact(self.vertices + np.asarray(offset, dtype=float))

    def to_list(self) -> list[list[float]]:
        """Vertices as plain lists, for JSON and msgpack."""
        return self.vertices.tolist()


def _exact(vertices: np.ndarray) -> ConvexRegion:
    """A region from vertices already known to be a counter-clockwise convex polygon."""
    region = object.__new__(ConvexRegion)
    region._set_vertices(vertices)
    return region


def _validated_vertices(raw) -> np.ndarray:
    try:
        vertices = np.array(raw, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"region: expected a list of [x, y] vertices ({exc})") from None
    if vertices.ndim != 2 or vertices.shape[1] != 2:
        raise ValueError(f"region: expected a list of [x, y] vertices, got shape {vertices.shape}")
    if not np.all(np.isfinite(vertices)):
        raise ValueError("region: vertices must be finite numbers")
    if len(vertices) >= 2 and np.array_equal(vertices[0], vertices[-1]):
        vertices = vertices[:-1]  # a closed ring repeats its first vertex
    if len(vertices) < 3:
        raise ValueError(f"region: expected at least 3 vertices, got {len(vertices)}")
    scale = float(np.max(np.abs(vertices - vertices.mean(axis=0)))) or 1.0
    edges = np.roll(vertices, -1, axis=0) - vertices
    if np.any(np.hypot(edges[:, 0], edges[:, 1]) <= _REL_TOL * scale):
        raise ValueError("region: repeated consecutive vertices")
    lengths = np.hypot(edges[:, 0], edges[:, 1])
    turns = _cross(edges, np.roll(edges, -1, axis=0))
    keep = np.abs(turns) > _COLLINEAR_RAD * lengths * np.roll(lengths, -1)
    vertices = np.roll(vertices, -1, axis=0)[keep]  # turn i happens at vertex i+1
    if len(vertices) < 3:
        raise ValueError("region: the vertices are collinear (zero area)")
    edges = np.roll(vertices, -1, axis=0) - vertices
    turns = _cross(edges, np.roll(edges, -1, axis=0))
    if not (np.all(turns > 0) or np.all(turns < 0)):
        raise ValueError("region: the polygon is not convex")
    angles = np.arctan2(turns, np.einsum("ij,ij->i", edges, np.roll(edges, -1, axis=0)))
    if not math.isclose(abs(float(np.sum(angles))), 2 * math.pi, rel_tol=1e-9):
        raise ValueError("region: the polygon is self-intersecting")
    if turns[0] < 0:
        vertices = vertices[::-1].copy()
    return vertices


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]
