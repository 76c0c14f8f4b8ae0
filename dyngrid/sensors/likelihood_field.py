"""Likelihood field model of range finders (Probabilistic Robotics, §6.4, Table 6.3).

For each used beam the end point ``x_z = x + z·cos(θ + α)``, ``y_z = y + z·sin(θ + α)`` of the laser pose
``(x, y, θ)`` is looked up in the distance field ``dist`` (centre of the end point's cell to the centre of
the nearest occupied cell [m], :func:`dyngrid.grid.distance.distance_field`, as AMCL) and

    p = z_hit · N(dist; 0, σ_hit²) + z_rand / z_max_range

with the *normalised* Gaussian density of the book (AMCL drops the normalisation).  Distances are clipped at
``max_dist`` [m] (AMCL's ``laser_likelihood_max_dist``) and end points outside the map get ``max_dist``.
Max-range readings: ``"skip"`` (Table 6.3, default) or ``"compare"``, where such a reading has likelihood
``z_max`` (the point mass ``p_max``), a constant that does not change normalised weights.  Beam selection is
that of :class:`dyngrid.sensors.beam.BeamModel`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from numba import njit, prange

from dyngrid.config import NJIT_PARALLEL, threads_for
from dyngrid.errors import OptionError
from dyngrid.grid.raycast import check_poses, ray_direction
from dyngrid.sensors.beam import ScanModel, check_beam_use

_INV_SQRT_2PI = 1.0 / math.sqrt(2.0 * math.pi)


@dataclass(frozen=True)
class LikelihoodFieldConfig:
    """Options of the likelihood field model (textbook names; Nav2 AMCL's defaults).

    Parameters
    ----------
    z_hit, z_rand, z_max : float
        Weights of the Gaussian around obstacles, of random readings, of max-range readings (≥ 0).
    sigma_hit : float
        σ [m] of the Gaussian.
    max_dist : float
        Distances are clipped here [m]; end points outside the map get it.
    max_beams : int or None
        At most this many evenly spaced beams.
    max_range_policy : {"skip", "compare"}
    """

    z_hit: float = 0.5
    z_rand: float = 0.5
    z_max: float = 0.05
    sigma_hit: float = 0.2
    max_dist: float = 2.0
    max_beams: int | None = None
    max_range_policy: str = "skip"

    def __post_init__(self):
        check_beam_use(self.max_range_policy, self.max_beams)
        w = (self.z_hit, self.z_rand, self.z_max)
        if not all(np.isfinite(v) and v >= 0 for v in w) or self.z_hit + self.z_rand <= 0:
            raise OptionError(f"weights z_hit, z_rand, z_max must be >= 0 with z_hit + z_rand > 0, got {w}")
        if not (np.isfinite(self.sigma_hit) and self.sigma_hit > 0):
            raise OptionError(f"sigma_hit must be a positive number of metres, got {self.sigma_hit!r}")
        if not (np.isfinite(self.max_dist) and self.max_dist > 0):
            raise OptionError(f"max_dist must be a positive number of metres, got {self.max_dist!r}")

    def to_dict(self) -> dict:
        return asdict(self)


@njit(**NJIT_PARALLEL)
def likelihood_field_loglik(field, geom, prm, poses, z, cos_a, sin_a, out):
    """``out[i] = Σ_j log(z_hit·N(dist(end_ij); 0, σ²) + z_rand/z_max_range)`` (Table 6.3, in log space).

    Parameters
    ----------
    field : float64 (H, W)
        Distance field [m], clipped at ``max_dist``.
    geom : float64 (4,)
        ``[origin_x, origin_y, resolution, max_range]``.
    prm : float64 (6,)
        ``[z_hit, z_rand, z_max, sigma_hit, max_dist, compare_max (0/1)]``.
    poses : float64 (N, 3)
    z, cos_a, sin_a : float64 (B',)
        Ranges [m] and bearing cosines/sines of the beams used.
    out : float64 (N,)
    """
    n = poses.shape[0]
    nb = z.shape[0]
    H, W = field.shape
    inv = 1.0 / geom[2]
    zr = geom[3]
    z_hit, z_rand, z_max, sigma, max_dist = prm[0], prm[1], prm[2], prm[3], prm[4]
    compare_max = prm[5] != 0.0
    a_hit = z_hit * _INV_SQRT_2PI / sigma
    b_hit = -0.5 / (sigma * sigma)
    p_rand = z_rand / zr
    log_pmax = math.log(z_max) if z_max > 0.0 else -np.inf
    for i in prange(n):
        x = poses[i, 0]
        y = poses[i, 1]
        ct = math.cos(poses[i, 2])
        st = math.sin(poses[i, 2])
        acc = 0.0
        for j in range(nb):
            if z[j] >= zr:
                if compare_max:
                    acc += log_pmax
                continue
            c, s = ray_direction(ct, st, cos_a[j], sin_a[j])
            gx = (x + z[j] * c - geom[0]) * inv
            gy = (y + z[j] * s - geom[1]) * inv
            d = max_dist
            if gx >= 0.0 and gx < W and gy >= 0.0 and gy < H:
                d = field[int(gy), int(gx)]
            acc += math.log(a_hit * math.exp(b_hit * d * d) + p_rand)
        out[i] = acc


class LikelihoodFieldModel(ScanModel):
    """Likelihood field model on the occupancy and max range of a :class:`~dyngrid.grid.raycast.RayCaster`.

    Parameters
    ----------
    config : LikelihoodFieldConfig
    raycaster : dyngrid.grid.raycast.RayCaster
        Supplies the occupancy (its threshold), the distance field and the max range; no ray is cast.
    """

    config_type = LikelihoodFieldConfig

    def __init__(self, config: LikelihoodFieldConfig, raycaster):
        super().__init__(config, raycaster)
        from dyngrid.grid.distance import distance_field_cells

        d = distance_field_cells(raycaster.occ.astype(bool)) * raycaster.geom[2]
        self.field = np.ascontiguousarray(np.minimum(d, config.max_dist), dtype=np.float64)
        c = config
        self.params = np.array([c.z_hit, c.z_rand, c.z_max, c.sigma_hit, c.max_dist,
                                1.0 if c.max_range_policy == "compare" else 0.0], dtype=np.float64)

    def log_likelihood(self, laser_poses, ranges, angles, beam_mask=None) -> np.ndarray:
        """Log-likelihood ``(N,)`` of one scan for every laser pose (same interface as ``BeamModel``)."""
        p = check_poses(laser_poses)
        z, a, sel = self._prepare(ranges, angles, beam_mask)
        out = np.empty(p.shape[0], dtype=np.float64)
        with threads_for(p.shape[0] * int(sel.size)):
            likelihood_field_loglik(self.field, self.raycaster.geom, self.params, p, np.ascontiguousarray(z[sel]),
                                    np.cos(a[sel]), np.sin(a[sel]), out)
        return out
