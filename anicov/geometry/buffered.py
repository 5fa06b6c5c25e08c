"""Buffered cells: where a robot of radius ``r`` may go without touching another body.

The paper's law keeps *points* apart: each generator stays in its own Voronoi cell, and
cells do not overlap. Robots are discs of radius ``r``; two of them touch as soon as
their centres are ``2 r`` apart, which Voronoi cells of points allow. A buffered cell
``K_i`` is a convex polygon, computed by robot i alone from the positions it knows,
such that the buffered cells of any two robots computed from the same positions are at
least ``2 r`` apart:

    K_i = B_i  ∩  Q_r  ∩  ⋂_j {q : u_ij . (q - m_ij) <= -r}  ∩  ⋂_o {q : u_io . (q - o) <= -2 r}

- ``B_i``: a convex bound that contains ``p_i``: the robot's own anisotropic cell for
  equal metrics (so it never leaves its cell either), a square around it otherwise;
- ``Q_r``: the region shrunk by ``r`` (each edge moved ``r`` inward), so the body stays in Q;
- robots j: ``m_ij = (p_i + p_j) / 2``, ``u_ij = (p_j - p_i) / |p_j - p_i|``: the Euclidean
  bisector of the two centres moved ``r`` toward i (the *buffered Voronoi cell* of Zhou
  et al., "Fast, on-line collision avoidance for dynamic vehicles using buffered Voronoi
  cells", IEEE RA-L 2017). Robot j builds the mirror half-plane, ``r`` on its side of
  the same bisector, so the two are ``2 r`` apart;
- obstacles o (bodies that do not move: a dead robot): the tangent half-plane of the disc
  of radius ``2 r`` around ``o`` that faces ``p_i``, ``u_io = (o - p_i) / |o - p_i|``. The
  obstacle takes no share of the gap, so every point of ``K_i`` is at least ``2 r`` from
  ``o``.

Why Euclidean bisectors and not the anisotropic ones. The bisector of the sensor metric
``{q : ||q - p_i||_L = ||q - p_j||_L}`` passes through ``m_ij`` too but is tilted: its
Euclidean distance to ``p_i`` is ``|p_j - p_i| cos(phi) / 2``, ``phi`` the angle between
``p_j - p_i`` and ``L (p_j - p_i)``, as small as ``2 sqrt(kappa) / (1 + kappa)`` of
``|p_j - p_i| / 2`` for a metric of condition number ``kappa`` (0.6 for ``a / b = 3``).
Moving it by ``r`` therefore does not keep two robots ``2 r`` apart inside their shrunk
cells, and the shrunk cells stop containing their robots before the robots touch. The
Euclidean bisector is the one line for which both hold:

1. *Separation.* For positions ``P`` shared by i and j, every point of ``K_i`` is at least
   ``2 r`` from every point of ``K_j`` (the two half-planes of the pair are ``2 r`` apart),
   at least ``r`` from Q's boundary and at least ``2 r`` from each obstacle.
2. *Invariance.* ``p_i`` lies in ``K_i`` exactly when it is at least ``2 r`` from every
   other robot and every obstacle and at least ``r`` inside Q (``p_i`` is in ``B_i``).

The sensor metric enters through the target (:func:`buffered_target`), not the cell.

Certificate. A robot j cuts ``K_i`` only if its half-plane's line, ``|p_j - p_i| / 2 - r``
from ``p_i``, comes within ``R = max_{q in K_i} |q - p_i|`` of ``p_i``; an obstacle only if
``|o - p_i| - 2 r < R``. ``K_i`` computed from the known robots contains the true one, so
once every robot and obstacle within :attr:`BufferedCell.required_radius_m`
``= 2 (R + r)`` is known, it is the true one.

Coincident centres (``p_j = p_i``) define no direction and are skipped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .moments import Vertices
from .partition import _clip_halfplane
from .region import ConvexRegion
from .sensor import Sensor

_INSIDE_REL = 1e-12  # a point this close (relative to the polygon's size) to an edge is in


@dataclass(frozen=True, eq=False)
class BufferedCell:
    """Robot i's buffered cell.

    Attributes
    ----------
    polygon : ndarray, shape (k, 2)
        Counter-clockwise convex polygon ``K_i``, metres (k = 0 when it is empty).
    reach_m : float
        Largest distance from ``p_i`` to a vertex of ``K_i``, metres (0 when empty).
    required_radius_m : float
        ``2 (reach_m + r)``: every robot and obstacle within this distance of ``p_i``
        must be known for ``K_i`` to be exact.
    contains_own : bool
        Whether ``p_i`` lies in ``K_i`` (the invariant of the module docstring holds).
    """

    polygon: np.ndarray
    reach_m: float
    required_radius_m: float
    contains_own: bool

    @property
    def empty(self) -> bool:
        """Whether ``K_i`` is empty (:attr:`polygon` has no vertex)."""
        return len(self.polygon) == 0


def buffered_cell(
    region: ConvexRegion, own, others, radius_m: float, obstacles=None, bound=None
) -> BufferedCell:
    """Robot i's buffered cell ``K_i`` (module docstring).

    Parameters
    ----------
    region : ConvexRegion
        Q.
    own : array_like, shape (2,)
        ``p_i``, metres.
    others : array_like, shape (m, 2)
        Positions of the other robots it knows (alive: they keep their own buffer),
        metres; m may be 0.
    radius_m : float
        Body radius ``r`` >= 0, metres (0 gives Q ∩ B_i cut by the plain bisectors).
    obstacles : array_like, shape (s, 2), optional
        Centres of bodies of radius ``r`` that do not move (dead robots), metres.
    bound : array_like, shape (k, 2), optional
        ``B_i``: a counter-clockwise convex polygon containing ``p_i`` (the robot's own
        cell); default Q.
    """
    if not (math.isfinite(radius_m) and radius_m >= 0):
        raise ValueError(f"radius_m: expected a finite number >= 0, got {radius_m!r}")
    own = np.asarray(own, dtype=float).reshape(2)
    own_x, own_y = own.tolist()
    start = region.vertices if bound is None else np.asarray(bound, dtype=float).reshape(-1, 2)
    polygon: Vertices = (start - own).tolist()
    # Q_r: n . q <= b - r, i.e. n . x <= b - r - n . p_i with x = q - p_i (unit normals).
    for (nx, ny), offset in zip(region.normals.tolist(), region.offsets.tolist(), strict=True):
        if polygon:
            polygon = _clip_halfplane(polygon, nx, ny, offset - radius_m - nx * own_x - ny * own_y)
    # Robots: u . x <= d / 2 - r; obstacles: u . x <= d - 2 r (n = d u, scaled by d).
    for points, share in ((others, 0.5), (obstacles, 1.0)):
        if points is None or not polygon:
            continue
        rel = np.asarray(points, dtype=float).reshape(-1, 2) - own
        distance = np.hypot(rel[:, 0], rel[:, 1])
        order = distance.argsort()
        gap = 2 * radius_m * share  # r for robots (half the 2 r), 2 r for obstacles
        reach = _reach(polygon)
        for d, (nx, ny) in zip(distance[order].tolist(), rel[order].tolist(), strict=True):
            if d == 0.0:
                continue  # coincident centres: no direction to separate them by
            if share * d - gap > reach:
                break  # this line, and every farther one, misses the polygon
            clipped = _clip_halfplane(polygon, nx, ny, d * (share * d - gap))
            if clipped is not polygon:
                polygon = clipped
                if not polygon:
                    break
                reach = _reach(polygon)
    if not polygon:
        return BufferedCell(np.zeros((0, 2)), 0.0, 2 * radius_m, False)
    reach = _reach(polygon)
    inside = contains(polygon, (0.0, 0.0), tol=_INSIDE_REL * max(reach, 1e-300))
    return BufferedCell(own + np.array(polygon), reach, 2 * (reach + radius_m), inside)


def contains(polygon: Vertices, point, tol: float = 0.0) -> bool:
    """Whether ``point`` lies in the counter-clockwise convex ``polygon``, within ``tol``.

    ``polygon`` is a list of (x, y); ``tol`` (a length) is allowed outside each edge. Fewer
    than 3 vertices contain nothing.
    """
    px, py = float(point[0]), float(point[1])
    count = len(polygon)
    if count < 3:
        return False
    for i in range(count):
        (x0, y0), (x1, y1) = polygon[i], polygon[(i + 1) % count]
        ex, ey = x1 - x0, y1 - y0
        length = math.hypot(ex, ey)
        if length == 0.0:
            continue
        if ex * (py - y0) - ey * (px - x0) < -tol * length:
            return False
    return True


def project_in_metric(polygon, point, sensor: Sensor | None = None) -> np.ndarray:
    """The point of the convex ``polygon`` (k, 2) nearest to ``point`` (2,) in ``||.||_L``.

    The metric ``||.||_L`` is that of ``sensor`` (Euclidean if None); the result is
    ``point`` itself if it lies inside.

    In solution space ``z = F q`` the metric is Euclidean and the polygon stays convex, so
    the projection is the Euclidean one there, mapped back. ``ValueError`` for an empty
    polygon.
    """
    polygon = np.asarray(polygon, dtype=float).reshape(-1, 2)
    if len(polygon) == 0:
        raise ValueError("polygon: expected a non-empty polygon")
    point = np.asarray(point, dtype=float).reshape(2)
    rel = polygon - point  # about the point: no cancellation near it
    z = rel if sensor is None else sensor.to_solution(rel)
    vertices = z.tolist()
    scale = float(np.max(np.abs(z))) if len(z) else 0.0
    if len(vertices) >= 3 and contains(vertices, (0.0, 0.0), tol=_INSIDE_REL * scale):
        return point.copy()
    best, nearest = math.inf, vertices[0]
    count = len(vertices)
    for i in range(count):
        (x0, y0), (x1, y1) = vertices[i], vertices[(i + 1) % count]
        ex, ey = x1 - x0, y1 - y0
        length2 = ex * ex + ey * ey
        t = 0.0 if length2 == 0.0 else min(max(-(x0 * ex + y0 * ey) / length2, 0.0), 1.0)
        qx, qy = x0 + t * ex, y0 + t * ey
        if qx * qx + qy * qy < best:
            best, nearest = qx * qx + qy * qy, (qx, qy)
    back = np.array(nearest) if sensor is None else sensor.to_physical(np.array(nearest))
    return point + back


def buffered_target(
    polygon, own, centroid, sensor: Sensor | None = None, step_fraction: float = 1.0
) -> np.ndarray:
    """The point robot i drives to: its centroid, pulled into the buffered cell.

    ``g = p + (Pi_K(p + s (C - p)) - p) / s`` with ``Pi_K`` the projection onto the
    buffered cell in the metric of ``sensor`` (:func:`project_in_metric`) and
    ``s = step_fraction`` in (0, 1]. With ``s = 1`` it is the projection of the centroid;
    a smaller ``s`` asks only that the first fraction ``s`` of the way to ``g`` stays in
    ``K``, the rest follows the unbuffered law. ``g = C`` whenever ``p + s (C - p)`` is
    in ``K``.

    The law ``u = k (g - p)`` descends H wherever ``p`` is in ``K``: with ``y = p + s (C -
    p)`` and ``P = Pi_K(y)``, the projection inequality ``(y - P)^T L (p - P) <= 0`` gives
    ``(p - C)^T L (g - p) <= -||P - p||_L^2 / s^2 <= 0``, and ``dH/dp_i = 2 m_i L (p_i -
    C_i)`` (the boundary terms of the partition cancel).

    Parameters
    ----------
    polygon : array_like, shape (k, 2)
        ``K_i``, non-empty.
    own, centroid : array_like, shape (2,)
        ``p_i`` and ``C_i``, metres.
    sensor : Sensor, optional
        The robot's own sensor (its metric ``L``); Euclidean if None.
    step_fraction : float
        ``s`` in (0, 1].
    """
    if not (0 < step_fraction <= 1):
        raise ValueError(f"step_fraction: expected a number in (0, 1], got {step_fraction!r}")
    own = np.asarray(own, dtype=float).reshape(2)
    centroid = np.asarray(centroid, dtype=float).reshape(2)
    ahead = own + step_fraction * (centroid - own)
    projected = project_in_metric(polygon, ahead, sensor)
    if np.array_equal(projected, ahead):
        return centroid.copy()
    return own + (projected - own) / step_fraction


def _reach(polygon: Vertices) -> float:
    """Largest distance from the origin to a vertex of ``polygon``."""
    return math.sqrt(max([x * x + y * y for x, y in polygon]))
