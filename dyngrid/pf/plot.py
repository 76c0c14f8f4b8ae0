"""Pictures of localization runs: the map, the estimated trajectory and the reference (matplotlib, Agg)."""

from __future__ import annotations

import numpy as np


def plot_trajectory(gridmap, estimate, reference, path, title: str | None = None, extra=None) -> None:
    """Draw ``gridmap`` with the estimated poses ``(N, 3)`` and optional reference poses to ``path`` (PNG).

    ``extra``: optional list of ``(poses, label, style)`` to draw too (e.g. raw odometry).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    img = np.where(np.isfinite(gridmap.prob), 1.0 - gridmap.prob, 0.8)
    fig, ax = plt.subplots(figsize=(8, 8 * gridmap.height / max(gridmap.width, 1) + 0.6), dpi=110)
    ax.imshow(img, cmap="gray", vmin=0, vmax=1, origin="lower", extent=gridmap.extent, interpolation="nearest")
    for poses, label, style in (extra or []):
        ax.plot(poses[:, 0], poses[:, 1], style, lw=0.8, label=label)
    if reference is not None:
        r = np.asarray(reference)
        ok = np.all(np.isfinite(r), axis=1)
        ax.plot(r[ok, 0], r[ok, 1], ".", ms=2.5, color="tab:green", label="reference")
    e = np.asarray(estimate)
    ax.plot(e[:, 0], e[:, 1], "-", lw=0.8, color="tab:red", label="estimate")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    if title:
        ax.set_title(title)
    ax.legend(loc="best", fontsize=8)
    ax.set_aspect("equal")
    fig.tight_layout()
    from dyngrid.io.outputs import save_figure

    save_figure(fig, path)
    plt.close(fig)
