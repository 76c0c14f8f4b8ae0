"""Log-odds mapping with known poses on a planted box room, against a plain-Python Table 9.1 oracle."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dyngrid.errors import InputError, OptionError
from dyngrid.grid.traversal import GridGeometry
from dyngrid.io.scanlog import LaserConfig, ScanLog
from dyngrid.mapping.occupancy import MappingOptions, build_occupancy_map

# xmin, xmax, ymin, ymax [m]; off the cell edges so that every end point has one unambiguous cell
ROOM = (0.02, 5.98, 0.03, 3.97)


def box_ranges(poses, angles, room=ROOM):
    """Exact range from each pose to the inside of the walls of an axis-aligned room."""
    xmin, xmax, ymin, ymax = room
    th = poses[:, 2:3] + angles[None, :]
    c, s = np.cos(th), np.sin(th)
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = np.where(c > 0, (xmax - poses[:, 0:1]) / c, np.where(c < 0, (xmin - poses[:, 0:1]) / c, np.inf))
        ty = np.where(s > 0, (ymax - poses[:, 1:2]) / s, np.where(s < 0, (ymin - poses[:, 1:2]) / s, np.inf))
    return np.minimum(tx, ty)


def room_log(n=40, nb=181, max_range=5.0, seed=0):
    rng = np.random.default_rng(seed)
    poses = np.column_stack([rng.uniform(0.8, 5.2, n), rng.uniform(0.8, 3.2, n), rng.uniform(-np.pi, np.pi, n)])
    laser = LaserConfig(nb, -np.pi / 2, np.pi / (nb - 1), max_range)
    z = box_ranges(poses, laser.angles)
    z = np.where(z >= max_range, max_range, z)  # no return
    return ScanLog(timestamps=np.arange(n, dtype=float) * 0.1, ranges=z, odom=poses.copy(),
                   pose=poses.copy(), laser=laser, true_pose=poses.copy())


# ------------------------------------------------------------------------------------------------ oracle
def oracle_map(log, geom, opt, max_range, miss_range):
    """Table 9.1 in plain Python: per scan, per beam, the cells whose square the segment crosses (sampled
    finely along the beam, far from cell edges only), hit cell wins; clamped log-odds."""
    W, H, r = geom.width, geom.height, geom.resolution
    lo = np.full(W * H, opt.l_0)
    seen = np.zeros(W * H, bool)
    for i in range(len(log)):
        x, y, th0 = log.pose[i]
        hits, misses = set(), set()
        for b, a in enumerate(log.laser.angles):
            z = log.ranges[i, b]
            L = miss_range if z >= max_range else z
            th = th0 + a
            ts = np.linspace(0.0, L, int(L / r * 50) + 2)
            px = (x + ts * np.cos(th) - geom.origin_x) / r
            py = (y + ts * np.sin(th) - geom.origin_y) / r
            ix, iy = np.floor(px).astype(int), np.floor(py).astype(int)
            inside = (ix >= 0) & (ix < W) & (iy >= 0) & (iy < H)
            cells = iy * W + ix
            if z < max_range:
                end = cells[-1]
                if inside[-1]:
                    hits.add(int(end))
                sel = inside & (cells != end)
            else:
                sel = inside
            misses |= set(cells[sel].tolist())
        for c in misses - hits:
            lo[c] = np.clip(lo[c] + opt.l_free - opt.l_0, opt.l_min, opt.l_max)
            seen[c] = True
        for c in hits:
            lo[c] = np.clip(lo[c] + opt.l_occ - opt.l_0, opt.l_min, opt.l_max)
            seen[c] = True
    return lo, seen


def test_box_room_matches_oracle_and_planted_walls():
    log = room_log(n=12, nb=61)
    geom = GridGeometry(70, 50, 0.1, -0.5, -0.5)
    opt = MappingOptions(resolution=0.1, max_range=5.0, miss_range=2.0)
    gm = build_occupancy_map(log, poses="pose", options=opt, geometry=geom)
    lo, seen = oracle_map(log, geom, opt, 5.0, 2.0)
    p_oracle = np.where(seen, 1 - 1 / (1 + np.exp(lo)), np.nan).reshape(50, 70)
    same = np.isfinite(p_oracle) == np.isfinite(gm.prob)
    # dense sampling can only miss cells a beam merely clips: allow a few disagreements in which cells
    # were observed, and require equality of the log-odds where both saw the cell with the same verdicts
    assert same.mean() > 0.995
    both = np.isfinite(p_oracle) & np.isfinite(gm.prob)
    close = np.isclose(gm.prob[both], p_oracle[both], atol=1e-6)
    assert close.mean() > 0.99


def test_box_room_walls_occupied_interior_free_outside_unknown():
    log = room_log(n=60, nb=181)
    gm = build_occupancy_map(log, options=MappingOptions(resolution=0.05, max_range=5.0, margin=0.5))
    # walls: the cells containing x = 5.98 (right wall) along y in [1, 3]
    ys = np.linspace(1.0, 3.0, 21)
    ix, iy = gm.world_to_cell(np.column_stack([np.full_like(ys, 5.98), ys]))
    assert (gm.prob[iy, ix] > 0.65).all()
    # interior: free
    ix, iy = gm.world_to_cell(np.array([[3.0, 2.0], [1.5, 1.5], [4.5, 3.0]]))
    assert (gm.prob[iy, ix] < 0.2).all()
    # outside the room (behind the walls): never observed
    ix, iy = gm.world_to_cell(np.array([[6.3, 2.0], [3.0, 4.3], [-0.3, 2.0]]))
    assert np.isnan(gm.prob[iy, ix]).all()
    # automatic bounds cover the room plus the margin
    xmin, xmax, ymin, ymax = gm.extent
    assert xmin <= -0.5 + 1e-9 and xmax >= 6.5 - 1e-9 and ymin <= -0.5 + 1e-9 and ymax >= 4.5 - 1e-9


def test_true_pose_and_nan_rows():
    log = room_log(n=20)
    bad = log.pose.copy()
    bad[:, 0] += 0.7  # wrong "corrected" poses: the true poses must be the ones used
    tp = log.pose.copy()
    tp[::4] = np.nan  # scans without TRUEPOS are skipped
    log2 = ScanLog(log.timestamps, log.ranges, log.odom, bad, log.laser, true_pose=tp)
    opt = MappingOptions(resolution=0.1, max_range=5.0)
    geom = GridGeometry(70, 50, 0.1, -0.5, -0.5)
    a = build_occupancy_map(log2, poses="true", options=opt, geometry=geom)
    b = build_occupancy_map(log.subset(np.isfinite(tp[:, 0])), poses="pose", options=opt, geometry=geom)
    np.testing.assert_array_equal(np.isnan(a.prob), np.isnan(b.prob))
    np.testing.assert_allclose(a.prob[np.isfinite(a.prob)], b.prob[np.isfinite(b.prob)])


def test_errors():
    log = room_log(n=3)
    nolog = ScanLog(log.timestamps, log.ranges, log.odom, log.pose, log.laser, source="x.log")
    with pytest.raises(InputError, match="TRUEPOS"):
        build_occupancy_map(nolog, poses="true")
    with pytest.raises(OptionError):
        build_occupancy_map(log, poses="slam")
    with pytest.raises(OptionError):
        MappingOptions(resolution=-1)


def test_cli_map_roundtrip(tmp_path: Path):
    from dyngrid.cli.main import main
    from dyngrid.io.carmen import write_scanlog
    from dyngrid.io.mapserver import load_map

    log = room_log(n=30)
    path = tmp_path / "room.log"
    write_scanlog(path, log)
    out = tmp_path / "room.yaml"
    png = tmp_path / "room.png"
    rc = main(["map", str(path), "--out", str(out), "--resolution", "0.1", "--poses", "true",
               "--max-range", "5", "--png", str(png)])
    assert rc == 0 and out.exists() and png.exists()
    gm = load_map(out)
    assert abs(gm.resolution - 0.1) < 1e-12
    ix, iy = gm.world_to_cell(np.array([[3.0, 2.0], [5.98, 2.0]]))
    assert gm.free_mask()[iy[0], ix[0]] and gm.occupied_mask()[iy[1], ix[1]]
    # a log without TRUEPOS asked for true poses: one clear line, exit 1
    log_nt = ScanLog(log.timestamps, log.ranges, log.odom, log.pose, log.laser)
    p2 = tmp_path / "nt.log"
    write_scanlog(p2, log_nt)
    assert main(["map", str(p2), "--out", str(tmp_path / "x.yaml"), "--poses", "true"]) == 1
