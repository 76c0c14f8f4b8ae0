"""``dyngrid localize --params nav2_params.yaml``: a Nav2 AMCL parameter file with every key round-tripped into
the resolved configuration of STATS.json (each value with its line and source, and the options it set in effect
in the run's sensor and filter), the command line winning over the file, and bad files getting one line that
names the file, the line and the key."""

from __future__ import annotations

import dataclasses
import json
import re

import numpy as np
import pytest

from dyngrid.cli.main import main
from dyngrid.errors import InputError
from dyngrid.io.carmen import write_scanlog
from dyngrid.io.mapserver import save_map
from dyngrid.io.nav2params import IGNORED, KEYS, read_nav2_params
from dyngrid.io.rosbag import write_rosbag
from dyngrid.io.scanlog import LaserConfig, ScanLog

import naive_pf

# Every key of Nav2's AMCL (amcl_node.cpp), none at its Nav2 default, as a user's nav2_params.yaml has them.
FULL = """\
# AMCL of a differential robot
amcl:
  ros__parameters:
    use_sim_time: true
    alpha1: 0.11
    alpha2: 0.12
    alpha3: 0.13
    alpha4: 0.14
    alpha5: 0.15
    base_frame_id: "base_footprint"
    beam_skip_distance: 0.4
    beam_skip_error_threshold: 0.8
    beam_skip_threshold: 0.2
    do_beamskip: true
    global_frame_id: "map"
    lambda_short: 0.12
    laser_likelihood_max_dist: 2.5
    laser_max_range: 9.0
    laser_min_range: 0.1
    laser_model_type: "beam"
    max_beams: 45
    max_particles: 900
    min_particles: 300
    odom_frame_id: "odom"
    pf_err: 0.04
    pf_z: 0.98
    recovery_alpha_fast: 0.1
    recovery_alpha_slow: 0.001
    resample_interval: 1
    robot_model_type: "nav2_amcl::DifferentialMotionModel"
    save_pose_rate: 0.4
    sigma_hit: 0.21
    tf_broadcast: false
    transform_tolerance: 0.9
    update_min_a: 0.0
    update_min_d: 0.0
    z_hit: 0.6
    z_max: 0.04
    z_rand: 0.3
    z_short: 0.06
    scan_topic: scan
    map_topic: /map2
    set_initial_pose: true
    always_reset_initial_pose: true
    first_map_only: true
    initial_pose:
      x: 2.0
      y: 2.0
      z: 0.5
      yaw: 0.06
bt_navigator:
  ros__parameters:
    global_frame: map
"""

#: What each key sets: the STATS.json ``config.resolved`` entry and the value it must hold there.
RESOLVED = {
    "--alphas": "0.11,0.12,0.13,0.14", "--beams": 45, "--sigma": 0.21, "--update-min-d": 0.0,
    "--update-min-a": 0.0, "--resample-ratio": 1.0, "--recovery": "0.001,0.1", "--base-frame": "base_footprint",
    "--odom-frame": "odom", "--scan-topic": "/scan", "--init": "2.0,2.0,0.06", "--max-range": 9.0,
    "sensor.robust": "mixture", "sensor.z_hit": 0.6, "sensor.z_short": 0.06, "sensor.z_max": 0.04,
    "sensor.z_rand": 0.3, "sensor.lambda_short": 0.12, "laser_min_range": 0.1,
}
NOT_APPLIED = {"alpha5", "laser_likelihood_max_dist", "initial_pose.z"}
KLD = {"min_particles": ("--kld-min-particles", 300), "max_particles": ("--kld-max-particles", 900),
       "pf_err": ("--kld-err", 0.04), "pf_z": ("--kld-z", 0.98)}


def _localize_options() -> set:
    from dyngrid.cli.main import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    return {s for a in sub.choices["localize"]._actions for s in a.option_strings}


