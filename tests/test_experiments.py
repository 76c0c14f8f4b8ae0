"""Experiment harness: protocol, seeds, scoring, CSV resume, pool / Dask identity, kill-and-restart, reports.

The integration tests run reduced experiments on a tiny simulated day (3 sessions of ~20 s) with few
particles; the paper-sized settings are only checked as data (they take hours, see experiments/README.md).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import naive_experiments as naive
from dyngrid.errors import InputError, OptionError
from dyngrid.experiments import execute as ex
from dyngrid.experiments import paper, report
from dyngrid.experiments.plan import plan_experiment, resolve_spec, run_experiment
from dyngrid.experiments.protocol import LOOSE, TIGHT, ExperimentSpec, default_spec, run_seed
from dyngrid.experiments.runs import COLUMNS, MethodUnavailable, check_method, make_tasks, score, update_schedule
from dyngrid.pf.runner import RunResult

REPO = Path(__file__).resolve().parents[1]
PY = sys.executable

#: the reduced setting of the integration tests
SMALL = {"runs": 2, "particles_global": 60, "particles_tracking": 30, "tracking_steps": 6, "global_steps": 8}


@pytest.fixture(scope="module")
def tiny_day(tmp_path_factory):
    """Three sessions of the built-in parking lot, about 20 s each."""
    from dyngrid.sim.day import parking_world, simulate_day

    d = tmp_path_factory.mktemp("day")
    simulate_day(parking_world(sessions=3, duration=20.0), d, seed=3)
    return d


# ------------------------------------------------------------------------------------------ protocol
def test_paper_defaults():
    g, t = default_spec("global"), default_spec("tracking")
    assert (g.particles("global"), t.particles("tracking")) == (10_000, 500)
    assert g.runs == t.runs == 100
    assert t.tracking_steps == 100 and t.init_cov == (1.0, 1.0, 0.5)
    assert (LOOSE.max_error_m, LOOSE.max_error_rad, TIGHT.max_error_m, TIGHT.max_error_rad) == (1.0, 0.5, 0.2, 0.1)
    assert (g.max_det_xy, g.max_var_theta, g.min_travel_m, g.occ_thresh, g.d_c) == (0.5, 0.3, 0.2, 0.6, 1.0)
    assert set(default_spec("tracking").methods) == {"mcl-gt", "rbpf-hmm", "mcl-s", "mcl-tm"}
    assert set(default_spec("global").methods) == {"mcl-gt", "rbpf-hmm", "mcl-s", "mcl-tm"}
    assert set(default_spec("rejection").methods) == {"static-rejection", "static-robust", "mcl-s", "rbpf-hmm"}
    assert default_spec("memory").modes == ("global", "tracking")


def test_spec_validation():
    with pytest.raises(OptionError, match="unknown method 'amcl'"):
        ExperimentSpec("tracking", methods=("amcl",))
    with pytest.raises(OptionError, match="unknown experiment"):
        default_spec("slam")
    with pytest.raises(OptionError, match="runs must be"):
        resolve_spec("tracking", {"runs": 0})
    with pytest.raises(OptionError, match="listed twice"):
        resolve_spec("tracking", {"methods": ["mcl-s", "mcl-s"]})
    # the names experiment configurations were written with before (rbpf_*) read as the current ones
    with pytest.raises(OptionError, match="prior must be"):
        resolve_spec("tracking", {"rbpf_prior": "m0"})
    with pytest.raises(OptionError, match="unknown weight 'robust'"):
        resolve_spec("tracking", {"rbpf_weight": "robust"})
    # the default RBPF-HMM set: marginal weight, changed cells, the start each history knows
    spec = resolve_spec("tracking", {})
    assert (spec.prior, spec.weight, spec.dynamic_rule) == ("smoothed", "marginal", "changed")
    assert resolve_spec("tracking", {"history": "earlier"}).prior == "learned"
    assert resolve_spec("tracking", {"history": "earlier", "prior": "stationary"}).prior == "stationary"
    with pytest.raises(OptionError, match="prior smoothed needs history all"):
        resolve_spec("tracking", {"history": "earlier", "prior": "smoothed"})
    assert resolve_spec("tracking", {"rbpf_weight": "joint", "rbpf_static": "place"}).static_source == "place"


@given(st.integers(0, 2**31), st.text(min_size=1, max_size=12), st.integers(0, 10**6))
@settings(max_examples=50, deadline=None)
def test_run_seed_is_stable_and_63_bit(base, session, run):
    s = run_seed(base, session, run)
    assert s == run_seed(base, session, run)
    assert 0 <= s < 2**63
    assert s != run_seed(base, session, run + 1)


def test_run_seed_known_value():
    # sha256("0/s01/0")[:8] little-endian, masked to 63 bits: fixed across machines and Python versions
    import hashlib

    want = int.from_bytes(hashlib.sha256(b"0/s01/0").digest()[:8], "little") & (2**63 - 1)
    assert run_seed(0, "s01", 0) == want


def test_same_seed_for_every_method_and_experiment():
    from dyngrid.experiments.prepare import DaySession, PreparedDay

    day = PreparedDay("d", "x", (DaySession("a", "a.log", None), DaySession("b", "b.log", None)), None, None,
                      (), (), 0.1)
    spec = resolve_spec("rejection", {"runs": 3})
    tasks = make_tasks(spec, day)
    assert len(tasks) == 3 * 2 * 4
    by = {}
    for t in tasks:
        by.setdefault((t.session, t.run), set()).add(t.seed)
    assert all(len(v) == 1 for v in by.values())
    tr = {(t.session, t.run): t.seed for t in make_tasks(resolve_spec("tracking", {"runs": 3}), day)}
    assert all(tr[k] == next(iter(v)) for k, v in by.items())
    # run-major order: the first block covers every session and method once
    assert {(t.session, t.method) for t in tasks[:8]} == {(s, m) for s in "ab" for m in spec.methods}


def test_unknown_or_missing_method_is_named():
    with pytest.raises(OptionError, match="unknown method"):
        check_method("nope")
    from dyngrid import methods

    saved = dict(methods._REGISTRY)
    try:
        methods._REGISTRY.pop("static-robust")
        with pytest.raises(MethodUnavailable, match="method static-robust is not available"):
            check_method("static-robust")
    finally:
        methods._REGISTRY.clear()
        methods._REGISTRY.update(saved)


# ------------------------------------------------------------------------------------------ schedule, score
@given(st.lists(st.tuples(st.floats(-0.2, 0.2), st.floats(-0.2, 0.2), st.floats(-0.3, 0.3)), min_size=1,
                max_size=60), st.floats(0.0, 0.3), st.floats(0.0, 0.3))
@settings(max_examples=60, deadline=None)
def test_update_schedule_matches_oracle(steps, min_d, min_a):
    odom = np.cumsum(np.array(steps), axis=0)
    odom[:, 2] = np.pi - np.mod(np.pi - odom[:, 2], 2 * np.pi)
    got = update_schedule(odom, 0, len(odom), min_d, min_a).tolist()
    assert got == naive.update_schedule(odom, 0, len(odom), min_d, min_a)


def _result(d, a, converged=True, confirmed=0.0, dt=0.2):
    n = len(d)
    t = 100.0 + dt * np.arange(n)
    have = np.isfinite(d)
    last = int(np.flatnonzero(have)[-1])
    stats = {"converged": converged, "convergence_time": 0.0 if converged else None,
             "convergence_confirmed_time": confirmed if converged else None,
             "final_error_m": float(d[last]), "final_error_rad": float(a[last])}
    return RunResult(t, np.zeros((n, 3)), stats, np.arange(n), np.asarray(d, float), np.asarray(a, float))


def test_score_tracking_mean_error_rule():
    spec = default_spec("tracking")
    d = np.array([0.1, 0.3, 1.5, 0.2])  # mean 0.525 < 1 m although one scan is 1.5 m off
    a = np.array([0.01, 0.02, 0.03, 0.04])
    r = score(_result(d, a), "tracking", spec)
    assert r["success"] and not r["failure"] and not r["success_tight"]
    assert r["error_m"] == pytest.approx(d.mean(), abs=1e-12)
    assert r["err2_mean"] == pytest.approx(np.mean(d**2), abs=1e-12)
    assert r["err2_var"] == pytest.approx(np.var(d**2), abs=1e-12)
    assert r["err_n"] == 4
    r = score(_result(d / 10, a), "tracking", spec)
    assert r["success_tight"]  # mean 0.0525 m, 0.025 rad
    r = score(_result(d, a + 0.6), "tracking", spec)
    assert r["failure"]  # heading mean ≥ 0.5 rad


def test_score_global_after_convergence():
    spec = default_spec("global")
    d = np.array([5.0, 4.0, 0.5, 0.3, np.nan, 0.1])
    a = np.array([1.0, 1.0, 0.05, 0.02, np.nan, 0.01])
    r = score(_result(d, a, confirmed=0.4), "global", spec)  # confirmed at scan 2
    assert r["success"] and r["success_tight"]
    assert r["conv_error_m"] == 0.5
    use = np.array([0.5, 0.3, 0.1])
    assert r["err2_mean"] == pytest.approx(np.mean(use**2), abs=1e-12) and r["err_n"] == 3
    r = score(_result(d, a, converged=False), "global", spec)
    assert r["failure"] and r["err_n"] == 0 and r["err2_mean"] is None
    d2 = d.copy()
    d2[-1] = 1.2  # final estimate 1.2 m off: failure even though converged
    assert score(_result(d2, a, confirmed=0.4), "global", spec)["failure"]


@given(st.lists(st.lists(st.floats(0, 5), min_size=1, max_size=20), min_size=1, max_size=8))
@settings(max_examples=60, deadline=None)
def test_pooled_equals_concatenation(runs):
    rows = []
    for s in runs:
        e2 = np.asarray(s) ** 2
        rows.append({"err_n": e2.size, "err2_mean": float(e2.mean()), "err2_var": float(e2.var())})
    m, v, n = report.pooled(rows)
    mo, vo, no = naive.pooled_squared_errors(runs)
    assert n == no
    assert m == pytest.approx(mo, rel=1e-9, abs=1e-12)
    assert v == pytest.approx(vo, rel=1e-7, abs=1e-9)


def test_experience_curve():
    rows = [{"method": "experience", "experiences": 4, "exp_ok_loose": k, "exp_ok_tight": max(k - 2, 0)}
            for k in (4, 3, 3, 1, 0, 2)]
    ns, fail, n = report.experience_curve(rows, "loose")
    assert n == 6 and ns.tolist() == [1, 2, 3, 4]
    ok = [r["exp_ok_loose"] for r in rows]
    assert fail.tolist() == [naive.experience_failure(ok, k) for k in ns]
    _, fail_t, _ = report.experience_curve(rows, "tight")
    assert np.all(fail_t >= fail)
    # the ground-truth-map variant is a separate curve
    gt = [dict(r, method="experience-gt", exp_ok_loose=4) for r in rows]
    assert report.experience_curve(rows + gt, "loose")[1].tolist() == fail.tolist()
    ns_gt, fail_gt, n_gt = report.experience_curve(rows + gt, "loose", "experience-gt")
    assert n_gt == 6 and fail_gt.tolist() == [0.0] * 4


# ------------------------------------------------------------------------------------------ CSV
_row_values = st.fixed_dictionaries({
    "session": st.sampled_from(["s01", "s02"]), "method": st.sampled_from(["mcl-s", "rbpf-hmm"]),
    "mode": st.sampled_from(["global", "tracking"]), "run": st.integers(0, 10**6),
    "seed": st.integers(0, 2**63 - 1), "success": st.booleans(),
    "error_m": st.one_of(st.none(), st.floats(allow_nan=False, allow_infinity=False)),
    "host": st.text(alphabet="ab,\"\n x", min_size=1, max_size=6)})


@given(st.lists(_row_values, min_size=1, max_size=5, unique_by=lambda r: (r["session"], r["method"], r["mode"],
                                                                         r["run"])))
@settings(max_examples=40, deadline=None)
def test_csv_round_trip_exact(tmp_path_factory, rows):
    p = tmp_path_factory.mktemp("csv") / "runs.csv"
    log = ex.RowLog(p)
    full = []
    for r in rows:
        row = {c: None for c in COLUMNS}
        row.update(r)
        log.append(row)
        full.append(row)
    back = ex.read_rows(p)
    assert back == full  # floats round-trip exactly (repr), None stays None


def test_rowlog_recovers_partial_line_and_refuses_other_header(tmp_path):
    p = tmp_path / "runs.csv"
    log = ex.RowLog(p)
    row = {c: None for c in COLUMNS}
    row.update({"session": "s", "method": "m", "mode": "tracking", "run": 0})
    log.append(row)
    with pytest.raises(OptionError, match="already"):
        log.append(row)
    with open(p, "a") as fh:
        fh.write("tracking,s,m,tracking,1,12")  # a kill in the middle of a write
    again = ex.RowLog(p)
    assert again.done == {("s", "m", "tracking", 0)}
    assert p.read_text().endswith("\n") and len(p.read_text().splitlines()) == 2
    q = tmp_path / "other.csv"
    q.write_text("a,b,c\n1,2,3\n")
    with pytest.raises(InputError, match="columns"):
        ex.RowLog(q)


# ------------------------------------------------------------------------------------------ integration
def _rows(path):
    return sorted((ex.comparable(r) for r in ex.read_rows(path)), key=ex.row_key)


def test_prepare_is_cached_and_checked(tiny_day, tmp_path):
    from dyngrid.experiments.prepare import prepare_day
    from dyngrid.io.mapserver import load_map

    day = prepare_day(tiny_day, tmp_path, need=("mcl_s", "gt"))
    m = tmp_path / "cache" / "mcl_s.yaml"
    assert m.exists() and day.mcl_s_map == str(m)
    gm, st_map = load_map(m), load_map(tiny_day / "static.yaml")
    assert gm.same_grid(st_map)  # on the static map's grid (the dynamic grids need the same one)
    # planted truth: beams the simulator says hit static structure end on (or next to) occupied MCL-S cells
    from dyngrid.io.carmen import read_scanlog
    from dyngrid.sim.day import endpoint_fraction

    log = read_scanlog(tiny_day / "s01_0700.log")
    static_hits = np.load(tiny_day / "s01_0700.labels.npy") == 1
    assert static_hits.sum() > 1000
    frac = endpoint_fraction(log.ranges, log.laser_poses("true_pose"), log.laser.angles, gm, static_hits, 1)
    assert frac > 0.95
    t0 = m.stat().st_mtime_ns
    again = prepare_day(tiny_day, tmp_path, need=("mcl_s", "gt"))
    assert again == day and m.stat().st_mtime_ns == t0  # idempotent: nothing rebuilt
    manifest = json.loads((tiny_day / "manifest.json").read_text())
    other = tmp_path / "otherday"
    other.mkdir()
    for f in tiny_day.iterdir():
        (other / f.name).symlink_to(f)
    (other / "manifest.json").unlink()
    manifest["seed"] = 999
    (other / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(OptionError, match="another day"):
        prepare_day(other, tmp_path, need=("mcl_s",))


def test_experience_maps_are_mapped_from_each_sessions_log(tiny_day, tmp_path):
    """The stored map of an experience is its session mapped from the log's TRUEPOS (the MCL-S mapping on
    the day's grid), not the simulator's exact map; the ground-truth variant reads the exact map."""
    from dyngrid.experiments.prepare import prepare_day
    from dyngrid.io.carmen import read_scanlog
    from dyngrid.io.mapserver import load_map, save_map
    from dyngrid.mapping.occupancy import build_occupancy_map
    from dyngrid.experiments.prepare import _mapping_options
    from dyngrid.grid.traversal import GridGeometry

    day = prepare_day(tiny_day, tmp_path, need=("mapped",))
    assert [k for k, _ in day.mapped_maps] == list(day.session_names)
    name = day.session_names[1]
    got = load_map(day.mapped_map(name))
    static = load_map(tiny_day / "static.yaml")
    assert got.same_grid(static)
    log = read_scanlog(day.session(name).log)
    want = build_occupancy_map(log, poses="true_pose", options=_mapping_options(day.resolution, log.laser.max_range),
                               geometry=GridGeometry.of(static))
    save_map(want, tmp_path / "want.yaml", mode="scale")
    assert np.array_equal(load_map(tmp_path / "want.yaml").prob, got.prob)
    # close to the session's ground-truth map, but not it (the laser's view of one session)
    gt = load_map(tiny_day / f"{name}.yaml")
    same = gt.occupied_mask() == got.occupied_mask()
    assert 0.95 < same.mean() < 1.0
    with pytest.raises(OptionError, match="mapped from its log"):
        prepare_day(tiny_day, tmp_path / "none", need=("gt",)).mapped_map(name)


METHODS_NOW = ("mcl-gt", "mcl-s", "static-robust", "static-rejection", "experience", "experience-gt")


def test_pool_dask_and_inprocess_give_identical_rows(tiny_day, tmp_path):
    distributed = pytest.importorskip("dask.distributed")  # the [cluster] extra
    Client, LocalCluster = distributed.Client, distributed.LocalCluster

    ov = dict(SMALL, runs=1, methods=METHODS_NOW)
    a = plan_experiment("tracking", tiny_day, tmp_path / "a", ov)
    run_experiment(a, workers=1, progress=False)
    b = plan_experiment("tracking", tiny_day, tmp_path / "b", ov)
    run_experiment(b, workers=2, progress=False)
    c = plan_experiment("tracking", tiny_day, tmp_path / "c", ov)
    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None) as cl, \
            Client(cl) as client:
        run_experiment(c, client=client, progress=False)
    ra, rb, rc = _rows(a.csv), _rows(b.csv), _rows(c.csv)
    assert len(ra) == 3 * len(METHODS_NOW)
    assert ra == rb == rc
    # every run did the protocol's number of filter updates per localizer
    for r in ra:
        assert r["updates"] == SMALL["tracking_steps"]
        assert r["scans"] >= SMALL["tracking_steps"]
        if r["method"] in ("experience", "experience-gt"):
            assert r["experiences"] == 2 and 0 <= r["exp_ok_tight"] <= r["exp_ok_loose"] <= 2
        else:
            assert r["failure"] == (not r["success"])
    # the same (session, run) starts at the same scan for every method
    starts = {}
    for r in ra:
        starts.setdefault((r["session"], r["run"]), set()).add((r["start_scan"], r["stop_scan"], r["seed"]))
    assert all(len(v) == 1 for v in starts.values())
    cfg = json.loads((tmp_path / "a" / "tracking" / "config.json").read_text())
    assert cfg["experiment"]["particles_tracking"] == 30 and cfg["day"]["manifest_sha256"]


def _kill_after_rows(cmd, env, csv, rows: int):
    """Start the experiment ``cmd``, SIGKILL it once ``csv`` holds ``rows`` rows; return the dead process."""
    proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.time() + 240
    while time.time() < deadline and proc.poll() is None:
        if csv.exists() and len(csv.read_text().splitlines()) >= 1 + rows:
            break
        time.sleep(0.02)
    assert proc.poll() is None, f"finished before it could be killed: {proc.stderr.read().decode()[-500:]}"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    return proc


def test_kill_and_restart_loses_and_repeats_nothing(tiny_day, tmp_path):
    ov = dict(SMALL, runs=3, methods=("mcl-gt", "mcl-s"), sessions=("s01_0700", "s02_0800"))
    ref = plan_experiment("tracking", tiny_day, tmp_path / "ref", ov)
    run_experiment(ref, workers=1, progress=False)
    out = tmp_path / "killed"
    cmd = [PY, "-m", "dyngrid", "experiment", "tracking", "--data", str(tiny_day), "--out", str(out),
           "--runs", "3", "--particles", "30", "--steps", "6", "--methods", "mcl-gt,mcl-s",
           "--sessions", "s01_0700,s02_0800", "--workers", "1", "--no-progress", "--no-report"]
    env = dict(os.environ, PYTHONPATH=str(REPO))
    csv = out / "tracking" / "runs.csv"
    _kill_after_rows(cmd, env, csv, 3)
    before = ex.read_rows(csv)
    assert 3 <= len(before) < 12
    r = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert f"{12 - len(before)} runs done now, {len(before)} were finished before" in r.stdout
    after = ex.read_rows(csv)
    assert len(after) == 12 and len({ex.row_key(x) for x in after}) == 12
    assert [ex.comparable(x) for x in after[:len(before)]] == [ex.comparable(x) for x in before]
    assert _rows(csv) == _rows(ref.csv)
    # a third start has nothing left to do
    r = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=120)
    assert "0 runs done now, 12 were finished before" in r.stdout


def test_killed_pool_experiment_leaves_no_workers(tiny_day, tmp_path):
    """SIGKILL of an experiment on a process pool: its spawned workers exit too (they watch their parent)
    instead of running on as orphans; the rows written so far name the workers' pids (host column)."""
    out = tmp_path / "pool"
    cmd = [PY, "-m", "dyngrid", "experiment", "tracking", "--data", str(tiny_day), "--out", str(out),
           "--runs", "3", "--particles", "30", "--steps", "6", "--methods", "mcl-gt,mcl-s", "--workers", "2",
           "--no-progress", "--no-report"]
    env = dict(os.environ, PYTHONPATH=str(REPO))
    csv = out / "tracking" / "runs.csv"
    proc = _kill_after_rows(cmd, env, csv, 2)
    pids = {int(str(r["host"]).rsplit(":", 1)[1]) for r in ex.read_rows(csv)}
    assert pids and proc.pid not in pids

    def alive(pid):
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        return True

    deadline = time.time() + 20
    while time.time() < deadline and any(alive(p) for p in pids):
        time.sleep(0.1)
    assert not any(alive(p) for p in pids)


