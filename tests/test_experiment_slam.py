"""Sec. 6.1 comparison (``dyngrid experiment slam``): SLAM over the joined day and the maps at two hours."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dyngrid.errors import InputError, OptionError
from dyngrid.experiments.slam import run_slam_comparison, spot_verdicts, true_relations, warp_truth
from dyngrid.grid.gridmap import GridMap
from dyngrid.grid.traversal import GridGeometry
from dyngrid.metrics.relations import relation_error


def test_true_relations_on_a_planted_path():
    """A straight path at 0.1 m per scan: one relation per metre, each δ* = (1 m, 0, 0); the truth scores 0
    and a trajectory 2 % too long scores 0.02 m per relation."""
    t = np.arange(101) * 0.2
    p = np.column_stack([np.arange(101) * 0.1, np.zeros(101), np.zeros(101)])
    rel = true_relations(t, p, step=1.0)
    assert len(rel) == 10
    np.testing.assert_allclose(rel.delta, [[1.0, 0.0, 0.0]] * 10, atol=1e-9)
    assert relation_error(t, p, rel).trans_mean == pytest.approx(0.0, abs=1e-12)
    assert relation_error(t, p * [1.02, 1, 1], rel).trans_mean == pytest.approx(0.02, abs=1e-9)
    with pytest.raises(InputError):
        true_relations(t[:1], p[:1])


def test_warp_truth_follows_the_alignment():
    """A ground-truth map with one occupied cell, seen through a SLAM frame shifted by (6 m, 0) and turned by
    90°: the warped truth marks exactly the cell whose centre maps onto it."""
    prob = np.zeros((20, 20), np.float32)
    prob[5, 12] = 1.0  # centre (12.5, 5.5) × 0.5 m = (6.25, 2.75) m
    gt = GridMap(prob, 0.5, (0.0, 0.0, 0.0))
    geom = GridGeometry(20, 20, 0.5, -5.0, -5.0)
    align = np.array([6.0, 0.0, np.pi / 2])  # world = R(90°)·p + (6, 0)
    w = warp_truth(gt, geom, align)
    iy, ix = np.nonzero(w)
    assert len(ix) == 1
    px = -5.0 + (ix[0] + 0.5) * 0.5
    py = -5.0 + (iy[0] + 0.5) * 0.5
    wx, wy = 6.0 - py, px  # R(90°)·(px, py) + (6, 0)
    assert (int(wx // 0.5), int(wy // 0.5)) == (12, 5)


def test_spot_verdicts_count_seen_and_occupied_cells():
    """Three planted spots: one seen with a 6-cell car outline, one seen and empty, one not seen enough."""
    ids = np.full((10, 30), -1)
    ids[:, 0:10], ids[:, 10:20], ids[:, 20:30] = 0, 1, 2
    seen = np.zeros((10, 30), bool)
    seen[:3, 0:20] = True           # 30 cells of spots 0 and 1
    seen[0, 20:30] = True           # 10 cells of spot 2 (< 20)
    prob = np.full((10, 30), 0.2)
    prob[5, 0:6] = 0.9              # spot 0: a car outline (seen or not, the map shows it)
    prob[5, 10:14] = 0.9            # spot 1: 4 cells, below 5
    prob[0, 20:30] = np.nan         # unknown is not occupied
    observed, shown = spot_verdicts(prob, ids, seen, 3)
    assert observed.tolist() == [True, True, False]
    assert shown.tolist() == [True, False, False]


@pytest.fixture(scope="module")
def tiny_day(tmp_path_factory):
    """Three sessions of the built-in parking lot, about 20 s each (as in test_experiments)."""
    from dyngrid.sim.day import parking_world, simulate_day

    d = tmp_path_factory.mktemp("slamday")
    simulate_day(parking_world(sessions=3, duration=20.0), d, seed=3)
    return d


def test_slam_comparison_end_to_end_and_resume(tiny_day, tmp_path):
    man = json.loads((tiny_day / "manifest.json").read_text())
    first, last = man["sessions"][0]["name"], man["sessions"][-1]["name"]
    lines = []
    s = run_slam_comparison(tiny_day, tmp_path, methods=("graph",), at=(first, last),
                            progress=lines.append)
    out = tmp_path / "slam"
    for f in ("graph.tum", "graph.json", "summary.json", "slam.md", "fig6.png", "occupancy_graph.yaml",
              "dynamic_graph.npz", "occupancy_truepos.yaml", "dynamic_truepos.npz"):
        assert (out / f).exists(), f
    for m in ("graph",):  # RBPF SLAM on the lot: see the README (it does not keep track there)
        a = s["methods"][m]["ate"]
        assert a["n_matched"] == s["scans"] and np.isfinite(a["rmse"])
        # no bound on the error here: on this tiny day (~30 end points within 15 m per scan, cars and
        # pedestrians moving) graph SLAM's error depends on the machine's floating point and can exceed the
        # odometry's (docs/slam.md, "Sparse scenes with moving objects")
    assert s["odometry"]["ate"]["n_matched"] == s["scans"]
    assert [mp["from"] for mp in s["maps"]] == ["graph", "truepos"]
    # the paper's claim (Fig. 6) on the true trajectory: the dynamic grid judges at least as many of the
    # observed spots right as the standard occupancy grid at both hours (measured 1.00 vs 0.97, 0.87 vs 0.71)
    for r in s["maps"][1]["rows"]:
        assert r["spots_dynamic_correct"] >= r["spots_standard_correct"], r
    rows = {r["session"]: r for r in s["maps"][0]["rows"]}
    assert set(rows) == {first, last}
    for name, r in rows.items():
        k = [x["name"] for x in man["sessions"]].index(name)
        assert r["spots_occupied"] <= min(r["spots_observed"], sum(man["spots"]["occupancy"][k]))
        assert r["cells_seen"] > 1000
        for g in ("dynamic", "standard", "clamped"):
            assert 0.0 <= r[f"cells_{g}_correct"] <= 1.0
            if r["spots_observed"]:
                n_wrong = r[f"spots_{g}_missed_cars"] + r[f"spots_{g}_ghost_cars"]
                assert r[f"spots_{g}_correct"] == pytest.approx(1 - n_wrong / r["spots_observed"])
    # resume: a second call reuses both SLAM results (no "running" line) and reproduces the summary
    again = []
    s2 = run_slam_comparison(tiny_day, tmp_path, methods=("graph",), at=(first, last),
                             progress=again.append)
    assert not any("running" in ln for ln in again) and any("reusing" in ln for ln in again)
    assert s2["maps"] == s["maps"]
    assert s2["methods"]["graph"]["ate"] == s["methods"]["graph"]["ate"]


def test_slam_comparison_option_errors(tiny_day, tmp_path):
    with pytest.raises(OptionError, match="unknown SLAM method"):
        run_slam_comparison(tiny_day, tmp_path, methods=("icp",))
    with pytest.raises(OptionError, match="no session"):
        run_slam_comparison(tiny_day, tmp_path, methods=("graph",), at=("03:00",))
    with pytest.raises(OptionError, match="map_from"):
        run_slam_comparison(tiny_day, tmp_path, methods=("graph",), map_from="rbpf")
    with pytest.raises(InputError, match="manifest"):
        run_slam_comparison(tmp_path, tmp_path, methods=("graph",))


def test_cli_experiment_slam_bad_method_is_one_line(tiny_day, tmp_path, capsys):
    from dyngrid.cli.main import main

    assert main(["experiment", "slam", "--data", str(tiny_day), "--out", str(tmp_path),
                 "--methods", "icp"]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown SLAM method" in err[0]
