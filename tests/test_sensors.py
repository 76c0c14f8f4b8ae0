"""Sensor models against the plain-numpy oracles of ``naive_sensors.py`` (tolerance 1e-9) and planted truth."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.integrate import quad

from dyngrid.errors import InputError, OptionError
from dyngrid.grid import GridMap
from dyngrid.grid.raycast import RayCaster
from dyngrid.sensors.beam import BeamModel, BeamModelConfig, beam_logp, subsample_beams
from dyngrid.sensors.likelihood_field import LikelihoodFieldConfig, LikelihoodFieldModel
from dyngrid.sensors.robust import bz_log_likelihood, bz_logp

from naive_sensors import naive_beam_loglik, naive_bz, naive_likelihood_field, naive_mixture_p

ATOL = 1e-9


def room_map(rng=None) -> GridMap:
    """6 m × 5 m room at 0.1 m with walls, a box and some clutter."""
    occ = np.zeros((50, 60), bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    occ[20:28, 30:36] = True
    occ[10, 10:20] = True
    if rng is not None:
        occ |= rng.random(occ.shape) < 0.01
    return GridMap(occ.astype(np.float32), 0.1, (-1.0, 2.0, 0.0))


# ----------------------------------------------------------------------------------------------- BZ
@settings(max_examples=200, deadline=None)
@given(st.floats(-20, 20), st.floats(0.02, 2.0), st.floats(0.1, 3.0))
def test_bz_kernel_matches_formula(d, sigma, d_c):
    assume(d_c ** 2 / sigma ** 2 < 600)  # where the direct formula itself does not underflow to log(0)
    ref = naive_bz(d, sigma, d_c)
    got = bz_logp(d, 1.0 / sigma ** 2, d_c ** 2 / sigma ** 2)
    assert abs(got - ref) <= ATOL
    assert abs(bz_log_likelihood(d, sigma, d_c) - ref) <= ATOL


def test_bz_shape_and_stability():
    sigma, d_c = 0.2, 1.0
    c = d_c ** 2 / sigma ** 2
    # peak log 2 at d = 0 (the two terms exp(0) and ε ≈ 0 ... plus ε), the floor −c far out, crossover at d_c
    assert bz_logp(0.0, 1 / sigma ** 2, c) == pytest.approx(math.log(1 + math.exp(-c)), abs=1e-15)
    assert bz_logp(1e6, 1 / sigma ** 2, c) == pytest.approx(-c, abs=1e-12)
    assert bz_logp(d_c, 1 / sigma ** 2, c) == pytest.approx(-c + math.log(2.0), abs=1e-12)
    # a tiny sigma: the naive exp() underflows to log(0 + ε) — the kernel gives the same floor, finite
    tiny = 1e-3
    assert np.isfinite(bz_logp(0.5, 1 / tiny ** 2, 1 / tiny ** 2))
    # monotone in |d|
    ds = np.linspace(0, 5, 200)
    vals = [bz_logp(d, 1 / sigma ** 2, c) for d in ds]
    assert np.all(np.diff(vals) <= 1e-15)


# ------------------------------------------------------------------------------------------ mixture
MIX = BeamModelConfig(robust="mixture", z_hit=0.7, z_short=0.1, z_max=0.05, z_rand=0.15, sigma_hit=0.3,
                      lambda_short=0.5)


def _prm(cfg, max_range):
    m = GridMap(np.zeros((2, 2), np.float32), 1.0)
    return BeamModel(cfg, RayCaster(m, max_range=max_range)).params


def test_mixture_kernel_matches_book():
    zmax = 8.0
    prm = _prm(MIX, zmax)
    for zhat in [0.0, 0.05, 1.0, 3.3, 7.9, 8.0]:
        for z in [0.0, 0.01, 0.5, 1.0, 3.3, 6.0, 7.99, 8.0]:
            ref = math.log(naive_mixture_p(z, zhat, MIX, zmax))
            assert abs(beam_logp(z, zhat, prm) - ref) <= ATOL, (z, zhat)


@pytest.mark.parametrize("zhat", [0.4, 2.0, 7.5, 8.0])
def test_mixture_is_normalised(zhat):
    """∫₀^zmax of the continuous part = z_hit + z_short + z_rand; the point mass at zmax carries z_max."""
    zmax = 8.0
    prm = _prm(MIX, zmax)
    f = lambda z: math.exp(beam_logp(z, zhat, prm))  # noqa: E731
    pts = [zhat] if 0 < zhat < zmax else None
    area, _ = quad(f, 0.0, zmax - 1e-12, points=pts, limit=200, epsabs=1e-11)
    assert area == pytest.approx(MIX.z_hit + MIX.z_short + MIX.z_rand, abs=1e-6)
    pmax = math.exp(beam_logp(zmax, zhat, prm))
    assert pmax >= MIX.z_max


# -------------------------------------------------------------------------------------- full models
CONFIGS = [
    BeamModelConfig(),
    BeamModelConfig(sigma_hit=0.5, d_c=0.7, max_beams=7),
    BeamModelConfig(max_range_policy="skip"),
    MIX,
    BeamModelConfig(robust="mixture", max_range_policy="skip", max_beams=5),
]


@pytest.mark.parametrize("cfg", CONFIGS, ids=lambda c: f"{c.robust}-{c.max_range_policy}-{c.max_beams}")
def test_beam_model_matches_oracle(cfg):
    rng = np.random.default_rng(1)
    m = room_map(rng)
    rc = RayCaster(m, max_range=4.0)
    model = BeamModel(cfg, rc)
    xmin, xmax, ymin, ymax = m.extent
    poses = np.column_stack([rng.uniform(xmin, xmax, 30), rng.uniform(ymin, ymax, 30),
                             rng.uniform(-math.pi, math.pi, 30)])
    angles = np.linspace(-math.pi / 2, math.pi / 2, 19)
    ranges = rng.uniform(0.0, 5.0, 19)
    ranges[[2, 9]] = 4.0  # max readings, one above max range
    ranges[3] = 6.5
    mask = rng.random(19) < 0.8
    occ = m.occupied_mask(0.6)
    for bm in (None, mask):
        got = model.log_likelihood(poses, ranges, angles, beam_mask=bm)
        ref = naive_beam_loglik(occ, m.origin, m.resolution, 4.0, poses, ranges, angles, cfg, bm)
        np.testing.assert_allclose(got, ref, atol=ATOL, rtol=0)
        # two-step path: expected ranges, then log-likelihood with the same selection
        two = model.log_likelihood_from_expected(model.expected_ranges(poses, angles), ranges, beam_mask=bm)
        np.testing.assert_allclose(two, got, atol=ATOL, rtol=0)


def test_bz_floor_distance_is_where_the_floor_is_exact():
    """Beyond ``bz_floor_distance`` bz_logp returns exactly −c; well inside it, it does not."""
    from dyngrid.sensors.robust import bz_floor_distance

    for sigma, d_c in ((0.2, 1.0), (0.05, 0.3), (1.0, 2.0)):
        inv_s2, c = 1.0 / sigma ** 2, (d_c / sigma) ** 2
        cut = bz_floor_distance(inv_s2, c)
        assert cut == pytest.approx(sigma * math.sqrt(c + 40.0), rel=2e-6)
        for d in (cut, -cut, cut * 1.5, 1e3, -1e3):
            assert bz_logp(d, inv_s2, c) == -c
        assert bz_logp(sigma * math.sqrt(c + 30.0), inv_s2, c) != -c  # exp(-30) is above the ulp of c


def test_fused_bz_stops_rays_at_the_floor_with_identical_weights():
    """The fused BZ kernel stops each ray at z + bz_floor_distance; in an open room with short readings (every
    ray would run far beyond) the weights are bit-identical to BZ of the full expected ranges, and equal the
    naive oracle."""
    rng = np.random.default_rng(5)
    m = room_map(rng)
    rc = RayCaster(m, max_range=12.0)
    model = BeamModel(BeamModelConfig(robust="bz", sigma_hit=0.1, d_c=0.3), rc)
    xmin, xmax, ymin, ymax = m.extent
    n = 200
    poses = np.column_stack([rng.uniform(xmin, xmax, n), rng.uniform(ymin, ymax, n), rng.uniform(-3, 3, n)])
    angles = np.linspace(-math.pi, math.pi, 37)[:-1]
    ranges = rng.uniform(0.05, 1.0, angles.size)
    ranges[::9] = 12.0
    got = model.log_likelihood(poses, ranges, angles)
    expected = model.expected_ranges(poses, angles)
    assert (expected > ranges + 1.0).mean() > 0.3  # most rays would have run on
    two = model.log_likelihood_from_expected(expected, ranges)
    assert np.array_equal(got, two)
    cfg = model.config
    ref = naive_beam_loglik(m.occupied_mask(0.6), m.origin, m.resolution, 12.0, poses, ranges, angles, cfg, None)
    np.testing.assert_allclose(got, ref, atol=ATOL, rtol=0)


@pytest.mark.parametrize("policy", ["skip", "compare"])
def test_likelihood_field_matches_oracle(policy):
    rng = np.random.default_rng(2)
    m = room_map(rng)
    rc = RayCaster(m, max_range=4.0)
    cfg = LikelihoodFieldConfig(z_hit=0.8, z_rand=0.2, z_max=0.1, sigma_hit=0.15, max_dist=1.0,
                                max_range_policy=policy, max_beams=11)
    model = LikelihoodFieldModel(cfg, rc)
    xmin, xmax, ymin, ymax = m.extent
    poses = np.column_stack([rng.uniform(xmin - 1, xmax + 1, 25), rng.uniform(ymin - 1, ymax + 1, 25),
                             rng.uniform(-math.pi, math.pi, 25)])
    angles = np.linspace(-math.pi, math.pi, 36, endpoint=False)
    ranges = rng.uniform(0.0, 4.5, 36)
    mask = rng.random(36) < 0.7
    occ = m.occupied_mask(0.6)
    for bm in (None, mask):
        got = model.log_likelihood(poses, ranges, angles, beam_mask=bm)
        ref = naive_likelihood_field(occ, m.origin, 0.1, 4.0, poses, ranges, angles, cfg, bm)
        np.testing.assert_allclose(got, ref, atol=ATOL, rtol=0)


def _simulate(rc, pose, angles, rng, sigma=0.03, outliers=0.1):
    z = rc.cast(pose[None], angles)[0]
    z = z + rng.normal(0, sigma, z.size)
    k = rng.random(z.size) < outliers  # unmodelled people: short readings
    z[k] = z[k] * rng.uniform(0.2, 0.9, k.sum())
    return np.clip(z, 0.0, rc.max_range)


@pytest.mark.parametrize("which", ["bz", "mixture", "field"])
def test_planted_pose_scores_best(which):
    """Over 20 seeded scans, the true pose beats every pose of a ±0.3 m / ±0.2 rad grid around it."""
    m = room_map()
    rc = RayCaster(m, max_range=5.0)
    if which == "field":
        model = LikelihoodFieldModel(LikelihoodFieldConfig(), rc)
    else:
        model = BeamModel(BeamModelConfig(robust=which, max_beams=60), rc)
    angles = np.linspace(-math.pi / 2, math.pi / 2, 181)
    offs = np.array([(dx, dy, dt) for dx in (-0.3, 0, 0.3) for dy in (-0.3, 0, 0.3) for dt in (-0.2, 0, 0.2)])
    wins = 0
    for seed in range(20):
        rng = np.random.default_rng(seed)
        true = np.array([rng.uniform(0.2, 1.5), rng.uniform(3.0, 5.5), rng.uniform(-math.pi, math.pi)])
        z = _simulate(rc, true, angles, rng)
        ll = model.log_likelihood(true + offs, z, angles)
        wins += int(np.argmax(ll) == 13)  # offs[13] = (0, 0, 0)
    assert wins >= 19


# ------------------------------------------------------------------------------------------- inputs
def test_subsample_beams():
    np.testing.assert_array_equal(subsample_beams(5, None), np.arange(5))
    np.testing.assert_array_equal(subsample_beams(5, 10), np.arange(5))
    idx = subsample_beams(181, 30)
    assert idx.size == 30 and idx[0] == 0 and idx[-1] == 180 and (np.diff(idx) > 0).all()
    assert np.ptp(np.diff(idx)) <= 1  # evenly spaced
    assert subsample_beams(10, 1).tolist() == [5]
    with pytest.raises(OptionError):
        subsample_beams(10, 0)


def test_bad_ranges_raise_input_error():
    m = room_map()
    rc = RayCaster(m, max_range=4.0)
    angles = np.linspace(-1, 1, 5)
    poses = np.array([[1.0, 4.0, 0.0]])
    for model in (BeamModel(BeamModelConfig(), rc), LikelihoodFieldModel(LikelihoodFieldConfig(), rc)):
        for bad, val in ((2, np.nan), (0, -0.1), (4, np.inf)):
            z = np.ones(5)
            z[bad] = val
            with pytest.raises(InputError, match=rf"ranges\[{bad}\]"):
                model.log_likelihood(poses, z, angles)
        with pytest.raises(InputError, match="ranges"):
            model.log_likelihood(poses, np.ones(4), angles)
        with pytest.raises(InputError, match="beam_mask"):
            model.log_likelihood(poses, np.ones(5), angles, beam_mask=np.ones(5))
        with pytest.raises(InputError, match="laser_poses"):
            model.log_likelihood([[np.nan, 0, 0]], np.ones(5), angles)
    bm = BeamModel(BeamModelConfig(), rc)
    with pytest.raises(InputError, match="expected"):
        bm.log_likelihood_from_expected(np.full((2, 5), np.nan), np.ones(5))


def test_bad_options():
    with pytest.raises(OptionError):
        BeamModelConfig(robust="huber")
    with pytest.raises(OptionError):
        BeamModelConfig(max_range_policy="ignore")
    with pytest.raises(OptionError):
        BeamModelConfig(sigma_hit=0.0)
    with pytest.raises(OptionError):
        BeamModelConfig(z_hit=-1.0)
    with pytest.raises(OptionError):
        BeamModelConfig(max_beams=0)
    with pytest.raises(OptionError):
        LikelihoodFieldConfig(max_dist=0.0)


def test_all_beams_masked_gives_zero():
    m = room_map()
    model = BeamModel(BeamModelConfig(), RayCaster(m, max_range=4.0))
    out = model.log_likelihood(np.zeros((3, 3)), np.ones(4), np.zeros(4), beam_mask=np.zeros(4, bool))
    np.testing.assert_array_equal(out, 0.0)
