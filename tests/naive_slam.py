"""Plain-numpy helpers for the SLAM tests: a polygon world, exact ray casting, simple trajectories."""

import numpy as np


def room_segments(seed: int = 0, size: float = 12.0, n_boxes: int = 6):
    """Walls of a ``size``×``size`` [m] room plus random boxes; ``(S, 4)`` segments ``x0 y0 x1 y1``."""
    rng = np.random.default_rng(seed)
    s = size
    segs = [(0, 0, s, 0), (s, 0, s, s), (s, s, 0, s), (0, s, 0, 0)]
    for _ in range(n_boxes):
        cx, cy = rng.uniform(1.5, s - 1.5, 2)
        w, h = rng.uniform(0.3, 1.2, 2)
        x0, x1, y0, y1 = cx - w / 2, cx + w / 2, cy - h / 2, cy + h / 2
        segs += [(x0, y0, x1, y0), (x1, y0, x1, y1), (x1, y1, x0, y1), (x0, y1, x0, y0)]
    return np.array(segs, dtype=float)


def cast(segs, pose, angles, max_range=30.0):
    """Exact ranges [m] from ``pose`` (x, y, θ) along ``angles`` [rad] to the nearest segment."""
    x, y, th = pose
    d = np.stack([np.cos(th + angles), np.sin(th + angles)], axis=1)  # (B, 2)
    p0 = segs[:, :2]
    e = segs[:, 2:] - p0  # (S, 2)
    out = np.full(len(angles), max_range)
    for b in range(len(angles)):
        denom = d[b, 0] * e[:, 1] - d[b, 1] * e[:, 0]
        w = p0 - np.array([x, y])
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (w[:, 0] * e[:, 1] - w[:, 1] * e[:, 0]) / denom
            u = (w[:, 0] * d[b, 1] - w[:, 1] * d[b, 0]) / denom
        ok = (np.abs(denom) > 1e-12) & (t > 1e-9) & (u >= 0) & (u <= 1)
        if ok.any():
            out[b] = min(max_range, t[ok].min())
    return out
