"""One place for the numba policy (after stumpy's ``config.py``).

Every kernel in dyngrid is decorated with ``@njit(**NJIT)`` or ``@njit(**NJIT_PARALLEL)``. Kernels are
cached on disk (``cache=True``), so only the first call on a machine pays the compile.  The cache lives in
``~/.cache/dyngrid/numba/<key>`` (``$XDG_CACHE_HOME`` honoured, ``$NUMBA_CACHE_DIR`` overrides), the key naming
the size and mtime of every dyngrid source: numba invalidates a cached kernel only when *its own* file
changes, so a kernel inlining another module's kernel would otherwise keep the stale copy
(:func:`dyngrid._numba_cache_dir`).  ``fastmath`` stays
off: the tests compare kernels with plain-numpy oracles at tight tolerances, and the inner loops are
memory-bound anyway.

Environment:
    DYNGRID_THREADS   number of numba threads for the parallel kernels (default: all cores).

The sensor kernels choose their thread count per call (:func:`threads_for`): calls below
:data:`PARALLEL_MIN_WORK` run on one thread, and above it each size class of calls is timed on one thread and
on all of them, and runs on the faster.  Both are needed: on a quiet 2-core machine 500 particles × 60 beams
take 1.0 ms per call on two threads and 1.6 ms on one, while on a loaded one (a robot's computer runs more than
the localizer) a parallel region waits for a thread the scheduler has not run yet and the same call took 16 ms
on two threads.  The kernels' results do not depend on the thread count.
"""

from __future__ import annotations

import os
import time

NJIT = dict(cache=True, nogil=True, fastmath=False)
NJIT_PARALLEL = dict(cache=True, nogil=True, fastmath=False, parallel=True)

#: RBPF-HMM scan likelihoods (:class:`dyngrid.rbpf.filter.RBPFConfig` ``weight``); here so the CLI and the
#: experiment protocol name them without importing numba.
RBPF_WEIGHTS = ("bz", "exact", "marginal", "objects", "joint")
#: Where RBPF-HMM's static obstacles come from (``RBPFConfig.static_source``).
RBPF_STATIC_SOURCES = ("map", "learned", "place")
#: What a beam model does with max-range readings (no return): compare them with the expected range, or skip
#: them (``BeamModelConfig``, ``LikelihoodFieldConfig``, ``RBPFConfig`` ``max_range_policy``).
MAX_RANGE_POLICIES = ("compare", "skip")
#: RBPF-HMM's (``RBPFConfig.max_range_policy``): those, and ``floor``: compared, each scoring at least
#: ``RBPFConfig.max_range_floor`` (the laser's chance of returning nothing where it should have hit).
RBPF_MAX_RANGE_POLICIES = ("compare", "skip", "floor")
#: RBPF-HMM's no-return policy by mode when none is given (``dyngrid localize`` and ``dyngrid experiment``):
#: near the truth (tracking) a no-return reading through an obstacle the start belief or the map holds but the
#: place has not (a car that left) must not outweigh the readings that returned, so its score is floored; with
#: the particles everywhere (global) it is the evidence against the poses that face a wall, and is compared
#: (docs/experiments.md, "No-return readings").
RBPF_MAX_RANGE_DEFAULTS = {"tracking": "floor", "global": "compare"}
#: RBPF-HMM's beams in the weight by mode when none is given (``RBPFConfig.weight_beams``; ``dyngrid localize``
#: and ``dyngrid experiment``): near the truth (tracking) 60, AMCL's ``max_beams`` and the map update's, as
#: accurate as 180 at a third of the cost; with the particles everywhere (global) 90, since a set that must
#: pick one of many far-apart places needs the evidence of more beams per update (docs/experiments.md, "Beams
#: in the weight").
RBPF_WEIGHT_BEAMS_DEFAULTS = {"tracking": 60, "global": 90}
#: How RBPF-HMM picks the weight's beams (``RBPFConfig.weight_beam_pick``) by mode when none is given:
#: ``"even"``, evenly spread over the scan; ``"top-up"``, those and as many other returned readings as make
#: ``weight_beams`` returned ones.  In tracking the evenly spread beams of a scan that returns little (an empty
#: lot at 7 am) hold a third as many returned readings, and the pose lives in these; global localization keeps
#: its 90 evenly spread beams (its cost at 10,000 particles; docs/experiments.md, "Beams in the weight").
RBPF_WEIGHT_BEAM_PICK_DEFAULTS = {"tracking": "top-up", "global": "even"}
#: The values of ``RBPFConfig.weight_beam_pick``.
RBPF_WEIGHT_BEAM_PICKS = ("even", "top-up")

#: Absolute tolerance used by tests comparing float64 kernels with their oracles.
TEST_ATOL = 1e-9


#: work items (e.g. particles × beams) below which a parallel kernel runs on one thread
PARALLEL_MIN_WORK = 5_000
#: calls of a size class between two timed trials of the setting not in use
RETRY_EVERY = 50


class _ThreadChoice:
    """One size class's choice between one thread and all of them: the mean seconds per work item of the
    last trial of each (``None`` until tried); the untried setting is tried first, then the one not in use
    every :data:`RETRY_EVERY` calls, so a machine that becomes busy or quiet is followed."""

    __slots__ = ("per_item", "calls")

    def __init__(self):
        self.per_item = {1: None, 0: None}  # 1: one thread, 0: all threads
        self.calls = 0

    def pick(self) -> int:
        self.calls += 1
        for k in (0, 1):
            if self.per_item[k] is None:
                return k
        best = 1 if self.per_item[1] <= self.per_item[0] else 0
        return 1 - best if self.calls % RETRY_EVERY == 0 else best


_CHOICES: dict = {}


class threads_for:
    """Context manager: the numba thread count for a call of ``work`` items — one below
    :data:`PARALLEL_MIN_WORK`; above it, one or all as the timing of earlier calls of the same size class
    (work within a factor of two) says is faster (module docstring) — restored on exit.  ``clock``: the
    timer (seconds), for tests."""

    def __init__(self, work: int, clock=None):
        self.work = max(int(work), 1)
        self.prev = None
        self.choice = None
        self.setting = None
        self.clock = clock

    def __enter__(self):
        import numba

        if self.work >= PARALLEL_MIN_WORK:
            self.choice = _CHOICES.setdefault(self.work.bit_length(), _ThreadChoice())
            self.setting = self.choice.pick()
        one = self.choice is None or self.setting == 1
        if one and numba.get_num_threads() != 1:
            self.prev = numba.get_num_threads()
            numba.set_num_threads(1)
        self._t0 = (self.clock or time.perf_counter)()
        return self

    def __exit__(self, *exc):
        if self.choice is not None and exc[0] is None:
            dt = (self.clock or time.perf_counter)() - self._t0
            self.choice.per_item[self.setting] = dt / self.work
        if self.prev is not None:
            import numba

            numba.set_num_threads(self.prev)
        return False


def set_threads(n: int | None = None) -> int:
    """Set the number of numba threads (``None``: ``$DYNGRID_THREADS`` or all cores); return it."""
    import numba

    if n is None:
        env = os.environ.get("DYNGRID_THREADS")
        n = int(env) if env else numba.config.NUMBA_NUM_THREADS
    n = max(1, min(int(n), numba.config.NUMBA_NUM_THREADS))
    numba.set_num_threads(n)
    return n