def test_global_reduced_and_report(tiny_day, tmp_path):
    ov = dict(SMALL, methods=("mcl-gt", "mcl-s", "mcl-tm"))
    g = plan_experiment("global", tiny_day, tmp_path, ov)
    run_experiment(g, workers=1, progress=False)
    rows = ex.read_rows(g.csv)
    assert len(rows) == 18 and all(r["mode"] == "global" and r["particles"] == 60 for r in rows)
    assert all(r["updates"] == SMALL["global_steps"] for r in rows)
    t = plan_experiment("rejection", tiny_day, tmp_path, dict(SMALL, methods=("static-robust", "mcl-s")))
    run_experiment(t, workers=1, progress=False)
    md = report.write_report(tmp_path).read_text()
    assert "Global localization (Table 1)" in md and "Outlier rejection (Fig. 12)" in md
    for f in ("table1.md", "table1.csv", "fig7.png", "fig12.png", "fig12.csv"):
        assert (tmp_path / f).stat().st_size > 0
    # table1.csv equals a direct computation from the rows
    import csv as _csv

    with open(tmp_path / "table1.csv") as fh:
        tab = list(_csv.DictReader(fh))
    for rec in tab:
        if rec["session"] == "Average":
            continue
        rs = [r for r in rows if r["session"] == rec["session"] and r["method"] == rec["method"]]
        assert float(rec["success"]) == pytest.approx(np.mean([r["success"] for r in rs]))
        succ = [r for r in rs if r["success"]]
        if succ:
            m, v, _ = report.pooled(succ)
            assert float(rec["err2"]) == pytest.approx(m) and float(rec["var2"]) == pytest.approx(v)
        else:
            assert rec["err2"] == ""
    avg = [rec for rec in tab if rec["session"] == "Average" and rec["method"] == "mcl-gt"][0]
    assert float(avg["paper_success"]) == paper.TABLE1["Average"]["mcl-gt"][0]
    # the paper's one column "MCL-S / MCL-TM" stands beside both
    tm = [rec for rec in tab if rec["session"] == "Average" and rec["method"] == "mcl-tm"][0]
    assert float(tm["paper_success"]) == paper.TABLE1["Average"]["mcl-s"][0] == 0.36
    # beside the paper's (relative) rates, ours relative to MCL-GT: average success / MCL-GT's
    s_gt = float(avg["success"])
    s_s = float([rec for rec in tab if rec["session"] == "Average" and rec["method"] == "mcl-s"][0]["success"])
    rel_row = f"| ours, relative to MCL-GT | {report._pct(1.0)} | {report._pct(s_s / s_gt)} |" if s_gt else None
    assert (rel_row in md) if rel_row else ("relative to MCL-GT |" not in md)


