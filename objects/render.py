"""Draw what the solver sees: the zero level set of a GP surface coloured by its posterior
variance, with the training points (like the paper's Figs. 5 and 6)."""

from __future__ import annotations

import numpy as np

from graspdb.objects.gp import GPSurface, fibonacci_sphere


def level_set_points(gp: GPSurface, n: int = 6000, iterations: int = 40) -> np.ndarray:
    """Points on g = 0: rays from the centre, each projected by Newton steps along ∇g."""
    q = gp.project(gp.centre + fibonacci_sphere(n) * gp.axes, iterations)
    return q[np.abs(gp.g(q)) < 1e-6]


def render_gp(gp: GPSurface, out_png, title: str = "") -> dict:
    """Three views of the level set (colour: posterior variance / λ²) and training points."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pts = level_set_points(gp)
    var = gp.variance(pts) / gp.lam ** 2
    surf = gp.labels == 0
    fig = plt.figure(figsize=(13, 4.6))
    for k, (elev, azim) in enumerate([(20, 30), (20, 210), (80, 0)]):
        ax = fig.add_subplot(1, 3, k + 1, projection="3d")
        sc = ax.scatter(*pts.T, c=var, s=2, cmap="viridis", vmin=0, vmax=max(var.max(), 1e-9))
        ax.scatter(*gp.points[surf].T, c="red", s=6, label="surface training points")
        ax.view_init(elev=elev, azim=azim)
        r = gp.bounding_radius
        for setlim, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), gp.centre):
            setlim(c - r, c + r)
        ax.set_box_aspect((1, 1, 1))
        ax.set_xlabel("x (m)"), ax.set_ylabel("y (m)"), ax.set_zlabel("z (m)")
    fig.colorbar(sc, ax=fig.axes, shrink=0.7, label="posterior variance / λ²")
    fig.axes[0].legend(loc="upper left", fontsize=8)
    fig.suptitle(title or f"{gp.name}: zero level set, object frame")
    fig.savefig(out_png, dpi=90)
    plt.close(fig)
    return {"level_set_points": int(len(pts)), "max_relative_variance": float(var.max())}
