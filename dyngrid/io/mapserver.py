"""ROS map_server maps (YAML + image), read and written with map_server's semantics.

YAML keys (ROS ``map_server`` / Nav2 ``map_io``): ``image`` (path relative to the YAML file), ``resolution``
[m/pixel], ``origin`` ``[x, y, yaw]`` (pose of the lower-left pixel), ``occupied_thresh``, ``free_thresh``,
``negate`` (0/1), ``mode`` (``trinary`` default, ``scale``, ``raw``).

Reading (per pixel, after averaging colour channels): ``occ = (255 − p)/255`` (``p/255`` when ``negate``);

* ``trinary``: ``occ > occupied_thresh`` → occupied (prob 1), ``occ < free_thresh`` → free (0), else unknown;
* ``scale``:  as trinary at the ends, in between ``99·(occ − free)/(occupied − free)`` percent, and a fully
  transparent pixel (alpha 0) is unknown;
* ``raw``:    ``p`` is the occupancy in percent (0–100), anything else unknown.

:class:`~dyngrid.grid.gridmap.GridMap` stores these as probabilities (percent / 100) with NaN for unknown:
exactly the values a ROS node sees in ``nav_msgs/OccupancyGrid`` divided by 100.

Writing follows ``map_saver``: trinary maps get 0 (occupied), 254 (free), 205 (unknown); scale maps get
``round(255·(1 − prob))`` with unknown as 205 (a PGM has no alpha channel).  The image row order is top row first,
so rows are flipped against ``GridMap.prob`` (row 0 = bottom).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from dyngrid.errors import InputError
from dyngrid.grid.gridmap import GridMap
from dyngrid.limits import MAX_COORDINATE_M, MAX_IMAGE_PIXELS

MODES = ("trinary", "scale", "raw")
_KEYS = {"image", "resolution", "origin", "occupied_thresh", "free_thresh", "negate", "mode"}


def _num(meta, key, path, default=None):
    if key not in meta:
        if default is None:
            raise InputError("missing required key", path, field=key)
        return default
    v = meta[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise InputError(f"expected a number, got {v!r}", path, field=key)
    try:
        v = float(v)
    except OverflowError:
        raise InputError(f"expected a finite number, got {v!r}", path, field=key) from None
    if not np.isfinite(v):
        raise InputError(f"expected a finite number, got {v!r}", path, field=key)
    return v


def read_map_yaml(yaml_path: str | Path) -> dict:
    """Parse and validate a map YAML file; returns the normalised metadata (``image`` resolved to a Path)."""
    import yaml

    from dyngrid.io.yaml12 import safe_load

    yaml_path = Path(yaml_path)
    if yaml_path.is_file() and yaml_path.stat().st_size > 1_000_000:
        raise InputError(f"{yaml_path.stat().st_size:,} bytes is not a map_server YAML (a few lines)", yaml_path)
    try:
        text = yaml_path.read_text()
    except UnicodeDecodeError:
        raise InputError("not a text (YAML) file", yaml_path) from None
    try:
        meta = safe_load(text)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        line = mark.line + 1 if mark is not None else None
        raise InputError(f"invalid YAML ({getattr(err, 'problem', err)})", yaml_path, line) from None
    if not isinstance(meta, dict):
        raise InputError("expected a mapping of map_server keys (image, resolution, origin, ...)", yaml_path)
    unknown = set(meta) - _KEYS
    if unknown:
        raise InputError(f"unknown key(s) {sorted(unknown)}; valid: {sorted(_KEYS)}", yaml_path,
                         field=sorted(unknown)[0])
    if "image" not in meta or not isinstance(meta["image"], str) or not meta["image"]:
        raise InputError("missing or empty image file name", yaml_path, field="image")
    res = _num(meta, "resolution", yaml_path)
    if not 1e-6 <= res <= 1e3:
        raise InputError(f"must be a cell size in [1e-06, 1000] m, got {res:g}", yaml_path, field="resolution")
    origin = meta.get("origin")
    if (not isinstance(origin, (list, tuple)) or len(origin) != 3
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in origin)):
        raise InputError(f"expected [x, y, yaw], got {origin!r}", yaml_path, field="origin")
    try:
        fin = all(math.isfinite(float(v)) for v in origin)
    except OverflowError:  # an integer beyond any float
        fin = False
    if not fin or max(abs(float(v)) for v in origin[:2]) > MAX_COORDINATE_M:
        raise InputError(f"x and y must be finite and within ±{MAX_COORDINATE_M:g} m "
                         f"(dyngrid.limits.MAX_COORDINATE_M), got {origin!r}", yaml_path, field="origin")
    occ = _num(meta, "occupied_thresh", yaml_path, 0.65)
    free = _num(meta, "free_thresh", yaml_path, 0.196)
    if not (0.0 <= free <= occ <= 1.0):
        raise InputError(f"need 0 <= free_thresh <= occupied_thresh <= 1, got {free} and {occ}", yaml_path,
                         field="free_thresh")
    negate = meta.get("negate", 0)
    if negate not in (0, 1, True, False):
        raise InputError(f"expected 0 or 1, got {negate!r}", yaml_path, field="negate")
    mode = meta.get("mode", "trinary")
    if mode not in MODES:
        raise InputError(f"expected one of {', '.join(MODES)}, got {mode!r}", yaml_path, field="mode")
    img = Path(meta["image"])
    if not img.is_absolute():
        img = yaml_path.parent / img
    return dict(image=img, resolution=res, origin=tuple(float(v) for v in origin), occupied_thresh=occ,
                free_thresh=free, negate=bool(negate), mode=mode)


def map_inputs(option: str, yaml_path) -> list:
    """``(name, path)`` of a map's YAML and, when the YAML names one, its image: the files a command reads for
    ``option`` (for :func:`dyngrid.io.outputs.check_outputs`); an unreadable YAML adds only itself (the reader
    reports it, with its line)."""
    if yaml_path is None:
        return []
    out = [(option, yaml_path)]
    try:
        out.append((f"{option} (its image)", read_map_yaml(yaml_path)["image"]))
    except (InputError, OSError):
        pass
    return out


def load_map(yaml_path: str | Path) -> GridMap:
    """Load a ROS map_server map (YAML + PGM/PNG) as a :class:`GridMap` (see module docstring)."""
    from PIL import Image, UnidentifiedImageError

    yaml_path = Path(yaml_path)
    meta = read_map_yaml(yaml_path)
    img_path = meta["image"]
    if not img_path.exists():
        raise InputError(f"image file {str(img_path)!r} not found", yaml_path, field="image")
    try:
        Image.MAX_IMAGE_PIXELS = None  # the size check below names dyngrid's limit; PIL's would be a warning
        try:
            im = Image.open(img_path)  # reads the header only: the size is known before decoding
        finally:
            Image.MAX_IMAGE_PIXELS = MAX_IMAGE_PIXELS  # PIL's own guard while decoding
        with im:
            w, h = im.size
            if w * h > MAX_IMAGE_PIXELS:
                raise InputError(f"image {str(img_path)!r} has {w} x {h} pixels, more than dyngrid reads "
                                 f"({MAX_IMAGE_PIXELS:,}, dyngrid.limits.MAX_IMAGE_PIXELS)", yaml_path,
                                 field="image")
            im.load()
            has_alpha = "A" in im.getbands()
            alpha = None
            if im.mode in ("I;16", "I;16B", "I;16L", "I"):
                arr = np.asarray(im, dtype=np.float64)
                arr = np.round(arr * 255.0 / max(float(arr.max()), 1.0))  # map_server reads 8-bit depth
                prob = _probabilities(arr, meta) if arr.size else arr
            else:
                # 8-bit: the per-pixel rule applied once per possible value (the mean of the colour channels,
                # as map_server) and looked up, so memory stays a few bytes per pixel
                if im.mode in ("L", "LA"):
                    band = np.asarray(im)
                    idx, vals = (band, np.arange(256.0)) if im.mode == "L" else (band[..., 0], np.arange(256.0))
                    alpha = band[..., 1] if im.mode == "LA" else None
                else:
                    rgb = np.asarray(im.convert("RGBA") if has_alpha else im.convert("RGB"))
                    idx = rgb[..., 0].astype(np.uint16) + rgb[..., 1] + rgb[..., 2]
                    vals = np.arange(766.0) / 3.0
                    alpha = rgb[..., 3] if has_alpha else None
                prob = _probabilities(vals, meta).astype(np.float32)[idx]
    except InputError:
        raise
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError, Image.DecompressionBombError) as err:
        raise InputError(f"cannot read image {str(img_path)!r} ({err})", yaml_path, field="image") from None
    if prob.ndim != 2 or prob.size == 0:
        raise InputError(f"image {str(img_path)!r} is empty", yaml_path, field="image")
    if meta["mode"] == "scale" and alpha is not None:
        prob[alpha == 0] = np.nan  # a fully transparent pixel is unknown
    prob = np.ascontiguousarray(np.flipud(prob), dtype=np.float32)  # image row 0 is the top of the map
    return GridMap(prob, meta["resolution"], meta["origin"],
                   occupied_thresh=meta["occupied_thresh"], free_thresh=meta["free_thresh"],
                   source=str(yaml_path))


def _probabilities(arr: np.ndarray, meta: dict) -> np.ndarray:
    """map_server's occupancy (module docstring) of the pixel values ``arr`` (float64, 0-255), NaN unknown."""
    mode = meta["mode"]
    if mode == "raw":
        return np.where(arr <= 100, arr / 100.0, np.nan)
    occ = arr / 255.0 if meta["negate"] else (255.0 - arr) / 255.0
    ot, ft = meta["occupied_thresh"], meta["free_thresh"]
    prob = np.full(arr.shape, np.nan)
    if mode == "trinary":
        prob[occ > ot] = 1.0
        prob[occ < ft] = 0.0
    else:  # scale
        mid = (occ >= ft) & (occ <= ot)
        prob[mid] = np.floor(99.0 * (occ[mid] - ft) / max(ot - ft, 1e-12)) / 100.0  # integer percent
        prob[occ > ot] = 1.0
        prob[occ < ft] = 0.0
    return prob


