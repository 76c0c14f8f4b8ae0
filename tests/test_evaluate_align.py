"""``dyngrid evaluate --align``: the SE(2) least-squares alignment of the estimate onto a reference recorded in
another fixed frame, against a planted rigid transform (exact on noise-free data, within its standard error with
noise), and the unaligned ATE without it."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dyngrid.cli.main import main
from dyngrid.geometry import oplus, wrap_angle
from dyngrid.io.tum import write_tum
from dyngrid.metrics.ate import ate

# cos 0.6, sin 0.8: rotating points on a 5 mm grid lands them on the micrometre grid the TUM files are written on,
# so the reference file holds the planted transform's image exactly.
PHI = float(np.arctan2(0.8, 0.6))
T = np.array([3.125, -2.5, PHI])


def _path(rng, n):
    """A drive on the 5 mm grid: n poses, steps of 0.1-0.4 m, headings along the motion."""
    steps = rng.integers(20, 80, size=(n, 2)) * 0.005 * rng.choice([-1, 1], size=(n, 2))
    xy = np.round(np.cumsum(steps, axis=0) / 0.005) * 0.005
    yaw = wrap_angle(np.arctan2(steps[:, 1], steps[:, 0]))
    return np.column_stack([xy, yaw])


def _evaluate(capsys, est, ref, *extra):
    capsys.readouterr()
    assert main(["evaluate", str(est), "--reference", str(ref), *extra]) == 0
    return capsys.readouterr().out


def test_align_recovers_a_planted_transform_exactly(tmp_path, capsys):
    rng = np.random.default_rng(7)
    est = _path(rng, 300)
    ref = oplus(T[None, :], est)  # the truth, recorded in a frame T away from the estimate's
    t = 100.0 + 0.1 * np.arange(len(est))
    write_tum(tmp_path / "est.tum", t, est)
    write_tum(tmp_path / "ref.tum", t, ref)
    out = json.loads(_evaluate(capsys, tmp_path / "est.tum", tmp_path / "ref.tum", "--align", "--json"))
    a = out["alignment"]
    assert abs(a["dx"] - T[0]) < 1e-9 and abs(a["dy"] - T[1]) < 1e-9
    assert abs(wrap_angle(a["dyaw"] - T[2])) < 1e-9
    assert a["dyaw_deg"] == pytest.approx(np.degrees(PHI), abs=1e-7)
    assert out["ate"]["aligned"] is True and out["ate"]["n_matched"] == len(est)
    assert out["ate"]["rmse"] < 1e-9 and out["ate"]["rot_rmse"] < 1e-6  # quaternions: 9 decimals
    text = _evaluate(capsys, tmp_path / "est.tum", tmp_path / "ref.tum", "--align")
    assert f"dx {T[0]:.4f} m, dy {T[1]:.4f} m, dyaw {PHI:.6f} rad" in text

    # without --align the poses are compared as they are: the distance of each pose to its image under T
    raw = json.loads(_evaluate(capsys, tmp_path / "est.tum", tmp_path / "ref.tum", "--json"))
    d = np.hypot(*(ref[:, :2] - est[:, :2]).T)
    assert raw["ate"]["aligned"] is False and "alignment" not in raw
    assert raw["ate"]["rmse"] == pytest.approx(np.sqrt(np.mean(d ** 2)), abs=2e-6)
    assert raw["ate"]["max"] == pytest.approx(d.max(), abs=2e-6)
    assert raw["ate"]["rot_mean"] == pytest.approx(np.degrees(PHI), abs=1e-6)
    assert "unaligned" in _evaluate(capsys, tmp_path / "est.tum", tmp_path / "ref.tum")


def test_align_with_noise_within_its_standard_error(tmp_path, capsys):
    """Position noise σ on the estimate: the rotation's standard error is σ / sqrt(Σ|a_k|²) (a_k: the estimate's
    positions about their centroid c), the translation's about σ·sqrt(2/K) + |c|·std(φ); the test allows 5 of
    them.  The aligned RMSE is the least-squares optimum, so it is at most the error at the planted transform
    (the noise's own RMS)."""
    rng = np.random.default_rng(11)
    clean = _path(rng, 400)
    ref = oplus(T[None, :], clean)
    sigma = 0.05
    noise = rng.normal(0.0, sigma, size=(len(clean), 2))
    est = clean.copy()
    est[:, :2] += noise
    t = np.arange(len(est)) * 0.1
    write_tum(tmp_path / "est.tum", t, est)
    write_tum(tmp_path / "ref.tum", t, ref)
    out = json.loads(_evaluate(capsys, tmp_path / "est.tum", tmp_path / "ref.tum", "--align", "--json"))
    a = out["alignment"]
    c = est[:, :2].mean(axis=0)
    sd_phi = sigma / np.sqrt(np.sum((est[:, :2] - c) ** 2))
    sd_t = sigma * np.sqrt(2.0 / len(est)) + np.hypot(*c) * sd_phi
    assert abs(wrap_angle(a["dyaw"] - PHI)) < 5 * sd_phi
    assert np.hypot(a["dx"] - T[0], a["dy"] - T[1]) < 5 * sd_t
    noise_rms = np.sqrt(np.mean(np.sum(noise ** 2, axis=1)))
    assert out["ate"]["rmse"] <= noise_rms + 1e-5  # TUM's micrometres
    assert out["ate"]["rmse"] == pytest.approx(noise_rms, rel=0.05)


def test_ate_alignment_of_a_general_angle_is_exact_in_memory():
    """Any rotation (not only the grid-friendly one of the files): T recovered to 1e-9 from noise-free poses."""
    rng = np.random.default_rng(5)
    for phi in (-3.0, -0.7, 0.3, 2.9):
        est = np.column_stack([rng.uniform(-30, 30, (150, 2)), rng.uniform(-np.pi, np.pi, 150)])
        planted = np.array([-7.3, 12.9, phi])
        ref = oplus(planted[None, :], est)
        t = np.arange(150) * 0.2
        r = ate(t, est, t, ref, align=True)
        assert np.allclose(r.alignment[:2], planted[:2], atol=1e-9)
        assert abs(wrap_angle(r.alignment[2] - phi)) < 1e-9
        assert r.rmse < 1e-9
        raw = ate(t, est, t, ref, align=False)
        assert raw.alignment == (0.0, 0.0, 0.0) and raw.rmse > 1.0
