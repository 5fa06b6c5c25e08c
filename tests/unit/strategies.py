"""Hypothesis strategies for the geometry tests: sensors, convex regions, positions."""

from __future__ import annotations

import numpy as np
from hypothesis import assume
from hypothesis import strategies as st
from scipy.spatial import ConvexHull

from anicov.geometry import ConvexRegion, GaussianBump, GaussianMixture, Sensor

finite = dict(allow_nan=False, allow_infinity=False)


@st.composite
def sensors(draw) -> Sensor:
    return Sensor(
        a=draw(st.floats(0.3, 3.0)),
        b=draw(st.floats(0.3, 3.0)),
        c=draw(st.floats(0.5, 2.0)),
        theta=draw(st.floats(-np.pi, np.pi)),
    )


@st.composite
def convex_regions(draw) -> ConvexRegion:
    """Convex hull of 3 to 10 random points in [0, 10]^2 with a non-trivial area; half of
    them with one edge bent outwards through vertices that barely turn."""
    region = draw(_hulls())
    return draw(_bent(region)) if draw(st.booleans()) else region


@st.composite
def _bent(draw, region: ConvexRegion) -> ConvexRegion:
    """``region`` with one to three vertices added on a flat arc over one of its edges.

    The arc rises ``10**-9`` to ``10**-2`` of the edge's length, so the new vertices turn
    by ~1e-9 (dropped as collinear) to ~1e-2 rad: almost parallel edge lines, adjacent or
    not, which random hulls only rarely have.
    """
    vertices = region.vertices
    edge = draw(st.integers(0, len(vertices) - 1))
    start, end = vertices[edge], vertices[(edge + 1) % len(vertices)]
    rise = 10 ** draw(st.floats(-9, -2)) * float(np.linalg.norm(end - start))
    along = np.sort(draw(st.lists(st.floats(0.05, 0.95), min_size=1, max_size=3, unique=True)))
    assume(np.all(np.diff(along) > 0.02))
    arc = (
        start
        + along[:, None] * (end - start)
        + (4 * rise * along * (1 - along))[:, None] * region.normals[edge]
    )
    try:
        return ConvexRegion(np.insert(vertices, edge + 1, arc, axis=0))
    except ValueError:  # a neighbouring vertex that turned less than the arc's slope
        assume(False)


@st.composite
def _hulls(draw) -> ConvexRegion:
    count = draw(st.integers(3, 10))
    points = np.array(
        draw(
            st.lists(
                st.tuples(st.floats(0, 10, **finite), st.floats(0, 10, **finite)),
                min_size=count,
                max_size=count,
            )
        )
    )
    try:
        hull = ConvexHull(points)
    except Exception:
        assume(False)
    assume(hull.volume > 2.0)
    try:
        region = ConvexRegion(points[hull.vertices])
    except ValueError:  # near-duplicate hull vertices: refused, as it should be
        assume(False)
    edges = np.roll(region.vertices, -1, axis=0) - region.vertices
    assume(np.min(np.linalg.norm(edges, axis=1)) > 0.05)
    return region


@st.composite
def positions_in(
    draw, region: ConvexRegion, min_count: int = 1, max_count: int = 12, min_gap: float = 1e-2
) -> np.ndarray:
    """Distinct points strictly inside ``region``, shape (n, 2)."""
    count = draw(st.integers(min_count, max_count))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    xmin, ymin, xmax, ymax = region.bounds
    points = []
    for _ in range(200 * count):
        q = rng.uniform([xmin, ymin], [xmax, ymax])
        if region.contains(q, tol=-1e-3) and all(np.linalg.norm(q - p) > min_gap for p in points):
            points.append(q)
            if len(points) == count:
                break
    assume(len(points) == count)
    return np.array(points)


@st.composite
def mixtures(draw, region: ConvexRegion) -> GaussianMixture:
    """A base level plus one to three bumps centred near the region."""
    xmin, ymin, xmax, ymax = region.bounds
    bumps = []
    for _ in range(draw(st.integers(1, 3))):
        sx, sy = draw(st.floats(0.2, 3.0)), draw(st.floats(0.2, 3.0))
        rho = draw(st.floats(-0.8, 0.8))
        bumps.append(
            GaussianBump(
                weight=draw(st.floats(0.1, 5.0)),
                mean=(draw(st.floats(xmin - 1, xmax + 1)), draw(st.floats(ymin - 1, ymax + 1))),
                cov=((sx * sx, rho * sx * sy), (rho * sx * sy, sy * sy)),
            )
        )
    return GaussianMixture(base=draw(st.floats(0.0, 1.0)), bumps=tuple(bumps))
