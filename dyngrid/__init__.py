"""dyngrid: lifelong 2D-laser localization in changing environments.

Dynamic occupancy grids (one two-state hidden Markov model per cell) and the RBPF-HMM localizer of
Tipaldi, Meyer-Delius & Burgard, "Lifelong localization in changing environments", IJRR 32(14), 2013,
with the MCL baselines, occupancy mapping, SLAM and the relative-pose benchmark metric.

Importing the package is cheap: numba kernels compile (or load from cache) only when first called.
"""

__version__ = "0.1.0"


def _numba_cache_dir() -> None:
    """Point numba's on-disk kernel cache at a directory named after the state of *all* dyngrid sources.

    numba keys a cached kernel on its own file only: a kernel in ``sensors/beam.py`` that inlines the ray
    caster of ``grid/raycast.py`` keeps loading the old caster after ``raycast.py`` changes.  Keying the
    whole cache on every source file's size and mtime makes any edit (or upgrade) recompile everything
    once.  Skipped when ``NUMBA_CACHE_DIR`` is set, when numba is already imported (too late to redirect),
    or when the cache directory cannot be created; the newest few directories are kept, older ones pruned.
    """
    import hashlib
    import os
    import shutil
    import sys
    from pathlib import Path

    if "NUMBA_CACHE_DIR" in os.environ or "numba" in sys.modules:
        return
    root = Path(__file__).resolve().parent
    h = hashlib.sha1()
    try:
        for p in sorted(root.rglob("*.py")):
            st = p.stat()
            h.update(f"{p.relative_to(root)}:{st.st_size}:{st.st_mtime_ns};".encode())
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "dyngrid" / "numba"
        here = base / h.hexdigest()[:16]
        here.mkdir(parents=True, exist_ok=True)
    except OSError:
        return
    os.environ["NUMBA_CACHE_DIR"] = str(here)
    try:
        old = sorted((d for d in base.iterdir() if d.is_dir() and d != here), key=lambda d: d.stat().st_mtime)
        for d in old[:-3]:
            shutil.rmtree(d, ignore_errors=True)
    except OSError:
        pass


_numba_cache_dir()

from dyngrid.errors import DyngridError, InputError  # noqa: F401
