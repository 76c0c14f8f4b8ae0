"""RBPF-HMM: local-map hash tables against a dict, overlay ray casting against the exact caster on the
materialised per-particle map, the HMM correction of the map update, and a planted-change tracking run."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from dyngrid.errors import InputError, OptionError
from hypothesis import given, settings, strategies as st

from dyngrid.grid.gridmap import GridMap
from dyngrid.grid.raycast import RayCaster
from dyngrid.pf.mcl import MCLConfig
from dyngrid.rbpf.filter import RBPFConfig, RBPFHMM, SharedBelief
from dyngrid.rbpf.localmap import PQ_SCALE, LocalMaps, lm_compact, lm_delete, lm_put, lm_slot


# ------------------------------------------------------------------------------------- hash tables
@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.booleans(), st.integers(0, 300), st.floats(0, 1)), max_size=80))
def test_local_map_matches_dict(ops):
    lm = LocalMaps(2, 64)
    ref = {}
    for step, (put, k, p) in enumerate(ops):
        if put and (k in ref or len(ref) < 48):
            assert lm_put(lm.keys, lm.pq, lm.tq, 1, k, p, step) >= 0
            ref[k] = (math.floor(p * PQ_SCALE + 0.5) / PQ_SCALE, step)
        elif not put:
            lm_delete(lm.keys, 1, k)
            ref.pop(k, None)
    for k in range(301):
        got = lm.lookup(1, k)
        if k in ref:
            assert got is not None and abs(got[0] - ref[k][0]) < 1e-9 and got[1] == ref[k][1]
        else:
            assert got is None
    assert lm.counts()[0] == 0 and lm.counts()[1] == len(ref)


def test_compact_drops_expired_then_oldest():
    lm = LocalMaps(1, 32)
    times = np.zeros(65536)
    for step in range(20):
        times[step] = 10.0 * step
        lm_put(lm.keys, lm.pq, lm.tq, 0, step, 0.5, step)
    horizon = np.full(100, 1e9)
    horizon[3] = 5.0  # cell 3 expired long ago
    sk, sp, stt = np.empty(32, np.int32), np.empty(32, np.uint16), np.empty(32, np.uint16)
    n = lm_compact(lm.keys, lm.pq, lm.tq, 0, 19, times, horizon, 10, (sk, sp, stt))
    assert n == 10
    kept = sorted(k for k in range(20) if lm_slot(lm.keys, 0, k) >= 0)
    assert kept == list(range(10, 20))  # the ten newest; cell 3 was expired anyway


# ------------------------------------------------------------------------------------ the world
def _world(seed=0, H=120, W=160):
    rng = np.random.default_rng(seed)
    prob = np.zeros((H, W), np.float32)
    prob[:2, :] = prob[-2:, :] = prob[:, :2] = prob[:, -2:] = 1.0
    for _ in range(12):
        y, x = rng.integers(5, H - 10), rng.integers(5, W - 10)
        prob[y:y + rng.integers(2, 6), x:x + rng.integers(2, 6)] = 1.0
    qe = np.zeros((H, W))
    qx = np.zeros((H, W))
    qe[30:90, 40:120] = 2e-4
    qx[30:90, 40:120] = 3e-4
    return GridMap(prob, 0.1, (-1.0, 2.0, 0.0)), qe, qx


def _filter(n=50, seed=1, beams=37, **kw):
    g, qe, qx = _world()
    kw.setdefault("prior", "map")  # the test world's dynamic block is floor with π = 0.4: start from the map
    kw.setdefault("weight_beams", 180)  # the beams these tests weigh (every beam of up to 180)
    cfg = RBPFConfig(**kw)
    sh = SharedBelief(g, qe, qx, config=cfg)
    ang = np.linspace(-math.pi / 2, math.pi / 2, beams)
    f = RBPFHMM(sh, ang, 12.0, config=MCLConfig(particles=n), rbpf=cfg, rng=np.random.default_rng(seed))
    return f, g


def _materialise(f, i):
    sh = f.shared
    occ = sh.static_occ.copy().ravel()
    occ[sh.cell_index] = f.particle_belief(i) > f.rbpf.occ_thresh
    return occ.reshape(sh.shape)


def test_overlay_cast_equals_exact_caster_on_materialised_map():
    f, g = _filter(n=40)
    rng = np.random.default_rng(5)
    f.init_gaussian([7.0, 8.0, 0.3], np.diag([4.0, 4.0, 3.0]))
    f.now = 100.0
    f.times[0] = 95.0
    f._shared_now = f.shared.shared_at(100.0)
    # plant random local-map entries: some cells occupied for some particles only
    for i in range(40):
        for k in rng.choice(f.shared.num_dynamic, 300, replace=False):
            lm_put(f.maps.keys, f.maps.pq, f.maps.tq, i, int(k), float(rng.random()), 0)
    f._refresh()  # stop cells and touched flags from the planted local maps
    got = f.expected_ranges()
    lp = f.laser_poses()
    for i in range(40):
        occ = _materialise(f, i)
        rc = RayCaster(g.with_prob(occ.astype(np.float32)), threshold=0.5, max_range=12.0, method="exact")
        ref = rc.cast(lp[i:i + 1], f.angles)[0]
        np.testing.assert_allclose(got[i], ref, atol=1e-9)


def test_map_update_applies_hit_and_miss_correction():
    """A beam along +x through the dynamic block: cells the particle believed occupied on its way (a car
    that left) get a miss, the cell behind the end point a hit; free cells on the way are not stored."""
    f, g = _filter(n=1, store_eps=0.0)
    pose = np.array([2.0, 8.0, 0.0])  # laser looking along +x through the dynamic block x in [3, 11)
    f.init_gaussian(pose, 1e-12 * np.eye(3))
    f.particles[:] = pose
    f._set_time(50.0)
    sh = f.shared
    W = sh.shape[1]
    iy = int((8.0 - 2.0) / 0.1)

    def did(ix):
        return int(np.searchsorted(sh.cell_index, iy * W + ix))

    car = [did(ix) for ix in (45, 46, 47)]  # x = 3.5 .. 3.8 m: believed occupied by this particle
    for k in car:
        lm_put(f.maps.keys, f.maps.pq, f.maps.tq, 0, k, 0.9, 0)
    f._refresh()
    z = np.full(f.angles.size, 12.0)
    mid = f.angles.size // 2  # bearing 0
    z[mid] = 5.02  # end point + half a cell (5.07 m) in cell ix = (2 + 5.07 + 1)/0.1 -> 80
    f.upd_beam[:] = False
    f.upd_beam[mid] = True
    f.integrate(z)
    h_o, h_f = f.rbpf.h_o, f.rbpf.h_f
    hit_ix = int((2.0 + 5.07 + 1.0) / 0.1)
    p = sh.shared_at(50.0)[did(hit_ix)]
    expect_hit = p * h_o / (p * h_o + (1 - p) * h_f)
    assert f.maps.lookup(0, did(hit_ix))[0] == pytest.approx(expect_hit, abs=2e-5)
    q = 0.9
    expect_miss = q * (1 - h_o) / (q * (1 - h_o) + (1 - q) * (1 - h_f))
    for k in car:
        assert f.maps.lookup(0, k)[0] == pytest.approx(expect_miss, abs=5e-5)  # 1/65535 quantisation
    assert f.maps.lookup(0, did(60)) is None  # a free cell on the way: nothing stored
    assert f.maps.counts()[0] == 4


def test_entries_expire_after_mixing_time():
    f, _ = _filter(n=1, store_eps=0.0)
    f.init_gaussian([2.0, 8.0, 0.0], 1e-12 * np.eye(3))
    f.particles[:] = [2.0, 8.0, 0.0]
    ranges = np.full(f.angles.size, 5.05)
    f.update(np.zeros(3), ranges, t=0.0)
    assert f.maps.counts()[0] > 0
    tau = float(f.shared.horizon.min())  # rate 5e-4/s, eps 0.01: ~9210 s
    from dyngrid.rbpf.kernels import expire_maps
    f.step = 1
    f.times[1] = tau * 1.01
    cnt = np.zeros(1, np.int64)
    expire_maps(f._maps(), f._belief(), 1000, cnt)
    assert cnt[0] == 0


def test_shared_belief_grid_mismatch_is_an_error():
    g, qe, qx = _world()
    from dyngrid.errors import InputError
    with pytest.raises(InputError, match="shape"):
        SharedBelief(g, qe[:-1], qx[:-1], source="dyn.npz")


# --------------------------------------------------------------------------------- planted change
def _scan(true_map, pose, angles, max_range=12.0):
    rc = RayCaster(true_map, threshold=0.5, max_range=max_range, method="dda")
    return rc.cast(np.asarray(pose, float)[None, :], angles)[0]


@pytest.mark.parametrize("weight,tol", [("bz", 0.15), ("exact", 0.15), ("joint", 0.15)])
def test_rbpf_learns_a_planted_car_and_keeps_tracking(weight, tol):
    """A 2 m × 4 m box appears in the dynamic block that the prior map shows empty; RBPF-HMM must keep
    tracking and its current map must show the box's visible side as occupied."""
    f, g = _filter(n=200, seed=3, beams=181, weight=weight)
    truth = g.prob.copy()
    truth[60:80, 70:110] = 1.0  # the planted car: y in [8, 10), x in [6, 10)
    true_map = g.with_prob(truth)
    f.init_gaussian([2.0, 6.5, 0.0], np.diag([0.05, 0.05, 0.01]))
    rng = np.random.default_rng(11)
    pose = np.array([2.0, 6.5, 0.0])  # drives along the car's lower side (y = 8), 1.5 m from it
    odom = np.zeros(3)
    errs = []
    for k in range(40):
        pose = pose + [0.15, 0.0, 0.0]
        odom = odom + [0.15 * 1.02, 0.0, 0.0]  # 2 % odometry scale error
        z = _scan(true_map, pose, f.angles) + rng.normal(0, 0.02, f.angles.size)
        f.update(odom, np.clip(z, 0, 12.0), t=10.0 + k)
        errs.append(math.hypot(*(f.mean[:2] - pose[:2])))
    assert max(errs[5:]) < tol
    m = f.current_map("mean")
    # the car's lower side (row 60), seen from below, must now read occupied in the dynamic block
    side = m.prob[60, 72:108]
    assert np.mean(side > 0.6) >= 0.8, side
    stats = f.local_map_stats()
    assert 0 < stats["local_map_cells_mean"] <= f.maps.capacity
    # the map memory keeps what was seen after the local maps forget it
    f._fold_memory()
    f.maps.keys[:] = -1
    f._refresh()
    assert np.mean(f.current_map("mean").prob[60, 72:108] > 0.6) >= 0.8
    assert np.mean(f.current_map("best").prob[60, 72:108] > 0.6) < 0.2  # no local map holds it now


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 40), st.integers(1, 40), st.floats(0.0, 0.5), st.integers(0, 10_000))
def test_squared_distance_matches_scipy(h, w, density, seed):
    from scipy.ndimage import distance_transform_edt

    from dyngrid.rbpf.kernels import squared_distance
    mask = np.random.default_rng(seed).random((h, w)) < density
    g = np.empty((h, w), np.int64)
    d2 = np.empty((h, w))
    squared_distance(mask, g, d2)
    if mask.any():
        np.testing.assert_allclose(d2, distance_transform_edt(~mask) ** 2, atol=1e-9)
    else:
        assert np.all(d2 >= 1e12)


