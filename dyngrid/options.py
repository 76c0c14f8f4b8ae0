"""The options of every localization method as frozen dataclasses, built and checked by one function.

``dyngrid localize`` (from its command-line arguments) and the experiment harness (from an experiment's
configuration, :class:`~dyngrid.experiments.protocol.ExperimentSpec`) describe a run in one vocabulary, a flat
mapping of names to values, and hand it to :func:`method_options` (the method's options: its sensor and
what only it reads) and :func:`filter_options` (the particle filter and the motion model every method shares).
The names are the library's own: RBPF-HMM's are the fields of :class:`~dyngrid.rbpf.filter.RBPFConfig`
(``weight``, ``prior``, ``dynamic_rule``, ``static_source``, ``prior_clip``, ``weight_beams``,
``weight_beam_pick``, ``occ_thresh``, ``sigma``, ``d_c``, ``max_range_policy``), the beam model's those of the
experiment protocol (``sigma``, ``d_c``, ``occ_thresh``, ``max_range_policy``).  Configurations that name
RBPF-HMM's options ``rbpf_*`` read as the current names (:data:`LEGACY_NAMES`, :func:`canonical_names`).

=====================  ===================================  ==================================================
method                 options                              names it reads besides the sensor's
=====================  ===================================  ==================================================
``mcl``,               :class:`MCLOptions`                  ``sensor`` ("bz" or "likelihood-field"),
``static-robust``                                           ``lf_max_dist``
``static-rejection``   :class:`RejectionOptions`            ``reject_prob``, ``reject_delta``
``mcl-tm``             :class:`TemporaryMapOptions`         ``occ_thresh`` (the temporary maps' threshold)
``experience``         :class:`ExperienceOptions`           ``experiences``, ``min_experiences``
``rbpf-hmm``           :class:`RBPFHMMOptions`              the RBPFConfig fields above, ``dynamic``,
                                                            ``static_map``, ``initial``, ``t_initial``
=====================  ===================================  ==================================================

The sensor's names: ``sigma`` (σ of the beam model and the likelihood field [m]; None: the model's 0.2),
``d_c`` (the Blake–Zisserman crossover [m]; None: 1), ``occ_thresh`` (occupied for ray casting above it; 0.6),
``max_range_policy`` (no-return readings compared or skipped), ``unknown_occupied`` (rays stop at unknown
cells), ``max_range`` (None: the laser's), ``beam_model`` and ``lf_model`` (further
:class:`~dyngrid.sensors.beam.BeamModelConfig` / :class:`~dyngrid.sensors.likelihood_field.LikelihoodFieldConfig`
fields, e.g. from a Nav2 parameter file).  A value ``None`` (or a missing name) is the default.

Importing this module loads no numba kernel (the config classes are imported when options are built).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Mapping

from dyngrid.errors import OptionError

#: Names an experiment configuration may give RBPF-HMM's options besides the current ones (the ``rbpf_*`` keys
#: of configurations written by earlier versions), with the current name of each.
LEGACY_NAMES = {"rbpf_weight": "weight", "rbpf_prior": "prior", "rbpf_dynamic_rule": "dynamic_rule",
                "rbpf_static": "static_source", "rbpf_prior_clip": "prior_clip"}
#: RBPF-HMM's options that the command line and the experiments set (RBPFConfig's names).
RBPF_NAMES = ("weight", "prior", "dynamic_rule", "static_source", "prior_clip", "weight_beams", "weight_beam_pick")
#: Methods whose particle count may adapt (KLD-sampling): their particles carry no maps of their own.
KLD_METHODS = ("mcl", "static-robust", "static-rejection")
#: Methods that weigh with a single scan model of their own (the likelihood field may replace it).
FIELD_METHODS = ("mcl", "static-robust")
METHODS = ("mcl", "static-robust", "static-rejection", "mcl-tm", "experience", "rbpf-hmm")


def canonical_names(values: Mapping[str, Any]) -> dict:
    """``values`` with every name of :data:`LEGACY_NAMES` under its current name (the current one wins)."""
    out = {LEGACY_NAMES.get(k, k): v for k, v in values.items() if k in LEGACY_NAMES}
    out.update({k: v for k, v in values.items() if k not in LEGACY_NAMES})
    return out


def _get(values: Mapping, name: str, default=None):
    v = values.get(name)
    return default if v is None else v


# ---------------------------------------------------------------------------------------------- sensors
@dataclass(frozen=True)
class BeamOptions:
    """The Blake–Zisserman beam model on the map's ray caster (:class:`~dyngrid.sensors.beam.BeamModel`)."""

    model: Any  # BeamModelConfig
    threshold: float = 0.6
    unknown_occupied: bool = False
    max_range: float | None = None

    def factory_options(self) -> dict:
        """The ``sensor`` entry of a registry factory's options (:func:`dyngrid.pf.methods.default_sensor`)."""
        out = dict(self.model.to_dict(), threshold=self.threshold, unknown_occupied=self.unknown_occupied)
        if self.max_range is not None:
            out["max_range"] = self.max_range
        return out

    def build(self, gridmap, laser):
        """The beam model on ``gridmap`` for ``laser``."""
        from dyngrid.pf.methods import default_sensor

        return default_sensor(gridmap, laser, self.factory_options())


