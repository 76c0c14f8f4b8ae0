"""Plain-numpy reference versions of the sensor models (Probabilistic Robotics §6.3–6.4, Tipaldi et al. 2013).

Written straight from the equations, without the kernels' log-sum-exp tricks or fusion.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.stats import norm

from naive_raycast import naive_cast_all


def naive_bz(d, sigma, d_c):
    """log(exp(−d²/σ²) + exp(−d_c²/σ²)), directly."""
    d = np.asarray(d, dtype=float)
    return np.log(np.exp(-d ** 2 / sigma ** 2) + math.exp(-d_c ** 2 / sigma ** 2))


def naive_mixture_p(z, zhat, cfg, zmax):
    """p(z | ẑ) of the four-part mixture, eqs. 6.4–6.12 (scipy's normal pdf and cdf)."""
    p_hit = 0.0
    if 0.0 <= z <= zmax:
        eta = 1.0 / (norm.cdf(zmax, loc=zhat, scale=cfg.sigma_hit) - norm.cdf(0.0, loc=zhat, scale=cfg.sigma_hit))
        p_hit = eta * norm.pdf(z, loc=zhat, scale=cfg.sigma_hit)
    p_short = 0.0
    if zhat > 0 and 0.0 <= z <= zhat:
        lam = cfg.lambda_short
        p_short = lam * math.exp(-lam * z) / (1.0 - math.exp(-lam * zhat))
    p_max = 1.0 if z >= zmax else 0.0
    p_rand = 1.0 / zmax if 0.0 <= z < zmax else 0.0
    return cfg.z_hit * p_hit + cfg.z_short * p_short + cfg.z_max * p_max + cfg.z_rand * p_rand


def naive_selection(ranges, max_range, policy, max_beams, mask=None):
    z = np.asarray(ranges, float)
    keep = np.ones(z.size, bool) if mask is None else np.asarray(mask, bool).copy()
    if policy == "skip":
        keep &= z < max_range
    cand = np.flatnonzero(keep)
    if max_beams is not None and max_beams < cand.size:
        if max_beams == 1:
            return cand[[cand.size // 2]]
        cand = cand[np.round(np.linspace(0, cand.size - 1, max_beams)).astype(int)]
    return cand


def naive_beam_loglik(occ, origin, res, max_range, poses, ranges, angles, cfg, mask=None):
    z = np.minimum(np.asarray(ranges, float), max_range)
    sel = naive_selection(ranges, max_range, cfg.max_range_policy, cfg.max_beams, mask)
    zhat = naive_cast_all(occ, origin, res, max_range, poses, np.asarray(angles, float)[sel])
    out = np.zeros(len(poses))
    for i in range(len(poses)):
        for k, j in enumerate(sel):
            if cfg.robust == "bz":
                out[i] += naive_bz(z[j] - zhat[i, k], cfg.sigma_hit, cfg.d_c)
            else:
                out[i] += math.log(naive_mixture_p(z[j], zhat[i, k], cfg, max_range))
    return out


def naive_likelihood_field(occ, origin, res, max_range, poses, ranges, angles, cfg, mask=None):
    occ = np.asarray(occ, bool)
    h, w = occ.shape
    oy, ox = np.nonzero(occ)
    centres = np.column_stack([origin[0] + (ox + 0.5) * res, origin[1] + (oy + 0.5) * res])
    z = np.minimum(np.asarray(ranges, float), max_range)
    sel = naive_selection(ranges, max_range, cfg.max_range_policy, cfg.max_beams, mask)
    out = np.zeros(len(poses))
    for i, (x, y, th) in enumerate(poses):
        for j in sel:
            if z[j] >= max_range:
                out[i] += math.log(cfg.z_max)
                continue
            ex = x + z[j] * math.cos(th + angles[j])
            ey = y + z[j] * math.sin(th + angles[j])
            ix = math.floor((ex - origin[0]) / res)
            iy = math.floor((ey - origin[1]) / res)
            if 0 <= ix < w and 0 <= iy < h and centres.size:
                cx, cy = origin[0] + (ix + 0.5) * res, origin[1] + (iy + 0.5) * res
                d = min(np.sqrt(((centres - [cx, cy]) ** 2).sum(axis=1)).min(), cfg.max_dist)
            else:
                d = cfg.max_dist
            p = cfg.z_hit * norm.pdf(d, scale=cfg.sigma_hit) + cfg.z_rand / max_range
            out[i] += math.log(p)
    return out
