"""The dynamic occupancy grid: per-cell entry/exit rates, the belief at the end of the data, and queries.

File format (``.npz``, written with :meth:`DynamicGrid.save`, read with :func:`load_dynamic`), format 1:

=================  ===============  ===========================================================
key                shape / dtype    meaning
=================  ===============  ===========================================================
``format``         () int           format version (1)
``entry_rate``     (H, W) float64   q_e, free → occupied [1/s]
``exit_rate``      (H, W) float64   q_x, occupied → free [1/s]
``occupancy``      (H, W) float64   belief P(occ) at ``last_time`` (end of the learning data)
``stationary``     (H, W) float64   q_e / (q_e + q_x) (the belief itself for frozen cells)
``observations``   (H, W) int64     hit/miss records the cell was learned from (0: prior only)
``resolution``     () float64       cell side [m]
``origin``         (3,) float64     x [m], y [m], yaw [rad] of cell (0, 0)'s lower-left corner
``shape``          (2,) int64       (H, W)
``last_time``      () float64       timestamp [s] at which ``occupancy`` holds
``h_o``, ``h_f``   () float64       observation model P(hit | occ), P(hit | free)
``method``         () str           "em" or "count"
``hit_occupied``   (H, W) float64   optional: per-cell P(hit | occ) when EM learned it
``hit_free``       (H, W) float64   optional: per-cell P(hit | free) when EM learned it
``transitions``    (H, W) float64   optional: state changes the learner found in the cell's data
                                    (``N_01 + N_10``; EM: expected), used by the "changed" rule
``model``          () str           optional: "periodic" when the file holds a FreMEn model too
                                    (absent: "hmm", the rates only)
=================  ===============  ===========================================================

With ``model = "periodic"`` (``dyngrid learn --model periodic``, :mod:`dyngrid.hmm.periodic`) the file also
holds the per-cell components of ``p(t) = clip(p₀ + Σₖ aₖ cos(2π t / T[iₖ] − φₖ), ε, 1 − ε)``:

=======================  ==================  ===================================================
``periodic_p0``          (H, W) float32      p₀
``periodic_amplitude``   (H, W, K) float32   aₖ >= 0 (0: component unused)
``periodic_phase``       (H, W, K) float32   φₖ [rad], relative to t = 0 of the logs' clock
``periodic_index``       (H, W, K) uint8     iₖ: index of the component's period in ``periodic_periods``
``periodic_periods``     (P,) float64        candidate periods T [s]
``periodic_eps``         () float64          ε
``periodic_samples``     (H, W) int32        sessions each cell was learned from
=======================  ==================  ===================================================

Row 0 is the bottom row (smallest y), as :class:`~dyngrid.grid.GridMap`.
"""

from __future__ import annotations

import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dyngrid.errors import InputError, OptionError
from dyngrid.grid.gridmap import GridMap
from dyngrid.grid.traversal import GridGeometry
from dyngrid.hmm import model

FORMAT_VERSION = 1
REQUIRED_KEYS = ("format", "entry_rate", "exit_rate", "occupancy", "stationary", "resolution", "origin",
                 "shape", "last_time", "h_o", "h_f")
GRID_KEYS = ("entry_rate", "exit_rate", "occupancy", "stationary")

#: Default threshold of :meth:`DynamicGrid.dynamic_mask`: one full free→occupied→free cycle per ~28 h.
DEFAULT_FLIP_RATE = 1e-5
#: Default rate threshold of the ``"changed"`` rule: twice the learner's prior rate (one change per day,
#: :class:`dyngrid.hmm.learn.LearnOptions`), so only a transition in the data lifts a rate above it.
DEFAULT_CHANGE_RATE = 2.0 / 86400.0
#: Default count threshold of the ``"changed"`` rule: one state change found in the cell's data.
DEFAULT_MIN_TRANSITIONS = 1.0
DYNAMIC_RULES = ("flip", "changed")
MODELS = ("hmm", "periodic")
PERIODIC_KEYS = ("periodic_p0", "periodic_amplitude", "periodic_phase", "periodic_index", "periodic_periods",
                 "periodic_eps")
#: Most components per cell a file may hold.
MAX_PERIODIC_COMPONENTS = 16


