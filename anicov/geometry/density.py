"""Density functions phi(q) over the region, with exact polygon moments.

Two kinds, both closed under the moments of :mod:`anicov.geometry.moments`:

- :class:`UniformDensity`: ``phi(q) = value``; moments exact (Green's theorem).
- :class:`GaussianMixture`: ``phi(q) = base + sum_k w_k exp(-1/2 (q-mu_k)^T S_k^-1 (q-mu_k))``
  where ``w_k`` is the peak height of bump k (not a normalised weight). Moments are in
  closed form: after whitening ``q = mu + A u`` (``A A^T = S``) the mass of a polygon is a
  sum over its edges of Owen's T function, and the first and second moments follow from
  the divergence theorem with ``erf``. The absolute error is a few ulp of the bump's
  total mass ``2 pi w sqrt(det S)`` (see :func:`standard_normal_moments`), so the relative
  error is below 1e-9 for any cell that holds a base level or at least ~1e-6 of a bump's
  mass (tests: against independent Gauss-Legendre quadrature).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .moments import Moments, PolygonSoup, uniform_moments

_SQRT_HALF_PI = math.sqrt(math.pi / 2)
_TWO_PI = 2 * math.pi


@dataclass(frozen=True)
class UniformDensity:
    """``phi(q) = value`` everywhere (value > 0, per square unit)."""

    value: float = 1.0

    def __post_init__(self) -> None:
        if not (
            isinstance(self.value, int | float) and math.isfinite(self.value) and self.value > 0
        ):
            raise ValueError(f"density.value: expected a finite number > 0, got {self.value!r}")

    def __call__(self, points) -> np.ndarray:
        """The density phi at ``points`` (..., 2), shape (...)."""
        return np.full(np.shape(points)[:-1], float(self.value))

    def moments(self, soup: PolygonSoup, origins: np.ndarray | None = None) -> Moments:
        """Moments of phi over each polygon, about ``origins`` (n, 2) if given."""
        return uniform_moments(soup, origins).scaled(float(self.value))

    @property
    def max_value(self) -> float:
        """The largest value of phi: its value everywhere."""
        return float(self.value)

    @property
    def curvature_bound(self) -> float:
        """Bound on the largest Hessian eigenvalue magnitude of phi (zero: phi is flat)."""
        return 0.0


@dataclass(frozen=True, eq=False)
class GaussianBump:
    """One bump ``weight * exp(-1/2 (q - mean)^T cov^-1 (q - mean))``.

    Parameters
    ----------
    weight : float
        Peak height (>= 0), in density units.
    mean : array_like, shape (2,)
    cov : array_like, shape (2, 2)
        Symmetric positive definite covariance, square units.
    """

    weight: float
    mean: tuple[float, float]
    cov: tuple[tuple[float, float], tuple[float, float]]

    def __post_init__(self) -> None:
        if not (
            isinstance(self.weight, int | float) and math.isfinite(self.weight) and self.weight >= 0
        ):
            raise ValueError(f"weight: expected a finite number >= 0, got {self.weight!r}")
        mean = _finite_array(self.mean, (2,), "mean")
        cov = _finite_array(self.cov, (2, 2), "cov")
        if abs(cov[0, 1] - cov[1, 0]) > 1e-12 * np.abs(cov).max():
            raise ValueError(f"cov: expected a symmetric matrix, got {cov.tolist()}")
        if cov[0, 0] <= 0 or np.linalg.det(cov) <= 0:
            raise ValueError(f"cov: expected a positive definite matrix, got {cov.tolist()}")
        object.__setattr__(self, "weight", float(self.weight))
        object.__setattr__(self, "mean", tuple(mean.tolist()))
        object.__setattr__(self, "cov", tuple(map(tuple, cov.tolist())))

    @cached_property
    def chol(self) -> np.ndarray:
        """Lower-triangular A with ``A A^T = cov``, shape (2, 2)."""
        return np.linalg.cholesky(np.array(self.cov))

    @cached_property
    def chol_inv(self) -> np.ndarray:
        """``A^-1``, shape (2, 2): whitens ``u = A^-1 (q - mean)``."""
        return np.linalg.inv(self.chol)


@dataclass(frozen=True)
class GaussianMixture:
    """``phi(q) = base + sum_k bump_k(q)``, with ``base >= 0`` and ``phi > 0`` somewhere."""

    base: float
    bumps: tuple[GaussianBump, ...]

    def __post_init__(self) -> None:
        if not (isinstance(self.base, int | float) and math.isfinite(self.base) and self.base >= 0):
            raise ValueError(f"density.base: expected a finite number >= 0, got {self.base!r}")
        object.__setattr__(self, "bumps", tuple(self.bumps))
        if self.base == 0 and not any(b.weight > 0 for b in self.bumps):
            raise ValueError("density: base and every weight are 0, so phi is 0 everywhere")

    def __call__(self, points) -> np.ndarray:
        """The density phi at ``points`` (..., 2), shape (...)."""
        points = np.asarray(points, dtype=float)
        value = np.full(points.shape[:-1], self.base)
        for bump in self.bumps:
            d = points - np.array(bump.mean)
            mahal = np.einsum("...i,ij,...j->...", d, np.linalg.inv(np.array(bump.cov)), d)
            value = value + bump.weight * np.exp(-0.5 * mahal)
        return value

    def moments(self, soup: PolygonSoup, origins: np.ndarray | None = None) -> Moments:
        """Moments of phi over each polygon, about ``origins`` (n, 2) if given."""
        total = uniform_moments(soup, origins).scaled(self.base)
        bumps = [b for b in self.bumps if b.weight > 0]
        if bumps and soup.count:
            total = total + _bump_moments(bumps, soup, origins)
        return total

    @property
    def max_value(self) -> float:
        """An upper bound on phi: ``base + sum_k w_k`` (the maximum, with at most one bump)."""
        return self.base + sum(b.weight for b in self.bumps)

    @property
    def curvature_bound(self) -> float:
        """Bound on the Hessian's spectral norm: ``sum_k w_k / lambda_min(S_k)``."""
        return sum(b.weight / float(np.linalg.eigvalsh(np.array(b.cov))[0]) for b in self.bumps)


