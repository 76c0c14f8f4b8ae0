"""Pictures of session maps side by side (like the top row of Fig. 6 of Tipaldi et al. 2013)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from dyngrid.errors import InputError


def expand_inputs(paths) -> list[tuple[Path, str, list | None]]:
    """Map files, titles and robot routes (or None) from map YAMLs, ``manifest.json`` files or output
    directories (all sessions)."""
    out = []
    for p in map(Path, paths):
        man = p / "manifest.json" if p.is_dir() else p if p.name.endswith(".json") else None
        if man is not None:
            if not man.exists():
                raise InputError("no manifest.json here (not a simulator output directory?)", man)
            try:
                m = json.loads(man.read_text())
                for s in m["sessions"]:
                    title = s["start"]
                    if "parked_cars" in s and m.get("spots"):
                        title += f" · {s['parked_cars']} cars"
                    out.append((man.parent / s["map"], title, s.get("route")))
            except (json.JSONDecodeError, KeyError, TypeError) as err:
                raise InputError(f"not a dyngrid simulator manifest ({err})", man) from None
        else:
            out.append((p, p.stem, None))
    if not out:
        raise InputError("nothing to show")
    return out


def show_maps(paths, out, titles=None, columns: int | None = None, dpi: int = 110, routes: bool = False):
    """Draw occupancy maps side by side into a PNG.

    Parameters
    ----------
    paths : list of str or Path
        map_server YAML files, simulator ``manifest.json`` files or output directories.
    out : str or Path
        PNG file to write.
    titles : list of str, optional
        One per map (default: session hour and parked cars, or the file name).
    columns : int, optional
        Maps per row (default: all in one row up to 6, else 6 per row).
    routes : bool
        Draw each session's robot route (from the manifest) over its map.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from dyngrid.io.mapserver import load_map

    items = expand_inputs(paths)
    if titles is not None:
        if len(titles) != len(items):
            raise InputError(f"{len(titles)} titles for {len(items)} maps")
        items = [(p, t, r) for (p, _, r), t in zip(items, titles)]
    maps = [load_map(p) for p, _, _ in items]
    n = len(maps)
    cols = columns or min(n, 6)
    rows = int(math.ceil(n / cols))
    w0, h0 = maps[0].width * maps[0].resolution, maps[0].height * maps[0].resolution
    cell_w = 2.4
    cell_h = cell_w * h0 / w0 + 0.35
    fig, axes = plt.subplots(rows, cols, figsize=(cell_w * cols, cell_h * rows), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, gm, (_, title, route) in zip(axes.ravel(), maps, items):
        img = np.where(np.isfinite(gm.prob), 1.0 - gm.prob, 0.8)
        ax.imshow(img, origin="lower", cmap="gray", vmin=0.0, vmax=1.0, extent=gm.extent,
                  interpolation="nearest")
        if routes and route:
            r = np.asarray(route, dtype=float)
            ax.plot(r[:, 0], r[:, 1], "-", color="tab:red", lw=0.8)
            ax.plot(r[:1, 0], r[:1, 1], "o", color="tab:red", ms=3)
        ax.set_title(title, fontsize=9)
    fig.tight_layout(pad=0.3)
    out = Path(out)
    from dyngrid.io.outputs import save_figure

    save_figure(fig, out, dpi=dpi)
    plt.close(fig)
    return out