def dynamic_cells(entry_rate, exit_rate, stationary, rule: str = "flip", rate_threshold: float = DEFAULT_FLIP_RATE,
                  change_rate: float = DEFAULT_CHANGE_RATE, min_occupancy: float = 0.01, transitions=None,
                  min_transitions: float = DEFAULT_MIN_TRANSITIONS) -> np.ndarray:
    """Which cells are effectively dynamic (need per-particle state in the RBPF-HMM).

    ``"flip"``: the stationary flip rate ``q_e·q_x/(q_e + q_x)`` exceeds ``rate_threshold`` and the
    stationary occupancy lies in ``[min_occupancy, 1 − min_occupancy]`` — the cell changes back and forth.
    ``"changed"``: the data show the cell changing at least once, in either direction, and its occupancy is
    at least ``min_occupancy``.  A parking spot whose car came at 8 am and stayed the day has a large entry
    rate but an exit rate at its prior: its flip rate is that of a wall (it is ``"flip"``-static, occupied,
    even at 7 am), while ``"changed"`` keeps it dynamic, so a particle can see it empty.

    A change is shown by ``transitions`` (the learner's count of state changes, ``N_01 + N_10``) reaching
    ``min_transitions``, or by the larger rate exceeding ``change_rate``.  The rate alone fails on long
    records: with prior rate ``r`` and ``T`` seconds of data in the state left, one transition gives a rate
    near ``1/T``, above ``change_rate`` = 2r only for ``T`` up to ~half a day, so over several days a car that
    came once and was not seen leaving is a wall by its rate.  Walls and lanes have no transitions and rates
    at or below the prior, and stay static.  ``transitions=None`` (grids written without counts): the rate
    test only.
    """
    qe = np.asarray(entry_rate, dtype=np.float64)
    qx = np.asarray(exit_rate, dtype=np.float64)
    pi = np.asarray(stationary, dtype=np.float64)
    if rule == "flip":
        s = qe + qx
        with np.errstate(invalid="ignore", divide="ignore"):
            flip = np.where(s > 0, qe * qx / np.where(s > 0, s, 1.0), 0.0)
        return (flip > float(rate_threshold)) & (pi >= min_occupancy) & (pi <= 1.0 - min_occupancy)
    if rule == "changed":
        changed = np.maximum(qe, qx) > float(change_rate)
        if transitions is not None:
            changed |= np.asarray(transitions, dtype=np.float64) >= float(min_transitions)
        return changed & (pi >= min_occupancy)
    raise OptionError(f"unknown dynamic-cell rule {rule!r}; valid: {', '.join(DYNAMIC_RULES)}")


