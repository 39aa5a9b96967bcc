"""A reconstructed scene mesh against the true surfaces: accuracy, completeness, F-score.

The measures of multi-view stereo benchmarks (Tanks and Temples, ETH3D): points sampled on the
reconstruction are *accurate* within tau of the true surface, true points are *complete* within
tau of the reconstruction; the F-score is their harmonic mean, and the Chamfer distance the mean
of both nearest distances. The truth is restricted to what the cameras could see (``seen_by``).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def sample_mesh(vertices: np.ndarray, faces: np.ndarray, n: int, seed: int = 0) -> np.ndarray:
    """n points drawn uniformly over a triangle mesh's area (trimesh's sampler)."""
    import trimesh

    pts, _ = trimesh.sample.sample_surface(trimesh.Trimesh(vertices, faces, process=False), n, seed=seed)
    return np.asarray(pts)


def seen_by(points: np.ndarray, depths: list[np.ndarray], world_from_cam: np.ndarray, K: np.ndarray,
            tol: float = 0.02) -> np.ndarray:
    """How many of the cameras see each point: inside the image, in front, and at the depth the
    camera's true depth map [H, W] has there (not hidden), within ``tol`` of it (relative)."""
    count = np.zeros(len(points), int)
    for d, m in zip(depths, world_from_cam):
        cfw = np.linalg.inv(m)
        X = points @ cfw[:3, :3].T + cfw[:3, 3]
        z = X[:, 2]
        H, W = d.shape
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.floor(X[:, 0] / z * K[0, 0] + K[0, 2])
            v = np.floor(X[:, 1] / z * K[1, 1] + K[1, 2])
        ok = (z > 0) & (u >= 0) & (u < W) & (v >= 0) & (v < H)
        at = np.full(len(z), np.inf)
        at[ok] = d[v[ok].astype(int), u[ok].astype(int)]
        count += (ok & (np.abs(at - z) <= tol * z)).astype(int)
    return count


def surface_scores(pred_points: np.ndarray, true_points: np.ndarray, taus=(0.05, 0.10)) -> dict[str, float]:
    """Chamfer distance, median accuracy and completeness (all in the points' units x 100, i.e.
    cm for metres), and precision, recall and F-score at each tau."""
    if not len(pred_points) or not len(true_points):
        return {"chamfer_cm": float("nan"), **{f"F@{round(100 * t)}cm": 0.0 for t in taus}}
    acc, _ = cKDTree(true_points).query(pred_points, workers=-1)
    comp, _ = cKDTree(pred_points).query(true_points, workers=-1)
    out = {"chamfer_cm": 50 * (acc.mean() + comp.mean()), "accuracy_cm": 100 * float(np.median(acc)),
           "completeness_cm": 100 * float(np.median(comp))}
    for t in taus:
        p, r = float((acc < t).mean()), float((comp < t).mean())
        out[f"P@{round(100 * t)}cm"], out[f"R@{round(100 * t)}cm"] = p, r
        out[f"F@{round(100 * t)}cm"] = 2 * p * r / (p + r) if p + r > 0 else 0.0
    return out
