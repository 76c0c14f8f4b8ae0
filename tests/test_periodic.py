"""FreMEn cell model: planted periodic cells learned back, no period gives the homogeneous prior, the .npz."""

import json

import numpy as np
import pytest

from dyngrid.cli.main import main
from dyngrid.errors import InputError, OptionError
from dyngrid.grid.traversal import GridGeometry
from dyngrid.hmm.dynamic_grid import DynamicGrid, load_dynamic
from dyngrid.hmm.learn import LearnOptions, learn_rates
from dyngrid.hmm.model import stationary
from dyngrid.hmm.observations import CellObservations
from dyngrid.hmm.periodic import (DAY, DEFAULT_PERIODS, WEEK, PeriodicModel, PeriodicOptions, fit_samples,
                                  learn_periodic, start_belief)

T0 = 1780272000.0  # 2026-06-01 00:00 UTC, a Monday


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def _observe(rng, geom, p_of_t, session_times, records=2, h_o=0.9, h_f=0.1):
    """Per session: every cell's state drawn from ``p_of_t(t)`` (C,), then ``records`` hit/miss records of it."""
    C = geom.num_cells
    cells, times, hits, sess = [], [], [], []
    for k, ts in enumerate(session_times):
        state = rng.random(C) < p_of_t(ts)
        for r in range(records):
            cells.append(np.arange(C))
            times.append(np.full(C, ts + 1.0 + r))
            hits.append(rng.random(C) < np.where(state, h_o, h_f))
            sess.append(np.full(C, k))
    return CellObservations.from_sequences(geom, np.concatenate(cells), np.concatenate(times),
                                           np.concatenate(hits), np.concatenate(sess))


# planted cells: (p0, [(period, amplitude, phase), ...])
PLANTED = [
    (0.5, [(DAY, 0.25, 1.0), (WEEK, 0.2, -2.0)]),
    (0.45, [(DAY, 0.3, -2.5)]),
    (0.5, [(DAY / 2, 0.2, 0.4), (WEEK, 0.15, 2.9)]),
]


def test_planted_periodic_cells_are_learned_back():
    """Three cells whose occupancy is a sum of cosines of a day, half a day and a week, states drawn every
    2 minutes for 3 weeks (3 periods of the week, 21 of the day), nine hit/miss records per session: each
    planted component comes back with amplitude within 10 % and phase within 0.1 rad (a day's 0.1 rad is 14
    minutes), p0 within 0.03, and no component is invented (the amplitude's standard error here is about
    0.006, so 10 % is at least 3.5 standard errors).  (With few records per session the per-session state is
    uncertain and the amplitudes shrink by ``E[y | occ] − E[y | free]``: 0.78 for two records.)"""
    rng = np.random.default_rng(11)
    geom = GridGeometry(3, 1, 0.1, 0.0, 0.0)

    def p_of_t(t):
        return np.array([p0 + sum(a * np.cos(2 * np.pi * t / T - ph) for T, a, ph in comps)
                         for p0, comps in PLANTED])

    obs = _observe(rng, geom, p_of_t, T0 + np.arange(0.0, 21 * DAY, 120.0), records=9)
    pm = learn_periodic(obs, PeriodicOptions(components=3))
    assert pm.samples.ravel().tolist() == [21 * 720] * 3
    for c, (p0, comps) in enumerate(PLANTED):
        amp, ph, idx = pm.amplitude[0, c], pm.phase[0, c], pm.index[0, c]
        used = amp > 0
        got = {float(pm.periods[i]): (a, f) for a, f, i in zip(amp[used], ph[used], idx[used])}
        assert set(got) == {T for T, _, _ in comps}, (c, got)
        for T, a, f in comps:
            assert got[T][0] == pytest.approx(a, rel=0.10), (c, T, got[T], a)
            assert abs(_wrap(got[T][1] - f)) <= 0.1, (c, T, got[T], f)
        assert pm.p0[0, c] == pytest.approx(p0, abs=0.03)


def test_robot_hours_only_noise_free_series_is_fitted_exactly():
    """A cell observed only at the robot's hours (hourly 7:00-18:00, 3 weeks) with its exact occupancy as the
    samples: the least-squares fit gets the planted daily and weekly components back to 1e-3 although the
    nights are never seen; the plain spectrum (FreMEn's Σ (y − p0) e^{−iωt} over the samples) does not."""
    t = np.concatenate([T0 + d * DAY + 3600.0 * np.arange(7, 19) for d in range(21)])
    y = 0.45 + 0.3 * np.cos(2 * np.pi * t / DAY - 2.3) + 0.15 * np.cos(2 * np.pi * t / WEEK + 0.7)
    p0, amp, ph, per = fit_samples(t, y, PeriodicOptions(components=2))
    got = dict(zip(per.tolist(), zip(amp, ph)))
    assert set(got) == {DAY, WEEK}
    assert got[DAY][0] == pytest.approx(0.3, abs=1e-3) and abs(_wrap(got[DAY][1] - 2.3)) < 1e-3
    assert got[WEEK][0] == pytest.approx(0.15, abs=1e-3) and abs(_wrap(got[WEEK][1] + 0.7)) < 1e-3
    assert p0 == pytest.approx(0.45, abs=1e-3)
    z = np.mean((y - y.mean()) * np.exp(-2j * np.pi * t / DAY))
    assert abs(2 * abs(z) - 0.3) > 0.03  # the spectrum of the daytime samples is off by more than 10 %


