"""Exact laser rendering by ray–segment and ray–circle intersection (numba).

This is deliberately independent of :mod:`dyngrid.grid.raycast`: the simulator intersects rays with the
world's continuous geometry, the localizers cast rays in a grid, so one never tests itself with itself.

For a ray ``p + t·d`` (``|d| = 1``, ``t`` the range [m]) and a segment ``a + s·(b − a)``, ``s ∈ [0, 1]``,
Cramer's rule on ``t·d − s·e = a − p`` (``e = b − a``, ``w = a − p``) gives::

    det = e_x d_y − d_x e_y,   t = (e_x w_y − e_y w_x) / det,   s = (d_x w_y − d_y w_x) / det

and for a disc of centre ``c`` and radius ``r`` (``f = p − c``)::

    t = −f·d − sqrt((f·d)² − (f·f − r²))

taking only rays that start outside the disc (a sensor inside an object sees nothing of it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from dyngrid.config import NJIT, NJIT_PARALLEL


@njit(**NJIT)
def _ray_segments(px, py, dx, dy, segs, ids, best, bid):
    for k in range(segs.shape[0]):
        x0 = segs[k, 0]
        if x0 != x0:  # NaN row: object absent
            continue
        y0 = segs[k, 1]
        ex = segs[k, 2] - x0
        ey = segs[k, 3] - y0
        det = ex * dy - dx * ey
        if abs(det) < 1e-15:
            continue
        wx = x0 - px
        wy = y0 - py
        t = (ex * wy - ey * wx) / det
        if t <= 1e-9 or t >= best:
            continue
        s = (dx * wy - dy * wx) / det
        if s < 0.0 or s > 1.0:
            continue
        best = t
        bid = ids[k]
    return best, bid


@njit(**NJIT)
def _ray_circles(px, py, dx, dy, circ, ids, best, bid):
    for k in range(circ.shape[0]):
        r = circ[k, 2]
        if r != r:
            continue
        fx = px - circ[k, 0]
        fy = py - circ[k, 1]
        c = fx * fx + fy * fy - r * r
        if c <= 0.0:
            continue
        b = fx * dx + fy * dy
        disc = b * b - c
        if disc < 0.0:
            continue
        t = -b - math.sqrt(disc)
        if t <= 1e-9 or t >= best:
            continue
        best = t
        bid = ids[k]
    return best, bid


@njit(**NJIT_PARALLEL)
def _render_kernel(poses, angles, segs, seg_ids, circ, circ_ids, dsegs, dseg_ids, dcirc, dcirc_ids,
                   max_range, out_r, out_id):
    n_scans = poses.shape[0]
    n_beams = angles.shape[0]
    for n in prange(n_scans):
        px = poses[n, 0]
        py = poses[n, 1]
        th = poses[n, 2]
        ds = dsegs[n]
        dc = dcirc[n]
        for b in range(n_beams):
            a = th + angles[b]
            dx = math.cos(a)
            dy = math.sin(a)
            best = max_range
            bid = -1
            best, bid = _ray_segments(px, py, dx, dy, segs, seg_ids, best, bid)
            best, bid = _ray_circles(px, py, dx, dy, circ, circ_ids, best, bid)
            best, bid = _ray_segments(px, py, dx, dy, ds, dseg_ids, best, bid)
            best, bid = _ray_circles(px, py, dx, dy, dc, dcirc_ids, best, bid)
            out_r[n, b] = best
            out_id[n, b] = bid


@dataclass(frozen=True)
class Scene:
    """Geometry seen by the laser during one session.

    Attributes
    ----------
    segs, circles : (M, 4), (K, 3) float64
        Fixed segments ``(x0, y0, x1, y1)`` and discs ``(cx, cy, r)`` [m] (static and present semi-static).
    seg_ids, circle_ids : (M,), (K,) int32
        Object id of each (index into :meth:`World.objects`).
    dyn_segs, dyn_circles : (N, E, 4), (N, D, 3) float64
        Per-scan geometry of the dynamic objects; NaN rows where an object is absent at that scan.
    dyn_seg_ids, dyn_circle_ids : (E,), (D,) int32
    """

    segs: np.ndarray
    seg_ids: np.ndarray
    circles: np.ndarray
    circle_ids: np.ndarray
    dyn_segs: np.ndarray
    dyn_seg_ids: np.ndarray
    dyn_circles: np.ndarray
    dyn_circle_ids: np.ndarray


def render(poses, angles, scene: Scene, max_range: float):
    """Exact ranges of every beam from every laser pose.

    Parameters
    ----------
    poses : (N, 3) array_like
        Laser poses ``(x [m], y [m], theta [rad])`` in the world frame.
    angles : (B,) array_like
        Beam bearings in the laser frame [rad].
    scene : Scene
        Geometry; ``scene.dyn_*`` must have ``N`` rows.
    max_range : float
        Rays that hit nothing within it return ``max_range`` [m] and id −1.

    Returns
    -------
    ranges : (N, B) float64
        Distance to the first surface [m].
    ids : (N, B) int32
        Object id hit, −1 for none.
    """
    poses = np.ascontiguousarray(poses, dtype=np.float64).reshape(-1, 3)
    angles = np.ascontiguousarray(angles, dtype=np.float64).ravel()
    n = poses.shape[0]
    if scene.dyn_segs.shape[0] != n or scene.dyn_circles.shape[0] != n:
        raise ValueError(f"scene has dynamic geometry for {scene.dyn_segs.shape[0]} scans, poses for {n}")
    if not (np.isfinite(max_range) and max_range > 0):
        raise ValueError(f"max_range must be a positive number, got {max_range}")
    out_r = np.empty((n, angles.size), dtype=np.float64)
    out_id = np.empty((n, angles.size), dtype=np.int32)
    _render_kernel(poses, angles,
                   np.ascontiguousarray(scene.segs, dtype=np.float64).reshape(-1, 4),
                   np.ascontiguousarray(scene.seg_ids, dtype=np.int32),
                   np.ascontiguousarray(scene.circles, dtype=np.float64).reshape(-1, 3),
                   np.ascontiguousarray(scene.circle_ids, dtype=np.int32),
                   np.ascontiguousarray(scene.dyn_segs, dtype=np.float64).reshape(n, -1, 4),
                   np.ascontiguousarray(scene.dyn_seg_ids, dtype=np.int32),
                   np.ascontiguousarray(scene.dyn_circles, dtype=np.float64).reshape(n, -1, 3),
                   np.ascontiguousarray(scene.dyn_circle_ids, dtype=np.int32),
                   float(max_range), out_r, out_id)
    return out_r, out_id


def fixed_scene(segs, circles, n_scans: int = 1) -> Scene:
    """A scene without dynamic objects (ids: segments 0.., circles after them)."""
    segs = np.asarray(segs, dtype=np.float64).reshape(-1, 4)
    circles = np.asarray(circles, dtype=np.float64).reshape(-1, 3)
    return Scene(segs, np.arange(len(segs), dtype=np.int32), circles,
                 np.arange(len(segs), len(segs) + len(circles), dtype=np.int32),
                 np.zeros((n_scans, 0, 4)), np.zeros(0, np.int32), np.zeros((n_scans, 0, 3)),
                 np.zeros(0, np.int32))


def session_scene(world, t_session: float, scan_times) -> Scene:
    """The :class:`Scene` of a session starting at ``t_session`` [s], with dynamic objects at ``scan_times``.

    Static objects always, semi-static objects whose schedule contains ``t_session``, dynamic objects where
    their path is defined at each scan time (see :mod:`dyngrid.sim.world`).
    """
    from dyngrid.sim.world import rectangle_polygon

    scan_times = np.asarray(scan_times, dtype=float)
    n = scan_times.size
    segs, sids, circ, cids = [], [], [], []
    oid = 0
    present = world.semi_static_present(t_session)
    for obj in world.static:
        e = obj.shape.edges()
        segs.append(e)
        sids.append(np.full(len(e), oid, np.int32))
        circ.append(obj.shape.circles)
        cids.append(np.full(len(obj.shape.circles), oid, np.int32))
        oid += 1
    for k, obj in enumerate(world.semi_static):
        if present[k]:
            e = obj.shape.edges()
            segs.append(e)
            sids.append(np.full(len(e), oid, np.int32))
            circ.append(obj.shape.circles)
            cids.append(np.full(len(obj.shape.circles), oid, np.int32))
        oid += 1
    dsegs, dsid, dcirc, dcid = [], [], [], []
    for obj in world.dynamic:
        xy, yaw, pres = obj.state_at(scan_times)
        if obj.kind == "circle":
            c = np.full((n, 1, 3), np.nan)
            c[pres, 0, 0] = xy[pres, 0]
            c[pres, 0, 1] = xy[pres, 1]
            c[pres, 0, 2] = obj.radius
            dcirc.append(c)
            dcid.append(np.array([oid], np.int32))
        else:
            s = np.full((n, 4, 4), np.nan)
            for i in np.nonzero(pres)[0]:
                poly = rectangle_polygon(xy[i], obj.size, yaw[i])
                s[i] = np.hstack([poly, np.roll(poly, -1, axis=0)])
            dsegs.append(s)
            dsid.append(np.full(4, oid, np.int32))
        oid += 1

    def cat(parts, width, ids):
        if parts:
            return np.vstack(parts), np.concatenate(ids)
        return np.zeros((0, width)), np.zeros(0, np.int32)

    S, SI = cat(segs, 4, sids)
    C, CI = cat(circ, 3, cids)
    DS = np.concatenate(dsegs, axis=1) if dsegs else np.zeros((n, 0, 4))
    DC = np.concatenate(dcirc, axis=1) if dcirc else np.zeros((n, 0, 3))
    DSI = np.concatenate(dsid) if dsid else np.zeros(0, np.int32)
    DCI = np.concatenate(dcid) if dcid else np.zeros(0, np.int32)
    return Scene(S, SI, C, CI, DS, DSI, DC, DCI)
