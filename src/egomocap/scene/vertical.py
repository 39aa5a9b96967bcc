"""Gravity from the scene's vertical lines: their common vanishing direction, over every frame.

Door frames, walls, poles, tree trunks and people stand vertical. A line segment in an image
lies, with the camera centre, in a plane whose normal (in the world, through the frame's
rotation) is perpendicular to the segment's 3D direction; every vertical segment of every frame
therefore has a normal perpendicular to up. RANSAC over pairs of segments (up = n1 x n2), within
``MAX_FROM_PRIOR_DEG`` of the cameras' mean up-vector (cameras are held roughly upright, which
keeps the horizontal vanishing points out), scored by the segments within ``INLIER_DEG``; then up
is the normals' least-squares null direction over the inliers. Segments on people are masked out.

This is what fixes the pitch in a world without parallax: the partner's image says little about
it (at one pitch, a nearer partner seen from higher looks the same).
"""

from __future__ import annotations

import cv2
import numpy as np

MIN_LENGTH_FRACTION = 0.05  # of the image diagonal
MAX_SEGMENTS_PER_FRAME = 60
MAX_FROM_PRIOR_DEG = 30.0
INLIER_DEG = 1.0
RANSAC_ITERATIONS = 2000
MIN_INLIERS = 20
MIN_FRAMES = 3


def segment_normals(image: np.ndarray, mask: np.ndarray | None, K: np.ndarray, world_from_cam: np.ndarray,
                    lsd=None) -> np.ndarray:
    """World normals [N, 3] of the planes through the camera and this frame's long segments."""
    g = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
    lsd = lsd or cv2.createLineSegmentDetector()
    lines = lsd.detect(g)[0]
    if lines is None:
        return np.zeros((0, 3))
    seg = lines.reshape(-1, 4).astype(np.float64)
    h, w = g.shape[:2]
    length = np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1])
    keep = length >= MIN_LENGTH_FRACTION * np.hypot(w, h)
    if mask is not None:
        mid = ((seg[:, :2] + seg[:, 2:]) / 2).astype(int)
        mid[:, 0] = np.clip(mid[:, 0], 0, w - 1)
        mid[:, 1] = np.clip(mid[:, 1], 0, h - 1)
        keep &= mask[mid[:, 1], mid[:, 0]] > 0
    seg = seg[keep][np.argsort(-length[keep])][:MAX_SEGMENTS_PER_FRAME]
    if len(seg) == 0:
        return np.zeros((0, 3))
    Kinv = np.linalg.inv(K)
    a = np.c_[seg[:, :2], np.ones(len(seg))] @ Kinv.T
    b = np.c_[seg[:, 2:], np.ones(len(seg))] @ Kinv.T
    n = np.cross(a, b)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return n @ world_from_cam[:3, :3].T


def vertical_direction(images: list[np.ndarray], masks: list[np.ndarray | None], K: np.ndarray,
                       world_from_cam: np.ndarray, prior_up: np.ndarray, seed: int = 0
                       ) -> tuple[np.ndarray | None, int, int]:
    """Up from the vertical lines of all frames, or None; the inlier segments and their frames."""
    lsd = cv2.createLineSegmentDetector()
    normals, frame_of = [], []
    for t, (img, m) in enumerate(zip(images, masks)):
        n = segment_normals(img, m, K, world_from_cam[t], lsd)
        normals.append(n)
        frame_of += [t] * len(n)
    if not normals:
        return None, 0, 0
    N = np.concatenate(normals)
    frame_of = np.asarray(frame_of)
    if len(N) < MIN_INLIERS:
        return None, 0, 0
    prior_up = prior_up / np.linalg.norm(prior_up)
    cos_prior = np.cos(np.radians(MAX_FROM_PRIOR_DEG))
    tol = np.sin(np.radians(INLIER_DEG))
    rng = np.random.default_rng(seed)
    best, best_count = None, 0
    for _ in range(RANSAC_ITERATIONS):
        i, j = rng.choice(len(N), 2, replace=False)
        u = np.cross(N[i], N[j])
        norm = np.linalg.norm(u)
        if norm < 1e-6:
            continue
        u /= norm
        if u @ prior_up < 0:
            u = -u
        if u @ prior_up < cos_prior:
            continue
        count = int((np.abs(N @ u) < tol).sum())
        if count > best_count:
            best, best_count = u, count
    if best is None or best_count < MIN_INLIERS:
        return None, best_count, 0
    inl = np.abs(N @ best) < tol
    u = np.linalg.svd(N[inl], full_matrices=False)[2][-1]  # the direction most perpendicular to every inlier normal
    if u @ prior_up < 0:
        u = -u
    inl = np.abs(N @ u) < tol
    frames = len(np.unique(frame_of[inl]))
    if inl.sum() < MIN_INLIERS or frames < MIN_FRAMES:
        return None, int(inl.sum()), frames
    return u, int(inl.sum()), frames
