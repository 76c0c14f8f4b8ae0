"""``dyngrid sessions concat`` and smoke tests of the simulate / show commands."""

import json
from pathlib import Path

import numpy as np
import pytest

from dyngrid.cli.main import main
from dyngrid.geometry import ominus
from dyngrid.io.carmen import read_scanlog
from dyngrid.sim.concat import concat_logs

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def simdir(tmp_path_factory):
    d = tmp_path_factory.mktemp("sim")
    assert main(["simulate", "parking-lot", "--out", str(d), "--sessions", "2", "--duration", "30",
                 "--seed", "2", "--quiet"]) == 0
    return d


def test_concat_aligns_odometry_and_time(simdir, tmp_path):
    man = json.loads((simdir / "manifest.json").read_text())
    logs = [simdir / s["log"] for s in man["sessions"]]
    out = tmp_path / "all.log"
    info = concat_logs(logs, out)
    parts = [read_scanlog(p) for p in logs]
    joined = read_scanlog(out)
    n0 = len(parts[0])
    assert len(joined) == n0 + len(parts[1])
    assert np.all(np.diff(joined.timestamps) > 0)
    dt = np.median(np.diff(parts[0].timestamps))
    assert joined.timestamps[n0] - joined.timestamps[n0 - 1] == pytest.approx(dt, abs=1e-5)
    # the second log starts where the first ended, and its own relative motion is unchanged
    np.testing.assert_allclose(joined.odom[n0], joined.odom[n0 - 1], atol=2e-6)
    rel_a = ominus(parts[1].odom[:-1], parts[1].odom[1:])
    rel_b = ominus(joined.odom[n0:-1], joined.odom[n0 + 1:])
    np.testing.assert_allclose(rel_a, rel_b, atol=5e-6)
    # TRUEPOS stays in the world frame; ranges are untouched
    np.testing.assert_allclose(joined.true_pose[n0:], parts[1].true_pose, atol=1e-6)
    np.testing.assert_array_equal(joined.ranges[n0:], parts[1].ranges)
    np.testing.assert_array_equal(joined.odom[:n0], parts[0].odom)
    assert info["time_shifts"][0] == 0.0 and info["time_shifts"][1] < 0  # hours apart → pulled together


def test_concat_truepos_alignment_keeps_the_true_junction_motion(simdir, tmp_path):
    """``align="truepos"``: across the junction the odometry moves as the robot truly did (planted: the
    TRUEPOS of both logs), and inside each log nothing changes."""
    man = json.loads((simdir / "manifest.json").read_text())
    logs = [simdir / s["log"] for s in man["sessions"]]
    parts = [read_scanlog(p) for p in logs]
    out = tmp_path / "aligned.log"
    info = concat_logs(logs, out, align="truepos")
    assert info["align"] == "truepos"
    joined = read_scanlog(out)
    n0 = len(parts[0])
    true_jump = ominus(parts[0].true_pose[n0 - 1], parts[1].true_pose[0])
    odo_jump = ominus(joined.odom[n0 - 1], joined.odom[n0])
    # the scans' odometry is a few ms away from the TRUEPOS stamps: allow the motion within that interval
    np.testing.assert_allclose(odo_jump[:2], true_jump[:2], atol=0.05)
    assert abs(odo_jump[2] - true_jump[2]) < 0.02
    assert np.hypot(*true_jump[:2]) > 0.5 or abs(true_jump[2]) > 0.1  # the junction really is a jump
    rel_a = ominus(parts[1].odom[:-1], parts[1].odom[1:])
    rel_b = ominus(joined.odom[n0:-1], joined.odom[n0 + 1:])
    np.testing.assert_allclose(rel_b, rel_a, atol=2e-6)
    np.testing.assert_allclose(joined.true_pose[n0:], parts[1].true_pose, atol=1e-6)