def test_map_update_waits_for_concentration_when_asked():
    wide, narrow = np.diag([4.0, 4.0, 1.0]), np.diag([0.01, 0.01, 0.001])
    ranges = np.full(37, 5.05)
    for cov, expect_entries in ((wide, False), (narrow, True)):
        f, _ = _filter(n=100, map_update="concentrated", store_eps=0.0)
        f.init_gaussian([2.0, 8.0, 0.0], cov)
        f.update(np.zeros(3), ranges, t=0.0)
        assert (f.maps.counts().sum() > 0) == expect_entries
    f, _ = _filter(n=100, store_eps=0.0)  # the paper's default: always
    f.init_gaussian([2.0, 8.0, 0.0], wide)
    f.update(np.zeros(3), ranges, t=0.0)
    assert f.maps.counts().sum() > 0


# ------------------------------------------------------------------------------ the marginal weight
def _certain_filter(n, angles, **kw):
    """A filter on the test world whose shared belief is exactly the prior map's 0 / 1 (no clipping)."""
    g, qe, qx = _world()
    kw.setdefault("weight_beams", 180)
    cfg = RBPFConfig(prior="map", prior_clip=0.0, **kw)
    sh = SharedBelief(g, qe, qx, config=cfg)
    f = RBPFHMM(sh, np.asarray(angles, float), 12.0, config=MCLConfig(particles=n), rbpf=cfg,
                rng=np.random.default_rng(2))
    f._set_time(100.0)  # t_ref = now: the shared belief is the prior itself
    return f, g


@pytest.mark.parametrize("weight", ["marginal", "objects", "joint"])
def test_marginal_weight_equals_bz_where_beliefs_are_certain(weight):
    """Beliefs 0 / 1 only: the first return is certain, so the marginal weight (cells independent or runs as
    objects) is the BZ weight."""
    f, g = _certain_filter(40, np.linspace(-math.pi / 2, math.pi / 2, 61), weight=weight)
    rng = np.random.default_rng(4)
    f.init_gaussian([7.0, 8.0, 0.3], np.diag([4.0, 4.0, 3.0]))
    for i in range(40):
        for k in rng.choice(f.shared.num_dynamic, 300, replace=False):
            lm_put(f.maps.keys, f.maps.pq, f.maps.tq, i, int(k), float(rng.integers(0, 2)), f.step)
    f._refresh()
    lp = f.laser_poses()
    z = np.clip(f.expected_ranges()[7] + rng.normal(0, 0.3, f.angles.size), 0.05, 12.0)
    z[::9] = 12.0  # some max-range readings
    got = f._weigh(lp, z, f.angles, f.weights)
    ref = f._step(lp, z, True, False)  # the BZ path of the same filter
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9)


def test_marginal_weight_equals_enumeration_over_uncertain_cells():
    """Three uncertain cells on a beam: the weight is log Σ over their 2³ states of P(state)·BZ(z − ẑ(state)),
    ẑ from the exact grid caster on the materialised map (the oracle)."""
    sigma, d_c = 0.2, 1.0
    f, g = _certain_filter(1, [0.0], weight="marginal", sigma=sigma, d_c=d_c)
    sh = f.shared
    W = sh.shape[1]
    iy = int((8.0 - 2.0) / 0.1)
    cells = [(50, 0.3), (55, 0.6), (62, 0.85)]  # x = 4.0, 4.5, 5.2 m along the beam y = 8 m

    def did(ix):
        return int(np.searchsorted(sh.cell_index, iy * W + ix))

    for ix, p in cells:
        lm_put(f.maps.keys, f.maps.pq, f.maps.tq, 0, did(ix), p, f.step)
    f._refresh()
    got_p = np.array([f.maps.lookup(0, did(ix))[0] for ix, _ in cells])  # quantised beliefs
    base = _materialise(f, 0)
    for ix, _ in cells:
        base[iy, ix] = False
    rng = np.random.default_rng(8)
    for trial in range(25):
        pose = np.array([rng.uniform(1.0, 3.5), 8.0 + rng.uniform(-0.04, 0.04), rng.uniform(-0.01, 0.01)])
        z = np.array([rng.choice([rng.uniform(2.0, 6.0), 12.0])])
        lik = 0.0
        for state in range(8):
            occ = base.copy()
            prob = 1.0
            for j, (ix, _) in enumerate(cells):
                on = bool(state >> j & 1)
                occ[iy, ix] = on
                prob *= got_p[j] if on else 1.0 - got_p[j]
            rc = RayCaster(g.with_prob(occ.astype(np.float32)), threshold=0.5, max_range=12.0, method="exact")
            zhat = rc.cast(pose[None], f.angles)[0, 0]
            lik += prob * math.exp(-((z[0] - zhat) / sigma) ** 2)
        ref = math.log(lik + math.exp(-(d_c / sigma) ** 2))
        f.particles[0] = pose
        got = f._weigh(f.laser_poses(), z, f.angles, f.weights)[0]
        assert got == pytest.approx(ref, abs=1e-9), (trial, pose, z)


