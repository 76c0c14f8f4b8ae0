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


def set_threads(n: int | None = None) -> int:
    """Set the number of numba threads (``None``: ``$DYNGRID_THREADS`` or all cores); return it."""
    import numba

    if n is None:
        env = os.environ.get("DYNGRID_THREADS")
        n = int(env) if env else numba.config.NUMBA_NUM_THREADS
    n = max(1, min(int(n), numba.config.NUMBA_NUM_THREADS))
    numba.set_num_threads(n)
    return n