@dataclass(frozen=True)
class FieldOptions:
    """The likelihood field of *Probabilistic Robotics* Table 6.3 (Nav2's default model)."""

    model: Any  # LikelihoodFieldConfig
    max_range: float | None = None

    def factory_options(self) -> dict:
        return {} if self.max_range is None else {"max_range": self.max_range}

    def build(self, gridmap, laser):
        """The likelihood field on ``gridmap``: obstacles where P(occ) > 0.6, as the beam model's."""
        from dyngrid.grid.raycast import RayCaster
        from dyngrid.sensors.likelihood_field import LikelihoodFieldModel

        max_range = laser.max_range if self.max_range is None else self.max_range
        return LikelihoodFieldModel(self.model, RayCaster(gridmap, threshold=0.6, max_range=max_range))


def beam_options(values: Mapping[str, Any]) -> BeamOptions:
    """:class:`BeamOptions` of ``values`` (the sensor's names, module docstring)."""
    from dyngrid.sensors.beam import BeamModelConfig

    fields = {"max_range_policy": _get(values, "max_range_policy", BeamModelConfig.max_range_policy)}
    if values.get("sigma") is not None:
        fields["sigma_hit"] = values["sigma"]
    if values.get("d_c") is not None:
        fields["d_c"] = values["d_c"]
    fields.update(values.get("beam_model") or {})  # fields that have no name of their own
    return BeamOptions(BeamModelConfig(**fields), threshold=float(_get(values, "occ_thresh", 0.6)),
                       unknown_occupied=bool(_get(values, "unknown_occupied", False)),
                       max_range=values.get("max_range"))


def field_options(values: Mapping[str, Any]) -> FieldOptions:
    """:class:`FieldOptions` of ``values`` (``sigma``, ``lf_max_dist``, ``max_range_policy``, ``lf_model``)."""
    from dyngrid.sensors.likelihood_field import LikelihoodFieldConfig

    fields = dict(values.get("lf_model") or {})
    fields.update(sigma_hit=float(_get(values, "sigma", 0.2)),
                  max_dist=float(_get(values, "lf_max_dist", LikelihoodFieldConfig.max_dist)))
    if values.get("max_range_policy") is not None:
        fields["max_range_policy"] = values["max_range_policy"]
    return FieldOptions(LikelihoodFieldConfig(**fields), max_range=values.get("max_range"))


# ---------------------------------------------------------------------------------------------- methods
class _Options:
    """What every method's options give the registry (:func:`dyngrid.methods.make_localizer`) besides their
    ``factory_options()``."""

    def scan_model(self, gridmap, laser):
        """A scan model to pass the factory instead of the one it builds from the options (None: its own)."""
        return None


@dataclass(frozen=True)
class MCLOptions(_Options):
    """``mcl`` and ``static-robust``: MCL with one scan model."""

    sensor: BeamOptions | FieldOptions

    def factory_options(self) -> dict:
        return {"sensor": self.sensor.factory_options()}

    def scan_model(self, gridmap, laser):
        """The likelihood field on ``gridmap`` (the registry's factory builds the beam model itself)."""
        return self.sensor.build(gridmap, laser) if isinstance(self.sensor, FieldOptions) else None


