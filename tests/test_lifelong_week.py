"""Evaluation forward in time over several days (``dyngrid experiment … --history earlier`` on ``dyngrid
simulate … --days N``): no method reads the session under test or a later one, the forward-pass maps equal the
joined-run maps, the time-aware RBPF-HMM starts from its model's p(t) at the run's first scan on the homogeneous
model's dynamic cells, the day selection, and the counts of the lifelong report.

The data: three days of the built-in parking lot, 3 sessions of about 20 s a day (seed 3); a second week of
the same schedule (seed 4) supplies different later sessions for the leakage tests."""

from __future__ import annotations

import csv
import dataclasses
import json
import shutil

import numpy as np
import pytest

from dyngrid.errors import OptionError
from dyngrid.experiments import execute as ex
from dyngrid.experiments import runs as R
from dyngrid.experiments.plan import plan_experiment, run_experiment, select_sessions
from dyngrid.experiments.prepare import prepare_day
from dyngrid.experiments.protocol import ExperimentSpec

SMALL = {"runs": 1, "particles_global": 40, "particles_tracking": 30, "tracking_steps": 6, "global_steps": 6}
LIFE = dict(SMALL, history="earlier", prior="learned", learn_method="count", experience_sessions="same-hour")
METHODS = ("mcl-gt", "mcl-s", "mcl-tm", "rbpf-hmm", "rbpf-periodic", "experience")
TEST = "d02_s02_0800"  # index 4 of the 9 sessions
NEED = ("mcl_s", "mcl_s_earlier", "dynamic_earlier", "periodic_earlier")


def _week(d, seed):
    from dyngrid.sim.day import parking_world, simulate_days

    simulate_days(parking_world(sessions=3, duration=20.0), d, days=3, seed=seed)
    return d


@pytest.fixture(scope="module")
def week(tmp_path_factory):
    return _week(tmp_path_factory.mktemp("week"), 3)


@pytest.fixture(scope="module")
def other(tmp_path_factory):
    return _week(tmp_path_factory.mktemp("other"), 4)


def _names(d):
    return [s["name"] for s in json.loads((d / "manifest.json").read_text())["sessions"]]


def _mixed(week, other, dest, cut: int):
    """``week`` with every session from index ``cut`` on replaced by ``other``'s (same names and hours,
    other cars); the manifest stays ``week``'s."""
    shutil.copytree(week, dest)
    for name in _names(week)[cut:]:
        for f in other.glob(f"{name}.*"):
            shutil.copy(f, dest / f.name)
    return dest


def _arrays(day, name):
    from dyngrid.hmm.dynamic_grid import load_dynamic
    from dyngrid.io.mapserver import load_map

    hom, tim = load_dynamic(day.earlier_grid(name)), load_dynamic(day.earlier_periodic_grid(name))
    pm = tim.periodic
    return {"map": load_map(day.earlier_map(name)).prob, "qe": hom.entry_rate, "qx": hom.exit_rate,
            "occ": hom.occupancy, "last": np.float64(hom.last_time), "p0": pm.p0, "amp": pm.amplitude,
            "phase": pm.phase, "idx": pm.index, "qe_timed": tim.entry_rate, "qx_timed": tim.exit_rate}