def test_no_period_gives_the_homogeneous_prior():
    """200 cells with a constant occupancy (uniform in 0.05-0.95), a session every 2 hours round the clock
    for two weeks: no cell gets a component, and p(t) at any hour equals the HMM's stationary occupancy
    (count: within 0.02 everywhere; EM: within 0.03), both estimating the same fraction."""
    rng = np.random.default_rng(1)
    geom = GridGeometry(20, 10, 0.1, 0.0, 0.0)
    pi = rng.uniform(0.05, 0.95, geom.num_cells)
    obs = _observe(rng, geom, lambda t: pi, T0 + np.arange(0.0, 14 * DAY, 7200.0), records=5)
    pm = learn_periodic(obs)
    assert int(pm.used_components().max()) == 0
    for method, tol in (("count", 0.02), ("em", 0.03)):
        res = learn_rates(obs, LearnOptions(method=method))
        st = stationary(res.entry_rate, res.exit_rate)
        for h in (3, 9, 15, 21):
            d = np.abs(pm.occupancy_at(T0 + 15 * DAY + 3600.0 * h).ravel() - st)
            assert d.max() <= tol, (method, h, d.max())
    # and both are the planted occupancy up to the sampling error of 168 sessions (sd <= 0.04)
    assert np.quantile(np.abs(pm.p0.ravel() - pi), 0.95) < 0.1


def test_occupancy_at_is_the_formula_clipped():
    rng = np.random.default_rng(3)
    H, W, K = 4, 5, 3
    periods = np.asarray(DEFAULT_PERIODS)
    pm = PeriodicModel(rng.uniform(0.2, 0.8, (H, W)), rng.uniform(0, 0.5, (H, W, K)),
                       rng.uniform(-np.pi, np.pi, (H, W, K)), rng.integers(0, len(periods), (H, W, K)), periods,
                       eps=0.02)
    for t in (0.0, T0 + 12345.6, T0 + 9 * DAY + 7.5 * 3600):
        want = np.empty((H, W))
        for i in range(H):
            for j in range(W):
                v = float(pm.p0[i, j])
                for k in range(K):
                    w = 2 * np.pi / periods[pm.index[i, j, k]]
                    v += float(pm.amplitude[i, j, k]) * np.cos(w * t - float(pm.phase[i, j, k]))
                want[i, j] = min(max(v, 0.02), 0.98)
        np.testing.assert_allclose(pm.occupancy_at(t), want, atol=1e-5)
    assert pm.bytes_per_cell == 4 + 9 * K


def _grid(pm=None, shape=(4, 5)):
    rng = np.random.default_rng(0)
    qe = rng.uniform(1e-6, 1e-4, shape)
    qx = rng.uniform(1e-6, 1e-4, shape)
    return DynamicGrid(qe, qx, stationary(qe, qx), 0.1, (0.0, 0.0, 0.0), T0, periodic=pm)


def _model(shape=(4, 5), K=2):
    rng = np.random.default_rng(4)
    return PeriodicModel(rng.uniform(0.1, 0.9, shape), rng.uniform(0, 0.3, (*shape, K)),
                         rng.uniform(-3, 3, (*shape, K)), rng.integers(0, 28, (*shape, K)), DEFAULT_PERIODS,
                         samples=rng.integers(0, 50, shape))


def test_npz_round_trip_and_start_belief(tmp_path):
    pm = _model()
    dg = _grid(pm)
    dg.save(tmp_path / "p.npz")
    back = load_dynamic(tmp_path / "p.npz")
    assert back.model == "periodic"
    for k in ("p0", "amplitude", "phase", "index", "periods", "samples"):
        np.testing.assert_array_equal(getattr(back.periodic, k), getattr(pm, k))
    t = T0 + 3 * DAY + 9 * 3600
    np.testing.assert_array_equal(start_belief(back, t), pm.occupancy_at(t))
    np.testing.assert_array_equal(back.occupancy_at(t), pm.occupancy_at(t))
    assert back.bytes_per_cell() == {"hmm": 24.0, "periodic": 22.0}
    # a homogeneous grid: no model key in the file, its stationary occupancy as the start belief
    h = _grid()
    h.save(tmp_path / "h.npz")
    assert "model" not in np.load(tmp_path / "h.npz").files
    hb = load_dynamic(tmp_path / "h.npz")
    assert hb.model == "hmm" and hb.periodic is None
    np.testing.assert_allclose(start_belief(hb, t), h.stationary)