Density = UniformDensity | GaussianMixture


def _bump_moments(
    bumps: list[GaussianBump], soup: PolygonSoup, origins: np.ndarray | None
) -> Moments:
    """Sum over bumps, all in one vectorised pass over a leading bump axis K."""
    chol = np.stack([b.chol for b in bumps])  # (K, 2, 2), A_k
    means = np.array([b.mean for b in bumps])  # (K, 2)
    scale = np.array([b.weight for b in bumps]) * chol[:, 0, 0] * chol[:, 1, 1]  # w |det A|
    inverse = np.stack([b.chol_inv for b in bumps])
    whitened_start = np.einsum("kij,kvj->kvi", inverse, soup.start[None] - means[:, None])
    whitened_end = np.einsum("kij,kvj->kvi", inverse, soup.end[None] - means[:, None])
    m0, m1, m2 = standard_normal_moments(soup, whitened_start, whitened_end)
    offset = means[:, None, :] - (0.0 if origins is None else origins[None])  # (K, n, 2)
    offset = np.broadcast_to(offset, (len(bumps), soup.count, 2))
    first_u = np.einsum("kij,knj->kni", chol, m1)  # A M1
    second = (
        m0[..., None, None] * np.einsum("kni,knj->knij", offset, offset)
        + np.einsum("kni,knj->knij", offset, first_u)
        + np.einsum("kni,knj->knij", first_u, offset)
        + np.einsum("kia,knab,kjb->knij", chol, m2, chol)
    )
    return Moments(
        np.einsum("k,kn->n", scale, m0),
        np.einsum("k,kni->ni", scale, m0[..., None] * offset + first_u),
        np.einsum("k,knij->nij", scale, second),
    )