def test_no_artifact_reads_the_session_under_test_or_later(week, other, tmp_path):
    """The map, the homogeneous grid and the time-aware grid of a session are the same bytes when that
    session and every later one are replaced by other data; the all-session MCL-S map (which reads them) is
    not.  The time-aware grid carries the homogeneous grid's rates."""
    mixed = _mixed(week, other, tmp_path / "mixed", _names(week).index(TEST))
    a = prepare_day(week, tmp_path / "a", need=NEED, learn_method="count", sessions=[TEST, "d03_s01_0700"])
    b = prepare_day(mixed, tmp_path / "b", need=NEED, learn_method="count", sessions=[TEST, "d03_s01_0700"])
    from dyngrid.io.mapserver import load_map

    assert not np.array_equal(load_map(a.mcl_s_map).prob, load_map(b.mcl_s_map).prob, equal_nan=True)
    xa, xb = _arrays(a, TEST), _arrays(b, TEST)
    for k in xa:
        np.testing.assert_array_equal(xa[k], xb[k], err_msg=k)
    np.testing.assert_array_equal(xa["qe"], xa["qe_timed"])
    np.testing.assert_array_equal(xa["qx"], xa["qx_timed"])
    # a session after the replaced ones learns from them: its artifacts differ (the comparison can fail)
    ya, yb = _arrays(a, "d03_s01_0700"), _arrays(b, "d03_s01_0700")
    assert not np.array_equal(ya["occ"], yb["occ"], equal_nan=True)
    rec = json.loads((tmp_path / "a" / "cache" / "prepare.json").read_text())["artifacts"]
    before = _names(week)[:_names(week).index(TEST)]
    for kind in ("earlier_map", "earlier_dynamic", "earlier_periodic"):
        assert rec[f"{kind}/{TEST}"].get("sessions", rec[f"{kind}/{TEST}"].get("learned_on")) == before
    assert rec[f"earlier_periodic/{TEST}"]["model"] == "periodic"


def test_forward_maps_equal_the_joined_run(week, tmp_path):
    """The map of the sessions before a session, from the one forward pass, is the map of those sessions
    joined into one run (``dyngrid sessions concat``) and mapped like MCL-S."""
    from dyngrid.grid.traversal import GridGeometry
    from dyngrid.io.carmen import read_scanlog
    from dyngrid.io.mapserver import load_map, save_map
    from dyngrid.mapping.occupancy import MappingOptions, build_occupancy_map
    from dyngrid.sim.concat import concat_logs

    day = prepare_day(week, tmp_path / "a", need=("mcl_s", "mcl_s_earlier"), sessions=["d03_s02_0800"])
    before = [day.session(n).log for n in _names(week)[:7]]
    concat_logs(before, tmp_path / "joined.log")
    log = read_scanlog(tmp_path / "joined.log")
    geom = GridGeometry.of(load_map(day.static_map))
    m = build_occupancy_map(log, poses="true_pose", geometry=geom,
                            options=MappingOptions(resolution=0.1, max_range=log.laser.max_range))
    save_map(m, tmp_path / "joined.yaml", mode="scale")
    np.testing.assert_array_equal(load_map(day.earlier_map("d03_s02_0800")).prob,
                                  load_map(tmp_path / "joined.yaml").prob)


def test_miss_range_reaches_the_prepared_maps_and_grids(week, tmp_path):
    """``miss_range`` (``dyngrid experiment --miss-range``): the map of the earlier sessions is the joined run
    mapped with that many metres of misses per no-return reading (the oracle: build_occupancy_map), the MCL-S
    map has more free cells than without, the earlier grid's records differ, and the cache refuses another
    value."""
    from dyngrid.grid.traversal import GridGeometry
    from dyngrid.io.carmen import read_scanlog
    from dyngrid.io.mapserver import load_map, save_map
    from dyngrid.mapping.occupancy import MappingOptions, build_occupancy_map
    from dyngrid.sim.concat import concat_logs
    from dyngrid.hmm.dynamic_grid import load_dynamic

    name = "d03_s02_0800"
    need = ("mcl_s", "mcl_s_earlier", "dynamic_earlier")
    plain = prepare_day(week, tmp_path / "plain", need=need, learn_method="count", sessions=[name])
    m = read_scanlog(plain.session(name).log).laser.max_range
    day = prepare_day(week, tmp_path / "miss", need=need, learn_method="count", sessions=[name], miss_range=m)
    concat_logs([day.session(n).log for n in _names(week)[:7]], tmp_path / "joined.log")
    log = read_scanlog(tmp_path / "joined.log")
    assert np.any(log.ranges >= log.laser.max_range)  # the lot has no-return readings to trace
    geom = GridGeometry.of(load_map(day.static_map))
    want = build_occupancy_map(log, poses="true_pose", geometry=geom,
                               options=MappingOptions(resolution=0.1, max_range=log.laser.max_range, miss_range=m))
    save_map(want, tmp_path / "joined.yaml", mode="scale")
    np.testing.assert_array_equal(load_map(day.earlier_map(name)).prob, load_map(tmp_path / "joined.yaml").prob)
    assert load_map(day.mcl_s_map).free_mask().sum() > load_map(plain.mcl_s_map).free_mask().sum()
    assert not np.array_equal(load_dynamic(day.earlier_grid(name)).occupancy,
                              load_dynamic(plain.earlier_grid(name)).occupancy)
    assert json.loads((tmp_path / "miss" / "cache" / "prepare.json").read_text())["miss_range"] == m
    with pytest.raises(OptionError, match="--miss-range"):
        prepare_day(week, tmp_path / "miss", need=need, learn_method="count", sessions=[name])
    with pytest.raises(OptionError, match="miss_range"):
        ExperimentSpec(name="tracking", methods=("mcl-s",), miss_range=-1.0)
    with pytest.raises(OptionError, match="miss_range"):
        prepare_day(week, tmp_path / "bad", need=need, miss_range=float("nan"))


