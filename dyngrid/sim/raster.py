"""Ground-truth occupancy maps rasterised from the world's geometry (not from the laser).

A cell is occupied when the object overlaps its square (*conservative* rasterisation): filled polygons mark
the cells whose centre lies inside (crossing-number test) plus every cell their edges touch
(Amanatides & Woo 1987 traversal, run also on copies shifted by ±1e-6 cells so that an edge lying on a grid
line marks both sides); bare segments mark the cells they pass
through; discs mark the cells whose square comes within the radius of the centre.  Every point of an object
therefore lies in an occupied cell, which is what the laser's end points need.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from dyngrid.config import NJIT
from dyngrid.grid.gridmap import GridMap


@njit(**NJIT)
def _mark_segment(x0, y0, x1, y1, ox, oy, res, out):
    """Mark every cell the closed segment touches.

    The traversal runs on the segment and on two copies moved by ±1e-6 cells across it, so that a segment
    lying on a grid line (a wall face at a round coordinate) marks the cells on both sides: it touches
    both closed squares.
    """
    dx = x1 - x0
    dy = y1 - y0
    n = math.sqrt(dx * dx + dy * dy)
    if n > 0.0:
        e = 1e-6 * res
        nx = -dy / n * e
        ny = dx / n * e
        _traverse(x0 + nx, y0 + ny, x1 + nx, y1 + ny, ox, oy, res, out)
        _traverse(x0 - nx, y0 - ny, x1 - nx, y1 - ny, ox, oy, res, out)
    _traverse(x0, y0, x1, y1, ox, oy, res, out)


@njit(**NJIT)
def _traverse(x0, y0, x1, y1, ox, oy, res, out):
    """Mark every cell the segment passes through (grid traversal of Amanatides & Woo 1987)."""
    h, w = out.shape
    gx0 = (x0 - ox) / res
    gy0 = (y0 - oy) / res
    gx1 = (x1 - ox) / res
    gy1 = (y1 - oy) / res
    ix = int(math.floor(gx0))
    iy = int(math.floor(gy0))
    ex = int(math.floor(gx1))
    ey = int(math.floor(gy1))
    dx = gx1 - gx0
    dy = gy1 - gy0
    inf = 1e300
    if dx > 0:
        sx, tmx, tdx = 1, (ix + 1 - gx0) / dx, 1.0 / dx
    elif dx < 0:
        sx, tmx, tdx = -1, (ix - gx0) / dx, -1.0 / dx
    else:
        sx, tmx, tdx = 0, inf, inf
    if dy > 0:
        sy, tmy, tdy = 1, (iy + 1 - gy0) / dy, 1.0 / dy
    elif dy < 0:
        sy, tmy, tdy = -1, (iy - gy0) / dy, -1.0 / dy
    else:
        sy, tmy, tdy = 0, inf, inf
    if 0 <= ix < w and 0 <= iy < h:
        out[iy, ix] = 1
    n = abs(ex - ix) + abs(ey - iy)
    for _ in range(n):
        if tmx < tmy:
            ix += sx
            tmx += tdx
        else:
            iy += sy
            tmy += tdy
        if 0 <= ix < w and 0 <= iy < h:
            out[iy, ix] = 1


@njit(**NJIT)
def _fill_polygon_centres(verts, ox, oy, res, out, value):
    """Set ``out`` to ``value`` in the cells whose centre is inside ``verts (n, 2)`` (crossing number)."""
    h, w = out.shape
    n = verts.shape[0]
    xmin = verts[:, 0].min()
    xmax = verts[:, 0].max()
    ymin = verts[:, 1].min()
    ymax = verts[:, 1].max()
    i0 = max(0, int(math.floor((xmin - ox) / res)))
    i1 = min(w - 1, int(math.floor((xmax - ox) / res)))
    j0 = max(0, int(math.floor((ymin - oy) / res)))
    j1 = min(h - 1, int(math.floor((ymax - oy) / res)))
    for j in range(j0, j1 + 1):
        cy = oy + (j + 0.5) * res
        for i in range(i0, i1 + 1):
            cx = ox + (i + 0.5) * res
            inside = False
            for k in range(n):
                ax = verts[k, 0]
                ay = verts[k, 1]
                bx = verts[(k + 1) % n, 0]
                by = verts[(k + 1) % n, 1]
                if (ay > cy) != (by > cy):
                    xc = ax + (cy - ay) * (bx - ax) / (by - ay)
                    if cx < xc:
                        inside = not inside
            if inside:
                out[j, i] = value


@njit(**NJIT)
def _fill_polygon(verts, ox, oy, res, out):
    """Mark cells whose centre is inside the polygon ``verts (n, 2)`` and the cells its edges touch."""
    n = verts.shape[0]
    _fill_polygon_centres(verts, ox, oy, res, out, 1)
    for k in range(n):
        _mark_segment(verts[k, 0], verts[k, 1], verts[(k + 1) % n, 0], verts[(k + 1) % n, 1], ox, oy, res,
                      out)


@njit(**NJIT)
def _fill_circle(cx, cy, r, ox, oy, res, out):
    """Mark cells whose square comes within ``r`` of ``(cx, cy)``."""
    h, w = out.shape
    i0 = max(0, int(math.floor((cx - r - ox) / res)))
    i1 = min(w - 1, int(math.floor((cx + r - ox) / res)))
    j0 = max(0, int(math.floor((cy - r - oy) / res)))
    j1 = min(h - 1, int(math.floor((cy + r - oy) / res)))
    for j in range(j0, j1 + 1):
        y0 = oy + j * res
        qy = min(max(cy, y0), y0 + res)
        for i in range(i0, i1 + 1):
            x0 = ox + i * res
            qx = min(max(cx, x0), x0 + res)
            if (qx - cx) ** 2 + (qy - cy) ** 2 <= r * r:
                out[j, i] = 1


def grid_shape(bounds, resolution: float) -> tuple[int, int]:
    """``(height, width)`` in cells of the map covering ``bounds = (xmin, ymin, xmax, ymax)`` [m]."""
    w = int(math.ceil((bounds[2] - bounds[0]) / resolution - 1e-9))
    h = int(math.ceil((bounds[3] - bounds[1]) / resolution - 1e-9))
    return h, w


def rasterize_shapes(shapes, bounds, resolution: float) -> np.ndarray:
    """Boolean occupancy ``(H, W)`` (row 0 = smallest y) of the union of :class:`~dyngrid.sim.world.Shape` s."""
    h, w = grid_shape(bounds, resolution)
    out = np.zeros((h, w), dtype=np.uint8)
    ox, oy = float(bounds[0]), float(bounds[1])
    res = float(resolution)
    for shp in shapes:
        for p in shp.polygons:
            _fill_polygon(np.ascontiguousarray(p, dtype=np.float64), ox, oy, res, out)
        for s in shp.segments:
            _mark_segment(float(s[0]), float(s[1]), float(s[2]), float(s[3]), ox, oy, res, out)
        for c in shp.circles:
            _fill_circle(float(c[0]), float(c[1]), float(c[2]), ox, oy, res, out)
    return out.astype(bool)


def world_map(world, t: float | None = None) -> GridMap:
    """Ground-truth map: static objects plus the semi-static objects present at ``t`` [s since midnight].

    ``t=None`` gives the static map (the empty place).  Occupied cells have probability 1, all others 0
    (every cell is known).
    """
    shapes = [o.shape for o in world.static]
    if t is not None:
        pres = world.semi_static_present(t)
        shapes += [o.shape for o, p in zip(world.semi_static, pres) if p]
    occ = rasterize_shapes(shapes, world.bounds, world.resolution)
    return GridMap(occ.astype(np.float32), world.resolution, (world.bounds[0], world.bounds[1], 0.0))


def label_polygons(polygons, bounds, resolution: float) -> np.ndarray:
    """Region labels ``(H, W)`` int32: the index of the polygon containing each cell *centre*, −1 for none.

    Unlike the conservative occupancy rasterisation this partitions the grid (polygons sharing an edge,
    such as neighbouring parking spots, get disjoint cells); a later polygon overwrites an earlier one.
    """
    h, w = grid_shape(bounds, resolution)
    out = np.full((h, w), -1, dtype=np.int32)
    for k, p in enumerate(polygons):
        p = np.ascontiguousarray(p, dtype=np.float64)
        if p.ndim != 2 or p.shape[0] < 3 or p.shape[1] != 2:
            raise ValueError(f"polygon {k} must be (n >= 3, 2), got {p.shape}")
        _fill_polygon_centres(p, float(bounds[0]), float(bounds[1]), float(resolution), out, k)
    return out


def manifest_regions(manifest) -> dict:
    """Cell masks of a simulated day's regions, on the grid of its maps.

    Parameters
    ----------
    manifest : dict or str or Path
        A simulator ``manifest.json`` (parsed or its path).

    Returns
    -------
    dict
        ``"spot"``: int32 ``(H, W)`` spot index per cell (−1 outside every spot); ``"lane"``: bool, the
        driving lanes and the cross lane; ``"static"``: bool, cells occupied by static structure (the static
        map).  Row 0 is the bottom row, as in :class:`~dyngrid.grid.gridmap.GridMap`.
    """
    import json
    from pathlib import Path

    from dyngrid.sim.world import Shape

    if not isinstance(manifest, dict):
        manifest = json.loads(Path(manifest).read_text())
    bounds, res = manifest["bounds"], manifest["resolution"]
    shapes = []
    for o in manifest["static_objects"]:
        shapes.append(Shape(polygons=tuple(np.asarray(p, dtype=float) for p in o["polygons"]),
                            segments=np.asarray(o["segments"], dtype=float).reshape(-1, 4),
                            circles=np.asarray(o["circles"], dtype=float).reshape(-1, 3)))
    out = {"static": rasterize_shapes(shapes, bounds, res)}
    if "spots" in manifest:
        out["spot"] = label_polygons(manifest["spots"]["polygons"], bounds, res)
        lanes = list(manifest["lanes"]) + [manifest["connector"]]
        out["lane"] = label_polygons(lanes, bounds, res) >= 0
    return out
