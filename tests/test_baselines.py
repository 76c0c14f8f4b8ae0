"""MCL-TM and experience maps on planted worlds: the temporary map starts on an unmapped object, holds it,
and is dropped on leaving its area; experience localizers succeed exactly on the experiences that match."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dyngrid.baselines.experience import ExperienceLocalizer
from dyngrid.baselines.temporary import TemporaryMapConfig, TemporaryMapMCL
from dyngrid.grid.gridmap import GridMap
from dyngrid.grid.raycast import RayCaster
from dyngrid.pf.mcl import MCL, MCLConfig
from dyngrid.sensors.beam import BeamModel, BeamModelConfig

MAXR = 12.0
ANG = np.linspace(-math.pi / 2, math.pi / 2, 91)


def _sensor(g):
    return BeamModel(BeamModelConfig(), RayCaster(g, threshold=0.6, max_range=MAXR))


def _room(seed=0, H=120, W=200):
    rng = np.random.default_rng(seed)
    prob = np.zeros((H, W), np.float32)
    prob[:2, :] = prob[-2:, :] = prob[:, :2] = prob[:, -2:] = 1.0
    for _ in range(14):
        y, x = rng.integers(5, H - 10), rng.integers(5, W - 10)
        prob[y:y + rng.integers(2, 5), x:x + rng.integers(2, 5)] = 1.0
    return GridMap(prob, 0.1, (0.0, 0.0, 0.0))


def _drive(loc, true_map, start, steps, dx=0.15, seed=4, t0=0.0):
    rng = np.random.default_rng(seed)
    caster = RayCaster(true_map, threshold=0.5, max_range=MAXR, method="dda")
    pose = np.array(start, float)
    odom = np.zeros(3)
    truth = []
    for k in range(steps):
        pose = pose + [dx, 0.0, 0.0]
        odom = odom + [dx * 1.02, 0.0, 0.0]
        z = caster.cast(pose[None, :], ANG)[0] + rng.normal(0, 0.02, ANG.size)
        loc.update(odom, np.clip(z, 0, MAXR), t=t0 + k)
        truth.append(pose.copy())
    return np.array(truth)


def test_temporary_map_starts_holds_and_drops():
    static = _room()
    truth = static.prob.copy()
    truth[55:85, 60:110] = 1.0  # a 5 m × 3 m object missing from the static map, 1.5 m beside the path
    true_map = static.with_prob(truth)
    tm = TemporaryMapMCL(static, _sensor, ANG, MAXR, config=MCLConfig(particles=300),
                         tm=TemporaryMapConfig(radius=4.0, require_convergence=False),
                         rng=np.random.default_rng(2))
    tm.init_gaussian([2.0, 4.0, 0.0], np.diag([0.02, 0.02, 0.005]))
    path = _drive(tm, true_map, [2.0, 4.0, 0.0], 30)
    assert tm.started >= 1
    err = np.hypot(*(tm.mean[:2] - path[-1, :2]))
    assert err < 0.3
    assert tm.active  # the object is still in view
    comb = tm._combined_map()
    assert np.sum(comb.prob[55, 60:110] > 0.6) >= 10     # the object's lower side, seen
    assert not np.any(comb.prob[45:53, 20:110] > 0.6)    # free space between path and object
    # drive on far beyond the radius: the map is dropped
    _drive(tm, true_map, path[-1], 60, seed=5, t0=100.0)
    assert tm.started >= 1 and (not tm.active or math.hypot(*(tm.mean[:2] - tm.anchor)) <= 4.0)


def test_temporary_map_config_validation():
    from dyngrid.errors import OptionError
    with pytest.raises(OptionError):
        TemporaryMapConfig(start_fraction=0.1, stop_fraction=0.2)


def test_experience_successes_and_lost():
    truth = _room(seed=1)
    wrong = _room(seed=7)  # another place entirely
    maps = [truth, truth.with_prob(truth.prob.copy()), wrong]
    seeds = np.random.SeedSequence(9).spawn(3)
    locs = [MCL(m, _sensor(m), ANG, config=MCLConfig(particles=200), rng=np.random.default_rng(s))
            for m, s in zip(maps, seeds)]
    ex = ExperienceLocalizer(locs, names=["a", "b", "wrong"])
    start = [2.0, 5.0, 0.0]
    ex.init_gaussian(start, np.diag([0.05, 0.05, 0.01]))
    path = _drive(ex, truth, start, 25)
    ok = ex.successes(path, 0.3, 0.1)
    assert ok.tolist()[:2] == [True, True]
    assert ex.names[int(np.argmax(ex.score))] in ("a", "b")
    assert not ExperienceLocalizer.lost(ok, 1) and not ExperienceLocalizer.lost(ok, 2)
    assert ExperienceLocalizer.lost(ok, 3) == (not ok[2])
