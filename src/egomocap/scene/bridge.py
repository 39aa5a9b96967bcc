"""Frames the camera stage left out, posed by a homography to a posed neighbour.

SfM leaves out frames it cannot register (a head turned towards what no other frame has
triangulated), and the rotation track keeps only its largest connected set of frames (a fast
turn, 30 deg between two frames at 10 fps, breaks the chain of pairwise matches). Such a frame
usually still overlaps a near, posed frame: between two views of a head that turned more than
it travelled, image points map by ``H = K R K^-1``, so the frame's rotation is the neighbour's
times the rotation in that homography, and its centre is taken between the posed centres
around it (a turn moves the eyes by centimetres). Frames are bridged outwards from the posed
ones, nearest first, so a run of left-out frames is posed one from the next.
"""

from __future__ import annotations

import logging

import cv2
import numpy as np

from ..rigid import nearest_rotation
from .rotation import ratio_matches, sift_features

log = logging.getLogger(__name__)
REACH = 4  # a frame is matched to posed frames at most this many frames away
MIN_INLIERS = 40  # homography inliers (3 px) for a bridge
MIN_INLIER_RATIO = 0.5  # of the ratio-tested matches: a homography must explain most of them


def relative_rotation(H: np.ndarray, K: np.ndarray) -> np.ndarray:
    """R with x_b ~ K R K^-1 x_a for the homography H taking image a to image b: R maps a
    direction in camera a's frame into camera b's."""
    M = np.linalg.inv(K) @ H @ K
    M = M / np.cbrt(np.linalg.det(M))
    return nearest_rotation(M)


def bridge(images: list[np.ndarray], masks: list[np.ndarray | None], K: np.ndarray, world_from_cam: np.ndarray,
           posed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pose the frames that ``posed`` leaves out where a homography links them to a posed frame
    within ``REACH``. Returns the new poses [T, 4, 4] and which frames were bridged [T]."""
    T = len(images)
    out = np.array(world_from_cam, dtype=np.float64, copy=True)
    have = np.asarray(posed, bool).copy()
    bridged = np.zeros(T, bool)
    if have.all() or not have.any():
        return out, bridged
    sift = cv2.SIFT_create(nfeatures=2000)
    bf = cv2.BFMatcher()
    cache: dict[tuple[int, bool], tuple] = {}

    def feats(t: int, masked: bool):
        if (t, masked) not in cache:
            cache[t, masked] = sift_features(sift, images[t], masks[t] if masked else None)
        return cache[t, masked]

    def homography(a: int, b: int, masked: bool) -> np.ndarray | None:
        pa, pb = ratio_matches(bf, feats(a, masked), feats(b, masked))
        if len(pa) < MIN_INLIERS:
            return None
        H, inl = cv2.findHomography(pa, pb, cv2.RANSAC, 3.0)
        if H is None or inl is None or inl.sum() < max(MIN_INLIERS, MIN_INLIER_RATIO * len(pa)):
            return None
        return H

    def link(r: int, t: int) -> np.ndarray | None:
        # the people masked out first; then the whole frame, where the masks (grown boxes round
        # everyone) leave too little: a rendered partner at 2 m masked 60% of each frame and left
        # 9 matches across a 29 deg turn, the whole frames 418 (399 on one homography). A
        # homography that must explain half the matches is the background's, not a person's.
        H = homography(r, t, True)
        return H if H is not None or not any(m is not None for m in (masks[r], masks[t])) else homography(r, t, False)

    progress = True
    while progress and not have.all():
        progress = False
        done = np.flatnonzero(have)
        todo = sorted(np.flatnonzero(~have), key=lambda t: np.abs(done - t).min())
        for t in todo:
            near = sorted((r for r in np.flatnonzero(have) if 0 < abs(r - t) <= REACH), key=lambda r: abs(r - t))
            for r in near:
                H = link(int(r), int(t))
                if H is None:
                    continue
                R_rel = relative_rotation(H, K)  # camera r's directions into camera t's
                out[t] = np.eye(4)
                out[t, :3, :3] = out[r, :3, :3] @ R_rel.T
                out[t, :3, 3] = _centre_between(out, have, t)
                have[t] = bridged[t] = True
                progress = True
                break
    if bridged.any():
        log.info("camera stage: %d left-out frames posed by a homography to a posed neighbour", int(bridged.sum()))
    return out, bridged


def _centre_between(poses: np.ndarray, have: np.ndarray, t: int) -> np.ndarray:
    """The camera centre of frame t: linear between the posed frames around it, the nearest
    one's beyond the ends."""
    idx = np.flatnonzero(have)
    before, after = idx[idx < t], idx[idx > t]
    if len(before) and len(after):
        a, b = before[-1], after[0]
        w = (t - a) / (b - a)
        return (1 - w) * poses[a, :3, 3] + w * poses[b, :3, 3]
    return poses[(before[-1] if len(before) else after[0]), :3, 3].copy()