def standard_normal_moments(soup: PolygonSoup, u1: np.ndarray, u2: np.ndarray):
    """Moments of ``g(u) = exp(-|u|^2 / 2)`` over each polygon, in closed form.

    Parameters
    ----------
    soup : PolygonSoup
        Gives which polygon each edge belongs to.
    u1, u2 : ndarray, shape (K, V, 2)
        Edge endpoints in K whitened frames (counter-clockwise polygons).

    Returns
    -------
    mass (K, n), first (K, n, 2), second (K, n, 2, 2)

    Notes
    -----
    For an edge ``u1 -> u2`` with outward normal ``n``, distance ``h`` of its line from
    the origin and tangential coordinates ``t1, t2``, the triangle (origin, u1, u2)
    carries mass ``swept angle - 2 pi sign(h) [T(|h|, t2/|h|) - T(|h|, t1/|h|)]`` (Owen's T).
    The swept angles of a closed polygon add up to 2 pi times its winding number about the
    origin; that sum is snapped to the exact multiple, so a polygon far from the origin
    does not lose its small mass to cancellation. ``int u g = -oint g n ds`` and
    ``int u u^T g = I int g - oint u n^T g ds`` are integrals of ``erf`` along each edge.
    """
    # Imported here, not at the top: scipy.special costs each robot process ~20 MB of
    # memory, and a robot with a uniform density never needs it.
    from scipy.special import owens_t

    edge = u2 - u1
    length = np.hypot(edge[..., 0], edge[..., 1])
    # Qhull can repeat a vertex where four sites are cocircular; such an edge adds nothing.
    safe_length = np.where(length > 0, length, 1.0)
    tau = edge / safe_length[..., None]
    normal = np.stack([tau[..., 1], -tau[..., 0]], axis=-1)
    # h, t1 and t2 each straight from the endpoints: ``t2 = t1 + length`` or ``n . u1``
    # would cancel catastrophically when an endpoint sits on the origin.
    cross = u1[..., 0] * u2[..., 1] - u1[..., 1] * u2[..., 0]
    h = cross / safe_length
    t1 = np.einsum("...i,...i->...", tau, u1)
    t2 = np.einsum("...i,...i->...", tau, u2)
    swept = np.arctan2(cross, np.einsum("...i,...i->...", u1, u2))

    abs_h = np.abs(h)
    on_line = abs_h < 1e-300
    safe_h = np.where(on_line, 1.0, abs_h)
    owen = np.sign(h) * _TWO_PI * (owens_t(safe_h, t2 / safe_h) - owens_t(safe_h, t1 / safe_h))
    owen = np.where(on_line, swept, owen)

    total_swept = soup.sum_by_polygon(swept, axis=1)
    turns = np.round(total_swept / _TWO_PI)
    snapped = np.where(np.abs(total_swept - _TWO_PI * turns) < 1e-9, _TWO_PI * turns, total_swept)
    mass = snapped - soup.sum_by_polygon(owen, axis=1)

    decay = np.exp(-0.5 * h * h)
    g0 = decay * _SQRT_HALF_PI * _erf_diff(t1 / math.sqrt(2), t2 / math.sqrt(2))
    g1 = decay * (np.exp(-0.5 * t1 * t1) - np.exp(-0.5 * t2 * t2))
    first = -soup.sum_by_polygon(g0[..., None] * normal, axis=1)
    along = (h * g0)[..., None] * normal + g1[..., None] * tau
    boundary = soup.sum_by_polygon(np.einsum("kei,kej->keij", along, normal), axis=1)
    second = mass[..., None, None] * np.eye(2) - boundary
    second = 0.5 * (second + np.swapaxes(second, -1, -2))
    return mass, first, second


def _erf_diff(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``erf(hi) - erf(lo)`` without cancellation in the tails."""
    from scipy.special import erf, erfc  # see standard_normal_moments

    both_pos = lo > 0
    both_neg = hi < 0
    plain = erf(hi) - erf(lo)
    upper = erfc(lo) - erfc(hi)
    lower = erfc(-hi) - erfc(-lo)
    return np.where(both_pos, upper, np.where(both_neg, lower, plain))


def _finite_array(value, shape: tuple[int, ...], name: str) -> np.ndarray:
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected numbers of shape {shape}, got {value!r}") from None
    if array.shape != shape or not np.all(np.isfinite(array)):
        raise ValueError(f"{name}: expected finite numbers of shape {shape}, got {value!r}")
    return array