def test_objects_weight_equals_enumeration_over_comonotone_runs():
    """Dynamic cells: a run of five adjacent cells on the beam (one object) and one cell 0.7 m beyond it.  The
    "objects" weight is log(E[BZ(z − ẑ)] + ε) with the run's cells occupied where their belief exceeds one
    uniform u (comonotone) and the lone cell independent: enumerated over the u-intervals × its 2 states, ẑ
    from the exact grid caster on each materialised map (the oracle).  The independent-cell weight differs."""
    sigma, d_c = 0.2, 1.0
    g, _, _ = _world()
    H, W = g.shape
    iy = int((8.0 - 2.0) / 0.1)
    run = [(50, 0.3), (51, 0.5), (52, 0.5), (53, 0.4), (54, 0.2)]  # x = 4.0 … 4.4 m on the row y = 8 m
    lone = (61, 0.85)
    dynamic = np.zeros((H, W), bool)
    prior = np.array(g.prob, np.float32)
    prior[iy, 20:150] = 0.0  # no static obstacle on the beam's row before max range
    for ix, _ in run + [lone]:
        dynamic[iy, ix] = True
        prior[iy, ix] = 0.0
    qe = np.where(dynamic, 2e-4, 0.0)
    qx = np.where(dynamic, 3e-4, 0.0)
    gm = g.with_prob(prior)
    out = {}
    for weight in ("objects", "marginal"):
        cfg = RBPFConfig(prior="map", prior_clip=0.0, weight=weight, sigma=sigma, d_c=d_c)
        sh = SharedBelief(gm, qe, qx, config=cfg, dynamic=dynamic)
        f = RBPFHMM(sh, np.array([0.0]), 12.0, config=MCLConfig(particles=1), rbpf=cfg,
                    rng=np.random.default_rng(2))
        f._set_time(100.0)
        for ix, p in run + [lone]:
            lm_put(f.maps.keys, f.maps.pq, f.maps.tq, 0, int(np.searchsorted(sh.cell_index, iy * W + ix)), p,
                   f.step)
        f._refresh()
        out[weight] = f
    f = out["objects"]
    q = np.array([f.maps.lookup(0, int(np.searchsorted(f.shared.cell_index, iy * W + ix)))[0]
                  for ix, _ in run + [lone]])  # quantised beliefs
    q_run, q_lone = q[:-1], q[-1]
    cuts = np.unique(np.concatenate([[0.0, 1.0], q_run]))
    static = np.array(gm.prob) > 0.5
    rng = np.random.default_rng(9)
    for trial in range(20):
        pose = np.array([rng.uniform(1.0, 3.5), 8.05 + rng.uniform(-0.03, 0.03), rng.uniform(-0.002, 0.002)])
        z = np.array([rng.choice([rng.uniform(2.0, 7.0), 12.0])])
        lik = 0.0
        for a, b in zip(cuts[:-1], cuts[1:]):  # u in (a, b): run cell j occupied iff q_j > u
            u = 0.5 * (a + b)
            for on_lone in (False, True):
                occ = static.copy()
                for (ix, _), qj in zip(run, q_run):
                    occ[iy, ix] = qj > u
                occ[iy, lone[0]] = on_lone
                prob = (b - a) * (q_lone if on_lone else 1.0 - q_lone)
                rc = RayCaster(g.with_prob(occ.astype(np.float32)), threshold=0.5, max_range=12.0,
                               method="exact")
                zhat = rc.cast(pose[None], f.angles)[0, 0]
                lik += prob * math.exp(-((z[0] - zhat) / sigma) ** 2)
        ref = math.log(lik + math.exp(-(d_c / sigma) ** 2))
        for w, fw in out.items():
            fw.particles[0] = pose
        got = f._weigh(f.laser_poses(), z, f.angles, f.weights)[0]
        assert got == pytest.approx(ref, abs=1e-9), (trial, pose, z)
    # a no-return reading: the object model lets the beam through the run with 1 − max q, independent cells
    # with Π(1 − q) — here 0.5 against 0.168, times 1 − q_lone for both
    pose = np.array([2.0, 8.05, 0.0])
    z = np.array([12.0])
    eps = math.exp(-(d_c / sigma) ** 2)
    for w, expect in (("objects", (1 - q_run.max()) * (1 - q_lone)), ("marginal", np.prod(1 - q))):
        fw = out[w]
        fw.particles[0] = pose
        got = fw._weigh(fw.laser_poses(), z, fw.angles, fw.weights)[0]
        assert got == pytest.approx(math.log(expect + eps), abs=1e-9), w


def test_joint_weight_equals_enumeration_over_one_shared_u():
    """A 3 × 5-cell object (one car) that five beams cross: the "joint" weight is
    log Σ_m w_m Π_b (BZ(z_b − ẑ_b(u_m)) + ε), the object's cells occupied where their belief exceeds u_m, the
    midpoint of the m-th interval of JOINT_EDGES, ẑ from the exact grid caster on each materialised map (the
    oracle).  The per-beam object weight counts the object once per beam and differs."""
    from dyngrid.rbpf.kernels import JOINT_EDGES

    sigma, d_c = 0.2, 1.0
    g, _, _ = _world()
    H, W = g.shape
    iy = int((8.0 - 2.0) / 0.1)
    cols = range(50, 55)  # x = 4.0 … 4.4 m
    rows = range(iy - 1, iy + 2)
    dynamic = np.zeros((H, W), bool)
    prior = np.array(g.prob, np.float32)
    prior[iy - 6:iy + 7, 20:150] = 0.0  # nothing else in the beams' way before max range
    for y in rows:
        for x in cols:
            dynamic[y, x] = True
    qe = np.where(dynamic, 2e-4, 0.0)
    qx = np.where(dynamic, 3e-4, 0.0)
    gm = g.with_prob(prior)
    angles = np.array([-0.02, -0.01, 0.0, 0.01, 0.02])
    rng = np.random.default_rng(12)
    out = {}
    for weight in ("joint", "objects"):
        cfg = RBPFConfig(prior="map", prior_clip=0.0, weight=weight, sigma=sigma, d_c=d_c)
        sh = SharedBelief(gm, qe, qx, config=cfg, dynamic=dynamic)
        f = RBPFHMM(sh, angles, 12.0, config=MCLConfig(particles=1), rbpf=cfg, rng=np.random.default_rng(2))
        f._set_time(100.0)
        out[weight] = f
    assert out["joint"].shared.object_ids(5.0)[1] == 1  # the block is one object
    q_set = rng.uniform(0.05, 0.95, (len(rows), len(cols)))
    for f in out.values():
        for a, y in enumerate(rows):
            for b, x in enumerate(cols):
                lm_put(f.maps.keys, f.maps.pq, f.maps.tq, 0, int(np.searchsorted(f.shared.cell_index, y * W + x)),
                       float(q_set[a, b]), f.step)
        f._refresh()
    f = out["joint"]
    belief = f.particle_belief(0)  # quantised, moved to now
    cells = [(y, x) for y in rows for x in cols]
    q = np.array([belief[np.searchsorted(f.shared.cell_index, y * W + x)] for y, x in cells])
    static = np.array(gm.prob) > 0.5
    mids = 0.5 * (JOINT_EDGES[:-1] + JOINT_EDGES[1:])
    wts = np.diff(JOINT_EDGES)
    eps = math.exp(-(d_c / sigma) ** 2)
    differs = 0
    for trial in range(12):
        pose = np.array([rng.uniform(1.5, 3.0), 8.05 + rng.uniform(-0.03, 0.03), rng.uniform(-0.003, 0.003)])
        z = np.where(rng.random(angles.size) < 0.5, 12.0, rng.uniform(1.5, 3.0, angles.size))
        lik = 0.0
        for u, w in zip(mids, wts):
            occ = static.copy()
            for (y, x), qj in zip(cells, q):
                occ[y, x] = qj > u
            rc = RayCaster(g.with_prob(occ.astype(np.float32)), threshold=0.5, max_range=12.0, method="exact")
            zhat = rc.cast(pose[None], angles)[0]
            lik += w * np.prod(np.exp(-((z - zhat) / sigma) ** 2) + eps)
        for fw in out.values():
            fw.particles[0] = pose
        got = f._weigh(f.laser_poses(), z, f.angles, f.weights)[0]
        assert got == pytest.approx(math.log(lik), abs=1e-9), (trial, pose, z)
        per_beam = out["objects"]._weigh(out["objects"].laser_poses(), z, angles, f.weights)[0]
        differs += abs(per_beam - got) > 0.1
    assert differs >= 6


