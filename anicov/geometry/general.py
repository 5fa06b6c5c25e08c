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

It shrinks like ``h^2`` times the curvature of the conics (``h^3`` per box, ``1/h``
boxes); for equal metrics it is zero: the method is then exact. The measured error is
typically 15 to 50 times smaller than the bound (``bench/bench_general.py``).

Certificate. Let ``lambda`` bound from below the smallest eigenvalue of every agent's
metric in the swarm (``metric_floor``; for a sensor ``(a, b, c)`` it is
``(c / max(a, b))^2``, unchanged by rotation, so orientation control keeps it valid). Let
``r_i`` be the largest Euclidean distance and ``D_i`` the largest ``||q - p_i||^2_{L_i}``
from ``p_i`` to the cell computed from the known agents, a superset of the true cell.
Then an agent j with ``|p_j - p_i| > rho_i = r_i + sqrt(D_i / lambda)`` cannot cut it:
for every q of the computed cell,
``||q - p_j||^2_{L_j} >= lambda |q - p_j|^2 >= lambda (|p_j - p_i| - |q - p_i|)^2 >
lambda (rho_i - r_i)^2 = D_i >= ||q - p_i||^2_{L_i}``. So once every agent within
``rho_i`` (:attr:`GeneralCell.required_radius_m`) is known, the cell is the true one. The
radius to know is one at which the cell from the agents within it requires no more: fewer
agents give a larger cell (with far pieces no known agent contests, for a weak metric),
which can require more than the true cell does.
For equal metrics ``rho_i`` is at most the ``2 R_i / min_stretch`` of
:mod:`~anicov.geometry.local`. ``r_i`` and ``rho_i`` are the largest values of ``|x|`` and
``|x| + sqrt(x^T L_i x / lambda)`` (tighter than ``r_i + sqrt(D_i / lambda)``) over every
kept and undecided box, so they bound the computed cell from outside; both are convex, so
the largest is at a box corner.

Implementation. Each level is a flat list of (box, constraint) pairs; a box carries only
the constraints its parent left undecided, and the tree goes down two levels per step, so
a cell costs a few dozen numpy calls per step on arrays as long as the cell's boundary
(``bench/bench_general.py`` has the figures).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np

from .density import Density, UniformDensity
from .moments import PolygonSoup
from .region import ConvexRegion
from .sensor import Sensor

#: Boxes per side of the coarsest level (the square around Q's bounding box); the finest
#: boxes have side ``side / (_COARSE_BOXES 2^levels)``.
_COARSE_BOXES = 4
#: Their centres, row by row from the lower left, in units of their side.
_COARSE_GRID = np.column_stack(
    [
        np.tile(np.arange(_COARSE_BOXES) + 0.5, _COARSE_BOXES),
        np.repeat(np.arange(_COARSE_BOXES) + 0.5, _COARSE_BOXES),
    ]
)


@dataclass(frozen=True, eq=False)
class GeneralCell:
    """Agent i's general cell computed from a subset of agents.

    Attributes
    ----------
    pieces : PolygonSoup
        Counter-clockwise physical polygons (squares and cut squares) whose union is the
        cell, metres; none when the cell is empty. Built when first asked for (an agent's
        decision never needs them).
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
        Indices into ``known``, ascending, of the agents whose tangent cut carries an edge
        of the cell (two distinct vertices of a piece) in some finest box: the agents that
        share a boundary with the cell, exactly so for equal metrics (the shared edges of
        :func:`~anicov.geometry.local_cell`), up to one box otherwise.
    reach_m : float
        Largest distance from ``p_i`` to the cell (``r_i``), metres.
    required_radius_m : float
        ``rho_i``: every agent within this distance of ``p_i`` must be known.
    certified : bool
        Whether the caller's ``known_radius_m`` covers ``required_radius_m``.
    resolution_m : float
        Side of the finest boxes, metres.
    """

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
    #: What :attr:`pieces` is built from: the tree, its cut boxes and ``p_i``.
    _parts: tuple = dataclasses.field(repr=False)

    @functools.cached_property
    def pieces(self) -> PolygonSoup:
        """See the class docstring."""
        return _soup(*self._parts)


