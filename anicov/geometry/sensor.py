"""The anisotropic sensor model of the paper (Assumption 1, eq. 1-2)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np


@dataclass(frozen=True)
class Sensor:
    """Elliptic sensor: ``||q - p||_L^2 = (q - p)^T L (q - p)`` with ``L = F^T F``.

    ``F = diag(c/a, c/b) R(theta)``, ``R(theta) = [[cos, sin], [-sin, cos]]`` (eq. 2).

    Parameters
    ----------
    a, b : float
        Lengths of the ellipse's axes along the sensor's own x and y (same unit as
        positions, e.g. metres). The paper calls ``a`` the major axis.
    c : float
        Scale of the sensing performance on a level set (dimensionless).
    theta : float
        Orientation of the ellipse, radians, counter-clockwise from the world x axis.
    """

    a: float
    b: float
    c: float = 1.0
    theta: float = 0.0

    def __post_init__(self) -> None:
        for name in ("a", "b", "c", "theta"):
            value = getattr(self, name)
            if not isinstance(value, int | float) or isinstance(value, bool):
                raise ValueError(f"sensor.{name}: expected a number, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"sensor.{name}: expected a finite number, got {value!r}")
            object.__setattr__(self, name, float(value))
        for name in ("a", "b", "c"):
            if getattr(self, name) <= 0:
                raise ValueError(
                    f"sensor.{name}: expected a number > 0, got {getattr(self, name)!r}"
                )

    @cached_property
    def F(self) -> np.ndarray:  # the paper's name
        """Transformation to solution space, shape (2, 2): ``z = F p``."""
        cos, sin = math.cos(self.theta), math.sin(self.theta)
        rotation = np.array([[cos, sin], [-sin, cos]])
        return np.diag([self.c / self.a, self.c / self.b]) @ rotation

    @cached_property
    def F_inv(self) -> np.ndarray:
        """Inverse of :attr:`F`, shape (2, 2), computed in closed form."""
        cos, sin = math.cos(self.theta), math.sin(self.theta)
        rotation_t = np.array([[cos, -sin], [sin, cos]])
        return rotation_t @ np.diag([self.a / self.c, self.b / self.c])

    @cached_property
    def L(self) -> np.ndarray:
        """The metric ``L = F^T F``, shape (2, 2), symmetric positive definite."""
        return self.F.T @ self.F

    @property
    def det_F(self) -> float:
        """``|det F| = c^2 / (a b)``: solution-space area per physical area."""
        return self.c * self.c / (self.a * self.b)

    @property
    def min_stretch(self) -> float:
        """Smallest singular value of F: ``||F v|| >= min_stretch * ||v||``."""
        return self.c / max(self.a, self.b)

    def distance_sq(self, q: np.ndarray, p: np.ndarray) -> np.ndarray:
        """``||q - p||_L^2`` for broadcastable arrays of points, shape (..., 2) -> (...)."""
        d = np.asarray(q, dtype=float) - np.asarray(p, dtype=float)
        fd = d @ self.F.T
        return np.einsum("...i,...i->...", fd, fd)

    def to_solution(self, points: np.ndarray) -> np.ndarray:
        """Map physical points (..., 2) to solution space: ``z = F p``."""
        return np.asarray(points, dtype=float) @ self.F.T

    def to_physical(self, points: np.ndarray) -> np.ndarray:
        """Map solution-space points (..., 2) back: ``p = F^-1 z``."""
        return np.asarray(points, dtype=float) @ self.F_inv.T

    def rotated(self, angle: float) -> Sensor:
        """The same sensor turned by ``angle`` radians (for rigid-motion checks)."""
        return Sensor(self.a, self.b, self.c, self.theta + angle)