def test_no_row_reads_a_later_session(week, other, tmp_path):
    """Every method's row of a session is the same when the sessions after it are other data (the artifacts
    test shows that other data change what a session learns from them)."""
    names = _names(week)
    mixed = _mixed(week, other, tmp_path / "mixed", names.index(TEST) + 1)
    ov = dict(LIFE, methods=METHODS, sessions=(TEST,))
    rows = {}
    for tag, d in (("a", week), ("b", mixed)):
        plan = plan_experiment("tracking", d, tmp_path / tag, ov)
        run_experiment(plan, workers=1, progress=False)
        rows[tag] = {(r["session"], r["method"]): {k: v for k, v in r.items() if k not in R.TIMING_COLUMNS}
                     for r in ex.read_rows(plan.csv)}
    assert set(rows["a"]) == {(TEST, m) for m in METHODS}
    # a later part of the same experiment (more runs) is accepted by the recorded configuration
    assert len(plan_experiment("tracking", week, tmp_path / "a", dict(ov, runs=2)).tasks) == 2 * len(METHODS)
    for m in METHODS:
        assert rows["a"][(TEST, m)] == rows["b"][(TEST, m)], m
    # experience maps of the same-hour kind: the earlier 08:00 session and the one right before
    t = [x for x in plan.tasks if x.method == "experience"][0]
    assert R.experience_sources(t) == ["d01_s02_0800", "d02_s01_0700"]
    assert rows["a"][(TEST, "experience")]["experiences"] == 2
    later = dataclasses.replace(t, session="d03_s02_0800")
    assert R.experience_sources(later) == ["d01_s02_0800", "d02_s02_0800", "d03_s01_0700"]
    every = dataclasses.replace(later, spec=dataclasses.replace(t.spec, experience_sessions="all"))
    assert R.experience_sources(every) == names[:names.index("d03_s02_0800")]


def _planted(grid, amplitude=0.3, period=86400.0):
    """``grid`` with a planted time-aware model: p(t) = 0.5 + a cos(2π t / T) on every cell."""
    from dyngrid.hmm.periodic import PeriodicModel

    H, W = grid.shape
    return dataclasses.replace(grid, periodic=PeriodicModel(
        np.full((H, W), 0.5), np.full((H, W, 1), amplitude), np.zeros((H, W, 1)), np.zeros((H, W, 1), np.uint8),
        np.array([period]), 0.01, np.ones((H, W), np.int32)))