def metric_floor(sensors) -> float:
    """The smallest eigenvalue over the metrics of ``sensors``: ``min (c / max(a, b))^2``.

    A bound that orientation control never invalidates (a rotation keeps eigenvalues).
    """
    return min(s.min_stretch**2 for s in sensors)


def general_cell(
    sensor: Sensor,
    region: ConvexRegion,
    own,
    known,
    known_sensors,
    density: Density,
    floor: float,
    resolution_m: float,
    known_radius_m: float = math.inf,
) -> GeneralCell:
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
        raise ValueError(
            f"known_sensors: expected one per known agent ({len(known)}), got {len(known_sensors)}"
        )
    if not (floor > 0 and math.isfinite(floor)):
        raise ValueError(f"floor: expected a finite number > 0, got {floor!r}")
    constraints = _constraints(sensor, region, own, known, known_sensors)
    xmin, ymin, xmax, ymax = region.bounds
    side = max(xmax - xmin, ymax - ymin)
    if not (resolution_m > 0 and side / resolution_m <= 2**20):
        raise ValueError(
            f"resolution_m: expected a number > 0 giving at most 2^20 boxes "
            f"along Q's side {side}, got {resolution_m!r}"
        )
    levels = max(0, math.ceil(math.log2(side / (_COARSE_BOXES * resolution_m))))
    leaf_side = side / (_COARSE_BOXES * 2**levels)
    centres = _COARSE_GRID * (side / _COARSE_BOXES) + (xmin - own[0], ymin - own[1])
    boxes = _Quadtree(constraints, centres, side / (2 * _COARSE_BOXES), levels)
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


def general_partition(
    sensors, region: ConvexRegion, positions, density: Density, resolution_m: float
) -> GeneralPartition:
    """:func:`general_cell` of every agent from all the others, ``positions`` (n, 2).

    The metric floor is that of ``sensors`` themselves (:func:`metric_floor`).
    """
    positions = np.asarray(positions, dtype=float).reshape(-1, 2)
    n = len(positions)
    if len(sensors) != n:
        raise ValueError(f"sensors: expected one per agent ({n}), got {len(sensors)}")
    floor = metric_floor(sensors)
    cells = tuple(
        general_cell(
            sensors[i],
            region,
            positions[i],
            np.delete(positions, i, axis=0),
            [s for j, s in enumerate(sensors) if j != i],
            density,
            floor,
            resolution_m,
        )
        for i in range(n)
    )
    mass = np.array([c.mass for c in cells])
    centroids = np.array(
        [c.centroid if c.mass > 0 else positions[i] for i, c in enumerate(cells)]
    ).reshape(n, 2)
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
    """Quadratics ``x^T A x + b . x + e >= 0`` in ``x = q - p_i``, one column each.

    ``table`` (8, c) holds the rows ``A_xx, A_xy, A_yy, b_x, b_y, e``, the curvature
    ``|A_xx| + 2 |A_xy| + |A_yy|``, which bounds ``|d^T A d| / h^2`` on a box, and the factor
    widening the bound on a box (``1 + _TIE`` for an agent, 1 for an edge). The first
    ``agents`` columns are the known agents, the rest Q's edges.
    """

    table: np.ndarray
    agents: int


