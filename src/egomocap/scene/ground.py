"""The ground plane (RANSAC on the SfM points) and the gravity alignment of the world.

The ground is the plane with the most inliers among those whose normal lies within
``MAX_TILT_DEG`` of the cameras' mean up-vector: a head-mounted camera is held roughly upright,
so this prior keeps a large wall or facade from winning. The inlier threshold is a fraction of
the median camera-to-point distance, since the SfM scale is unknown. The normal points to the
side the cameras are on.

Alignment: the world is rotated so that the ground normal is +Z (or the cameras' mean up-vector
when no ground is found) and translated so that the ground passes through z = 0 below the first
camera. Rotation and translation only: the SfM frame's unknown scale is kept, since the fitting
solves it.
"""

from __future__ import annotations

import numpy as np

MAX_TILT_DEG = 30.0
INLIER_FRACTION = 0.01  # inlier distance, as a fraction of the median camera-to-point distance
RANSAC_ITERATIONS = 2000
MIN_INLIERS = 30
MAX_DEPTH_CAMERAS = 100  # cameras the median camera-to-point distance is taken over


def camera_up(world_from_cam: np.ndarray) -> np.ndarray:
    """Mean up-vector of OpenCV cameras (image up is -y) in the world, unit length."""
    up = -world_from_cam[:, :3, 1].mean(0)
    return up / np.linalg.norm(up)


def fit_ground(points: np.ndarray, world_from_cam: np.ndarray, seed: int = 0
               ) -> tuple[np.ndarray | None, np.ndarray, float]:
    """Plane (n, d) with n . x + d = 0, n towards the cameras (None if none), inliers, threshold."""
    rng = np.random.default_rng(seed)
    up = camera_up(world_from_cam)
    centres = world_from_cam[:, :3, 3]
    # every camera up to MAX_DEPTH_CAMERAS, evenly spaced beyond: all 600 of a long clip's cameras made a
    # [46,000, 600, 3] array; every sixth moved the median by at most 0.01% (docs/decisions.md)
    step = -(-len(centres) // MAX_DEPTH_CAMERAS)
    depth = np.median(np.linalg.norm(points[:, None] - centres[::step][None], axis=-1))
    tau = INLIER_FRACTION * depth
    cos_max = np.cos(np.radians(MAX_TILT_DEG))
    best, best_count = None, 0
    n_pts = len(points)
    if n_pts < 3:
        return None, np.zeros(n_pts, bool), tau
    for _ in range(RANSAC_ITERATIONS):
        a, b, c = points[rng.choice(n_pts, 3, replace=False)]
        n = np.cross(b - a, c - a)
        norm = np.linalg.norm(n)
        if norm < 1e-12:
            continue
        n /= norm
        if n @ up < 0:
            n = -n
        if n @ up < cos_max:
            continue
        d = -n @ a
        count = int((np.abs(points @ n + d) < tau).sum())
        if count > best_count:
            best, best_count = (n, d), count
    if best is None or best_count < MIN_INLIERS:
        return None, np.zeros(n_pts, bool), tau
    n, d = best
    inliers = np.abs(points @ n + d) < tau
    # refine on the inliers (least squares), keep the orientation towards the cameras
    p = points[inliers]
    c = p.mean(0)
    n = np.linalg.svd(p - c, full_matrices=False)[2][-1]  # full: an [M, M] U, 29 s and GBs on a 600-frame clip
    if n @ up < 0:
        n = -n
    d = -n @ c
    inliers = np.abs(points @ n + d) < tau
    if np.median(centres @ n + d) < 0:  # cameras below the "ground": it is a ceiling
        n, d = -n, -d
    return np.concatenate([n, [d]]), inliers, tau


def rotation_to_z(n: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector n to +Z."""
    z = np.array([0.0, 0.0, 1.0])
    v = np.cross(n, z)
    s, c = np.linalg.norm(v), float(n @ z)
    if s < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx * ((1 - c) / s**2)


def gravity_alignment(plane: np.ndarray | None, world_from_cam: np.ndarray) -> np.ndarray:
    """4x4 ``aligned_from_sfm``: ground normal (or camera up) to +Z, ground to z = 0."""
    n = plane[:3] if plane is not None else camera_up(world_from_cam)
    R = rotation_to_z(n)
    T = np.eye(4)
    T[:3, :3] = R
    if plane is not None:
        # the ground point below the first camera goes to the origin
        foot = world_from_cam[0, :3, 3] - (plane[:3] @ world_from_cam[0, :3, 3] + plane[3]) * plane[:3]
        T[:3, 3] = -R @ foot
    else:
        T[:3, 3] = -R @ world_from_cam[0, :3, 3]  # no ground: the first camera is the origin
    return T


def transform_plane(plane: np.ndarray, aligned_from_sfm: np.ndarray) -> np.ndarray:
    R, t = aligned_from_sfm[:3, :3], aligned_from_sfm[:3, 3]
    n = R @ plane[:3]
    return np.concatenate([n, [plane[3] - n @ t]])
