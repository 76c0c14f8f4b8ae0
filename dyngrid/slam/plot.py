"""Pictures of SLAM results: the map with the estimated trajectory (and odometry for comparison)."""

from __future__ import annotations

import numpy as np


def plot_slam(path, gridmap, poses, odom=None, title: str = "", loops=None, node_poses=None):
    """Save a PNG: ``gridmap`` (grey, may be None), trajectory ``poses`` (N, 3) in blue, ``odom`` in grey,
    optional loop-closure edges ``loops`` (E, 2) between ``node_poses`` (K, 3) in red."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 8), dpi=110)
    if gridmap is not None:
        img = np.where(np.isfinite(gridmap.prob), 1.0 - gridmap.prob, 0.8)
        ax.imshow(img, cmap="gray", vmin=0, vmax=1, origin="lower", extent=gridmap.extent,
                  interpolation="nearest")
    if odom is not None:
        ax.plot(odom[:, 0], odom[:, 1], color="0.6", lw=0.5, label="odometry")
    if loops is not None and node_poses is not None and len(loops):
        for a, b in loops:
            ax.plot(node_poses[[a, b], 0], node_poses[[a, b], 1], color="tab:red", lw=0.3, alpha=0.5)
    ax.plot(poses[:, 0], poses[:, 1], color="tab:blue", lw=0.7, label="SLAM")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="upper right", fontsize=8)
    if title:
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    from dyngrid.io.outputs import save_figure

    save_figure(fig, path)
    plt.close(fig)
