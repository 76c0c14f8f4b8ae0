"""Checked reading of the simulator's YAML documents (world files and their ``parking`` section).

The building blocks :mod:`dyngrid.sim.world` and :mod:`dyngrid.sim.parking` validate their keys with: a YAML
loader that records the line of every mapping (:func:`line_loader`, YAML 1.2 numbers, duplicate keys refused),
a :class:`Context` that turns a mistake into an :class:`~dyngrid.errors.InputError` naming the file, the line and
the key, and checks of keys, numbers, points and times.  Both modules import this one; it imports neither.
"""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np

from dyngrid.errors import InputError

#: Key under which :func:`line_loader` stores the 1-based line of each mapping.
LINE_KEY = "__line__"


def line_loader():
    """A YAML loader class (YAML 1.2 numbers, duplicate keys refused: :class:`dyngrid.io.yaml12.Loader`) that
    adds :data:`LINE_KEY` with the mapping's line to every mapping."""
    import yaml

    from dyngrid.io.yaml12 import Loader

    class LineLoader(Loader):
        pass

    def construct_mapping(loader, node, deep=False):
        mapping = Loader.construct_mapping(loader, node, deep=deep)
        mapping[LINE_KEY] = node.start_mark.line + 1
        return mapping

    LineLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, construct_mapping)
    return LineLoader


def strip_lines(obj):
    """A copy of a parsed document without the line-number keys (for dumping)."""
    if isinstance(obj, dict):
        return {k: strip_lines(v) for k, v in obj.items() if k != LINE_KEY}
    if isinstance(obj, list):
        return [strip_lines(v) for v in obj]
    return obj


class Context:
    """Where we are in the file, for error messages."""

    def __init__(self, path):
        self.path = None if path is None else str(path)

    def err(self, msg, node=None, field=None, line=None):
        """An :class:`InputError` with the file, the line of ``node`` (or ``line``) and ``field``."""
        if line is None and isinstance(node, dict):
            line = node.get(LINE_KEY)
        return InputError(msg, self.path, line, field)


_TIME_RE = re.compile(r"^\s*(\d{1,2}):(\d{2})(?::(\d{2}(?:\.\d*)?))?\s*$")


def parse_time(v, ctx: Context, node, field: str) -> float:
    """Seconds since midnight from a number or an ``"HH:MM[:SS]"`` string."""
    if isinstance(v, bool):
        raise ctx.err(f"expected a time (seconds or 'HH:MM[:SS]'), got {v!r}", node, field)
    if isinstance(v, (int, float)):
        if not _finite(v):
            raise ctx.err(f"time must be finite, got {v!r}", node, field)
        return float(v)
    if isinstance(v, str):
        m = _TIME_RE.match(v)
        if m:
            h, mi, s = int(m.group(1)), int(m.group(2)), float(m.group(3) or 0.0)
            if mi < 60 and s < 60:
                return 3600.0 * h + 60.0 * mi + s
    raise ctx.err(f"expected a time (seconds or 'HH:MM[:SS]'), got {v!r}", node, field)


def check_keys(d, allowed, ctx: Context, where: str, required=()) -> None:
    """``d`` must be a mapping with keys from ``allowed`` only and every key of ``required``."""
    if not isinstance(d, dict):
        raise ctx.err(f"expected a mapping, got {type(d).__name__}", field=where)
    for k in d:
        if k == LINE_KEY:
            continue
        if k not in allowed:
            raise ctx.err(f"unknown key {k!r} (allowed: {', '.join(sorted(map(str, allowed)))})", d,
                          f"{where}.{k}" if where else str(k))
    for k in required:
        if k not in d:
            raise ctx.err(f"missing key {k!r}", d, f"{where}.{k}" if where else str(k))


def _finite(v) -> bool:
    try:
        return math.isfinite(v)
    except OverflowError:  # an integer beyond any float
        return False


def number(v, ctx: Context, node, field, *, positive=False, nonneg=False, lo=None, hi=None) -> float:
    """``v`` as a finite float, optionally ``> 0``, ``>= 0`` or within ``[lo, hi]``."""
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not _finite(v):
        raise ctx.err(f"expected a finite number, got {v!r}", node, field)
    v = float(v)
    if positive and not v > 0:
        raise ctx.err(f"must be > 0, got {v}", node, field)
    if nonneg and v < 0:
        raise ctx.err(f"must be >= 0, got {v}", node, field)
    if lo is not None and v < lo or hi is not None and v > hi:
        raise ctx.err(f"must lie in [{lo}, {hi}], got {v}", node, field)
    return v


def integer(v, ctx: Context, node, field, *, lo=1, hi=None, limit: str = "") -> int:
    """``v`` as an integer ``>= lo`` (and ``<= hi``, ``limit`` naming that bound in the message)."""
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        want = "a positive integer" if lo == 1 else f"an integer >= {lo}"
        raise ctx.err(f"must be {want}, got {v!r}", node, field)
    if hi is not None and v > hi:
        raise ctx.err(f"must be at most {hi:,}{f' ({limit})' if limit else ''}, got {v:,}", node, field)
    return v


def points(v, ctx: Context, node, field, min_n) -> np.ndarray:
    """A list of at least ``min_n`` ``[x, y]`` points of finite numbers as an ``(n, 2)`` array."""
    if not isinstance(v, (list, tuple)):
        raise ctx.err(f"expected a list of [x, y] points, got {v!r}", node, field)
    pts = []
    for i, p in enumerate(v):
        if (not isinstance(p, (list, tuple)) or len(p) != 2
                or any(isinstance(c, bool) or not isinstance(c, (int, float)) or not _finite(c) for c in p)):
            raise ctx.err(f"point {i} must be [x, y] with finite numbers, got {p!r}", node, field)
        pts.append([float(p[0]), float(p[1])])
    if len(pts) < min_n:
        raise ctx.err(f"needs at least {min_n} points, got {len(pts)}", node, field)
    return np.array(pts, dtype=np.float64)


def xy(v, ctx: Context, node, field) -> np.ndarray:
    """One ``[x, y]`` point as a ``(2,)`` array."""
    return points([v], ctx, node, field, 1)[0]


def dataclass_from(d, cls, ctx: Context, where, ints=()):
    """An instance of the dataclass ``cls`` from the mapping ``d``: its keys are the field names, the values
    finite numbers (positive integers for the fields in ``ints``)."""
    names = {f.name for f in dataclasses.fields(cls)}
    check_keys(d, names, ctx, where)
    kw = {}
    for k, v in d.items():
        if k == LINE_KEY:
            continue
        if k in ints:
            kw[k] = integer(v, ctx, d, f"{where}.{k}")
        else:
            kw[k] = number(v, ctx, d, f"{where}.{k}")
    return cls(**kw)
