"""DynamicGrid queries and .npz storage (validation of bad files), observations from logs, ``dyngrid learn``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from dyngrid.errors import OptionError

from dyngrid.errors import InputError
from dyngrid.grid.traversal import GridGeometry
from dyngrid.hmm import model
from dyngrid.hmm.dynamic_grid import DynamicGrid, load_dynamic
from dyngrid.hmm.observations import collect_observations
from dyngrid.io.scanlog import LaserConfig, ScanLog


def small_grid(seed=0):
    rng = np.random.default_rng(seed)
    h, w = 6, 9
    return DynamicGrid(rng.uniform(0, 1e-3, (h, w)), rng.uniform(0, 1e-3, (h, w)), rng.uniform(0, 1, (h, w)),
                       0.25, (1.0, -2.0, 0.1), 1000.0, 0.85, 0.15, rng.integers(0, 50, (h, w)), "em")


def test_predict_stationary_and_masks():
    dg = small_grid()
    t = 1000.0 + 777.0
    want = model.predict(dg.occupancy, dg.entry_rate, dg.exit_rate, 777.0)
    np.testing.assert_allclose(dg.predict(None, t), want, atol=1e-12)
    flat = np.array([0, 5, 17, 53])
    np.testing.assert_allclose(dg.predict(flat, t), want.ravel()[flat], atol=1e-12)
    ix, iy = np.array([3, 8]), np.array([1, 5])
    np.testing.assert_allclose(dg.predict((ix, iy), t), want[iy, ix], atol=1e-12)
    np.testing.assert_allclose(dg.predict(), dg.occupancy)
    with pytest.raises(ValueError, match="stationary"):
        dg.predict(None, 10.0)
    np.testing.assert_allclose(dg.stationary, dg.entry_rate / (dg.entry_rate + dg.exit_rate))
    gm = dg.stationary_map()
    assert gm.shape == dg.shape and gm.resolution == 0.25 and gm.origin == (1.0, -2.0, 0.1)
    # dynamic: both rates matter (flip rate), and a non-negligible stationary occupancy
    dg.entry_rate[:] = 1e-7
    dg.exit_rate[:] = 1e-7
    dg.entry_rate[2, 3] = dg.exit_rate[2, 3] = 1e-3  # flips often, half the time occupied
    dg.entry_rate[4, 4] = 1e-2  # a wall-like cell: large entry rate, tiny exit rate
    m = dg.dynamic_mask(1e-5)
    assert m[2, 3] and not m[4, 4] and m.sum() == 1
    # "changed": a transition in the data in either direction, occupancy not negligible.  A spot whose car
    # came and stayed (entry 1/(4 h), exit at a prior-like 1e-7) is flip-static and occupied (pi ~ 0.9986),
    # but changed; the wall-like cell (entry 1e-2, never left) is changed too by its entry rate, a lane cell
    # (entry 1e-7, exit 1e-5 at the prior) is not
    dg.entry_rate[5, 1], dg.exit_rate[5, 1] = 1.0 / 14400.0, 1e-7
    dg.entry_rate[0, 8], dg.exit_rate[0, 8] = 1e-7, 1e-5
    ch = dg.dynamic_mask(rule="changed")
    assert ch[2, 3] and ch[5, 1] and ch[4, 4] and not ch[0, 8] and ch.sum() == 3
    assert not dg.dynamic_mask()[5, 1]
    with pytest.raises(OptionError, match="rule"):
        dg.dynamic_mask(rule="both")
    f, o = dg.holding_times()
    assert f[2, 3] == pytest.approx(1000.0) and o[4, 4] == pytest.approx(1e7)
    assert dg.mixing_time(0.01)[2, 3] == pytest.approx(-np.log(0.01) / 2e-3)


def test_npz_roundtrip(tmp_path: Path):
    dg = small_grid(1)
    dg.hit_occupied = np.full(dg.shape, 0.7)
    dg.hit_free = np.full(dg.shape, 0.05)
    p = tmp_path / "dyn.npz"
    dg.save(p)
    back = load_dynamic(p)
    for k in ("entry_rate", "exit_rate", "occupancy", "observations", "hit_occupied", "hit_free"):
        np.testing.assert_array_equal(getattr(back, k), getattr(dg, k))
    assert back.resolution == dg.resolution and back.origin == dg.origin and back.last_time == dg.last_time
    assert (back.h_o, back.h_f, back.method) == (0.85, 0.15, "em")
    with np.load(p) as z:
        for key in ("entry_rate", "exit_rate", "occupancy", "stationary", "resolution", "origin", "shape",
                    "last_time", "h_o", "h_f", "format"):
            assert key in z.files


def test_npz_bad_files(tmp_path: Path):
    dg = small_grid(2)
    good = tmp_path / "good.npz"
    dg.save(good)
    data = good.read_bytes()
    trunc = tmp_path / "trunc.npz"
    trunc.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match="trunc.npz"):
        load_dynamic(trunc)
    junk = tmp_path / "junk.npz"
    junk.write_text("hello")
    with pytest.raises(InputError, match="junk.npz"):
        load_dynamic(junk)
    with np.load(good) as z:
        arrays = {k: z[k] for k in z.files}
    missing = {k: v for k, v in arrays.items() if k != "exit_rate"}
    np.savez(tmp_path / "missing.npz", **missing)
    with pytest.raises(InputError, match="exit_rate"):
        load_dynamic(tmp_path / "missing.npz")
    bad = dict(arrays, occupancy=arrays["occupancy"][:-1])
    np.savez(tmp_path / "shape.npz", **bad)
    with pytest.raises(InputError) as ei:
        load_dynamic(tmp_path / "shape.npz")
    assert ei.value.field == "occupancy" and "shape.npz" in str(ei.value)
    neg = dict(arrays, entry_rate=-arrays["entry_rate"] - 1)
    np.savez(tmp_path / "neg.npz", **neg)
    with pytest.raises(InputError, match="entry_rate"):
        load_dynamic(tmp_path / "neg.npz")


# ------------------------------------------------------------------------------- sessions from a room
ROOM = (0.02, 5.98, 0.03, 3.97)
BOX = (3.52, 4.48, 1.53, 2.47)  # an object present in some sessions


def ray_ranges(poses, angles, box_present):
    th = poses[:, 2:3] + angles[None, :]
    c, s = np.cos(th), np.sin(th)
    x, y = poses[:, 0:1], poses[:, 1:2]
    xmin, xmax, ymin, ymax = ROOM
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = np.where(c > 0, (xmax - x) / c, np.where(c < 0, (xmin - x) / c, np.inf))
        ty = np.where(s > 0, (ymax - y) / s, np.where(s < 0, (ymin - y) / s, np.inf))
        z = np.minimum(tx, ty)
        if box_present:
            bx0, bx1, by0, by1 = BOX
            t1x, t2x = (bx0 - x) / c, (bx1 - x) / c
            t1y, t2y = (by0 - y) / s, (by1 - y) / s
            tn = np.maximum(np.minimum(t1x, t2x), np.minimum(t1y, t2y))
            tf = np.minimum(np.maximum(t1x, t2x), np.maximum(t1y, t2y))
            hit = (tn <= tf) & (tn > 0)
            z = np.where(hit, np.minimum(z, tn), z)
    return z


def session_log(k, t0, box_present, truepos=True, n=40):
    rng = np.random.default_rng(100 + k)
    # the robot stays left of the box (x < 3): it sees the box's left face
    poses = np.column_stack([rng.uniform(0.6, 2.6, n), rng.uniform(0.6, 3.4, n), rng.uniform(-0.9, 0.9, n)])
    laser = LaserConfig(181, -np.pi / 2, np.pi / 180, 8.0)
    z = ray_ranges(poses, laser.angles, box_present)
    odom = poses + np.array([0.3, -0.2, 0.05])  # drifted odometry: must not be used
    return ScanLog(timestamps=t0 + np.arange(n) * 0.2, ranges=z, odom=odom, pose=odom.copy(), laser=laser,
                   true_pose=poses if truepos else None)


def write_day(tmp_path, hours=(7, 8, 9, 10, 11, 12), box=(0, 0, 1, 1, 1, 0)):
    from dyngrid.io.carmen import write_scanlog

    paths = []
    for k, (h, b) in enumerate(zip(hours, box)):
        log = session_log(k, 1e9 + h * 3600.0, bool(b))
        p = tmp_path / f"s{k:02d}.log"
        write_scanlog(p, log)
        paths.append(p)
    return paths


def room_map(tmp_path, resolution=0.1):
    from dyngrid.grid.gridmap import GridMap
    from dyngrid.io.mapserver import save_map

    gm = GridMap.empty(7.0, 5.0, resolution, origin=(-0.5, -0.5, 0.0), value=0.0)
    p = tmp_path / "room.yaml"
    save_map(gm, p)
    return p


def test_collect_observations_from_logs():
    logs = [session_log(0, 5000.0, False), session_log(1, 1000.0, True)]
    g = GridGeometry(70, 50, 0.1, -0.5, -0.5)
    obs = collect_observations(logs, g)
    # sessions put in time order, one record per (cell, scan), each cell's records in time order
    assert [s.t_start for s in obs.sessions] == [1000.0, 5000.0]
    assert all(s.poses == "true_pose" for s in obs.sessions)
    t = obs.scan_times[obs.scan]
    cell = np.repeat(np.arange(g.num_cells), np.diff(obs.cell_offsets))
    assert np.all((np.diff(cell) > 0) | (np.diff(t) > 0))
    # the box's left face (x = 3.52 → ix 40) is hit in session 0 (time order) only
    ix, iy = 40, 24
    times, hits, sess = obs.cell(iy * g.width + ix)
    assert hits[sess == 0].mean() > 0.8
    assert (sess == 1).sum() > 10 and hits[sess == 1].mean() < 0.2
    # overlapping sessions are an error
    with pytest.raises(InputError, match="overlaps"):
        collect_observations([session_log(0, 1000.0, False), session_log(1, 1003.0, False)], g)
    # a raw log: no TRUEPOS, poses equal to odometry
    raw = session_log(2, 0.0, False, truepos=False)
    with pytest.raises(InputError, match="corrected poses"):
        collect_observations([raw], g)


def test_cli_learn_end_to_end(tmp_path: Path):
    from dyngrid.cli.main import main

    paths = write_day(tmp_path)
    mp = room_map(tmp_path)
    out = tmp_path / "dyn.npz"
    png = tmp_path / "dyn.png"
    for method in ("em", "count"):
        rc = main(["learn", *map(str, paths), "--map", str(mp), "--out", str(out), "--method", method,
                   "--png", str(png)])
        assert rc == 0 and png.exists()
        dg = load_dynamic(out)
        assert dg.method == method and dg.shape == (50, 70)
        pi = dg.stationary
        # walls stay occupied, the floor free, the box face (present 3 of 6 hourly sessions) in between
        assert pi[44, 25] > 0.9  # top wall y = 3.97 → iy 44
        assert pi[20, 20] < 0.1  # floor
        face = pi[21:29, 40]  # the box's left face x = 3.52 → ix 40, y 1.53..2.47 → iy 20..29
        assert np.all((face > 0.2) & (face < 0.8)), face
        assert dg.dynamic_mask()[21:29, 40].all()
        assert dg.last_time == pytest.approx(1e9 + 12 * 3600.0 + 39 * 0.2)
    # leave-one-out: without the three box sessions the face is free
    rc = main(["learn", *map(str, paths), "--map", str(mp), "--out", str(out), "--exclude", "s02.log",
               "--exclude", str(paths[3]), "--exclude", "s04"])
    assert rc == 0
    assert np.all(load_dynamic(out).stationary[21:29, 40] < 0.1)
    assert main(["learn", *map(str, paths), "--map", str(mp), "--out", str(out), "--exclude", "nope"]) == 1


def test_cli_learn_bad_input(tmp_path: Path, capsys):
    from dyngrid.cli.main import main
    from dyngrid.io.carmen import write_scanlog

    mp = room_map(tmp_path)
    raw = tmp_path / "raw.log"
    write_scanlog(raw, session_log(0, 0.0, False, truepos=False))
    assert main(["learn", str(raw), "--map", str(mp), "--out", str(tmp_path / "x.npz")]) == 1
    assert "corrected poses" in capsys.readouterr().err
    # sessions of a simulated day whose grid is 0.1 m, learned on a 0.2 m map
    paths = write_day(tmp_path)
    (tmp_path / "manifest.json").write_text(json.dumps(
        {"resolution": 0.1, "sessions": [{"log": p.name} for p in paths]}))
    from dyngrid.grid.gridmap import GridMap
    from dyngrid.io.mapserver import save_map

    coarse = tmp_path / "coarse.yaml"
    save_map(GridMap.empty(7.0, 5.0, 0.2, origin=(-0.5, -0.5, 0.0), value=0.0), coarse)
    assert main(["learn", str(tmp_path), "--map", str(coarse), "--out", str(tmp_path / "x.npz")]) == 1
    assert "resolution" in capsys.readouterr().err
    # the directory form works with the matching map
    assert main(["learn", str(tmp_path), "--map", str(mp), "--out", str(tmp_path / "x.npz"),
                 "--method", "count"]) == 0
    # a map of another place: the poses fall outside it
    far = tmp_path / "far.yaml"
    save_map(GridMap.empty(5.0, 5.0, 0.1, origin=(100.0, 100.0, 0.0), value=0.0), far)
    assert main(["learn", str(paths[0]), "--map", str(far), "--out", str(tmp_path / "x.npz")]) == 1
    assert "outside the map" in capsys.readouterr().err
    # a truncated dynamic grid given to show
    from dyngrid.hmm.plot import show_dynamic

    bad = tmp_path / "bad.npz"
    bad.write_bytes((tmp_path / "x.npz").read_bytes()[:100])
    with pytest.raises(InputError, match="bad.npz"):
        show_dynamic(bad, tmp_path / "bad.png")


def test_without_sessions_equals_tracing_the_rest_again():
    from dyngrid.hmm.learn import LearnOptions, learn_rates

    logs = [session_log(k, 1e6 + 3600.0 * k, k in (1, 2)) for k in range(4)]
    for k, log in enumerate(logs):
        log.source = f"/d/s{k}.log"
    g = GridGeometry(70, 50, 0.1, -0.5, -0.5)
    full = collect_observations(logs, g)
    direct = collect_observations([logs[0], logs[2], logs[3]], g)
    loo = full.without(["s1.log"])
    np.testing.assert_array_equal(loo.cell_offsets, direct.cell_offsets)
    np.testing.assert_array_equal(loo.hit, direct.hit)
    np.testing.assert_array_equal(loo.scan_times[loo.scan], direct.scan_times[direct.scan])
    assert loo.last_time == direct.last_time
    # dropping the last session moves the end of the data
    assert full.without([3]).last_time == logs[2].timestamps[-1]
    for method in ("em", "count"):
        a = learn_rates(loo, LearnOptions(method=method))
        b = learn_rates(direct, LearnOptions(method=method))
        np.testing.assert_allclose(a.entry_rate, b.entry_rate, rtol=1e-12)
        np.testing.assert_allclose(a.occupancy, b.occupancy, rtol=1e-12)
    with pytest.raises(Exception, match="no session"):
        full.without(["s9"])


def test_sort_parts_is_the_stable_sort_of_the_joined_records():
    """collect_observations sorts the traced parts by cell without joining them: the same order as a stable
    argsort of the joined records (oracle), records of a cell in time order."""
    from dyngrid.hmm.observations import _sort_parts

    rng = np.random.default_rng(5)
    n_cells = 50
    sizes = [0, 17, 300, 1, 999]
    cells = [rng.integers(0, n_cells, n).astype(np.int32) for n in sizes]
    scans = [np.sort(rng.integers(0, 10_000, n)).astype(np.int32) for n in sizes]
    hits = [rng.integers(0, 2, n).astype(np.uint8) for n in sizes]
    jc, js, jh = (np.concatenate(a) for a in (cells, scans, hits))
    order = np.argsort(jc, kind="stable")
    offsets, scan, hit = _sort_parts(list(cells), list(scans), list(hits), n_cells)
    np.testing.assert_array_equal(scan, js[order])
    np.testing.assert_array_equal(hit, jh[order])
    np.testing.assert_array_equal(offsets, np.concatenate([[0], np.cumsum(np.bincount(jc, minlength=n_cells))]))
    assert scan.dtype == np.int32 and hit.dtype == np.uint8


def test_npz_keeps_transitions_and_the_changed_rule_uses_them(tmp_path: Path):
    """``transitions`` round-trips through the .npz; a cell with one counted change and rates at the prior is
    dynamic under "changed" only with the counts; a negative count is refused, naming the key."""
    dg = small_grid(2)
    dg.entry_rate[:] = 1e-7
    dg.exit_rate[:] = 1e-7
    dg.occupancy[:] = 0.5
    trans = np.zeros(dg.shape)
    trans[1, 2] = 1.0
    p = tmp_path / "dyn.npz"
    DynamicGrid(dg.entry_rate, dg.exit_rate, dg.occupancy, dg.resolution, dg.origin, dg.last_time,
                transitions=trans).save(p)
    back = load_dynamic(p)
    np.testing.assert_array_equal(back.transitions, trans)
    m = back.dynamic_mask(rule="changed")
    assert m[1, 2] and m.sum() == 1
    assert not dg.dynamic_mask(rule="changed").any()  # the same rates without counts
    assert back.dynamic_mask(rule="changed", min_transitions=2.0).sum() == 0
    bad = tmp_path / "neg.npz"
    with np.load(p) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["transitions"] = -trans
    np.savez(bad, **arrays)
    with pytest.raises(InputError, match="transitions"):
        load_dynamic(bad)