@dataclass(frozen=True)
class RejectionOptions(_Options):
    """``static-rejection``: MCL weighing the beams a per-scan rejection keeps."""

    sensor: BeamOptions
    reject_prob: float = 0.5
    reject_delta: float | None = None  # None: 3 σ

    def factory_options(self) -> dict:
        return {"sensor": self.sensor.factory_options(), "reject_prob": self.reject_prob,
                "reject_delta": self.reject_delta}


@dataclass(frozen=True)
class TemporaryMapOptions(_Options):
    """``mcl-tm``: MCL with a temporary map (:class:`~dyngrid.baselines.temporary.TemporaryMapConfig`)."""

    sensor: BeamOptions
    tm: Any  # TemporaryMapConfig

    def factory_options(self) -> dict:
        return {"sensor": self.sensor.factory_options(), "tm": asdict(self.tm)}


@dataclass(frozen=True)
class ExperienceOptions(_Options):
    """``experience``: one MCL per map of ``experiences`` (a directory or a tuple of map paths)."""

    sensor: BeamOptions
    experiences: Any
    min_experiences: int = 1

    def factory_options(self) -> dict:
        return {"sensor": self.sensor.factory_options(), "experiences": self.experiences}


@dataclass(frozen=True, eq=False)
class RBPFHMMOptions(_Options):
    """``rbpf-hmm``: the filter's :class:`~dyngrid.rbpf.filter.RBPFConfig`, its dynamic grid (a
    DynamicGrid or the path of its ``.npz``), the map of the empty place (``static_source="place"``), and the
    dynamic cells' initial belief (H, W) at time ``t_initial`` [s] (None: by ``rbpf.prior``); ``stationary``
    (H, W): the belief unobserved dynamic cells relax to (None: the grid's stationary occupancy; the time-aware
    model's ``start_belief(grid, t)``, :mod:`dyngrid.hmm.periodic`)."""

    rbpf: Any  # RBPFConfig
    dynamic: Any
    static_map: Any = None
    initial: Any = None
    t_initial: float | None = None
    max_range: float | None = None
    stationary: Any = None

    def factory_options(self) -> dict:
        out = {"dynamic": self.dynamic, "rbpf": asdict(self.rbpf), "static_map": self.static_map,
               "initial": self.initial, "t_initial": self.t_initial}
        if self.stationary is not None:
            out["stationary"] = self.stationary
        if self.max_range is not None:
            out["sensor"] = {"max_range": self.max_range}
        return out


def rbpf_config(values: Mapping[str, Any]):
    """:class:`~dyngrid.rbpf.filter.RBPFConfig` of ``values``: its fields that ``values`` gives (not None);
    ``rbpf_max_range_policy`` (an experiment's: RBPF-HMM's own, where ``max_range_policy`` is the MCL
    methods') is its ``max_range_policy`` when given."""
    import dataclasses

    from dyngrid.rbpf.filter import RBPFConfig

    values = canonical_names(values)
    if values.get("rbpf_max_range_policy") is not None:
        values["max_range_policy"] = values["rbpf_max_range_policy"]
    names = {f.name for f in dataclasses.fields(RBPFConfig)}
    return RBPFConfig(**{k: v for k, v in values.items() if k in names and v is not None})