@pytest.mark.parametrize("key,value,words", [
    ("periodic_index", lambda a: np.full_like(a, 200), "period indices must lie in 0..27"),
    ("periodic_amplitude", lambda a: np.where(a > 0.1, np.nan, a), "NaN or infinite"),
    ("periodic_amplitude", lambda a: -a, "amplitudes must be >= 0"),
    ("periodic_phase", lambda a: a[..., :1], "expected shape (4, 5, 2)"),
    ("periodic_eps", lambda a: np.float64(0.7), "must lie in [0, 0.5)"),
    ("periodic_periods", lambda a: -a, "periods must be > 0"),
    ("periodic_p0", None, "needs the key(s) periodic_p0"),
    ("model", lambda a: np.str_("fourier"), "unknown cell model 'fourier'"),
])
def test_bad_periodic_file_names_the_key(tmp_path, key, value, words):
    _grid(_model()).save(tmp_path / "p.npz")
    d = dict(np.load(tmp_path / "p.npz"))
    if value is None:
        del d[key]
    else:
        d[key] = value(d[key])
    np.savez(tmp_path / "bad.npz", **d)
    with pytest.raises(InputError) as ei:
        load_dynamic(tmp_path / "bad.npz")
    assert ei.value.field == key and words in str(ei.value), str(ei.value)


def test_options_are_checked():
    for kw in ({"components": -1}, {"components": 1.5}, {"periods": ()}, {"eps": 0.5}, {"min_cycles": -1.0},
               {"h_o": 0.1, "h_f": 0.2}):
        with pytest.raises(OptionError):
            PeriodicOptions(**kw)


def test_cli_learns_periodic_and_reports_bytes_per_cell(tmp_path, capsys):
    d = tmp_path / "days"
    assert main(["simulate", "parking-lot", "--days", "2", "--sessions", "2", "--start-hour", "10",
                 "--duration", "10", "--out", str(d), "--seed", "1", "--quiet"]) == 0
    out = tmp_path / "p.npz"
    assert main(["learn", str(d), "--map", str(d / "static.yaml"), "--out", str(out), "--method", "count",
                 "--model", "periodic", "--components", "2"]) == 0
    text = capsys.readouterr().out
    assert "model periodic: 22 bytes/cell" in text and "with the HMM rates 46 bytes/cell" in text, text
    dg = load_dynamic(out)
    assert dg.model == "periodic" and dg.periodic.components == 2
    man = json.loads((d / "manifest.json").read_text())
    seen = dg.observations > 0
    np.testing.assert_array_equal(dg.periodic.samples > 0, seen)
    assert dg.periodic.samples.max() == len(man["sessions"])
    # the default model is unchanged: the rates only, and the same rates as with --model periodic
    out2 = tmp_path / "h.npz"
    assert main(["learn", str(d), "--map", str(d / "static.yaml"), "--out", str(out2), "--method", "count"]) == 0
    assert "model hmm: 24 bytes/cell" in capsys.readouterr().out
    h = load_dynamic(out2)
    assert h.model == "hmm"
    np.testing.assert_array_equal(h.entry_rate, dg.entry_rate)
    np.testing.assert_array_equal(h.exit_rate, dg.exit_rate)
    assert main(["learn", str(d), "--map", str(d / "static.yaml"), "--out", str(tmp_path / "x.npz"),
                 "--model", "periodic", "--components", "40"]) == 1
    assert "components must be an integer in 0..16" in capsys.readouterr().err
    assert main(["learn", str(d), "--map", str(d / "static.yaml"), "--out", str(tmp_path / "x.npz"),
                 "--components", "2"]) == 1
    assert "add --model periodic" in capsys.readouterr().err
    # no components at all: p(t) = p0, and the file reads back
    assert main(["learn", str(d), "--map", str(d / "static.yaml"), "--out", str(tmp_path / "k0.npz"),
                 "--method", "count", "--model", "periodic", "--components", "0"]) == 0
    assert "model periodic: 4 bytes/cell" in capsys.readouterr().out
    k0 = load_dynamic(tmp_path / "k0.npz")
    np.testing.assert_allclose(k0.occupancy_at(T0 + 5 * DAY), np.clip(k0.periodic.p0, 0.01, 0.99), rtol=1e-6)
