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

Small calls run on one thread (:func:`threads_for`): waking a second thread costs more than a few tens of
thousands of rays, and on a busy machine (a robot's computer runs more than the localizer) a parallel region
waits for a thread the scheduler has not run yet — 500 particles × 60 beams took 16 ms per update on two
threads and 1.6 ms on one on this project's loaded 2-core machine.
"""

from __future__ import annotations

import os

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

#: Absolute tolerance used by tests comparing float64 kernels with their oracles.
TEST_ATOL = 1e-9


#: work items (e.g. particles × beams) below which a parallel kernel runs on one thread
PARALLEL_MIN_WORK = 200_000


class threads_for:
    """Context manager: the numba thread count for a call of ``work`` items (1 below
    :data:`PARALLEL_MIN_WORK`, else unchanged), restored on exit."""

    def __init__(self, work: int):
        self.work = int(work)
        self.prev = None

    def __enter__(self):
        if self.work < PARALLEL_MIN_WORK:
            import numba

            self.prev = numba.get_num_threads()
            if self.prev != 1:
                numba.set_num_threads(1)
            else:
                self.prev = None
        return self

    def __exit__(self, *exc):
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
