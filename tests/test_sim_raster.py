"""Ground-truth rasterisation: equal to an exact closed-square intersection oracle."""

import math

import numpy as np

from dyngrid.sim.raster import rasterize_shapes, world_map
from dyngrid.sim.world import Shape, rectangle_polygon, world_from_dict
from tests.naive_sim import rasterize_circle, rasterize_polygon

BOUNDS = (-1.0, -0.5, 3.0, 2.5)
RES = 0.1


def test_random_rotated_rectangles_equal_oracle():
    rng = np.random.default_rng(11)
    for _ in range(6):
        poly = rectangle_polygon(rng.uniform(0.5, 2.0, 2), rng.uniform(0.2, 1.5, 2), rng.uniform(-math.pi, math.pi))
        got = rasterize_shapes([Shape(polygons=(poly,))], BOUNDS, RES)
        want = rasterize_polygon(poly, BOUNDS, RES)
        assert np.array_equal(got, want), np.argwhere(got != want)


def test_concave_polygon_equals_oracle():
    poly = np.array([[0.03, 0.02], [2.47, 0.11], [2.21, 1.93], [1.28, 0.71], [0.37, 1.88]])
    got = rasterize_shapes([Shape(polygons=(poly,))], BOUNDS, RES)
    assert np.array_equal(got, rasterize_polygon(poly, BOUNDS, RES))


def test_grid_aligned_faces_mark_both_sides():
    # a wall whose faces lie on grid lines touches the cells on both sides of each face
    poly = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.3], [0.0, 0.3]])
    got = rasterize_shapes([Shape(polygons=(poly,))], BOUNDS, RES)
    want = rasterize_polygon(poly, BOUNDS, RES)
    assert np.all(want[got])  # nothing marked that does not touch
    # the faces at y = 0 and y = 0.3 lie on grid lines: rows y ∈ [-0.1, 0) and [0.3, 0.4) are marked for
    # x ∈ [0, 1); likewise columns x ∈ [-0.1, 0) and [1.0, 1.1) for y ∈ [0, 0.3)
    assert got[4, 10:20].all() and got[8, 10:20].all() and got[5:8, 9].all() and got[5:8, 20].all()
    assert got[5:8, 10:20].all()
    # only the four corner cells (touching at a single point) may be left out
    assert 56 <= got.sum() <= want.sum() == 60


def test_circles_equal_oracle():
    rng = np.random.default_rng(5)
    for _ in range(6):
        c, r = rng.uniform(0.0, 2.0, 2), rng.uniform(0.03, 0.8)
        got = rasterize_shapes([Shape(circles=np.array([[c[0], c[1], r]]))], BOUNDS, RES)
        assert np.array_equal(got, rasterize_circle(c, r, BOUNDS, RES))


def test_bare_segment_marks_the_cells_it_crosses():
    seg = np.array([[0.05, 0.05, 1.95, 1.25]])
    got = rasterize_shapes([Shape(segments=seg)], BOUNDS, RES)
    # every point sampled densely on the segment lies in a marked cell, and the count is the
    # Amanatides–Woo count |Δix| + |Δiy| + 1
    s = np.linspace(0, 1, 5000)[:, None]
    pts = seg[0, :2] + s * (seg[0, 2:] - seg[0, :2])
    ix = np.floor((pts[:, 0] - BOUNDS[0]) / RES).astype(int)
    iy = np.floor((pts[:, 1] - BOUNDS[1]) / RES).astype(int)
    assert got[iy, ix].all()
    assert got.sum() == abs(ix[-1] - ix[0]) + abs(iy[-1] - iy[0]) + 1


def test_world_map_static_and_scheduled():
    doc = {"bounds": [0, 0, 4, 2], "resolution": 0.1,
           "static": [{"name": "p", "circle": {"center": [1.0, 1.0], "radius": 0.2}}],
           "semi_static": [{"name": "b", "rectangle": {"center": [3.0, 1.0], "size": [0.5, 0.5]},
                            "present": [[100, 200]]}],
           "robot": {"route": [[0.5, 0.5], [1.5, 0.5]]}, "sessions": [{"start": 150}]}
    w = world_from_dict(doc)
    static = world_map(w)
    at = world_map(w, 150.0)
    after = world_map(w, 200.0)  # intervals are [t0, t1)
    assert static.shape == (20, 40) and static.origin == (0.0, 0.0, 0.0)
    assert at.occupied_mask().sum() > static.occupied_mask().sum()
    assert np.array_equal(after.prob, static.prob)
    assert np.all(static.occupied_mask() <= at.occupied_mask())


def test_label_polygons_partitions_shared_edges():
    from dyngrid.sim.raster import label_polygons

    a = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]
    b = [[1.0, 0.0], [2.0, 0.0], [2.0, 1.0], [1.0, 1.0]]
    lab = label_polygons([a, b], (0.0, 0.0, 2.0, 1.0), 0.1)
    assert (lab == 0).sum() == 100 and (lab == 1).sum() == 100 and (lab == -1).sum() == 0
    assert np.all(lab[:, :10] == 0) and np.all(lab[:, 10:] == 1)


def test_manifest_regions_of_a_day(tmp_path):
    from dyngrid.io.mapserver import load_map
    from dyngrid.sim.day import parking_world, simulate_day
    from dyngrid.sim.raster import manifest_regions

    man = simulate_day(parking_world(sessions=1, start_hour=12, duration=10.0), tmp_path, seed=1)
    reg = manifest_regions(tmp_path / "manifest.json")
    static = load_map(tmp_path / "static.yaml")
    assert np.array_equal(reg["static"], static.occupied_mask())
    counts = np.bincount(reg["spot"][reg["spot"] >= 0], minlength=72)
    assert np.all(counts == 25 * 50)  # 2.5 m x 5 m at 0.1 m
    assert not np.any(reg["lane"] & (reg["spot"] >= 0))
    # parked cars lie in spots: their cells of the session map (minus static) are in spot cells
    sess = load_map(tmp_path / man["sessions"][0]["map"]).occupied_mask() & ~static.occupied_mask()
    assert (reg["spot"][sess] >= 0).mean() > 0.97
    assert not np.any(sess & reg["lane"])