def _constraints(
    sensor: Sensor, region: ConvexRegion, own: np.ndarray, known: np.ndarray, known_sensors
) -> _Constraints:
    agents = len(known)
    table = np.zeros((agents + len(region.offsets), 8))
    if agents:
        metrics = np.concatenate([s.L for s in known_sensors]).reshape(agents, 4)
        l_xx, l_xy, l_yx, l_yy = metrics.T
        (o_xx, o_xy), (o_yx, o_yy) = sensor.L.tolist()
        w_x, w_y = known[:, 0] - own[0], known[:, 1] - own[1]
        lw_x, lw_y = l_xx * w_x + l_xy * w_y, l_yx * w_x + l_yy * w_y
        mine = table[:agents]
        mine[:, 0] = l_xx - o_xx
        mine[:, 1] = 0.5 * ((l_xy - o_xy) + (l_yx - o_yx))
        mine[:, 2] = l_yy - o_yy
        mine[:, 3] = -2 * lw_x
        mine[:, 4] = -2 * lw_y
        mine[:, 5] = w_x * lw_x + w_y * lw_y
        mine[:, 7] = 1 + _TIE
    # Q = {q : n . q <= d}  ->  (d - n . p_i) - n . x >= 0.
    edges = table[agents:]
    edges[:, 3:5] = -region.normals
    edges[:, 5] = region.offsets - region.normals @ own
    edges[:, 7] = 1.0
    table[:, 6] = np.abs(table[:, 0]) + 2 * np.abs(table[:, 1]) + np.abs(table[:, 2])
    return _Constraints(np.ascontiguousarray(table.T), agents)


#: Relative widening of an agent's bound on a box, so that a bisector along a box's edge
#: (two agents on either side of a grid line) leaves the boxes beside it undecided and the
#: cut finds the shared edge; a wider bound is still a bound, and a child's stays within
#: its parent's. (Q's edges, on the grid lines of the root square, need no neighbour and
#: are not widened: the boxes along them stay whole.) Also the tolerance, relative to the
#: box, of "on the cut line".
_TIE = 1e-9


def _descendants(depth: int) -> np.ndarray:
    """Centres of a box's 4^depth descendants ``depth`` levels down: shape (4^depth, 2).

    Row by row from the lower left, in units of their half side.
    """
    k = 2**depth
    steps = 2.0 * np.arange(k) - (k - 1)
    return np.column_stack([np.tile(steps, k), np.repeat(steps, k)])


#: A box's descendants one and two levels down (see :class:`_Quadtree`).
_CHILDREN = {depth: _descendants(depth) for depth in (1, 2)}
#: Corners of the unit square, counter-clockwise from the lower left, and the next corner.
_SQUARE = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
_NEXT = np.array([1, 2, 3, 0])