def _lines(text):
    """Key → 1-based line of the YAML text (``initial_pose``'s fields as ``initial_pose.x``)."""
    out, section = {}, None
    for i, raw in enumerate(text.splitlines(), 1):
        m = re.match(r"^( *)([A-Za-z_0-9]+):", raw)
        if not m:
            continue
        depth, key = len(m.group(1)), m.group(2)
        if depth == 4:
            section = key
            out[key] = i
        elif depth == 6 and section == "initial_pose":
            out[f"initial_pose.{key}"] = i
    out.pop("initial_pose", None)
    return out


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    d = tmp_path_factory.mktemp("nav2")
    gm = naive_pf.world_map()
    save_map(gm, d / "map.yaml")
    log, truth = naive_pf.simulate(gm, n_steps=25, seed=1)
    log = dataclasses.replace(log, true_pose=truth)
    write_rosbag(d / "run.bag", log, version=1, base_frame="base_footprint", tf=True)
    write_scanlog(d / "run.log", log)
    (d / "full.yaml").write_text(FULL)
    return d, log, truth


def _localize(d, log_name, *extra, params="full.yaml"):
    stats = d / f"{log_name}.{len(extra)}.json"
    rc = main(["localize", str(d / log_name), "--map", str(d / "map.yaml"), "--params", str(d / params),
               "--out", str(d / f"{log_name}.tum"), "--stats", str(stats), "--particles", "100", "--seed", "1",
               *extra])
    assert rc == 0
    return json.loads(stats.read_text())


def test_every_key_round_trips_into_the_resolved_configuration(world, capsys):
    d, log, truth = world
    capsys.readouterr()
    st = _localize(d, "run.bag", "--truth-topic", "/ground_truth")
    err = capsys.readouterr().err
    cfg = st["config"]
    keys = cfg["nav2_params"]["keys"]
    lines = _lines(FULL)
    file_keys = set(lines) - {"global_frame"}  # bt_navigator's key is another node's
    assert set(keys) == file_keys == set(KEYS) | set(IGNORED) - {"bond_heartbeat_period", "qos_overrides",
                                                                 "start_type_description_service"}
    import yaml

    values = yaml.safe_load(FULL)["amcl"]["ros__parameters"]
    values.update({f"initial_pose.{k}": v for k, v in values.pop("initial_pose").items()})
    have = _localize_options()
    assert {"--particles", "--params", "--alphas"} <= have
    not_applied = NOT_APPLIED | {k for k, (flag, _) in KLD.items() if flag not in have}  # KLD: when localize has it
    for k, rep in keys.items():
        assert rep["line"] == lines[k], k
        assert rep["value"] == values[k], k
        want = "ignored" if k in IGNORED else "not applied" if k in not_applied else "applied"
        assert rep["status"] == want, (k, rep)
        assert rep["status"] == "applied" or rep["reason"], k
    res = cfg["resolved"]
    resolved = dict(RESOLVED, **{flag: v for k, (flag, v) in KLD.items() if k not in not_applied})
    for opt, want in resolved.items():
        assert res[opt]["source"] == "params file", opt
        assert res[opt]["value"] == want, opt
    assert res["--particles"]["source"] == "cli" and res["--truth-topic"]["source"] == "cli"
    assert res["--likelihood-scale"] == {"value": 1.0, "source": "default"}
    assert res["--alphas"]["from"] == ["alpha1", "alpha2", "alpha3", "alpha4"]
    # ... and in effect: the motion model, the filter, the sensor, the bag's frames, the start
    assert cfg["motion"] == {"alpha1": 0.11, "alpha2": 0.12, "alpha3": 0.13, "alpha4": 0.14, "min_trans": 0.01,
                            "outlier_fraction": 0.2, "outlier_scale": 10.0}  # dyngrid's default: Nav2 has none
    assert cfg["beams"] == 45 and cfg["resample_ratio"] == 1.0 and cfg["update_min_d"] == 0.0
    assert (cfg["recovery_alpha_slow"], cfg["recovery_alpha_fast"]) == (0.001, 0.1)
    assert cfg["init"] == [2.0, 2.0, 0.06] and cfg["max_range"] == 9.0
    s = cfg["sensor"]
    assert (s["robust"], s["sigma_hit"], s["z_hit"], s["z_short"], s["z_max"], s["z_rand"], s["lambda_short"]) == \
        ("mixture", 0.21, 0.6, 0.06, 0.04, 0.3, 0.12)
    assert s["raycast_max_range"] == 9.0
    assert st["updates"] == len(log)  # update_min_d = update_min_a = 0: every scan
    # stderr: one info line, one line of keys not applied, one of keys ignored, each naming the file
    ours = [ln for ln in err.splitlines() if "full.yaml" in ln]
    assert len(ours) == 3 and ours[0].startswith("dyngrid: info:")
    assert ours[1].startswith("dyngrid: warning:") and "not applied" in ours[1] and "alpha5" in ours[1]
    assert ours[2].startswith("dyngrid: warning:") and "ignored" in ours[2]
    assert all(k in ours[2] for k in ("beam_skip_distance", "do_beamskip", "tf_broadcast", "use_sim_time"))


