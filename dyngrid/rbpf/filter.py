"""RBPF-HMM: Rao-Blackwellized particle filter over the robot pose and a dynamic occupancy grid.

Tipaldi, Meyer-Delius & Burgard, "Lifelong localization in changing environments", IJRR 32(14), 2013
(and ``docs/algorithms.md`` §3).  The posterior factorises as

    p(x_{1:t}, m | z_{1:t}, u_{1:t}) = p(x_{1:t} | z, u) · Π_c p(m_c | x_{1:t}, z_{1:t}):

particles sample the pose trajectory with the odometry motion model; given a particle's trajectory each cell
is an independent two-state HMM filter.  One update:

1. predict poses (Table 5.6);
2. weight each particle by the scan likelihood under its *predicted* map: by default the Blake–Zisserman
   range likelihood marginalised over the beliefs of the cells on each beam (``weight="marginal"``); the
   paper's ``weight="bz"`` ray casts where the predicted P(occupied) exceeds ``occ_thresh`` (0.6), as every
   baseline does (the other weights: :class:`RBPFConfig`);
3. resample on N_eff (local maps copied with their particles);
4. HMM correction of each particle's dynamic cells with the scan, from its own pose.

Memory: only cells whose rates are non-negligible are dynamic; a particle stores only the dynamic cells it
changed within their mixing time (:mod:`dyngrid.rbpf.localmap`); every other cell reads the shared belief.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dyngrid.config import RBPF_MAX_RANGE_POLICIES, RBPF_STATIC_SOURCES, RBPF_WEIGHT_BEAM_PICKS, RBPF_WEIGHTS
from dyngrid.errors import InputError, OptionError
from dyngrid.grid.gridmap import GridMap
from dyngrid.hmm.dynamic_grid import DEFAULT_CHANGE_RATE, DYNAMIC_RULES, dynamic_cells
from dyngrid.motion.odometry import OdometryMotionConfig
from dyngrid.pf.mcl import MCL, MCLConfig, UpdateInfo
from dyngrid.rbpf import fronts
from dyngrid.rbpf import kernels as K
from dyngrid.rbpf.localmap import EMPTY

WEIGHTS = RBPF_WEIGHTS
PRIORS = ("map", "stationary", "learned")


def _spread(n: int, k: int) -> np.ndarray:
    """``k`` of the beam indices ``0 .. n − 1``, evenly spread (both ends included)."""
    return np.unique(np.round(np.linspace(0, n - 1, k)).astype(np.int64))


def _topped_up(returned: np.ndarray, even: np.ndarray) -> np.ndarray:
    """The beams ``even`` and as many other returned beams (evenly spread over them) as make ``even.size``
    returned ones in all (every returned beam when fewer returned)."""
    have = int(returned[even].sum())
    if have >= even.size:
        return even
    others = returned.copy()
    others[even] = False
    rest = np.flatnonzero(others)
    add = rest[_spread(rest.size, min(even.size - have, rest.size))]
    return np.sort(np.concatenate((even, add)))


def _is_count(v, lo: int) -> bool:
    """``v`` is an integer (not a bool) of at least ``lo``."""
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool) and v >= lo


@dataclass(frozen=True)
class RBPFConfig:
    """RBPF-HMM options (Tipaldi et al. 2013; docs/algorithms.md §1 and §3); defaults are the paper's where it
    states them.  :class:`SharedBelief` and :class:`RBPFHMM` read them; the kernels get them in their own units
    (:func:`dyngrid.rbpf.fronts.params`).

    Parameters
    ----------
    occ_thresh : float
        A cell is occupied for ray casting when its predicted belief exceeds this (paper: 0.6).
    sigma, d_c : float
        Blake–Zisserman σ and crossover d_c [m] (paper: d_c = 1 m): a beam costs at most −log ε, ε = exp(−d_c²/σ²).
    weight : {"bz", "exact", "marginal", "objects", "joint"}
        The scan likelihood (:data:`dyngrid.rbpf.kernels.WEIGHT_KERNELS`): ``"marginal"`` (default) BZ
        marginalised over the beliefs of the cells on each beam (equal to "bz" on beliefs 0 / 1), for maps
        whose beliefs are uncertain; ``"bz"`` ray casts in the thresholded predicted map (the paper; the
        fastest, weighing and map update in one pass); ``"exact"`` the hit/miss likelihood of the cells'
        beliefs; ``"objects"`` the same with
        each run of dynamic cells along a beam one object that is there or not (a parked car); ``"joint"``
        objects across the scan: each patch (``object_size``) is there or not for every beam that meets it
        first, so an object that left costs one factor, not one per beam.
    object_size : float
        [m] ``"joint"``: patches of dynamic cells larger than this are cut into squares of this side, one object
        each (a row of parked cars is several cars).
    h_o, h_f : float
        P(hit | occupied), P(hit | free) of the cell observation model.
    store_eps : float
        A corrected belief within this of the shared belief is not stored (smaller: larger local maps).
    mix_eps : float
        Mixing tolerance ε: an entry expires after its cell's mixing time ``ln ε / ln|λ|``.
    capacity : int or None
        Local-map slots per particle (a power of two, 8 bytes each); None: the largest that keeps all local maps
        within ``memory_budget``, at most 1024.
    memory_budget : float
        Bytes for all local maps together when ``capacity`` is None.
    rate_threshold : float
        ``dynamic_rule="flip"``: a cell is dynamic when its stationary flip rate ``q_e·q_x/(q_e + q_x)`` exceeds
        this [1/s] and its stationary occupancy lies in [0.01, 0.99] (default: one cycle per ~28 h).
    dynamic_rule : {"flip", "changed"}
        Which cells carry per-particle state (:func:`dyngrid.hmm.dynamic_grid.dynamic_cells`): ``"flip"`` by
        ``rate_threshold`` (the paper's); ``"changed"`` (default) every cell whose data show a change of state
        (at least one counted transition, or a larger rate above ``change_rate``) and whose occupancy is at
        least 0.01 — also the spots whose car came and stayed, which "flip" makes walls.
    change_rate : float
        [1/s] the ``"changed"`` rule's rate threshold (default twice the learner's prior rate, 2/day); a grid
        with counted transitions (:attr:`~dyngrid.hmm.dynamic_grid.DynamicGrid.transitions`) also takes every
        cell with at least one.
    max_rate : float
        Cap on ``q_e + q_x`` [1/s] (π kept), so that cells flipping fast (sensor noise on object edges, people
        walking) keep their prior for minutes, not seconds: the localizer models *semi-static* change.
    prior : {"stationary", "map", "learned"}
        The dynamic cells' shared belief at the start: the stationary occupancy π; the prior map m0 (the paper);
        or the dynamic grid's belief at the end of its data moved forward (``"learned"``: a grid learned on the
        earlier sessions of the place; :class:`SharedBelief` ``initial=``, ``t_initial=``).  docs/algorithms.md
        §7 discusses the choice.
    static_source : {"map", "learned", "place"}
        Where the static obstacles (non-dynamic cells occupied above ``occ_thresh``) come from: the prior map
        m0 (the paper); ``"learned"`` the dynamic grid's stationary occupancy where it has observations (m0
        elsewhere), when m0 holds objects of the test session; ``"place"`` the map of the empty place, every
        other cell the grid saw occupied then being dynamic (:meth:`dynamic_cells`, :meth:`static_prob`).
    prior_clip : float
        Prior-map beliefs of dynamic cells are clipped to ``[prior_clip, 1 − prior_clip]`` (a belief of exactly
        0 or 1 could never be corrected).
    map_beams : int or None
        Beams of the map update, evenly spread (default 60, like AMCL's max_beams); None: all.
    weight_beams : int
        This many beams, evenly spread, in the scan likelihood (0: every beam; ``weight_beam_pick="top-up"``
        adds returned ones to them); the map update takes
        ``map_beams``.  The default 60 is AMCL's ``max_beams`` and the map update's count (the same beams of a
        180-beam scan); ``dyngrid localize`` and ``dyngrid experiment`` take 90 in global localization
        (:data:`dyngrid.config.RBPF_WEIGHT_BEAMS_DEFAULTS`).  The weight's cost grows with its beams
        (``benchmarks/bench_rbpf.py --weight-beams``); docs/experiments.md ("Beams in the weight") gives what
        60, 90 and 180 do in tracking and global localization.
    weight_beam_pick : {"top-up", "even"}
        Which beams the weight takes when ``weight_beams`` is fewer than the scan's: ``"even"``, that many
        evenly spread; ``"top-up"`` (default), those and as many of the other returned readings (evenly spread
        over them) as make ``weight_beams`` returned ones, all of them when fewer returned.  A scan that
        returns little (an open place, a long-range laser) then still weighs the readings that place the
        robot, at the cost of up to twice the beams; ``dyngrid localize`` and ``dyngrid experiment`` pick
        evenly in global localization (:data:`dyngrid.config.RBPF_WEIGHT_BEAM_PICK_DEFAULTS`).
    max_misses : int
        Per beam, at most this many cells the particle believed occupied but the beam went through get a miss
        (the nearest ones; the beam's end cell gets the hit) ...
    miss_margin : float
        ... and only those more than this [m] before the end point (nearer ones may be the obstacle itself, seen
        from a slightly wrong pose or with range noise).
    max_range_misses : bool
        A max-range reading (no return) gives misses to the cells believed occupied along its whole length —
        the evidence that clears a parked car that left when nothing stands behind it; False: it updates nothing.
    max_range_policy : {"compare", "skip", "floor"}
        No-return readings in the weight: compared with the expected range like any reading (as
        :class:`~dyngrid.sensors.beam.BeamModelConfig`; a reading the map says should have hit an obstacle
        scores the Blake–Zisserman floor exp(−d_c²/σ²), e⁻²⁵ at the paper's σ and d_c), left out (``"skip"``,
        as the likelihood field of *Probabilistic Robotics*, Table 6.3), or compared with the score floored at
        ``max_range_floor`` (``"floor"``: the max-range component of the beam model of *Probabilistic
        Robotics*, Table 6.1, and of AMCL).  They update the local maps either way.
    max_range_floor : float
        With ``max_range_policy="floor"``, the least likelihood of a no-return reading, 0 < f < 1: the chance
        that the laser returns nothing where the map holds an obstacle (a car it does not see, a dark or
        glancing surface, or one that is not there), AMCL's ``laser_z_max`` 0.05.  A believed obstacle on a
        no-return beam then costs a pose at most −log f (3.0 at 0.05) instead of d_c²/σ² (25).
    map_update : {"always", "concentrated"}
        Integrate scans into the local maps at every update (the paper), or only once the particle set has
        concentrated (the paper's thresholds det Σ_xy < 0.5, σ²_θ < 0.3), so that a wide set does not paint
        obstacles from wrong poses; before that the weights use the shared predicted map.
    map_every : int
        Every this many updates the weighted-mean belief of the cells the particles hold is folded into the map
        memory that :meth:`RBPFHMM.current_map` shows (0: never).
    """

    occ_thresh: float = 0.6
    sigma: float = 0.2
    d_c: float = 1.0
    weight: str = "marginal"
    h_o: float = 0.9
    h_f: float = 0.1
    store_eps: float = 0.05
    mix_eps: float = 0.01
    capacity: int | None = None
    memory_budget: float = 24e6
    rate_threshold: float = 1e-5
    dynamic_rule: str = "changed"
    change_rate: float = DEFAULT_CHANGE_RATE
    max_rate: float = 1.0 / 600.0
    prior: str = "stationary"
    prior_clip: float = 0.02
    static_source: str = "map"
    map_beams: int | None = 60
    weight_beams: int = 60
    weight_beam_pick: str = "top-up"
    max_misses: int = 3
    max_range_misses: bool = True
    max_range_policy: str = "compare"
    max_range_floor: float = 0.05
    miss_margin: float = 0.3
    map_update: str = "always"
    map_every: int = 5
    object_size: float = 5.0

    def __post_init__(self):
        if self.weight not in WEIGHTS:
            raise OptionError(f"unknown weight {self.weight!r}; valid: {', '.join(WEIGHTS)}")
        if self.max_range_policy not in RBPF_MAX_RANGE_POLICIES:
            raise OptionError(f"max_range_policy must be one of {', '.join(RBPF_MAX_RANGE_POLICIES)}, "
                              f"got {self.max_range_policy!r}")
        f = self.max_range_floor
        if not (isinstance(f, (int, float)) and not isinstance(f, bool) and 0.0 < f < 1.0):
            raise OptionError(f"max_range_floor must lie in (0, 1), got {f!r}")
        if self.map_update not in ("always", "concentrated"):
            raise OptionError(f"map_update must be always or concentrated, got {self.map_update!r}")
        if self.prior not in PRIORS:
            raise OptionError(f"unknown prior {self.prior!r}; valid: {', '.join(PRIORS)}")
        if self.static_source not in RBPF_STATIC_SOURCES:
            raise OptionError(f"static_source must be one of {', '.join(RBPF_STATIC_SOURCES)}, "
                              f"got {self.static_source!r}")
        if self.dynamic_rule not in DYNAMIC_RULES:
            raise OptionError(f"dynamic_rule must be one of {', '.join(DYNAMIC_RULES)}, got {self.dynamic_rule!r}")
        if not (0.0 < self.occ_thresh < 1.0):
            raise OptionError("occ_thresh must lie in (0, 1)")
        if not (0.0 < self.h_f < self.h_o < 1.0):
            raise OptionError("need 0 < h_f < h_o < 1")
        if not self.object_size > 0:
            raise OptionError(f"object_size must be > 0 [m], got {self.object_size}")
        if not (0.0 <= self.prior_clip < 0.5):
            raise OptionError(f"prior_clip must lie in [0, 0.5), got {self.prior_clip}")
        if self.map_beams is not None and not _is_count(self.map_beams, 1):
            raise OptionError(f"map_beams must be an integer >= 1 or None (every beam), got {self.map_beams!r}")
        if self.weight_beam_pick not in RBPF_WEIGHT_BEAM_PICKS:
            raise OptionError(f"weight_beam_pick must be one of {', '.join(RBPF_WEIGHT_BEAM_PICKS)}, "
                              f"got {self.weight_beam_pick!r}")
        if not _is_count(self.weight_beams, 0):
            raise OptionError(f"weight_beams must be an integer >= 0 (0: every beam), got {self.weight_beams!r}")
        if not (self.sigma > 0 and self.d_c > 0 and 0 < self.mix_eps < 1 and self.max_misses >= 0):
            raise OptionError("sigma, d_c must be > 0, mix_eps in (0, 1), max_misses >= 0")

    def _place(self, dg, place) -> np.ndarray | None:
        """The empty place's occupancy (H, W) for ``static_source="place"`` (else None), checked on ``dg``."""
        if self.static_source != "place":
            return None
        if place is None:
            raise OptionError("static_source 'place' needs the map of the empty place (--static-map PLACE.yaml)")
        p = np.asarray(getattr(place, "prob", place), dtype=np.float64)
        if p.shape != tuple(dg.shape):
            raise InputError(f"map of the empty place has shape {p.shape}, the dynamic grid {tuple(dg.shape)}",
                             getattr(place, "source", None), field="shape")
        return p

    def dynamic_cells(self, dg, place=None) -> np.ndarray:
        """The dynamic-cell mask of the :class:`~dyngrid.hmm.dynamic_grid.DynamicGrid` ``dg`` under this
        configuration's rule; with ``static_source="place"`` also every cell the grid saw occupied (stationary
        occupancy above ``occ_thresh``, at least one observation) that the empty place ``place`` (GridMap or
        (H, W) occupancy) shows free."""
        mask = dg.dynamic_mask(self.rate_threshold, rule=self.dynamic_rule, change_rate=self.change_rate)
        p = self._place(dg, place)
        if p is None:
            return mask
        seen_occ = (np.asarray(dg.observations) > 0) & (np.asarray(dg.stationary, dtype=np.float64) > self.occ_thresh)
        return mask | (seen_occ & (np.nan_to_num(p, nan=1.0) <= self.occ_thresh))

    def static_prob(self, dg, place=None) -> np.ndarray | None:
        """Occupancy (H, W) the static obstacles are taken from instead of the prior map (NaN: the map's), or
        None for ``static_source="map"``; ``dg`` is the :class:`~dyngrid.hmm.dynamic_grid.DynamicGrid`,
        ``place`` the empty place (``static_source="place"`` only)."""
        if self.static_source == "map":
            return None
        p = self._place(dg, place)
        if p is not None:
            return p
        return np.where(np.asarray(dg.observations) > 0, np.asarray(dg.stationary, dtype=np.float64), np.nan)


class SharedBelief:
    """What all particles share: the static grid, the dynamic cells and their HMM rates.

    Parameters
    ----------
    prior_map : GridMap
        m0: occupancy of every cell at the start (the paper uses the MCL-S map).
    entry_rate, exit_rate : (H, W) arrays [1/s]
        Learned rates of the dynamic grid (same grid as ``prior_map``).
    stationary : (H, W) array, optional
        Stationary occupancy (default ``q_e / (q_e + q_x)``).
    dynamic : (H, W) bool array, optional
        Which cells are dynamic (default: the flip-rate rule of :class:`RBPFConfig`).
    initial : (H, W) array, optional
        Belief of the dynamic cells at time ``t_initial`` (overrides ``config.prior``; clipped to
        ``[prior_clip, 1 − prior_clip]``), e.g. the dynamic grid's smoothed belief at the start of a session
        (:func:`dyngrid.hmm.learn.smoothed_belief_at`).  Without ``t_initial`` it holds at the first update.
    t_initial : float, optional
        [s] the time ``initial`` refers to; the shared belief moves forward from it in closed form.
    """

    def __init__(self, prior_map: GridMap, entry_rate, exit_rate, stationary=None,
                 config: RBPFConfig = RBPFConfig(), source: str | None = None, dynamic=None, initial=None,
                 t_initial: float | None = None, static_prob=None):
        qe = np.asarray(entry_rate, dtype=np.float64)
        qx = np.asarray(exit_rate, dtype=np.float64)
        if qe.shape != prior_map.shape or qx.shape != prior_map.shape:
            raise InputError(f"dynamic grid has shape {qe.shape}, the map {prior_map.shape}", source,
                             field="shape")
        if np.any(~np.isfinite(qe) | ~np.isfinite(qx) | (qe < 0) | (qx < 0)):
            raise InputError("rates must be finite and >= 0", source, field="entry_rate")
        rate = qe + qx
        with np.errstate(invalid="ignore", divide="ignore"):
            pi = np.where(rate > 0, qe / np.where(rate > 0, rate, 1.0), 0.0)
        if config.max_rate is not None and np.isfinite(config.max_rate):
            scale = np.where(rate > config.max_rate, config.max_rate / np.where(rate > 0, rate, 1.0), 1.0)
            qe, qx, rate = qe * scale, qx * scale, np.minimum(rate, config.max_rate)
        if stationary is not None:
            pi = np.where(np.isfinite(stationary), np.asarray(stationary, dtype=np.float64), pi)
        self.num_cells = int(qe.size)
        self.shape = prior_map.shape
        self.geom_map = prior_map
        if dynamic is None:
            dynamic = dynamic_cells(qe, qx, pi, config.dynamic_rule, config.rate_threshold, config.change_rate)
        else:
            dynamic = np.asarray(dynamic, dtype=bool)
            if dynamic.shape != prior_map.shape:
                raise InputError(f"dynamic mask has shape {dynamic.shape}, the map {prior_map.shape}", source,
                                 field="dynamic")
        self.dynamic = dynamic
        self.cell_index = np.flatnonzero(dynamic.ravel())  # dynamic id -> flat (iy*W+ix)
        self.num_dynamic = int(self.cell_index.size)
        prior = np.asarray(prior_map.prob, dtype=np.float64)
        src = prior
        if static_prob is not None:
            sp = np.asarray(static_prob, dtype=np.float64)
            if sp.shape != prior_map.shape:
                raise InputError(f"static occupancy has shape {sp.shape}, the map {prior_map.shape}", source,
                                 field="static_prob")
            src = np.where(np.isfinite(sp), sp, prior)
        static_occ = (np.nan_to_num(src, nan=0.0) > config.occ_thresh) & ~dynamic
        self.static_occ = static_occ
        H, W = self.shape
        dyn = np.full((H + 2, W + 2), -1, dtype=np.int32)
        dyn[1:-1, 1:-1][dynamic] = np.arange(self.num_dynamic, dtype=np.int32)
        self.dyn = dyn.ravel()
        # static cells' belief for the exact likelihood (unknown → 0.5)
        self.prior_static = np.where(np.isfinite(prior), prior, 0.5)
        self.pi = np.ascontiguousarray(pi.ravel()[self.cell_index])
        self.rate = np.ascontiguousarray(rate.ravel()[self.cell_index])
        if config.prior == "learned" and initial is None:
            raise OptionError("prior 'learned' needs the dynamic grid's end-of-data belief: "
                              "SharedBelief(initial=grid.occupancy, t_initial=grid.last_time)")
        if initial is not None:
            b = np.asarray(initial, dtype=np.float64)
            if b.shape != prior_map.shape:
                raise InputError(f"initial belief has shape {b.shape}, the map {prior_map.shape}", source,
                                 field="initial")
            b = b.ravel()[self.cell_index]
            self.p_ref = np.clip(np.where(np.isfinite(b), b, self.pi), config.prior_clip, 1.0 - config.prior_clip)
        elif config.prior == "map":
            p0 = prior.ravel()[self.cell_index]
            p0 = np.where(np.isfinite(p0), p0, self.pi)
            self.p_ref = np.clip(p0, config.prior_clip, 1.0 - config.prior_clip)
        else:
            self.p_ref = self.pi.copy()
        with np.errstate(divide="ignore"):
            self.horizon = np.where(self.rate > 0, -math.log(config.mix_eps) / self.rate, 1e12)
        self.geom = np.array([prior_map.origin[0], prior_map.origin[1], prior_map.resolution, 0.0])
        self.t_ref: float | None = None if t_initial is None else float(t_initial)
        self._objects: dict = {}

    def object_ids(self, size: float) -> tuple[np.ndarray, int]:
        """Object id (D,) int32 of every dynamic cell and the number of ids, for the ``"joint"`` weight: the
        8-connected patches of the dynamic mask, each cut into squares of ``size`` [m] on the grid (built once
        per size)."""
        got = self._objects.get(size)
        if got is None:
            from scipy import ndimage

            lab, _ = ndimage.label(self.dynamic, structure=np.ones((3, 3), bool))
            side = max(1, int(round(size / self.geom_map.resolution)))
            iy, ix = np.divmod(self.cell_index, self.shape[1])
            key = np.stack([lab.ravel()[self.cell_index], iy // side, ix // side])
            _, ids = np.unique(key, axis=1, return_inverse=True)
            ids = np.ascontiguousarray(ids.ravel(), dtype=np.int32)
            got = self._objects[size] = (ids, int(ids.max()) + 1 if ids.size else 0)
        return got

    def shared_at(self, t: float) -> np.ndarray:
        """Shared belief of every dynamic cell at time ``t`` [s]: the prior moved forward (closed form)."""
        if self.t_ref is None:
            self.t_ref = float(t)
        dt = max(float(t) - self.t_ref, 0.0)
        return self.pi + (self.p_ref - self.pi) * np.exp(-self.rate * dt)


class RBPFHMM(MCL):
    """The RBPF-HMM localizer (an :class:`~dyngrid.pf.mcl.MCL` whose particles carry local maps).

    ``update(odom, ranges, t)`` needs the scan time ``t`` [s] (the HMM prediction runs in continuous time).
    With the BZ weight, weighting and map update share one traversal per beam
    (:func:`dyngrid.rbpf.kernels.rbpf_step`): the update is applied before resampling, which is the same as
    after it, since a particle's map update depends only on its own pose and map and resampling copies both.
    """

    #: :func:`dyngrid.pf.runner.run_localizer` passes the scan time to ``update``.
    needs_time = True

    def __init__(self, shared: SharedBelief, angles, max_range: float, laser_offset=(0.0, 0.0, 0.0),
                 motion: OdometryMotionConfig = OdometryMotionConfig(), config: MCLConfig = MCLConfig(),
                 rbpf: RBPFConfig = RBPFConfig(), rng: np.random.Generator | None = None,
                 free_map: GridMap | None = None):
        import numba

        from dyngrid.rbpf.localmap import LocalMaps

        super().__init__(free_map if free_map is not None else shared.geom_map, self._weigh, angles,
                         laser_offset, motion, config, rng)
        self.shared = shared
        self.rbpf = rbpf
        self.max_range = float(max_range)
        self.geom = shared.geom.copy()
        self.geom[3] = self.max_range
        cap = rbpf.capacity
        if cap is None:
            cap = 1024
            while cap > 16 and cap * 8 * config.particles > rbpf.memory_budget:
                cap //= 2
        self.maps = LocalMaps(config.particles, cap)
        self.cos_a = np.cos(self.angles)
        self.sin_a = np.sin(self.angles)
        self.upd_beam = np.ones(self.angles.size, dtype=np.bool_)
        if rbpf.map_beams is not None and rbpf.map_beams < self.angles.size:
            self.upd_beam[:] = False
            self.upd_beam[_spread(self.angles.size, rbpf.map_beams)] = True
        #: the evenly spread beams of the scan likelihood (None: all)
        self.weight_sel = None
        if 0 < rbpf.weight_beams < self.angles.size:
            self.weight_sel = _spread(self.angles.size, rbpf.weight_beams)
        #: scans weighed and the beams they weighed in all (their mean: the weight's beams per scan)
        self.weighs = 0
        self.weighed_beams = 0
        self.times = np.zeros(65536)
        self.step = 0
        self.now = 0.0
        self._shared_now = shared.p_ref.copy()
        self._counts = np.zeros(config.particles, np.int64)
        self._all = np.arange(config.particles, dtype=np.int64)
        # update only the particles that survive resampling (see update()); decided from the last update
        self._lazy_update = False
        #: updates whose map update waited for resampling and ran on the surviving particles only
        self.lazy_updates = 0
        H, W = shared.shape
        self.code = np.empty((H + 2, W + 2), dtype=np.uint8)
        self._mask = np.empty((H, W), dtype=np.bool_)
        self._g = np.empty((H, W), dtype=np.int64)
        self._d2 = np.empty((H, W), dtype=np.float64)
        self.touched = np.zeros(shared.num_dynamic, dtype=np.uint8)
        self._code_m = None
        self._mask_built = None
        self._code_current = False  # self.code holds the stop cells of the current maps (_refresh)
        self.refresh_built = 0
        self.refresh_skipped = 0
        self._n_chunks = max(1, numba.get_num_threads())
        #: the options in kernel units, and the scan likelihood's kernels (chosen once, by name)
        self.params = fronts.params(rbpf, shared.geom[2], self._n_chunks)
        self.weight_kernel = K.WEIGHT_KERNELS[rbpf.weight]
        self._grid = self._make_grid(self.code)
        self._grid_m = None
        self.cells_mean_history: list[float] = []
        self.cells_max = 0
        self.live_bytes_max = 0
        self.memory = np.full(shared.num_dynamic, np.nan)  # folded belief of each dynamic cell ...
        self.memory_t = np.zeros(shared.num_dynamic)  # ... at this time [s]
        self._refresh()

    # ------------------------------------------------------------------ the kernels' inputs
    def _belief(self) -> fronts.Belief:
        """The dynamic cells' HMM state now, as the kernels read it."""
        sh = self.shared
        return fronts.belief(sh.pi, sh.rate, self._shared_now, sh.horizon, self.times, self.now, self.step)

    def _maps(self) -> fronts.Maps:
        """The particles' local maps, as the kernels read them."""
        m = self.maps
        return fronts.maps(m.keys, m.pq, m.tq, self.touched)

    def _scan(self, laser_poses, ranges_m, cos_a=None, sin_a=None) -> fronts.Scan:
        """The scan for the kernels: laser poses (N, 3), readings [m] (clipped by the caller) and their beams
        (default: all beams of the laser)."""
        if cos_a is None:
            cos_a, sin_a = self.cos_a, self.sin_a
        upd = self.upd_beam if cos_a.size == self.upd_beam.size else np.zeros(cos_a.size, np.bool_)
        return fronts.scan(np.ascontiguousarray(laser_poses, dtype=np.float64), cos_a, sin_a, ranges_m, upd)

    # ------------------------------------------------------------------ grids
    def _refresh(self, code: bool | None = None) -> None:
        """Rebuild the touched flags and the stop-cell code (cells occupied for some particle) from the shared
        belief and all local maps.  The code only when ``code`` (default: when the weight traces it, not the
        candidate code); else it is rebuilt when next read (:meth:`expected_ranges`)."""
        sh = self.shared
        K.maybe_occupied(self._belief(), self._maps(), sh.static_occ, sh.cell_index, self.rbpf.occ_thresh,
                         self._mask)
        if code is None:
            code = not self.weight_kernel.candidates
        self._code_current = code
        if not code:
            return
        if self._mask_built is not None and np.array_equal(self._mask, self._mask_built):
            self.refresh_skipped += 1
            return  # the same stop cells: the free radii are still exact
        K.free_radius_code(self._mask, self._g, self._d2, self.code)
        self._mask_built = self._mask.copy()
        self.refresh_built += 1

    def _code_marginal(self) -> np.ndarray:
        """Free-radius code whose stop cells are the static obstacles and every dynamic cell (built once)."""
        if self._code_m is None:
            sh = self.shared
            mask = sh.static_occ.copy()
            mask.ravel()[sh.cell_index] = True
            self._code_m = np.empty_like(self.code)
            K.free_radius_code(mask, self._g, self._d2, self._code_m)
        return self._code_m

    def _make_grid(self, code, obj=None, n_obj: int = 1) -> fronts.Grid:
        """The kernels' view of the map with the stop-cell code ``code`` (H+2, W+2), refreshed in place."""
        sh = self.shared
        return fronts.grid(code.ravel(), sh.dyn, sh.prior_static, sh.shape, sh.geom[:2], sh.geom[2],
                           self.max_range, obj, n_obj)

    def _candidate_grid(self) -> fronts.Grid:
        """The grid whose stop cells are the candidates of the marginal weights (static obstacles and every
        dynamic cell), with the object ids of :meth:`SharedBelief.object_ids` when the weight reads them
        (built once)."""
        if self._grid_m is None:
            obj, n_obj = None, 1
            if self.weight_kernel.objects:
                obj, n_obj = self.shared.object_ids(self.rbpf.object_size)
            self._grid_m = self._make_grid(self._code_marginal(), obj, n_obj)
        return self._grid_m

    def _step(self, laser_poses, ranges, weigh: bool, update: bool, sel=None) -> np.ndarray:
        """Weigh and/or update the local maps of the particles ``sel`` (default: all); returns the scan
        log-likelihoods (zero where not weighed; max-range readings left out of them under
        ``max_range_policy="skip"``).  The live-entry counts of the updated particles land in
        ``self._counts`` (:meth:`_record_counts` takes them into the statistics).

        With a weight that traces the candidate code the map update traces it too: its stop cells (every
        dynamic cell) include those occupied for some particle, and :func:`~dyngrid.rbpf.kernels.rbpf_step`
        decides every stop cell by the particle's own belief, so the maps are the same as on the stop-cell
        code, which then need not be rebuilt after every update."""
        r = np.minimum(np.ascontiguousarray(ranges, dtype=np.float64), self.max_range)
        out = np.zeros(laser_poses.shape[0])
        if sel is None:
            sel = self._all
        grid = self._candidate_grid() if self.weight_kernel.candidates else self._grid
        K.rbpf_step(grid, self._belief(), self._maps(), self._scan(laser_poses, r), self.params, bool(weigh),
                    bool(update), np.ascontiguousarray(sel, dtype=np.int64), out, self._counts)
        return out

    def _record_counts(self, counts: np.ndarray) -> None:
        """Local-map statistics of the particle set after an update (and its resampling)."""
        self.cells_mean_history.append(float(counts.mean()))
        self.cells_max = max(self.cells_max, int(counts.max()))
        self.live_bytes_max = max(self.live_bytes_max, int(counts.sum()) * 8)

    def _weighed_beams(self, ranges, skip: bool = True):
        """The readings the weight uses, clipped to max range, and their beams' (cos, sin): those of
        ``weight_beams`` (60 by default), topped up with returned readings (``weight_beam_pick``), and with
        ``max_range_policy="skip"`` (and ``skip``) of these the ones that returned.  The kernels floor the
        no-return readings themselves (``"floor"``, :attr:`dyngrid.rbpf.fronts.Params.nr_eps`)."""
        r = np.minimum(np.ascontiguousarray(ranges, dtype=np.float64), self.max_range)
        c, s = self.cos_a, self.sin_a
        if self.weight_sel is not None:
            sel = self.weight_sel
            if self.rbpf.weight_beam_pick == "top-up":
                sel = _topped_up(r < self.max_range, sel)
            r, c, s = r[sel], c[sel], s[sel]
        if skip and self.rbpf.max_range_policy == "skip":
            keep = r < self.max_range
            if not keep.all():
                r, c, s = r[keep], c[keep], s[keep]
        return np.ascontiguousarray(r), np.ascontiguousarray(c), np.ascontiguousarray(s)

    def _weigh(self, laser_poses, ranges, angles, weights):
        """Scan log-likelihood of every particle under its predicted map (no map update), by the kernel of
        :data:`~dyngrid.rbpf.kernels.WEIGHT_KERNELS` the configuration names."""
        wk = self.weight_kernel
        out = np.empty(laser_poses.shape[0])
        if wk.fused:  # the kernel leaves the no-return readings out itself when asked
            scan = self._scan(laser_poses, *self._weighed_beams(ranges, skip=False))
        else:
            scan = self._scan(laser_poses, *self._weighed_beams(ranges))
        self.weighs += 1
        self.weighed_beams += scan.ranges_m.size
        wk.weigh(self._candidate_grid() if wk.candidates else self._grid, self._belief(), self._maps(), scan,
                 self.params, out)
        return out

    def expected_ranges(self, laser_poses=None) -> np.ndarray:
        """Expected ranges (N, B) [m] of every particle's beams under its predicted map."""
        lp = self.laser_poses() if laser_poses is None else laser_poses
        if not self._code_current:
            self._refresh(code=True)
        out = np.empty((lp.shape[0], self.angles.size))
        no_reading = np.full(self.angles.size, self.max_range)
        K.expected_ranges(self._grid, self._belief(), self._maps(), self._scan(lp, no_reading), self.params, out)
        return out

    def particle_belief(self, i: int) -> np.ndarray:
        """Predicted P(occupied) of every dynamic cell for particle ``i`` now (D,)."""
        from dyngrid.rbpf.localmap import PQ_SCALE

        sh = self.shared
        vals = self._shared_now.copy()
        keys, pq, tq = self.maps.keys[i], self.maps.pq[i], self.maps.tq[i]
        live = keys >= 0
        k = keys[live]
        p = pq[live] / PQ_SCALE
        dt = self.now - self.times[tq[live]]
        vals[k] = sh.pi[k] + (p - sh.pi[k]) * np.exp(-sh.rate[k] * dt)
        return vals

    # ------------------------------------------------------------------ resampling
    def resample_if_needed(self, pending=None) -> tuple[bool, float]:
        """Low-variance resampling when ``N_eff < ratio·N``; local maps are copied with their particles.

        ``pending = (laser_poses, ranges)``: this scan's map update has not been done yet — it is done here,
        before the copies, for the particles that survive resampling only (for all when no resampling
        happens).  A particle's update depends only on its pose, its local map and the scan, so the result
        is the same as updating all particles first.
        """
        from dyngrid.pf.resample import neff, resample_indexes

        ne = neff(self.weights)
        if self.config.resample_ratio >= 1.0 or ne < self.config.resample_ratio * self.weights.size:
            idx = resample_indexes(self.weights, self.rng, self.config.resampler)
            parents = np.unique(idx)
            if pending is not None:
                self._step(pending[0], pending[1], False, True, parents)
            self._lazy_update = parents.size <= self.weights.size // 2
            self._counts = self._counts[idx]  # the live-entry counts go with their maps
            self.particles[:] = self.particles[idx]
            self.maps.resample(idx)
            self.weights[:] = 1.0 / self.weights.size
            self.resamples += 1
            hit = self._inject()  # augmented MCL: a new particle starts from the shared belief
            if hit.size:
                self.maps.keys[hit] = EMPTY
            return True, ne
        if pending is not None:
            self._step(pending[0], pending[1], False, True)
        self._lazy_update = False
        return False, ne

    # ------------------------------------------------------------------ the update
    def integrate(self, ranges) -> None:
        """HMM correction of every particle's local map with the scan, from its own pose (no weighting)."""
        self._step(self.laser_poses(), ranges, False, True)
        self._record_counts(self._counts)
        self._refresh()

    def _concentrated(self) -> bool:
        c = self.cov
        return bool(np.all(np.isfinite(c)) and np.linalg.det(c[:2, :2]) < 0.5 and c[2, 2] < 0.3)

    def _set_time(self, t: float) -> None:
        self.now = float(t)
        self.times[self.step & 0xFFFF] = self.now
        self._shared_now = self.shared.shared_at(self.now)

    def update(self, odom, ranges, t: float | None = None) -> UpdateInfo:
        """One scan at time ``t`` [s] with its odometry pose (filter update when the robot moved enough)."""
        odom = np.asarray(odom, dtype=np.float64).reshape(3)
        if not self.moved_enough(odom):
            return UpdateInfo(False)
        if t is None:
            raise OptionError("RBPF-HMM needs the scan time: update(odom, ranges, t)")
        self._set_time(t)
        if self._odom_last is not None:
            self.predict(self._odom_last, odom)
        self._odom_last = odom.copy()
        lp = self.laser_poses()
        upd = self.rbpf.map_update == "always" or self._concentrated()
        # the map update: in the weighing traversal (one pass per beam), or — when the last resampling kept at
        # most half of the particles, so this one likely will too — after resampling, for the survivors only
        # (a 10,000-particle set often collapses onto a handful of parents); the same maps either way
        lazy = upd and self._lazy_update
        self.lazy_updates += int(lazy)
        if self.weight_kernel.fused and self.weight_sel is None:
            loglik = self._step(lp, ranges, True, upd and not lazy)  # weight from the map before this scan
            self.weighs += 1
            self.weighed_beams += self.angles.size
        else:
            loglik = self._weigh(lp, ranges, self.angles, self.weights)
            if upd and not lazy:
                self._step(lp, ranges, False, True)
        # tempering, map prior, normalisation and the recovery averages exactly as MCL (MCL._incorporate)
        lm = self._incorporate(loglik)
        resampled, ne = self.resample_if_needed((lp, ranges) if lazy else None)
        if upd:
            self._record_counts(self._counts)
        self._refresh()
        self._estimate()
        self.updates += 1
        self.step += 1
        if self.rbpf.map_every > 0 and self.updates % self.rbpf.map_every == 0:
            self._fold_memory()
        return UpdateInfo(True, resampled, ne, float(lm))

    # ------------------------------------------------------------------ outputs
    def local_map_stats(self) -> dict:
        """Local-map sizes of the particle set as each update left it (after its resampling): mean and
        maximum entries per particle, bytes allocated, and the peak of the live entries' bytes."""
        h = self.cells_mean_history
        return {
            "local_map_cells_mean": float(np.mean(h)) if h else 0.0,
            "local_map_cells_max": int(self.cells_max),
            "local_map_bytes_max": int(self.maps.nbytes),
            "local_map_live_bytes_max": int(self.live_bytes_max),
            "local_map_capacity": int(self.maps.capacity),
            "dynamic_cells": int(self.shared.num_dynamic),
        }

    def _mean_belief(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Weighted mean belief now of every dynamic cell (D,) and which cells some particle holds."""
        sh = self.shared
        acc = np.empty(sh.num_dynamic)
        held = np.empty(sh.num_dynamic, dtype=np.bool_)
        K.mean_belief(self._maps(), self._belief(), np.ascontiguousarray(w, dtype=np.float64), acc, held)
        return acc, held

    def _fold_memory(self) -> None:
        acc, held = self._mean_belief(self.weights / self.weights.sum())
        self.memory[held] = acc[held]
        self.memory_t[held] = self.now

    def current_map(self, which: str = "mean") -> GridMap:
        """The up-to-date map (the paper's second advantage).

        ``"mean"``: the weighted mean belief over particles, with the map memory (cells seen earlier in the
        run, moved forward in time) where no particle holds the cell any more; ``"best"``: the particle with
        the largest weight.  Static cells come from the prior, unseen dynamic cells from the shared belief.
        """
        sh = self.shared
        prob = np.asarray(sh.geom_map.prob, dtype=np.float64).copy()
        flat = prob.ravel()
        if which == "best":
            w = np.zeros(self.weights.size)
            w[int(np.argmax(self.weights))] = 1.0
            acc, _ = self._mean_belief(w)
        elif which == "mean":
            acc, held = self._mean_belief(self.weights / self.weights.sum())
            mem = np.isfinite(self.memory) & ~held
            lam = np.exp(-sh.rate[mem] * (self.now - self.memory_t[mem]))
            acc[mem] = sh.pi[mem] + (self.memory[mem] - sh.pi[mem]) * lam
        else:
            raise OptionError(f"which must be best or mean, got {which!r}")
        flat[sh.cell_index] = acc
        return sh.geom_map.with_prob(flat.reshape(sh.shape).astype(np.float32))