def test_time_aware_start_belief_is_the_models_at_the_runs_first_scan(week, tmp_path, monkeypatch):
    """``rbpf-periodic``: initial belief and the belief cells relax to are ``start_belief(grid, t)`` at the
    time of the run's first scan, on the homogeneous model's dynamic cells; ``run_one`` passes that time."""
    from dyngrid.hmm.dynamic_grid import load_dynamic
    from dyngrid.hmm.periodic import start_belief

    plan = plan_experiment("tracking", week, tmp_path, dict(LIFE, methods=("rbpf-hmm", "rbpf-periodic"),
                                                            sessions=(TEST,)))
    task = {t.method: t for t in plan.tasks}
    hom = load_dynamic(plan.day.earlier_grid(TEST))
    planted = _planted(hom)
    planted.save(plan.day.earlier_periodic_grid(TEST))
    R._CACHE.clear()
    log = R._log(plan.day.session(TEST).log)
    t1, t2 = float(log.timestamps[0]), float(log.timestamps[0]) + 6 * 3600.0
    o1, o2 = R._rbpf_options(task["rbpf-periodic"], t1), R._rbpf_options(task["rbpf-periodic"], t2)
    b1 = 0.5 + 0.3 * np.cos(2 * np.pi * t1 / 86400.0)
    np.testing.assert_allclose(o1.initial, b1, atol=1e-6)
    np.testing.assert_allclose(o1.initial, start_belief(planted, t1))
    np.testing.assert_array_equal(o1.stationary, o1.initial)
    assert o1.t_initial == t1 and o2.t_initial == t2
    assert abs(float(o2.initial[0, 0]) - float(o1.initial[0, 0])) > 0.1  # six hours later, another belief
    with pytest.raises(OptionError, match="time of the run's first scan"):
        R._rbpf_options(task["rbpf-periodic"])
    # the built filters: the time-aware one starts from b at t on the homogeneous one's dynamic cells
    _, idx, config, motion, _ = R._common(task["rbpf-periodic"])
    start = 5
    locs = {m: R._localizer(task[m], m, R._map_of(task[m], m), log, idx, config, motion,
                            np.random.default_rng(0), start) for m in task}
    sh, sh0 = locs["rbpf-periodic"].shared, locs["rbpf-hmm"].shared
    np.testing.assert_array_equal(sh.dynamic, sh0.dynamic)
    assert sh.num_dynamic > 0
    b = start_belief(planted, float(log.timestamps[start])).ravel()[sh.cell_index]
    np.testing.assert_allclose(sh.pi, b)
    np.testing.assert_allclose(sh.p_ref, np.clip(b, 0.02, 0.98))
    assert sh.t_ref == float(log.timestamps[start])
    assert not np.allclose(sh0.pi, sh.pi)
    # run_one hands the time of the run's first scan to the options
    seen = []
    real = R._rbpf_options

    def spy(t, t_run=None):
        seen.append(t_run)
        return real(t, t_run)

    monkeypatch.setattr(R, "_rbpf_options", spy)
    row = R.run_one(task["rbpf-periodic"])
    assert seen == [float(log.timestamps[row["start_scan"]])]


def test_day_selection_and_its_errors(week, tmp_path):
    from dyngrid.cli.main import main

    assert select_sessions(week, "2-3", ("s01_0700",)) == ("d02_s01_0700", "d03_s01_0700")
    assert select_sessions(week, "3", None) == ("d03_s01_0700", "d03_s02_0800", "d03_s03_0900")
    assert select_sessions(week, None, None) is None
    for bad, msg in (("0-2", "1 <= D1 <= D2"), ("3-2", "1 <= D1 <= D2"), ("x", "a day D"),
                     ("2-4", "holds days 1 to 3")):
        with pytest.raises(OptionError, match=msg):
            select_sessions(week, bad, None)
    with pytest.raises(OptionError, match="no session 's09_1500'"):
        select_sessions(week, "2-3", ("s09_1500",))
    assert main(["experiment", "tracking", "--data", str(week), "--out", str(tmp_path / "r"), "--days", "2-9",
                 "--history", "earlier", "--runs", "1"]) == 1
    assert not (tmp_path / "r" / "tracking" / "runs.csv").exists()
    with pytest.raises(OptionError, match="rbpf-periodic needs history earlier"):
        ExperimentSpec(name="tracking", methods=("rbpf-periodic",))
    with pytest.raises(OptionError, match="same-hour needs history earlier"):
        ExperimentSpec(name="tracking", methods=("experience",), experience_sessions="same-hour")


def _row(session, method, run, failure, **kw):
    r = {c: None for c in R.COLUMNS}
    r.update(experiment="tracking", session=session, method=method, mode="tracking", run=run, seed=run,
             failure=failure, success=not failure, **kw)
    return r


