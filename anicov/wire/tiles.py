"""Spatial tiles of the pose stream: ``anicov/{swarm}/poses/{tx}/{ty}``.

The region's bounding box is cut into square tiles of side ``tile_size_m`` from its
lower-left corner: tile ``(tx, ty)`` covers ``[x0 + tx s, x0 + (tx + 1) s) x [y0 + ty s,
y0 + (ty + 1) s)``. An agent subscribes to :func:`tiles_within` its sensing/neighbour
radius, so its inbound pose traffic follows its neighbourhood, not the swarm size.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Real

import numpy as np

from anicov.fields import LITERAL as f
from anicov.fields import InputError

MAX_TILES = 4096


@dataclass(frozen=True)
class TileGrid:
    """A grid of ``nx * ny`` square tiles anchored at ``origin_xy``.

    Parameters
    ----------
    origin_xy : tuple of float, (x0, y0)
        Lower-left corner of tile (0, 0), metres.
    tile_size_m : float
        Side of a tile, metres, > 0.
    nx, ny : int
        Number of tiles along x and y, >= 1, ``nx * ny <= MAX_TILES``.
    """

    origin_xy: tuple[float, float]
    tile_size_m: float
    nx: int
    ny: int

    def __post_init__(self) -> None:
        origin = f.float_array(self.origin_xy, "tiles.origin_xy", length=2)
        object.__setattr__(self, "origin_xy", (float(origin[0]), float(origin[1])))
        size = f.number(self.tile_size_m, "tiles.tile_size_m", positive=True)
        object.__setattr__(self, "tile_size_m", size)
        for name in ("nx", "ny"):
            object.__setattr__(
                self, name, f.integer(getattr(self, name), f"tiles.{name}", minimum=1)
            )
        if self.nx * self.ny > MAX_TILES:
            raise InputError(
                f"tiles: {self.nx} x {self.ny} tiles exceed {MAX_TILES}; use a larger tile_size_m"
            )

    @classmethod
    def from_bounds(cls, bounds: tuple[float, float, float, float], tile_size_m: float) -> TileGrid:
        """The smallest grid covering ``bounds = (xmin, ymin, xmax, ymax)``, metres."""
        xmin, ymin, xmax, ymax = (float(v) for v in bounds)
        size = f.number(tile_size_m, "tiles.tile_size_m", positive=True)
        # A region exactly k tiles wide has k tiles, not k + 1 (guard against rounding).
        nx = max(1, math.ceil((xmax - xmin) / size - 1e-9))
        ny = max(1, math.ceil((ymax - ymin) / size - 1e-9))
        return cls((xmin, ymin), size, nx, ny)

    @classmethod
    def from_region(cls, region, tile_size_m: float) -> TileGrid:
        """The grid covering a region's bounding box (anything with ``.bounds``)."""
        return cls.from_bounds(region.bounds, tile_size_m)

    def tile_of(self, x_m: float, y_m: float) -> tuple[int, int]:
        """Tile containing the point ``(x_m, y_m)``, clamped into the grid."""
        tx, ty = self.tiles_of(np.array([[x_m, y_m]], dtype=float))[0]
        return int(tx), int(ty)

    def tiles_of(self, xy_m: np.ndarray) -> np.ndarray:
        """Tiles of points, shape (n, 2) -> (n, 2) int, clamped into the grid."""
        xy_m = np.asarray(xy_m, dtype=float).reshape(-1, 2)
        index = np.floor((xy_m - np.asarray(self.origin_xy)) / self.tile_size_m)
        upper = np.array([self.nx - 1, self.ny - 1])
        return np.clip(np.nan_to_num(index), 0, upper).astype(np.int64)

    def all_tiles(self) -> list[tuple[int, int]]:
        """Every tile of the grid, ``(tx, ty)`` in row-major order of ``ty`` then ``tx``."""
        return [(tx, ty) for ty in range(self.ny) for tx in range(self.nx)]

    def tile_bounds(self, tx: int, ty: int) -> tuple[float, float, float, float]:
        """``(xmin, ymin, xmax, ymax)`` of tile ``(tx, ty)``, metres."""
        x0 = self.origin_xy[0] + tx * self.tile_size_m
        y0 = self.origin_xy[1] + ty * self.tile_size_m
        return x0, y0, x0 + self.tile_size_m, y0 + self.tile_size_m


def tiles_within(center_xy, radius_m: float, grid: TileGrid) -> list[tuple[int, int]]:
    """Tiles in which a robot located in the closed disk ``|q - center| <= radius`` is published.

    That is ``{grid.tile_of(q) : q in disk}``: with :meth:`TileGrid.tile_of` clamping, the
    edge tiles extend to infinity outwards. A tile that the disk only touches on its
    boundary may be included (subscribing to one tile too many is harmless).

    Parameters
    ----------
    center_xy : array_like, shape (2,)
        Disk centre, metres (may lie outside the grid).
    radius_m : float
        Disk radius, metres, >= 0 (``math.inf`` gives every tile).
    grid : TileGrid

    Returns
    -------
    list of (tx, ty)
        Sorted by ``ty`` then ``tx``.
    """
    cx, cy = f.float_array(center_xy, "center_xy", length=2)
    if isinstance(radius_m, Real) and radius_m == math.inf:
        return grid.all_tiles()
    radius_m = f.number(radius_m, "radius_m", minimum=0.0)
    xs = _gaps(cx, radius_m, grid.origin_xy[0], grid.tile_size_m, grid.nx)
    ys = _gaps(cy, radius_m, grid.origin_xy[1], grid.tile_size_m, grid.ny)
    radius_sq = radius_m * radius_m
    return [(tx, ty) for ty, gy in ys for tx, gx in xs if gx * gx + gy * gy <= radius_sq]


def _gaps(c: float, radius: float, origin: float, size: float, n: int) -> list[tuple[int, float]]:
    """Along one axis: ``(index, distance from c to the tile's extent)`` for the tiles reached.

    The tiles are those the interval ``[c - radius, c + radius]`` reaches, edge tiles
    extended outwards.
    """
    lo = min(max(math.floor((c - radius - origin) / size), 0), n - 1)
    hi = min(max(math.floor((c + radius - origin) / size), 0), n - 1)
    result = []
    for index in range(lo, hi + 1):
        start = origin + index * size if index > 0 else -math.inf
        end = origin + (index + 1) * size if index < n - 1 else math.inf
        result.append((index, max(start - c, 0.0, c - end)))
    return result
