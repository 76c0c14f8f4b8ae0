"""The occupancy grid map type.

Cell ``(iy, ix)`` of ``prob`` covers the square
``[ox + ix·r, ox + (ix+1)·r) × [oy + iy·r, oy + (iy+1)·r)`` in the world frame, where ``(ox, oy)`` is the
origin and ``r`` the resolution: row 0 is the *bottom* row (smallest y), as in ROS ``nav_msgs/OccupancyGrid``
and AMCL's ``map_t``.  (The PGM image of map_server is stored top row first; :mod:`dyngrid.io.mapserver`
flips it.)  Like map_server and AMCL we ignore the origin's yaw for the cell arithmetic but keep it so a
map written back is unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from dyngrid.errors import InputError


@dataclass(frozen=True)
class GridMap:
    """Occupancy grid: probability of occupancy per cell, ``NaN`` where unknown.

    Parameters
    ----------
    prob : ndarray, shape (H, W), float32
        P(occupied) per cell in [0, 1]; ``NaN`` marks unknown cells.  Row 0 is the bottom (smallest y).
    resolution : float
        Cell side [m].
    origin : tuple of 3 floats
        World pose ``(x [m], y [m], yaw [rad])`` of the lower-left corner of cell ``(0, 0)``.
    occupied_thresh, free_thresh : float
        map_server's thresholds: a cell is occupied when ``prob > occupied_thresh`` and free when
        ``prob < free_thresh`` (defaults 0.65 and 0.196, as map_server's tutorial maps).
    """

    prob: np.ndarray
    resolution: float
    origin: tuple = (0.0, 0.0, 0.0)
    occupied_thresh: float = 0.65
    free_thresh: float = 0.196
    source: str | None = field(default=None, compare=False)

    def __post_init__(self):
        p = np.asarray(self.prob, dtype=np.float32)
        if p.ndim != 2 or p.shape[0] < 1 or p.shape[1] < 1:
            raise InputError(f"map must be a non-empty 2-D array, got shape {p.shape}", self.source,
                             field="prob")
        if not (np.isfinite(self.resolution) and self.resolution > 0):
            raise InputError(f"resolution must be a positive number, got {self.resolution!r}",
                             self.source, field="resolution")
        o = tuple(float(v) for v in self.origin)
        if len(o) != 3 or not all(np.isfinite(o)):
            raise InputError(f"origin must be [x, y, yaw] with finite numbers, got {self.origin!r}",
                             self.source, field="origin")
        if not (0.0 <= self.free_thresh <= self.occupied_thresh <= 1.0):
            raise InputError("need 0 <= free_thresh <= occupied_thresh <= 1, got "
                             f"{self.free_thresh} and {self.occupied_thresh}", self.source,
                             field="occupied_thresh")
        known = p[np.isfinite(p)]
        if known.size and (known.min() < 0.0 or known.max() > 1.0):
            raise InputError("occupancy probabilities must lie in [0, 1]", self.source, field="prob")
        object.__setattr__(self, "prob", p)
        object.__setattr__(self, "origin", o)
        object.__setattr__(self, "resolution", float(self.resolution))

    # ------------------------------------------------------------------ shape
    @property
    def shape(self) -> tuple[int, int]:
        """``(height, width)`` in cells."""
        return self.prob.shape

    @property
    def height(self) -> int:
        return self.prob.shape[0]

    @property
    def width(self) -> int:
        return self.prob.shape[1]

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(xmin, xmax, ymin, ymax)`` [m], for ``matplotlib.imshow(..., origin='lower')``."""
        ox, oy, _ = self.origin
        return (ox, ox + self.width * self.resolution, oy, oy + self.height * self.resolution)

    # ------------------------------------------------------------- transforms
    def world_to_cell(self, xy) -> tuple[np.ndarray, np.ndarray]:
        """Cell indices ``(ix, iy)`` (int64 arrays) of world points ``(..., 2)`` [m]; may be out of bounds."""
        xy = np.asarray(xy, dtype=float)
        ix = np.floor((xy[..., 0] - self.origin[0]) / self.resolution).astype(np.int64)
        iy = np.floor((xy[..., 1] - self.origin[1]) / self.resolution).astype(np.int64)
        return ix, iy

    def cell_to_world(self, ix, iy) -> np.ndarray:
        """World coordinates ``(..., 2)`` [m] of the centres of cells ``(ix, iy)``."""
        ix = np.asarray(ix, dtype=float)
        iy = np.asarray(iy, dtype=float)
        return np.stack([self.origin[0] + (ix + 0.5) * self.resolution,
                         self.origin[1] + (iy + 0.5) * self.resolution], axis=-1)

    def in_bounds(self, ix, iy) -> np.ndarray:
        ix = np.asarray(ix)
        iy = np.asarray(iy)
        return (ix >= 0) & (ix < self.width) & (iy >= 0) & (iy < self.height)

    # ------------------------------------------------------------------ masks
    def occupied_mask(self, threshold: float | None = None, unknown_occupied: bool = False) -> np.ndarray:
        """Boolean ``(H, W)``: ``prob > threshold`` (default ``occupied_thresh``)."""
        t = self.occupied_thresh if threshold is None else float(threshold)
        with np.errstate(invalid="ignore"):
            m = self.prob > t
        if unknown_occupied:
            m |= ~np.isfinite(self.prob)
        return m

    def free_mask(self, threshold: float | None = None) -> np.ndarray:
        """Boolean ``(H, W)``: known and ``prob < threshold`` (default ``free_thresh``)."""
        t = self.free_thresh if threshold is None else float(threshold)
        with np.errstate(invalid="ignore"):
            return self.prob < t

    def known_mask(self) -> np.ndarray:
        return np.isfinite(self.prob)

    # ----------------------------------------------------------------- derive
    def with_prob(self, prob: np.ndarray) -> "GridMap":
        """Same geometry and thresholds, new probabilities."""
        return replace(self, prob=np.asarray(prob, dtype=np.float32))

    def same_grid(self, other: "GridMap", tol: float = 1e-6) -> bool:
        """True when ``other`` has the same shape, resolution and origin (x, y) within ``tol``."""
        return (self.shape == other.shape and abs(self.resolution - other.resolution) <= tol
                and abs(self.origin[0] - other.origin[0]) <= tol
                and abs(self.origin[1] - other.origin[1]) <= tol)

    @classmethod
    def empty(cls, width_m: float, height_m: float, resolution: float, origin=(0.0, 0.0, 0.0),
              value: float = np.nan) -> "GridMap":
        """A map covering ``width_m × height_m`` [m] filled with ``value`` (unknown by default)."""
        w = int(np.ceil(width_m / resolution - 1e-9))
        h = int(np.ceil(height_m / resolution - 1e-9))
        return cls(np.full((h, w), value, dtype=np.float32), resolution, tuple(origin))
