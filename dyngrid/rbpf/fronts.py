"""What the RBPF-HMM kernels (:mod:`dyngrid.rbpf.kernels`) read, grouped into a few typed containers, and the
checked fronts that build them.

Each container is a :class:`typing.NamedTuple` of arrays and scalars, which numba passes to a kernel as one
typed argument (its fields are read as ``grid.code``, ``params.occ_thresh``, …):

* :class:`Grid` — the map in the kernels' frame: stop-cell code, dynamic-cell ids, geometry in cells;
* :class:`Belief` — the HMM of the dynamic cells now: stationary occupancy, rates, the shared belief, times;
* :class:`Maps` — the particles' local maps (:mod:`dyngrid.rbpf.localmap`) and the touched flags;
* :class:`Scan` — one scan: the particles' laser poses, the beams' directions and the ranges;
* :class:`Params` — the :class:`~dyngrid.rbpf.filter.RBPFConfig` options in the units the kernels use.

Units are in the names where a quantity exists in more than one: ``_m`` metres, ``_cells`` grid cells,
``_s`` seconds.  A range is converted to cells as ``range_m * cells_per_m``, once, here or at the top of a
kernel.  The builders check shapes, dtypes and contiguity, so a kernel never meets an array it would read
out of bounds; they raise :class:`ValueError` (these are the library's internal calls, not user input, which
:class:`~dyngrid.rbpf.filter.RBPFConfig` and :class:`~dyngrid.rbpf.filter.SharedBelief` validate).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

#: Entries of the step → time table (:attr:`Belief.times`): local-map time stamps are steps modulo this.
TIME_SLOTS = 65536


class Grid(NamedTuple):
    """The map as the kernels trace it: one-cell frame around the ``H × W`` grid, flattened row-major with
    stride ``W + 2`` (as :func:`dyngrid.grid.raycast.ray_code`)."""

    code: np.ndarray  #: uint8 ((H+2)(W+2),): 0 on stop cells, 255 on the frame, else 1 + free radius [¼ cell]
    dyn: np.ndarray  #: int32 ((H+2)(W+2),): dynamic-cell id of each cell, −1 for static cells and the frame
    prior: np.ndarray  #: float64 (H, W): static cells' occupancy for the exact weight (unknown: 0.5)
    obj: np.ndarray  #: int32 (D,): object id of each dynamic cell (the joint weight; else zeros)
    n_obj: int  #: number of object ids (at least 1)
    H: int
    W: int
    stride: int  #: W + 2
    origin_x_m: float
    origin_y_m: float
    res_m: float  #: cell side [m]
    cells_per_m: float  #: 1 / res_m
    max_range_m: float
    max_range_cells: float  #: max_range_m · cells_per_m


class Belief(NamedTuple):
    """The dynamic cells' two-state HMMs now (Tipaldi et al. 2013, Sec. 4; docs/algorithms.md §1)."""

    pi: np.ndarray  #: float64 (D,): stationary occupancy q_e / (q_e + q_x)
    rate: np.ndarray  #: float64 (D,): q_e + q_x [1/s]
    shared: np.ndarray  #: float64 (D,): the belief every particle without an entry reads, now
    horizon_s: np.ndarray  #: float64 (D,): mixing time of each cell [s]; older entries carry no information
    times_s: np.ndarray  #: float64 (TIME_SLOTS,): time [s] of each filter step modulo TIME_SLOTS
    now_s: float  #: the scan's time [s]
    step: int  #: the filter step (local-map entries are stamped with it modulo TIME_SLOTS)


class Maps(NamedTuple):
    """The particles' local maps (:class:`dyngrid.rbpf.localmap.LocalMaps`)."""

    keys: np.ndarray  #: int32 (N, C): dynamic-cell id, EMPTY or TOMB
    pq: np.ndarray  #: uint16 (N, C): belief at the entry's last update, ×PQ_SCALE
    tq: np.ndarray  #: uint16 (N, C): step of that update modulo TIME_SLOTS
    touched: np.ndarray  #: uint8 (D,): 1 where some particle holds an entry for the cell


class Scan(NamedTuple):
    """One scan as every particle sees it."""

    poses: np.ndarray  #: float64 (N, 3): laser poses [m, m, rad] in the map frame
    cos_a: np.ndarray  #: float64 (B,): cos of each beam's bearing in the laser frame
    sin_a: np.ndarray  #: float64 (B,)
    ranges_m: np.ndarray  #: float64 (B,): readings, clipped to max range
    upd_beam: np.ndarray  #: bool (B,): beams that update the local maps


class Params(NamedTuple):
    """The :class:`~dyngrid.rbpf.filter.RBPFConfig` options in kernel units (:func:`params`)."""

    occ_thresh: float  #: a cell is occupied for ray casting above this belief
    inv_sigma2: float  #: 1 / σ² [1/m²] of the Blake–Zisserman function
    c_bz: float  #: d_c² / σ²: the BZ floor is exp(−c_bz)
    d_c_m: float  #: BZ crossover [m]
    eps: float  #: exp(−c_bz), the BZ floor as a likelihood
    log_eps: float  #: −c_bz, its log
    h_o: float  #: P(hit | occupied)
    h_f: float  #: P(hit | free)
    store_eps: float  #: a corrected belief within this of the shared belief is not stored
    max_misses: int  #: misses per beam at most
    miss_margin_cells: float  #: misses only this far before the end point [cells]
    max_range_misses: bool  #: a no-return reading gives misses along its whole length
    skip_max_range: bool  #: no-return readings are left out of the weight (max_range_policy "skip")
    n_chunks: int  #: particle chunks of the parallel kernels
    floor_max_range: bool  #: no-return readings are floored at ``nr_eps`` (max_range_policy "floor")
    nr_c_bz: float  #: a no-return reading's floor: ``c_bz``, or −log max_range_floor under "floor"
    nr_eps: float  #: exp(−nr_c_bz), that floor as a likelihood
    nr_log_eps: float  #: −nr_c_bz, its log


