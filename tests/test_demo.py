"""``dyngrid demo`` end to end on a tiny setting: the day, the table of all four methods, the map outputs."""

from __future__ import annotations

from dyngrid.cli.main import main
from dyngrid.io.mapserver import load_map


def test_demo_runs_end_to_end(tmp_path, capsys):
    rc = main(["demo", "--out", str(tmp_path), "--runs", "1", "--particles", "60", "--workers", "1"])
    out = capsys.readouterr().out
    assert rc == 0
    for label in ("MCL-GT", "MCL-S", "MCL-TM", "RBPF-HMM"):
        assert f"   {label}" in out
    assert (tmp_path / "results" / "tracking" / "runs.csv").exists()
    current = load_map(tmp_path / "rbpf_current_map.yaml")
    assert current.shape == load_map(tmp_path / "results" / "cache" / "mcl_s.yaml").shape
    assert (tmp_path / "rbpf_current_map.png").stat().st_size > 10_000
