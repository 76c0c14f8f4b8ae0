"""Slow, obviously correct references for the simulator's kernels (plain numpy / Python)."""

from __future__ import annotations

import math

import numpy as np


def ray_range(px, py, theta, segs, circles, max_range):
    """First hit of one ray: segments by solving the 2x2 system with numpy.linalg, discs by the quadratic."""
    d = np.array([math.cos(theta), math.sin(theta)])
    p = np.array([px, py])
    best, bid = max_range, -1
    for k, (x0, y0, x1, y1) in enumerate(np.asarray(segs).reshape(-1, 4)):
        a = np.array([x0, y0])
        e = np.array([x1 - x0, y1 - y0])
        m = np.column_stack([d, -e])
        if abs(np.linalg.det(m)) < 1e-12:
            continue
        t, s = np.linalg.solve(m, a - p)
        if t > 1e-9 and 0.0 <= s <= 1.0 and t < best:
            best, bid = float(t), k
    nseg = len(np.asarray(segs).reshape(-1, 4))
    for k, (cx, cy, r) in enumerate(np.asarray(circles).reshape(-1, 3)):
        f = p - np.array([cx, cy])
        if f @ f <= r * r:
            continue
        roots = np.roots([1.0, 2.0 * (f @ d), f @ f - r * r])
        roots = [float(z.real) for z in roots if abs(z.imag) < 1e-9 and z.real > 1e-9]
        if roots and min(roots) < best:
            best, bid = min(roots), nseg + k
    return best, bid


def cell_touches_polygon(poly, x0, y0, x1, y1) -> bool:
    """Does the closed square [x0, x1] × [y0, y1] meet the closed polygon (exact predicates)?"""
    poly = np.asarray(poly, dtype=float)
    n = len(poly)
    # a polygon vertex in the square
    if np.any((poly[:, 0] >= x0) & (poly[:, 0] <= x1) & (poly[:, 1] >= y0) & (poly[:, 1] <= y1)):
        return True
    corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
    # a square corner in the polygon (even-odd rule)
    for cx, cy in corners:
        inside = False
        for k in range(n):
            ax, ay = poly[k]
            bx, by = poly[(k + 1) % n]
            if (ay > cy) != (by > cy) and cx < ax + (cy - ay) * (bx - ax) / (by - ay):
                inside = not inside
        if inside:
            return True
    # an edge crossing a square side
    for k in range(n):
        a, b = poly[k], poly[(k + 1) % n]
        for j in range(4):
            c, d = np.array(corners[j]), np.array(corners[(j + 1) % 4])
            if segments_intersect(a, b, c, d):
                return True
    return False


def segments_intersect(a, b, c, d) -> bool:
    def orient(p, q, r):
        v = (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])
        return 0 if abs(v) < 1e-15 else (1 if v > 0 else -1)

    def on(p, q, r):
        return min(p[0], q[0]) - 1e-15 <= r[0] <= max(p[0], q[0]) + 1e-15 and \
            min(p[1], q[1]) - 1e-15 <= r[1] <= max(p[1], q[1]) + 1e-15

    o1, o2, o3, o4 = orient(a, b, c), orient(a, b, d), orient(c, d, a), orient(c, d, b)
    if o1 != o2 and o3 != o4:
        return True
    return (o1 == 0 and on(a, b, c)) or (o2 == 0 and on(a, b, d)) or (o3 == 0 and on(c, d, a)) or \
        (o4 == 0 and on(c, d, b))


def rasterize_polygon(poly, bounds, res):
    """Occupancy (H, W) of one polygon by testing every cell with :func:`cell_touches_polygon`."""
    h = int(math.ceil((bounds[3] - bounds[1]) / res - 1e-9))
    w = int(math.ceil((bounds[2] - bounds[0]) / res - 1e-9))
    out = np.zeros((h, w), dtype=bool)
    for j in range(h):
        for i in range(w):
            x0 = bounds[0] + i * res
            y0 = bounds[1] + j * res
            out[j, i] = cell_touches_polygon(poly, x0, y0, x0 + res, y0 + res)
    return out


def rasterize_circle(c, r, bounds, res):
    h = int(math.ceil((bounds[3] - bounds[1]) / res - 1e-9))
    w = int(math.ceil((bounds[2] - bounds[0]) / res - 1e-9))
    out = np.zeros((h, w), dtype=bool)
    for j in range(h):
        for i in range(w):
            x0 = bounds[0] + i * res
            y0 = bounds[1] + j * res
            qx = min(max(c[0], x0), x0 + res)
            qy = min(max(c[1], y0), y0 + res)
            out[j, i] = (qx - c[0]) ** 2 + (qy - c[1]) ** 2 <= r * r
    return out