def test_the_command_line_wins_and_bag_keys_wait_for_a_bag(world, capsys):
    d, log, truth = world
    st = _localize(d, "run.log", "--beams", "30", "--sigma", "0.2", "--alphas", "0.2,0.2,0.2,0.2", "--init",
                   "2,2,0.06", "--max-range", "10")
    cfg = st["config"]
    keys, res = cfg["nav2_params"]["keys"], cfg["resolved"]
    for opt, key, val in (("--beams", "max_beams", 30), ("--sigma", "sigma_hit", 0.2),
                          ("--init", "initial_pose.x", "2,2,0.06"), ("--max-range", "laser_max_range", 10.0)):
        assert res[opt] == {"value": val, "source": "cli"}, opt
        assert keys[key]["status"] == "overridden" and keys[key]["option"] == opt
    assert all(keys[f"alpha{i}"]["status"] == "overridden" for i in range(1, 5))
    assert cfg["beams"] == 30 and cfg["sensor"]["sigma_hit"] == 0.2 and cfg["max_range"] == 10.0
    assert cfg["motion"]["alpha1"] == 0.2
    assert res["--update-min-d"]["source"] == "params file"  # what the command line left alone still applies
    for k in ("base_frame_id", "odom_frame_id", "scan_topic"):
        assert keys[k]["status"] == "not applied" and "CARMEN log" in keys[k]["reason"]
    assert "--base-frame" not in [o for o, r in res.items() if r["source"] != "default"]
    assert "the command line wins for --alphas (alpha1)" in capsys.readouterr().err


def _bad(tmp_path, body):
    p = tmp_path / "bad.yaml"
    p.write_text("amcl:\n  ros__parameters:\n" + body)
    return p


