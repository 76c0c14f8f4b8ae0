"""The simulator's exact laser renderer against analytic distances and a plain-numpy oracle."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dyngrid.sim.render import Scene, fixed_scene, render, session_scene
from dyngrid.sim.world import rectangle_polygon, world_from_dict
from tests.naive_sim import ray_range

BOX = 10.0  # square room [0, BOX]²


def box_segments():
    p = np.array([[0, 0], [BOX, 0], [BOX, BOX], [0, BOX]], dtype=float)
    return np.hstack([p, np.roll(p, -1, axis=0)])


def box_distance(x, y, th):
    """Analytic distance from inside the room to its walls along heading th."""
    dx, dy = math.cos(th), math.sin(th)
    ts = []
    if dx > 1e-12:
        ts.append((BOX - x) / dx)
    if dx < -1e-12:
        ts.append(-x / dx)
    if dy > 1e-12:
        ts.append((BOX - y) / dy)
    if dy < -1e-12:
        ts.append(-y / dy)
    return min(ts)


@settings(max_examples=60, deadline=None)
@given(st.floats(0.1, BOX - 0.1), st.floats(0.1, BOX - 0.1), st.floats(-math.pi, math.pi))
def test_box_room_matches_analytic_distance(x, y, th):
    angles = np.linspace(-math.pi / 2, math.pi / 2, 19)
    r, ids = render([[x, y, th]], angles, fixed_scene(box_segments(), np.zeros((0, 3))), 100.0)
    want = [box_distance(x, y, th + a) for a in angles]
    np.testing.assert_allclose(r[0], want, rtol=0, atol=1e-9)
    assert np.all(ids[0] >= 0)


@settings(max_examples=60, deadline=None)
@given(st.floats(1.0, 20.0), st.floats(0.05, 0.9), st.floats(-math.pi, math.pi), st.floats(-1.0, 1.0))
def test_disc_distance_along_and_off_centre(dist, rfrac, phi, off):
    r = rfrac * dist
    c = np.array([dist * math.cos(phi), dist * math.sin(phi)])
    # ray towards the centre: distance − r; ray at lateral offset b·r from the centre: analytic chord
    b = off * r * 0.999
    beta = math.asin(b / dist)
    ranges, ids = render([[0.0, 0.0, phi]], np.array([0.0, beta]),
                         fixed_scene(np.zeros((0, 4)), [[c[0], c[1], r]]), 100.0)
    assert ranges[0, 0] == pytest.approx(dist - r, abs=1e-9)
    # perpendicular distance from centre to the ray is dist·sin(beta); near intersection along the ray:
    h = dist * math.sin(beta)
    assert ranges[0, 1] == pytest.approx(dist * math.cos(beta) - math.sqrt(r * r - h * h), abs=1e-8)
    assert ids[0, 0] == 0 and ids[0, 1] == 0


def test_random_scenes_match_oracle():
    rng = np.random.default_rng(3)
    for _ in range(5):
        segs = rng.uniform(-10, 10, (25, 4))
        circ = np.column_stack([rng.uniform(-10, 10, (8, 2)), rng.uniform(0.1, 1.0, 8)])
        poses = np.column_stack([rng.uniform(-8, 8, (6, 2)), rng.uniform(-math.pi, math.pi, 6)])
        angles = np.linspace(-math.pi / 2, math.pi / 2, 37)
        r, ids = render(poses, angles, fixed_scene(segs, circ, len(poses)), 15.0)
        for n, (x, y, th) in enumerate(poses):
            for b, a in enumerate(angles):
                want, wid = ray_range(x, y, th + a, segs, circ, 15.0)
                assert r[n, b] == pytest.approx(want, abs=1e-9)
                assert ids[n, b] == wid


def test_no_hit_returns_max_range_and_minus_one():
    r, ids = render([[0, 0, 0]], np.array([0.0, 1.0]), fixed_scene([[5, 5, 6, 6]], np.zeros((0, 3))), 7.5)
    assert np.all(r == 7.5) and np.all(ids == -1)


def test_ray_from_inside_disc_does_not_see_it():
    r, ids = render([[0, 0, 0]], np.array([0.0]), fixed_scene(np.zeros((0, 4)), [[0, 0, 1.0]]), 9.0)
    assert r[0, 0] == 9.0 and ids[0, 0] == -1


def test_dynamic_geometry_per_scan_and_nan_rows_absent():
    # one disc at x = 5 for scan 0, absent (NaN) for scan 1
    dc = np.full((2, 1, 3), np.nan)
    dc[0, 0] = [5.0, 0.0, 0.5]
    sc = Scene(np.zeros((0, 4)), np.zeros(0, np.int32), np.zeros((0, 3)), np.zeros(0, np.int32),
               np.zeros((2, 0, 4)), np.zeros(0, np.int32), dc, np.array([7], np.int32))
    r, ids = render([[0, 0, 0], [0, 0, 0]], np.array([0.0]), sc, 20.0)
    assert r[0, 0] == pytest.approx(4.5, abs=1e-12) and ids[0, 0] == 7
    assert r[1, 0] == 20.0 and ids[1, 0] == -1


def test_session_scene_schedules_and_moving_rectangle():
    doc = {"bounds": [0, 0, 20, 10],
           "static": [{"name": "wall", "polyline": {"points": [[15, -5], [15, 15]]}}],
           "semi_static": [{"name": "box", "rectangle": {"center": [10, 0], "size": [1, 1]},
                            "present": [["08:00", "09:00"]]}],
           "dynamic": [{"name": "cart", "rectangle": {"size": [2.0, 1.0]},
                        "path": [[100.0, 4.0, 0.0], [110.0, 4.0, 10.0]]}],
           "robot": {"route": [[0, 0], [1, 0]]},
           "sessions": [{"start": "08:30"}]}
    w = world_from_dict(doc)
    times = np.array([50.0, 100.0, 105.0])
    # 08:30: the box is present (ids: wall 0, box 1, cart 2)
    sc = session_scene(w, 8.5 * 3600, times)
    r, ids = render([[0, 0, 0]] * 3, np.array([0.0]), sc, 30.0)
    assert r[0, 0] == pytest.approx(9.5) and ids[0, 0] == 1  # cart not there yet (t < 100)
    # t = 100: the cart's rectangle (heading +y, 2 m along y, 1 m across) spans x 3.5..4.5 at y = 0
    assert r[1, 0] == pytest.approx(3.5) and ids[1, 0] == 2
    # t = 105: the cart is at y = 5; the ray along y = 0 sees the box again
    assert r[2, 0] == pytest.approx(9.5) and ids[2, 0] == 1
    # 10:00: the box is gone, the wall is seen
    sc = session_scene(w, 10 * 3600, times[:1])
    r, ids = render([[0, 0, 0]], np.array([0.0]), sc, 30.0)
    assert r[0, 0] == pytest.approx(15.0) and ids[0, 0] == 0


def test_rectangle_polygon_corners():
    p = rectangle_polygon([1.0, 2.0], [4.0, 2.0], math.pi / 2)
    np.testing.assert_allclose(np.sort(p[:, 0]), [0, 0, 2, 2], atol=1e-12)
    np.testing.assert_allclose(np.sort(p[:, 1]), [0, 0, 4, 4], atol=1e-12)
