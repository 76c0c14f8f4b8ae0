"""The RBPF-HMM weights against the slow oracles of ``tests/naive_rbpf.py``, ``naive_raycast.py`` and
``naive_sensors.py``, on each particle's materialised map (its local-map beliefs over the shared belief)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dyngrid.grid.gridmap import GridMap
from dyngrid.pf.mcl import MCLConfig
from dyngrid.rbpf.filter import RBPFConfig, RBPFHMM, SharedBelief
from dyngrid.rbpf.localmap import lm_put
from naive_raycast import naive_cast_all
from naive_rbpf import exact_weight
from naive_sensors import naive_bz

MAX_RANGE = 5.0


def _filter(weight, n=24, beams=19, seed=0, **kw):
    """A 6 m × 8 m room (0.1 m cells) with boxes, a dynamic block, and random local-map beliefs on a third of
    its cells for every particle; particles scattered inside the room."""
    rng = np.random.default_rng(seed)
    H, W = 60, 80
    prob = np.zeros((H, W), np.float32)
    prob[:2, :] = prob[-2:, :] = prob[:, :2] = prob[:, -2:] = 1.0
    for _ in range(6):
        y, x = rng.integers(5, H - 10), rng.integers(5, W - 10)
        prob[y:y + rng.integers(2, 5), x:x + rng.integers(2, 5)] = 1.0
    prob[30:34, 10:14] = np.nan  # unknown cells: belief 0.5 for the exact weight
    qe = np.zeros((H, W))
    qe[15:45, 20:60] = 2e-4
    g = GridMap(prob, 0.1, (-1.0, 2.0, 0.0))
    cfg = RBPFConfig(weight=weight, prior="map", **kw)
    sh = SharedBelief(g, qe, 1.5 * qe, config=cfg)
    f = RBPFHMM(sh, np.linspace(-math.pi / 2, math.pi / 2, beams), MAX_RANGE, config=MCLConfig(particles=n),
                rbpf=cfg, rng=np.random.default_rng(seed))
    f._set_time(100.0)
    f.init_gaussian([3.0, 5.0, 0.0], np.diag([2.0, 1.0, 3.0]))
    lo, hi = np.array([-0.5, 2.5]), np.array([6.5, 7.5])
    f.particles[:, :2] = np.clip(f.particles[:, :2], lo, hi)
    for i in range(n):
        for k in rng.choice(sh.num_dynamic, sh.num_dynamic // 3, replace=False):
            lm_put(f.maps.keys, f.maps.pq, f.maps.tq, i, int(k), float(rng.uniform()), 0)
    f._refresh()
    z = np.clip(rng.uniform(0.2, 6.0, beams), 0.0, MAX_RANGE)  # some readings at max range
    return f, g, z


def _belief_map(f, i):
    """Particle ``i``'s P(occupied) of every cell: its dynamic cells' beliefs, the prior map elsewhere."""
    sh = f.shared
    b = sh.prior_static.copy().ravel()
    b[sh.cell_index] = f.particle_belief(i)
    return b.reshape(sh.shape)


@pytest.mark.parametrize("policy", ["compare", "skip"])
def test_bz_weight_equals_the_naive_cast_and_bz_on_each_particles_map(policy):
    """The paper's weight: Σ_b log BZ(z_b − ẑ_b), ẑ cast by the slab method in the particle's map thresholded at
    ``occ_thresh`` (static obstacles ∪ dynamic cells believed occupied); no-return readings left out under
    ``max_range_policy="skip"``."""
    f, g, z = _filter("bz", max_range_policy=policy)
    assert (z >= MAX_RANGE).sum() >= 3
    lp = f.laser_poses()
    got = f._weigh(lp, z, f.angles, f.weights)
    sh = f.shared
    use = z < MAX_RANGE if policy == "skip" else np.ones(z.size, bool)
    for i in range(lp.shape[0]):
        occ = sh.static_occ | ((_belief_map(f, i) > f.rbpf.occ_thresh) & sh.dynamic)
        zhat = naive_cast_all(occ, g.origin, g.resolution, MAX_RANGE, lp[i], f.angles)[0]
        ref = float(naive_bz(z - zhat, f.rbpf.sigma, f.rbpf.d_c)[use].sum())
        assert got[i] == pytest.approx(ref, abs=1e-9), i


def test_exact_weight_equals_the_naive_hit_miss_likelihood():
    """The exact weight (hit/miss model over the cells' beliefs, floored like BZ) equals its oracle on every
    particle's map of beliefs, unknown prior cells at 0.5."""
    f, g, z = _filter("exact")
    lp = f.laser_poses()
    got = f._weigh(lp, z, f.angles, f.weights)
    log_eps = -(f.rbpf.d_c / f.rbpf.sigma) ** 2
    for i in range(lp.shape[0]):
        ref = exact_weight(_belief_map(f, i), g.origin, g.resolution, MAX_RANGE, lp[i], f.angles, z, f.rbpf.h_o,
                           f.rbpf.h_f, log_eps)
        assert got[i] == pytest.approx(ref, abs=1e-9), i