def method_options(method: str, values: Mapping[str, Any]):
    """The options of ``method`` (one of :data:`METHODS`) from ``values`` (module docstring), checked."""
    values = canonical_names(values)
    if method not in METHODS:
        raise OptionError(f"unknown method {method!r}; valid methods: {', '.join(sorted(METHODS))}")
    sensor = _get(values, "sensor", "bz")
    if sensor not in ("bz", "likelihood-field"):
        raise OptionError(f"unknown sensor {sensor!r}; valid: bz, likelihood-field")
    if sensor == "likelihood-field" and method not in FIELD_METHODS:
        raise OptionError(f"--sensor likelihood-field works with {' and '.join(FIELD_METHODS)}, not {method}")
    if method == "rbpf-hmm":
        if values.get("dynamic") is None:
            raise OptionError("--method rbpf-hmm needs --dynamic DYN.npz (learn one with 'dyngrid learn')")
        rb = rbpf_config(values)
        if (rb.static_source == "place") != (values.get("static_map") is not None):
            raise OptionError("--static-cells place and --static-map PLACE.yaml go together")
        return RBPFHMMOptions(rb, values["dynamic"], values.get("static_map"), values.get("initial"),
                           values.get("t_initial"), values.get("max_range"), values.get("stationary"))
    if method in FIELD_METHODS:
        return MCLOptions(field_options(values) if sensor == "likelihood-field" else beam_options(values))
    beam = beam_options(values)
    if method == "static-rejection":
        prob = float(_get(values, "reject_prob", 0.5))
        if not 0.0 <= prob <= 1.0:
            raise OptionError(f"reject_prob must lie in [0, 1], got {prob!r}")
        delta = values.get("reject_delta")
        if delta is not None and not float(delta) >= 0.0:
            raise OptionError(f"rejection margin delta must be >= 0 m, got {delta!r}")
        return RejectionOptions(beam, prob, None if delta is None else float(delta))
    if method == "mcl-tm":
        from dyngrid.baselines.temporary import TemporaryMapConfig

        return TemporaryMapOptions(beam, TemporaryMapConfig(occ_thresh=float(_get(values, "occ_thresh", 0.6))))
    if values.get("experiences") is None:
        raise OptionError("--method experience needs --experiences DIR (one map per earlier session)")
    n = int(_get(values, "min_experiences", 1))
    if n < 0:
        raise OptionError(f"--min-experiences must be >= 0, got {n}")
    return ExperienceOptions(beam, values["experiences"], n)


# ---------------------------------------------------------------------------------------------- the filter
def filter_options(method: str, values: Mapping[str, Any]):
    """``(MCLConfig, OdometryMotionConfig)`` of ``values``: ``particles``, ``resample_ratio``,
    ``update_min_d``, ``update_min_a``, ``init_cov``, ``likelihood_scale``, ``ess_target``, ``estimate``,
    ``recovery`` (slow, fast), ``direction_check`` (bool), ``kld_min_particles``, ``kld_max_particles``, ``kld_err``, ``kld_z``,
    ``alphas`` (α1..α4) and ``motion_outliers`` (fraction, scale); a missing name is the config class's
    default.  KLD-sampling only for :data:`KLD_METHODS`."""
    from dyngrid.motion.odometry import OdometryMotionConfig
    from dyngrid.pf.mcl import MCLConfig

    cfg = {k: values[k] for k in ("particles", "resample_ratio", "update_min_d", "update_min_a",
                                  "likelihood_scale", "ess_target", "estimate") if values.get(k) is not None}
    if values.get("init_cov") is not None:
        cfg["init_cov"] = tuple(values["init_cov"])
    if values.get("direction_check"):
        from dyngrid.pf.odomcheck import DirectionCheckConfig

        if method == "rbpf-hmm":
            raise OptionError("--direction-check on works with the MCL-based methods, not rbpf-hmm (its update "
                              "moves the particles with the odometry as read)")

        cfg["direction_check"] = DirectionCheckConfig()
    if values.get("recovery") is not None:
        cfg["recovery_alpha_slow"], cfg["recovery_alpha_fast"] = values["recovery"]
    lo, hi = values.get("kld_min_particles"), values.get("kld_max_particles")
    if lo is not None or hi is not None:
        if method not in KLD_METHODS:
            raise OptionError(f"KLD-sampling (--kld-*, or min/max_particles of --params) works with the methods "
                              f"{', '.join(KLD_METHODS)}, not {method} (its particles carry their own maps)")
        from dyngrid.pf.kld import KLDConfig

        lo = KLDConfig.n_min if lo is None else lo  # the other bound: AMCL's default
        hi = max(KLDConfig.n_max, lo) if hi is None else hi
        cfg["kld"] = KLDConfig(n_min=lo, n_max=hi, epsilon=_get(values, "kld_err", KLDConfig.epsilon),
                               z=_get(values, "kld_z", KLDConfig.z))
    motion = {}
    if values.get("motion_outliers") is not None:
        motion["outlier_fraction"], motion["outlier_scale"] = values["motion_outliers"]
    return MCLConfig(**cfg), OdometryMotionConfig(*_get(values, "alphas", (0.2, 0.2, 0.2, 0.2)), **motion)
