"""Correlative scan matcher: kernels against numpy oracles, planted transforms recovered."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from naive_slam import cast, room_segments  # noqa: E402

from dyngrid.errors import InputError  # noqa: E402
from dyngrid.geometry import oplus, ominus  # noqa: E402
from dyngrid.grid.gridmap import GridMap  # noqa: E402
from dyngrid.slam.scanmatch import (LookupTable, _block_max, _base_cells, _branch_and_bound,  # noqa: E402
                                    _coarse_scores, match, match_scans, match_to_map, scan_points)

ANG = np.radians(np.arange(-90.0, 90.0, 1.0))


def test_block_max_matches_numpy():
    rng = np.random.default_rng(0)
    t = rng.random((23, 31))
    k = 4
    out = _block_max(t, k)
    pad = np.zeros((23 + k, 31 + k))
    pad[:23, :31] = t
    ref = np.max([pad[a:a + 23, b:b + 31] for a in range(k) for b in range(k)], axis=0)
    np.testing.assert_array_equal(out, ref)


def test_branch_and_bound_is_exact():
    """Branch and bound returns the maximum of the exhaustive fine-grid search (numpy oracle)."""
    rng = np.random.default_rng(1)
    for trial in range(5):
        ref = rng.uniform(-5, 5, (60, 2))
        table = LookupTable.from_points(ref, resolution=0.1, sigma=0.15, block=4)
        q = ref[:40] + rng.normal(0, 0.05, (40, 2))
        thetas = np.radians(np.arange(-6, 7, 2.0))
        cx, cy = _base_cells(q, thetas, 0.3, -0.2, table.origin[0], table.origin[1], 0.1)
        lim, k = 6, 4
        A = int(np.ceil((lim + 1) / k))
        coarse = _coarse_scores(table.low, cx, cy, A, k)
        r, dx, dy, best, _ = _branch_and_bound(table.field, cx, cy, coarse, A, k, lim)
        h, w = table.field.shape
        brute = -1.0
        for rr in range(len(thetas)):
            for a in range(-lim, lim + 1):
                for b in range(-lim, lim + 1):
                    ix, iy = cx[rr] + a, cy[rr] + b
                    ok = (ix >= 0) & (ix < w) & (iy >= 0) & (iy < h)
                    brute = max(brute, table.field[iy[ok], ix[ok]].sum())
        assert best == pytest.approx(brute, abs=1e-9)
        ix, iy = cx[r] + dx, cy[r] + dy
        ok = (ix >= 0) & (ix < w) & (iy >= 0) & (iy < h)
        assert table.field[iy[ok], ix[ok]].sum() == pytest.approx(best, abs=1e-9)


def test_scan_to_scan_recovers_planted_transforms():
    segs = room_segments(0)
    rng = np.random.default_rng(7)
    errs = []
    for _ in range(10):
        p1 = np.array([rng.uniform(3, 9), rng.uniform(3, 9), rng.uniform(-3, 3)])
        rel = np.array([rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2)])
        r1 = cast(segs, p1, ANG) + rng.normal(0, 0.01, ANG.size)
        r2 = cast(segs, oplus(p1, rel), ANG) + rng.normal(0, 0.01, ANG.size)
        m = match_scans(scan_points(r1, ANG, 30.0), scan_points(r2, ANG, 30.0), np.zeros(3))
        e = ominus(rel, m.pose)
        errs.append((np.hypot(e[0], e[1]), abs(e[2])))
        assert np.all(np.linalg.eigvalsh(m.covariance) > 0)
    errs = np.array(errs)
    # Planted truth within 3 cm / 0.5 deg in at least 9 of 10 trials, median within 1 cm.
    assert np.sum((errs[:, 0] < 0.03) & (errs[:, 1] < np.radians(0.5))) >= 9
    assert np.median(errs[:, 0]) < 0.01


def test_scan_to_map_recovers_pose_and_covariance_shape():
    segs = room_segments(3)
    res = 0.05
    occ = np.zeros((260, 260), dtype=np.float32)
    for x0, y0, x1, y1 in segs:  # rasterise the walls densely
        t = np.linspace(0, 1, 400)
        ix = np.floor((x0 + t * (x1 - x0) + 0.525) / res).astype(int)
        iy = np.floor((y0 + t * (y1 - y0) + 0.525) / res).astype(int)
        occ[iy, ix] = 1.0
    # Origin chosen so the room walls (integer metres) fall on cell centres: a map cannot be more precise
    # than its cells, and the test is about the matcher, not about rasterisation.
    gm = GridMap(occ, res, (-0.525, -0.525, 0.0))
    rng = np.random.default_rng(4)
    ok = 0
    for _ in range(6):
        p = np.array([rng.uniform(3, 9), rng.uniform(3, 9), rng.uniform(-3, 3)])
        z = cast(segs, p, ANG) + rng.normal(0, 0.01, ANG.size)
        guess = p + [rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(-0.15, 0.15)]
        m = match_to_map(gm, scan_points(z, ANG, 30.0), guess, window=(0.4, 0.4, 0.2))
        e = ominus(p, m.pose)
        ok += (np.hypot(e[0], e[1]) < 0.03) and abs(e[2]) < np.radians(0.5)
    assert ok >= 5


def test_covariance_reflects_corridor_ambiguity():
    """Two long parallel walls: the response is flat along the corridor, so σ_x ≫ σ_y."""
    xs = np.arange(-15, 15, 0.02)
    ref = np.vstack([np.column_stack([xs, np.full_like(xs, 1.0)]), np.column_stack([xs, np.full_like(xs, -1.0)])])
    table = LookupTable.from_points(ref, resolution=0.05, sigma=0.05)
    q = ref[::10][np.abs(ref[::10, 0]) < 6]
    m = match(table, q, np.array([0.1, 0.05, 0.0]), window=(0.3, 0.3, 0.05))
    sx, sy = np.sqrt(m.covariance[0, 0]), np.sqrt(m.covariance[1, 1])
    assert sx > 3 * sy
    assert abs(m.pose[1]) < 0.01


def test_bad_input():
    table = LookupTable.from_points(np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]))
    with pytest.raises(InputError):
        match(table, np.zeros((2, 2)), np.zeros(3))
    with pytest.raises(InputError):
        scan_points(np.ones(3), np.zeros(4), 10.0)
    with pytest.raises(InputError):
        LookupTable.from_points(np.zeros((0, 2)))