def test_object_ids_are_connected_patches_cut_into_squares():
    """object_ids: 8-connected patches of dynamic cells; a patch longer than ``size`` is cut into squares of
    that side; cells of one square of one patch share an id, different patches never do."""
    g, _, _ = _world()
    H, W = g.shape
    dynamic = np.zeros((H, W), bool)
    dynamic[20, 10:130] = True  # a 12 m row of cells
    dynamic[40, 10] = dynamic[41, 11] = True  # diagonal neighbours: one patch
    dynamic[60, 10] = dynamic[60, 12] = True  # a gap of one cell: two patches
    sh = SharedBelief(g, np.zeros((H, W)), np.zeros((H, W)), config=RBPFConfig(prior="map"), dynamic=dynamic)
    ids, n = sh.object_ids(5.0)
    lab = np.full((H, W), -1)
    lab.ravel()[sh.cell_index] = ids
    row = lab[20, 10:130]
    assert len(set(row.tolist())) == 3  # squares of 50 cells on the grid: x 10–49, 50–99, 100–129
    assert [len(set(row[a:b].tolist())) for a, b in ((0, 40), (40, 90), (90, 120))] == [1, 1, 1]
    assert lab[40, 10] == lab[41, 11] and lab[60, 10] != lab[60, 12]
    assert n == 3 + 1 + 2 and sorted(set(ids.tolist())) == list(range(n))
    assert sh.object_ids(100.0)[1] == 1 + 1 + 2  # no cut
    with pytest.raises(OptionError, match="object_size"):
        RBPFConfig(weight="joint", object_size=0.0)


@pytest.mark.parametrize("objects", [True, False])
def test_marginal_weight_two_pass_equals_cell_by_cell_trace(objects):
    """The lock-step candidate pass + the weighing pass (:func:`weigh_marginal`) give, bit for bit, the sum of
    the cell-by-cell trace :func:`_beam_marginal_ll` over the beams — with local-map entries on many cells, a
    beam count that is no multiple of four, max-range readings, particles outside the map, and beams along
    the dynamic block with more candidates than the lock-step record holds (traced again)."""
    from dyngrid.rbpf import kernels as K

    beams = 37
    f, g = _filter(n=60, beams=beams, weight="objects" if objects else "marginal")
    rng = np.random.default_rng(11)
    f._set_time(200.0)
    f.init_gaussian([6.0, 8.0, 0.0], np.diag([6.0, 6.0, 3.0]))
    f.particles[:7] = [[4.2, 6.0, 0.0], [4.2, 6.0, 0.02], [4.3, 7.5, 3.1], [0.0, 12.6, 0.0], [5.0, 6.5, 1.57],
                       [-5.0, 8.0, 0.0], [6.0, 40.0, 1.0]]
    # along the block (x 3–11 m, y 5–11 m), then across the 16 m map (past max range); the last two outside
    for i in range(f.weights.size):
        for k in rng.choice(f.shared.num_dynamic, 200, replace=False):
            lm_put(f.maps.keys, f.maps.pq, f.maps.tq, i, int(k), float(rng.uniform()), f.step)
    f._refresh()
    lp = f.laser_poses()
    z = rng.uniform(0.3, 12.0, beams)
    z[::5] = 12.0
    z[18] = 12.0  # straight ahead (particle 3: free for 14.8 m)
    got = f._weigh(lp, z, f.angles, f.weights)
    grid, bel, maps, par = f._candidate_grid(), f._belief(), f._maps(), f.params
    inv = 1.0 / f.geom[2]
    ref = np.zeros(lp.shape[0])
    for i, (x, y, th) in enumerate(lp):
        gx, gy = (x - f.geom[0]) * inv, (y - f.geom[1]) * inv
        for b in range(beams):
            c = math.cos(th) * f.cos_a[b] - math.sin(th) * f.sin_a[b]
            s = math.sin(th) * f.cos_a[b] + math.cos(th) * f.sin_a[b]
            ref[i] += K._beam_marginal_ll(grid, bel, maps, par, i, (gx, gy, c, s), z[b],
                                          (z[b] + 1.5 * f.rbpf.d_c) * inv, par.eps, objects)
    np.testing.assert_array_equal(got, ref)
    # the cases are there: beams whose record filled up, and beams that returned nothing
    stops = K.Stops(np.empty((beams, K.STOPS_MAX)), np.empty((beams, K.STOPS_MAX), np.int64),
                    np.empty(beams, np.int64), np.empty(beams, np.bool_))
    full = returned_none = 0
    cut = (z + 1.5 * f.rbpf.d_c) * inv
    for x, y, th in lp[:5]:
        K.cast_fan_stops(grid, (x - f.geom[0]) * inv, (y - f.geom[1]) * inv, math.cos(th), math.sin(th), f.cos_a,
                         f.sin_a, cut, stops)
        full += int((stops.n >= K.STOPS_MAX).sum())
        returned_none += int(stops.no_ret.sum())
    assert full > 0 and returned_none > 0


def test_static_cells_from_the_learned_grid_where_it_has_observations():
    """static_source="learned": a prior-map obstacle the grid saw free is not static, a cell the grid saw
    occupied is, and where the grid has no observations the prior map decides."""
    from types import SimpleNamespace

    g, qe, qx = _world()
    H, W = g.shape
    prior = np.array(g.prob, np.float32)
    prior[10, 10] = 1.0  # the map's obstacle, free in the grid's data
    prior[12, 12] = 0.0  # free in the map, occupied in the grid's data
    prior[14, 14] = 1.0  # the map's obstacle, never observed by the grid
    stationary = np.zeros((H, W))
    stationary[12, 12] = 0.95
    stationary[14, 14] = 0.0
    obs = np.ones((H, W), np.int64)
    obs[14, 14] = 0
    dg = SimpleNamespace(observations=obs, stationary=stationary)
    gm = g.with_prob(prior)
    for source, expect in (("map", (True, False, True)), ("learned", (False, True, True))):
        cfg = RBPFConfig(prior="map", static_source=source)
        sh = SharedBelief(gm, qe, qx, config=cfg, static_prob=cfg.static_prob(dg))
        assert (sh.static_occ[10, 10], sh.static_occ[12, 12], sh.static_occ[14, 14]) == expect, source
    with pytest.raises(OptionError, match="static_source"):
        RBPFConfig(static_source="walls")
    with pytest.raises(InputError, match="static occupancy has shape"):
        SharedBelief(gm, qe, qx, config=RBPFConfig(), static_prob=np.zeros((3, 3)))


def test_static_cells_from_the_empty_place():
    """static_source="place": the empty place's obstacles are the static cells; a cell the grid saw occupied
    through all its data (rates at the prior, so static under every rate rule) is dynamic where the place is
    free; an unobserved or free cell is neither; a missing or misshapen place map is refused."""
    from dyngrid.grid.gridmap import GridMap
    from dyngrid.hmm.dynamic_grid import DynamicGrid

    # cells: 0 wall (place and grid occupied), 1 car all day (place free, grid occupied), 2 lane,
    #        3 occupied in the grid's prior but never observed, 4 a spot that flips
    qe = np.array([[1e-5, 1e-5, 1e-7, 1e-5, 1e-3]])
    qx = np.array([[1e-7, 1e-7, 1e-5, 1e-7, 1e-3]])
    obs = np.array([[50, 50, 50, 0, 50]])
    dg = DynamicGrid(qe, qx, qe / (qe + qx), 0.1, (0.0, 0.0, 0.0), 0.0, 0.9, 0.1, obs, "em")
    place = GridMap(np.array([[1.0, 0.0, 0.0, 0.0, 0.0]], np.float32), 0.1)
    prior = GridMap(np.array([[1.0, 1.0, 0.0, 1.0, 0.5]], np.float32), 0.1)
    expect_dyn = {"map": [False, False, False, False, True], "learned": [False, False, False, False, True],
                  "place": [False, True, False, False, True]}
    expect_static = {"map": [True, True, False, True, False], "learned": [True, True, False, True, False],
                     "place": [True, False, False, False, False]}
    for source in ("map", "learned", "place"):
        for rule in ("flip", "changed"):
            cfg = RBPFConfig(prior="map", static_source=source, dynamic_rule=rule)
            dyn = cfg.dynamic_cells(dg, place)
            assert dyn[0].tolist() == expect_dyn[source], (source, rule)
            sh = SharedBelief(prior, qe, qx, config=cfg, dynamic=dyn, static_prob=cfg.static_prob(dg, place))
            assert sh.static_occ[0].tolist() == expect_static[source], (source, rule)
    cfg = RBPFConfig(static_source="place")
    with pytest.raises(OptionError, match="empty place"):
        cfg.dynamic_cells(dg)
    with pytest.raises(InputError, match="empty place has shape"):
        cfg.static_prob(dg, np.zeros((2, 5)))