def test_cli_errors(tiny_day, tmp_path):
    from dyngrid.cli.main import main

    assert main(["experiment", "tracking", "--data", str(tiny_day), "--out", str(tmp_path),
                 "--methods", "mcl-x"]) == 1
    assert main(["experiment", "tracking", "--out", str(tmp_path)]) == 1
    for bad in ("-1", "nan", "inf"):
        assert main(["experiment", "tracking", "--data", str(tiny_day), "--out", str(tmp_path / "m"),
                     "--miss-range", bad]) == 1
    assert not (tmp_path / "m" / "cache").exists()
    for bad in ("-1", "-2"):
        assert main(["experiment", "tracking", "--data", str(tiny_day), "--out", str(tmp_path / "w"),
                     "--rbpf-weight-beams", bad]) == 1
    assert not (tmp_path / "w" / "cache").exists()
    assert main(["experiment", "report", "--out", str(tmp_path / "none")]) == 1
    assert main(["experiment", "tracking", "--data", str(tmp_path / "none"), "--out", str(tmp_path)]) == 1
    (tmp_path / "tracking").mkdir()
    old = resolve_spec("tracking", dict(SMALL, particles_tracking=7, methods=("mcl-s",))).to_dict()
    (tmp_path / "tracking" / "config.json").write_text(json.dumps({"experiment": old}))
    with pytest.raises(OptionError, match="particles_tracking=7"):
        plan_experiment("tracking", tiny_day, tmp_path, dict(SMALL, methods=("mcl-s",)))
    # a results directory to reuse rows from that is missing: refused before any run (no rows written)
    assert main(["experiment", "tracking", "--data", str(tiny_day), "--out", str(tmp_path / "r"), "--methods",
                 "mcl-s", "--runs", "1", "--particles", "20", "--reuse-from", str(tmp_path / "none")]) == 1
    assert not (tmp_path / "r" / "tracking" / "runs.csv").exists()


