"""A picture of the scene mesh and the camera path: top view and side view (matplotlib)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..atomic import atomic_path


def plot_scene(verts: np.ndarray, faces: np.ndarray, world_from_cam: np.ndarray, points: np.ndarray | None,
               path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.tri import Triangulation

    c = world_from_cam[:, :3, 3]
    fwd = world_from_cam[:, :3, 2]
    span = max(np.ptp(c, axis=0).max(), np.ptp(verts[:, :2], axis=0).max() * 0.2, 1e-6)
    fig, (top, side) = plt.subplots(1, 2, figsize=(12, 5))
    tri = Triangulation(verts[:, 0], verts[:, 1], faces)
    m = top.tripcolor(tri, verts[:, 2], shading="gouraud", cmap="terrain")
    fig.colorbar(m, ax=top, label="ground height (SfM units)")
    if points is not None and len(points):
        top.scatter(points[:, 0], points[:, 1], s=0.3, c="k", alpha=0.3)
    top.plot(c[:, 0], c[:, 1], "r-", lw=1.5, label="camera path")
    step = max(1, len(c) // 15)
    top.quiver(c[::step, 0], c[::step, 1], fwd[::step, 0], fwd[::step, 1], color="r", scale=12, width=0.004)
    top.set_aspect("equal")
    top.set_title("top view (x, y): ground mesh, sparse points, cameras")
    top.legend(loc="upper right")
    # side view along the main direction of the camera path
    d = c[-1, :2] - c[0, :2]
    d = d / np.linalg.norm(d) if np.linalg.norm(d) > 1e-9 else np.array([1.0, 0.0])
    along = lambda p: p[:, :2] @ d  # noqa: E731
    near = np.abs(verts[:, :2] @ np.array([-d[1], d[0]]) - c[:, :2].mean(0) @ np.array([-d[1], d[0]])) < span
    side.scatter(along(verts[near]), verts[near, 2], s=1, c="tab:green", label="ground mesh (near the path)")
    side.plot(along(c), c[:, 2], "r.-", label="camera centres")
    side.axhline(0, color="k", lw=0.5)
    side.set_aspect("equal")
    side.set_xlabel("along the path")
    side.set_ylabel("z (up)")
    side.set_title("side view: cameras above the ground")
    side.legend(loc="upper right")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=90)
    plt.close(fig)