def _one_particle_with_a_car(**kw):
    """One particle at (2, 8) looking along +x through the dynamic block; it believes the cell at x = 5 m
    occupied (0.9).  Returns the filter and that cell's dynamic id."""
    f, _ = _filter(n=1, store_eps=0.0, **kw)
    pose = np.array([2.0, 8.0, 0.0])
    f.init_gaussian(pose, 1e-12 * np.eye(3))
    f.particles[:] = pose
    f._set_time(50.0)
    sh = f.shared
    k = int(np.searchsorted(sh.cell_index, int((8.0 - 2.0) / 0.1) * sh.shape[1] + 60))
    lm_put(f.maps.keys, f.maps.pq, f.maps.tq, 0, k, 0.9, 0)
    f._refresh()
    return f, k


def test_max_range_reading_clears_a_car_that_left():
    """A no-return beam through cells the particle believed occupied gives them misses (algorithms.md §1)."""
    f, k = _one_particle_with_a_car()
    z = np.full(f.angles.size, 12.0)
    f.integrate(z)
    h_o, h_f = f.rbpf.h_o, f.rbpf.h_f
    assert f.maps.lookup(0, k)[0] == pytest.approx(0.9 * (1 - h_o) / (0.9 * (1 - h_o) + 0.1 * (1 - h_f)),
                                                   abs=5e-5)
    f2, k2 = _one_particle_with_a_car(max_range_misses=False)
    f2.integrate(z)
    assert f2.maps.lookup(0, k2)[0] == pytest.approx(0.9, abs=2e-5)  # untouched


def test_particles_off_the_map_get_no_weight():
    """The map prior p(x | m): a particle outside the grid cannot win, however well it 'explains' a scan of
    max-range readings."""
    f, g = _filter(n=4)
    f.init_gaussian([7.0, 8.0, 0.0], 1e-12 * np.eye(3))
    f.particles[:] = [[7.0, 8.0, 0.0], [7.2, 8.0, 0.0], [-5.0, 8.0, 0.0], [7.0, 30.0, 0.0]]
    f.weights[:] = 0.25
    f.update(np.zeros(3), np.full(f.angles.size, 12.0), t=1.0)
    assert f.weights[2] == 0.0 and f.weights[3] == 0.0
    assert f.weights[:2].sum() == pytest.approx(1.0)


def test_weights_equal_bz_of_expected_ranges():
    """The fused weight (four weight-only beams in lock step, the map-update beams one by one) equals
    Σ_b log BZ(z_b − ẑ_b) with ẑ from :meth:`RBPFHMM.expected_ranges` (one beam at a time), summed in beam
    order — with and without this scan's map update in the same pass (to 1e-14 relative: the kernel's
    inlined arithmetic may round the last bit differently from the separate calls here)."""
    from dyngrid.sensors.robust import bz_logp

    f, g = _filter(n=60, beams=181)
    rng = np.random.default_rng(12)
    f.init_gaussian([7.0, 8.0, 0.3], np.diag([4.0, 4.0, 3.0]))
    f._set_time(100.0)
    for i in range(60):
        for k in rng.choice(f.shared.num_dynamic, 300, replace=False):
            lm_put(f.maps.keys, f.maps.pq, f.maps.tq, i, int(k), float(rng.random()), 0)
    f._refresh()
    lp = f.laser_poses()
    zhat = f.expected_ranges()
    z = np.clip(zhat[3] + rng.normal(0, 0.3, f.angles.size), 0.05, 12.0)
    z[::7] = 12.0
    inv_s2, c = 1.0 / f.rbpf.sigma ** 2, (f.rbpf.d_c / f.rbpf.sigma) ** 2
    ref = np.zeros(60)
    for i in range(60):
        acc = 0.0
        for b in range(f.angles.size):
            acc += bz_logp(z[b] - zhat[i, b], inv_s2, c)
        ref[i] = acc
    np.testing.assert_allclose(f._step(lp, z, True, False), ref, rtol=1e-14, atol=0)
    np.testing.assert_allclose(f._step(lp, z, True, True), ref, rtol=1e-14, atol=0)  # the map before the update


def test_recovery_injected_particles_start_from_the_shared_belief():
    """Augmented MCL in RBPF-HMM: a particle replaced by a uniform draw drops its local map (it reads the
    shared belief); the others keep the map of the particle they were copied from."""
    g, qe, qx = _world()
    cfg = RBPFConfig(prior="map")
    sh = SharedBelief(g, qe, qx, config=cfg)
    ang = np.linspace(-math.pi / 2, math.pi / 2, 37)
    mc = MCLConfig(particles=40, resample_ratio=1.0, recovery_alpha_slow=0.01, recovery_alpha_fast=0.5)
    f = RBPFHMM(sh, ang, 12.0, config=mc, rbpf=cfg, rng=np.random.default_rng(3))
    f.init_gaussian([7.0, 8.0, 0.3], np.diag([0.1, 0.1, 0.1]))
    for i in range(40):
        lm_put(f.maps.keys, f.maps.pq, f.maps.tq, i, i, 0.9, 0)  # particle i holds dynamic cell i
    f._lw_slow, f._lw_fast = 0.0, math.log(0.5)  # w_fast / w_slow = 0.5: inject with probability 0.5
    before = f.particles.copy()
    f.resample_if_needed()
    hit = np.flatnonzero(f.maps.counts() == 0)
    assert f.injected == hit.size and 5 < hit.size < 35
    kept = np.setdiff1d(np.arange(40), hit)
    # a kept particle is a copy of some old particle, pose and map together
    for i in kept:
        k = int(f.maps.keys[i][f.maps.keys[i] >= 0][0])
        np.testing.assert_array_equal(f.particles[i], before[k])
    assert not np.isin(f.particles[hit][:, 0], before[:, 0]).any()
    assert f.injection_probability() == 0.0  # the averages restart after an injection


def test_dynamic_rule_option():
    """RBPFConfig.dynamic_cells applies its rule to a DynamicGrid; an unknown rule is refused."""
    from dyngrid.hmm.dynamic_grid import DynamicGrid

    qe = np.array([[1.0 / 14400.0, 1e-3, 1e-7]])
    qx = np.array([[1e-7, 1e-3, 1e-5]])
    dg = DynamicGrid(qe, qx, qe / (qe + qx), 0.1, (0.0, 0.0, 0.0), 0.0, 0.9, 0.1, np.ones((1, 3), int), "em")
    assert RBPFConfig(dynamic_rule="flip").dynamic_cells(dg).tolist() == [[False, True, False]]
    assert RBPFConfig(dynamic_rule="changed").dynamic_cells(dg).tolist() == [[True, True, False]]
    assert RBPFConfig().dynamic_rule == "changed"
    with pytest.raises(OptionError, match="dynamic_rule"):
        RBPFConfig(dynamic_rule="both")


def test_map_update_of_the_survivors_only_equals_updating_all():
    """When resampling keeps few parents, the map update runs after it on the survivors only; particles,
    weights and every local map equal those of a filter that updates all particles in the weighing pass."""

    class Eager(RBPFHMM):
        def resample_if_needed(self, pending=None):
            out = super().resample_if_needed(pending)
            self._lazy_update = False  # never defer: the fused update of every particle
            return out

    g, qe, qx = _world()
    truth = g.prob.copy()
    truth[60:80, 70:110] = 1.0
    true_map = g.with_prob(truth)
    cfg = RBPFConfig(prior="map")
    ang = np.linspace(-math.pi / 2, math.pi / 2, 91)
    filters = []
    for cls in (RBPFHMM, Eager):
        sh = SharedBelief(g, qe, qx, config=cfg)
        f = cls(sh, ang, 12.0, config=MCLConfig(particles=300), rbpf=cfg, rng=np.random.default_rng(5))
        f.init_gaussian([2.0, 6.5, 0.0], np.diag([0.3, 0.3, 0.05]))
        filters.append(f)
    rng = np.random.default_rng(2)
    pose, odom = np.array([2.0, 6.5, 0.0]), np.zeros(3)
    for k in range(25):
        pose = pose + [0.15, 0.0, 0.02]
        odom = odom + [0.15, 0.0, 0.02]
        z = np.clip(_scan(true_map, pose, ang) + rng.normal(0, 0.02, ang.size), 0, 12.0)
        for f in filters:
            f.update(odom, z, t=10.0 + k)
    lazy, eager = filters
    assert lazy.lazy_updates >= 10 and eager.lazy_updates == 0
    np.testing.assert_array_equal(lazy.particles, eager.particles)
    np.testing.assert_array_equal(lazy.weights, eager.weights)
    for a in ("keys", "pq", "tq"):
        np.testing.assert_array_equal(getattr(lazy.maps, a), getattr(eager.maps, a))
    assert lazy.local_map_stats()["local_map_cells_mean"] == eager.local_map_stats()["local_map_cells_mean"]
    assert lazy.maps.counts().sum() > 0  # the maps did change