def test_config_records_every_command_line(tiny_day, tmp_path):
    """config.json keeps the exact command line of each part of an experiment that wrote rows (options
    included); a rerun with nothing left to do leaves it as it was."""
    from dyngrid.cli.main import main

    base = ["experiment", "tracking", "--data", str(tiny_day), "--out", str(tmp_path), "--methods", "mcl-s",
            "--sessions", "s01_0700", "--particles", "20", "--steps", "3", "--no-progress", "--no-report"]
    assert main(base + ["--runs", "1"]) == 0
    assert main(base + ["--runs", "2"]) == 0
    assert main(base + ["--runs", "2"]) == 0  # the same command again adds no entry
    path = tmp_path / "tracking" / "config.json"
    text = path.read_text()
    # a finished experiment run again with another command line (here: with progress) writes no rows, so
    # config.json is left as it was
    assert main([a for a in base if a != "--no-progress"] + ["--runs", "2"]) == 0
    assert path.read_text() == text
    cfg = json.loads(text)
    assert [c["command"] for c in cfg["commands"]] == [["dyngrid", *base, "--runs", "1"],
                                                       ["dyngrid", *base, "--runs", "2"]]
    assert cfg["command"] == ["dyngrid", *base, "--runs", "2"]
    assert len(ex.read_rows(tmp_path / "tracking" / "runs.csv")) == 2