@dataclass
class DynamicGrid:
    """A learned dynamic occupancy grid (one continuous-time two-state HMM per cell).

    Attributes
    ----------
    entry_rate, exit_rate : (H, W) float64
        q_e, q_x [1/s].
    occupancy : (H, W) float64
        Belief P(occupied) at ``last_time``.
    resolution : float
        [m]
    origin : tuple
        (x [m], y [m], yaw [rad]).
    last_time : float
        [s]
    h_o, h_f : float
        Observation model.
    observations : (H, W) int64 or None
    method : str
    transitions : (H, W) float64 or None
        State changes the learner found in each cell's data (:class:`~dyngrid.hmm.learn.LearnResult`).
    source : str or None
    """

    entry_rate: np.ndarray
    exit_rate: np.ndarray
    occupancy: np.ndarray
    resolution: float
    origin: tuple
    last_time: float
    h_o: float = model.H_O
    h_f: float = model.H_F
    observations: np.ndarray | None = None
    method: str = "em"
    source: str | None = None
    hit_occupied: np.ndarray | None = None
    hit_free: np.ndarray | None = None
    periodic: object | None = None  # a dyngrid.hmm.periodic.PeriodicModel on the same grid
    transitions: np.ndarray | None = None

    @property
    def model(self) -> str:
        """``"periodic"`` when the grid carries a FreMEn model (:attr:`periodic`), else ``"hmm"``."""
        return "hmm" if self.periodic is None else "periodic"

    def bytes_per_cell(self) -> dict:
        """Memory of the cell model per cell: ``{"hmm": …}`` (entry and exit rate and the belief at the end,
        float64) and, with a periodic model, ``"periodic"`` (p₀ and its components)."""
        n = self.entry_rate.size
        out = {"hmm": (self.entry_rate.nbytes + self.exit_rate.nbytes + self.occupancy.nbytes) / n}
        if self.periodic is not None:
            out["periodic"] = self.periodic.bytes_per_cell
        return out

    def occupancy_at(self, t: float) -> np.ndarray:
        """P(occupied) of every cell at absolute time ``t`` [s] as the cell model has it, ``(H, W)``: the
        periodic model's ``p(t)``, or the homogeneous model's stationary occupancy (the belief it relaxes to;
        :meth:`predict` gives its belief forward from the end of the data)."""
        from dyngrid.hmm.periodic import start_belief

        return start_belief(self, t)

    def __post_init__(self):
        self.entry_rate = np.asarray(self.entry_rate, dtype=np.float64)
        self.exit_rate = np.asarray(self.exit_rate, dtype=np.float64)
        self.occupancy = np.asarray(self.occupancy, dtype=np.float64)
        self.origin = tuple(float(v) for v in self.origin)
        shape = self.entry_rate.shape
        for name in ("exit_rate", "occupancy"):
            if getattr(self, name).shape != shape:
                raise InputError(f"shape {getattr(self, name).shape} differs from entry_rate's {shape}",
                                 self.source, field=name)
        if self.observations is None:
            self.observations = np.zeros(shape, dtype=np.int64)
        for name in ("hit_occupied", "hit_free", "transitions"):
            a = getattr(self, name)
            if a is not None:
                a = np.asarray(a, dtype=np.float64)
                if a.shape != shape:
                    raise InputError(f"shape {a.shape} differs from entry_rate's {shape}", self.source, field=name)
                setattr(self, name, a)
        if self.periodic is not None and tuple(self.periodic.shape) != tuple(shape):
            raise InputError(f"periodic model has shape {self.periodic.shape}, the grid {shape}", self.source,
                             field="periodic_p0")

    # ----------------------------------------------------------------------------------------- geometry
    @property
    def shape(self) -> tuple[int, int]:
        return self.entry_rate.shape

    @property
    def geometry(self) -> GridGeometry:
        h, w = self.shape
        return GridGeometry(w, h, self.resolution, self.origin[0], self.origin[1])

    def gridmap(self, prob) -> GridMap:
        """A :class:`GridMap` with this grid's geometry and the given probabilities."""
        return GridMap(np.asarray(prob, dtype=np.float32), self.resolution, self.origin)

    # ------------------------------------------------------------------------------------------ queries
    @property
    def stationary(self) -> np.ndarray:
        """Stationary occupancy ``q_e / (q_e + q_x)`` per cell; frozen cells (no rates) keep their belief."""
        return model.stationary(self.entry_rate, self.exit_rate, fallback=self.occupancy)

    def predict(self, cells=None, t: float | None = None) -> np.ndarray:
        """Predicted occupancy at time ``t`` [s] (default ``last_time``): ``π + (p − π)·e^{−(q_e+q_x)(t − t_last)}``.

        Parameters
        ----------
        cells : None, flat int array, or ``(ix, iy)`` tuple of arrays
            Which cells (``None``: all, returned as ``(H, W)``).
        t : float
            Must be ``>= last_time``: the learned belief is only known forward in time.  For a session inside
            the learning period (leave-one-out), start from :meth:`stationary_map` instead.
        """
        t = self.last_time if t is None else float(t)
        if t < self.last_time - 1e-9:
            raise ValueError(f"t = {t} lies before the end of the learning data ({self.last_time}); "
                             "use stationary_map() as the prior there")
        dt = max(0.0, t - self.last_time)
        if cells is None:
            return model.predict(self.occupancy, self.entry_rate, self.exit_rate, dt)
        if isinstance(cells, tuple):
            ix, iy = (np.asarray(a, dtype=np.int64) for a in cells)
            flat = iy * self.shape[1] + ix
        else:
            flat = np.asarray(cells, dtype=np.int64)
        return model.predict(self.occupancy.reshape(-1)[flat], self.entry_rate.reshape(-1)[flat],
                             self.exit_rate.reshape(-1)[flat], dt)

    def stationary_map(self) -> GridMap:
        """The stationary occupancy as a :class:`GridMap` (cells never observed: their prior)."""
        return self.gridmap(self.stationary)

    def to_gridmap(self, t: float | None = None) -> GridMap:
        """Predicted occupancy at ``t`` (default ``last_time``) as a :class:`GridMap`."""
        return self.gridmap(self.predict(None, t))

    def flip_rate(self) -> np.ndarray:
        """Stationary rate of state changes per direction, ``q_e·q_x / (q_e + q_x)`` [1/s]
        = 1 / (mean free holding time + mean occupied holding time)."""
        s = self.entry_rate + self.exit_rate
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(s > 0, self.entry_rate * self.exit_rate / np.where(s > 0, s, 1.0), 0.0)

    def dynamic_mask(self, rate_threshold: float = DEFAULT_FLIP_RATE, min_occupancy: float = 0.01,
                     rule: str = "flip", change_rate: float = DEFAULT_CHANGE_RATE,
                     min_transitions: float = DEFAULT_MIN_TRANSITIONS) -> np.ndarray:
        """Cells that are effectively dynamic (:func:`dynamic_cells`; default rule ``"flip"``: flip rate
        (:meth:`flip_rate`) above ``rate_threshold`` [1/s] and stationary occupancy within
        ``[min_occupancy, 1 − min_occupancy]``).

        Under ``"flip"`` both rates must be non-negligible: a wall has a large entry rate (it is never seen
        free, so q_e stays at its prior) but a tiny exit rate, and never changes in practice; a lane cell a
        pedestrian crossed once flips, but is occupied a negligible fraction of the time.  Only these cells
        need per-particle state in the RBPF-HMM.
        """
        return dynamic_cells(self.entry_rate, self.exit_rate, self.stationary, rule, rate_threshold, change_rate,
                             min_occupancy, self.transitions, min_transitions)

    def holding_times(self) -> tuple[np.ndarray, np.ndarray]:
        """Mean holding times [s]: ``(1/q_e, 1/q_x)`` (free, occupied); ``inf`` where a rate is 0."""
        with np.errstate(divide="ignore"):
            return 1.0 / self.entry_rate, 1.0 / self.exit_rate

    def mixing_time(self, eps: float = 0.01) -> np.ndarray:
        """Per-cell mixing time [s] for tolerance ``eps`` (``−ln ε / (q_e + q_x)``)."""
        return model.mixing_time(self.entry_rate, self.exit_rate, eps)

    def mixing_steps(self, dt: float, eps: float = 0.01) -> np.ndarray:
        """Per-cell mixing time in steps of ``dt`` [s]: ``⌈ln ε / ln λ⌉``."""
        return model.mixing_steps(self.entry_rate, self.exit_rate, dt, eps)

    # ---------------------------------------------------------------------------------------------- I/O
    def save(self, path: str | Path) -> None:
        """Write the ``.npz`` file (format in the module docstring)."""
        h, w = self.shape
        extra = {}
        if self.hit_occupied is not None and self.hit_free is not None:
            extra = dict(hit_occupied=self.hit_occupied, hit_free=self.hit_free)
        if self.transitions is not None:
            extra["transitions"] = self.transitions
        if self.periodic is not None:
            pm = self.periodic
            extra.update(model=np.str_("periodic"), periodic_p0=pm.p0, periodic_amplitude=pm.amplitude,
                         periodic_phase=pm.phase, periodic_index=pm.index, periodic_periods=pm.periods,
                         periodic_eps=np.float64(pm.eps), periodic_samples=np.asarray(pm.samples, np.int32))
        from dyngrid.io.outputs import atomic_open

        with atomic_open(path, "wb") as f:
            np.savez_compressed(
                f, format=np.int64(FORMAT_VERSION), entry_rate=self.entry_rate, exit_rate=self.exit_rate,
                occupancy=self.occupancy, stationary=self.stationary, observations=self.observations,
                resolution=np.float64(self.resolution), origin=np.asarray(self.origin, dtype=np.float64),
                shape=np.asarray([h, w], dtype=np.int64), last_time=np.float64(self.last_time),
                h_o=np.float64(self.h_o), h_f=np.float64(self.h_f), method=np.str_(self.method), **extra)

    @classmethod
    def load(cls, path: str | Path) -> "DynamicGrid":
        return load_dynamic(path)