def test_likelihood_scale_and_recovery_averages_as_in_mcl():
    """RBPF-HMM tempers its scan likelihood by MCLConfig.likelihood_scale and feeds the augmented-MCL
    averages (Table 8.3) from its log-marginals, as MCL does (both were once ignored by RBPF-HMM)."""
    g, qe, qx = _world()
    cfg = RBPFConfig(prior="map", weight="bz")
    ang = np.linspace(-math.pi / 2, math.pi / 2, 37)
    pose = np.array([7.0, 8.0, 0.3])
    z = np.clip(_scan(g, pose, ang), 0, 12.0)

    def make(**kw):
        sh = SharedBelief(g, qe, qx, config=cfg)
        mc = MCLConfig(particles=60, resample_ratio=0.0, update_min_d=0.0, update_min_a=0.0, **kw)
        f = RBPFHMM(sh, ang, 12.0, config=mc, rbpf=cfg, rng=np.random.default_rng(4))
        f.init_gaussian(pose, np.diag([0.2, 0.2, 0.05]))
        return f

    f = make(likelihood_scale=0.25)
    ll = f._step(f.laser_poses(), z, True, False)  # the particles' BZ log-likelihoods (no map update)
    f.update(np.zeros(3), z, t=10.0)  # the first update weighs without moving the particles
    expect = np.exp(0.25 * ll - np.logaddexp.reduce(0.25 * ll))
    np.testing.assert_allclose(f.weights, expect, rtol=1e-12)

    f = make(recovery_alpha_slow=0.1, recovery_alpha_fast=0.5)
    lms = []
    odom = np.zeros(3)
    for k in range(4):
        lms.append(f.update(odom, z, t=10.0 + k).log_marginal)
        odom = odom + [0.05, 0.0, 0.0]
    slow = fast = lms[0]
    for lm in lms[1:]:
        slow = np.logaddexp(math.log(0.9) + slow, math.log(0.1) + lm)
        fast = np.logaddexp(math.log(0.5) + fast, math.log(0.5) + lm)
    assert f._lw_slow == pytest.approx(slow, abs=1e-12) and f._lw_fast == pytest.approx(fast, abs=1e-12)


@pytest.mark.parametrize("clip", [0.02, 0.25])
def test_shared_belief_from_a_given_initial_belief_at_its_time(clip):
    """``initial`` at ``t_initial`` replaces the prior and moves forward in closed form,
    π + (b − π)·e^{−(q_e+q_x)(t − t_initial)} (clipped to prior_clip); a wrong shape is refused, and so is a
    clip outside [0, 0.5)."""
    g, qe, qx = _world()
    cfg = RBPFConfig(prior_clip=clip)
    rng = np.random.default_rng(4)
    b = rng.random(g.shape)
    b[35, 50] = 0.0  # clipped to prior_clip
    sh = SharedBelief(g, qe, qx, config=cfg, initial=b, t_initial=1000.0)
    pi = np.where(qe + qx > 0, qe / np.maximum(qe + qx, 1e-300), 0.0)
    want0 = np.clip(b, cfg.prior_clip, 1 - cfg.prior_clip).ravel()[sh.cell_index]
    np.testing.assert_allclose(sh.shared_at(1000.0), want0, atol=1e-15)
    dt = 900.0  # the run starts later than the belief's time: it has moved on by then
    want = pi.ravel()[sh.cell_index] + (want0 - pi.ravel()[sh.cell_index]) * np.exp(-(qe + qx).ravel()[
        sh.cell_index] * dt)
    np.testing.assert_allclose(sh.shared_at(1000.0 + dt), want, atol=1e-15)
    assert sh.shared_at(1000.0)[np.searchsorted(sh.cell_index, 35 * g.shape[1] + 50)] == pytest.approx(cfg.prior_clip)
    assert sh.shared_at(1000.0).min() >= clip and sh.shared_at(1000.0).max() <= 1 - clip
    with pytest.raises(InputError, match="initial belief has shape"):
        SharedBelief(g, qe, qx, config=cfg, initial=b[:-1])
    for bad in (-0.01, 0.5):
        with pytest.raises(OptionError, match="prior_clip"):
            RBPFConfig(prior_clip=bad)


def test_learned_prior_starts_from_the_grids_end_of_data_belief():
    """``prior="learned"`` (the lifelong case, ``localize --prior learned``): the registry starts the dynamic
    cells from the grid's ``occupancy`` at its ``last_time`` and moves it forward in closed form to the scans'
    times; SharedBelief alone refuses the prior without that belief."""
    from dyngrid.hmm.dynamic_grid import DynamicGrid
    from dyngrid.io.scanlog import LaserConfig
    from dyngrid.methods import get_method

    g, qe, qx = _world()
    occ = np.random.default_rng(5).uniform(0.05, 0.95, g.shape)
    dg = DynamicGrid(qe, qx, occ, g.resolution, g.origin, last_time=5000.0)
    laser = LaserConfig(num_beams=31, angle_min=-math.pi / 2, angle_increment=math.pi / 30, max_range=20.0)
    rb = get_method("rbpf-hmm")(g, laser, angles=laser.angles, config=MCLConfig(particles=20), motion=None,
                               rng=np.random.default_rng(0), options={"dynamic": dg, "rbpf": {"prior": "learned"}})
    sh = rb.shared
    k = sh.cell_index
    assert k.size > 0 and sh.t_ref == 5000.0
    p0 = np.clip(occ.ravel()[k], 0.02, 0.98)
    pi = qe.ravel()[k] / (qe + qx).ravel()[k]
    dt = 7200.0  # today's first scan, two hours after the learning data ended
    want = pi + (p0 - pi) * np.exp(-(qe + qx).ravel()[k] * dt)
    np.testing.assert_allclose(sh.shared_at(5000.0 + dt), want, rtol=0, atol=1e-15)
    assert not np.allclose(want, pi)  # it is not the stationary start
    with pytest.raises(OptionError, match="prior 'learned' needs"):
        SharedBelief(g, qe, qx, config=RBPFConfig(prior="learned"))


def _filter_on(angles, n, **kw):
    """A filter of the test world on the given beam angles, its particles and local maps drawn from seed 21
    (the same for every call), at time 100 s."""
    g, qe, qx = _world()
    kw.setdefault("weight_beams", 180)
    cfg = RBPFConfig(prior="map", **kw)
    sh = SharedBelief(g, qe, qx, config=cfg)
    f = RBPFHMM(sh, np.asarray(angles, float), 12.0, config=MCLConfig(particles=n), rbpf=cfg,
                rng=np.random.default_rng(3))
    rng = np.random.default_rng(21)
    f.init_gaussian([7.0, 8.0, 0.3], np.diag([4.0, 4.0, 3.0]))
    f._set_time(100.0)
    for i in range(n):
        for k in rng.choice(sh.num_dynamic, 300, replace=False):
            lm_put(f.maps.keys, f.maps.pq, f.maps.tq, i, int(k), float(rng.random()), 0)
    f._refresh()
    return f


@pytest.mark.parametrize("weight", ["bz", "exact", "marginal", "objects", "joint"])
def test_skip_policy_weighs_only_the_readings_that_returned(weight):
    """``max_range_policy="skip"``: each particle's weight equals the compare-policy weight of the same filter
    built on the beams that returned only (same particles, same local maps); with the no-return readings
    compared the weights differ (they cross cells the particles believe occupied)."""
    angles = np.linspace(-math.pi / 2, math.pi / 2, 61)
    skip = _filter_on(angles, 30, weight=weight, max_range_policy="skip")
    lp = skip.laser_poses()
    rng = np.random.default_rng(5)
    z = np.clip(skip.expected_ranges()[4] + rng.normal(0, 0.3, angles.size), 0.05, 11.9)
    z[::4] = 12.0  # 16 no-return readings
    keep = z < 12.0
    only = _filter_on(angles[keep], 30, weight=weight)
    np.testing.assert_array_equal(only.particles, skip.particles)
    got = skip._weigh(lp, z, skip.angles, skip.weights)
    ref = only._weigh(only.laser_poses(), z[keep], only.angles, only.weights)
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-9)
    compare = _filter_on(angles, 30, weight=weight)
    assert np.abs(compare._weigh(lp, z, compare.angles, compare.weights) - got).max() > 1.0