def test_config_keeps_the_maps_an_earlier_part_prepared(tiny_day, tmp_path):
    """A later part that needs fewer prepared maps (a rerun of a finished experiment on a rebuilt cache, say)
    keeps config.json's record of the maps the earlier parts used; a record of another day is not kept."""
    from dyngrid.experiments.plan import write_config

    plan = plan_experiment("tracking", tiny_day, tmp_path, dict(SMALL, methods=("mcl-gt",), sessions=("s01_0700",)))
    path = write_config(plan)
    cfg = json.loads(path.read_text())
    assert "s01_0700" not in cfg["day"]["mapped_maps"]
    cfg["day"]["mapped_maps"] = {"s01_0700": "cache/mapped/s01_0700.yaml"}
    cfg["day"]["earlier_maps"] = {"s02_0800": "cache/earlier/s02_0800.yaml"}
    path.write_text(json.dumps(cfg))
    day = json.loads(write_config(plan).read_text())["day"]
    assert day["mapped_maps"] == {"s01_0700": "cache/mapped/s01_0700.yaml"}
    assert day["earlier_maps"] == {"s02_0800": "cache/earlier/s02_0800.yaml"}
    assert day["gt_maps"] == plan.day.to_dict()["gt_maps"]
    cfg["day"]["manifest_sha256"] = "0" * 64  # another day's record
    path.write_text(json.dumps(cfg))
    day = json.loads(write_config(plan).read_text())["day"]
    assert "s01_0700" not in day["mapped_maps"] and "earlier_maps" not in day


def test_likelihood_scale_option_and_older_configs(tiny_day, tmp_path):
    """--likelihood-scale reaches every method's filter (other rows than untempered); a config.json written
    before the field existed reads it as its default (1), so those results resume; another scale is refused."""
    ov = dict(SMALL, methods=("mcl-gt",), sessions=("s01_0700",))
    base = plan_experiment("tracking", tiny_day, tmp_path / "a", ov)
    run_experiment(base, workers=1, progress=False)
    cfg = json.loads((base.dir / "config.json").read_text())
    assert cfg["experiment"]["likelihood_scale"] == 1.0
    del cfg["experiment"]["likelihood_scale"]  # as written by the code before the option
    (base.dir / "config.json").write_text(json.dumps(cfg))
    plan_experiment("tracking", tiny_day, tmp_path / "a", ov)  # resumes: no error
    with pytest.raises(OptionError, match="likelihood_scale"):
        plan_experiment("tracking", tiny_day, tmp_path / "a", dict(ov, likelihood_scale=0.1))
    tempered = plan_experiment("tracking", tiny_day, tmp_path / "b", dict(ov, likelihood_scale=0.1))
    run_experiment(tempered, workers=1, progress=False)
    a, b = ex.read_rows(base.csv), ex.read_rows(tempered.csv)
    assert len(a) == len(b) > 0
    assert [r["error_m"] for r in a] != [r["error_m"] for r in b]
    with pytest.raises(OptionError, match="likelihood_scale"):
        resolve_spec("tracking", dict(SMALL, likelihood_scale=1.5))


def test_max_range_policies_reach_their_methods_and_older_configs(tiny_day, tmp_path):
    """--max-range skip reaches the MCL methods' scan likelihood and --rbpf-max-range compare RBPF-HMM's (each
    changes only its methods' rows, and enters only their row settings, so rows are reused across the other
    one); RBPF-HMM's default is floor in tracking and compare in global runs; a config.json written before
    RBPF-HMM had its own policy gave it the experiment's, and one written before either field compared both,
    so those results resume only with the policies they ran."""
    from dyngrid.experiments.plan import reuse_rows, row_settings
    from dyngrid.experiments.protocol import recorded_spec

    ov = dict(SMALL, runs=2, methods=("mcl-s", "rbpf-hmm"), sessions=("s01_0700",))
    base = plan_experiment("tracking", tiny_day, tmp_path / "a", ov)
    run_experiment(base, workers=1, progress=False)
    cfg = json.loads((base.dir / "config.json").read_text())
    assert (cfg["experiment"]["max_range_policy"], cfg["experiment"]["rbpf_max_range_policy"]) == ("compare", None)
    assert base.spec.rbpf_config("tracking").max_range_policy == "floor"
    assert base.spec.rbpf_config("global").max_range_policy == "compare"
    for mode, policy in (("tracking", "floor"), ("global", "compare")):  # the default is the mode's policy
        explicit = dict(cfg["experiment"], rbpf_max_range_policy=policy)
        assert row_settings(cfg["experiment"], "rbpf-hmm", mode) == row_settings(explicit, "rbpf-hmm", mode)
        other = dict(explicit, rbpf_max_range_policy={"floor": "compare", "compare": "floor"}[policy])
        assert row_settings(cfg["experiment"], "rbpf-hmm", mode) != row_settings(other, "rbpf-hmm", mode)
    for name in ("mcl", "rbpf", "c"):  # one prepared cache
        (tmp_path / name).mkdir()
        (tmp_path / name / "cache").symlink_to(tmp_path / "a" / "cache")
    runs = {}
    for name, extra in (("mcl", {"max_range_policy": "skip"}), ("rbpf", {"rbpf_max_range_policy": "compare"})):
        p = plan_experiment("tracking", tiny_day, tmp_path / name, dict(ov, **extra))
        run_experiment(p, workers=1, progress=False, reuse=False)
        runs[name] = p
    err = {n: {m: [r["err2_mean"] for r in ex.read_rows(p.csv) if r["method"] == m] for m in ("mcl-s", "rbpf-hmm")}
           for n, p in (("base", base), *runs.items())}
    assert err["mcl"]["mcl-s"] != err["base"]["mcl-s"] and err["mcl"]["rbpf-hmm"] == err["base"]["rbpf-hmm"]
    assert err["rbpf"]["rbpf-hmm"] != err["base"]["rbpf-hmm"] and err["rbpf"]["mcl-s"] == err["base"]["mcl-s"]
    for name, differs in (("mcl", "mcl-s"), ("rbpf", "rbpf-hmm")):
        for m in ("mcl-s", "rbpf-hmm"):
            same = (row_settings(base.spec.to_dict(), m, "tracking")
                    == row_settings(runs[name].spec.to_dict(), m, "tracking"))
            assert same == (m != differs), (name, m)
    # rows cross over where only the other methods' policy differs
    fresh = plan_experiment("tracking", tiny_day, tmp_path / "c", dict(ov, max_range_policy="skip"))
    assert reuse_rows(fresh, [tmp_path / "a"]) == 2  # RBPF-HMM's two runs, not MCL-S's
    # configurations of earlier versions: one policy for every method, or none (compare)
    old = dict(cfg["experiment"])
    del old["rbpf_max_range_policy"]
    assert recorded_spec(dict(old, max_range_policy="skip"))["rbpf_max_range_policy"] == "skip"
    del old["max_range_policy"]
    assert recorded_spec(old)["rbpf_max_range_policy"] == recorded_spec(old)["max_range_policy"] == "compare"
    (runs["rbpf"].dir / "config.json").write_text(json.dumps(dict(cfg, experiment=old)))
    plan_experiment("tracking", tiny_day, tmp_path / "rbpf", dict(ov, rbpf_max_range_policy="compare"))  # resumes
    with pytest.raises(OptionError, match="rbpf_max_range_policy"):
        plan_experiment("tracking", tiny_day, tmp_path / "rbpf", ov)
    for bad in ({"max_range_policy": "drop"}, {"rbpf_max_range_policy": "drop"}):
        with pytest.raises(OptionError, match="max_range_policy"):
            resolve_spec("tracking", dict(SMALL, **bad))


