"""The laser's field of view from the data (dyngrid.slam.fan): a 361-beam scan over 360° written as FLASER
(which CARMEN reads as 0.5° over 180°) is recognised, a 180° one is left alone; the CLI option and PARAMs."""

import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from naive_slam import cast, loop_world  # noqa: E402

from dyngrid.errors import InputError, OptionError  # noqa: E402
from dyngrid.geometry import ominus, oplus  # noqa: E402
from dyngrid.io.carmen import flaser_angles  # noqa: E402
from dyngrid.io.scanlog import LaserConfig, ScanLog  # noqa: E402
from dyngrid.slam.fan import fan_check, fan_layout, fov_of, resolve_fan, states_angles, with_fan  # noqa: E402


def _turning_path():
    """The block's loop driven at 0.2 m a scan, turning at the corners in 0.15 rad steps."""
    corners = [(2, 2), (18, 2), (18, 10), (2, 10), (2, 2)]
    pts = []
    for (ax, ay), (bx, by) in zip(corners[:-1], corners[1:]):
        th = math.atan2(by - ay, bx - ax)
        if pts:  # turn on the spot from the last heading to this one
            th0 = pts[-1][2]
            for a in np.arange(0.15, abs(math.remainder(th - th0, 2 * math.pi)), 0.15):
                pts.append((ax, ay, th0 + math.copysign(a, math.remainder(th - th0, 2 * math.pi))))
        n = int(round(math.hypot(bx - ax, by - ay) / 0.2))
        pts += [(ax + (bx - ax) * k / n, ay + (by - ay) * k / n, th) for k in range(n)]
    return np.array(pts)


def _log(true_fov, n=361, seed=0):
    """Scans cast over ``true_fov`` degrees; the log says CARMEN's 180° layout (as a FLASER file would)."""
    rng = np.random.default_rng(seed)
    segs = loop_world(seed)
    truth = _turning_path()
    amin, inc = fan_layout(n, true_fov)
    ang = amin + inc * np.arange(n)
    ranges = np.array([cast(segs, p, ang, 30.0) for p in truth]) + rng.normal(0, 0.01, (len(truth), n))
    inc_n = ominus(truth[:-1], truth[1:]) + rng.normal(0, 1, (len(truth) - 1, 3)) * [0.01, 0.01, 0.005]
    odo = [truth[0]]
    for u in inc_n:
        odo.append(oplus(odo[-1], u))
    odo = np.array(odo)
    fa, fi = flaser_angles(n)
    t = 100.0 + 0.2 * np.arange(len(truth))
    log = ScanLog(timestamps=t, ranges=ranges, odom=odo, pose=odo.copy(), laser=LaserConfig(n, fa, fi, 30.0),
                  stamp_strings=[f"{v:.6f}" for v in t])
    return log, truth


def test_fan_layout():
    a, i = fan_layout(361, 360.0)
    assert a == -math.pi and abs(i - math.radians(1.0)) < 1e-15
    a, i = fan_layout(360, 360.0)
    assert abs(i * 360 - 2 * math.pi) < 1e-12
    assert fan_layout(361, 180.0) == flaser_angles(361)
    a, i = fan_layout(1081, 270.0)
    assert abs(a + math.radians(135.0)) < 1e-12 and abs(i - math.radians(0.25)) < 1e-12
    for n in (360, 361):
        for fov in (180.0, 270.0, 360.0):
            a, i = fan_layout(n, fov)
            assert abs(fov_of(LaserConfig(n, a, i, 30.0)) - fov) < 1e-9, (n, fov)
    with pytest.raises(ValueError):
        fan_layout(361, 400.0)


@pytest.mark.parametrize("true_fov", [360.0, 180.0])
def test_fan_check_finds_the_fan_the_scans_were_cast_over(true_fov):
    log, _ = _log(true_fov)
    chk = fan_check(log)
    assert chk.pairs >= 5 and chk.best == true_fov
    other = 180.0 if true_fov == 360.0 else 360.0
    assert chk.scores[true_fov] >= chk.scores[other] + 0.2, chk.scores
    out, info = resolve_fan(log)
    assert info["fov_deg"] == true_fov and abs(fov_of(out.laser) - true_fov) < 1e-9
    assert info["source"] == ("data" if true_fov == 360.0 else "log")
    assert (info["note"] is not None) == (true_fov == 360.0)


def test_graph_slam_on_a_360_degree_fan_needs_the_right_fan():
    """Planted truth: with the fan from the data the trajectory follows the truth (5 cm RMS); read as
    CARMEN's 180° it does not (the cause of the failure, not a property of SLAM)."""
    from dyngrid.metrics.ate import ate
    from dyngrid.slam.graph import GraphSlamOptions, graph_slam

    log, truth = _log(360.0)
    opt = GraphSlamOptions(final_refine=False)
    fixed, _ = resolve_fan(log)
    good = ate(log.timestamps, graph_slam(fixed, opt).poses, log.timestamps, truth).rmse
    bad = ate(log.timestamps, graph_slam(log, opt).poses, log.timestamps, truth).rmse
    assert good < 0.05, good
    assert bad > 5 * good, (bad, good)


def test_resolve_fan_option_params_and_stated_logs():
    log, _ = _log(360.0)
    short = log.subset(slice(0, 40))
    out, info = resolve_fan(short, fov=360.0)
    assert info["source"] == "option" and abs(fov_of(out.laser) - 360.0) < 1e-9
    with pytest.raises(OptionError):
        resolve_fan(short, fov=0.0)
    out, info = resolve_fan(log, stated=True)  # a log with its own angles keeps them
    assert info["source"] == "log" and out.laser == log.laser
    p = replace(short, params={"laser_front_laser_resolution": "1.0"})
    out, info = resolve_fan(p)
    assert info == dict(source="PARAM", fov_deg=360.0, note=None)
    p = replace(short, params={"laser_front_laser_fov": "180"})
    assert resolve_fan(p)[1]["fov_deg"] == 180.0
    with pytest.raises(InputError, match="laser_front_laser_fov"):
        resolve_fan(replace(short, params={"laser_front_laser_fov": "wide"}))
    with pytest.raises(InputError, match="not in"):
        resolve_fan(replace(short, params={"laser_front_laser_fov": "720"}))


def test_states_angles(tmp_path):
    from dyngrid.io.carmen import write_scanlog

    log, _ = _log(180.0)
    log = log.subset(slice(0, 5))
    write_scanlog(tmp_path / "f.log", log, kind="FLASER")
    write_scanlog(tmp_path / "r.log", log, kind="ROBOTLASER1", odom=False)
    assert not states_angles(tmp_path / "f.log")
    assert states_angles(tmp_path / "r.log")


def test_cli_uses_the_fan_from_the_data(tmp_path):
    import json

    from dyngrid.cli.main import main
    from dyngrid.io.carmen import write_scanlog

    log, _ = _log(360.0)
    write_scanlog(tmp_path / "f.log", log, kind="FLASER", odom=False)
    rc = main(["slam", str(tmp_path / "f.log"), "--out", str(tmp_path / "t.tum"), "--no-refine",
               "--report", str(tmp_path / "r.json")])
    assert rc == 0
    rep = json.loads((tmp_path / "r.json").read_text())
    assert rep["fan"]["source"] == "data" and rep["fan"]["fov_deg"] == 360.0
    assert abs(rep["laser"]["angle_increment_deg"] - 1.0) < 1e-9
    assert main(["slam", str(tmp_path / "f.log"), "--out", str(tmp_path / "u.tum"), "--fov", "-3"]) != 0
