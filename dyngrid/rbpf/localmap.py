"""Per-particle local maps of the RBPF-HMM: small open-addressing hash tables in flat arrays.

Every particle stores only the *dynamic* cells whose belief it changed within the mixing-time horizon; all
other cells read the shared belief (the prior moved forward in time), identical for all particles
(Tipaldi et al. 2013, Sec. 4 and 6.2: "an average size of the local map of about 250 cells").

Layout (no Python object per cell, no per-particle grid): for ``N`` particles and capacity ``C`` (a power of
two) three arrays

* ``keys``  int32  (N, C): dynamic-cell id, ``EMPTY`` (−1) or ``TOMB`` (−2, a deleted slot);
* ``pq``    uint16 (N, C): the cell's belief P(occupied) at its last update, quantised to 1/65535;
* ``tq``    uint16 (N, C): the filter step of that update, modulo 65536 (``times[tq]`` holds its time [s]).

8 bytes per slot: 10,000 particles × 256 slots = 20.5 MB, 500 × 256 = 1 MB.  Resampling copies rows
(``keys[idx]``), one memcpy per array.  Linear probing with a multiplicative (Fibonacci) hash.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from dyngrid.config import NJIT, NJIT_PARALLEL

EMPTY = -1
TOMB = -2
PQ_SCALE = 65535.0
BYTES_PER_SLOT = 4 + 2 + 2


@njit(**NJIT)
def _hash(k, mask):
    """Multiplicative (Fibonacci) hash of a cell id with an xor-shift, so neighbouring cells spread out."""
    h = (np.int64(k) * 2654435761) & 0xFFFFFFFF
    h ^= h >> 15
    return h & mask


@njit(**NJIT)
def lm_slot(keys, i, k):
    """Slot of cell ``k`` in row ``i`` of ``keys``, or −1 when absent."""
    C = keys.shape[1]
    mask = C - 1
    h = _hash(k, mask)
    for _ in range(C):
        kk = keys[i, h]
        if kk == k:
            return h
        if kk == EMPTY:
            return -1
        h = (h + 1) & mask
    return -1


@njit(**NJIT)
def lm_put(keys, pq, tq, i, k, p, step):
    """Insert or overwrite cell ``k`` of particle ``i`` with belief ``p`` at filter step ``step``.

    Returns the slot, or −1 when the row is full (the caller rebuilds it first, see :func:`lm_compact`).
    """
    C = keys.shape[1]
    mask = C - 1
    h = _hash(k, mask)
    first_tomb = -1
    for _ in range(C):
        kk = keys[i, h]
        if kk == k:
            break
        if kk == EMPTY:
            if first_tomb >= 0:
                h = first_tomb
            break
        if kk == TOMB and first_tomb < 0:
            first_tomb = h
        h = (h + 1) & mask
    else:
        if first_tomb < 0:
            return -1
        h = first_tomb
    keys[i, h] = k
    q = p * PQ_SCALE + 0.5
    pq[i, h] = np.uint16(0 if q < 0.0 else (65535 if q > 65535.0 else q))
    tq[i, h] = np.uint16(step & 0xFFFF)
    return h


@njit(**NJIT)
def lm_delete(keys, i, k):
    s = lm_slot(keys, i, k)
    if s >= 0:
        keys[i, s] = TOMB


@njit(**NJIT)
def lm_compact(keys, pq, tq, i, now_step, times, horizon, keep_max, scratch):
    """Rebuild row ``i``: drop entries older than their cell's horizon, keep at most ``keep_max`` newest.

    ``horizon[k]`` [s] is the mixing time of cell ``k``: after it, the stored deviation from the shared
    belief has decayed below the tolerance ε (``|λ|^k ≤ ε``), so the entry carries no information;
    ``times[s]`` [s] is the time of filter step ``s`` (modulo 65536).  ``scratch``: three row buffers
    (int32, uint16, uint16) of the row's length.  Returns the number of live entries kept.
    """
    scratch_k, scratch_p, scratch_t = scratch
    C = keys.shape[1]
    now_t = times[now_step & 0xFFFF]
    n = 0
    for s in range(C):
        k = keys[i, s]
        if k >= 0:
            age = now_t - times[tq[i, s]]
            if age <= horizon[k]:
                scratch_k[n] = k
                scratch_p[n] = pq[i, s]
                scratch_t[n] = tq[i, s]
                n += 1
        keys[i, s] = EMPTY
    if n > keep_max:
        # keep the newest: sort by age (filter steps ago, modulo 65536)
        ages = np.empty(n, np.int64)
        for j in range(n):
            ages[j] = (now_step - np.int64(scratch_t[j])) & 0xFFFF
        order = np.argsort(ages, kind="mergesort")
        kept = 0
        for j in order[:keep_max]:
            _put_raw(keys, pq, tq, i, scratch_k[j], scratch_p[j], scratch_t[j])
            kept += 1
        return kept
    for j in range(n):
        _put_raw(keys, pq, tq, i, scratch_k[j], scratch_p[j], scratch_t[j])
    return n


@njit(**NJIT)
def _put_raw(keys, pq, tq, i, k, pqv, tqv):
    C = keys.shape[1]
    mask = C - 1
    h = _hash(k, mask)
    while keys[i, h] != EMPTY:
        h = (h + 1) & mask
    keys[i, h] = k
    pq[i, h] = pqv
    tq[i, h] = tqv


@njit(**NJIT_PARALLEL)
def lm_count(keys, out):
    """Live entries per particle into ``out`` (N,)."""
    for i in prange(keys.shape[0]):
        n = 0
        for s in range(keys.shape[1]):
            if keys[i, s] >= 0:
                n += 1
        out[i] = n


class LocalMaps:
    """The local maps of all particles (see module docstring).

    Parameters
    ----------
    num_particles : int
    capacity : int
        Slots per particle, rounded up to a power of two (default 256).  A row is compacted (expired entries
        dropped, then the oldest) when it is more than 3/4 full.
    """

    def __init__(self, num_particles: int, capacity: int = 256):
        if num_particles < 1:
            raise ValueError("need at least one particle")
        c = 1
        while c < max(int(capacity), 8):
            c *= 2
        self.capacity = c
        self.keys = np.full((num_particles, c), EMPTY, dtype=np.int32)
        self.pq = np.zeros((num_particles, c), dtype=np.uint16)
        self.tq = np.zeros((num_particles, c), dtype=np.uint16)

    @property
    def num_particles(self) -> int:
        return self.keys.shape[0]

    @property
    def nbytes(self) -> int:
        """Bytes allocated for all particles' local maps."""
        return self.keys.nbytes + self.pq.nbytes + self.tq.nbytes

    def counts(self) -> np.ndarray:
        out = np.empty(self.num_particles, np.int64)
        lm_count(self.keys, out)
        return out

    def resample(self, idx: np.ndarray):
        """Rows of the resampled particles (copies, so children diverge independently)."""
        idx = np.asarray(idx, dtype=np.int64)
        self.keys = self.keys[idx]
        self.pq = self.pq[idx]
        self.tq = self.tq[idx]

    def lookup(self, i: int, k: int):
        """``(p, step)`` stored for cell ``k`` of particle ``i``, or ``None`` (for tests and inspection)."""
        s = lm_slot(self.keys, int(i), int(k))
        if s < 0:
            return None
        return float(self.pq[i, s]) / PQ_SCALE, int(self.tq[i, s])
