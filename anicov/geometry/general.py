"""One agent's general anisotropic cell (Definition 1) from its neighbours, certified.

With unequal metrics the cell of agent i,
``V_i = {q in Q : ||q - p_i||^2_{L_i} <= ||q - p_j||^2_{L_j} for all j}``, is bounded by
conics (Lemma 1): it may be curved, non-convex or disconnected. Agent i computes it from
the agents it knows by an adaptive quadtree over Q's bounding box, in coordinates
``x = q - p_i``:

- every constraint is a quadratic ``f(x) = x^T A x + b . x + e >= 0``: one per known
  agent (``A = L_j - L_i``, ``b = -2 L_j w``, ``e = w^T L_j w`` with ``w = p_j - p_i``)
  and one per edge of Q (``A = 0``);
- on a square box of centre ``c`` and half side ``h``,
  ``|f(c + d) - f(c)| <= h (|g_x| + |g_y|) + h^2 (|A_xx| + 2 |A_xy| + |A_yy|)`` with
  ``g = grad f(c)``, so a box is classified exactly as inside every constraint (kept
  whole), outside one (dropped) or undecided (split in four);
- a box still undecided at the finest level (side ``resolution_m``) is cut by the
  tangent half-plane ``f(c) + g . d >= 0`` of each undecided constraint. The cut is exact
  for Q's edges and for agents with the same metric (``A = 0``: a straight bisector).

The cell is then a union of squares and cut squares whose moments are exact for the
density (closed form for uniform phi, :meth:`Density.moments` otherwise).

Error bound (rigorous). In a finest box, ``|f - tangent| <= eta = h^2 (|A_xx| + 2|A_xy|
+ |A_yy|)``, so the tangent cut and the true conic differ only inside the strip
``|tangent| <= eta``, of width ``2 eta / |g|`` and at most ``2 sqrt(2) h`` long in the box.
Summed over the undecided constraints and capped by the box area ``4 h^2``, that is the
box's misassigned area ``a_b``; with ``U`` the union of those strips and
``delta = phi_max sum_b a_b``:

- mass:      ``|dm| <= delta`` (:attr:`GeneralCell.mass_error`);
- centroid:  ``|dC| <= delta D / (m - delta)``, ``D`` the largest distance from the
  centroid to a finest undecided box (:attr:`GeneralCell.centroid_error`);
- cost:      ``|dH_i| <= delta max_U ||q - p_i||^2_{L_i}`` (:attr:`GeneralCell.cost_error`).

It shrinks like ``h`` times the curvature of the conics (``h^2`` per box, ``1/h`` boxes);
for equal metrics it is zero: the method is then exact.

Certificate. Let ``lambda`` bound from below the smallest eigenvalue of every agent's
metric in the swarm (``metric_floor``; for a sensor ``(a, b, c)`` it is
``(c / max(a, b))^2``, unchanged by rotation, so orientation control keeps it valid). Let
``r_i`` be the largest Euclidean distance and ``D_i`` the largest ``||q - p_i||^2_{L_i}``
from ``p_i`` to the cell computed from the known agents, a superset of the true cell.
Then an agent j with ``|p_j - p_i| > rho_i = r_i + sqrt(D_i / lambda)`` cannot cut it:
for every q of the computed cell,
``||q - p_j||^2_{L_j} >= lambda |q - p_j|^2 >= lambda (|p_j - p_i| - |q - p_i|)^2 >
lambda (rho_i - r_i)^2 = D_i >= ||q - p_i||^2_{L_i}``. So once every agent within
``rho_i`` (:attr:`GeneralCell.required_radius_m`) is known, the cell is the true one.
For equal metrics ``rho_i`` is at most the ``2 R_i / min_stretch`` of
:mod:`~anicov.geometry.local`. ``r_i`` and ``D_i`` are taken over the corners of every
kept and undecided box, so they bound the computed cell from outside.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .density import Density, UniformDensity
from .moments import PolygonSoup, edge_terms
from .region import ConvexRegion
from .sensor import Sensor

#: Boxes per side of the coarsest level (the square around Q's bounding box).
_COARSE_BOXES = 4


@dataclass(frozen=True, eq=False)
class GeneralCell:
    """Agent i's general cell computed from a subset of agents.

    Attributes
    ----------
    pieces : PolygonSoup
        Counter-clockwise physical polygons (squares and cut squares) whose union is the
        cell, metres; none when the cell is empty.
    mass : float
        ``int_V phi``.
    centroid : ndarray, shape (2,)
        Centroid, metres (NaN for an empty cell).
    second : ndarray, shape (2, 2)
        ``M_i = int_V (q - p_i)(q - p_i)^T phi``: second moment about ``p_i``, m^2 per mass.
    cost : float
        ``trace(L_i M_i) = int_V ||q - p_i||^2_{L_i} phi``: agent i's term of H.
    mass_error, centroid_error, cost_error : float
        The rigorous bounds of the module docstring (centroid in metres).
    neighbours : ndarray of int, shape (r,)
        Indices into ``known``, ascending, of the agents whose conic crosses the cell's
        boundary in some finest box (the cell's neighbours, up to one box).
    reach_m : float
        Largest distance from ``p_i`` to the cell (``r_i``), metres.
    required_radius_m : float
        ``rho_i``: every agent within this distance of ``p_i`` must be known.
    certified : bool
        Whether the caller's ``known_radius_m`` covers ``required_radius_m``.
    resolution_m : float
        Side of the finest boxes, metres.
    """

    pieces: PolygonSoup
    mass: float
    centroid: np.ndarray
    second: np.ndarray
    cost: float
    mass_error: float
    centroid_error: float
    cost_error: float
    neighbours: np.ndarray
    reach_m: float
    required_radius_m: float
    certified: bool
    resolution_m: float


def metric_floor(sensors) -> float:
    """The smallest eigenvalue over the metrics of ``sensors``: ``min (c / max(a, b))^2``.

    A bound that orientation control never invalidates (a rotation keeps eigenvalues).
    """
    return min(s.min_stretch**2 for s in sensors)


def general_cell(sensor: Sensor, region: ConvexRegion, own, known, known_sensors,
                 density: Density, floor: float, resolution_m: float,
                 known_radius_m: float = math.inf) -> GeneralCell:
    """Agent i's cell from ``known`` other agents with their own sensors.

    Parameters
    ----------
    sensor : Sensor
        Agent i's sensor (metric ``L_i``).
    own : array_like, shape (2,)
        p_i, metres.
    known : array_like, shape (m, 2)
        Positions of the agents it knows, metres (m may be 0).
    known_sensors : sequence of Sensor, length m
        Their sensors.
    floor : float
        ``lambda`` > 0: a lower bound on the smallest eigenvalue of every agent's metric
        in the swarm, 1/m^2 (:func:`metric_floor`).
    resolution_m : float
        Side of the finest boxes, metres, > 0; at most 2^20 of them along Q's longer side.
    known_radius_m : float
        The caller's promise: every agent within this distance of ``own`` is in ``known``.
    """
    own = np.asarray(own, dtype=float).reshape(2)
    known = np.asarray(known, dtype=float).reshape(-1, 2)
    if len(known_sensors) != len(known):
        raise ValueError(f"known_sensors: expected one per known agent ({len(known)}), "
                         f"got {len(known_sensors)}")
    if not (floor > 0 and math.isfinite(floor)):
        raise ValueError(f"floor: expected a finite number > 0, got {floor!r}")
    constraints = _constraints(sensor, region, own, known, known_sensors)
    xmin, ymin, xmax, ymax = region.bounds
    side = max(xmax - xmin, ymax - ymin)
    if not (resolution_m > 0 and side / resolution_m <= 2**20):
        raise ValueError(f"resolution_m: expected a number > 0 giving at most 2^20 boxes "
                         f"along Q's side {side}, got {resolution_m!r}")
    levels = max(0, math.ceil(math.log2(side / (_COARSE_BOXES * resolution_m))))
    leaf_side = side / (_COARSE_BOXES * 2**levels)
    steps = (np.arange(_COARSE_BOXES) + 0.5) * (side / _COARSE_BOXES)
    gx, gy = np.meshgrid(xmin - own[0] + steps, ymin - own[1] + steps)
    boxes = _Quadtree(constraints, np.column_stack([gx.ravel(), gy.ravel()]),
                      side / (2 * _COARSE_BOXES), levels)
    return _measure(sensor, own, density, floor, known_radius_m, constraints, boxes, leaf_side)


@dataclass(frozen=True, eq=False)
class GeneralPartition:
    """Every agent's general cell, each computed from all the others (centralized).

    Attributes
    ----------
    cells : tuple of GeneralCell, length n
    mass, cost, mass_error, cost_error : ndarray, shape (n,)
    centroids : ndarray, shape (n, 2)
        Metres; an agent whose cell carries no mass gets its own position.
    second : ndarray, shape (n, 2, 2)
        ``M_i`` about each agent's position.
    """

    cells: tuple[GeneralCell, ...]
    mass: np.ndarray
    centroids: np.ndarray
    second: np.ndarray
    cost: np.ndarray
    mass_error: np.ndarray
    cost_error: np.ndarray

    @property
    def total_cost(self) -> float:
        """The coverage cost H."""
        return float(np.sum(self.cost))


def general_partition(sensors, region: ConvexRegion, positions, density: Density,
                      resolution_m: float) -> GeneralPartition:
    """:func:`general_cell` of every agent from all the others, ``positions`` (n, 2).

    The metric floor is that of ``sensors`` themselves (:func:`metric_floor`).
    """
    positions = np.asarray(positions, dtype=float).reshape(-1, 2)
    n = len(positions)
    if len(sensors) != n:
        raise ValueError(f"sensors: expected one per agent ({n}), got {len(sensors)}")
    floor = metric_floor(sensors)
    cells = tuple(
        general_cell(sensors[i], region, positions[i], np.delete(positions, i, axis=0),
                     [s for j, s in enumerate(sensors) if j != i], density, floor,
                     resolution_m)
        for i in range(n)
    )
    mass = np.array([c.mass for c in cells])
    centroids = np.array([c.centroid if c.mass > 0 else positions[i]
                          for i, c in enumerate(cells)]).reshape(n, 2)
    return GeneralPartition(
        cells=cells,
        mass=mass,
        centroids=centroids,
        second=np.array([c.second for c in cells]).reshape(n, 2, 2),
        cost=np.array([c.cost for c in cells]),
        mass_error=np.array([c.mass_error for c in cells]),
        cost_error=np.array([c.cost_error for c in cells]),
    )


@dataclass(frozen=True)
class _Constraints:
    """Quadratics ``x^T A x + b . x + e >= 0`` in ``x = q - p_i``, as flat columns (c,).

    The first ``agents`` rows are the known agents, the rest Q's edges.
    """

    a_xx: np.ndarray
    a_xy: np.ndarray
    a_yy: np.ndarray
    b_x: np.ndarray
    b_y: np.ndarray
    e: np.ndarray
    agents: int

    @property
    def curvature(self) -> np.ndarray:
        """``|A_xx| + 2 |A_xy| + |A_yy|``: bounds ``|d^T A d| / h^2`` on a box, (c,)."""
        return np.abs(self.a_xx) + 2 * np.abs(self.a_xy) + np.abs(self.a_yy)

    def value_and_gradient(self, x: np.ndarray, y: np.ndarray, rows=slice(None)):
        """``f`` and ``grad f`` at points ``(x, y)`` broadcast against ``rows``."""
        a_xx, a_xy, a_yy = self.a_xx[rows], self.a_xy[rows], self.a_yy[rows]
        b_x, b_y = self.b_x[rows], self.b_y[rows]
        gx = 2 * (a_xx * x + a_xy * y) + b_x
        gy = 2 * (a_xy * x + a_yy * y) + b_y
        value = (a_xx * x + 2 * a_xy * y + b_x) * x + (a_yy * y + b_y) * y + self.e[rows]
        return value, gx, gy


def _constraints(sensor: Sensor, region: ConvexRegion, own: np.ndarray, known: np.ndarray,
                 known_sensors) -> _Constraints:
    own_metric = sensor.L
    metrics = (np.stack([s.L for s in known_sensors]) if len(known_sensors)
               else np.zeros((0, 2, 2)))
    w = known - own
    a = metrics - own_metric
    lw = np.einsum("nij,nj->ni", metrics, w)
    e = np.einsum("ni,ni->n", w, lw)
    # Q = {q : n . q <= d}  ->  (d - n . p_i) - n . x >= 0.
    normals, offsets = region.normals, region.offsets - region.normals @ own
    zeros = np.zeros(len(offsets))
    return _Constraints(
        a_xx=np.concatenate([a[:, 0, 0], zeros]),
        a_xy=np.concatenate([0.5 * (a[:, 0, 1] + a[:, 1, 0]), zeros]),
        a_yy=np.concatenate([a[:, 1, 1], zeros]),
        b_x=np.concatenate([-2 * lw[:, 0], -normals[:, 0]]),
        b_y=np.concatenate([-2 * lw[:, 1], -normals[:, 1]]),
        e=np.concatenate([e, offsets]),
        agents=len(known),
    )


class _Quadtree:
    """The classified boxes of one cell, coarse to fine.

    Attributes
    ----------
    kept_centres : list of ndarray (k, 2); kept_half : list of float
        Boxes inside every constraint, one array per level, and their half sides.
    leaf_centres : ndarray, shape (u, 2)
        Finest boxes left undecided; ``leaf_half`` is their half side.
    leaf_rows : ndarray of int, shape (c,)
        The constraints some finest box leaves undecided (indices into the constraints).
    leaf_undecided : ndarray of bool, shape (u, c)
        Which of them each finest box leaves undecided.
    leaf_value, leaf_gx, leaf_gy : ndarray, shape (u, c)
        Their ``f`` and ``grad f`` at the finest boxes' centres.
    """

    def __init__(self, constraints: _Constraints, centres: np.ndarray, half: float,
                 levels: int) -> None:
        self.kept_centres: list[np.ndarray] = []
        self.kept_half: list[float] = []
        curvature = constraints.curvature
        rows = np.arange(len(constraints.e))  # a child can only decide more than its parent
        for level in range(levels + 1):
            value, gx, gy = constraints.value_and_gradient(centres[:, :1], centres[:, 1:], rows)
            slack = half * (np.abs(gx) + np.abs(gy)) + half * half * curvature[rows]
            outside = np.any(value + slack < 0, axis=1)
            undecided = (value - slack < 0) & (value + slack >= 0)
            split = ~outside & np.any(undecided, axis=1)
            inside = ~outside & ~split
            if np.any(inside):
                self.kept_centres.append(centres[inside])
                self.kept_half.append(half)
            live = np.any(undecided[split], axis=0)  # the columns some box leaves undecided
            centres, rows, undecided = centres[split], rows[live], undecided[split][:, live]
            value, gx, gy = value[split][:, live], gx[split][:, live], gy[split][:, live]
            if level == levels or len(centres) == 0:
                break
            half /= 2
            offsets = np.array([[-half, -half], [half, -half], [-half, half], [half, half]])
            centres = (centres[:, None, :] + offsets[None]).reshape(-1, 2)
        self.leaf_centres, self.leaf_half, self.leaf_rows = centres, half, rows
        self.leaf_undecided, self.leaf_value, self.leaf_gx, self.leaf_gy = (
            undecided, value, gx, gy)


def _measure(sensor: Sensor, own: np.ndarray, density: Density, floor: float,
             known_radius_m: float, constraints: _Constraints, tree: _Quadtree,
             leaf_side: float) -> GeneralCell:
    half = tree.leaf_half
    pieces, counts = _cut_leaves(tree, half)
    # Misassigned area of each finest box: strips of the quadratic constraints it cuts.
    curvature = constraints.curvature[tree.leaf_rows]
    gradient = np.hypot(tree.leaf_gx, tree.leaf_gy)
    full = 4 * half * half
    with np.errstate(divide="ignore", invalid="ignore"):
        strip = np.where(tree.leaf_undecided & (curvature > 0),
                         4 * math.sqrt(2) * half**3 * curvature / gradient, 0.0)
    misassigned = np.minimum(np.nan_to_num(strip, nan=full, posinf=full).sum(axis=1), full)

    mass, first, second = _moments(density, tree, pieces, counts, own)
    corners = np.concatenate([_corners(c, h) for c, h in zip(
        [*tree.kept_centres, tree.leaf_centres], [*tree.kept_half, half], strict=True)])
    metric = sensor.L
    # rho = max over the cell of |x| + sqrt(x^T L x / lambda): convex in x, so a box's
    # largest value is at a corner.
    reach_m = float(np.sqrt(np.max(np.einsum("ni,ni->n", corners, corners), initial=0.0)))
    required_radius_m = float(np.max(
        np.sqrt(np.einsum("ni,ni->n", corners, corners))
        + np.sqrt(_metric_sq(corners, metric) / floor), initial=0.0))

    delta = density.max_value * float(misassigned.sum())
    offset = first / mass if mass > 0 else np.full(2, np.nan)
    centroid_error = cost_error = 0.0
    if delta > 0:
        uncertain = _corners(tree.leaf_centres[misassigned > 0], half)
        gap = float(np.max(np.hypot(*(uncertain - offset).T)))
        centroid_error = delta * gap / (mass - delta) if mass > delta else math.inf
        cost_error = delta * float(np.max(_metric_sq(uncertain, metric)))
    agents = tree.leaf_rows < constraints.agents
    crossing = np.any(tree.leaf_undecided[counts > 0], axis=0)
    return GeneralCell(
        pieces=_soup(tree, pieces, counts, own),
        mass=mass,
        centroid=own + offset,
        second=second,
        cost=float(np.sum(metric * second)),
        mass_error=delta,
        centroid_error=centroid_error,
        cost_error=cost_error,
        neighbours=np.sort(tree.leaf_rows[agents & crossing]).astype(np.intp),
        reach_m=reach_m,
        required_radius_m=required_radius_m,
        certified=bool(known_radius_m >= required_radius_m),
        resolution_m=leaf_side,
    )


def _metric_sq(points: np.ndarray, metric: np.ndarray) -> np.ndarray:
    """``x^T L x`` for points (k, 2): shape (k,)."""
    return np.einsum("ni,ij,nj->n", points, metric, points)


def _square_vertices(centres: np.ndarray, half: float) -> np.ndarray:
    """Counter-clockwise squares around ``centres`` (k, 2): shape (k, 4, 2)."""
    offsets = np.array([[-half, -half], [half, -half], [half, half], [-half, half]])
    return centres[:, None, :] + offsets[None]


def _corners(centres: np.ndarray, half: float) -> np.ndarray:
    """The four corners of each square, shape (4 k, 2)."""
    return _square_vertices(centres, half).reshape(-1, 2)


def _cut_leaves(tree: _Quadtree, half: float) -> tuple[np.ndarray, np.ndarray]:
    """Each finest undecided box cut by the tangent half-planes of its undecided constraints.

    Returns padded polygons (u, K, 2) whose padding repeats the first vertex (so the
    padding adds zero-length edges), and their vertex counts (u,), 0 where the cut leaves
    nothing.
    """
    centres = tree.leaf_centres
    undecided = tree.leaf_undecided
    count = len(centres)
    rounds = int(undecided.sum(axis=1).max(initial=0))
    polygons = _square_vertices(centres, half) - centres[:, None, :]  # about each centre
    sizes = np.full(count, 4, dtype=np.intp)
    if count == 0:
        return np.zeros((0, 4, 2)), sizes
    # The j-th undecided constraint of every box, j = 0 .. rounds - 1 (a no-op if none).
    order = np.argsort(~undecided, axis=1, kind="stable")[:, :rounds]
    has = np.take_along_axis(undecided, order, axis=1)
    value = np.take_along_axis(tree.leaf_value, order, axis=1)
    gx = np.take_along_axis(tree.leaf_gx, order, axis=1)
    gy = np.take_along_axis(tree.leaf_gy, order, axis=1)
    polygons = _widened(polygons, 4 + rounds)
    for j in range(rounds):
        # Half-plane value + gx dx + gy dy >= 0, only on the boxes with a j-th constraint.
        rows = np.flatnonzero(has[:, j])
        width = 4 + j
        clipped, sizes[rows] = _clip(polygons[rows, :width], sizes[rows], value[rows, j],
                                     gx[rows, j], gy[rows, j])
        polygons[rows, : width + 1] = clipped
        polygons[rows, width + 1 :] = clipped[:, :1]
    return polygons + centres[:, None, :], sizes


def _widened(polygons: np.ndarray, width: int) -> np.ndarray:
    """Padded polygons (u, K, 2) padded further to ``width`` vertices (a new array)."""
    extra = np.repeat(polygons[:, :1], width - polygons.shape[1], axis=1)
    return np.concatenate([polygons, extra], axis=1)


def _clip(polygons: np.ndarray, sizes: np.ndarray, value: np.ndarray, gx: np.ndarray,
          gy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Convex polygons (u, K, 2), padded with their first vertex, cut by one half-plane each.

    Keeps ``value + gx x + gy y >= 0``; returns (u, K + 1, 2) polygons, padded the same
    way, and their vertex counts (0 when nothing is left).
    """
    u, k, _ = polygons.shape
    start = polygons
    end = np.roll(polygons, -1, axis=1)  # the padding makes the last real edge close it
    s0 = value[:, None] + gx[:, None] * start[..., 0] + gy[:, None] * start[..., 1]
    s1 = value[:, None] + gx[:, None] * end[..., 0] + gy[:, None] * end[..., 1]
    real = np.arange(k)[None, :] < sizes[:, None]
    keep_start = real & (s0 >= 0)
    crosses = real & ((s0 >= 0) != (s1 >= 0))
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(crosses, s0 / (s0 - s1), 0.0)
    cut = start + t[..., None] * (end - start)
    # Each edge emits its start (if kept) and then its crossing point (if any), in order.
    points = np.stack([start, cut], axis=2).reshape(u, 2 * k, 2)
    emitted = np.stack([keep_start, crosses], axis=2).reshape(u, 2 * k)
    slot = np.cumsum(emitted, axis=1) - 1
    new_sizes = slot[:, -1] + 1
    out = np.empty((u, k + 1, 2))
    rows, cols = np.nonzero(emitted)
    out[rows, slot[rows, cols]] = points[rows, cols]
    new_sizes = np.where(new_sizes >= 3, new_sizes, 0)
    first = np.where(new_sizes[:, None] > 0, out[:, 0], 0.0)
    pad = np.arange(k + 1)[None, :] >= new_sizes[:, None]
    out[pad] = np.repeat(first, k + 1 - new_sizes, axis=0)
    return out, new_sizes


def _flatten(polygons: np.ndarray, sizes: np.ndarray) -> np.ndarray:
    """The real vertices of padded polygons (u, K, 2) as one (V, 2) array."""
    if polygons.size == 0:
        return np.zeros((0, 2))
    real = np.arange(polygons.shape[1])[None, :] < sizes[:, None]
    return polygons[real]


def _soup(tree: _Quadtree, pieces: np.ndarray, counts: np.ndarray,
          offset: np.ndarray) -> PolygonSoup:
    """The kept squares and the non-empty cut boxes as one soup, shifted by ``offset``."""
    squares = [_square_vertices(c, h).reshape(-1, 2)
               for c, h in zip(tree.kept_centres, tree.kept_half, strict=True)]
    vertices = np.concatenate([*squares, _flatten(pieces, counts)]) + offset
    kept = sum(len(c) for c in tree.kept_centres)
    sizes = np.concatenate([np.full(kept, 4, dtype=np.intp), counts[counts > 0]])
    return PolygonSoup(vertices, sizes)


def _moments(density: Density, tree: _Quadtree, pieces: np.ndarray, counts: np.ndarray,
             own: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass, first moment (2,) and second moment (2, 2) about ``own`` of the cell.

    The kept squares and the padded cut boxes (u, K, 2) are relative to ``own``.
    """
    if not isinstance(density, UniformDensity):
        soup = _soup(tree, pieces, counts, own)
        if soup.count == 0:
            return 0.0, np.zeros(2), np.zeros((2, 2))
        moments = density.moments(soup, origins=np.broadcast_to(own, (soup.count, 2)))
        return (float(moments.mass.sum()), moments.first.sum(axis=0),
                moments.second.sum(axis=0))
    mass, first, second = 0.0, np.zeros(2), np.zeros((2, 2))
    for centres, half in zip(tree.kept_centres, tree.kept_half, strict=True):
        area = 4 * half * half
        mass += area * len(centres)
        first += area * centres.sum(axis=0)
        second += area * (centres.T @ centres + len(centres) * half * half / 3 * np.eye(2))
    if len(pieces):
        x0, y0 = pieces[..., 0], pieces[..., 1]
        x1, y1 = np.roll(x0, -1, axis=1), np.roll(y0, -1, axis=1)
        m, fx, fy, sxx, sxy, syy = (float(np.sum(t)) for t in edge_terms(x0, y0, x1, y1))
        mass += m
        first += (fx, fy)
        second += ((sxx, sxy), (sxy, syy))
    value = density.value
    return value * mass, value * first, value * second
