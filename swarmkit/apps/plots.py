"""Top-down path plots like the thesis's Fig. 4.3: obstacles, waypoints, each agent's path."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from swarmkit.core.files import atomic_path


def plot_paths(world, ep, w: int, path: Path, title: str = "") -> None:
    """Episode ``w`` of ``ep`` (an evaluation's Episodes) drawn from above: the columns
    and waypoints that world flew, and each agent's path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    fig, ax = plt.subplots(figsize=(6.5, 6.5))
    lo, hi = world.bounds_lo, world.bounds_hi
    ax.add_patch(plt.Rectangle(lo[:2], *(hi[:2] - lo[:2]), fill=False, ec="0.5", ls="--", lw=0.8))
    positions = ep.positions[: ep.length[w] + 1, w]
    scene = ep.scene
    if world.columns is not None:
        columns = scene["columns"][w if len(scene["columns"]) > 1 else 0]
        for x, y, r, *_ in columns:
            if r > 0:
                ax.add_patch(Circle((x, y), r, color="0.3"))
    elif world.mesh is not None:
        v = np.asarray(world.mesh.vertices)
        ax.plot(v[:, 0], v[:, 1], ",", color="0.3")
    k_w = int(scene["n_waypoints"][w])
    track = zip(scene["wp_position"][w, :k_w], scene["wp_normal"][w, :k_w], scene["wp_radius"][w])
    for k, (c, n, r) in enumerate(track):
        side = np.array([-n[1], n[0]])
        side = side / max(np.linalg.norm(side), 1e-9)
        a, b = c[:2] - r * side, c[:2] + r * side
        ax.plot([a[0], b[0]], [a[1], b[1]], "g-", lw=3)
        ax.annotate(str(k + 1), c[:2], textcoords="offset points", xytext=(4, 4), color="g")
    for a in range(positions.shape[1]):
        p = positions[:, a]
        ax.plot(p[:, 0], p[:, 1], lw=1.2, label=f"agent {a}")
        ax.plot(p[0, 0], p[0, 1], "o", ms=4, color=ax.lines[-1].get_color())
    ax.set_aspect("equal")
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title)
    ax.legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100)
    plt.close(fig)