class _Quadtree:
    """The classified boxes of one cell, coarse to fine.

    A level is a list of (box, constraint) pairs. A box carries only the constraints its
    parent left undecided: a child's bounds lie within its parent's (with
    ``|g(c')|_1 <= |g(c)|_1 + h kappa`` at a child centre ``c'``,
    ``f(c') - slack' >= f(c) - slack``, and the same above), so whatever the parent
    decided the child decides alike. The work per level grows with the boxes along the
    cell's boundary times their few undecided constraints, not with every known agent.

    Attributes
    ----------
    kept_centres : ndarray, shape (k, 2); kept_half : ndarray, shape (k,)
        Boxes inside every constraint and their half sides.
    leaf_centres : ndarray, shape (u, 2)
        Finest boxes left undecided; ``leaf_half`` is their half side.
    pair_box, pair_row : ndarray of int, shape (P,)
        The (finest box, constraint) pairs left undecided, sorted by box, then by
        constraint (at least one per finest box).
    pair_value, pair_gx, pair_gy : ndarray, shape (P,)
        Their ``f`` and ``grad f`` at the box's centre.
    """

    def __init__(
        self, constraints: _Constraints, centres: np.ndarray, half: float, levels: int
    ) -> None:
        table = constraints.table
        count = table.shape[1]
        kept_x, kept_y, kept_sizes = [], [], []
        cx, cy = centres[:, 0].copy(), centres[:, 1].copy()
        # The first level: every box against every constraint.
        box = np.repeat(np.arange(len(cx)), count)
        row = np.tile(np.arange(count), len(cx))
        while True:
            x, y = cx.take(box), cy.take(box)
            a_xx, a_xy, a_yy, b_x, b_y, e, curvature, tie = (column.take(row) for column in table)
            u = a_xx * x + a_xy * y
            v = a_xy * x + a_yy * y
            gx, gy = 2 * u + b_x, 2 * v + b_y
            value = (u + b_x) * x + (v + b_y) * y + e
            slack = (half * (np.abs(gx) + np.abs(gy)) + (half * half) * curvature) * tie
            undecided = value < slack
            # Per box: 0 inside every constraint, 1 undecided, 2 outside one (f < 0 on it).
            state = np.zeros(len(cx), dtype=np.int8)
            state[box[undecided]] = 1
            state[box[value < -slack]] = 2
            split, inside = state == 1, state == 0
            if inside.any():
                kept_x.append(cx[inside])
                kept_y.append(cy[inside])
                kept_sizes.append((len(kept_x[-1]), half))
            going = np.flatnonzero(undecided & split.take(box))  # none of them is out
            index = np.zeros(len(cx), dtype=np.intp)
            index[split] = np.arange(np.count_nonzero(split))
            row = row.take(going)
            cx, cy = cx[split], cy[split]
            if levels == 0 or len(cx) == 0:
                box = index.take(box.take(going))
                value, gx, gy = value.take(going), gx.take(going), gy.take(going)
                break
            # Down two levels at once (one first if their number is odd): fewer, longer
            # numpy calls. The boxes of a skipped level are not classified, only their
            # children, which decide whatever they would have: the cell is the same.
            depth = 2 - levels % 2
            levels -= depth
            offsets = _CHILDREN[depth]
            half /= 2**depth
            k = len(offsets)
            box = ((k * index).take(box.take(going))[:, None] + np.arange(k)).ravel()
            row = np.repeat(row, k)
            cx = (cx[:, None] + half * offsets[:, 0]).ravel()
            cy = (cy[:, None] + half * offsets[:, 1]).ravel()
        self.kept_centres = (
            np.column_stack([np.concatenate(kept_x), np.concatenate(kept_y)])
            if kept_x
            else np.zeros((0, 2))
        )
        self.kept_half = np.repeat([h for _, h in kept_sizes], [n for n, _ in kept_sizes])
        order = np.argsort(box, kind="stable")  # a child's pairs keep its parent's order
        self.leaf_centres, self.leaf_half = np.column_stack([cx, cy]), half
        self.pair_box, self.pair_row = box.take(order), row.take(order)
        self.pair_value, self.pair_gx, self.pair_gy = (
            value.take(order),
            gx.take(order),
            gy.take(order),
        )


def _measure(
    sensor: Sensor,
    own: np.ndarray,
    density: Density,
    floor: float,
    known_radius_m: float,
    constraints: _Constraints,
    tree: _Quadtree,
    leaf_side: float,
) -> GeneralCell:
    half = tree.leaf_half
    leaves = tree.leaf_centres
    cut = _cut_leaves(tree)
    # Misassigned area of each finest box: strips of the quadratic constraints it cuts
    # (none for a straight one; the whole box where a curved one has no gradient).
    gx, gy = tree.pair_gx, tree.pair_gy
    curvature = constraints.table[6].take(tree.pair_row)
    full = 4 * half * half
    with np.errstate(divide="ignore", invalid="ignore"):
        strip = (4 * math.sqrt(2) * half**3) * curvature / np.sqrt(gx * gx + gy * gy)
    strip[curvature == 0] = 0.0
    misassigned = np.minimum(np.bincount(tree.pair_box, strip, minlength=len(leaves)), full)

    mass, first, second = _moments(density, tree, cut, own)
    metric = sensor.L
    # r_i and rho_i = max over the cell of |x| + sqrt(x^T L x / lambda), both convex in x:
    # their largest values over the kept and finest undecided boxes are at box corners.
    boxes = np.concatenate([leaves, tree.kept_centres])
    halves = np.concatenate([np.full(len(leaves), half), tree.kept_half])
    far_x, far_y = np.abs(boxes[:, 0]) + halves, np.abs(boxes[:, 1]) + halves
    reach_m = math.sqrt(float(np.max(far_x * far_x + far_y * far_y, initial=0.0)))
    x = (boxes[:, :1] + halves[:, None] * _SQUARE[:, 0]).ravel()  # the corners, (4 u,)
    y = (boxes[:, 1:] + halves[:, None] * _SQUARE[:, 1]).ravel()
    (l_xx, l_xy), (l_yx, l_yy) = metric.tolist()
    cost = (l_xx * x + (l_xy + l_yx) * y) * x + l_yy * y * y  # x^T L x
    required_radius_m = float(np.max(np.sqrt(x * x + y * y) + np.sqrt(cost / floor), initial=0.0))

    delta = density.max_value * float(misassigned.sum())
    offset = first / mass if mass > 0 else np.full(2, np.nan)
    centroid_error = cost_error = 0.0
    if delta > 0:  # the finest boxes' corners come first
        uncertain = np.repeat(misassigned > 0, 4)
        x, y, cost = x[: len(uncertain)], y[: len(uncertain)], cost[: len(uncertain)]
        dx, dy = x[uncertain] - offset[0], y[uncertain] - offset[1]
        gap = math.sqrt(float(np.max(dx * dx + dy * dy)))
        centroid_error = delta * gap / (mass - delta) if mass > delta else math.inf
        cost_error = delta * float(np.max(cost[uncertain]))
    neighbours = tree.pair_row[cut.bounding & (tree.pair_row < constraints.agents)]
    return GeneralCell(
        mass=mass,
        centroid=own + offset,
        second=second,
        cost=float(np.sum(metric * second)),
        mass_error=delta,
        centroid_error=centroid_error,
        cost_error=cost_error,
        neighbours=np.unique(neighbours).astype(np.intp),
        reach_m=reach_m,
        required_radius_m=required_radius_m,
        certified=bool(known_radius_m >= required_radius_m),
        resolution_m=leaf_side,
        _parts=(tree, cut, own),
    )