def load_dynamic(path: str | Path) -> DynamicGrid:
    """Read and validate a dynamic grid ``.npz``; any defect raises :class:`InputError` naming file and key."""
    from dyngrid.io.npz import check_member, npz_headers
    from dyngrid.limits import MAX_GRID_CELLS

    path = str(path)
    # every member's shape and dtype from its header, before any array is inflated
    members = npz_headers(path)
    missing = [k for k in REQUIRED_KEYS if k not in members]
    if missing:
        raise InputError(f"missing key(s) {', '.join(missing)} (not a dyngrid dynamic grid?)", path,
                         field=missing[0])
    check_member(members, "format", path, shape=(), kinds="iu")
    for key in ("resolution", "last_time", "h_o", "h_f"):
        check_member(members, key, path, shape=(), kinds="fiu")
    check_member(members, "origin", path, shape=(3,), kinds="fiu")
    check_member(members, "shape", path, shape=(2,), kinds="iu")
    if "method" in members:
        check_member(members, "method", path, shape=(), kinds="U")
    if "model" in members:
        check_member(members, "model", path, shape=(), kinds="U")
    try:
        npz = np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise
    except (zipfile.BadZipFile, EOFError, ValueError, OSError) as err:
        raise InputError(f"not a readable .npz file (truncated or corrupt?): {err}", path) from None
    with npz:
        missing = [k for k in REQUIRED_KEYS if k not in npz.files]
        if missing:
            raise InputError(f"missing key(s) {', '.join(missing)} (not a dyngrid dynamic grid?)", path,
                             field=missing[0])

        def get(key):
            try:
                return npz[key]
            except (zipfile.BadZipFile, EOFError, ValueError, OSError, KeyError, zlib.error) as err:
                raise InputError(f"cannot read this array (truncated or corrupt file?): {err}", path,
                                 field=key) from None

        fmt = int(get("format"))
        if fmt != FORMAT_VERSION:
            raise InputError(f"format version {fmt} is not supported (this dyngrid reads {FORMAT_VERSION})",
                             path, field="format")
        shape = get("shape")
        if shape.shape != (2,) or np.any(shape < 1):
            raise InputError(f"shape must be two positive integers, got {shape.tolist()}", path, field="shape")
        shape = (int(shape[0]), int(shape[1]))
        if shape[0] * shape[1] > MAX_GRID_CELLS:
            raise InputError(f"a grid of {shape[0]} x {shape[1]} cells is more than dyngrid reads "
                             f"({MAX_GRID_CELLS:,} cells, dyngrid.limits.MAX_GRID_CELLS)", path, field="shape")
        optional = tuple(k for k in ("observations", "hit_occupied", "hit_free", "transitions") if k in members)
        for key in GRID_KEYS + optional:
            check_member(members, key, path, shape=shape, kinds="fiu" if key == "observations" else "f")
        arrays = {}
        for key in GRID_KEYS + optional:
            a = get(key)
            if a.shape != shape:
                raise InputError(f"array has shape {a.shape}, the grid is {shape}", path, field=key)
            if key != "observations" and not np.all(np.isfinite(a)):
                raise InputError("array holds NaN or infinite values", path, field=key)
            arrays[key] = a
        for key in ("entry_rate", "exit_rate"):
            if np.any(arrays[key] < 0):
                raise InputError("rates must be >= 0", path, field=key)
        if "transitions" in arrays and np.any(arrays["transitions"] < 0):
            raise InputError("transition counts must be >= 0", path, field="transitions")
        for key in ("occupancy", "stationary", "hit_occupied", "hit_free"):
            if key in arrays and np.any((arrays[key] < 0) | (arrays[key] > 1)):
                raise InputError("probabilities must lie in [0, 1]", path, field=key)
        res = float(get("resolution"))
        if not (np.isfinite(res) and res > 0):
            raise InputError(f"resolution must be positive, got {res}", path, field="resolution")
        origin = get("origin")
        if origin.shape != (3,) or not np.all(np.isfinite(origin)):
            raise InputError("origin must be 3 finite numbers", path, field="origin")
        last_time = float(get("last_time"))
        if not np.isfinite(last_time):
            raise InputError(f"must be a finite time [s], got {last_time}", path, field="last_time")
        h_o, h_f = float(get("h_o")), float(get("h_f"))
        if not (0 < h_f < h_o < 1):
            raise InputError(f"need 0 < h_f < h_o < 1, got {h_o}, {h_f}", path, field="h_o")
        method = str(get("method")) if "method" in npz.files else "em"
        kind = str(get("model")) if "model" in npz.files else "hmm"
        if kind not in MODELS:
            raise InputError(f"unknown cell model {kind!r} (this dyngrid reads {', '.join(MODELS)})", path,
                             field="model")
        periodic = _load_periodic(members, get, shape, path) if kind == "periodic" else None
        return DynamicGrid(arrays["entry_rate"], arrays["exit_rate"], arrays["occupancy"], res, tuple(origin),
                           last_time, h_o, h_f, arrays.get("observations"), method, source=path,
                           hit_occupied=arrays.get("hit_occupied"), hit_free=arrays.get("hit_free"),
                           periodic=periodic, transitions=arrays.get("transitions"))


