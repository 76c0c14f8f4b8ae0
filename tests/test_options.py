"""One option path: ``dyngrid localize``'s arguments and an experiment's configuration give the same typed options
under the same names (dyngrid.options), experiment configurations written with the earlier ``rbpf_*`` names
read as the current ones, and each method's options are checked once, where they are built."""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import pytest

from dyngrid.errors import OptionError
from dyngrid.options import (LEGACY_NAMES, BeamOptions, FieldOptions, RBPFHMMOptions, canonical_names,
                             filter_options, method_options)

REPO = Path(__file__).resolve().parents[1]


def _localize_args(*argv):
    from dyngrid.cli import cmd_localize

    p = argparse.ArgumentParser()
    cmd_localize.add_parser(p.add_subparsers())
    return vars(p.parse_args(["localize", "LOG", "--map", "M.yaml", "--out", "o.tum", "--stats", "s.json", *argv]))


def test_localize_and_experiment_build_the_same_rbpf_config():
    from dyngrid.experiments.protocol import default_spec

    args = _localize_args("--method", "rbpf-hmm", "--dynamic", "d.npz", "--weight", "joint", "--static-cells", "place",
                          "--static-map", "p.yaml", "--dynamic-rule", "changed", "--prior-clip", "0.1",
                          "--max-range-policy", "compare", "--sigma", "0.3", "--crossover", "0.8",
                          "--rbpf-weight-beams", "90", "--rbpf-weight-beam-pick", "even")
    cli = method_options("rbpf-hmm", args).rbpf
    spec = default_spec("tracking").with_options(weight="joint", static_source="place", dynamic_rule="changed",
                                                 prior_clip=0.1, sigma=0.3, d_c=0.8, rbpf_weight_beams=90)
    assert cli == spec.rbpf_config("global")  # compare: the experiments' default in global runs
    assert cli != spec.rbpf_config("tracking")
    assert (cli.weight, cli.static_source, cli.dynamic_rule, cli.prior_clip, cli.sigma, cli.d_c, cli.weight_beams) == \
        ("joint", "place", "changed", 0.1, 0.3, 0.8, 90)
    # the experiment's spelling of the flags is the same option on localize
    same = _localize_args("--method", "rbpf-hmm", "--dynamic", "d.npz", "--rbpf-weight", "joint", "--rbpf-static",
                          "place", "--static-map", "p.yaml", "--rbpf-dynamic", "changed", "--rbpf-prior-clip", "0.1",
                          "--max-range-policy", "compare", "--sigma", "0.3", "--crossover", "0.8",
                          "--rbpf-weight-beams", "90", "--rbpf-weight-beam-pick", "even")
    assert method_options("rbpf-hmm", same).rbpf == cli


def test_legacy_names_of_committed_configurations():
    assert canonical_names({"rbpf_weight": "bz", "weight": "joint", "sigma": 0.2}) == {"weight": "joint", "sigma": 0.2}
    assert set(LEGACY_NAMES.values()) <= {f.name for f in dataclasses.fields(__import__(
        "dyngrid.rbpf.filter", fromlist=["RBPFConfig"]).RBPFConfig)}
    from dyngrid.experiments.plan import resolve_spec, row_settings

    cfg = json.loads((REPO / "experiments/results/ablation/joint/tracking/config.json").read_text())["experiment"]
    assert "rbpf_weight" in cfg  # written with the earlier names
    from dyngrid.experiments.protocol import recorded_spec

    recorded = recorded_spec(cfg)  # the current names, and RBPF-HMM's no-return policy the one it ran
    assert recorded["rbpf_max_range_policy"] == "compare"
    spec = resolve_spec("tracking", {k: v for k, v in recorded.items() if k not in ("name", "modes", "loose", "tight")})
    rb = spec.rbpf_config()
    assert (rb.weight, rb.static_source, rb.dynamic_rule, spec.prior) == ("joint", "place", "changed", "smoothed")
    assert rb.prior == "stationary"  # the smoothed belief is the initial belief of a stationary start
    assert row_settings(cfg, "rbpf-hmm", "tracking") == row_settings(spec.to_dict(), "rbpf-hmm", "tracking")
    assert recorded["rbpf_weight_beams"] == 180 == spec.rbpf_config("global").weight_beams  # null then: 180