def test_paper_tables_are_the_seed_numbers():
    assert paper.TABLE1["Average"]["rbpf-hmm"] == (0.52, 0.11, 0.18)
    assert paper.TABLE2["Average"]["mcl-tm"] == (0.07, 0.41, 0.25)
    assert len([k for k in paper.TABLE1 if k != "Average"]) == 12
    # the averages are (close to) the means of the sessions where the paper's rounding allows
    fail = [paper.TABLE2[f"{i:02d}"]["mcl-s"][0] for i in range(1, 13)]
    assert abs(np.mean(fail) - paper.TABLE2["Average"]["mcl-s"][0]) < 0.01


# ------------------------------------------------------------------------------------------ slow: all
@pytest.mark.slow
def test_every_experiment_reduced_with_rbpf_and_mcl_tm(tiny_day, tmp_path):
    """Every experiment with its paper methods (RBPF-HMM, MCL-TM included), on the pool and on Dask."""
    distributed = pytest.importorskip("dask.distributed")
    Client, LocalCluster = distributed.Client, distributed.LocalCluster

    for name in ("global", "tracking", "rejection", "experience", "memory"):
        spec = default_spec(name)
        ov = dict(SMALL, runs=1 if name != "memory" else 1, methods=spec.methods)
        a = plan_experiment(name, tiny_day, tmp_path / "pool", ov)
        run_experiment(a, workers=2, progress=False)
        b = plan_experiment(name, tiny_day, tmp_path / "dask", ov)
        with LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None) as cl, \
                Client(cl) as client:
            run_experiment(b, client=client, progress=False)
        assert _rows(a.csv) == _rows(b.csv)
        assert len(_rows(a.csv)) == 3 * len(spec.methods) * len(spec.modes)
    md = report.write_report(tmp_path / "pool").read_text()
    for part in ("Table 1", "Table 2", "Fig. 12", "Fig. 13", "Memory"):
        assert part in md
    mem = ex.read_rows(tmp_path / "pool" / "memory" / "runs.csv")
    assert all(r["local_map_bytes_max"] is not None and r["local_map_bytes_max"] > 0 for r in mem)
    from dyngrid.experiments.prepare import prepare_day

    with pytest.raises(OptionError, match="learned with em, not count"):
        prepare_day(tiny_day, tmp_path / "pool", need=("dynamic",), learn_method="count")


def test_a_cached_grid_without_transition_counts_is_refused(tiny_day, tmp_path):
    """Grids learned for an experiment carry the counted transitions; a cached one without them (an older
    dyngrid's) would silently give the "changed" rule by rate alone, so preparing the day again refuses it,
    naming the file."""
    import dataclasses

    from dyngrid.experiments.prepare import prepare_day
    from dyngrid.hmm.dynamic_grid import load_dynamic

    day = prepare_day(tiny_day, tmp_path, need=("dynamic",), learn_method="count", sessions=("s02_0800",))
    path = day.dynamic_grid("s02_0800")
    grid = load_dynamic(path)
    assert grid.transitions is not None and grid.transitions.max() >= 1
    dataclasses.replace(grid, transitions=None).save(path)
    with pytest.raises(OptionError, match="no transition counts"):
        prepare_day(tiny_day, tmp_path, need=("dynamic",), learn_method="count", sessions=("s02_0800",))


def test_rows_shared_between_experiments_are_reused_not_recomputed(tiny_day, tmp_path):
    ov = dict(SMALL, runs=1, sessions=("s01_0700", "s02_0800"))
    t = plan_experiment("tracking", tiny_day, tmp_path / "r", dict(ov, methods=("mcl-s",)))
    run_experiment(t, workers=1, progress=False)
    rj = plan_experiment("rejection", tiny_day, tmp_path / "r", dict(ov, methods=("static-robust", "mcl-s")))
    s = run_experiment(rj, workers=1, progress=False)
    assert s["reused"] == 2 and s["done"] == 2
    rows = ex.read_rows(rj.csv)
    copied = [r for r in rows if r["method"] == "mcl-s"]
    assert all(r["host"] == "reused:tracking" and r["experiment"] == "rejection" for r in copied)
    fresh = plan_experiment("rejection", tiny_day, tmp_path / "f", dict(ov, methods=("static-robust", "mcl-s")))
    run_experiment(fresh, workers=1, progress=False, reuse=False)
    assert _rows(rj.csv) == _rows(fresh.csv)  # the copies are what the runs give
    # other settings (here the particle count) are never mixed in
    rj2 = plan_experiment("rejection", tiny_day, tmp_path / "r2", dict(ov, methods=("mcl-s",)))
    run_experiment(rj2, workers=1, progress=False)
    (tmp_path / "r2" / "tracking").mkdir()
    cfg = json.loads((tmp_path / "r" / "tracking" / "config.json").read_text())
    cfg["experiment"]["particles_tracking"] = 31
    (tmp_path / "r2" / "tracking" / "config.json").write_text(json.dumps(cfg))
    (tmp_path / "r2" / "tracking" / "runs.csv").write_text((tmp_path / "r" / "tracking" / "runs.csv").read_text())
    from dyngrid.experiments.plan import reuse_rows

    (tmp_path / "r2" / "rejection" / "runs.csv").unlink()
    assert reuse_rows(rj2) == 0