def _array(name: str, a, dtype, ndim: int, shape=None) -> np.ndarray:
    if not isinstance(a, np.ndarray) or a.dtype != dtype or a.ndim != ndim or not a.flags.c_contiguous:
        got = f"{a.dtype} {a.ndim}-d" if isinstance(a, np.ndarray) else type(a).__name__
        raise ValueError(f"{name} must be a C-contiguous {ndim}-d {np.dtype(dtype)} array, got {got}")
    if shape is not None and any(s is not None and s != t for s, t in zip(shape, a.shape)):
        raise ValueError(f"{name} has shape {a.shape}, expected {tuple(shape)}")
    return a


def grid(code, dyn, prior, shape, origin_m, res_m: float, max_range_m: float, obj=None, n_obj: int = 1) -> Grid:
    """The :class:`Grid` of a map of ``shape`` (H, W) with lower-left corner ``origin_m`` (x, y) [m]; ``code``
    is filled in place later (:func:`~dyngrid.rbpf.kernels.free_radius_code`), so one Grid serves the filter's
    life."""
    H, W = int(shape[0]), int(shape[1])
    n = (H + 2) * (W + 2)
    code = _array("code", code, np.uint8, 1, (n,))
    dyn = _array("dyn", dyn, np.int32, 1, (n,))
    prior = _array("prior", prior, np.float64, 2, (H, W))
    D = int((dyn >= 0).sum())
    obj = np.zeros(D, np.int32) if obj is None else _array("obj", obj, np.int32, 1, (D,))
    if D and (obj.min() < 0 or obj.max() >= max(int(n_obj), 1)):
        raise ValueError(f"object ids must lie in [0, {n_obj})")
    if not (res_m > 0 and max_range_m > 0 and math.isfinite(max_range_m)):
        raise ValueError(f"need a resolution and a max range > 0 [m], got {res_m}, {max_range_m}")
    res_m = float(res_m)
    cells_per_m = 1.0 / res_m
    return Grid(code, dyn, prior, obj, max(int(n_obj), 1), H, W, W + 2, float(origin_m[0]), float(origin_m[1]),
                res_m, cells_per_m, float(max_range_m), float(max_range_m) * cells_per_m)


def belief(pi, rate, shared, horizon_s, times_s, now_s: float, step: int) -> Belief:
    """The :class:`Belief` of ``D`` dynamic cells at time ``now_s`` [s], filter step ``step``."""
    pi = _array("pi", pi, np.float64, 1)
    D = pi.size
    return Belief(pi, _array("rate", rate, np.float64, 1, (D,)), _array("shared", shared, np.float64, 1, (D,)),
                  _array("horizon_s", horizon_s, np.float64, 1, (D,)),
                  _array("times_s", times_s, np.float64, 1, (TIME_SLOTS,)), float(now_s), int(step))


def maps(keys, pq, tq, touched) -> Maps:
    """The :class:`Maps` of the local maps ``keys``, ``pq``, ``tq`` (N, C) and the touched flags (D,)."""
    keys = _array("keys", keys, np.int32, 2)
    return Maps(keys, _array("pq", pq, np.uint16, 2, keys.shape), _array("tq", tq, np.uint16, 2, keys.shape),
                _array("touched", touched, np.uint8, 1))


def scan(poses, cos_a, sin_a, ranges_m, upd_beam) -> Scan:
    """The :class:`Scan` of ``N`` laser poses (N, 3) and ``B`` beams."""
    poses = _array("poses", poses, np.float64, 2, (None, 3))
    cos_a = _array("cos_a", cos_a, np.float64, 1)
    B = cos_a.size
    return Scan(poses, cos_a, _array("sin_a", sin_a, np.float64, 1, (B,)),
                _array("ranges_m", ranges_m, np.float64, 1, (B,)), _array("upd_beam", upd_beam, np.bool_, 1, (B,)))


def params(config, res_m: float, n_chunks: int) -> Params:
    """The :class:`Params` of an :class:`~dyngrid.rbpf.filter.RBPFConfig` (validated there) on a grid of
    ``res_m`` [m] cells, the parallel kernels splitting the particles into ``n_chunks``."""
    sig2 = config.sigma ** 2
    c_bz = config.d_c ** 2 / sig2
    floor = config.max_range_policy == "floor"
    nr_c_bz = -math.log(float(config.max_range_floor)) if floor else c_bz
    nr_eps = float(config.max_range_floor) if floor else math.exp(-c_bz)
    return Params(float(config.occ_thresh), 1.0 / sig2, c_bz, float(config.d_c), math.exp(-c_bz), -c_bz,
                  float(config.h_o), float(config.h_f), float(config.store_eps), int(config.max_misses),
                  float(config.miss_margin) / float(res_m), bool(config.max_range_misses),
                  config.max_range_policy == "skip", max(1, int(n_chunks)), floor, nr_c_bz, nr_eps, -nr_c_bz)
