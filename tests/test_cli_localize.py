"""Smoke tests of ``dyngrid localize`` on a tiny synthetic map and log written with dyngrid's writers."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from dyngrid.cli.main import main
from dyngrid.io.carmen import write_scanlog
from dyngrid.io.mapserver import save_map
from dyngrid.io.tum import read_tum, write_tum

import naive_pf

COMMON = ["--particles", "200", "--beams", "45", "--alphas", "0.1,0.1,0.1,0.05",
          "--update-min-d", "0", "--update-min-a", "0", "--seed", "3"]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("loc")
    gm = naive_pf.world_map()
    save_map(gm, d / "map.yaml")
    log, truth = naive_pf.simulate(gm, n_steps=80, seed=1)
    write_scanlog(d / "run.log", log)
    write_tum(d / "truth.tum", log.timestamps, truth)
    return d, log, truth


def _run(d, *extra, name="a"):
    out, stats = d / f"{name}.tum", d / f"{name}.json"
    rc = main(["localize", str(d / "run.log"), "--map", str(d / "map.yaml"), "--out", str(out),
               "--stats", str(stats), *extra])
    return rc, out, stats


def test_tracking_from_truepos(files, capsys):
    d, log, truth = files
    rc, out, stats = _run(d, "--method", "mcl", "--mode", "tracking", *COMMON)
    assert rc == 0
    st = json.loads(stats.read_text())
    for k in ("update_ms_median", "update_ms_p90", "updates", "particles", "beams", "converged",
              "convergence_time", "rmse_m", "final_error_m", "final_error_rad", "success"):
        assert k in st
    assert st["particles"] == 200 and st["beams"] == 45 and st["updates"] == len(log)
    assert st["success"] and st["rmse_m"] < 0.2
    assert st["config"]["motion"]["alpha1"] == 0.1 and st["config"]["sensor"]["type"] == "BeamModel"
    t, p = read_tum(out)
    assert t.size == len(log)
    np.testing.assert_allclose(t, log.timestamps, atol=1e-6)
    assert np.max(np.hypot(*(p[:, :2] - truth[:, :2]).T)) < 0.6
    assert "RMSE" in capsys.readouterr().out


def test_reference_tum_and_init_and_rejection(files):
    d, log, truth = files
    rc, out, stats = _run(d, "--method", "static-rejection", "--mode", "tracking", "--init",
                          ",".join(str(v) for v in truth[0]), "--reference", str(d / "truth.tum"),
                          *COMMON, name="b")
    assert rc == 0
    st = json.loads(stats.read_text())
    assert st["reference_poses"] == len(log) and st["success"]
    assert 0.0 <= st["rejected_beam_fraction_mean"] < 0.2


def test_same_seed_same_output(files):
    d, _, _ = files
    _run(d, "--mode", "tracking", *COMMON, name="s1")
    _run(d, "--mode", "tracking", *COMMON, name="s2")
    assert (d / "s1.tum").read_text().splitlines()[1:] == (d / "s2.tum").read_text().splitlines()[1:]


def test_global_mode_reports_convergence(files):
    d, _, _ = files
    # plain MCL (--ess-target 0): 80 updates are too few for the default tempering, which keeps 60 % of the
    # effective particle set per scan; the default's global runs on real logs are in benchmarks/real_logs.py
    plain = ("--ess-target", "0")
    rc, out, stats = _run(d, "--mode", "global", "--particles", "3000", "--beams", "30", *plain, "--alphas",
                          "0.1,0.1,0.1,0.05", "--update-min-d", "0", "--update-min-a", "0", name="g")
    assert rc == 0
    st = json.loads(stats.read_text())
    assert st["converged"] and st["convergence_time"] is not None and st["success"]
    assert "injected_particles" not in st and st["config"]["recovery_alpha_fast"] == 0.0
    rc, _, stats = _run(d, "--mode", "global", "--particles", "3000", "--beams", "30", *plain, "--alphas",
                        "0.1,0.1,0.1,0.05", "--update-min-d", "0", "--update-min-a", "0", "--recovery",
                        "0.001,0.1", name="gr")
    st = json.loads(stats.read_text())
    assert rc == 0 and st["success"] and st["injected_particles"] >= 0
    assert (st["config"]["recovery_alpha_slow"], st["config"]["recovery_alpha_fast"]) == (0.001, 0.1)


@pytest.mark.parametrize("args, needle", [
    (["--init", "1,2"], "--init"),
    (["--init", "1,2,x"], "--init"),
    (["--method", "amcl"], "valid methods: experience, mcl, mcl-tm, rbpf-hmm, static-rejection"),
    (["--particles", "0"], "--particles"),
    (["--alphas", "0.1,0.1,0.1"], "--alphas"),
    (["--recovery", "0.1"], "--recovery must be 2"),
    (["--recovery", "0.1,0.01"], "recovery_alpha_slow < recovery_alpha_fast"),
])
def test_bad_options_give_one_line(files, capsys, args, needle):
    d, _, _ = files
    rc, _, _ = _run(d, *args, name="bad")
    err = capsys.readouterr().err.strip()
    assert rc == 1 and needle in err and "\n" not in err and "Traceback" not in err


def test_bad_files_give_one_line(files, capsys, tmp_path):
    d, _, _ = files
    bad = tmp_path / "bad.log"
    bad.write_text("FLASER 3 1.0 nan 1.0 0 0 0 0 0 0 1.0 host 1.0\n")
    rc = main(["localize", str(bad), "--map", str(d / "map.yaml"), "--init", "1,1,0", "--out",
               str(tmp_path / "x.tum"), "--stats", str(tmp_path / "x.json")])
    err = capsys.readouterr().err.strip()
    assert rc == 1 and "bad.log:1" in err and "\n" not in err
    rc = main(["localize", str(d / "run.log"), "--map", str(tmp_path / "none.yaml"), "--init", "1,1,0",
               "--out", str(tmp_path / "x.tum"), "--stats", str(tmp_path / "x.json")])
    assert rc == 1 and "none.yaml" in capsys.readouterr().err


def test_tracking_without_any_reference_needs_init(files, capsys, tmp_path):
    d, log, _ = files
    write_scanlog(tmp_path / "noref.log", dataclasses.replace(log, true_pose=None))
    rc = main(["localize", str(tmp_path / "noref.log"), "--map", str(d / "map.yaml"), "--out",
               str(tmp_path / "x.tum"), "--stats", str(tmp_path / "x.json")])
    assert rc == 1 and "--init" in capsys.readouterr().err


def test_help_is_cheap():
    with pytest.raises(SystemExit) as e:
        main(["localize", "--help"])
    assert e.value.code == 0


def test_bench_commands_write_json(tmp_path, capsys):
    out = tmp_path / "r.json"
    assert main(["bench", "resample", "--repeats", "3", "--json", str(out)]) == 0
    r = json.loads(out.read_text())
    assert [row["n"] for row in r["rows"]][:3] == [1000, 3000, 10000]
    assert all(row["kernel_cpu_ms_median"] >= 0 for row in r["rows"])  # figures only: no timing asserts
    out = tmp_path / "f.json"
    assert main(["bench", "filter", "--synthetic", "--no-amcl", "--particles", "300", "--beams", "60",
                 "--scans", "4", "--json", str(out)]) == 0
    f = json.loads(out.read_text())
    assert f["particles"] == 300 and f["beams"] == 60 and f["scans_timed"] == 4
    assert f["dyngrid"]["update_ms_median"] > 0 and f["dyngrid"]["final_error_m"] < 0.5
    assert "office" in capsys.readouterr().out
