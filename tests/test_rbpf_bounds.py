"""The likelihood-field bound of :mod:`dyngrid.rbpf.bounds` against the exact marginal weights it bounds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dyngrid.grid.gridmap import GridMap
from dyngrid.grid.raycast import RayCaster
from dyngrid.pf.mcl import MCLConfig
from dyngrid.rbpf.bounds import candidate_distance, marginal_upper_bounds
from dyngrid.rbpf.filter import RBPFConfig, RBPFHMM, SharedBelief
from dyngrid.rbpf.localmap import lm_put


def _world(seed, H=120, W=160):
    rng = np.random.default_rng(seed)
    prob = np.zeros((H, W), np.float32)
    prob[:2, :] = prob[-2:, :] = prob[:, :2] = prob[:, -2:] = 1.0
    for _ in range(14):
        y, x = rng.integers(5, H - 10), rng.integers(5, W - 10)
        prob[y:y + rng.integers(2, 6), x:x + rng.integers(2, 6)] = 1.0
    qe = np.zeros((H, W))
    qx = np.zeros((H, W))
    qe[30:90, 40:120] = 2e-4
    qx[30:90, 40:120] = 3e-4
    prob[50:60, 60:90] = 1.0  # a car in the dynamic block
    return GridMap(prob, 0.1, (-1.0, 2.0, 0.0)), qe, qx


def _filter(weight, seed, n=300, beams=61):
    g, qe, qx = _world(seed)
    cfg = RBPFConfig(weight=weight, prior="map")
    sh = SharedBelief(g, qe, qx, config=cfg)
    ang = np.linspace(-math.pi / 2, math.pi / 2, beams)
    f = RBPFHMM(sh, ang, 12.0, config=MCLConfig(particles=n), rbpf=cfg, rng=np.random.default_rng(seed))
    return f, g


def _bounds(f, ranges):
    sh = f.shared
    mask = sh.static_occ.copy()
    mask.ravel()[sh.cell_index] = True
    dist = candidate_distance(mask, f.geom[2])
    out = np.empty(f.weights.size)
    sig2 = f.rbpf.sigma ** 2
    r = np.minimum(ranges, f.max_range)
    marginal_upper_bounds(dist, f.geom, f.laser_poses(), f.cos_a, f.sin_a, r, 1.0 / sig2,
                          math.exp(-f.rbpf.d_c ** 2 / sig2), out)
    return out


@pytest.mark.parametrize("weight", ["marginal", "objects", "joint"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_bound_is_never_below_the_exact_weight(weight, seed):
    """Every particle — near the true pose, scattered over the map, some off it — with random local-map
    beliefs on the dynamic cells: the bound is ≥ the exact scan log-likelihood (to 1e-9), and it is not
    trivial: most scattered particles lie more than 30 below the best exact value, as the pruning needs."""
    f, g = _filter(weight, seed)
    rng = np.random.default_rng(seed + 10)
    f._set_time(100.0)
    true = np.array([3.0, 6.0, 0.3])
    f.init_gaussian(true, np.diag([30.0, 30.0, 3.0]))
    f.particles[:20] = true + rng.normal(0, [0.05, 0.05, 0.02], (20, 3))
    f.particles[20:25] = [[-5.0, 8.0, 0.0], [30.0, 8.0, 1.0], [6.0, -9.0, 2.0], [6.0, 40.0, 1.0], [0.0, 0.0, 0.0]]
    for i in range(f.weights.size):
        for k in rng.choice(f.shared.num_dynamic, 150, replace=False):
            lm_put(f.maps.keys, f.maps.pq, f.maps.tq, i, int(k), float(rng.uniform()), f.step)
    f._refresh()
    rc = RayCaster(g, threshold=0.5, max_range=12.0, method="dda")
    z = rc.cast(true[None, :], f.angles)[0] + rng.normal(0, 0.03, f.angles.size)
    z = np.clip(z, 0.05, 12.0)
    z[::7] = 12.0  # some readings with no return
    exact = f._weigh(f.laser_poses(), z, f.angles, f.weights)
    bound = _bounds(f, z)
    assert np.all(bound >= exact - 1e-9), np.min(bound - exact)
    best = exact.max()
    assert np.mean(bound[25:] < best - 30.0) > 0.5


def test_bound_is_exact_on_a_map_without_candidates_and_off_the_map():
    """Off the map the bound is the exact no-return value; on a map with no stop cell at all, every beam
    bound is the no-return term or 1 (distance +inf)."""
    f, _ = _filter("marginal", 0, n=10, beams=7)
    f.particles[:] = [[-50.0, 0.0, 0.0]]
    z = np.linspace(1.0, 12.0, 7)
    np.testing.assert_allclose(_bounds(f, z), f._weigh(f.laser_poses(), z, f.angles, f.weights), rtol=0,
                               atol=1e-12)
    dist = candidate_distance(np.zeros((5, 5), bool), 0.1)
    assert np.isinf(dist).all()
