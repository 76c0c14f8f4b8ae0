"""Pictures of a dynamic occupancy grid: stationary occupancy and mean holding times, side by side."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def show_dynamic(npz_path, out_png, title: str | None = None, dynamic_threshold: float | None = None) -> Path:
    """Draw a learned dynamic grid (``.npz``) to a PNG.

    Panels: stationary occupancy ``q_e / (q_e + q_x)`` (white free, black occupied, grey never observed),
    mean free holding time ``1/q_e`` and mean occupied holding time ``1/q_x`` in hours (log colour scale,
    observed cells only), and the dynamic cells (:meth:`DynamicGrid.dynamic_mask`) outlined in red on the
    first panel.  The default title names the cell model and its bytes per cell.

    Returns the path written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    from dyngrid.hmm.dynamic_grid import DEFAULT_FLIP_RATE, load_dynamic

    dg = load_dynamic(npz_path)
    seen = dg.observations > 0
    pi = np.where(seen, dg.stationary, np.nan)
    free_h, occ_h = dg.holding_times()
    free_h = np.where(seen, free_h / 3600.0, np.nan)
    occ_h = np.where(seen, occ_h / 3600.0, np.nan)
    h, w = dg.shape
    ext = dg.gridmap(dg.occupancy).extent
    aspect = h / max(w, 1)
    fig, axes = plt.subplots(1, 3, figsize=(15, 1.2 + 4.6 * aspect), dpi=110)
    grey = plt.get_cmap("gray_r").with_extremes(bad="0.75")
    im0 = axes[0].imshow(pi, cmap=grey, vmin=0, vmax=1, origin="lower", extent=ext, interpolation="nearest")
    mask = dg.dynamic_mask(DEFAULT_FLIP_RATE if dynamic_threshold is None else dynamic_threshold)
    if mask.any():
        axes[0].contour(mask.astype(float), levels=[0.5], colors="red", linewidths=0.5, origin="lower",
                        extent=ext)
    axes[0].set_title(f"stationary occupancy ({int(mask.sum())} dynamic cells outlined)", fontsize=9)
    fig.colorbar(im0, ax=axes[0], fraction=0.046, pad=0.02)
    vals = np.concatenate([free_h[np.isfinite(free_h)], occ_h[np.isfinite(occ_h)]])
    lo = max(float(np.nanmin(vals)) if vals.size else 1e-3, 1e-3)
    hi = max(float(np.nanmax(vals)) if vals.size else 1.0, lo * 10)
    cmap = plt.get_cmap("viridis").with_extremes(bad="0.75")
    for ax, arr, name in ((axes[1], free_h, "mean free holding time 1/q_e [h]"),
                          (axes[2], occ_h, "mean occupied holding time 1/q_x [h]")):
        im = ax.imshow(arr, cmap=cmap, norm=LogNorm(lo, hi), origin="lower", extent=ext, interpolation="nearest")
        ax.set_title(name, fontsize=9)
        fig.colorbar(im, ax=ax, fraction=0.046, pad=0.02)
    for ax in axes:
        ax.set_xlabel("x [m]")
    axes[0].set_ylabel("y [m]")
    bpc = dg.bytes_per_cell()
    model = (f"model periodic, {bpc['periodic']:.0f} bytes/cell + rates {bpc['hmm']:.0f}" if dg.periodic is not None
             else f"model hmm, {bpc['hmm']:.0f} bytes/cell")
    fig.suptitle(title or f"{Path(npz_path).name} ({dg.method}, {dg.resolution:g} m; {model})", fontsize=10)
    fig.tight_layout()
    out = Path(out_png)
    from dyngrid.io.outputs import save_figure

    save_figure(fig, out)
    plt.close(fig)
    return out
