"""``dyngrid localize`` with the lifelong methods: rbpf-hmm (--dynamic, --map-out, local-map stats),
mcl-tm and experience (--experiences, --min-experiences), and their one-line errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dyngrid.cli.main import main
from dyngrid.hmm.dynamic_grid import DynamicGrid
from dyngrid.io.carmen import write_scanlog
from dyngrid.io.mapserver import load_map, save_map

import naive_pf

COMMON = ["--particles", "150", "--beams", "45", "--alphas", "0.1,0.1,0.1,0.05",
          "--update-min-d", "0", "--update-min-a", "0", "--seed", "3"]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("life")
    gm = naive_pf.world_map()
    save_map(gm, d / "map.yaml")
    log, truth = naive_pf.simulate(gm, n_steps=40, seed=1)
    write_scanlog(d / "run.log", log)
    H, W = gm.shape
    qe = np.zeros((H, W))
    qe[H // 4: H // 2, W // 4: W // 2] = 2e-4  # a block of "parking" cells
    dg = DynamicGrid(qe, qe.copy(), np.full((H, W), 0.5), gm.resolution, gm.origin, last_time=0.0)
    dg.save(d / "dyn.npz")
    small = DynamicGrid(qe[:-3], qe[:-3].copy(), np.full((H - 3, W), 0.5), gm.resolution, gm.origin, 0.0)
    small.save(d / "small.npz")
    save_map(gm.with_prob(gm.prob[:-3]), d / "small_place.yaml")  # a map of the empty place on another grid
    (d / "exp").mkdir()
    save_map(gm, d / "exp" / "a.yaml")
    other = gm.prob.copy()
    other[:, : W // 2] = other[:, ::-1][:, : W // 2]  # a different place
    save_map(gm.with_prob(other), d / "exp" / "b.yaml")
    return d


def _run(d, *extra, name="a"):
    out, stats = d / f"{name}.tum", d / f"{name}.json"
    rc = main(["localize", str(d / "run.log"), "--map", str(d / "map.yaml"), "--out", str(out),
               "--stats", str(stats), *COMMON, *extra])
    return rc, out, stats


@pytest.mark.parametrize("weight,prior,static,clip", [("bz", "stationary", "map", 0.02), ("exact", "map", "map", 0.02),
                                                      ("marginal", "stationary", "map", 0.25),
                                                      ("bz", "learned", "map", 0.02),
                                                      ("objects", "stationary", "learned", 0.02),
                                                      ("objects", "stationary", "place", 0.02)])
def test_rbpf_hmm_tracks_and_writes_its_map(files, weight, prior, static, clip):
    """(The planted block is floor with π = 0.5 and no car: the exact hit/miss weight, which scores every
    crossed cell, needs the map prior there.)"""
    rc, out, stats = _run(files, "--method", "rbpf-hmm", "--dynamic", str(files / "dyn.npz"), "--weight", weight,
                          "--prior", prior, "--static-cells", static, "--prior-clip", str(clip),
                          *(["--static-map", str(files / "map.yaml")] if static == "place" else []),
                          "--map-out", str(files / f"cur_{weight}.yaml"), name=f"rb_{weight}")
    assert rc == 0
    s = json.loads(stats.read_text())
    assert s["success"] and s["rmse_m"] < 0.3
    assert s["config"]["rbpf"]["prior"] == prior and s["config"]["rbpf"]["weight"] == weight
    assert s["config"]["rbpf"]["static_source"] == static and s["config"]["rbpf"]["prior_clip"] == clip
    for key in ("local_map_cells_mean", "local_map_cells_max", "local_map_bytes_max", "peak_rss_mb"):
        assert key in s
    assert s["local_map_bytes_max"] == 150 * s["local_map_capacity"] * 8
    cur = load_map(files / f"cur_{weight}.yaml")
    assert cur.shape == load_map(files / "map.yaml").shape
    assert (files / f"cur_{weight}.png").exists()


@pytest.mark.parametrize("extra,policy", [((), "floor"), (("--mode", "global"), "compare"),
                                          (("--max-range-policy", "compare"), "compare"),
                                          (("--mode", "global", "--max-range-policy", "skip"), "skip")])
def test_rbpf_hmm_no_return_policy_follows_the_mode(files, extra, policy):
    """Without --max-range-policy RBPF-HMM floors the score of no-return readings in tracking and compares them
    in global localization (as dyngrid experiment); the option overrides both, and STATS.json records the
    policy the run used."""
    rc, _, stats = _run(files, "--method", "rbpf-hmm", "--dynamic", str(files / "dyn.npz"), *extra,
                        name=f"policy_{len(extra)}_{policy}")
    assert rc == 0
    s = json.loads(stats.read_text())
    assert s["config"]["rbpf"]["max_range_policy"] == policy
    assert s["config"]["resolved"]["--max-range-policy"]["value"] == policy


def test_learned_prior_notes_a_grid_learned_after_the_log(files, capsys):
    """``--prior learned`` on a grid whose data end after the log starts (today's log among the learning data)
    runs, but says so in one line; STATS.json records the gap (negative here)."""
    from dyngrid.hmm.dynamic_grid import load_dynamic

    dg = load_dynamic(files / "dyn.npz")
    dg.last_time = 1e10
    dg.save(files / "late.npz")
    rc, _, stats = _run(files, "--method", "rbpf-hmm", "--dynamic", str(files / "late.npz"), "--prior", "learned",
                        name="late")
    err = capsys.readouterr().err
    assert rc == 0 and "before the end of the grid's learning data" in err
    assert json.loads(stats.read_text())["config"]["rbpf"]["start_after_grid_s"] < 0
    rc, _, stats = _run(files, "--method", "rbpf-hmm", "--dynamic", str(files / "dyn.npz"), "--prior", "learned",
                        name="early")
    assert rc == 0 and "learning data" not in capsys.readouterr().err
    assert json.loads(stats.read_text())["config"]["rbpf"]["start_after_grid_s"] >= 0


def test_mcl_tm_and_experience(files):
    rc, _, stats = _run(files, "--method", "mcl-tm", name="tm")
    assert rc == 0 and json.loads(stats.read_text())["success"]
    rc, _, stats = _run(files, "--method", "experience", "--experiences", str(files / "exp"),
                        "--min-experiences", "2", name="ex")
    s = json.loads(stats.read_text())
    assert rc == 0 and s["experiences"]["a"] is True
    assert s["lost"] == (s["experiences_succeeded"] < 2)


@pytest.mark.parametrize("extra,needle", [
    (["--method", "rbpf-hmm"], "needs --dynamic"),
    (["--method", "rbpf-hmm", "--dynamic", "SMALL"], "dynamic grid is"),
    (["--method", "experience"], "needs --experiences"),
    (["--method", "mcl", "--map-out", "x.yaml"], "--map-out needs --method rbpf-hmm"),
    (["--method", "rbpf-hmm", "--dynamic", "DYN", "--static-cells", "place"], "go together"),
    (["--method", "rbpf-hmm", "--dynamic", "DYN", "--static-map", "MAP"], "go together"),
    (["--method", "rbpf-hmm", "--dynamic", "DYN", "--static-cells", "place", "--static-map", "SMALLMAP"],
     "small_place.yaml: shape: map of the empty place is 97 x 120"),
    (["--method", "rbpf-hmm", "--dynamic", "DYN", "--prior-clip", "0.5"], "prior_clip must lie in [0, 0.5)"),
])
def test_lifelong_errors_are_one_line(files, capsys, extra, needle):
    names = {"SMALL": "small.npz", "DYN": "dyn.npz", "MAP": "map.yaml", "SMALLMAP": "small_place.yaml"}
    extra = [str(files / names[e]) if e in names else e for e in extra]
    rc, _, _ = _run(files, *extra, name="err")
    err = capsys.readouterr().err.strip()
    assert rc == 1 and needle in err and "\n" not in err and "Traceback" not in err
