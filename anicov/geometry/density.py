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

from .moments import Moments, PolygonSoup, cell_centroids, uniform_moments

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

    def moved(self, weight: float, mean: tuple[float, float]) -> GaussianBump:
        """The bump with another ``weight`` and ``mean``: the same covariance and factors.

        What a moving mixture's extrapolation needs every tick: the covariance was
        checked once, and its Cholesky factors (computed on first use) are shared, not
        computed again.
        """
        x, y = (float(v) for v in mean)
        if not (math.isfinite(weight) and weight >= 0 and math.isfinite(x) and math.isfinite(y)):
            raise ValueError(f"moved: expected a finite weight >= 0 and mean, got {weight}, {mean}")
        bump = object.__new__(GaussianBump)
        object.__setattr__(bump, "weight", float(weight))
        object.__setattr__(bump, "mean", (x, y))
        object.__setattr__(bump, "cov", self.cov)
        for factor in ("chol", "chol_inv"):  # cached_property keeps them in __dict__
            if factor in self.__dict__:
                bump.__dict__[factor] = self.__dict__[factor]
        return bump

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


@dataclass(frozen=True, eq=False)
class DensityState:
    """A Gaussian mixture at one instant, with the rates of its parameters there.

    What a moving density is at ``time_s`` to first order, and what an agent needs to
    extrapolate it to a later ``t`` (:meth:`extrapolated`) and to compute ``d phi / d t``
    (:meth:`rate`) and a cell's centroid rate ``dC/dt`` (:meth:`moments_and_centroid_rates`).
    It is a density like :class:`GaussianMixture` (``moments``, ``__call__``,
    ``max_value``, ``curvature_bound`` are those of :attr:`mixture`), so every partition
    and cell function takes it as it is. The covariances and the base are constant.

    Parameters
    ----------
    mixture : GaussianMixture
        ``phi(., time_s)``, K components.
    velocities_m_s : array_like, shape (K, 2)
        ``d mu_k / dt``, m/s.
    weight_rates_per_s : array_like, shape (K,)
        ``d w_k / dt``, density units per second.
    time_s : float
        The reference time the parameters hold at, seconds.
    """

    mixture: GaussianMixture
    velocities_m_s: np.ndarray
    weight_rates_per_s: np.ndarray
    time_s: float

    def __post_init__(self) -> None:
        count = len(self.mixture.bumps)
        velocities = _finite_array(
            np.reshape(self.velocities_m_s, (-1, 2)) if count else np.zeros((0, 2)),
            (count, 2),
            "velocities_m_s",
        )
        rates = _finite_array(self.weight_rates_per_s, (count,), "weight_rates_per_s")
        if not (isinstance(self.time_s, int | float) and math.isfinite(self.time_s)):
            raise ValueError(f"time_s: expected a finite number, got {self.time_s!r}")
        velocities.setflags(write=False)
        rates.setflags(write=False)
        object.__setattr__(self, "velocities_m_s", velocities)
        object.__setattr__(self, "weight_rates_per_s", rates)
        object.__setattr__(self, "time_s", float(self.time_s))

    @classmethod
    def still(cls, mixture: GaussianMixture, time_s: float = 0.0) -> DensityState:
        """A mixture that does not change: every rate 0."""
        count = len(mixture.bumps)
        return cls(mixture, np.zeros((count, 2)), np.zeros(count), time_s)

    @property
    def moving(self) -> bool:
        """Whether any mean or weight changes (some rate is not 0)."""
        return bool(np.any(self.velocities_m_s) or np.any(self.weight_rates_per_s))

    def __call__(self, points) -> np.ndarray:
        """``phi(q, time_s)`` at ``points`` (..., 2), shape (...)."""
        return self.mixture(points)

    def moments(self, soup: PolygonSoup, origins: np.ndarray | None = None) -> Moments:
        """Moments of ``phi(., time_s)`` over each polygon (see :meth:`GaussianMixture.moments`)."""
        return self.mixture.moments(soup, origins)

    @property
    def max_value(self) -> float:
        """An upper bound on ``phi(., time_s)``."""
        return self.mixture.max_value

    @property
    def curvature_bound(self) -> float:
        """Bound on the Hessian's spectral norm of ``phi(., time_s)``."""
        return self.mixture.curvature_bound

    def rate(self, points) -> np.ndarray:
        """``d phi / d t`` at ``points`` (..., 2) and ``time_s``, shape (...), per second.

        ``sum_k g_k(q) (w_k (q - mu_k)^T S_k^-1 mu_dot_k + w_dot_k)`` with ``g_k`` the
        unit-height bump ``exp(-1/2 (q - mu_k)^T S_k^-1 (q - mu_k))``.
        """
        points = np.asarray(points, dtype=float)
        value = np.zeros(points.shape[:-1])
        for bump, velocity, weight_rate in zip(
            self.mixture.bumps, self.velocities_m_s, self.weight_rates_per_s, strict=True
        ):
            d = points - np.array(bump.mean)
            precision = np.linalg.inv(np.array(bump.cov))
            g = np.exp(-0.5 * np.einsum("...i,ij,...j->...", d, precision, d))
            value = value + g * (bump.weight * (d @ (precision @ velocity)) + weight_rate)
        return value

    def extrapolated(self, t_s: float) -> DensityState:
        """The state at ``t_s`` to first order from this one (constant rates).

        ``mu_k + mu_dot_k (t - time_s)`` and ``w_k + w_dot_k (t - time_s)``; a weight
        that would fall below 0 is 0 with rate 0. If that leaves ``phi`` 0 everywhere
        (base 0, every weight 0), the weights are held at this state's instead: a stale
        density stays a density. Velocities are kept. ``t_s`` may be before ``time_s``.
        """
        dt = float(t_s) - self.time_s
        bumps = self.mixture.bumps
        weights = np.array([b.weight for b in bumps]) + dt * self.weight_rates_per_s
        rates = np.where(weights > 0, self.weight_rates_per_s, 0.0)
        weights = np.maximum(weights, 0.0)
        if self.mixture.base == 0 and not np.any(weights > 0):
            weights = np.array([b.weight for b in bumps])
            rates = np.zeros(len(bumps))
        moved = tuple(
            b.moved(float(w), (b.mean[0] + dt * float(v[0]), b.mean[1] + dt * float(v[1])))
            for b, w, v in zip(bumps, weights, self.velocities_m_s, strict=True)
        )
        return DensityState(
            GaussianMixture(self.mixture.base, moved), self.velocities_m_s, rates, float(t_s)
        )

    def moments_and_centroid_rates(
        self, soup: PolygonSoup, origins: np.ndarray | None = None
    ) -> tuple[Moments, np.ndarray]:
        """The moments of ``phi(., time_s)`` and each cell's centroid rate, in one pass.

        For a cell V held fixed, ``dC/dt = (1/m) int_V (q - C) d phi/dt dq`` with
        ``m = int_V phi``. With ``d_k = mu_k - C`` and the bump's own moments about its
        mean, ``M0 = int g_k``, ``M1 = int (q - mu_k) g_k``, ``M2 = int (q - mu_k)(q -
        mu_k)^T g_k``, this is ``(1/m) sum_k [w_k (M2 + d_k M1^T) S_k^-1 mu_dot_k +
        w_dot_k (M1 + d_k M0)]``: the same closed forms (Owen's T, erf) as the moments,
        so it is exact to the same few ulp of the bumps' masses.

        Parameters
        ----------
        soup : PolygonSoup
            The n cells (counter-clockwise), metres.
        origins : ndarray, shape (n, 2), optional
            The moments are about these points (as in :meth:`GaussianMixture.moments`).

        Returns
        -------
        moments : Moments
            Exactly :meth:`moments` ``(soup, origins)`` up to round-off.
        centroid_rates : ndarray, shape (n, 2)
            ``dC_i/dt``, m/s. 0 for a cell whose mass is negligible (its centroid falls
            back to the area centroid, see
            :func:`~anicov.geometry.moments.cell_centroids`) or which is empty.
        """
        bumps = self.mixture.bumps
        active = [k for k, b in enumerate(bumps) if b.weight > 0 or self.weight_rates_per_s[k] != 0]
        total = uniform_moments(soup, origins).scaled(self.mixture.base)
        rates = np.zeros((soup.count, 2))
        if not active or not soup.count:
            return total, rates
        chosen = [bumps[k] for k in active]
        chol, means, m0, m1, m2 = _whitened_moments(chosen, soup)
        det = chol[:, 0, 0] * chol[:, 1, 1]
        weights = np.array([b.weight for b in chosen])
        total = total + _combined(weights * det, chol, means, m0, m1, m2, soup, origins)
        offsets = cell_centroids(total, soup, self.max_value, origins)  # C - origins
        negligible = total.mass <= 1e-13 * self.max_value * soup.signed_areas()
        about = 0.0 if origins is None else origins[None]
        d = means[:, None, :] - about - offsets[None]  # mu_k - C, (K, n, 2)
        inverse = np.stack([b.chol_inv for b in chosen])
        whitened_velocity = np.einsum("kij,kj->ki", inverse, self.velocities_m_s[active])
        moving = np.einsum("knij,kj->kni", m2, whitened_velocity)  # m2 v_u
        along = np.einsum("kni,ki->kn", m1, whitened_velocity)  # m1 . v_u
        first_u = np.einsum("kij,knj->kni", chol, m1)  # A m1
        terms = weights[:, None, None] * (
            np.einsum("kij,knj->kni", chol, moving) + d * along[..., None]
        ) + self.weight_rates_per_s[active][:, None, None] * (first_u + d * m0[..., None])
        flow = np.einsum("k,kni->ni", det, terms)
        with np.errstate(invalid="ignore", divide="ignore"):
            rates = flow / total.mass[:, None]
        rates[negligible] = 0.0
        return total, rates

    def centroid_rates(self, soup: PolygonSoup) -> np.ndarray:
        """``dC_i/dt`` of each fixed cell, shape (n, 2), m/s.

        :meth:`moments_and_centroid_rates` about each cell's vertex mean.
        """
        about = np.array([p.mean(axis=0) if len(p) else np.zeros(2) for p in soup.polygons()])
        return self.moments_and_centroid_rates(soup, about.reshape(-1, 2))[1]