def test_rbpf_weight_beams_go_by_mode():
    """RBPF-HMM weighs 60 beams in tracking and 90 in global runs unless told (``dyngrid experiment`` by the
    run's mode, ``dyngrid localize`` by ``--mode``); an explicit count holds in both; a config.json written
    before the field named it ``weight_beams`` (null: 180), and row settings compare the mode's value."""
    from dyngrid.config import RBPF_WEIGHT_BEAMS_DEFAULTS
    from dyngrid.experiments.plan import row_settings
    from dyngrid.experiments.protocol import default_spec, recorded_spec
    from dyngrid.localize import localize_defaults

    assert RBPF_WEIGHT_BEAMS_DEFAULTS == {"tracking": 60, "global": 90}
    spec = default_spec("memory")
    assert spec.rbpf_weight_beams is None
    assert (spec.rbpf_config("tracking").weight_beams, spec.rbpf_config("global").weight_beams) == (60, 90)
    fixed = spec.with_options(rbpf_weight_beams=180)
    assert (fixed.rbpf_config("tracking").weight_beams, fixed.rbpf_config("global").weight_beams) == (180, 180)
    for mode, n in (("tracking", 60), ("global", 90)):
        assert localize_defaults("rbpf-hmm", mode)["weight_beams"] == n
        explicit = spec.with_options(rbpf_weight_beams=n).to_dict()
        assert row_settings(spec.to_dict(), "rbpf-hmm", mode) == row_settings(explicit, "rbpf-hmm", mode)
        assert row_settings(spec.to_dict(), "rbpf-hmm", mode) != row_settings(fixed.to_dict(), "rbpf-hmm", mode)
    assert localize_defaults("mcl", "global")["weight_beams"] is None
    old = {k: v for k, v in spec.to_dict().items() if k != "rbpf_weight_beams"}
    assert recorded_spec(dict(old, weight_beams=None))["rbpf_weight_beams"] == 180
    assert recorded_spec(dict(old, weight_beams=90))["rbpf_weight_beams"] == 90
    assert "weight_beams" not in recorded_spec(dict(old, weight_beams=90))
    args = _localize_args("--method", "rbpf-hmm", "--dynamic", "d.npz")
    assert args["weight_beams"] is None  # the command fills in the mode's


def test_rbpf_weight_beam_pick_goes_by_mode():
    """RBPF-HMM tops its weight's beams up with returned readings in tracking and spreads them evenly in global
    runs unless told; a config.json written before the field picked evenly, which reads as unset where it
    weighed all 180 beams (the same beams either way) and as even elsewhere."""
    from dyngrid.config import RBPF_WEIGHT_BEAM_PICK_DEFAULTS
    from dyngrid.experiments.plan import row_settings
    from dyngrid.experiments.protocol import default_spec, recorded_spec
    from dyngrid.localize import localize_defaults

    assert RBPF_WEIGHT_BEAM_PICK_DEFAULTS == {"tracking": "top-up", "global": "even"}
    spec = default_spec("memory")
    assert spec.rbpf_weight_beam_pick is None
    assert (spec.rbpf_config("tracking").weight_beam_pick, spec.rbpf_config("global").weight_beam_pick) == \
        ("top-up", "even")
    even = spec.with_options(rbpf_weight_beam_pick="even")
    assert (even.rbpf_config("tracking").weight_beam_pick, even.rbpf_config("global").weight_beam_pick) == \
        ("even", "even")
    assert row_settings(spec.to_dict(), "rbpf-hmm", "global") == row_settings(even.to_dict(), "rbpf-hmm", "global")
    assert row_settings(spec.to_dict(), "rbpf-hmm", "tracking") != row_settings(even.to_dict(), "rbpf-hmm", "tracking")
    assert row_settings(spec.to_dict(), "mcl-s", "tracking") == row_settings(even.to_dict(), "mcl-s", "tracking")
    for mode, pick in (("tracking", "top-up"), ("global", "even")):
        assert localize_defaults("rbpf-hmm", mode)["weight_beam_pick"] == pick
    assert localize_defaults("mcl", "tracking")["weight_beam_pick"] is None
    old = {k: v for k, v in spec.to_dict().items() if k != "rbpf_weight_beam_pick"}
    assert recorded_spec(dict(old, rbpf_weight_beams=None))["rbpf_weight_beam_pick"] == "even"
    assert recorded_spec(dict(old, rbpf_weight_beams=90))["rbpf_weight_beam_pick"] == "even"
    assert recorded_spec(dict(old, rbpf_weight_beams=180))["rbpf_weight_beam_pick"] is None
    args = _localize_args("--method", "rbpf-hmm", "--dynamic", "d.npz")
    assert args["weight_beam_pick"] is None  # the command fills in the mode's
    assert method_options("rbpf-hmm", dict(args, weight_beam_pick="even")).rbpf.weight_beam_pick == "even"