@pytest.mark.parametrize("body,line,needle", [
    ("    alpha1: 0.2\n    z_hitt: 0.5\n", 4, "z_hitt: not a parameter of Nav2's AMCL (did you mean z_hit?)"),
    ("    odom_alpha1: 0.2\n", 3, "odom_alpha1: not a parameter of Nav2's AMCL (ROS 1 amcl's name; Nav2 calls "
                                  "it alpha1)"),
    ("    kld_err: 0.05\n", 3, "kld_err: not a parameter of Nav2's AMCL (ROS 1 amcl's name; Nav2 calls it pf_err)"),
    ("    max_beams: 60.5\n", 3, "max_beams: must be an integer (Nav2 declares it int), got 60.5"),
    ("    max_beams: \"60\"\n", 3, "max_beams: must be an integer (Nav2 declares it int), got '60'"),
    ("    z_hit: high\n", 3, "z_hit: must be a number (Nav2 declares it double), got 'high'"),
    ("    set_initial_pose: 1\n", 3, "set_initial_pose: must be true or false (Nav2 declares it bool), got 1"),
    ("    base_frame_id: 3\n", 3, "base_frame_id: must be a string (Nav2 declares it string), got 3"),
    ("    z_rand: -0.5\n", 3, "z_rand: must be >= 0, got -0.5"),
    ("    pf_z: 1.0\n", 3, "pf_z: must be < 1, got 1.0"),
    ("    sigma_hit: 0\n", 3, "sigma_hit: must be > 0, got 0.0"),
    ("    laser_model_type: ray\n", 3, "laser_model_type: must be one of beam, likelihood_field, "
                                       "likelihood_field_prob, got 'ray'"),
    ("    robot_model_type: diff\n", 3, "robot_model_type: must be one of nav2_amcl::DifferentialMotionModel"),
    ("    alpha1: 0.2\n    alpha1: 0.3\n", 4, "alpha1: given twice (also on line 3)"),
    ("    initial_pose:\n      x: 1.0\n      theta: 0.3\n", 5, "initial_pose.theta: not a field of Nav2's"),
    ("    initial_pose: 1.0\n", 3, "initial_pose: must be a mapping of x, y, z, yaw"),
    ("    alpha2: [0.2, 0.3]\n", 3, "alpha2: must be a single value"),
    ("    min_particles: 900\n    max_particles: 500\n", 4, "max_particles: must be >= min_particles (900"),
    ("    recovery_alpha_slow: 0.2\n    recovery_alpha_fast: 0.1\n", 4,
     "recovery_alpha_fast: recovery needs 0 < recovery_alpha_slow < recovery_alpha_fast"),
    ("    alpha1: 0.2: 3\n", 3, "not valid YAML: mapping values are not allowed here"),
])
def test_a_bad_key_gets_one_line_naming_the_file_line_and_key(world, tmp_path, capsys, body, line, needle):
    d, _, _ = world
    p = _bad(tmp_path, body)
    capsys.readouterr()
    rc = main(["localize", str(d / "run.log"), "--map", str(d / "map.yaml"), "--params", str(p),
               "--out", str(tmp_path / "x.tum"), "--stats", str(tmp_path / "x.json")])
    err = capsys.readouterr().err.strip()
    assert rc == 1 and "\n" not in err, err
    assert err.startswith(f"dyngrid: error: {p}:{line}: "), err
    assert needle in err, err
    assert not (tmp_path / "x.json").exists()


@pytest.mark.parametrize("text,node,ns,scan", [
    ("amcl:\n  ros__parameters:\n    scan_topic: scan\n", "/amcl", "", "/scan"),
    ("/amcl:\n  ros__parameters:\n    scan_topic: /front/scan\n", "/amcl", "", "/front/scan"),
    ("/**:\n  ros__parameters:\n    scan_topic: scan\n", "/**", "", "/scan"),
    ("ros__parameters:\n  scan_topic: scan\n", "ros__parameters", "", "/scan"),
    ("/robot1/amcl:\n  ros__parameters:\n    scan_topic: scan\n", "/robot1/amcl", "/robot1", "/robot1/scan"),
    ("robot1:\n  amcl:\n    ros__parameters:\n      scan_topic: scan\n", "/robot1/amcl", "/robot1",
     "/robot1/scan"),
])
def test_layouts_nav2_writes(tmp_path, text, node, ns, scan):
    p = tmp_path / "p.yaml"
    p.write_text(text)
    got = read_nav2_params(p)
    assert (got.node, got.namespace, got.topic(got.get("scan_topic"))) == (node, ns, scan)


