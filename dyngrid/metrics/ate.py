"""Absolute trajectory error (ATE) after a rigid SE(2) alignment.

The estimate is aligned to the reference by the least-squares rotation and translation of Umeyama (1991)
(Horn's closed form without scale; Sturm et al. 2012 use it for the TUM benchmark's ATE), then the
translational error per matched pose is reported (RMSE, mean, median, std, max) with the rotational error.

References
----------
S. Umeyama, "Least-squares estimation of transformation parameters between two point patterns", IEEE PAMI
13(4), 1991.  J. Sturm et al., "A benchmark for the evaluation of RGB-D SLAM systems", IROS 2012.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from dyngrid.errors import InputError
from dyngrid.geometry import oplus, wrap_angle
from dyngrid.io.relations import seconds_to_us
from dyngrid.metrics.relations import match_stamps


def umeyama_se2(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Rigid transform ``T = (tx, ty, phi)`` minimising ``Σ ‖dst_k − T(src_k)‖²`` (Umeyama 1991, no scale).

    Parameters
    ----------
    src, dst : (K, 2) float64
        Corresponding points [m], K ≥ 1 (K = 1 gives a pure translation).
    """
    src = np.asarray(src, dtype=np.float64)
    dst = np.asarray(dst, dtype=np.float64)
    ms, md = src.mean(axis=0), dst.mean(axis=0)
    a, b = src - ms, dst - md
    # 2-D cross-covariance; the optimal rotation angle is atan2 of its antisymmetric / symmetric parts.
    sxx = np.sum(a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1])
    sxy = np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
    phi = np.arctan2(sxy, sxx) if (abs(sxx) + abs(sxy)) > 0 else 0.0
    c, s = np.cos(phi), np.sin(phi)
    t = md - np.array([c * ms[0] - s * ms[1], s * ms[0] + c * ms[1]])
    return np.array([t[0], t[1], phi])


@dataclass(frozen=True)
class ATEResult:
    n_matched: int
    rmse: float          # [m]
    mean: float          # [m]
    median: float        # [m]
    std: float           # [m]
    max: float           # [m]
    rot_rmse: float      # [deg]
    rot_mean: float      # [deg]
    alignment: tuple     # (tx [m], ty [m], phi [rad]) applied to the estimate

    def as_dict(self) -> dict:
        d = asdict(self)
        d["alignment"] = list(self.alignment)
        return d

    def summary(self) -> str:
        return (f"ATE {self.n_matched} poses | rmse {self.rmse:.4f} m, mean {self.mean:.4f}, median "
                f"{self.median:.4f}, std {self.std:.4f}, max {self.max:.4f} m | rot rmse "
                f"{self.rot_rmse:.3f} deg")


def ate(est_t, est_poses, ref_t, ref_poses, tol: float = 0.005, align: bool = True) -> ATEResult:
    """ATE of ``est`` against ``ref``; poses are matched by nearest timestamp within ``tol`` [s]."""
    est_poses = np.asarray(est_poses, dtype=np.float64)
    ref_poses = np.asarray(ref_poses, dtype=np.float64)
    idx = match_stamps(seconds_to_us(ref_t), seconds_to_us(est_t), int(round(tol * 1e6)))
    ok = idx >= 0
    if not ok.any():
        raise InputError(f"no reference pose has an estimated pose within {tol} s", field="timestamp")
    e = est_poses[idx[ok]]
    r = ref_poses[ok]
    T = umeyama_se2(e[:, :2], r[:, :2]) if align else np.zeros(3)
    ea = oplus(T[None, :], e)
    d = np.hypot(ea[:, 0] - r[:, 0], ea[:, 1] - r[:, 1])
    dr = np.degrees(np.abs(wrap_angle(ea[:, 2] - r[:, 2])))
    return ATEResult(n_matched=int(ok.sum()), rmse=float(np.sqrt(np.mean(d ** 2))), mean=float(d.mean()),
                     median=float(np.median(d)), std=float(d.std()), max=float(d.max()),
                     rot_rmse=float(np.sqrt(np.mean(dr ** 2))), rot_mean=float(dr.mean()),
                     alignment=tuple(float(v) for v in T))
