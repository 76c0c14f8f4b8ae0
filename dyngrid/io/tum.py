"""TUM RGB-D trajectory files (``timestamp x y z qx qy qz qw``), as read by ``evo`` and most SLAM tools.

dyngrid's poses are planar: written with ``z = 0`` and a rotation about z; on reading, roll and pitch are
ignored (yaw extracted from the quaternion).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dyngrid.errors import InputError
from dyngrid.io.numbers import NUMBER as _NUMBER
from dyngrid.limits import MAX_COORDINATE_M, MAX_TIMESTAMP_S
from dyngrid.geometry import quat_from_yaw, yaw_from_quat


def write_tum(path: str | Path, timestamps, poses, header: str | None = None):
    """Write planar poses ``(N, 3)`` [m, m, rad] at ``timestamps`` ``(N,)`` [s] as a TUM file."""
    t = np.asarray(timestamps, dtype=np.float64).reshape(-1)
    p = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    if t.size != p.shape[0]:
        raise ValueError(f"{t.size} timestamps but {p.shape[0]} poses")
    q = quat_from_yaw(p[:, 2])
    from dyngrid.io.outputs import atomic_open

    with atomic_open(path, "w") as fh:
        if header:
            for ln in header.splitlines():
                fh.write(f"# {ln}\n")
        for i in range(t.size):
            fh.write(f"{t[i]:.6f} {p[i, 0]:.6f} {p[i, 1]:.6f} 0.000000 "
                     f"{q[i, 0]:.9f} {q[i, 1]:.9f} {q[i, 2]:.9f} {q[i, 3]:.9f}\n")


def read_tum(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a TUM file; returns ``(timestamps (N,), poses (N, 3))`` with yaw from the quaternion."""
    ts, rows = [], []
    with open(path, encoding="ascii", errors="replace") as fh:
        for lineno, raw in enumerate(fh, 1):
            s = raw.strip()
            if not s or s.startswith("#"):
                continue
            tok = s.replace(",", " ").split()
            if len(tok) != 8:
                raise InputError(f"expected 8 fields 'timestamp x y z qx qy qz qw', got {len(tok)}", path,
                                 lineno)
            try:
                vals = [float(v) for v in tok]
                if not all(_NUMBER.match(v) or not np.isfinite(float(v)) for v in tok):
                    raise ValueError  # 9_7_6: float() takes it; no TUM writer does
            except ValueError:
                bad = next(v for v in tok if not _isfloat(v))
                names = "timestamp x y z qx qy qz qw".split()
                raise InputError(f"not a number: {bad!r}", path, lineno, names[tok.index(bad)]) from None
            if not np.all(np.isfinite(vals)):
                raise InputError("non-finite value", path, lineno)
            if not abs(vals[0]) <= MAX_TIMESTAMP_S:
                raise InputError(f"{tok[0]} is not a time in seconds (|t| <= {MAX_TIMESTAMP_S:g})", path, lineno,
                                 "timestamp")
            if max(abs(vals[1]), abs(vals[2]), abs(vals[3])) > MAX_COORDINATE_M:
                raise InputError(f"a coordinate is beyond ±{MAX_COORDINATE_M:g} m (dyngrid.limits.MAX_COORDINATE_M)",
                                 path, lineno, "x y z")
            qn = np.linalg.norm(vals[4:8])
            if not (0.9 < qn < 1.1):
                raise InputError(f"quaternion norm {qn:.3f} is not 1", path, lineno, "qx qy qz qw")
            ts.append(vals[0])
            rows.append(vals)
    if not rows:
        raise InputError("no poses in file", path)
    a = np.array(rows)
    poses = np.stack([a[:, 1], a[:, 2], yaw_from_quat(a[:, 4:8] / np.linalg.norm(a[:, 4:8], axis=1)[:, None])],
                     axis=1)
    return np.array(ts), poses


def _isfloat(v: str) -> bool:
    try:
        return bool(_NUMBER.match(v)) or not np.isfinite(float(v))
    except ValueError:
        return False
