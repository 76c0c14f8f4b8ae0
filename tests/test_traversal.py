"""Amanatides–Woo traversal against an exact plain-numpy oracle (segment ∩ cell square, per cell)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from dyngrid.grid.traversal import GridGeometry, scan_observations, trace_beams, walk_cells


# ------------------------------------------------------------------------------------------------ oracle
def seg_cell_interval(p0, p1, ix, iy):
    """Parameter interval [t_in, t_out] ⊂ [0, 1] of the segment p0→p1 inside square [ix,ix+1]×[iy,iy+1]
    (cell units); t_in > t_out when they do not meet."""
    t_in, t_out = 0.0, 1.0
    for a in range(2):
        d = p1[a] - p0[a]
        if abs(d) < 1e-300:
            d = 0.0
        lo, hi = (ix, ix + 1) if a == 0 else (iy, iy + 1)
        if d == 0.0:
            if not (lo <= p0[a] <= hi):
                return 1.0, 0.0
            continue
        ta, tb = (lo - p0[a]) / d, (hi - p0[a]) / d
        if ta > tb:
            ta, tb = tb, ta
        t_in, t_out = max(t_in, ta), min(t_out, tb)
    return t_in, t_out


def oracle_cells(p0, p1, width, height, include_end):
    """(strict, touch, entry): cells the segment crosses with positive length / merely touches, and
    each touched cell's entry parameter; the end cell is dropped unless include_end."""
    p0 = np.asarray(p0, float)
    p1 = np.asarray(p1, float)
    length = float(np.hypot(*(p1 - p0)))
    end = (int(np.floor(p1[0])), int(np.floor(p1[1])))
    strict, touch, entry = set(), set(), {}
    x_lo, x_hi = int(np.floor(min(p0[0], p1[0]))) - 1, int(np.floor(max(p0[0], p1[0]))) + 1
    y_lo, y_hi = int(np.floor(min(p0[1], p1[1]))) - 1, int(np.floor(max(p0[1], p1[1]))) + 1
    for ix in range(max(x_lo, 0), min(x_hi, width - 1) + 1):
        for iy in range(max(y_lo, 0), min(y_hi, height - 1) + 1):
            if (ix, iy) == end and not include_end:
                continue
            a, b = seg_cell_interval(p0, p1, ix, iy)
            c = iy * width + ix
            if b >= a - 1e-9:
                touch.add(c)
                entry[c] = a
            # positive length through the open square (a segment lying on a cell edge belongs to neither
            # neighbour for sure: the walk may take either)
            m = p0 + 0.5 * (a + b) * (p1 - p0)
            if ((b - a) * length > 1e-7 and ix + 1e-9 < m[0] < ix + 1 - 1e-9
                    and iy + 1e-9 < m[1] < iy + 1 - 1e-9):
                strict.add(c)
    return strict, touch, entry


def run_walk(p0, p1, width, height, include_end):
    out = np.empty(4 * (width + height) + 8, dtype=np.int64)
    n = walk_cells(p0[0], p0[1], p1[0], p1[1], width, height, include_end, out, 0, True)
    return out[:n]


def check_walk(p0, p1, width, height, include_end):
    cells = run_walk(p0, p1, width, height, include_end)
    strict, touch, entry = oracle_cells(p0, p1, width, height, include_end)
    got = set(cells.tolist())
    assert len(got) == len(cells), "a cell was visited twice"
    assert strict <= got, f"missed cells {sorted(strict - got)}"
    assert got <= touch, f"extra cells {sorted(got - touch)}"
    # in order along the beam
    t = [entry[c] for c in cells.tolist()]
    assert all(t[k] <= t[k + 1] + 1e-9 for k in range(len(t) - 1))
    return cells


# ------------------------------------------------------------------------------------------------- tests
coord = st.floats(-5.0, 25.0, allow_nan=False, allow_infinity=False)


@settings(max_examples=400, deadline=None)
@given(coord, coord, coord, coord, st.booleans())
def test_walk_matches_oracle(x0, y0, x1, y1, include_end):
    check_walk((x0, y0), (x1, y1), 20, 17, include_end)


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 19), st.integers(0, 16), st.integers(-3, 3), st.integers(-3, 3), st.booleans())
def test_walk_through_cell_corners(ix, iy, kx, ky, include_end):
    # integer end points: the segment passes exactly through grid corners (the tie rule)
    check_walk((ix + 0.0, iy + 0.0), (ix + 4.0 * kx, iy + 4.0 * ky), 20, 17, include_end)


def test_walk_examples():
    # horizontal beam in row 2 from cell 1 to cell 5 (end excluded)
    cells = run_walk((1.5, 2.5), (5.5, 2.5), 10, 10, False)
    assert cells.tolist() == [2 * 10 + 1, 2 * 10 + 2, 2 * 10 + 3, 2 * 10 + 4]
    # same cell: nothing, or just that cell when the end is included
    assert run_walk((1.2, 1.2), (1.7, 1.9), 10, 10, False).size == 0
    assert run_walk((1.2, 1.2), (1.7, 1.9), 10, 10, True).tolist() == [11]
    # starts outside the grid, enters from the left
    cells = run_walk((-3.5, 0.5), (2.5, 0.5), 10, 10, False)
    assert cells.tolist() == [0, 1]
    # entirely outside
    assert run_walk((-3.0, -1.0), (20.0, -2.0), 10, 10, True).size == 0
    # degenerate segments on the grid's edge and corner (found by hypothesis): no runaway walk
    assert run_walk((20.0, 0.0), (20.0, 0.0), 20, 17, False).tolist() == [19]
    assert len(run_walk((20.0, 2.5), (20.0, 9.5), 20, 17, True)) <= 8
    assert len(run_walk((3.5, 17.0), (9.5, 17.0), 20, 17, True)) <= 7
    # diagonal 45° from a cell centre: 4-connected, 2 cells per diagonal step except at the start
    cells = run_walk((0.5, 0.5), (3.5, 3.5), 10, 10, False)
    assert len(cells) == 6 and cells[0] == 0