def test_rows_are_reused_from_another_results_directory_per_method(tiny_day, tmp_path):
    """``reuse_from``: RBPF-HMM's options do not enter an MCL row, so a results directory with other RBPF-HMM
    settings lends its MCL-S rows (and only those) when it shares the prepared cache; the copies equal a
    recomputation, and a directory with its own cache is refused."""
    from dyngrid.experiments.plan import reuse_rows, row_settings

    a = dict(SMALL, runs=1, sessions=("s01_0700", "s02_0800"), methods=("mcl-s", "rbpf-hmm"))
    old = plan_experiment("tracking", tiny_day, tmp_path / "old", a)
    run_experiment(old, workers=1, progress=False)
    (tmp_path / "new").mkdir()
    (tmp_path / "new" / "cache").symlink_to(tmp_path / "old" / "cache")
    b = dict(a, weight="bz", dynamic_rule="flip")
    new = plan_experiment("tracking", tiny_day, tmp_path / "new", b)
    s = run_experiment(new, workers=1, progress=False, reuse_from=[tmp_path / "old"])
    assert s["reused"] == 2 and s["done"] == 2
    rows = ex.read_rows(new.csv)
    assert {r["method"] for r in rows if r["host"] == "reused:../old/tracking"} == {"mcl-s"}
    assert len([r for r in rows if r["method"] == "rbpf-hmm" and not r["host"].startswith("reused:")]) == 2
    fresh = plan_experiment("tracking", tiny_day, tmp_path / "fresh", b)
    run_experiment(fresh, workers=1, progress=False, reuse=False)
    assert _rows(new.csv) == _rows(fresh.csv)
    # the RBPF-HMM rows of the two settings differ, so they were rightly not copied
    by = {(r["method"], r["session"]): ex.comparable(r) for r in ex.read_rows(old.csv)}
    assert any(by[("rbpf-hmm", r["session"])] != dict(ex.comparable(r), experiment="tracking")
               for r in rows if r["method"] == "rbpf-hmm")
    assert row_settings(old.spec.to_dict(), "mcl-s") == row_settings(new.spec.to_dict(), "mcl-s")
    assert row_settings(old.spec.to_dict(), "rbpf-hmm") != row_settings(new.spec.to_dict(), "rbpf-hmm")
    # a results directory with its own cache is refused, naming the link to make
    other = plan_experiment("tracking", tiny_day, tmp_path / "own", b)
    with pytest.raises(OptionError, match=r"its cache is not the one of .*own.*ln -s"):
        reuse_rows(other, [tmp_path / "old"])
    with pytest.raises(OptionError, match="no such results directory"):
        reuse_rows(other, [tmp_path / "missing"])


def test_smoothed_prior_is_prepared_and_used(tiny_day, tmp_path):
    """``prior="smoothed"``: the prepare step writes each session's smoothed belief at its first scan,
    equal to :func:`smoothed_belief_at` on the other sessions' records with that session's leave-one-out
    grid (from the stationary belief); RBPF-HMM runs from it, with the ``"changed"`` dynamic rule too."""
    from dyngrid.experiments.prepare import prepare_day
    from dyngrid.grid.traversal import GridGeometry
    from dyngrid.hmm.dynamic_grid import load_dynamic
    from dyngrid.hmm.learn import smoothed_belief_at
    from dyngrid.hmm.observations import collect_observations
    from dyngrid.io.carmen import read_scanlog
    from dyngrid.io.mapserver import load_map

    with pytest.raises(OptionError, match="prior must be"):
        default_spec("tracking").with_options(prior="later")
    with pytest.raises(OptionError, match="dynamic_rule"):
        default_spec("tracking").with_options(dynamic_rule="some")
    with pytest.raises(OptionError, match="static_source"):
        default_spec("tracking").with_options(static_source="walls")
    with pytest.raises(OptionError, match="weight"):
        default_spec("tracking").with_options(weight="some")
    day = prepare_day(tiny_day, tmp_path, need=("mcl_s", "smoothed"), sessions=["s02_0800"])
    path = day.smoothed_belief("s02_0800")
    with np.load(path) as z:
        belief, t0 = z["belief"], float(z["time"])
    logs = [read_scanlog(s.log) for s in day.sessions]
    assert t0 == float(logs[1].timestamps[0])
    obs = collect_observations(logs, GridGeometry.of(load_map(day.mcl_s_map)), poses="auto").without([1])
    dg = load_dynamic(day.dynamic_grid("s02_0800"))
    ref = smoothed_belief_at(obs, dg, t0)
    np.testing.assert_allclose(belief.ravel(), ref, atol=1e-12)
    with pytest.raises(OptionError, match="no smoothed belief"):
        day.smoothed_belief("s01_0700")
    ov = dict(SMALL, runs=1, methods=("rbpf-hmm",), sessions=("s02_0800",), prior="smoothed",
              dynamic_rule="changed", weight="marginal")
    plan = plan_experiment("tracking", tiny_day, tmp_path, ov)
    run_experiment(plan, workers=1, progress=False)
    rows = _rows(plan.csv)
    assert len(rows) == 1 and rows[0]["error_m"] is not None and rows[0]["dynamic_cells"] > 0
    # the object weight with static cells from the leave-one-out grid: another row, same start
    ov2 = dict(ov, weight="objects", static_source="learned")
    plan2 = plan_experiment("tracking", tiny_day, tmp_path / "objects", ov2)
    run_experiment(plan2, workers=1, progress=False, reuse=False)
    rows2 = _rows(plan2.csv)
    assert len(rows2) == 1 and rows2[0]["start_scan"] == rows[0]["start_scan"]
    assert rows2[0]["error_m"] is not None
    # static cells from the empty place: its row has as many dynamic cells as the rule plus the cells the
    # grid saw occupied where the empty place is free
    from dyngrid.rbpf.filter import RBPFConfig

    plan3 = plan_experiment("tracking", tiny_day, tmp_path / "place", dict(ov2, static_source="place"))
    run_experiment(plan3, workers=1, progress=False, reuse=False)
    rows3 = _rows(plan3.csv)
    cfg = RBPFConfig(dynamic_rule="changed", static_source="place")
    expect = int(cfg.dynamic_cells(dg, load_map(plan3.day.static_map)).sum())
    assert rows3[0]["dynamic_cells"] == expect > rows2[0]["dynamic_cells"]
    assert rows3[0]["start_scan"] == rows[0]["start_scan"] and rows3[0]["error_m"] is not None



def test_prior_clip_reaches_the_filter_and_only_its_rows(tiny_day, tmp_path):
    """``prior_clip`` (``--rbpf-prior-clip``) bounds RBPF-HMM's smoothed start to [c, 1 − c]: the run's
    ``RBPFConfig`` gets it, its row is another computation than the default's, the other methods' rows are
    the same; a clip outside [0, 0.5) is refused by name."""
    from dyngrid.experiments import runs as R
    from dyngrid.experiments.plan import row_settings
    from dyngrid.rbpf.filter import SharedBelief

    for bad in (-0.1, 0.5):
        with pytest.raises(OptionError, match="prior_clip"):
            default_spec("tracking").with_options(prior_clip=bad)
    ov = dict(SMALL, runs=1, methods=("mcl-s", "rbpf-hmm"), sessions=("s02_0800",), prior="smoothed",
              dynamic_rule="changed", weight="marginal")
    base = plan_experiment("tracking", tiny_day, tmp_path / "base", ov)
    plan = plan_experiment("tracking", tiny_day, tmp_path / "clip", dict(ov, prior_clip=0.25))
    a, b = base.spec.to_dict(), plan.spec.to_dict()
    assert row_settings(a, "mcl-s") == row_settings(b, "mcl-s")
    assert row_settings(a, "rbpf-hmm") != row_settings(b, "rbpf-hmm")
    task = [t for t in plan.tasks if t.method == "rbpf-hmm"][0]
    opts = R._rbpf_options(task)
    cfg, initial, t0 = opts.rbpf, opts.initial, opts.t_initial
    assert cfg.prior_clip == 0.25 and R._rbpf_options(
        [t for t in base.tasks if t.method == "rbpf-hmm"][0]).rbpf.prior_clip == 0.02
    assert initial.min() < 0.25 or initial.max() > 0.75  # the smoothed belief is sure of some cells
    from dyngrid.hmm.dynamic_grid import load_dynamic
    from dyngrid.io.mapserver import load_map

    dg = load_dynamic(plan.day.dynamic_grid("s02_0800"))
    sh = SharedBelief(load_map(plan.day.mcl_s_map), dg.entry_rate, dg.exit_rate, dg.stationary, config=cfg,
                      dynamic=cfg.dynamic_cells(dg), initial=initial, t_initial=t0)
    start = sh.shared_at(t0)
    assert start.min() >= 0.25 and start.max() <= 0.75
    np.testing.assert_allclose(start, np.clip(initial.ravel()[sh.cell_index], 0.25, 0.75), atol=1e-15)