Density = UniformDensity | GaussianMixture | DensityState


def _whitened_moments(bumps, soup: PolygonSoup):
    """Per-bump pieces of the closed form, shared by the moments and the centroid rates.

    ``chol`` (K, 2, 2), ``means`` (K, 2) and the whitened moments ``m0`` (K, n), ``m1``
    (K, n, 2), ``m2`` (K, n, 2, 2) of :func:`standard_normal_moments` (times
    ``w_k |det A_k|`` they are the bump's own).
    """
    chol = np.stack([b.chol for b in bumps])  # (K, 2, 2), A_k
    means = np.array([b.mean for b in bumps])  # (K, 2)
    inverse = np.stack([b.chol_inv for b in bumps])
    whitened_start = np.einsum("kij,kvj->kvi", inverse, soup.start[None] - means[:, None])
    whitened_end = np.einsum("kij,kvj->kvi", inverse, soup.end[None] - means[:, None])
    m0, m1, m2 = standard_normal_moments(soup, whitened_start, whitened_end)
    return chol, means, m0, m1, m2


def _bump_moments(
    bumps: list[GaussianBump], soup: PolygonSoup, origins: np.ndarray | None
) -> Moments:
    """Sum over bumps, all in one vectorised pass over a leading bump axis K."""
    chol, means, m0, m1, m2 = _whitened_moments(bumps, soup)
    scale = np.array([b.weight for b in bumps]) * chol[:, 0, 0] * chol[:, 1, 1]  # w |det A|
    return _combined(scale, chol, means, m0, m1, m2, soup, origins)


def _combined(scale, chol, means, m0, m1, m2, soup: PolygonSoup, origins) -> Moments:
    """The weighted sum over bumps (``scale`` = ``w_k |det A_k|``, (K,)) about ``origins``."""
    offset = means[:, None, :] - (0.0 if origins is None else origins[None])  # (K, n, 2)
    offset = np.broadcast_to(offset, (len(means), soup.count, 2))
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
