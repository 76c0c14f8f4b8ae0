"""``dyngrid localize --params nav2_params.yaml``: a Nav2 AMCL parameter file as ``localize``'s options.

Each key of the file (read and checked by :mod:`dyngrid.io.nav2params`) sets the ``localize`` option that does
the same thing, unless that option is given on the command line: the command line wins.  Keys without an
equivalent are reported as *not applied* with the reason, Nav2's node-only keys as *ignored*; both lists go to
stderr as one warning line each.  The STATS.json of the run records, under ``config.resolved``, every option's
value and its source (``cli``, ``params file`` or ``default``), and under ``config.nav2_params`` every key of the
file with its line and what became of it.  The mapping is tabulated in docs/real-logs.md, "Coming from Nav2".

Imports nothing heavy at module level (``--help`` stays instant).
"""

from __future__ import annotations

import argparse
import sys

CLI, FILE, DEFAULT = "cli", "params file", "default"

#: Methods whose scan likelihood is :func:`dyngrid.pf.methods.default_sensor`'s beam model (rbpf-hmm has its own).
_BEAM_MODEL_METHODS = ("mcl", "static-robust", "static-rejection", "mcl-tm", "experience")
_MIXTURE = ("z_hit", "z_short", "z_max", "z_rand", "lambda_short")
_FIELD = ("z_hit", "z_max", "z_rand")  # the likelihood field's weights
_KLD = {"min_particles": "kld_min_particles", "max_particles": "kld_max_particles", "pf_err": "kld_err",
        "pf_z": "kld_z"}


def add_params_argument(p) -> None:
    """Register ``--params`` on the ``localize`` parser ``p`` (which :func:`given_options` re-reads)."""
    p.add_argument("--params", default=None, metavar="NAV2.yaml",
                   help="a Nav2 AMCL parameter file (amcl: ros__parameters: ...): its keys set the matching "
                        "options (alpha1..4 -> --alphas, max_beams -> --beams, update_min_d -> --update-min-d, "
                        "...); options given on the command line win; STATS.json records each value and its "
                        "source (docs/real-logs.md, Coming from Nav2)")
    p.set_defaults(_localize_parser=p)


def _flag(action) -> str:
    return action.option_strings[-1] if action.option_strings else action.dest


def given_options(args) -> set:
    """The ``dest`` of every option the command line gave (re-parsed with every default suppressed, so an
    option given with its default value counts as given)."""
    parser = getattr(args, "_localize_parser", None)
    if parser is None:
        return set()
    actions = [a for a in parser._actions if a.dest != "help"]
    argv = getattr(args, "argv", None)
    if argv is None:  # called without a command line: what differs from the defaults
        return {a.dest for a in actions if getattr(args, a.dest, a.default) != a.default}
    sub = list(argv)
    if "localize" in sub:
        sub = sub[sub.index("localize") + 1:]
    saved = [(a, a.default) for a in actions]
    try:
        for a in actions:
            a.default = argparse.SUPPRESS
        ns, _ = parser.parse_known_args(sub)
    finally:
        for a, d in saved:
            a.default = d
    return {a.dest for a in actions if hasattr(ns, a.dest)}