def test_history_earlier_uses_only_the_sessions_before(tiny_day, tmp_path):
    """The lifelong setting (``history="earlier"``): the first session is not run; each later one gets the map
    of the sessions before it joined and the dynamic grid learned on them (equal to learning on them
    directly), and RBPF-HMM starts from that grid's end-of-data belief; MCL-GT rows are those of the paper's
    setting (``history`` does not enter them) and are reused from it."""
    from dyngrid.experiments.plan import reuse_rows
    from dyngrid.grid.traversal import GridGeometry
    from dyngrid.hmm.dynamic_grid import from_learn_result, load_dynamic
    from dyngrid.hmm.learn import LearnOptions, learn_rates
    from dyngrid.hmm.observations import collect_observations
    from dyngrid.io.carmen import read_scanlog
    from dyngrid.io.mapserver import load_map

    ov = dict(SMALL, runs=1, methods=("mcl-gt", "mcl-s", "rbpf-hmm"), history="earlier", prior="learned")
    plan = plan_experiment("tracking", tiny_day, tmp_path, ov)
    assert sorted({t.session for t in plan.tasks}) == ["s02_0800", "s03_0900"]
    day = plan.day
    assert day.earlier_sessions("s03_0900") == ("s01_0700", "s02_0800")
    rec = json.loads((tmp_path / "cache" / "prepare.json").read_text())["artifacts"]
    assert rec["earlier_map/s03_0900"]["sessions"] == ["s01_0700", "s02_0800"]
    assert rec["earlier_dynamic/s02_0800"]["learned_on"] == ["s01_0700"]
    # the grid of s03 is EM on s01 + s02, as learned directly
    base = load_map(day.static_map)
    geom = GridGeometry.of(load_map(day.mcl_s_map))
    obs = collect_observations([read_scanlog(day.session(n).log) for n in ("s01_0700", "s02_0800")], geom,
                               poses="auto")
    direct = from_learn_result(learn_rates(obs, LearnOptions(), prior_occupancy=base.prob), geom, LearnOptions(),
                               origin=base.origin)
    got = load_dynamic(day.earlier_grid("s03_0900"))
    np.testing.assert_array_equal(got.entry_rate, direct.entry_rate)
    np.testing.assert_array_equal(got.occupancy, direct.occupancy)
    # the earlier map of s03 is not the all-session MCL-S map (the test session's own scans are not in it)
    assert not np.array_equal(load_map(day.earlier_map("s03_0900")).prob, load_map(day.mcl_s_map).prob)
    with pytest.raises(OptionError, match="opening session has no sessions before it"):
        day.earlier_map("s01_0700")
    # the paper's setting first: its MCL-GT rows are reused, MCL-S and RBPF-HMM rows computed anew
    allh = plan_experiment("tracking", tiny_day, tmp_path / "all", dict(ov, history="all", prior="stationary"))
    run_experiment(allh, workers=1, progress=False)
    (tmp_path / "life").mkdir()
    (tmp_path / "life" / "cache").symlink_to(tmp_path / "all" / "cache")
    life = plan_experiment("tracking", tiny_day, tmp_path / "life", ov)
    assert reuse_rows(life, [tmp_path / "all"]) == 2
    s = run_experiment(life, workers=1, progress=False)
    assert s["done"] == 4
    rows = {(r["session"], r["method"]): r for r in ex.read_rows(life.csv)}
    assert set(rows) == {(a, b) for a in ("s02_0800", "s03_0900") for b in ("mcl-gt", "mcl-s", "rbpf-hmm")}
    assert rows[("s02_0800", "mcl-gt")]["host"] == "reused:../all/tracking"
    assert not rows[("s03_0900", "mcl-s")]["host"].startswith("reused:")
    from dyngrid.experiments import runs as R

    t3 = [t for t in life.tasks if t.session == "s03_0900" and t.method == "rbpf-hmm"][0]
    assert R._map_of(t3, "mcl-s") == R._map_of(t3, "rbpf-hmm") == life.day.earlier_map("s03_0900")
    opts = R._rbpf_options(t3)
    initial = opts.initial
    assert opts.rbpf.prior == "learned" and opts.t_initial == got.last_time
    np.testing.assert_array_equal(initial, got.occupancy)
    with pytest.raises(OptionError, match="no runs: with history earlier"):
        plan_experiment("tracking", tiny_day, tmp_path, dict(ov, sessions=("s01_0700",)))
    # the options that need the other history are refused
    with pytest.raises(OptionError, match="prior smoothed needs history all"):
        resolve_spec("tracking", dict(ov, prior="smoothed"))
    with pytest.raises(OptionError, match="prior learned needs history earlier"):
        resolve_spec("tracking", dict(ov, history="all"))


def test_config_check_compares_the_options_by_mode_as_they_run(tmp_path):
    """RBPF-HMM's options whose None is the mode's default compare as the values they take in the
    experiment's modes: global rows written with the weight's beams picked evenly (before the field: read as
    even) take the default (even in global runs) and refuse a top-up; tracking rows picked evenly refuse the
    default (top-up in tracking)."""
    from dyngrid.experiments.plan import _check_config, resolve_spec

    for name, ok, bad in (("global", (None, "even"), ("top-up",)), ("tracking", ("even",), (None, "top-up"))):
        path = tmp_path / name / "config.json"
        path.parent.mkdir()
        old = resolve_spec(name, {}).to_dict()
        old.pop("rbpf_weight_beam_pick")  # written before the field
        path.write_text(json.dumps({"experiment": old}))
        for pick in ok:
            _check_config(path, resolve_spec(name, {"rbpf_weight_beam_pick": pick}))
        for pick in bad:
            with pytest.raises(OptionError, match="rbpf_weight_beam_pick"):
                _check_config(path, resolve_spec(name, {"rbpf_weight_beam_pick": pick}))
        _check_config(path, resolve_spec(name, {"rbpf_weight_beams": {"global": 90, "tracking": 60}[name],
                                                "rbpf_weight_beam_pick": "even"}))