def test_lifelong_report_counts(tmp_path):
    """Planted rows on days 2 and 3 at 07:00 and 09:00: the per-day and per-hour counts, the experience maps
    lost for N = 2 (fewer than 2 localizers succeeded), the target rates and verdicts."""
    from dyngrid.experiments.lifelong import write_lifelong_report

    sessions = [{"name": f"d0{d}_s0{k}_0{h}00", "day": d, "start_s": h * 3600.0}
                for d in (1, 2, 3) for k, h in ((1, 7), (2, 9))]
    # failures per (session, method) over 4 runs each
    fails = {"rbpf-periodic": {"d02_s01_0700": 0, "d02_s02_0900": 1, "d03_s01_0700": 0, "d03_s02_0900": 0},
             "rbpf-hmm": {"d02_s01_0700": 1, "d02_s02_0900": 2, "d03_s01_0700": 0, "d03_s02_0900": 1},
             "mcl-s": {"d02_s01_0700": 2, "d02_s02_0900": 3, "d03_s01_0700": 1, "d03_s02_0900": 2}}
    rows = []
    for m, per in fails.items():
        for s, k in per.items():
            rows += [_row(s, m, run, run < k) for run in range(4)]
    ok = {"d02_s01_0700": [2, 2, 1, 0], "d02_s02_0900": [2, 2, 2, 2], "d03_s01_0700": [3, 1, 3, 3],
          "d03_s02_0900": [2, 3, 2, 2]}  # successful localizers per run: lost (< 2) in 2, 0, 1, 0 runs
    for s, v in ok.items():
        rows += [_row(s, "experience", run, None, experiences=3, exp_ok_loose=n, exp_ok_tight=0)
                 for run, n in enumerate(v)]
    d = tmp_path / "tracking"
    log = ex.RowLog(d / "runs.csv")
    for r in rows:
        log.append(r)
    spec = ExperimentSpec(name="tracking", methods=tuple(fails) + ("experience",), runs=4, history="earlier",
                          prior="learned", learn_method="count").to_dict()
    (d / "config.json").write_text(json.dumps({"experiment": spec, "day": {"sessions": sessions},
                                               "commands": [{"command": ["dyngrid", "experiment", "x"]}]}))
    md = write_lifelong_report(tmp_path)
    assert md is not None and (tmp_path / "lifelong.png").stat().st_size > 0
    with open(tmp_path / "lifelong_days.csv") as fh:
        days = {(r["day"], r["method"]): (int(r["count"]), int(r["runs"])) for r in csv.DictReader(fh)}
    assert days[("2", "rbpf-periodic")] == (1, 8) and days[("3", "rbpf-periodic")] == (0, 8)
    assert days[("2", "mcl-s")] == (5, 8) and days[("3", "mcl-s")] == (3, 8)
    assert days[("2", "experience-n2")] == (2, 8) and days[("3", "experience-n2")] == (1, 8)
    with open(tmp_path / "lifelong_hours.csv") as fh:
        hours = {(r["time_of_day"], r["method"]): (int(r["count"]), int(r["runs"])) for r in csv.DictReader(fh)}
    assert hours[("07:00", "rbpf-hmm")] == (1, 8) and hours[("09:00", "rbpf-hmm")] == (3, 8)
    assert hours[("07:00", "experience-n2")] == (3, 8)
    with open(tmp_path / "lifelong_targets.csv") as fh:
        t = {r["baseline"]: r for r in csv.DictReader(fh)}
    # mean of the per-session failure rates: MCL-S (2+3+1+2)/16, time-aware 1/16
    assert float(t["mcl-s"]["points"]) == pytest.approx(8 / 16 - 1 / 16)
    assert float(t["mcl-s"]["ratio"]) == pytest.approx(8.0)
    assert float(t["rbpf-hmm"]["points"]) == pytest.approx(4 / 16 - 1 / 16)
    assert float(t["experience-n2"]["points"]) == pytest.approx(3 / 16 - 1 / 16)
    text = md.read_text()
    assert "| measured | 6.2 % (1/16) |" in text
    assert "| verdict | not met |" in text  # 1 of 16 > 2 %
    # fewer than two days of rows: no lifelong report
    one = tmp_path / "one"
    (one / "tracking").mkdir(parents=True)
    log = ex.RowLog(one / "tracking" / "runs.csv")
    for r in rows:
        if r["session"].startswith("d02"):
            log.append(r)
    (one / "tracking" / "config.json").write_text((d / "config.json").read_text())
    assert write_lifelong_report(one) is None