@dataclass(frozen=True)
class _Pieces:
    """The finest undecided boxes after their tangent cuts, relative to ``p_i``.

    Attributes
    ----------
    vertices : ndarray, shape (V, 2)
        The non-empty pieces' vertices, counter-clockwise, one piece after another.
    sizes : ndarray of int, shape (n,)
        Their vertex counts (each >= 3).
    green : ndarray, shape (6,)
        Unit-density mass, first and second moments (xx, xy, yy) of all of them.
    bounding : ndarray of bool, shape (P,)
        For each of the tree's (box, constraint) pairs: whether the constraint's cut line
        carries an edge of the box's piece.
    """

    vertices: np.ndarray
    sizes: np.ndarray
    green: np.ndarray
    bounding: np.ndarray


def _cut_leaves(tree: _Quadtree) -> _Pieces:
    """Each finest undecided box cut by the tangent half-planes of its undecided constraints.

    A tangent ``f(c) + g . d`` ranges over ``f(c) -+ h (|g_x| + |g_y|)`` on the box: one
    that stays positive cuts nothing (the box is undecided only through its curvature
    term) and one that stays negative cuts everything, so only the rest are applied. Each
    box is cut by its first such constraint in closed form (a square and one line; a box
    with none gets ``1 >= 0``, which keeps it whole); the few with more (near the cell's
    corners) are then cut by the others in rounds.

    A polygon is kept in slots (u, W) with a mask of the slots that hold a vertex; a cut
    doubles the slots (every edge emits its start, if kept, then its crossing, if any).
    """
    centres, half = tree.leaf_centres, tree.leaf_half
    box, value, gx, gy = tree.pair_box, tree.pair_value, tree.pair_gx, tree.pair_gy
    count = len(centres)
    bounding = np.zeros(len(box), dtype=bool)
    if count == 0:
        return _Pieces(np.zeros((0, 2)), np.zeros(0, dtype=np.intp), np.zeros(6), bounding)
    reach = (half * (1 + _TIE)) * (np.abs(gx) + np.abs(gy))
    emptied = np.zeros(count, dtype=bool)
    emptied[box[value < -reach]] = True
    active = np.flatnonzero(np.abs(value) <= reach)  # the others cut nothing or everything
    box, value, gx, gy = box.take(active), value.take(active), gx.take(active), gy.take(active)
    first = np.ones(len(box), dtype=bool)  # each box's first cut
    np.not_equal(box[1:], box[:-1], out=first[1:])
    starts = np.flatnonzero(first)
    multi = np.zeros(count, dtype=bool)
    multi[box[~first]] = True
    # A box without a cut (its tangents all keep it) gets the line 1 >= 0.
    at = box.take(starts)
    v, lx, ly = np.ones(count), np.zeros(count), np.zeros(count)
    v[at], lx[at], ly[at] = value.take(starts), gx.take(starts), gy.take(starts)

    # Round 0 in closed form: each edge k of the square emits its start corner (if kept)
    # and then its crossing with the line (if any), slots 2k and 2k + 1.
    corner_x, corner_y = half * _SQUARE[:, 0], half * _SQUARE[:, 1]
    s = v[:, None] + lx[:, None] * corner_x + ly[:, None] * corner_y  # (u, 4)
    kept = s >= 0
    after = s.take(_NEXT, axis=1)
    crosses = kept != (after >= 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(crosses, s / (s - after), 0.0)
    px = np.empty((count, 8))
    py = np.empty((count, 8))
    emitted = np.empty((count, 8), dtype=bool)
    px[:, 0::2], px[:, 1::2] = corner_x, corner_x + t * (corner_x[_NEXT] - corner_x)
    py[:, 0::2], py[:, 1::2] = corner_y, corner_y + t * (corner_y[_NEXT] - corner_y)
    emitted[:, 0::2], emitted[:, 1::2] = kept, crosses
    # A lone cut bounds its piece along a segment where its line crosses the box's
    # interior, or runs along one of its edges.
    ax, ay = np.abs(lx.take(at)), np.abs(ly.take(at))
    bounding[active.take(starts)] = ~multi.take(at) & (
        (np.abs(v.take(at)) < (half * (1 - _TIE)) * (ax + ay))
        | (np.minimum(ax, ay) <= _TIE * (ax + ay))
    )

    rows = np.flatnonzero(multi)
    if len(rows):
        px, py, emitted = _cut_again(
            px, py, emitted, rows, box, value, gx, gy, half, active, bounding
        )
    emitted &= ~emptied[:, None] & (_counts(emitted) >= 3)[:, None]  # (< 3: nothing)
    bounding[active] &= ~emptied.take(box)
    px += centres[:, :1]
    py += centres[:, 1:]
    counts = _counts(emitted).astype(np.intp)
    vertices = np.empty((int(counts.sum()), 2))
    vertices[:, 0], vertices[:, 1] = px[emitted], py[emitted]
    return _Pieces(vertices, counts[counts > 0], _green(px, py, emitted), bounding)


def _cut_again(px, py, emitted, rows, box, value, gx, gy, half, active, bounding):
    """The rest of the cuts of the boxes ``rows``, which have more than one cut.

    Cuts them round by round (a box without a j-th cut gets the line ``1 >= 0``, which
    keeps everything), and finds which of their constraints bound their final pieces (two
    distinct vertices on the line). Returns the slots of every box; fills ``bounding`` in
    place.
    """
    first = np.searchsorted(box, rows)  # the pairs are sorted by box
    cuts = np.searchsorted(box, rows, side="right") - first  # (>= 2)
    mx, my, me = px.take(rows, axis=0), py.take(rows, axis=0), emitted.take(rows, axis=0)
    for j in range(1, int(cuts.max())):
        more = np.flatnonzero(cuts > j)
        line = np.zeros((3, len(rows)))
        line[0] = 1.0
        pick = first.take(more) + j
        line[0, more], line[1, more], line[2, more] = (
            value.take(pick),
            gx.take(pick),
            gy.take(pick),
        )
        mx, my, me = _compacted(*_cut_slots(mx, my, me, *line))
    me &= (_counts(me) >= 3)[:, None]
    # Their pairs, box by box (pairs are sorted by box), and the row of each.
    picked = np.repeat(first - np.cumsum(np.append(0, cuts[:-1])), cuts) + np.arange(cuts.sum())
    at = np.repeat(np.arange(len(rows)), cuts)
    fx, fy, fe = mx.take(at, axis=0), my.take(at, axis=0), me.take(at, axis=0)
    lv, lx, ly = (value.take(picked)[:, None], gx.take(picked)[:, None], gy.take(picked)[:, None])
    reach = half * (np.abs(lx) + np.abs(ly))
    on_line = fe & (np.abs(lv + lx * fx + ly * fy) <= _TIE * (np.abs(lv) + reach))
    along = lx * fy - ly * fx
    span = np.max(np.where(on_line, along, -np.inf), axis=1) - np.min(
        np.where(on_line, along, np.inf), axis=1
    )
    bounding[active.take(picked)] = span > _TIE * reach[:, 0]
    width = mx.shape[1]
    if width > 8:  # (more than four cuts of one box)
        pad = ((0, 0), (0, width - 8))
        px, py, emitted = np.pad(px, pad), np.pad(py, pad), np.pad(emitted, pad)
    for out, again in zip((px, py, emitted), (mx, my, me), strict=True):
        out[rows, :width] = again
        out[rows, width:] = 0
    return px, py, emitted


def _cut_slots(
    x: np.ndarray,
    y: np.ndarray,
    emitted: np.ndarray,
    value: np.ndarray,
    gx: np.ndarray,
    gy: np.ndarray,
):
    """Polygons in slots (u, W) cut by the half-planes ``value + gx x + gy y >= 0`` (u,).

    Returns the new slots (u, 2 W): x, y and mask. A polygon of fewer than 3 vertices is
    nothing.
    """
    count = _counts(emitted)
    emitted = emitted & (count >= 3)[:, None]
    u, w = x.shape
    # Each slot without a vertex repeats the last one before it: zero-length edges.
    last = _last_slots(emitted)
    x, y = x.ravel().take(last), y.ravel().take(last)
    ring = _NEXT_OF[w]
    s = value[:, None] + gx[:, None] * x + gy[:, None] * y
    inside = s >= 0
    after = s.take(ring, axis=1)
    # Never along a zero-length edge (s is the same at both ends), nor in an empty row.
    crosses = (inside != (after >= 0)) & (count >= 3)[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(crosses, s / (s - after), 0.0)
    out_x, out_y = np.empty((u, 2 * w)), np.empty((u, 2 * w))
    out = np.empty((u, 2 * w), dtype=bool)
    out_x[:, 0::2], out_x[:, 1::2] = x, x + t * (x.take(ring, axis=1) - x)
    out_y[:, 0::2], out_y[:, 1::2] = y, y + t * (y.take(ring, axis=1) - y)
    out[:, 0::2], out[:, 1::2] = emitted & inside, crosses
    return out_x, out_y, out


def _compacted(x: np.ndarray, y: np.ndarray, emitted: np.ndarray):
    """The same polygons in as few slots as they need: their vertices first, in order."""
    u, w = emitted.shape
    slot = np.cumsum(emitted, axis=1) - 1
    width = max(1, int(slot[:, -1].max()) + 1)
    index = np.flatnonzero(emitted)
    target = (index // w) * width + slot.ravel().take(index)
    out_x, out_y = np.zeros(u * width), np.zeros(u * width)
    out = np.zeros(u * width, dtype=bool)
    out_x[target], out_y[target], out[target] = x.ravel().take(index), y.ravel().take(index), True
    return out_x.reshape(u, width), out_y.reshape(u, width), out.reshape(u, width)


def _counts(emitted: np.ndarray) -> np.ndarray:
    """Vertices per row of slots (u, W), as int8 (W < 128).

    A product with ones, which is several times faster than a boolean sum along the short
    axis.
    """
    return emitted.view(np.int8) @ np.ones(emitted.shape[1], dtype=np.int8)


def _last_slots(emitted: np.ndarray) -> np.ndarray:
    """For each slot (u, W), the flat index of the last slot at or before it that holds a vertex.

    Cyclically: the slots before a row's first vertex get its last one. A row with none is
    its first slot repeated (one point: no edge).
    """
    u, w = emitted.shape
    slots = np.where(emitted, np.arange(w), -1)
    np.maximum.accumulate(slots, axis=1, out=slots)
    slots = np.where(slots < 0, slots[:, -1:], slots)
    return np.maximum(slots, 0) + (np.arange(u) * w)[:, None]


class _NextIndex(dict):
    """``_NEXT_OF[k]``: the index of each slot's successor in a ring of k slots."""

    def __missing__(self, k: int) -> np.ndarray:
        self[k] = np.roll(np.arange(k), -1)
        return self[k]


_NEXT_OF = _NextIndex()


def _green(x: np.ndarray, y: np.ndarray, emitted: np.ndarray) -> np.ndarray:
    """Unit-density moments (6,) of the polygons in slots ``x, y, emitted`` (u, W).

    Mass, first (x, y) and second (xx, xy, yy) moments, by Green's theorem over their edges
    (the terms of :func:`~anicov.geometry.moments.edge_terms`, summed).
    """
    last = _last_slots(emitted)
    x0, y0 = x.ravel().take(last), y.ravel().take(last)
    ring = _NEXT_OF[x.shape[1]]
    x1, y1 = x0.take(ring, axis=1), y0.take(ring, axis=1)
    cross = x0 * y1 - x1 * y0
    sx, sy = x0 + x1, y0 + y1
    # x0^2 + x0 x1 + x1^2 = (x0 + x1)^2 - x0 x1 (both >= (x0^2 + x1^2) / 2: no cancellation)
    # and x0 y1 + 2 x0 y0 + 2 x1 y1 + x1 y0 = (x0 + x1)(y0 + y1) + x0 y0 + x1 y1.
    return np.array(
        [
            float(cross.sum()) / 2,
            float(np.vdot(sx, cross)) / 6,
            float(np.vdot(sy, cross)) / 6,
            float(np.vdot(sx * sx - x0 * x1, cross)) / 12,
            float(np.vdot(sx * sy + x0 * y0 + x1 * y1, cross)) / 24,
            float(np.vdot(sy * sy - y0 * y1, cross)) / 12,
        ]
    )


def _soup(tree: _Quadtree, cut: _Pieces, offset: np.ndarray) -> PolygonSoup:
    """The kept squares and the non-empty cut boxes as one soup, shifted by ``offset``."""
    squares = (tree.kept_centres[:, None, :] + tree.kept_half[:, None, None] * _SQUARE).reshape(
        -1, 2
    )
    sizes = np.concatenate([np.full(len(tree.kept_centres), 4, dtype=np.intp), cut.sizes])
    return PolygonSoup(np.concatenate([squares, cut.vertices]) + offset, sizes)


def _moments(
    density: Density, tree: _Quadtree, cut: _Pieces, own: np.ndarray
) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass, first moment (2,) and second moment (2, 2) about ``own`` of the cell.

    The kept squares and the pieces are relative to ``own``.
    """
    if not isinstance(density, UniformDensity):
        soup = _soup(tree, cut, own)
        if soup.count == 0:
            return 0.0, np.zeros(2), np.zeros((2, 2))
        moments = density.moments(soup, origins=np.broadcast_to(own, (soup.count, 2)))
        return (float(moments.mass.sum()), moments.first.sum(axis=0), moments.second.sum(axis=0))
    x, y, half = tree.kept_centres[:, 0], tree.kept_centres[:, 1], tree.kept_half
    area = 4 * half * half
    ax, ay = area * x, area * y
    spread = float(area @ (half * half)) / 3  # int d d^T over a square: h^2 / 3 of its area
    m, fx, fy, sxx, sxy, syy = (
        cut.green
        + [
            float(area.sum()),
            float(ax.sum()),
            float(ay.sum()),
            float(ax @ x) + spread,
            float(ax @ y),
            float(ay @ y) + spread,
        ]
    ).tolist()
    value = density.value
    return (
        value * m,
        np.array([value * fx, value * fy]),
        np.array([[value * sxx, value * sxy], [value * sxy, value * syy]]),
    )
