"""Distance fields of an occupied grid: to the nearest occupied cell, in cells and in metres.

Two fields derive from the exact Euclidean distance transform (``scipy.ndimage.distance_transform_edt``,
Maurer et al. 2003):

* :func:`distance_field_cells` / :func:`distance_field` — the distance from the *centre* of each cell to the
  centre of the nearest occupied cell (0 on occupied cells).  This is the field of the likelihood field model
  (Probabilistic Robotics, Table 6.3) and of AMCL's ``map_update_cspace``.
* :func:`square_distance_cells` — the exact distance between the closed square of each cell and the
  nearest occupied square [cells].  For cells whose centres differ by integers ``(dx, dy)`` it is
  ``sqrt(max(|dx|−1, 0)² + max(|dy|−1, 0)²)``, i.e. the EDT to the occupied set dilated by a 3 × 3 block.
* :func:`skip_field` — that distance quantised *down* to quarter cells (uint8): the conservative free
  radius of exact sphere tracing (see :mod:`dyngrid.grid.raycast`).  From **any** point of cell ``c`` no
  occupied cell is closer than ``skip[c] · SKIP_QUANTUM`` cells, strictly.
"""

from __future__ import annotations

import numpy as np

#: Largest value of the uint8 skip field (in units of ``SKIP_QUANTUM``).
SKIP_MAX = 253

#: Unit of the skip field [cells].
SKIP_QUANTUM = 0.25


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


def square_distance_cells(occupied) -> np.ndarray:
    """Exact distance from the closed square of each cell to the nearest occupied square [cells].

    Returns float64 (H, W): 0 on occupied cells and their 8-neighbours, ``inf`` when nothing is occupied.
    """
    from scipy.ndimage import binary_dilation

    occ = _as_occupied(occupied)
    if not occ.any():
        return np.full(occ.shape, np.inf)
    grown = binary_dilation(occ, structure=np.ones((3, 3), dtype=bool))
    return np.asarray(_edt(~grown), dtype=np.float64)


def skip_field(occupied, square_dist=None) -> np.ndarray:
    """Conservative free radius per cell for exact sphere tracing, in units of ``SKIP_QUANTUM`` (uint8).

    Parameters
    ----------
    occupied : array_like of bool, shape (H, W)
    square_dist : ndarray, optional
        :func:`square_distance_cells` of ``occupied`` when already computed.

    Returns
    -------
    ndarray, shape (H, W), uint8
        ``q = floor(S / SKIP_QUANTUM − 1e-6)`` clipped to ``[0, SKIP_MAX]``: every point of an occupied
        cell is *more* than ``q · SKIP_QUANTUM`` cells from every point of the cell.  0 on occupied cells
        and on their 8-neighbours.
    """
    occ = _as_occupied(occupied)
    S = square_distance_cells(occ) if square_dist is None else np.asarray(square_dist, dtype=np.float64)
    # the 1e-6 keeps the bound strict (and guards the EDT's square root against rounding up)
    q = np.floor(np.minimum(S, (SKIP_MAX + 1) * SKIP_QUANTUM) / SKIP_QUANTUM - 1e-6)
    return np.clip(q, 0, SKIP_MAX).astype(np.uint8)


def _edt(free: np.ndarray) -> np.ndarray:
    from scipy.ndimage import distance_transform_edt

    return distance_transform_edt(free)
