"""The odometry direction check (:mod:`dyngrid.pf.odomcheck`) on planted reversals."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from dyngrid.errors import OptionError
from dyngrid.geometry import oplus
from dyngrid.grid.gridmap import GridMap
from dyngrid.grid.raycast import RayCaster
from dyngrid.pf.mcl import MCL, MCLConfig
from dyngrid.pf.odomcheck import DirectionCheck, DirectionCheckConfig
from dyngrid.sensors.beam import BeamModel, BeamModelConfig

ANGLES = np.linspace(-math.pi / 2, math.pi / 2, 61)
MAX_RANGE = 10.0


def _room():
    """A 20 m × 8 m corridor-like room with boxes along its walls (0.05 m cells)."""
    H, W = 160, 400
    prob = np.zeros((H, W), np.float32)
    prob[:3, :] = prob[-3:, :] = prob[:, :3] = prob[:, -3:] = 1.0
    rng = np.random.default_rng(4)
    for _ in range(30):
        x = rng.integers(10, W - 20)
        y = rng.choice([rng.integers(3, 20), rng.integers(H - 20, H - 3)])
        prob[y:y + rng.integers(4, 12), x:x + rng.integers(4, 16)] = 1.0
    return GridMap(prob, 0.05, (0.0, 0.0, 0.0))


def _drive(reversed_steps, n=40, step=0.3, seed=0):
    """True poses driving along the room (backwards on ``reversed_steps``), the odometry that reports every
    step as forward, and the scans (σ 1 cm)."""
    g = _room()
    rc = RayCaster(g, threshold=0.5, max_range=MAX_RANGE, method="dda")
    rng = np.random.default_rng(seed)
    truth = [np.array([8.0, 4.0, 0.02])]
    odom = [np.array([0.0, 0.0, 0.0])]
    for k in range(1, n):
        turn = 0.03 * math.sin(k / 4.0)
        sign = -1.0 if k in reversed_steps else 1.0
        truth.append(oplus(truth[-1], np.array([sign * step, 0.0, turn])))
        odom.append(oplus(odom[-1], np.array([step, 0.0, turn])))
    truth = np.array(truth)
    scans = rc.cast(truth, ANGLES) + rng.normal(0, 0.01, (n, ANGLES.size))
    return g, truth, np.array(odom), np.clip(scans, 0.05, MAX_RANGE)


def test_check_finds_every_planted_reversal_and_flips_no_forward_step():
    rev = set(range(10, 16)) | {25, 26, 33}
    _, _, odom, scans = _drive(rev)
    chk = DirectionCheck(ANGLES, MAX_RANGE)
    flagged = set()
    for k in range(1, len(odom)):
        out = chk.step(odom[k - 1], odom[k], scans[k - 1], scans[k])
        if not np.allclose(out, odom[k]):
            flagged.add(k)
            # the reversed step: the translation negated in the previous pose's frame, the turn kept
            back = oplus(odom[k - 1], np.array([-0.3, 0.0, 0.03 * math.sin(k / 4.0)]))
            np.testing.assert_allclose(out, back, atol=1e-9)
    assert flagged == rev
    assert (chk.checked, chk.reversed) == (len(odom) - 1, len(rev))


def test_short_steps_and_empty_scans_are_not_checked():
    chk = DirectionCheck(ANGLES, MAX_RANGE)
    z = np.full(ANGLES.size, MAX_RANGE)  # no returns: no points
    o0, o1 = np.zeros(3), np.array([0.05, 0.0, 0.0])
    np.testing.assert_array_equal(chk.step(o0, o1, z, z), o1)
    assert chk.checked == 0
    o1 = np.array([0.3, 0.0, 0.0])
    np.testing.assert_array_equal(chk.step(o0, o1, z, z), o1)  # checked, no evidence: the odometry
    assert (chk.checked, chk.reversed) == (1, 0)


def _mcl(g, check: bool, seed: int):
    cfg = MCLConfig(particles=300, update_min_d=0.0, update_min_a=0.0,
                    direction_check=DirectionCheckConfig() if check else None)
    sensor = BeamModel(BeamModelConfig(), RayCaster(g, threshold=0.5, max_range=MAX_RANGE))
    return MCL(g, sensor, ANGLES, config=cfg, rng=np.random.default_rng(seed))


@pytest.mark.parametrize("seed", [0, 1])
def test_mcl_follows_a_reversal_the_odometry_reports_as_forward(seed):
    """Six steps of 0.3 m backwards that the odometry reports as forward: with the check the filter stays
    within 0.15 m of the truth; without it, it ends more than 1 m off (the particles only ever move
    forward), so the test can fail."""
    g, truth, odom, scans = _drive(set(range(10, 16)), n=24, seed=seed)
    errs = {}
    for check in (False, True):
        f = _mcl(g, check, seed)
        f.init_gaussian(truth[0], np.diag([0.01, 0.01, 0.001]))
        e = []
        for k in range(len(odom)):
            f.update(odom[k], scans[k])
            e.append(math.hypot(*(f.mean[:2] - truth[k, :2])))
        errs[check] = max(e)
    assert errs[True] < 0.15, errs
    assert errs[False] > 1.0, errs


def test_without_the_check_the_filter_is_unchanged():
    """``direction_check=None`` draws and moves exactly as before: two filters, one with the check on a log
    without reversals, give the same particles bit for bit when the check never flips a step."""
    g, truth, odom, scans = _drive(set(), n=12)
    a, b = _mcl(g, False, 3), _mcl(g, True, 3)
    for f in (a, b):
        f.init_gaussian(truth[0], np.diag([0.01, 0.01, 0.001]))
        for k in range(len(odom)):
            f.update(odom[k], scans[k])
    assert b.direction_checker.reversed == 0 and b.direction_checker.checked == len(odom) - 1
    np.testing.assert_array_equal(a.particles, b.particles)


@pytest.mark.parametrize("bad", [dict(sigma=0.0), dict(rotation_steps=4), dict(max_points=2), dict(margin=-1.0)])
def test_bad_direction_check_options_are_errors(bad):
    with pytest.raises(OptionError):
        DirectionCheckConfig(**bad)


def test_mcl_config_rejects_a_wrong_direction_check_type():
    with pytest.raises(OptionError, match="direction_check"):
        dataclasses.replace(MCLConfig(), direction_check=True)


def test_the_real_log_defaults_check_the_direction_and_the_paper_methods_do_not():
    from dyngrid.localize import localize_defaults
    from dyngrid.options import filter_options
    from dyngrid.pf.defaults import default_config

    assert isinstance(default_config().direction_check, DirectionCheckConfig)
    for method in ("mcl", "static-robust", "static-rejection"):
        assert localize_defaults(method, "tracking")["direction_check"] is True
    for method in ("rbpf-hmm", "mcl-tm", "experience"):
        assert localize_defaults(method, "tracking")["direction_check"] is False
    on, _ = filter_options("mcl", {"direction_check": True})
    off, _ = filter_options("mcl", {"direction_check": False})
    assert isinstance(on.direction_check, DirectionCheckConfig) and off.direction_check is None


def test_rbpf_hmm_refuses_the_direction_check():
    from dyngrid.options import filter_options

    with pytest.raises(OptionError, match="rbpf-hmm"):
        filter_options("rbpf-hmm", {"direction_check": True})
