"""The relative-pose error metric of Kümmerle et al. (2009).

For reference relations δ*_ij (pose j in the frame of pose i) and an estimated trajectory x, the error of
relation ij is ``e_ij = δ*_ij ⊖ δ_ij`` with ``δ_ij = x_i ⊖ x_j`` (Kümmerle et al. 2009, Eq. 2, with ⊖ as in
:mod:`dyngrid.geometry`).  The metric reports, over the N matched relations, the mean ± standard deviation of

* the absolute translational error ``‖trans(e_ij)‖`` [m] and its square [m²],
* the absolute rotational error ``|rot(e_ij)|`` [deg] and its square [deg²].

References
----------
R. Kümmerle, B. Steder, C. Dornhege, M. Ruhnke, G. Grisetti, C. Stachniss, A. Kleiner, "On measuring the
accuracy of SLAM algorithms", Autonomous Robots 27(4), 2009.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from dyngrid.errors import InputError
from dyngrid.geometry import ominus
from dyngrid.io.relations import Relations, seconds_to_us


@dataclass(frozen=True)
class RelationError:
    """Result of :func:`relation_error` (all statistics over matched relations)."""

    n_relations: int
    n_matched: int
    trans_mean: float       # [m]
    trans_std: float        # [m]
    trans_sq_mean: float    # [m^2]
    trans_sq_std: float     # [m^2]
    rot_mean: float         # [deg]
    rot_std: float          # [deg]
    rot_sq_mean: float      # [deg^2]
    rot_sq_std: float       # [deg^2]
    trans_max: float        # [m]
    rot_max: float          # [deg]

    def as_dict(self) -> dict:
        return asdict(self)

    def summary(self) -> str:
        return (f"relations {self.n_matched}/{self.n_relations} matched | trans {self.trans_mean:.4f} ± "
                f"{self.trans_std:.4f} m (sq {self.trans_sq_mean:.5f} ± {self.trans_sq_std:.5f} m²) | rot "
                f"{self.rot_mean:.3f} ± {self.rot_std:.3f} deg (sq {self.rot_sq_mean:.3f} ± "
                f"{self.rot_sq_std:.3f} deg²)")


def match_stamps(query_us: np.ndarray, stamps_us: np.ndarray, tol_us: int) -> np.ndarray:
    """Index into ``stamps_us`` of the nearest stamp to each query, or −1 if farther than ``tol_us``."""
    order = np.argsort(stamps_us, kind="stable")
    s = stamps_us[order]
    pos = np.searchsorted(s, query_us)
    lo = np.clip(pos - 1, 0, len(s) - 1)
    hi = np.clip(pos, 0, len(s) - 1)
    dlo = np.abs(query_us - s[lo])
    dhi = np.abs(s[hi] - query_us)
    pick = np.where(dhi < dlo, hi, lo)
    dist = np.minimum(dlo, dhi)
    out = order[pick].astype(np.int64)
    out[dist > tol_us] = -1
    return out


def relation_errors(timestamps, poses, relations: Relations, tol: float = 1e-3):
    """Per-relation errors ``e_ij`` ``(N, 3)`` and the mask of matched relations ``(M,)``.

    Parameters
    ----------
    timestamps : (T,) float64
        Trajectory timestamps [s] (the scans' ``ipc_timestamp``).
    poses : (T, 3) float64
        Estimated robot poses ``(x, y, theta)``.
    relations : Relations
    tol : float
        A relation stamp matches the nearest trajectory stamp within ``tol`` [s] (default 1 ms; the stamps
        are meant to be identical, the tolerance absorbs float printing).
    """
    poses = np.asarray(poses, dtype=np.float64)
    ts = seconds_to_us(timestamps)
    tol_us = int(round(tol * 1e6))
    i = match_stamps(relations.t1_us, ts, tol_us)
    j = match_stamps(relations.t2_us, ts, tol_us)
    ok = (i >= 0) & (j >= 0)
    est = ominus(poses[i[ok]], poses[j[ok]])
    err = ominus(est, relations.delta[ok])  # δ_ij^{-1} ⊕ δ*_ij: same norms as δ*_ij ⊖ δ_ij
    return err, ok


def relation_error(timestamps, poses, relations: Relations, tol: float = 1e-3,
                   min_fraction: float = 0.0) -> RelationError:
    """Kümmerle et al.'s metric: mean ± std of absolute and squared translational/rotational errors.

    Raises
    ------
    InputError
        When fewer than ``min_fraction`` of the relations (or none at all) find both stamps in the trajectory.
    """
    err, ok = relation_errors(timestamps, poses, relations, tol)
    n = int(ok.sum())
    if n == 0 or n < min_fraction * len(relations):
        raise InputError(f"only {n} of {len(relations)} relations have both timestamps in the trajectory "
                         f"(within {tol} s)", relations.source, field="t1/t2")
    t = np.hypot(err[:, 0], err[:, 1])
    r = np.degrees(np.abs(err[:, 2]))
    return RelationError(
        n_relations=len(relations), n_matched=n,
        trans_mean=float(t.mean()), trans_std=float(t.std()),
        trans_sq_mean=float((t ** 2).mean()), trans_sq_std=float((t ** 2).std()),
        rot_mean=float(r.mean()), rot_std=float(r.std()),
        rot_sq_mean=float((r ** 2).mean()), rot_sq_std=float((r ** 2).std()),
        trans_max=float(t.max()), rot_max=float(r.max()))
