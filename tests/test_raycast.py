"""Ray casting against the slab-method oracle in ``naive_raycast.py``, and its geometric properties.

Tolerances: the traversal and the oracle compute the same crossing parameters by different arithmetic, so
they agree to 1e-9 m; ``exact`` and ``dda`` must agree bit for bit.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dyngrid.errors import InputError, OptionError
from dyngrid.grid import GridMap
from dyngrid.grid.distance import (SKIP_QUANTUM, distance_field, distance_field_cells, skip_field,
                                   square_distance_cells)
from dyngrid.grid.raycast import RayCaster, ray_code

from naive_raycast import naive_cast, naive_cast_all, sampled_cast

ATOL = 1e-9


def random_map(rng, h=None, w=None, density=None, res=None, origin=None) -> GridMap:
    h = h or int(rng.integers(3, 40))
    w = w or int(rng.integers(3, 40))
    density = rng.uniform(0.0, 0.25) if density is None else density
    res = res or float(rng.choice([0.05, 0.1, 0.25, 1.0]))
    origin = origin or (float(rng.uniform(-3, 3)), float(rng.uniform(-3, 3)), 0.0)
    prob = (rng.random((h, w)) < density).astype(np.float32)
    return GridMap(prob, res, origin)


def random_poses(rng, m: GridMap, n: int, margin: float = 0.2) -> np.ndarray:
    xmin, xmax, ymin, ymax = m.extent
    dx, dy = (xmax - xmin) * margin, (ymax - ymin) * margin
    return np.column_stack([rng.uniform(xmin - dx, xmax + dx, n), rng.uniform(ymin - dy, ymax + dy, n),
                            rng.uniform(-math.pi, math.pi, n)])


# ------------------------------------------------------------------------------------------ distance
def test_distance_field_matches_brute_force():
    rng = np.random.default_rng(3)
    occ = rng.random((17, 23)) < 0.05
    iy, ix = np.nonzero(occ)
    gy, gx = np.mgrid[0:17, 0:23]
    brute = np.sqrt((gx[..., None] - ix) ** 2 + (gy[..., None] - iy) ** 2).min(axis=-1)
    np.testing.assert_allclose(distance_field_cells(occ), brute, atol=1e-12)
    m = GridMap(occ.astype(np.float32), 0.05)
    np.testing.assert_allclose(distance_field(m, threshold=0.5), brute * 0.05, atol=1e-12)
    assert np.isinf(distance_field_cells(np.zeros((4, 5), bool))).all()


def test_skip_field_is_conservative():
    """No point of an occupied square is within skip[c] cells of any point of square c."""
    rng = np.random.default_rng(4)
    occ = rng.random((30, 30)) < 0.03
    sk = skip_field(occ).astype(float) * SKIP_QUANTUM
    iy, ix = np.nonzero(occ)
    gy, gx = np.mgrid[0:30, 0:30]
    dx = np.maximum(np.abs(gx[..., None] - ix) - 1, 0)
    dy = np.maximum(np.abs(gy[..., None] - iy) - 1, 0)
    square_dist = np.sqrt(dx ** 2 + dy ** 2).min(axis=-1)  # exact square-to-square distance
    free = ~occ & (square_dist > 0)
    assert (sk[free] < square_dist[free]).all() and (sk[~free] == 0).all()
    assert (square_dist[free] - sk[free] <= SKIP_QUANTUM + 1e-9).all()  # and not needlessly small
    np.testing.assert_allclose(square_distance_cells(occ), square_dist, atol=1e-12)
    assert (sk[occ] == 0).all()
    code = ray_code(occ)
    assert code.shape == (32, 32) and (code[0] == 255).all() and (code[:, -1] == 255).all()
    assert (code[1:-1, 1:-1][occ] == 0).all()


# ------------------------------------------------------------------------------------------- oracle
def test_oracle_agrees_with_sampling():
    rng = np.random.default_rng(5)
    m = random_map(rng, 15, 15, 0.1, 0.1, (0.0, 0.0, 0.0))
    occ = m.occupied_mask(0.6)
    for _ in range(100):
        x, y = rng.uniform(0, 1.5, 2)
        a = rng.uniform(-math.pi, math.pi)
        r1 = naive_cast(occ, m.origin, 0.1, 1.0, x, y, math.cos(a), math.sin(a))
        r2 = sampled_cast(occ, m.origin, 0.1, 1.0, x, y, math.cos(a), math.sin(a), step=1e-3)
        assert abs(r1 - r2) <= 1.5e-4 or abs(r1 - r2) <= 0.1 and r2 >= r1  # corner clips only lengthen


def test_hand_made_cases():
    prob = np.zeros((5, 5), np.float32)
    prob[2, 4] = 1.0  # cell x in [4, 5), y in [2, 3)
    m = GridMap(prob, 1.0, (0.0, 0.0, 0.0))
    rc = RayCaster(m, max_range=10.0)
    # from (0.5, 2.5) east: the entry of cell ix=4 is at x=4 → 3.5 m
    assert rc.cast_rays(0.5, 2.5, 0.0) == pytest.approx(3.5, abs=1e-12)
    # west leaves the map → max range; from inside the occupied cell → 0
    assert rc.cast_rays(0.5, 2.5, math.pi) == 10.0
    assert rc.cast_rays(4.5, 2.5, 1.0) == 0.0
    # start outside the map → max range, even when aimed at the obstacle
    assert rc.cast_rays(-1.0, 2.5, 0.0) == 10.0
    # max range shorter than the obstacle
    assert RayCaster(m, max_range=3.0).cast_rays(0.5, 2.5, 0.0) == 3.0
    # a 45° ray through the point (4, 2) where two occupied cells touch corner to corner passes between
    # them (corner-only touches are no hits) and enters the free cell (4, 2), then leaves the map
    prob = np.zeros((5, 5), np.float32)
    prob[2, 3] = prob[1, 4] = 1.0
    for method in ("exact", "dda"):
        rc = RayCaster(GridMap(prob, 1.0), max_range=10.0, method=method)
        assert rc.cast_rays(2.0, 0.0, math.pi / 4) == 10.0
        assert rc.cast_rays(2.0, 0.2, math.pi / 4) == pytest.approx(1.8 * math.sqrt(2), abs=1e-12)  # enters (3, 2) at y=2


@pytest.mark.parametrize("method", ["exact", "dda"])
def test_batch_matches_oracle(method):
    rng = np.random.default_rng(11)
    for trial in range(8):
        m = random_map(rng)
        max_range = float(rng.uniform(0.5, 2.0)) * max(m.extent[1] - m.extent[0], 1.0)
        rc = RayCaster(m, threshold=0.6, max_range=max_range, method=method)
        poses = random_poses(rng, m, 25)
        angles = rng.uniform(-math.pi, math.pi, 19)
        got = rc.cast(poses, angles)
        ref = naive_cast_all(m.occupied_mask(0.6), m.origin, m.resolution, max_range, poses, angles)
        np.testing.assert_allclose(got, ref, atol=ATOL, rtol=0, err_msg=f"trial {trial}")
        assert ((got >= 0) & (got <= max_range)).all()


def test_exact_is_bit_identical_to_dda_on_indoor_like_map():
    rng = np.random.default_rng(12)
    occ = np.zeros((200, 240), bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    occ[100, 20:200] = True
    occ[30:170, 120] = True
    occ |= rng.random(occ.shape) < 0.004
    m = GridMap(occ.astype(np.float32), 0.05, (-2.0, 1.0, 0.0))
    poses = random_poses(rng, m, 300, margin=0.0)
    angles = np.linspace(-math.pi, math.pi, 90, endpoint=False)
    a = RayCaster(m, max_range=8.0, method="exact").cast(poses, angles)
    b = RayCaster(m, max_range=8.0, method="dda").cast(poses, angles)
    np.testing.assert_array_equal(a, b)
    ref = naive_cast_all(occ, m.origin, 0.05, 8.0, poses[:20], angles)
    np.testing.assert_allclose(a[:20], ref, atol=ATOL, rtol=0)


def test_march_is_close():
    rng = np.random.default_rng(13)
    occ = np.zeros((100, 100), bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    occ[40:60, 40:60] = True
    m = GridMap(occ.astype(np.float32), 0.1)
    poses = np.column_stack([rng.uniform(0.5, 3.5, 100), rng.uniform(0.5, 3.5, 100),
                             rng.uniform(-math.pi, math.pi, 100)])
    angles = np.linspace(-1.5, 1.5, 31)
    ex = RayCaster(m, max_range=20.0).cast(poses, angles)
    ap = RayCaster(m, max_range=20.0, method="march").cast(poses, angles)
    # it stops inside an occupied cell, so never short; typically within one cell (0.1 m) past the entry
    err = ap - ex
    assert (err >= -1e-9).all()
    assert np.median(err) <= 0.1 and np.quantile(err, 0.98) <= 0.15


# --------------------------------------------------------------------------------------- properties
maps = st.builds(lambda seed, h, w, d: (seed, h, w, d), st.integers(0, 2 ** 31), st.integers(2, 25),
                 st.integers(2, 25), st.floats(0.0, 0.3))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(maps, st.floats(-0.2, 1.2), st.floats(-0.2, 1.2), st.floats(-math.pi, math.pi),
       st.floats(0.1, 40.0), st.sampled_from([0.05, 0.1, 1.0]))
def test_property_matches_oracle(mp, fx, fy, bearing, max_cells, res):
    seed, h, w, d = mp
    rng = np.random.default_rng(seed)
    occ = rng.random((h, w)) < d
    m = GridMap(occ.astype(np.float32), res, (0.5, -1.0, 0.0))
    x, y = 0.5 + fx * w * res, -1.0 + fy * h * res
    max_range = max_cells * res
    ref = naive_cast(occ, m.origin, res, max_range, x, y, math.cos(bearing), math.sin(bearing))
    for method in ("exact", "dda"):
        got = RayCaster(m, max_range=max_range, method=method).cast([[x, y, bearing]], [0.0])[0, 0]
        assert abs(got - ref) <= ATOL, (method, got, ref)


@settings(max_examples=60, deadline=None)
@given(maps, st.integers(0, 2 ** 31))
def test_property_adding_obstacle_never_lengthens(mp, seed2):
    seed, h, w, d = mp
    rng = np.random.default_rng(seed)
    occ = rng.random((h, w)) < d
    m = GridMap(occ.astype(np.float32), 0.1)
    poses = random_poses(np.random.default_rng(seed2), m, 10)
    angles = np.linspace(-math.pi, math.pi, 12)
    before = RayCaster(m, max_range=3.0).cast(poses, angles)
    occ2 = occ.copy()
    r2 = np.random.default_rng(seed2)
    occ2[r2.integers(0, h), r2.integers(0, w)] = True
    after = RayCaster(m.with_prob(occ2.astype(np.float32)), max_range=3.0).cast(poses, angles)
    assert (after <= before).all()


@settings(max_examples=60, deadline=None)
@given(maps, st.integers(0, 2 ** 31))
def test_property_mirror_symmetry(mp, seed2):
    """Mirroring the map left–right and the rays (x → W−x, θ → π−θ) keeps every range."""
    seed, h, w, d = mp
    rng = np.random.default_rng(seed)
    occ = rng.random((h, w)) < d
    res = 0.1
    m = GridMap(occ.astype(np.float32), res)
    mm = GridMap(occ[:, ::-1].astype(np.float32), res)
    r2 = np.random.default_rng(seed2)
    n = 10
    # keep start points off cell boundaries: floor() is not mirror-symmetric there
    x = (r2.integers(0, w, n) + r2.uniform(0.01, 0.99, n)) * res
    y = (r2.integers(0, h, n) + r2.uniform(0.01, 0.99, n)) * res
    th = r2.uniform(-math.pi, math.pi, n)
    a = RayCaster(m, max_range=2.0).cast_rays(x, y, th)
    b = RayCaster(mm, max_range=2.0).cast_rays(w * res - x, y, math.pi - th)
    np.testing.assert_allclose(a, b, atol=1e-9)


def test_translation_of_origin():
    rng = np.random.default_rng(21)
    m = random_map(rng, 20, 20, 0.1, 0.1, (0.0, 0.0, 0.0))
    m2 = GridMap(m.prob, 0.1, (5.0, -7.0, 0.0))
    poses = random_poses(rng, m, 40)
    angles = np.linspace(-2, 2, 7)
    shifted = poses + np.array([5.0, -7.0, 0.0])
    np.testing.assert_allclose(RayCaster(m, max_range=4.0).cast(poses, angles),
                               RayCaster(m2, max_range=4.0).cast(shifted, angles), atol=1e-9)


# ------------------------------------------------------------------------------------------ front
def test_front_validates():
    m = GridMap(np.zeros((4, 4), np.float32), 0.1)
    with pytest.raises(OptionError):
        RayCaster(m, method="bresenham")
    with pytest.raises(OptionError):
        RayCaster(m, max_range=-1.0)
    rc = RayCaster(m, max_range=1.0)
    with pytest.raises(InputError, match=r"laser_poses\[1\]"):
        rc.cast([[0.1, 0.1, 0.0], [np.nan, 0.0, 0.0]], [0.0])
    with pytest.raises(InputError, match="angles"):
        rc.cast([[0.1, 0.1, 0.0]], [[0.0]])
    with pytest.raises(InputError, match=r"angles\[0\]"):
        rc.cast([[0.1, 0.1, 0.0]], [np.inf])
    with pytest.raises(InputError):
        rc.cast(np.zeros((3, 2)), [0.0])
    assert rc.cast(np.zeros((0, 3)), [0.0, 1.0]).shape == (0, 2)


def test_unknown_cells_policy():
    prob = np.zeros((3, 10), np.float32)
    prob[1, 6] = np.nan
    m = GridMap(prob, 1.0)
    assert RayCaster(m, max_range=20.0).cast_rays(0.5, 1.5, 0.0) == 20.0
    assert RayCaster(m, max_range=20.0, unknown_occupied=True).cast_rays(0.5, 1.5, 0.0) == pytest.approx(5.5)


def test_scalar_kernels_callable_from_other_kernels():
    """cast_ray_exact / cast_ray_dda / the fan kernel inside a user @njit loop agree with RayCaster.cast."""
    from numba import njit

    from dyngrid.grid.raycast import cast_fan_exact, cast_ray_dda, cast_ray_exact

    @njit
    def user_kernel(code, occ, geom, xs, ys, ths, cos_a, sin_a, out, fan):
        inv = 1.0 / geom[2]
        flat = code.ravel()
        nb = cos_a.shape[0]
        lim = np.full(nb, geom[3] * inv)
        t = np.empty(nb)
        cells = np.empty(nb, np.uint64)
        for i in range(xs.shape[0]):
            c, s = math.cos(ths[i]), math.sin(ths[i])
            out[i, 0] = cast_ray_exact(code, geom, xs[i], ys[i], c, s)
            out[i, 1] = cast_ray_dda(occ, geom, xs[i], ys[i], c, s)
            cast_fan_exact(flat, code.shape[1], (xs[i] - geom[0]) * inv, (ys[i] - geom[1]) * inv, c, s, cos_a,
                           sin_a, lim, t, cells)
            for j in range(nb):
                fan[i, j] = min(t[j] * geom[2], geom[3])

    rng = np.random.default_rng(31)
    m = random_map(rng, 30, 25, 0.08, 0.1, (1.0, -2.0, 0.0))
    rc = RayCaster(m, max_range=2.5)
    n = 200
    poses = random_poses(rng, m, n)
    bearings = np.array([0.0, 0.4, 1.1, math.pi / 2, -2.0])  # four lanes and one beam alone
    out = np.empty((n, 2))
    fan = np.empty((n, bearings.size))
    user_kernel(rc.code, rc.occ, rc.geom, poses[:, 0], poses[:, 1], poses[:, 2], np.cos(bearings),
                np.sin(bearings), out, fan)
    ref = rc.cast(poses, bearings)
    np.testing.assert_allclose(out[:, 0], ref[:, 0], atol=1e-12)
    np.testing.assert_array_equal(out[:, 0], out[:, 1])
    np.testing.assert_allclose(fan, ref, atol=1e-9)


def test_edge_radius_keeps_jumps_inside_the_map():
    """No free radius of a ray code reaches the map's edge: from any point of a cell ``k`` cells from the
    edge, a jump of ``(code − 1)/4`` cells stays inside (the fan kernel's jumps have no bounds test)."""
    from dyngrid.grid.raycast import edge_radius, ray_code

    occ = np.zeros((9, 14), bool)
    code = ray_code(occ)
    H, W = occ.shape
    k = np.minimum.outer(np.minimum(np.arange(H), H - 1 - np.arange(H)), np.minimum(np.arange(W), W - 1 - np.arange(W)))
    jump = (code[1:-1, 1:-1].astype(float) - 1) / 4
    assert np.all(jump[k > 0] < k[k > 0])
    assert np.all(jump[k == 0] <= 0)
    assert edge_radius((9, 14))[4, 7] == 4 * 4 - 1
    assert code[1 + 4, 1 + 7] == 1 + 15  # an empty map: the free radius is the edge's


@pytest.mark.parametrize("seed", range(4))
def test_fan_bit_identical_to_dda_rays_leaving_the_map(seed):
    """Open maps (rays leave through every edge), many beams, starts near the edges: the fan kernel gives
    exactly the Amanatides–Woo ranges, max range where the ray leaves the map."""
    rng = np.random.default_rng(100 + seed)
    m = random_map(rng, int(rng.integers(20, 60)), int(rng.integers(20, 60)), 0.01, 0.05, (0.3, -1.0, 0.0))
    xmin, xmax, ymin, ymax = m.extent
    n = 300
    poses = np.column_stack([rng.uniform(xmin, xmax, n), rng.uniform(ymin, ymax, n), rng.uniform(-np.pi, np.pi, n)])
    poses[: n // 3, 0] = xmin + rng.uniform(0, 0.2, n // 3)  # near the left edge
    poses[n // 3: 2 * n // 3, 1] = ymax - rng.uniform(0, 0.2, n // 3)  # near the top edge
    bearings = np.linspace(-np.pi, np.pi, 37)[:-1]
    exact = RayCaster(m, max_range=10.0, method="exact").cast(poses, bearings)
    dda = RayCaster(m, max_range=10.0, method="dda").cast(poses, bearings)
    np.testing.assert_array_equal(exact, dda)
    assert (exact == 10.0).mean() > 0.3  # many rays leave the map


def test_own_occupancy_mask():
    """RayCaster(occupied=...) casts in a caller's occupancy (e.g. a particle's predicted map)."""
    prob = np.zeros((10, 10), np.float32)
    m = GridMap(prob, 0.5)
    occ = np.zeros((10, 10), bool)
    occ[:, 7] = True
    rc = RayCaster(m, max_range=10.0, occupied=occ)
    assert rc.cast_rays(0.25, 2.0, 0.0) == pytest.approx(3.25)
    with pytest.raises(InputError):
        RayCaster(m, occupied=np.zeros((3, 3), bool))


@pytest.mark.parametrize("bearing", [5e-324, -5e-324, 1e-310, math.pi / 2 + 5e-324])
@pytest.mark.parametrize("method", ["exact", "dda"])
def test_subnormal_direction_terminates(bearing, method):
    """A start on a grid line with a subnormal direction component once gave 0·inf = NaN and never ended."""
    prob = np.zeros((12, 3), np.float32)
    prob[6, :] = 1.0
    m = GridMap(prob, 0.1, (0.5, -1.0, 0.0))
    x, y = 0.5 + 0.1 * 1.3, -1.0  # on the map's bottom edge (a grid line)
    got = RayCaster(m, max_range=5.0, method=method).cast([[x, y, bearing]], [0.0])[0, 0]
    ref = naive_cast(m.occupied_mask(0.6), m.origin, 0.1, 5.0, x, y, math.cos(bearing), math.sin(bearing))
    assert abs(got - ref) <= ATOL
