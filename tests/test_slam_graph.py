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
               "--corrected-log", str(tmp_path / "c.log")])
    assert rc == 0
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