@pytest.mark.parametrize("weight", ["bz", "objects"])
def test_skip_policy_still_clears_a_car_with_no_return_readings(weight):
    """The skip policy changes the weight only: a no-return scan still gives misses to the car cell the
    particle believed occupied, as under compare (one particle, so resampling keeps it)."""
    beliefs = []
    for policy in ("compare", "skip"):
        f, k = _one_particle_with_a_car(weight=weight, max_range_policy=policy)
        info = f.update(np.zeros(3), np.full(f.angles.size, 12.0), t=50.0)
        assert info.updated
        beliefs.append(f.maps.lookup(0, k)[0])
    h_o, h_f = RBPFConfig().h_o, RBPFConfig().h_f
    assert beliefs[1] == pytest.approx(beliefs[0], abs=1e-12)
    assert beliefs[1] == pytest.approx(0.9 * (1 - h_o) / (0.9 * (1 - h_o) + 0.1 * (1 - h_f)), abs=5e-5)


def _floored_reference(weight, angles, lp, z, f, **kw):
    """The floor policy's weight of the test world's particles (:func:`_filter_on`), computed beam by beam:
    the skip weight plus, per no-return reading b, ``log(l_b + f)`` with ``l_b`` recovered from the
    compare-policy weight of the filter built on beam b alone (``exp(ll) − ε``)."""
    skip = _filter_on(angles, 30, weight=weight, max_range_policy="skip", **kw)
    ref = skip._weigh(lp, z, skip.angles, skip.weights)
    eps = math.exp(-RBPFConfig().d_c ** 2 / RBPFConfig().sigma ** 2)
    for b in np.flatnonzero(z >= 12.0):
        one = _filter_on(angles[b:b + 1], 30, weight=weight, **kw)
        ll = one._weigh(one.laser_poses(), z[b:b + 1], one.angles, one.weights)
        ref = ref + np.log(np.maximum(np.exp(ll) - eps, 0.0) + f)
    return ref


def _floored_scan(weight, seed, row, no_return, f=0.05):
    """A floor-policy filter of the test world (:func:`_filter_on`, 61 beams) and a scan near particle
    ``row``'s expected ranges (seed ``seed``) with the beams ``no_return`` (a slice) returning nothing."""
    angles = np.linspace(-math.pi / 2, math.pi / 2, 61)
    floor = _filter_on(angles, 30, weight=weight, max_range_policy="floor", max_range_floor=f)
    rng = np.random.default_rng(seed)
    z = np.clip(floor.expected_ranges()[row] + rng.normal(0, 0.3, angles.size), 0.05, 11.9)
    z[no_return] = 12.0
    return angles, floor, z


@pytest.mark.parametrize("weight", ["bz", "exact", "marginal", "objects", "joint"])
def test_floor_policy_floors_each_no_return_reading(weight):
    """``max_range_policy="floor"``: each particle's weight is the skip weight (the readings that returned) plus,
    per no-return reading b, ``log(l_b + f)`` with ``l_b`` that reading's likelihood under the same weight
    (:func:`_floored_reference`); the no-return readings cost at most −log f each."""
    f = 0.05
    angles, floor, z = _floored_scan(weight, 5, 4, slice(None, None, 4), f)  # 16 no-return readings
    lp = floor.laser_poses()
    got = floor._weigh(lp, z, floor.angles, floor.weights)
    np.testing.assert_allclose(got, _floored_reference(weight, angles, lp, z, f), rtol=1e-12, atol=1e-8)
    skip = _filter_on(angles, 30, weight=weight, max_range_policy="skip")
    nr = got - skip._weigh(lp, z, skip.angles, skip.weights)
    assert np.all(nr >= 16 * math.log(f) - 1e-9) and np.all(nr <= 16 * math.log(1 + f) + 1e-9)
    assert nr.min() < 16 * math.log(1 + f) - 1.0  # some particles' beams cross cells they believe occupied


@pytest.mark.parametrize("weight", ["bz", "exact", "marginal", "objects"])
def test_floor_in_the_kernel_equals_two_passes_bit_for_bit(weight):
    """The kernels floor the no-return readings in their one pass (``Params.floor_max_range``): the result is,
    bit for bit, the weight of the readings that returned plus the same kernel run a second time on the
    no-return readings alone with its floor ε raised to ``max_range_floor`` — the two sums are kept apart —
    for every weight that scores its beams one by one."""
    f = 0.05
    angles, floor, z = _floored_scan(weight, 8, 7, slice(1, None, 3), f)
    floor.particles[0, :2] = [-30.0, 8.0]  # one particle outside the map: every beam returns nothing
    lp = floor.laser_poses()
    got = floor._weigh(lp, z, floor.angles, floor.weights)
    skip = _filter_on(angles, 30, weight=weight, max_range_policy="skip")
    skip.particles[:] = floor.particles
    ret = skip._weigh(lp, z, skip.angles, skip.weights)
    nr = z >= 12.0
    par = floor.params._replace(eps=f, log_eps=math.log(f), c_bz=-math.log(f), floor_max_range=False)
    scan = floor._scan(lp, np.ascontiguousarray(z[nr]), np.ascontiguousarray(floor.cos_a[nr]),
                       np.ascontiguousarray(floor.sin_a[nr]))
    second = np.empty(lp.shape[0])
    wk = floor.weight_kernel
    wk.weigh(floor._candidate_grid() if wk.candidates else floor._grid, floor._belief(), floor._maps(), scan, par,
             second)
    np.testing.assert_array_equal(got, ret + second)


def test_floor_policy_in_the_update():
    """The update adds the floored no-return term to the weight, on the fused BZ pass and on a marginal weight:
    the particles' new weights are those of the skip filter's scan likelihood plus that term."""
    angles = np.linspace(-math.pi / 2, math.pi / 2, 61)
    for weight in ("bz", "marginal"):
        f = _filter_on(angles, 30, weight=weight, max_range_policy="floor", map_beams=None)
        rng = np.random.default_rng(6)
        z = np.clip(f.expected_ranges()[2] + rng.normal(0, 0.3, angles.size), 0.05, 11.9)
        z[1::3] = 12.0
        f.config = dataclasses.replace(f.config, resample_ratio=0.0)  # keep the particles to compare weights
        lp = f.laser_poses()
        expect = _floored_reference(weight, angles, lp, z, 0.05)
        w0 = f.weights.copy()
        f._odom_last = None
        f.moved_enough = lambda odom: True
        f.update(np.zeros(3), z, t=100.0)
        w = np.log(w0) + expect
        w = np.exp(w - w.max())
        np.testing.assert_allclose(f.weights, w / w.sum(), rtol=1e-9, atol=1e-12)


def test_max_range_policy_option():
    with pytest.raises(OptionError, match="max_range_floor"):
        RBPFConfig(max_range_policy="floor", max_range_floor=0.0)
    with pytest.raises(OptionError, match="max_range_policy"):
        RBPFConfig(max_range_policy="drop")


@pytest.mark.parametrize("policy", ["compare", "skip"])
def test_factory_takes_the_no_return_policy_of_the_sensor_options(policy):
    """``dyngrid localize --max-range-policy`` reaches RBPF-HMM's weight as it reaches the MCL beam model."""
    from types import SimpleNamespace

    from dyngrid.hmm.dynamic_grid import DynamicGrid
    from dyngrid.methods import get_method

    g, qe, qx = _world()
    dg = DynamicGrid(qe, qx, np.where(qe + qx > 0, qe / np.maximum(qe + qx, 1e-300), 0.0), g.resolution,
                     g.origin, 0.0, 0.9, 0.1, np.ones(g.shape, int), "em")
    laser = SimpleNamespace(max_range=12.0, offset=(0.0, 0.0, 0.0))
    f = get_method("rbpf-hmm")(g, laser, angles=np.linspace(-1, 1, 5), config=MCLConfig(particles=4),
                               motion=None, rng=np.random.default_rng(0),
                               options={"dynamic": dg, "sensor": {"max_range_policy": policy}})
    assert f.rbpf.max_range_policy == policy


def test_skip_policy_in_the_fused_bz_pass():
    """BZ weight with ``skip``: the one-traversal weigh + update gives the weights of the filter on the
    returning beams only and the local maps of an update-only pass over every beam (no-return ones included)."""
    angles = np.linspace(-math.pi / 2, math.pi / 2, 61)
    fused = _filter_on(angles, 30, max_range_policy="skip", map_beams=None, weight="bz")
    lp = fused.laser_poses()
    rng = np.random.default_rng(6)
    z = np.clip(fused.expected_ranges()[2] + rng.normal(0, 0.3, angles.size), 0.05, 11.9)
    z[1::3] = 12.0
    keep = z < 12.0
    only = _filter_on(angles[keep], 30, weight="bz")
    ref_w = only._weigh(only.laser_poses(), z[keep], only.angles, only.weights)
    upd = _filter_on(angles, 30, max_range_policy="skip", map_beams=None, weight="bz")
    upd._step(lp, z, False, True)
    got_w = fused._step(lp, z, True, True)
    np.testing.assert_allclose(got_w, ref_w, rtol=1e-12, atol=1e-9)
    for a in ("keys", "pq", "tq"):
        np.testing.assert_array_equal(getattr(fused.maps, a), getattr(upd.maps, a))
    assert not np.array_equal(fused.maps.keys, _filter_on(angles, 30).maps.keys)  # the scan did update them