class Resolution:
    """The options of one ``localize`` run with their sources, and what a ``--params`` file did to them."""

    def __init__(self, args):
        self.parser = getattr(args, "_localize_parser", None)
        self.actions = {a.dest: a for a in (self.parser._actions if self.parser else []) if a.dest != "help"}
        self.given = given_options(args)
        self.params = None
        self.from_file: dict[str, list] = {}     # dest → the Nav2 keys that set it
        self.keys: dict[str, dict] = {}          # Nav2 key → what became of it
        self.sensor_options: dict = {}           # BeamModelConfig fields that have no option
        self.lf_options: dict = {}               # LikelihoodFieldConfig weights from the file
        self.extra: dict[str, dict] = {}         # resolved values that are no option (laser limits, sensor fields)
        self.min_range = None
        self.max_range = None

    # ------------------------------------------------------------------ the file's keys
    def _report(self, key, status, option=None, reason=None):
        e = self.params.values.get(key) or self.params.ignored.get(key)
        self.keys[key] = {"value": e.value, "line": e.line, "status": status, "option": option, "reason": reason}

    def _not_applied(self, keys, reason):
        for k in keys:
            if k in self.params.values:
                self._report(k, "not applied", reason=reason)

    def _set(self, args, dest, value, keys):
        """Option ``dest`` := ``value`` (in the option's own form) from ``keys``, unless given on the CLI."""
        keys = [k for k in keys if k in self.params.values]
        if not keys:
            return
        if dest not in self.actions:
            flag = "--" + dest.replace("_", "-")
            self._not_applied(keys, f"dyngrid localize has no {flag} yet")
            return
        flag = _flag(self.actions[dest])
        if dest in self.given:
            for k in keys:
                self._report(k, "overridden", option=flag, reason=f"{flag} given on the command line wins")
            return
        setattr(args, dest, value)
        self.from_file[dest] = keys
        for k in keys:
            self._report(k, "applied", option=flag)

    def apply_file(self, args) -> None:
        from dyngrid.cli.options import numbers
        from dyngrid.io.nav2params import ROBOT_MODELS, read_nav2_params
        from dyngrid.io.rosbag import is_rosbag

        p = self.params = read_nav2_params(args.params)
        v = p.get
        # motion model
        alphas = [k for k in ("alpha1", "alpha2", "alpha3", "alpha4") if k in p.values]
        if alphas:
            default = getattr(self.actions.get("alphas"), "default", None)
            if isinstance(default, str):
                base = numbers(default, "--alphas", 4)
            else:  # keys the file leaves out: the motion model's own defaults
                from dyngrid.motion.odometry import OdometryMotionConfig

                base = [float(a) for a in OdometryMotionConfig().alphas]
            vals = [v(f"alpha{i + 1}", base[i]) for i in range(4)]
            self._set(args, "alphas", ",".join(repr(float(a)) for a in vals), alphas)
        self._not_applied(["alpha5"], "the strafe noise of Nav2's OmniMotionModel; dyngrid's odometry model is "
                                      "the differential one")
        model = v("robot_model_type")
        if model is not None:
            if ROBOT_MODELS[model] == "differential":
                self._report("robot_model_type", "applied", option="the odometry motion model",
                             reason="dyngrid's odometry model is Nav2's DifferentialMotionModel (PR Table 5.6)")
            else:
                self._report("robot_model_type", "not applied",
                             reason="dyngrid has only the differential odometry model (PR Table 5.6): an omni "
                                    "robot's motion is read as rotate, translate, rotate")
        # sensor model
        laser = v("laser_model_type")
        mixture = laser == "beam" and args.method in _BEAM_MODEL_METHODS
        field = False
        if laser == "beam" and not mixture:
            self._report("laser_model_type", "not applied", reason=f"{args.method} weighs scans with its own model")
        elif laser == "beam":
            self.sensor_options["robust"] = "mixture"
            self._report("laser_model_type", "applied", option="sensor robust=mixture",
                         reason="the beam mixture of PR Table 6.1 (Nav2's beam model), its log summed over beams")
        elif laser is not None and args.method not in _BEAM_MODEL_METHODS:
            self._report("laser_model_type", "not applied", reason=f"{args.method} weighs scans with its own model")
        elif laser is not None:
            field = True
            self._set(args, "sensor", "likelihood-field", ["laser_model_type"])
            if laser == "likelihood_field_prob":
                self.keys["laser_model_type"]["reason"] = ("the likelihood field (PR Table 6.3); the _prob "
                                                           "variant's beam skipping is not applied")
        for k in _MIXTURE:
            if k not in p.values:
                continue
            if field and k in _FIELD:
                self.lf_options[k] = v(k)
                self._report(k, "applied", option=f"likelihood field {k}")
            elif mixture:
                self.sensor_options[k] = v(k)
                self._report(k, "applied", option=f"sensor {k}")
            else:
                self._report(k, "not applied", reason="a weight of Nav2's beam mixture; applied with "
                                                      "laser_model_type: beam only (dyngrid's Blake-Zisserman "
                                                      "model has none)")
        for k, val in self.sensor_options.items():
            self.extra[f"sensor.{k}"] = {"value": val, "source": FILE,
                                        "from": ["laser_model_type" if k == "robust" else k]}
        self._set(args, "sigma", v("sigma_hit"), ["sigma_hit"])
        if field:
            self._set(args, "lf_max_dist", v("laser_likelihood_max_dist"), ["laser_likelihood_max_dist"])
        else:
            self._not_applied(["laser_likelihood_max_dist"], "the likelihood field's distance cap; applied with "
                                                             "laser_model_type: likelihood_field only")
        self._set(args, "beams", v("max_beams"), ["max_beams"])
        # laser limits (Nav2: <= 0 means the laser's own)
        mx = v("laser_max_range")
        if mx is not None:
            if "max_range" in self.given:
                self._report("laser_max_range", "overridden", option="--max-range",
                             reason="--max-range given on the command line wins")
            elif mx > 0:
                self.max_range = mx
                self._report("laser_max_range", "applied", option="--max-range",
                             reason="as in Nav2, the smaller of it and the log's own maximum range")
            else:
                self._report("laser_max_range", "applied", option="--max-range",
                             reason="<= 0: the log's own maximum range, as in Nav2")
        mn = v("laser_min_range")
        if mn is not None:
            self.min_range = mn if mn > 0 else None
            self._report("laser_min_range", "applied", option="the scans' minimum range",
                         reason="readings at or below it are no-return beams, as in Nav2" if mn > 0
                         else "<= 0: the log's own minimum range, as in Nav2")
        # filter
        for key, dest in _KLD.items():
            if dest in self.actions:
                self._set(args, dest, v(key), [key])
            else:
                self._not_applied([key], "KLD sampling is not in dyngrid localize yet (no --kld-* options): the "
                                         "particle count is fixed (--particles)")
        self._set(args, "update_min_d", v("update_min_d"), ["update_min_d"])
        self._set(args, "update_min_a", v("update_min_a"), ["update_min_a"])
        ri = v("resample_interval")
        if ri is not None:
            if "resample_interval" in self.actions:
                self._set(args, "resample_interval", ri, ["resample_interval"])
            elif ri == 1:
                self._set(args, "resample_ratio", 1.0, ["resample_interval"])
            else:
                self._not_applied(["resample_interval"], "dyngrid resamples when N_eff < ratio * N "
                                                         "(--resample-ratio), not every k-th update")
        rec = [k for k in ("recovery_alpha_slow", "recovery_alpha_fast") if k in p.values]
        if rec:
            slow, fast = v("recovery_alpha_slow", 0.0), v("recovery_alpha_fast", 0.0)
            self._set(args, "recovery", None if (slow, fast) == (0.0, 0.0) else f"{slow!r},{fast!r}", rec)
        # bag frames and topics
        bag_keys = {"base_frame_id": ("base_frame", v("base_frame_id")),
                    "odom_frame_id": ("odom_frame", v("odom_frame_id")),
                    "scan_topic": ("scan_topic", p.topic(v("scan_topic")) if "scan_topic" in p.values else None)}
        for key, (dest, val) in bag_keys.items():
            if not is_rosbag(args.log):
                self._not_applied([key], f"{args.log} is a CARMEN log; frames and topics are a ROS bag's")
            else:
                self._set(args, dest, val, [key])
        # initial pose
        pose_keys = [k for k in ("initial_pose.x", "initial_pose.y", "initial_pose.yaw") if k in p.values]
        if v("set_initial_pose") is True:
            pose = (v("initial_pose.x", 0.0), v("initial_pose.y", 0.0), v("initial_pose.yaw", 0.0))
            self._set(args, "init", ",".join(repr(float(c)) for c in pose), ["set_initial_pose", *pose_keys])
        else:
            self._not_applied(["set_initial_pose", *pose_keys],
                              "set_initial_pose is not true: Nav2 waits for an initial pose message; dyngrid "
                              "starts from --init or the reference")
        self._not_applied(["initial_pose.z"], "dyngrid localizes in the plane")
        for k, e in p.ignored.items():
            from dyngrid.io.nav2params import IGNORED

            self._report(k, "ignored", reason=IGNORED[k])

    def tell(self, out=None) -> None:
        """One line each: what was applied (and won by the CLI), what was not applied, what was ignored."""
        if self.params is None:
            return
        out = sys.stderr if out is None else out
        path = self.params.path

        def grouped(status):
            by: dict[str, list] = {}
            for k, r in self.keys.items():
                if r["status"] == status:
                    by.setdefault(r["reason"], []).append(k)
            return "; ".join(f"{', '.join(ks)} ({why})" for why, ks in by.items())

        applied = sorted({r["option"] for r in self.keys.values() if r["status"] == "applied"})
        over = [f"{r['option']} ({k})" for k, r in self.keys.items() if r["status"] == "overridden"]
        line = f"dyngrid: info: {path}: {self.params.node}: " + (f"applied to {', '.join(applied)}" if applied
                                                                else "nothing applied")
        if over:
            line += f"; the command line wins for {', '.join(over)}"
        print(line, file=out)
        for status, what in (("not applied", "recognised, not applied"), ("ignored", "ignored")):
            g = grouped(status)
            if g:
                print(f"dyngrid: warning: {path}: {what}: {g}", file=out)

    # ------------------------------------------------------------------ after the log is read
    def adapt_log(self, log, args):
        """Nav2's laser limits on ``log`` (``laser_max_range``: the smaller of it and the log's maximum;
        ``laser_min_range``: readings at or below it are no-return), and a file's ``max_beams`` above the log's
        beam count means all beams, as in Nav2."""
        import dataclasses

        import numpy as np

        if "beams" in self.from_file and args.beams is not None and args.beams > log.num_beams:
            self.keys["max_beams"]["reason"] = f"more than the log's {log.num_beams} beams: all are used, as in Nav2"
            args.beams = 0  # all beams
        if self.params is None or (self.max_range is None and self.min_range is None):
            return log
        m = float(log.laser.max_range)
        if self.max_range is not None and self.max_range < m:
            m = float(self.max_range)
        r = np.minimum(log.ranges, m)
        if self.min_range is not None:
            r = np.where(r <= self.min_range, m, r)
        if self.max_range is not None:
            self.extra["max_range"] = {"value": m, "source": FILE, "from": ["laser_max_range"]}
        if self.min_range is not None:
            self.extra["laser_min_range"] = {"value": float(self.min_range), "source": FILE,
                                             "from": ["laser_min_range"]}
        return dataclasses.replace(log, ranges=r, laser=dataclasses.replace(log.laser, max_range=m))

    # ------------------------------------------------------------------ STATS.json
    def record(self, args) -> dict:
        """``{"resolved": {option: {value, source[, from]}}, "nav2_params": {...}}`` for STATS.json's config."""
        resolved = {}
        for dest, a in self.actions.items():
            if dest.startswith("_"):
                continue
            val = getattr(args, dest, None)
            if dest in self.given:
                entry = {"value": val, "source": CLI}
            elif dest in self.from_file:
                entry = {"value": val, "source": FILE, "from": self.from_file[dest]}
            else:
                entry = {"value": val, "source": DEFAULT}
            resolved[_flag(a)] = entry
        for name, entry in self.extra.items():
            key = "--max-range" if name == "max_range" else name
            if key in resolved and resolved[key]["source"] == CLI:
                continue
            resolved[key] = entry
        out = {"resolved": resolved}
        if self.params is not None:
            out["nav2_params"] = {"file": self.params.path, "node": self.params.node, "keys": self.keys}
        return out


def resolve(args) -> Resolution:
    """The run's options with their sources; with ``--params`` the file's keys applied to ``args`` (the options
    the command line gave keep their values) and reported on stderr."""
    res = Resolution(args)
    if getattr(args, "params", None) is not None:
        res.apply_file(args)
        res.tell()
    return res