def test_beam_and_baseline_options():
    from dyngrid.sensors.beam import BeamModelConfig

    mcl = method_options("mcl", {})
    assert mcl.sensor == BeamOptions(BeamModelConfig(), 0.6, False, None)
    sensor = method_options("mcl", {"sigma": 0.35, "d_c": 0.7, "max_range_policy": "skip", "occ_thresh": 0.65,
                                    "unknown_occupied": True, "beam_model": {"robust": "mixture"}}).sensor
    assert sensor.model == BeamModelConfig(robust="mixture", sigma_hit=0.35, d_c=0.7, max_range_policy="skip")
    assert sensor.factory_options()["threshold"] == 0.65 and sensor.factory_options()["unknown_occupied"] is True
    tm = method_options("mcl-tm", {"occ_thresh": 0.7})
    assert tm.tm.occ_thresh == 0.7 and tm.sensor.threshold == 0.7
    rej = method_options("static-rejection", {"reject_prob": 0.3, "reject_delta": 0.4})
    assert (rej.reject_prob, rej.reject_delta) == (0.3, 0.4)
    field = method_options("static-robust", {"sensor": "likelihood-field", "sigma": 0.25, "lf_max_dist": 1.5}).sensor
    assert isinstance(field, FieldOptions) and (field.model.sigma_hit, field.model.max_dist) == (0.25, 1.5)
    exp = method_options("experience", {"experiences": "maps/", "min_experiences": 2})
    assert (exp.experiences, exp.min_experiences) == ("maps/", 2)


@pytest.mark.parametrize("method, values, message", [
    ("rbpf-hmm", {}, "needs --dynamic"),
    ("rbpf-hmm", {"dynamic": "d.npz", "static_source": "place"}, "--static-map PLACE.yaml go together"),
    ("rbpf-hmm", {"dynamic": "d.npz", "weight": "thin"}, "unknown weight 'thin'"),
    ("rbpf-hmm", {"dynamic": "d.npz", "sensor": "likelihood-field"}, "works with mcl and static-robust"),
    ("experience", {}, "needs --experiences"),
    ("static-rejection", {"reject_prob": 1.5}, "reject_prob must lie in"),
    ("amcl", {}, "unknown method 'amcl'"),
])
def test_bad_options_are_refused_by_name(method, values, message):
    with pytest.raises(OptionError, match=message):
        method_options(method, values)


def test_filter_options():
    from dyngrid.pf.kld import KLDConfig

    cfg, motion = filter_options("mcl", {"particles": 300, "init_cov": [0.1, 0.2, 0.3], "kld_min_particles": 100,
                                         "recovery": (0.001, 0.1), "alphas": (0.1, 0.2, 0.3, 0.4),
                                         "motion_outliers": (0.2, 10.0)})
    assert (cfg.particles, cfg.init_cov, cfg.recovery_alpha_slow, cfg.recovery_alpha_fast) == \
        (300, (0.1, 0.2, 0.3), 0.001, 0.1)
    assert (cfg.kld.n_min, cfg.kld.n_max) == (100, KLDConfig.n_max)
    assert (motion.alpha1, motion.alpha4, motion.outlier_fraction, motion.outlier_scale) == (0.1, 0.4, 0.2, 10.0)
    with pytest.raises(OptionError, match="KLD-sampling .* not rbpf-hmm"):
        filter_options("rbpf-hmm", {"kld_max_particles": 5000})


def test_registry_gets_the_typed_options(tmp_path):
    """make_localizer builds the method from its typed options: the likelihood field is the scan model the
    options name, the beam model the registry builds carries the options' config."""
    import numpy as np

    from dyngrid.grid.gridmap import GridMap
    from dyngrid.io.scanlog import LaserConfig
    from dyngrid.methods import make_localizer

    prob = np.zeros((40, 40))
    prob[0, :] = prob[-1, :] = prob[:, 0] = prob[:, -1] = 1.0
    gm = GridMap(prob.astype(np.float32), 0.1, (0.0, 0.0, 0.0))
    laser = LaserConfig(num_beams=5, angle_min=-1.0, angle_increment=0.5, max_range=8.0)
    cfg, motion = filter_options("mcl", {"particles": 10})
    for sensor, kind in (("bz", "BeamModel"), ("likelihood-field", "LikelihoodFieldModel")):
        loc = make_localizer("mcl", gm, laser, angles=laser.angles, config=cfg, motion=motion,
                             rng=np.random.default_rng(0), options=method_options("mcl", {"sensor": sensor,
                                                                                         "sigma": 0.3}))
        model = loc.weigher.sensor
        assert type(model).__name__ == kind and model.config.sigma_hit == 0.3
    rb = method_options("rbpf-hmm", {"dynamic": "d.npz", "prior_clip": 0.1})
    assert isinstance(rb, RBPFHMMOptions) and rb.factory_options()["rbpf"]["prior_clip"] == 0.1
