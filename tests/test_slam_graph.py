"""Graph SLAM on a simulated loop (planted truth), on the real logs (slow), and the CLI."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from naive_slam import loop_log  # noqa: E402

from dyngrid.geometry import ominus  # noqa: E402
from dyngrid.metrics.ate import ate  # noqa: E402
from dyngrid.slam.graph import GraphSlamOptions, graph_slam  # noqa: E402





@pytest.fixture(scope="module")
def sim():
    return loop_log(seed=0)


def _rel_err(est, truth, k=5):
    e = ominus(ominus(truth[:-k], truth[k:]), ominus(est[:-k], est[k:]))
    return np.hypot(e[:, 0], e[:, 1])


def test_graph_slam_closes_the_simulated_loop(sim):
    log, truth = sim
    res = graph_slam(log)
    st = res.stats
    assert st["accepted"] >= 5 and st["loop_edges"] == st["accepted"]
    assert st["hypotheses"] == st["accepted"] + st["rejected"]
    a_slam = ate(log.timestamps, res.poses, log.timestamps, truth)
    a_odom = ate(log.timestamps, log.odom, log.timestamps, truth)
    assert a_odom.rmse > 0.5            # the planted odometry error is large ...
    assert a_slam.rmse < 0.05           # ... and SLAM removes it (planted truth, 5 cm)
    assert np.mean(_rel_err(res.poses, truth)) < 0.02
    # every accepted loop edge joins nodes far apart along the path
    loops = res.edges[res.loop]
    assert np.all(loops[:, 1] - loops[:, 0] >= 2)
    # With the incremental matcher off the graph is odometry plus loop closures: SCGP-verified closures
    # must remove most of the planted odometry drift.
    res_odo = graph_slam(log, GraphSlamOptions(incremental=False, final_refine=False))
    a_odo_loops = ate(log.timestamps, res_odo.poses, log.timestamps, truth)
    assert res_odo.stats["accepted"] >= 5
    assert a_odo_loops.rmse < 0.3 * a_odom.rmse, (a_odo_loops.rmse, a_odom.rmse)


def test_cli_slam_and_evaluate(tmp_path, sim):
    from dyngrid.cli.main import main
    from dyngrid.io.carmen import read_scanlog, write_scanlog
    from dyngrid.io.relations import write_relations
    from dyngrid.io.tum import read_tum, write_tum

    log, truth = sim
    log, truth = log.subset(slice(0, 120)), truth[:120]
    logp = tmp_path / "sim.log"
    write_scanlog(logp, log)
    out = tmp_path / "t.tum"
    rc = main(["slam", str(logp), "--out", str(out), "--map-out", str(tmp_path / "m.yaml"),
               "--png", str(tmp_path / "m.png"), "--stats", str(tmp_path / "s.json"),
               "--corrected-log", str(tmp_path / "c.log"), "--report", str(tmp_path / "r.json")])
    assert rc == 0
    rep = json.loads((tmp_path / "r.json").read_text())
    assert rep["closures_accepted"] == json.loads((tmp_path / "s.json").read_text())["stats"]["accepted"]
    assert rep["laser"]["beams"] == 180 and len(rep["edges"]) > 10
    t, p = read_tum(out)
    assert len(t) == len(log)
    assert (tmp_path / "m.pgm").exists() and (tmp_path / "m.png").stat().st_size > 1000
    s = json.loads((tmp_path / "s.json").read_text())
    assert s["stats"]["nodes"] > 10
    c = read_scanlog(tmp_path / "c.log")
    np.testing.assert_allclose(c.pose, p, atol=1e-5)
    idx = np.arange(0, len(truth) - 5, 7)
    write_relations(tmp_path / "r.rel", [log.stamp_strings[i] for i in idx],
                    [log.stamp_strings[i + 5] for i in idx], ominus(truth[idx], truth[idx + 5]))
    write_tum(tmp_path / "ref.tum", log.timestamps, truth)
    assert main(["evaluate", str(out), "--relations", str(tmp_path / "r.rel"),
                 "--reference", str(tmp_path / "ref.tum"), "--json"]) == 0
    assert main(["evaluate", str(out)]) == 1  # neither --relations nor --reference
    assert main(["slam", str(logp), "--out", str(out), "--max-scans", "1"]) == 1


@pytest.mark.slow
@pytest.mark.data
@pytest.mark.parametrize("name,limit", [("intel-lab/intel", 0.031), ("fr079/fr079", 0.056)])
def test_real_data_relation_error(name, limit, shared_data):
    d = shared_data
    from dyngrid.io.carmen import read_scanlog
    from dyngrid.io.relations import read_relations
    from dyngrid.metrics.relations import relation_error

    log = read_scanlog(d / f"{name}.clf.bz2")
    res = graph_slam(log)
    err = relation_error(log.timestamps, res.poses, read_relations(d / f"{name}.relations"))
    assert err.n_matched == err.n_relations
    assert err.trans_mean <= limit
    assert res.stats["t_total"] > 0


def test_graph_slam_holds_on_reversed_and_jumping_odometry(sim):
    """Planted truth: the simulated loop with its odometry reversed in stretches, heading noise and 0.4 m jumps.
    Scan matching with the constant-velocity fallback follows the truth; the odometry check counts the
    reversals and warns."""
    from dyngrid.slam.graph import odometry_warning
    from dyngrid.slam.variants import corrupt_odometry

    log, truth = sim
    bad = corrupt_odometry(log, seed=1, stretches=6, stretch_s=1.0, heading_sigma=0.03, jumps=4, jump=0.4)
    res = graph_slam(bad)
    a = ate(bad.timestamps, res.poses, bad.timestamps, truth)
    assert a.rmse < 0.05, a.rmse
    assert np.mean(_rel_err(res.poses, truth)) < 0.02
    o = res.odometry
    assert o["reversals"] >= 6 * 5 and o["unreliable"]
    # the warning's level is the error model's: more disagreements than a Gaussian with its σ explains
    assert o["reversals"] + o["jumps"] > o["expected_fraction"] * o["matched"]
    assert "odometry looks unreliable" in odometry_warning(res)
    # the clean log does not warn
    clean = graph_slam(log, GraphSlamOptions(loop_closing=False, final_refine=False))
    assert odometry_warning(clean) is None
    assert clean.odometry["reversals"] + clean.odometry["jumps"] <= clean.odometry["expected_fraction"] * len(log)


def test_consistency_report_matches_the_graph(sim):
    from dyngrid.slam.graph import consistency_report

    log, truth = sim
    opt = GraphSlamOptions()
    res = graph_slam(log, opt)
    rep = consistency_report(res, log, opt)
    assert rep["closures_accepted"] == res.stats["accepted"] == sum(c["scgp_accepted"] for c in rep["closures"])
    assert rep["hypotheses"] == len(rep["closures"]) == res.stats["hypotheses"]
    assert rep["scgp_rejected"] == sum(not c["scgp_accepted"] for c in rep["closures"])
    assert len(rep["edges"]) == len(res.edges)
    acc = [c for c in rep["closures"] if c["scgp_accepted"]]
    # every closure here is true: none switched off, each residual within a few sigma
    assert rep["closures_switched_off"] == 0 and not any(c["switched_off"] for c in acc)
    assert max(c["chi2"] for c in acc) < opt.dcs_phi
    # each accepted closure's stored residual is its edge's final error
    c = acc[0]
    m = [k for k in range(len(res.edges)) if res.loop[k] and tuple(res.edges[k]) == (c["node_a"], c["node_b"])][0]
    np.testing.assert_allclose(c["error"], res.edge_error[m])
    assert rep["laser"]["beams"] == 180 and abs(rep["laser"]["fov_deg"] - 179.0) < 1e-9
    assert abs(rep["laser"]["scan_rate_hz"] - 10.0) < 1e-6 and rep["laser"]["max_range"] == 30.0
    # the truth agrees: the accepted closures' measurements are within 10 cm of the true relative poses
    for c in acc:
        zt = ominus(truth[c["scan_a"]], truth[c["scan_b"]])
        assert np.hypot(*(zt[:2] - ominus(res.node_poses[c["node_a"]], res.node_poses[c["node_b"]])[:2])) < 0.1