@pytest.mark.parametrize("policy", ["compare", "skip"])
@pytest.mark.parametrize("weight", ["bz", "exact", "marginal", "objects", "joint"])
def test_weight_beams_weigh_the_evenly_spread_subset(weight, policy):
    """``weight_beams=k``: each particle's weight equals the weight of the same filter built on the ``k`` evenly
    spread beams only (same particles, same local maps; under ``skip`` of these the ones that returned); with
    every beam the weights differ."""
    from dyngrid.rbpf.filter import _spread

    angles = np.linspace(-math.pi / 2, math.pi / 2, 61)
    sel = _spread(61, 21)
    assert sel.size == 21 and sel[0] == 0 and sel[-1] == 60 and np.all(np.diff(sel) == 3)
    few = _filter_on(angles, 30, weight=weight, max_range_policy=policy, weight_beams=21, weight_beam_pick="even")
    lp = few.laser_poses()
    rng = np.random.default_rng(7)
    z = np.clip(few.expected_ranges()[3] + rng.normal(0, 0.3, angles.size), 0.05, 11.9)
    z[1::5] = 12.0
    only = _filter_on(angles[sel], 30, weight=weight, max_range_policy=policy)
    np.testing.assert_array_equal(only.particles, few.particles)
    got = few._weigh(lp, z, few.angles, few.weights)
    ref = only._weigh(only.laser_poses(), z[sel], only.angles, only.weights)
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-9)
    every = _filter_on(angles, 30, weight=weight, max_range_policy=policy)
    assert np.abs(every._weigh(lp, z, every.angles, every.weights) - got).max() > 1.0


@pytest.mark.parametrize("weight", ["bz", "marginal"])
def test_weight_beams_leave_the_map_update_alone(weight):
    """The map update takes its own beams (``map_beams``), whatever the weight's: one particle (kept by any
    resampling) ends an update with the same local map as with every beam in the weight."""
    maps = []
    for wb in (0, 7):
        f, k = _one_particle_with_a_car(weight=weight, weight_beams=wb)
        z = np.full(f.angles.size, 12.0)
        z[f.angles.size // 2] = 4.0
        assert f.update(np.zeros(3), z, t=50.0).updated
        maps.append((f.maps.keys.copy(), f.maps.pq.copy(), f.maps.tq.copy()))
    for a, b in zip(*maps):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("bad", [-3, 2.5, True, None])
def test_weight_beams_option(bad):
    with pytest.raises(OptionError, match="weight_beams"):
        RBPFConfig(weight_beams=bad)


def test_weight_beams_default_is_the_map_updates_60():
    """The default weighs a scan of up to 60 beams on all of them, a denser one on 60 evenly spread — the beams
    of the map update (``map_beams``) — and 0 weighs every beam."""
    from dyngrid.rbpf.filter import _spread

    assert RBPFConfig().weight_beams == 60 == RBPFConfig().map_beams
    for n, want in ((37, None), (60, None), (180, _spread(180, 60)), (1081, _spread(1081, 60))):
        f, _ = _filter(n=3, beams=n, weight_beams=RBPFConfig().weight_beams)
        if want is None:
            assert f.weight_sel is None
        else:
            np.testing.assert_array_equal(f.weight_sel, want)
            assert f.weight_sel.size == 60 and f.weight_sel[0] == 0 and f.weight_sel[-1] == n - 1
            np.testing.assert_array_equal(np.flatnonzero(f.upd_beam), f.weight_sel)
    assert _filter(n=3, beams=1081, weight_beams=0)[0].weight_sel is None


@pytest.mark.parametrize("weight", ["marginal", "joint"])
def test_map_update_on_the_candidate_code_equals_the_stop_cell_code(weight):
    """A weight that traces the candidate code (every dynamic cell a stop cell) updates the local maps on that
    code too (:meth:`RBPFHMM._step`), so the stop-cell code of the cells occupied for some particle is not
    rebuilt after every update: the local maps after one update are bit for bit those of the update traced on
    that code — with planted local maps, no-return readings and misses."""
    from dyngrid.rbpf import kernels as K

    angles = np.linspace(-math.pi / 2, math.pi / 2, 61)
    maps = []
    for cand in (True, False):
        f = _filter_on(angles, 30, weight=weight, map_beams=None)
        rng = np.random.default_rng(9)
        z = np.clip(f.expected_ranges()[3] + rng.normal(0, 0.3, angles.size), 0.05, 11.9)
        z[::5] = 12.0
        f._set_time(130.0)
        f.step += 1
        lp = f.laser_poses()
        before = f.maps.pq.copy()
        if cand:
            f._step(lp, z, False, True)
        else:
            f._refresh(code=True)
            r = np.minimum(z, f.max_range)
            K.rbpf_step(f._grid, f._belief(), f._maps(), f._scan(lp, r), f.params, False, True, f._all,
                        np.zeros(lp.shape[0]), f._counts)
        maps.append((f.maps.keys.copy(), f.maps.pq.copy(), f.maps.tq.copy()))
    for a, b in zip(*maps):
        np.testing.assert_array_equal(a, b)
    assert (maps[0][1] != before).sum() > 100  # the update changed the planted maps


def test_topped_up_picks_the_planted_beams():
    """The even beams and as many other returned ones (evenly spread over them) as make that many returned, on
    planted scans: all returned beams when fewer returned, the even beams alone when they all returned."""
    from dyngrid.rbpf.filter import _spread, _topped_up

    even = _spread(180, 60)
    ret = np.zeros(180, dtype=np.bool_)
    ret[100:130] = True  # 30 returned readings, 10 of them on even beams
    got = _topped_up(ret, even)
    assert np.all(np.isin(even, got)) and np.all(np.diff(got) > 0)
    np.testing.assert_array_equal(got[ret[got]], np.arange(100, 130))  # every returned beam
    assert got.size == 60 + 20
    ret[:] = True
    np.testing.assert_array_equal(_topped_up(ret, even), even)  # the even beams already hold 60 returned
    ret[:] = False
    ret[0:90] = True  # 30 of the even beams returned, 60 others
    got = _topped_up(ret, even)
    assert ret[got].sum() == 60 and got.size == 90
    added = np.setdiff1d(got, even)
    others = np.setdiff1d(np.arange(90), even)
    np.testing.assert_array_equal(added, others[_spread(others.size, 30)])  # spread over the others
    ret[:] = False
    np.testing.assert_array_equal(_topped_up(ret, even), even)  # nothing returned


def test_weight_beam_pick_weighs_the_picked_beams():
    """A filter topping its weight's beams up with returned readings gives every particle the weight of the
    same filter picking evenly whose weight beams are set to the topped-up ones (bit for bit)."""
    from dyngrid.rbpf.filter import _topped_up

    angles = np.linspace(-math.pi / 2, math.pi / 2, 121)
    f = _filter_on(angles, 30, weight_beams=40, weight_beam_pick="top-up", max_range_policy="floor")
    g = _filter_on(angles, 30, weight_beams=40, weight_beam_pick="even", max_range_policy="floor")
    rng = np.random.default_rng(4)
    z = np.clip(f.expected_ranges()[3] + rng.normal(0, 0.2, angles.size), 0.05, 12.0)
    z[rng.random(angles.size) < 0.6] = 12.0  # most readings return nothing
    returned = z < 12.0
    sel = _topped_up(returned, f.weight_sel)
    assert sel.size > f.weight_sel.size
    g.weight_sel = sel
    lp = f.laser_poses()
    np.testing.assert_array_equal(f._weigh(lp, z, f.angles, f.weights), g._weigh(lp, z, g.angles, g.weights))
    assert not np.array_equal(f._weigh(lp, z, f.angles, f.weights),
                              _filter_on(angles, 30, weight_beams=40, weight_beam_pick="even",
                                         max_range_policy="floor")._weigh(lp, z, f.angles, f.weights))


def test_weight_beam_pick_option():
    with pytest.raises(OptionError, match="weight_beam_pick"):
        RBPFConfig(weight_beam_pick="random")