def test_wildcard_section_merges_under_amcls_own(tmp_path):
    p = tmp_path / "p.yaml"
    p.write_text("/**:\n  ros__parameters:\n    use_sim_time: true\n    sigma_hit: 0.3\n    z_hit: 0.7\n"
                 "controller_server:\n  ros__parameters:\n    controller_frequency: 20.0\n"
                 "amcl:\n  ros__parameters:\n    sigma_hit: 0.1\n")
    got = read_nav2_params(p)
    assert got.get("sigma_hit") == 0.1 and got.line("sigma_hit") == 11  # the node's own key wins
    assert got.get("z_hit") == 0.7 and got.line("z_hit") == 5
    assert got.ignored["use_sim_time"].value is True
    for text, needle in (("planner_server:\n  ros__parameters:\n    x: 1\n", "no amcl: ros__parameters: section "
                                                                              "(the file has /planner_server)"),
                         ("/r1/amcl:\n  ros__parameters: {}\n/r2/amcl:\n  ros__parameters: {}\n",
                          "several AMCL sections (/r1/amcl, /r2/amcl)"),
                         ("", "empty file"), ("- 1\n", "not a ROS 2 parameter file")):
        p.write_text(text)
        with pytest.raises(InputError, match=re.escape(needle)):
            read_nav2_params(p)


def test_laser_limits_as_nav2_applies_them(tmp_path):
    """laser_max_range: the smaller of it and the log's maximum; laser_min_range: readings at or below it are
    no-return (set to the maximum), as Nav2's laser update treats them."""
    import argparse

    from dyngrid.cli.nav2opts import Resolution

    ranges = np.array([[0.05, 0.1, 0.11, 5.0, 9.0, 9.5, 10.0]])
    log = ScanLog(timestamps=np.zeros(1), ranges=ranges, odom=np.zeros((1, 3)), pose=np.zeros((1, 3)),
                  laser=LaserConfig(num_beams=7, angle_min=-1.0, angle_increment=0.3, max_range=10.0),
                  stamp_strings=["0"], logger_timestamps=np.zeros(1), true_pose=None, params={}, source="x",
                  lines=np.ones(1, np.int64))
    for mx, mn, want_max, want in ((9.0, 0.1, 9.0, [9.0, 9.0, 0.11, 5.0, 9.0, 9.0, 9.0]),
                                   (20.0, -1.0, 10.0, [0.05, 0.1, 0.11, 5.0, 9.0, 9.5, 10.0]),
                                   (-1.0, 0.1, 10.0, [10.0, 10.0, 0.11, 5.0, 9.0, 9.5, 10.0])):
        p = tmp_path / "p.yaml"
        p.write_text(f"amcl:\n  ros__parameters:\n    laser_max_range: {mx}\n    laser_min_range: {mn}\n"
                     "    max_beams: 60\n")
        from dyngrid.cli.cmd_localize import add_parser

        sub = argparse.ArgumentParser().add_subparsers()
        add_parser(sub)
        parser = sub.choices["localize"]
        argv = ["localize", "run.log", "--map", "m.yaml", "--out", "o.tum", "--stats", "s.json", "--params", str(p)]
        args = parser.parse_args(argv[1:])
        args.argv = argv
        r = Resolution(args)
        r.apply_file(args)
        assert args.beams == 60
        out = r.adapt_log(log, args)
        assert out.laser.max_range == want_max
        np.testing.assert_array_equal(out.ranges[0], want)
        assert args.beams == 0 and "all are used" in r.keys["max_beams"]["reason"]  # 60 > 7 beams: 0 = all