def test_trace_beams_hits_and_max_range():
    g = GridGeometry(width=40, height=30, resolution=0.1, origin_x=-1.0, origin_y=-1.0)
    poses = np.array([[0.05, 0.05, 0.0], [1.01, 0.55, np.pi / 2]])
    angles = np.array([0.0, np.pi / 2, np.pi])
    ranges = np.array([[1.0, 10.0, 0.5], [np.nan, 0.3, 1.2]])
    tr = trace_beams(poses, angles, ranges, g, max_range=5.0, miss_range=0.45)
    W = g.width
    # scan 0 beam 0: from x=0.05 (ix 10) to x=1.05 (ix 20), row iy=10; hit at ix 20
    assert tr.hit_cells[0, 0] == 10 * W + 20
    assert tr.beam(0, 0).tolist() == [10 * W + ix for ix in range(10, 20)]
    # scan 0 beam 1: no return → misses over 0.45 m upward (y from 0.05 to 0.5: iy 10..15), no hit
    assert tr.hit_cells[0, 1] == -1
    assert tr.beam(0, 1).tolist() == [iy * W + 10 for iy in range(10, 16)]
    # scan 0 beam 2: leftward 0.5 m, hit at x=-0.45 → ix 5
    assert tr.hit_cells[0, 2] == 10 * W + 5
    # NaN range: nothing
    assert tr.hit_cells[1, 0] == -1 and tr.beam(1, 0).size == 0
    # scan 1 beam 2: heading π/2 + π → pointing down from y=0.55 by 1.2 → y=-0.65 (iy 3), ix 20
    assert tr.hit_cells[1, 2] == 3 * W + 20
    assert tr.beam(1, 2).tolist() == [iy * W + 20 for iy in range(15, 3, -1)]  # from iy 15 down to 4


def random_scans(rng, n, nb, g, max_range):
    poses = np.column_stack([rng.uniform(g.origin_x - 1, g.origin_x + g.width * g.resolution + 1, n),
                             rng.uniform(g.origin_y - 1, g.origin_y + g.height * g.resolution + 1, n),
                             rng.uniform(-np.pi, np.pi, n)])
    angles = np.linspace(-np.pi / 2, np.pi / 2, nb)
    ranges = rng.uniform(0.01, 1.3 * max_range, (n, nb))
    return poses, angles, ranges


def test_trace_beams_matches_oracle_batched():
    rng = np.random.default_rng(3)
    g = GridGeometry(width=37, height=29, resolution=0.25, origin_x=-2.0, origin_y=1.0)
    poses, angles, ranges = random_scans(rng, 25, 31, g, 6.0)
    tr = trace_beams(poses, angles, ranges, g, max_range=6.0, miss_range=2.5)
    for i in range(len(poses)):
        for b in range(len(angles)):
            z = ranges[i, b]
            th = poses[i, 2] + angles[b]
            L = min(z, 2.5) if z >= 6.0 else z
            p0 = ((poses[i, 0] - g.origin_x) / g.resolution, (poses[i, 1] - g.origin_y) / g.resolution)
            p1 = (p0[0] + L * np.cos(th) / g.resolution, p0[1] + L * np.sin(th) / g.resolution)
            strict, touch, _ = oracle_cells(p0, p1, g.width, g.height, include_end=z >= 6.0)
            got = set(tr.beam(i, b).tolist())
            assert strict <= got <= touch
            ex, ey = int(np.floor(p1[0])), int(np.floor(p1[1]))
            inside = 0 <= ex < g.width and 0 <= ey < g.height
            want_hit = ey * g.width + ex if (z < 6.0 and inside) else -1
            assert tr.hit_cells[i, b] == want_hit


def test_scan_observations_unique_with_hit_precedence():
    rng = np.random.default_rng(11)
    g = GridGeometry(width=50, height=40, resolution=0.1, origin_x=0.0, origin_y=0.0)
    poses, angles, ranges = random_scans(rng, 30, 45, g, 3.0)
    tr = trace_beams(poses, angles, ranges, g, max_range=3.0, miss_range=1.0)
    for chunks in (1, 4):
        obs = scan_observations(poses, angles, ranges, g, max_range=3.0, miss_range=1.0, n_chunks=chunks)
        assert obs.offsets[-1] == obs.cells.size == obs.hit.size
        for i in range(len(poses)):
            hits = set(h for h in tr.hit_cells[i].tolist() if h >= 0)
            misses = set()
            for b in range(len(angles)):
                misses |= set(tr.beam(i, b).tolist())
            misses -= hits
            sl = slice(obs.offsets[i], obs.offsets[i + 1])
            cells, hit = obs.cells[sl], obs.hit[sl]
            assert len(set(cells.tolist())) == len(cells)
            assert set(cells[hit == 1].tolist()) == hits
            assert set(cells[hit == 0].tolist()) == misses


def test_bad_shapes_rejected():
    g = GridGeometry(10, 10, 0.1)
    with pytest.raises(ValueError, match="ranges"):
        trace_beams(np.zeros((2, 3)), np.zeros(4), np.ones((2, 5)), g, 5.0)
    with pytest.raises(ValueError, match="laser_poses"):
        scan_observations(np.zeros((2, 2)), np.zeros(4), np.ones((2, 4)), g, 5.0)
    with pytest.raises(ValueError, match="max_range"):
        trace_beams(np.zeros((2, 3)), np.zeros(4), np.ones((2, 4)), g, 0.0)
