"""Distance fields of an occupied grid: to the nearest occupied cell, in cells and in metres.

Two fields derive from the exact Euclidean distance transform (``scipy.ndimage.distance_transform_edt``,
Maurer et al. 2003):

* :func:`distance_field_cells` / :func:`distance_field` — the distance from the *centre* of each cell to the
  centre of the nearest occupied cell (0 on occupied cells).  This is the field of the likelihood field model
  (Probabilistic Robotics, Table 6.3) and of AMCL's ``map_update_cspace``.
* :func:`skip_field` — a *conservative* free-space radius for exact sphere tracing (see
  :mod:`dyngrid.grid.raycast`): from **any** point of cell ``c`` no occupied cell is closer than
  ``skip[c]`` cells.  It is ``floor(D(c) − √2)`` clipped to ``[0, 255]`` (uint8), where ``D`` is the
  centre-to-centre distance in cells: two unit squares whose centres are ``D`` apart are at least
  ``D − √2`` apart (triangle inequality on ``(|dx|−1, |dy|−1) = (|dx|, |dy|) − (1, 1)``).
"""

from __future__ import annotations

import numpy as np

#: Largest value of the uint8 skip field [cells].
SKIP_MAX = 255

_SQRT2 = float(np.sqrt(2.0))


def _as_occupied(occupied) -> np.ndarray:
    occ = np.asarray(occupied)
    if occ.ndim != 2 or occ.shape[0] < 1 or occ.shape[1] < 1:
        from dyngrid.errors import InputError

        raise InputError(f"occupied grid must be a non-empty 2-D array, got shape {occ.shape}",
                         field="occupied")
    return occ.astype(bool, copy=False)


def distance_field_cells(occupied) -> np.ndarray:
    """Distance from each cell centre to the nearest occupied cell centre [cells].

    Parameters
    ----------
    occupied : array_like of bool, shape (H, W)
        True where the cell is an obstacle.

    Returns
    -------
    ndarray, shape (H, W), float64
        0 on occupied cells; ``inf`` everywhere when no cell is occupied.
    """
    occ = _as_occupied(occupied)
    if not occ.any():
        return np.full(occ.shape, np.inf)
    return np.asarray(_edt(~occ), dtype=np.float64)


def distance_field(gridmap, threshold: float | None = None, unknown_occupied: bool = False,
                   occupied=None) -> np.ndarray:
    """Distance from each cell centre of ``gridmap`` to the nearest occupied cell centre [m].

    Parameters
    ----------
    gridmap : dyngrid.grid.GridMap
    threshold : float, optional
        A cell is occupied when ``prob > threshold`` (default: the map's ``occupied_thresh``).
    unknown_occupied : bool
        Count unknown (NaN) cells as occupied.
    occupied : array_like of bool, optional
        Use this occupied mask instead of thresholding the map (same shape as the map).

    Returns
    -------
    ndarray, shape (H, W), float64
        Distance [m]; ``inf`` when nothing is occupied.
    """
    if occupied is None:
        occupied = gridmap.occupied_mask(threshold, unknown_occupied=unknown_occupied)
    return distance_field_cells(occupied) * gridmap.resolution


def skip_field(occupied, dist_cells=None) -> np.ndarray:
    """Conservative free-space radius per cell for exact sphere tracing [cells], uint8.

    Parameters
    ----------
    occupied : array_like of bool, shape (H, W)
    dist_cells : ndarray, optional
        :func:`distance_field_cells` of ``occupied`` when already computed.

    Returns
    -------
    ndarray, shape (H, W), uint8
        ``floor(D − √2 − 1e-6)`` clipped to ``[0, 255]``: no point of an occupied cell is closer than this
        to any point of the cell.  0 on occupied cells and on their 8-neighbours.
    """
    occ = _as_occupied(occupied)
    d = distance_field_cells(occ) if dist_cells is None else np.asarray(dist_cells, dtype=np.float64)
    # the 1e-6 keeps the bound strict against rounding of the EDT's square root
    k = np.floor(np.minimum(d, SKIP_MAX + 2.0) - _SQRT2 - 1e-6)
    return np.clip(k, 0, SKIP_MAX).astype(np.uint8)


def _edt(free: np.ndarray) -> np.ndarray:
    from scipy.ndimage import distance_transform_edt

    return distance_transform_edt(free)