def test_a_file_runs_as_the_options_it_stands_for(world):
    """The file's run and the run with the equivalent options written out are the same run (same seed: the
    same trajectory, byte for byte)."""
    d, _, _ = world
    (d / "some.yaml").write_text("amcl:\n  ros__parameters:\n    alpha1: 0.05\n    alpha2: 0.02\n    alpha3: 0.1\n"
                                 "    alpha4: 0.03\n    max_beams: 30\n    sigma_hit: 0.15\n    update_min_d: 0.05\n"
                                 "    update_min_a: 0.05\n    resample_interval: 1\n    set_initial_pose: true\n"
                                 "    initial_pose: {x: 2.0, y: 2.0, yaw: 0.06}\n")
    base = ["localize", str(d / "run.log"), "--map", str(d / "map.yaml"), "--particles", "100", "--seed", "4"]
    assert main([*base, "--params", str(d / "some.yaml"), "--out", str(d / "f.tum"), "--stats",
                 str(d / "f.json")]) == 0
    assert main([*base, "--alphas", "0.05,0.02,0.1,0.03", "--beams", "30", "--sigma", "0.15", "--update-min-d",
                 "0.05", "--update-min-a", "0.05", "--resample-ratio", "1", "--init", "2,2,0.06", "--out",
                 str(d / "o.tum"), "--stats", str(d / "o.json")]) == 0
    assert (d / "f.tum").read_text().splitlines()[1:] == (d / "o.tum").read_text().splitlines()[1:]
    f, o = json.loads((d / "f.json").read_text()), json.loads((d / "o.json").read_text())
    assert f["rmse_m"] == o["rmse_m"] and f["updates"] == o["updates"]


def test_alphas_the_file_leaves_out_keep_their_default(world):
    d, _, _ = world
    (d / "two.yaml").write_text("amcl:\n  ros__parameters:\n    alpha2: 0.01\n    alpha4: 0.03\n")
    st = _localize(d, "run.log", "--init", "2,2,0.06", params="two.yaml")
    from dyngrid.cli.main import build_parser
    from dyngrid.cli.options import numbers

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    default = numbers(next(a for a in sub.choices["localize"]._actions if a.dest == "alphas").default, "-", 4)
    r = st["config"]["resolved"]["--alphas"]
    assert r["source"] == "params file" and r["from"] == ["alpha2", "alpha4"]
    assert numbers(r["value"], "-", 4) == [default[0], 0.01, default[2], 0.03]
    m = st["config"]["motion"]
    assert (m["alpha1"], m["alpha2"], m["alpha3"], m["alpha4"]) == (default[0], 0.01, default[2], 0.03)


def test_likelihood_field_file_runs_the_likelihood_field(world):
    """``laser_model_type: likelihood_field`` with its weights and distance cap gives the run of
    ``--sensor likelihood-field`` with those values (same seed: the same trajectory), and STATS.json says so."""
    d, _, _ = world
    (d / "lf.yaml").write_text("amcl:\n  ros__parameters:\n    laser_model_type: likelihood_field\n"
                               "    laser_likelihood_max_dist: 1.5\n    z_hit: 0.7\n    z_rand: 0.3\n"
                               "    sigma_hit: 0.15\n    max_beams: 30\n")
    base = ["localize", str(d / "run.log"), "--map", str(d / "map.yaml"), "--particles", "100", "--seed", "4"]
    assert main([*base, "--params", str(d / "lf.yaml"), "--out", str(d / "lf.tum"), "--stats",
                 str(d / "lf.json")]) == 0
    s = json.loads((d / "lf.json").read_text())
    sensor = s["config"]["sensor"]
    assert sensor["type"] == "LikelihoodFieldModel"
    assert (sensor["max_dist"], sensor["z_hit"], sensor["z_rand"], sensor["sigma_hit"]) == (1.5, 0.7, 0.3, 0.15)
    keys = s["config"]["nav2_params"]["keys"]
    assert keys["laser_model_type"]["status"] == "applied" and keys["laser_likelihood_max_dist"]["status"] == "applied"
    # the same model from the command line: the same run
    from dyngrid.sensors.likelihood_field import LikelihoodFieldConfig

    assert LikelihoodFieldConfig().z_hit == 0.5  # the file's 0.7 is not the default: the options below must set it
    assert main([*base, "--params", str(d / "lf.yaml"), "--sensor", "likelihood-field", "--lf-max-dist", "1.5",
                 "--out", str(d / "lf2.tum"), "--stats", str(d / "lf2.json")]) == 0
    assert (d / "lf.tum").read_text().splitlines()[1:] == (d / "lf2.tum").read_text().splitlines()[1:]
