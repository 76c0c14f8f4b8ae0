"""Relation files of Kümmerle et al. (2009), "On measuring the accuracy of SLAM algorithms".

One relation per line: ``t1 t2 x y z roll pitch yaw`` — the robot pose at ``t2`` expressed in the robot
frame at ``t1`` (metres, radians).  ``t1``/``t2`` are the FLASER ``ipc_timestamp`` strings of the two scans;
z, roll and pitch are 0 for planar data and are ignored (but must parse as numbers).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dyngrid.errors import InputError
from dyngrid.io.numbers import NUMBER as _NUMBER
from dyngrid.limits import MAX_COORDINATE_M, MAX_TIMESTAMP_S

_FIELDS = ("t1", "t2", "x", "y", "z", "roll", "pitch", "yaw")


def stamp_to_us(s: str) -> int:
    """Timestamp string (seconds, decimal) → integer microseconds, without float rounding.

    ``"976052905.167303"`` → ``976052905167303``.  Digits beyond the sixth decimal are rounded half up.
    Raises ``ValueError`` for anything that is not a plain decimal number.
    """
    s = s.strip()
    neg = s.startswith("-")
    body = s[1:] if neg or s.startswith("+") else s
    if "e" in body.lower():
        return int(round(float(s) * 1e6))
    whole, _, frac = body.partition(".")
    if not (whole.isdigit() or (whole == "" and frac)) or (frac and not frac.isdigit()):
        raise ValueError(f"not a decimal timestamp: {s!r}")
    frac7 = (frac + "0000000")[:7]
    us = int(whole or "0") * 1_000_000 + int(frac7[:6]) + (1 if int(frac7[6]) >= 5 else 0)
    return -us if neg else us


def seconds_to_us(t) -> np.ndarray:
    """Float seconds → int64 microseconds (nearest)."""
    t = np.asarray(t, dtype=np.float64)
    whole = np.floor(t)
    return whole.astype(np.int64) * 1_000_000 + np.rint((t - whole) * 1e6).astype(np.int64)


@dataclass(frozen=True)
class Relations:
    """Reference relations δ*_ij.

    Attributes
    ----------
    t1, t2 : list of str
        Timestamp strings as in the file.
    t1_us, t2_us : (M,) int64
        The same in integer microseconds (for exact matching).
    delta : (M, 3) float64
        ``(x [m], y [m], yaw [rad])`` of pose(t2) in the frame of pose(t1).
    source : str or None
    """

    t1: list
    t2: list
    t1_us: np.ndarray
    t2_us: np.ndarray
    delta: np.ndarray
    source: str | None = None

    def __len__(self) -> int:
        return int(self.delta.shape[0])


def read_relations(path) -> Relations:
    """Read a relation file; ``#`` comments and blank lines are skipped.

    Raises
    ------
    InputError
        For a line with the wrong number of fields or a field that is not a number (names file, line, field).
    """
    path = Path(path)
    t1, t2, rows = [], [], []
    with open(path, "r", encoding="utf-8", errors="replace") as fh:
        for lineno, line in enumerate(fh, 1):
            s = line.strip()
            if not s or s.startswith("#"):
                continue
            parts = s.split()
            if len(parts) != 8:
                raise InputError(f"expected 8 fields 't1 t2 x y z roll pitch yaw', got {len(parts)}",
                                 path, lineno, "relation")
            vals = []
            for name, tok in zip(_FIELDS, parts):
                try:
                    v = float(tok)
                    if not _NUMBER.match(tok) and np.isfinite(v):
                        raise ValueError(tok)
                except ValueError:
                    raise InputError(f"not a number: {tok!r}", path, lineno, name) from None
                if not np.isfinite(v):
                    raise InputError(f"not a finite number: {tok!r}", path, lineno, name)
                vals.append(v)
            for name, tok, v in (("t1", parts[0], vals[0]), ("t2", parts[1], vals[1])):
                try:
                    stamp_to_us(tok)
                except ValueError:
                    raise InputError(f"not a decimal timestamp: {tok!r}", path, lineno, name) from None
                if not abs(v) <= MAX_TIMESTAMP_S:
                    raise InputError(f"{tok} is not a time in seconds (|t| <= {MAX_TIMESTAMP_S:g})", path, lineno,
                                     name)
            for name, v in (("x", vals[2]), ("y", vals[3]), ("z", vals[4])):
                if abs(v) > MAX_COORDINATE_M:
                    raise InputError(f"beyond ±{MAX_COORDINATE_M:g} m (dyngrid.limits.MAX_COORDINATE_M)", path,
                                     lineno, name)
            t1.append(parts[0])
            t2.append(parts[1])
            rows.append((vals[2], vals[3], vals[7]))
    delta = np.asarray(rows, dtype=np.float64).reshape(-1, 3)
    return Relations(t1=t1, t2=t2, t1_us=np.array([stamp_to_us(s) for s in t1], dtype=np.int64),
                     t2_us=np.array([stamp_to_us(s) for s in t2], dtype=np.int64), delta=delta,
                     source=str(path))


def write_relations(path, t1, t2, delta) -> None:
    """Write relations; ``t1``/``t2`` are strings (written verbatim) or floats (written with 6 decimals)."""
    from dyngrid.io.outputs import atomic_open

    delta = np.asarray(delta, dtype=np.float64).reshape(-1, 3)
    with atomic_open(path, "w", encoding="utf-8") as fh:
        for a, b, d in zip(t1, t2, delta):
            sa = a if isinstance(a, str) else f"{a:.6f}"
            sb = b if isinstance(b, str) else f"{b:.6f}"
            fh.write(f"{sa} {sb} {d[0]:.6f} {d[1]:.6f} 0.000000 0.000000 0.000000 {d[2]:.6f}\n")
