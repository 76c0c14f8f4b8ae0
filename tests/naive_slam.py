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
    d = np.stack([np.cos(th + angles), np.sin(th + angles)], axis=1)[:, None, :]  # (B, 1, 2)
    p0 = segs[None, :, :2]
    e = segs[None, :, 2:] - p0  # (1, S, 2)
    w = p0 - np.array([x, y])
    denom = d[..., 0] * e[..., 1] - d[..., 1] * e[..., 0]  # (B, S)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[..., 0] * e[..., 1] - w[..., 1] * e[..., 0]) / denom
        u = (w[..., 0] * d[..., 1] - w[..., 1] * d[..., 0]) / denom
    ok = (np.abs(denom) > 1e-12) & (t > 1e-9) & (u >= 0) & (u <= 1)
    t = np.where(ok, t, np.inf).min(axis=1)
    return np.minimum(t, max_range)

def loop_world(seed: int = 0):
    """A 20 m × 12 m hall around a 12 m × 4 m block, with boxes along the walls (corridor features)."""
    rng = np.random.default_rng(seed)
    segs = [(0, 0, 20, 0), (20, 0, 20, 12), (20, 12, 0, 12), (0, 12, 0, 0),
            (4, 4, 16, 4), (16, 4, 16, 8), (16, 8, 4, 8), (4, 8, 4, 4)]
    for _ in range(14):
        side = rng.integers(4)
        u = rng.uniform(1, 19) if side < 2 else rng.uniform(1, 11)
        w, h = rng.uniform(0.3, 0.8, 2)
        if side == 0:
            cx, cy = u, h / 2
        elif side == 1:
            cx, cy = u, 12 - h / 2
        elif side == 2:
            cx, cy = w / 2, u
        else:
            cx, cy = 20 - w / 2, u
        x0, x1, y0, y1 = cx - w / 2, cx + w / 2, cy - h / 2, cy + h / 2
        segs += [(x0, y0, x1, y0), (x1, y0, x1, y1), (x1, y1, x0, y1), (x0, y1, x0, y0)]
    return np.array(segs, dtype=float)


def loop_log(seed: int = 0, laps: int = 2, step: float = 0.25, noise=(0.01, 0.005, 0.004), rot_bias=0.02):
    """A simulated ScanLog: the robot drives around the block ``laps`` times; odometry with noise and a
    rotational scale bias.  Returns (log, truth poses)."""
    from dyngrid.geometry import ominus

    rng = np.random.default_rng(seed)
    segs = loop_world(seed)
    corners = np.array([(2, 2), (18, 2), (18, 10), (2, 10), (2, 2)], dtype=float)
    pts = []
    for _ in range(laps):
        for a, b in zip(corners[:-1], corners[1:]):
            n = int(round(np.hypot(*(b - a)) / step))
            th = np.arctan2(b[1] - a[1], b[0] - a[0])
            for k in range(n):
                pts.append((*(a + (b - a) * k / n), th))
    truth = np.array(pts)
    inc = ominus(truth[:-1], truth[1:])
    inc_n = inc + rng.normal(0, noise, inc.shape)
    inc_n[:, 2] *= 1 + rot_bias
    return scan_log(segs, truth, inc_n, rng), truth


def scan_log(segs, truth, increments, rng):
    """A ScanLog of a 180-beam laser (30 m, σ = 0.01 m) on the true poses ``truth`` (N, 3) among ``segs``, with
    the odometry integrated from the (noisy) ``increments`` (N−1, 3) from ``truth[0]``; scans at 10 Hz."""
    from dyngrid.geometry import oplus
    from dyngrid.io.scanlog import LaserConfig, ScanLog

    odom = [truth[0]]
    for d in increments:
        odom.append(oplus(odom[-1], d))
    odom = np.array(odom)
    laser = LaserConfig(180, -np.pi / 2, np.pi / 180, 30.0)
    ranges = np.array([cast(segs, p, laser.angles, 30.0) for p in truth]) + rng.normal(0, 0.01, (len(truth), 180))
    t = 100.0 + 0.1 * np.arange(len(truth))
    return ScanLog(timestamps=t, ranges=ranges, odom=odom, pose=odom.copy(), laser=laser,
                   stamp_strings=[f"{v:.6f}" for v in t])
