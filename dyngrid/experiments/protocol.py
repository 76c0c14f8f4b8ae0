"""The experiment protocol of Tipaldi, Meyer-Delius & Burgard (IJRR 2013), Sec. 6, as frozen data.

From the paper (and ``docs/algorithms.md`` §8):

* 12 sessions of one place; 100 runs per session with random initial poses; the *same seed* for every method
  (it draws the initial pose and drives every random choice of the filter);
* global localization with 10,000 particles, position tracking with 500;
* all methods: occupancy threshold 0.6, Blake–Zisserman crossover d_c = 1 m, the same motion model;
* convergence: det of the translational covariance < 0.5 and angular variance < 0.3 held for ≥ 0.2 m of
  travel; success: within 1 m and 0.5 rad of the ground truth;
* tracking: particles from N(true pose, diag(1, 1, 0.5)), 100 steps, success when the *mean* error is within
  1 m / 0.5 rad; the experience-map comparison also with the tight pair 0.2 m / 0.1 rad (Fig. 13).

Choices the paper leaves open (stated here, written next to every result in ``config.json``):

* a *step* is one filter update (the filter updates after 0.1 m or 0.1 rad of odometry, as
  :class:`dyngrid.pf.mcl.MCLConfig`); a tracking run covers 100 of them (about 10 m of travel);
* a global run starts at a random scan of the session and lasts at most ``global_steps`` updates (default
  150, about 15 m of travel: the simulated sessions are about 130 m long); success: converged, and the
  estimate at the end of the run within the thresholds (the paper: "we assume the filter to have converged
  ... we then compare the estimated pose with the ground truth"); the error at the scan where convergence
  was confirmed is kept in the row too (with 180 beams the particle set often collapses within the first
  updates, so that moment alone says little);
* RBPF-HMM's options default to the set that leads the ablation (``experiments/results/ablation.md``): the
  marginal weight (``weight="marginal"``), every cell that changed in the learning data dynamic
  (``dynamic_rule="changed"``), and the start (``prior``) from the grid's smoothed belief at the session's
  first scan given the other sessions before and after it (``"smoothed"``: the information experience maps
  hold; prepared as ``cache/dynamic/<session>.smoothed.npz``), or with ``history="earlier"`` from the grid's
  belief at the end of its data moved forward (``"learned"``).  The paper's set is ``weight="bz"``,
  ``dynamic_rule="flip"`` and the MCL-S map m0 as start (``"map"``, "for a fair comparison");
  ``"stationary"`` starts from the learned stationary occupancy of the leave-one-out dynamic grid
  (docs/algorithms.md §3 and §7);
* ``history`` (default ``"all"``, the paper's): which other sessions the methods may draw on.  ``"all"``: the
  MCL-S map of every session joined (the test session included, as in the paper), the dynamic grid learned
  on every other session (leave one out), experiences of every other session.  ``"earlier"`` — the lifelong
  setting, beyond the paper: only the sessions that started before the test session, as a robot running
  forward in time has them: MCL-S and MCL-TM on the map of the earlier sessions joined, RBPF-HMM on that map
  with the grid learned on them (``prior="learned"`` starts from the grid's belief at the end of its
  data, moved forward), experiences of the earlier sessions; sessions with no earlier one are not run.  On
  several days (``dyngrid simulate … --days N``) the earlier sessions are those of the earlier days and the
  earlier ones of the same day; ``rbpf-periodic`` is RBPF-HMM with the time-aware model
  (:mod:`dyngrid.hmm.periodic`) learned on them, its shared belief started from and relaxing to the model's
  ``p(t)`` at the run's first scan, on the homogeneous model's dynamic cells;
* ``likelihood_scale`` (default 1, the paper's untempered product over beams): the exponent s of
  :attr:`dyngrid.pf.mcl.MCLConfig.likelihood_scale`, the same for every method;
* Error² is the squared position error [m²] over the scans after convergence (global) or over the run
  (tracking), σ² its variance; tables pool the scans of all successful runs of a session.

Seeds: :func:`run_seed` hashes ``(base_seed, session, run)`` — never the method or the experiment — so
tracking, rejection and experience runs of the same session and run index start from the same pose, as in
the paper ("we performed the same 100 runs that were used in the position tracking experiment").
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass, field, replace

from dyngrid.config import RBPF_MAX_RANGE_DEFAULTS, RBPF_WEIGHT_BEAM_PICK_DEFAULTS, RBPF_WEIGHT_BEAMS_DEFAULTS
from dyngrid.errors import OptionError

#: Experiments of Sec. 6 (``all`` on the command line runs them in this order).
EXPERIMENTS = ("global", "tracking", "rejection", "experience", "memory")
MODES = ("global", "tracking")

#: ``ExperimentSpec.history``: the other sessions the methods may use (see the module docstring).
HISTORIES = ("all", "earlier")
#: RBPF-HMM's initial beliefs (``prior``) and the histories they need.
RBPF_PRIORS = {"stationary": HISTORIES, "map": HISTORIES, "smoothed": ("all",), "learned": ("earlier",)}
#: RBPF-HMM's initial belief by history when none is given: what each history knows at the session's start.
DEFAULT_PRIORS = {"all": "smoothed", "earlier": "learned"}

#: Methods the harness knows: what each means is in :mod:`dyngrid.experiments.runs`.
METHODS = ("mcl-gt", "mcl-s", "mcl-tm", "rbpf-hmm", "rbpf-periodic", "static-rejection", "static-robust",
           "experience", "experience-gt")
#: ``ExperimentSpec.experience_sessions``: which sessions the experience maps hold (see the module docstring).
EXPERIENCE_SESSIONS = ("all", "same-hour")


@dataclass(frozen=True)
class Thresholds:
    """Success thresholds: position error < ``max_error_m`` [m] and heading error < ``max_error_rad`` [rad]."""

    max_error_m: float
    max_error_rad: float

    def __post_init__(self):
        if not (self.max_error_m > 0 and self.max_error_rad > 0):
            raise OptionError(f"thresholds must be positive, got {self.max_error_m} m / {self.max_error_rad} rad")


#: The paper's success test (Sec. 6.2) and the tight pair of Fig. 13.
LOOSE = Thresholds(1.0, 0.5)
TIGHT = Thresholds(0.2, 0.1)


@dataclass(frozen=True)
class ExperimentSpec:
    """Everything that decides the rows of one experiment.

    Parameters
    ----------
    name : str
        One of :data:`EXPERIMENTS`.
    modes : tuple of str
        ``("global",)``, ``("tracking",)`` or both (memory).
    methods : tuple of str
        Names from :data:`METHODS`.
    runs : int
        Runs per session (paper: 100).
    sessions : tuple of str or None
        Session names to run (None: all of the day).
    particles_global, particles_tracking : int
        Particles per mode (paper: 10,000 and 500).
    tracking_steps : int
        Filter updates per tracking run (paper: 100 steps).
    global_steps : int or None
        At most this many filter updates per global run (None: to the end of the session).
    init_cov : tuple
        Diagonal of the tracking initial covariance [m², m², rad²] (paper: 1, 1, 0.5).
    loose, tight : Thresholds
        Success thresholds (1 m / 0.5 rad; 0.2 m / 0.1 rad for Fig. 13).
    max_det_xy, max_var_theta, min_travel_m : float
        Convergence test [m⁴], [rad²], [m] (paper: 0.5, 0.3, 0.2).
    occ_thresh, sigma, d_c : float
        Occupancy threshold for ray casting, BZ σ [m] and crossover [m] (paper: 0.6, —, 1 m), all methods.
    beams : int or None
        Beams per scan used by the filters, evenly spread (None: all).
    alphas : tuple
        Odometry motion noise α1..α4 (*Probabilistic Robotics* Table 5.6).
    update_min_d, update_min_a : float
        Filter update after this odometric translation [m] or rotation [rad].
    resample_ratio : float
        Resample when N_eff < ratio · N.
    base_seed : int
        Mixed into every run seed (:func:`run_seed`).
    learn_method : {"em", "count"}
        Estimator of the leave-one-out dynamic grids.
    prior : {"stationary", "map", "smoothed", "learned"} or None
        RBPF-HMM's initial shared belief of the dynamic cells (see the module docstring; ``"smoothed"`` needs
        ``history="all"``, ``"learned"`` needs ``history="earlier"``); None: the default of the history,
        ``"smoothed"`` for ``"all"`` and ``"learned"`` for ``"earlier"`` (:data:`DEFAULT_PRIORS`).
    dynamic_rule : {"flip", "changed"}
        Which cells RBPF-HMM treats as dynamic (:func:`dyngrid.hmm.dynamic_grid.dynamic_cells`).
    weight : {"bz", "exact", "marginal", "objects", "joint"}
        RBPF-HMM's scan likelihood (:class:`dyngrid.rbpf.filter.RBPFConfig`).
    static_source : {"map", "learned", "place"}
        Where RBPF-HMM's static obstacles come from: the MCL-S map (the paper's m0), the leave-one-out grid
        where it has observations, or the map of the empty place (the manifest's ``static_map``, which Static +
        Rejection localizes on), every other cell the grid saw occupied being dynamic
        (``RBPFConfig.static_source``).
    prior_clip : float
        RBPF-HMM's initial beliefs of the dynamic cells are bounded to ``[c, 1 − c]`` (``RBPFConfig.prior_clip``,
        default 0.02): how far the start may trust the prior it was given.
    rbpf_weight_beams : int or None
        At most this many beams, evenly spread, in RBPF-HMM's scan likelihood (``RBPFConfig.weight_beams``, 0:
        every beam) in every run; None (default): by the run's mode (:meth:`rbpf_beams`,
        :data:`dyngrid.config.RBPF_WEIGHT_BEAMS_DEFAULTS`).
    rbpf_weight_beam_pick : {"even", "top-up"} or None
        How RBPF-HMM picks those beams (``RBPFConfig.weight_beam_pick``): evenly spread, or topped up with
        returned readings to ``rbpf_weight_beams`` returned ones, in every run; None (default): by the run's
        mode, topped up in tracking, even in global runs (:meth:`rbpf_pick`,
        :data:`dyngrid.config.RBPF_WEIGHT_BEAM_PICK_DEFAULTS`).
    likelihood_scale : float
        Tempering exponent of every method's scan likelihood (:class:`dyngrid.pf.mcl.MCLConfig`; 1 = none).
    max_range_policy : {"compare", "skip"}
        The MCL methods' max-range readings (no return): compared with the expected range (default, the beam
        model of the paper's baselines), or left out of the scan likelihood (as the likelihood field and AMCL;
        ``BeamModelConfig.max_range_policy``).
    rbpf_max_range_policy : {"compare", "skip", "floor"} or None
        RBPF-HMM's no-return readings in its weight, compared, left out, or compared with their score floored
        (``RBPFConfig.max_range_policy``, ``max_range_floor``); it integrates them into its local maps either
        way.  None (default): floored in tracking, compared in global localization (:meth:`rbpf_policy`;
        docs/experiments.md, "No-return readings").  A configuration written before this field gave RBPF-HMM
        the experiment's ``max_range_policy`` (:func:`recorded_spec`).
    miss_range : float
        Metres of misses a no-return reading gives in the prepared maps (MCL-S, experience, the earlier
        sessions') and in the dynamic grids' records [m] (default 0: none; ``dyngrid learn --miss-range``).
    history : {"all", "earlier"}
        The other sessions the methods may use: all of them (the paper's) or only the earlier ones (the
        lifelong setting; see the module docstring).
    experience_sessions : {"all", "same-hour"}
        With ``history="earlier"``: the experience maps hold every earlier session (``"all"``) or only the
        earlier sessions at the test session's time of day (the same ``start_s`` on earlier days) and the one
        right before it (``"same-hour"``: a bounded set over many days).
    """

    name: str
    modes: tuple = ("tracking",)
    methods: tuple = ()
    runs: int = 100
    sessions: tuple | None = None
    particles_global: int = 10_000
    particles_tracking: int = 500
    tracking_steps: int = 100
    global_steps: int | None = 150
    init_cov: tuple = (1.0, 1.0, 0.5)
    loose: Thresholds = LOOSE
    tight: Thresholds = TIGHT
    max_det_xy: float = 0.5
    max_var_theta: float = 0.3
    min_travel_m: float = 0.2
    occ_thresh: float = 0.6
    sigma: float = 0.2
    d_c: float = 1.0
    beams: int | None = None
    alphas: tuple = (0.2, 0.2, 0.2, 0.2)
    update_min_d: float = 0.1
    update_min_a: float = 0.1
    resample_ratio: float = 0.5
    base_seed: int = 0
    learn_method: str = "em"
    prior: str | None = None
    weight: str = "marginal"
    dynamic_rule: str = "changed"
    static_source: str = "map"
    prior_clip: float = 0.02
    rbpf_weight_beams: int | None = None
    rbpf_weight_beam_pick: str | None = None
    likelihood_scale: float = 1.0
    max_range_policy: str = "compare"
    rbpf_max_range_policy: str | None = None
    miss_range: float = 0.0
    history: str = "all"
    experience_sessions: str = "all"
    extra: dict = field(default_factory=dict, hash=False, compare=False)

    def __post_init__(self):
        if self.name not in EXPERIMENTS:
            raise OptionError(f"unknown experiment {self.name!r}; valid: {', '.join(EXPERIMENTS)}")
        bad = [m for m in self.modes if m not in MODES]
        if bad or not self.modes:
            raise OptionError(f"modes must be a non-empty subset of {MODES}, got {self.modes!r}")
        bad = [m for m in self.methods if m not in METHODS]
        if bad:
            raise OptionError(f"unknown method {bad[0]!r}; valid: {', '.join(METHODS)}")
        if not self.methods:
            raise OptionError("an experiment needs at least one method")
        if len(set(self.methods)) != len(self.methods):
            raise OptionError(f"methods listed twice: {self.methods!r}")
        for k in ("runs", "particles_global", "particles_tracking", "tracking_steps"):
            v = getattr(self, k)
            if not (isinstance(v, int) and v >= 1):
                raise OptionError(f"{k} must be an integer >= 1, got {v!r}")
        if self.global_steps is not None and not (isinstance(self.global_steps, int) and self.global_steps >= 1):
            raise OptionError(f"global_steps must be an integer >= 1 or None, got {self.global_steps!r}")
        if self.beams is not None and not (isinstance(self.beams, int) and self.beams >= 1):
            raise OptionError(f"beams must be an integer >= 1 or None, got {self.beams!r}")
        if len(self.init_cov) != 3 or not all(v > 0 for v in self.init_cov):
            raise OptionError(f"init_cov must be 3 positive variances, got {self.init_cov!r}")
        if self.learn_method not in ("em", "count"):
            raise OptionError(f"learn_method must be em or count, got {self.learn_method!r}")
        if not (isinstance(self.miss_range, (int, float)) and not isinstance(self.miss_range, bool)
                and math.isfinite(self.miss_range) and self.miss_range >= 0.0):
            raise OptionError(f"miss_range must be a finite number >= 0 [m], got {self.miss_range!r}")
        if self.history not in HISTORIES:
            raise OptionError(f"history must be all or earlier, got {self.history!r}")
        if self.experience_sessions not in EXPERIENCE_SESSIONS:
            raise OptionError(f"experience_sessions must be all or same-hour, got {self.experience_sessions!r}")
        if self.experience_sessions == "same-hour" and self.history != "earlier":
            raise OptionError("experience_sessions same-hour needs history earlier")
        if "rbpf-periodic" in self.methods and self.history != "earlier":
            raise OptionError("method rbpf-periodic needs history earlier (its model is learned on the sessions "
                              "before each run)")
        if self.prior is None and self.history in DEFAULT_PRIORS:
            object.__setattr__(self, "prior", DEFAULT_PRIORS[self.history])
        if self.prior not in RBPF_PRIORS:
            raise OptionError(f"prior must be one of {', '.join(RBPF_PRIORS)}, got {self.prior!r}")
        if self.history not in RBPF_PRIORS[self.prior]:
            raise OptionError(f"prior {self.prior} needs history {RBPF_PRIORS[self.prior][0]} "
                              f"(got history {self.history})")
        if not (isinstance(self.prior_clip, (int, float)) and not isinstance(self.prior_clip, bool)):
            raise OptionError(f"prior_clip must be a number, got {self.prior_clip!r}")
        # the methods' options (the beam model's sigma, d_c and no-return policy; RBPF-HMM's, the occupancy
        # threshold too), checked where the options are built
        from dyngrid.options import beam_options

        beam_options(self.to_dict())
        for mode in MODES:
            self.rbpf_config(mode)
        if not (isinstance(self.likelihood_scale, (int, float)) and 0.0 < self.likelihood_scale <= 1.0):
            raise OptionError(f"likelihood_scale must lie in (0, 1], got {self.likelihood_scale!r}")
        if self.sessions is not None and not self.sessions:
            raise OptionError("sessions must be None (all) or a non-empty list")

    def rbpf_config(self, mode: str = "tracking"):
        """RBPF-HMM's :class:`~dyngrid.rbpf.filter.RBPFConfig` in this experiment's ``mode`` runs (the prior
        ``smoothed`` is the stationary one with the smoothed belief as the initial one:
        :mod:`dyngrid.experiments.runs`)."""
        from dyngrid.options import rbpf_config

        values = dict(self.to_dict(), prior={"smoothed": "stationary"}.get(self.prior, self.prior),
                      rbpf_max_range_policy=self.rbpf_policy(mode), weight_beams=self.rbpf_beams(mode),
                      weight_beam_pick=self.rbpf_pick(mode))
        return rbpf_config(values)

    def rbpf_policy(self, mode: str) -> str:
        """RBPF-HMM's no-return policy in ``mode`` runs: ``rbpf_max_range_policy``, or when None the default
        of the mode (:data:`dyngrid.config.RBPF_MAX_RANGE_DEFAULTS`)."""
        return self.rbpf_max_range_policy or RBPF_MAX_RANGE_DEFAULTS[mode]

    def rbpf_beams(self, mode: str) -> int:
        """RBPF-HMM's beams in the weight in ``mode`` runs: ``rbpf_weight_beams``, or when None the default of
        the mode (:data:`dyngrid.config.RBPF_WEIGHT_BEAMS_DEFAULTS`)."""
        return RBPF_WEIGHT_BEAMS_DEFAULTS[mode] if self.rbpf_weight_beams is None else self.rbpf_weight_beams

    def rbpf_pick(self, mode: str) -> str:
        """How RBPF-HMM picks the weight's beams in ``mode`` runs: ``rbpf_weight_beam_pick``, or when None the
        default of the mode (:data:`dyngrid.config.RBPF_WEIGHT_BEAM_PICK_DEFAULTS`)."""
        return self.rbpf_weight_beam_pick or RBPF_WEIGHT_BEAM_PICK_DEFAULTS[mode]

    def particles(self, mode: str) -> int:
        """Particle count of ``mode``."""
        return self.particles_global if mode == "global" else self.particles_tracking

    def to_dict(self) -> dict:
        """JSON-ready dictionary (tuples as lists)."""
        d = asdict(self)
        d.pop("extra")
        return json.loads(json.dumps(d))

    def with_options(self, **kw) -> "ExperimentSpec":
        """A copy with the given fields replaced (``None`` values are ignored); a new ``history`` without a
        ``prior`` moves a default prior to that history's default (:data:`DEFAULT_PRIORS`)."""
        kw = {k: v for k, v in kw.items() if v is not None}
        if "history" in kw and "prior" not in kw and self.prior == DEFAULT_PRIORS.get(self.history):
            kw["prior"] = None
        return replace(self, **kw)


def default_spec(name: str) -> ExperimentSpec:
    """The paper's setting of experiment ``name``.

    ``global`` (Table 1, Fig. 7): MCL-GT, RBPF-HMM, MCL-S, MCL-TM, 10,000 particles (the paper shows one
    column "MCL-S / MCL-TM": MCL-TM runs MCL-S until convergence and starts temporary maps only then; we run
    and report both, beside that one published column).  ``tracking`` (Table 2, Fig. 9): MCL-GT, RBPF-HMM, MCL-S,
    MCL-TM, 500 particles.  ``rejection`` (Fig. 12): Static + Rejection, Static + Robust, MCL-S, RBPF-HMM in the
    tracking setting.  ``experience`` (Fig. 13): experience maps and RBPF-HMM, the tracking runs.
    ``memory``: RBPF-HMM's local maps in both settings (3 runs per session).
    """
    if name == "global":
        return ExperimentSpec("global", ("global",), ("mcl-gt", "rbpf-hmm", "mcl-s", "mcl-tm"))
    if name == "tracking":
        return ExperimentSpec("tracking", ("tracking",), ("mcl-gt", "rbpf-hmm", "mcl-s", "mcl-tm"))
    if name == "rejection":
        return ExperimentSpec("rejection", ("tracking",), ("static-rejection", "static-robust", "mcl-s", "rbpf-hmm"))
    if name == "experience":
        return ExperimentSpec("experience", ("tracking",), ("experience", "rbpf-hmm"))
    if name == "memory":
        return ExperimentSpec("memory", ("global", "tracking"), ("rbpf-hmm",), runs=3)
    raise OptionError(f"unknown experiment {name!r}; valid: {', '.join(EXPERIMENTS)}")


#: RBPF-HMM's beams in the weight that are every beam of the 180-beam lasers the committed results were made
#: with (0: every beam): there the weight's beam pick changes nothing.
EVERY_BEAM = (0, 180)


def recorded_spec(values: dict) -> dict:
    """A spec as a ``config.json`` records it (:meth:`ExperimentSpec.to_dict`), under the current names
    (:func:`dyngrid.options.canonical_names`) and meanings: a spec written before RBPF-HMM had a no-return
    policy of its own (``rbpf_max_range_policy``) gave it the experiment's ``max_range_policy`` in every mode,
    and one written before that field compared them; one written before RBPF-HMM's beams in the weight went
    by mode (``rbpf_weight_beams``) named them ``weight_beams``, unset (null) meaning at most 180 in every
    mode; and one written before ``rbpf_weight_beam_pick`` picked them evenly, which reads as unset where it
    weighed 180 or every beam (every beam of the 180-beam lasers those results were made with, where the two
    picks are the same)."""
    from dyngrid.options import canonical_names

    out = canonical_names(values)
    out.setdefault("max_range_policy", "compare")
    out.setdefault("rbpf_max_range_policy", out["max_range_policy"])
    if "rbpf_weight_beams" not in out:
        wb = out.pop("weight_beams", None)
        out["rbpf_weight_beams"] = 180 if wb is None else wb
    if "rbpf_weight_beam_pick" not in out:
        out["rbpf_weight_beam_pick"] = None if out["rbpf_weight_beams"] in EVERY_BEAM else "even"
    return out


def run_seed(base_seed: int, session: str, run: int) -> int:
    """Seed of run ``run`` of ``session``: the first 8 bytes of SHA-256 of ``"base/session/run"`` (63 bits).

    Independent of the method and the experiment, stable across Python versions and machines (unlike
    ``hash()``), so every method and every worker of a cluster sees the same random start.
    """
    if run < 0:
        raise OptionError(f"run index must be >= 0, got {run}")
    digest = hashlib.sha256(f"{int(base_seed)}/{session}/{int(run)}".encode()).digest()
    return int.from_bytes(digest[:8], "little") & ((1 << 63) - 1)
