"""KLD-sampling counts (Fox 2003 eq. 12) and the heaviest-cluster estimate on planted particle sets."""

import math

import numpy as np
import pytest
from scipy.stats import chi2

from dyngrid.errors import OptionError
from dyngrid.pf.kld import KLDConfig, kld_resample_indexes, kld_sample_count, pose_bins
from naive_pf import particle_clusters


def test_count_matches_the_chi_square_bound():
    # Fox's bound is n = chi2_{k-1, 1-delta} / (2 eps); eq. 12 is its Wilson-Hilferty approximation,
    # which is within 1 % of the exact quantile for k - 1 >= 10 (z = 2.326 for delta = 0.01)
    z = 2.3263478740408408
    for k in (11, 50, 200, 1000):
        exact = chi2.ppf(0.99, k - 1) / (2 * 0.05)
        n = kld_sample_count(k, 0.05, z)
        assert abs(n - exact) / exact < 0.01, (k, n, exact)


def test_count_formula_and_clamps():
    k = 101
    b = 2.0 / (9.0 * 100)
    expect = math.ceil(100 / (2 * 0.05) * (1 - b + math.sqrt(b) * 0.99) ** 3)
    assert kld_sample_count(k) == expect
    assert kld_sample_count(1, n_min=10, n_max=77) == 77          # one bin: n_max (AMCL's rule)
    assert kld_sample_count(3, n_min=500, n_max=2000) == 500       # few bins: n_min
    assert kld_sample_count(10 ** 6, n_min=500, n_max=2000) == 2000
    ks = np.array([2, 10, 100, 1000])
    assert np.all(np.diff(kld_sample_count(ks)) > 0)


def _blob(rng, n, centre, sxy=0.05, sth=0.02):
    p = np.empty((n, 3))
    p[:, 0] = centre[0] + rng.normal(0, sxy, n)
    p[:, 1] = centre[1] + rng.normal(0, sxy, n)
    p[:, 2] = centre[2] + rng.normal(0, sth, n)
    return p


@pytest.mark.parametrize("spread_bins", [1, 40, 400])
def test_kld_resample_size_follows_the_occupied_bins(spread_bins):
    rng = np.random.default_rng(4)
    cfg = KLDConfig(n_min=50, n_max=20000)
    # a planted posterior: uniform weights over particles placed in `spread_bins` distinct bins (bin centres)
    cells = np.arange(spread_bins)
    poses = np.column_stack([(cells % 20) * 0.5 + 0.25, (cells // 20) * 0.5 + 0.25, np.zeros(spread_bins)])
    poses = np.repeat(poses, 50, axis=0)
    w = np.full(poses.shape[0], 1.0 / poses.shape[0])
    idx = kld_resample_indexes(w, poses, rng, cfg)
    k = np.unique(pose_bins(poses[idx], cfg.bin_xy, cfg.bin_theta), axis=0).shape[0]
    n = idx.size
    assert n == kld_sample_count(k, cfg.epsilon, cfg.z, cfg.n_min, cfg.n_max) or n == cfg.n_max
    if spread_bins == 1:
        assert n == cfg.n_max  # k = 1 never meets the bound: AMCL draws max_particles
    else:
        # all bins are hit long before the bound, so n is the bound of the planted k
        assert k == spread_bins
        assert n == kld_sample_count(spread_bins, cfg.epsilon, cfg.z, cfg.n_min, cfg.n_max)


def test_kld_resample_is_weighted_and_reproducible():
    rng = np.random.default_rng(0)
    poses = np.vstack([_blob(rng, 500, (0, 0, 0)), _blob(rng, 500, (10, 0, 0))])
    w = np.r_[np.full(500, 0.9 / 500), np.full(500, 0.1 / 500)]
    cfg = KLDConfig(n_min=100, n_max=5000)
    a = kld_resample_indexes(w, poses, np.random.default_rng(7), cfg)
    b = kld_resample_indexes(w, poses, np.random.default_rng(7), cfg)
    assert np.array_equal(a, b)
    frac = np.mean(a < 500)
    assert abs(frac - 0.9) < 3 * math.sqrt(0.09 / a.size) + 1e-3


def test_heaviest_cluster_on_a_planted_bimodal_set():
    rng = np.random.default_rng(1)
    a = _blob(rng, 400, (2.0, 3.0, 0.5))
    b = _blob(rng, 600, (8.0, -1.0, -2.0))
    poses = np.vstack([a, b])
    w = np.r_[np.full(400, 0.7 / 400), np.full(600, 0.3 / 600)]  # fewer particles but more weight in a
    cl = particle_clusters(poses, w)
    from dyngrid.pf.kld import heaviest_cluster

    assert heaviest_cluster(poses, w).count == 400  # the library's kernel picks the same mode
    assert len(cl) == 2
    assert cl[0].count == 400 and abs(cl[0].weight - 0.7) < 1e-9
    np.testing.assert_allclose(cl[0].mean[:2], a[:, :2].mean(axis=0), atol=1e-9)
    assert abs(cl[0].mean[2] - math.atan2(np.sin(a[:, 2]).sum(), np.cos(a[:, 2]).sum())) < 1e-9
    # the overall mean lies between the modes, far from both
    m = (w[:, None] * poses[:, :2]).sum(axis=0)
    assert np.hypot(*(m - cl[0].mean[:2])) > 1.5


def test_cluster_joins_across_the_heading_wrap():
    rng = np.random.default_rng(2)
    p = _blob(rng, 300, (1.0, 1.0, math.pi), sth=0.05)
    p[:, 2] = np.pi - np.mod(np.pi - p[:, 2], 2 * np.pi)  # headings on both sides of ±π
    assert (p[:, 2] > 0).any() and (p[:, 2] < 0).any()
    cl = particle_clusters(p, np.full(300, 1 / 300))
    assert len(cl) == 1 and abs(abs(cl[0].mean[2]) - math.pi) < 0.02


def test_kld_config_is_checked():
    with pytest.raises(OptionError, match="min_particles"):
        KLDConfig(n_min=10, n_max=5)
    with pytest.raises(OptionError, match="pf_err"):
        KLDConfig(epsilon=0.0)


@pytest.mark.parametrize("seed", range(6))
def test_heaviest_cluster_kernel_matches_the_cluster_list(seed):
    from dyngrid.pf.kld import heaviest_cluster

    rng = np.random.default_rng(seed)
    k = int(rng.integers(1, 6))
    parts = [_blob(rng, int(rng.integers(20, 300)), (rng.uniform(-20, 20), rng.uniform(-20, 20),
                                                     rng.uniform(-3.2, 3.2)), sxy=rng.uniform(0.05, 0.8),
                   sth=rng.uniform(0.01, 0.5)) for _ in range(k)]
    poses = np.vstack(parts)
    poses[:, 2] = np.pi - np.mod(np.pi - poses[:, 2], 2 * np.pi)
    w = rng.random(poses.shape[0]) ** 3
    w /= w.sum()
    ref = particle_clusters(poses, w)[0]
    got = heaviest_cluster(poses, w)
    assert got.count == ref.count and abs(got.weight - ref.weight) < 1e-12
    np.testing.assert_allclose(got.mean, ref.mean, atol=1e-9)
    np.testing.assert_allclose(got.cov, ref.cov, atol=1e-9)