def _load_periodic(members, get, shape, path):
    """The FreMEn members of a ``model = "periodic"`` file, checked from their headers first."""
    from dyngrid.hmm.periodic import PeriodicModel
    from dyngrid.io.npz import check_member

    missing = [k for k in PERIODIC_KEYS if k not in members]
    if missing:
        raise InputError(f"model 'periodic' needs the key(s) {', '.join(missing)}", path, field=missing[0])
    m = check_member(members, "periodic_amplitude", path, kinds="f")
    if len(m.shape) != 3 or m.shape[:2] != shape or not 0 <= m.shape[2] <= MAX_PERIODIC_COMPONENTS:
        raise InputError(f"expected shape ({shape[0]}, {shape[1]}, K) with 0 <= K <= {MAX_PERIODIC_COMPONENTS}, "
                         f"got {m.shape}", path, field="periodic_amplitude")
    check_member(members, "periodic_p0", path, shape=shape, kinds="f")
    check_member(members, "periodic_phase", path, shape=m.shape, kinds="f")
    check_member(members, "periodic_index", path, shape=m.shape, kinds="iu")
    pm = check_member(members, "periodic_periods", path, kinds="f")
    if len(pm.shape) != 1 or not 1 <= pm.shape[0] <= 255:
        raise InputError(f"expected 1 to 255 periods, got shape {pm.shape}", path, field="periodic_periods")
    check_member(members, "periodic_eps", path, shape=(), kinds="f")
    if "periodic_samples" in members:
        check_member(members, "periodic_samples", path, shape=shape, kinds="iu")
    a = {k: get(k) for k in PERIODIC_KEYS}
    samples = get("periodic_samples") if "periodic_samples" in members else None
    for k in ("periodic_p0", "periodic_amplitude", "periodic_phase", "periodic_periods"):
        if not np.all(np.isfinite(a[k])):
            raise InputError("array holds NaN or infinite values", path, field=k)
    if np.any(a["periodic_amplitude"] < 0):
        raise InputError("amplitudes must be >= 0", path, field="periodic_amplitude")
    if np.any(a["periodic_periods"] <= 0):
        raise InputError("periods must be > 0 s", path, field="periodic_periods")
    idx = a["periodic_index"]
    if np.any(idx < 0) or np.any(idx >= a["periodic_periods"].size):
        raise InputError(f"period indices must lie in 0..{a['periodic_periods'].size - 1}", path,
                         field="periodic_index")
    eps = float(a["periodic_eps"])
    if not 0.0 <= eps < 0.5:
        raise InputError(f"must lie in [0, 0.5), got {eps}", path, field="periodic_eps")
    if samples is not None and np.any(samples < 0):
        raise InputError("sample counts must be >= 0", path, field="periodic_samples")
    return PeriodicModel(a["periodic_p0"], a["periodic_amplitude"], a["periodic_phase"], idx.astype(np.uint8),
                         a["periodic_periods"], eps, None if samples is None else samples.astype(np.int32))


def from_learn_result(result, geometry: GridGeometry, options, origin=None, periodic=None) -> DynamicGrid:
    """Wrap a :class:`~dyngrid.hmm.learn.LearnResult` on ``geometry`` as a :class:`DynamicGrid`
    (``origin``: the static map's full origin, to keep its yaw; ``periodic``: a
    :class:`~dyngrid.hmm.periodic.PeriodicModel` learned from the same observations)."""
    sh = geometry.shape
    if origin is None:
        origin = (geometry.origin_x, geometry.origin_y, 0.0)
    learned_h = options.method == "em" and options.learn_observation and result.hit_occupied is not None
    return DynamicGrid(result.entry_rate.reshape(sh), result.exit_rate.reshape(sh), result.occupancy.reshape(sh),
                       geometry.resolution, tuple(origin), result.last_time,
                       options.h_o, options.h_f, result.observed.reshape(sh), options.method,
                       hit_occupied=result.hit_occupied.reshape(sh) if learned_h else None,
                       hit_free=result.hit_free.reshape(sh) if learned_h else None, periodic=periodic,
                       transitions=None if result.transitions is None else result.transitions.reshape(sh))
