"""The typed fronts of the RBPF-HMM kernels (:mod:`dyngrid.rbpf.fronts`): containers built once and checked,
options converted to kernel units in one place, kernels chosen from one table, no kernel with a long
positional argument list."""

from __future__ import annotations

import inspect
import math

import numpy as np
import pytest

from dyngrid.config import RBPF_WEIGHTS
from dyngrid.grid.gridmap import GridMap
from dyngrid.pf.mcl import MCLConfig
from dyngrid.rbpf import fronts, kernels, localmap
from dyngrid.rbpf.filter import RBPFConfig, RBPFHMM, SharedBelief


def _filter(weight="bz", **kw):
    prob = np.zeros((40, 50), np.float32)
    prob[:2, :] = prob[-2:, :] = prob[:, :2] = prob[:, -2:] = 1.0
    qe = np.zeros((40, 50))
    qe[10:30, 10:40] = 2e-4
    g = GridMap(prob, 0.05, (-1.0, 2.0, 0.0))
    cfg = RBPFConfig(weight=weight, prior="map", **kw)
    sh = SharedBelief(g, qe, qe.copy(), config=cfg)
    f = RBPFHMM(sh, np.linspace(-1.5, 1.5, 9), 8.0, config=MCLConfig(particles=20), rbpf=cfg,
                rng=np.random.default_rng(0))
    return f


def test_weight_table_names_every_weight_once():
    assert list(kernels.WEIGHT_KERNELS) == list(RBPF_WEIGHTS)
    for name in RBPF_WEIGHTS:
        f = _filter(name)
        assert f.weight_kernel is kernels.WEIGHT_KERNELS[name]
    # exactly the fused weight shares the map update's traversal (one pass per beam)
    assert [n for n, k in kernels.WEIGHT_KERNELS.items() if k.fused] == ["bz"]


def test_params_are_the_options_in_kernel_units():
    f = _filter(sigma=0.25, d_c=0.8, miss_margin=0.3, max_range_policy="skip", max_range_misses=False)
    p = f.params
    assert p.inv_sigma2 == 1.0 / 0.25 ** 2
    assert p.c_bz == 0.8 ** 2 / 0.25 ** 2 and p.log_eps == -p.c_bz and p.eps == math.exp(-p.c_bz)
    assert p.miss_margin_cells == pytest.approx(0.3 / 0.05, rel=1e-15)  # metres in the config, cells here
    assert p.d_c_m == 0.8 and p.skip_max_range and not p.max_range_misses
    g = f._grid
    assert (g.H, g.W, g.stride) == (40, 50, 52)
    assert g.res_m == 0.05 and g.cells_per_m == 1.0 / 0.05
    assert g.max_range_m == 8.0 and g.max_range_cells == 8.0 * g.cells_per_m
    assert (g.origin_x_m, g.origin_y_m) == (-1.0, 2.0)
    assert np.shares_memory(g.code, f.code)  # refreshed in place: built once per filter


def test_fronts_refuse_arrays_a_kernel_would_misread():
    f = _filter()
    lp = f.laser_poses()
    r = np.full(9, 3.0)
    f._scan(lp, r)  # the right ones pass
    with pytest.raises(ValueError, match="ranges_m has shape"):
        fronts.scan(lp, f.cos_a, f.sin_a, np.full(8, 3.0), f.upd_beam)
    with pytest.raises(ValueError, match="poses must be a C-contiguous 2-d float64"):
        fronts.scan(lp.astype(np.float32), f.cos_a, f.sin_a, r, f.upd_beam)
    with pytest.raises(ValueError, match="poses must be a C-contiguous"):
        fronts.scan(np.zeros((20, 6))[:, ::2], f.cos_a, f.sin_a, r, f.upd_beam)  # a strided view
    with pytest.raises(ValueError, match="poses has shape"):
        fronts.scan(np.zeros((4, 2)), f.cos_a, f.sin_a, r, f.upd_beam)
    m = f.maps
    with pytest.raises(ValueError, match="pq has shape"):
        fronts.maps(m.keys, m.pq[:, :8].copy(), m.tq, f.touched)
    with pytest.raises(ValueError, match="times_s has shape"):
        fronts.belief(f.shared.pi, f.shared.rate, f._shared_now, f.shared.horizon, np.zeros(10), 0.0, 0)
    with pytest.raises(ValueError, match="object ids"):
        fronts.grid(f._grid.code, f.shared.dyn, f.shared.prior_static, f.shared.shape, (0.0, 0.0), 0.05, 8.0,
                    np.full(f.shared.num_dynamic, 3, np.int32), 2)
    with pytest.raises(ValueError, match="max range"):
        fronts.grid(f._grid.code, f.shared.dyn, f.shared.prior_static, f.shared.shape, (0.0, 0.0), 0.05, 0.0)


def test_no_kernel_takes_more_than_ten_parameters():
    """The kernels read containers; a long positional list is where units and orders get mixed up."""
    seen = 0
    for mod in (kernels, localmap):
        for name, obj in vars(mod).items():
            py = getattr(obj, "py_func", None)
            if py is None or py.__module__ != mod.__name__:
                continue
            seen += 1
            n = len(inspect.signature(py).parameters)
            assert n <= 10, f"{mod.__name__}.{name} takes {n} parameters"
    assert seen >= 30