def test_concat_align_errors(simdir, tmp_path):
    from dyngrid.errors import InputError

    man = json.loads((simdir / "manifest.json").read_text())
    logs = [simdir / s["log"] for s in man["sessions"]]
    with pytest.raises(InputError, match="align"):
        concat_logs(logs, tmp_path / "x.log", align="nearest")
    # a log without TRUEPOS cannot be aligned on the truth
    bare = tmp_path / "bare.log"
    bare.write_text("".join(ln for ln in logs[1].read_text().splitlines(True) if not ln.startswith("TRUEPOS")))
    with pytest.raises(InputError, match="TRUEPOS"):
        concat_logs([logs[0], bare], tmp_path / "y.log", align="truepos")


def test_concat_cli_with_manifest_and_refuses_to_overwrite(simdir, tmp_path, capsys):
    out = tmp_path / "day.log.gz"
    assert main(["sessions", "concat", str(simdir / "manifest.json"), "--out", str(out)]) == 0
    assert len(read_scanlog(out)) == sum(s["scans"] for s in
                                         json.loads((simdir / "manifest.json").read_text())["sessions"])
    log = next(simdir.glob("*.log"))
    assert main(["sessions", "concat", str(log), "--out", str(log)]) == 1
    assert "overwrite" in capsys.readouterr().err


def test_show_draws_a_day_and_single_maps(simdir, tmp_path):
    png = tmp_path / "day.png"
    assert main(["show", str(simdir), "--out", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    png2 = tmp_path / "two.png"
    assert main(["show", str(simdir / "static.yaml"), str(simdir / "s01_0700.yaml"), "--out", str(png2),
                 "--titles", "empty", "7 am"]) == 0
    assert png2.stat().st_size > 1000
    png3 = tmp_path / "routes.png"
    assert main(["show", str(simdir / "manifest.json"), "--routes", "--columns", "1", "--out", str(png3)]) == 0
    assert png3.read_bytes() != png.read_bytes()


def test_simulate_world_file_and_bad_world_error(tmp_path, capsys):
    out = tmp_path / "wh"
    assert main(["simulate", "world", str(ROOT / "maps" / "warehouse.yaml"), "--out", str(out),
                 "--quiet"]) == 0
    man = json.loads((out / "manifest.json").read_text())
    assert [s["name"] for s in man["sessions"]] == ["morning", "midday", "afternoon"]
    assert min(s["endpoints_on_occupied"] for s in man["sessions"]) > 0.99
    # schedules are half-open [t0, t1): pallet-2 (09:00-15:00) is gone at 15:00
    assert [s["semi_static_names"] for s in man["sessions"]] == [
        ["pallet-1", "pallet-3", "bin-1"], ["pallet-2", "cart-1", "bin-1"], ["pallet-3", "bin-1"]]
    bad = tmp_path / "bad.yaml"
    bad.write_text((ROOT / "maps" / "warehouse.yaml").read_text().replace(
        'present: [["07:00", "10:30"]]', 'present: [["10:30", "07:00"]]'))
    assert main(["simulate", "world", str(bad), "--out", str(tmp_path / "x")]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "bad.yaml" in err and "pallet-1" in err and "ends before it starts" in err


def test_simulate_option_errors(tmp_path, capsys):
    assert main(["simulate", "parking-lot", "--out", str(tmp_path), "--sessions", "30"]) == 1
    assert "midnight" in capsys.readouterr().err
    assert main(["simulate", "parking-lot", "--out", str(tmp_path), "--every", "0"]) == 1
    assert "--every" in capsys.readouterr().err


def test_reduced_day_preset(tmp_path):
    assert main(["simulate", "parking-lot", "--reduced", "--out", str(tmp_path), "--quiet"]) == 0
    man = json.loads((tmp_path / "manifest.json").read_text())
    assert [s["start"] for s in man["sessions"]] == ["08:00", "13:00", "18:00"]
    cars = [s["parked_cars"] for s in man["sessions"]]
    assert cars[1] > 2 * max(cars[0], cars[2])  # empty-ish, full, emptying
    assert all(250 <= s["scans"] <= 400 for s in man["sessions"])  # ~60 s at 5 Hz