def map_to_pixels(gridmap: GridMap, mode: str = "trinary") -> np.ndarray:
    """The 8-bit image (top row first) map_saver would write for ``gridmap``."""
    if mode not in ("trinary", "scale"):
        raise ValueError(f"can write trinary or scale maps, not {mode!r}")
    p = np.flipud(gridmap.prob)
    known = np.isfinite(p)
    out = np.full(p.shape, 205, dtype=np.uint8)
    if mode == "trinary":
        with np.errstate(invalid="ignore"):
            out[known & (p >= gridmap.occupied_thresh)] = 0
            out[known & (p <= gridmap.free_thresh)] = 254
    else:
        out[known] = np.clip(np.round(255.0 * (1.0 - p[known])), 0, 255).astype(np.uint8)
    return out


def write_pgm(path: str | Path, pixels: np.ndarray):
    """Write an 8-bit binary PGM (P5); byte-identical for identical pixels."""
    pixels = np.ascontiguousarray(pixels, dtype=np.uint8)
    h, w = pixels.shape
    from dyngrid.io.outputs import atomic_open

    with atomic_open(path, "wb") as fh:
        fh.write(f"P5\n# CREATOR: dyngrid\n{w} {h}\n255\n".encode("ascii"))
        fh.write(pixels.tobytes())


def save_map(gridmap: GridMap, yaml_path: str | Path, mode: str = "trinary", image: str | None = None):
    """Write ``gridmap`` as map_server YAML + PGM (``image`` defaults to the YAML name with ``.pgm``)."""
    yaml_path = Path(yaml_path)
    if yaml_path.suffix not in (".yaml", ".yml"):
        raise ValueError(f"map file name must end in .yaml: {yaml_path}")
    img_name = image or (yaml_path.stem + ".pgm")
    write_pgm(yaml_path.parent / img_name, map_to_pixels(gridmap, mode))
    o = gridmap.origin
    text = (f"image: {img_name}\n"
            f"mode: {mode}\n"
            f"resolution: {gridmap.resolution!r}\n"
            f"origin: [{o[0]!r}, {o[1]!r}, {o[2]!r}]\n"
            f"negate: 0\n"
            f"occupied_thresh: {gridmap.occupied_thresh!r}\n"
            f"free_thresh: {gridmap.free_thresh!r}\n")
    from dyngrid.io.outputs import write_text

    write_text(yaml_path, text)
    return yaml_path
