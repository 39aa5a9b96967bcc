"""A turning camera's radial lens distortion, from its own frames, before its rotations.

SfM estimates the lens with the cameras (``colmap_sfm.refine_lens``); a camera that only turns
is posed from homographies (:mod:`.rotation`), and a homography holds between two views of a
rotating pinhole camera only: through a wide lens's barrel it does not, the homographies'
focal length comes out long and the chained rotations bend (a rendered head turning through
``k1 = -0.12``: focal length 539 px of a true 420, 2.6 deg of rotation error, against 0.09 deg
without the lens). So the lens is measured first: the one-parameter radial model (COLMAP's
``SIMPLE_RADIAL``) whose undistortion lets one homography per frame pair explain the pair's
matches best, measured as the mean over pairs of the RMS transfer error in the frame as
recorded; the frames are undistorted with it before the rotations are estimated.
"""

from __future__ import annotations

import cv2
import numpy as np

# k1 at the guess's focal length: a barrel, down to a wide action camera's. A head-mounted or
# handheld camera's lens is wide, and a pincushion is a long lens's; searched up to +0.05, the
# rendered pinhole turning head (no lens) came out at +0.05 with 6% less error: the head's
# translation about its pivot, which no homography holds, pulls k1 up (and barrels' estimates
# towards 0: -0.13 to -0.15 for a true -0.18 here; docs/decisions.md, *A turning camera's lens*)
K1_RANGE = (-0.4, 0.0)
# the error the best k1 must remove, as a share of the error without it, to be taken: through the
# rendered lens, 12.7% (sitting) and 6.6% (turning)
MIN_GAIN = 0.05
RANSAC_PX = 10.0  # the pairs' inliers at k1 = 0: at 4 px the barrel's own corners fell out (turning: 4.2% gain)
PAIR_GAPS = (1, 3)
MAX_PAIRS = 80
MIN_INLIERS = 30


def pair_matches(images: list[np.ndarray], masks: list[np.ndarray | None]) -> list[tuple[np.ndarray, np.ndarray]]:
    """Each frame's homography-RANSAC inlier matches with the frames ``PAIR_GAPS`` later (at
    most ``MAX_PAIRS`` pairs, spread over the clip)."""
    from .rotation import ratio_matches, sift_features

    T = len(images)
    wanted = [(t, t + g) for t in range(T) for g in PAIR_GAPS if t + g < T]
    if len(wanted) > MAX_PAIRS:
        wanted = [wanted[i] for i in np.linspace(0, len(wanted) - 1, MAX_PAIRS).round().astype(int)]
    sift = cv2.SIFT_create(nfeatures=2000)
    bf = cv2.BFMatcher()
    cache: dict[int, tuple] = {}
    pairs = []
    for a, b in wanted:
        for t in (a, b):
            if t not in cache:
                cache[t] = sift_features(sift, images[t], masks[t])
        p1, p2 = ratio_matches(bf, cache[a], cache[b])
        if len(p1) < MIN_INLIERS:
            continue
        H, m = cv2.findHomography(p1, p2, cv2.RANSAC, RANSAC_PX)
        if H is None or m.sum() < MIN_INLIERS:
            continue
        m = m.ravel() > 0
        pairs.append((p1[m].astype(np.float64), p2[m].astype(np.float64)))
    return pairs


def transfer_error(pairs, K: np.ndarray, k1: float) -> float:
    """Mean over pairs of the RMS distance (px, in the frames as recorded) between each match's
    second point and its first carried by the least-squares homography of the pair's points
    undistorted with ``k1`` (and put through the lens again)."""
    from ..projection import distort_pixels

    d = np.array([k1, 0.0, 0.0, 0.0])
    errs = []
    for a, b in pairs:
        ua = cv2.undistortPoints(a.reshape(-1, 1, 2), K, d, P=K).reshape(-1, 2)
        ub = cv2.undistortPoints(b.reshape(-1, 1, 2), K, d, P=K).reshape(-1, 2)
        H, _ = cv2.findHomography(ua, ub, 0)
        if H is None:
            continue
        x = distort_pixels(cv2.perspectiveTransform(ua.reshape(-1, 1, 2), H).reshape(-1, 2), K, [k1])
        errs.append(float(np.sqrt(np.mean(np.sum((x - b) ** 2, 1)))))
    return float(np.mean(errs)) if errs else float("nan")


def radial_k1(images: list[np.ndarray], masks: list[np.ndarray | None], K: np.ndarray) -> tuple[float, dict]:
    """The lens's k1 at ``K``'s focal length (0 where no k1 in ``K1_RANGE`` removes ``MIN_GAIN``
    of the transfer error), and what was measured."""
    return k1_from_pairs(pair_matches(images, masks), K)


def k1_from_pairs(pairs, K: np.ndarray) -> tuple[float, dict]:
    """:func:`radial_k1` from the frame pairs' matched points."""
    from scipy.optimize import minimize_scalar

    if len(pairs) < 3:
        return 0.0, {"pairs": len(pairs), "why": "too few matched frame pairs to measure the lens"}
    grid = np.linspace(*K1_RANGE, 9)
    costs = [transfer_error(pairs, K, k) for k in grid]
    i = int(np.nanargmin(costs))
    step = grid[1] - grid[0]
    lo, hi = max(K1_RANGE[0], grid[i] - step), min(K1_RANGE[1], grid[i] + step)
    best = minimize_scalar(lambda k: transfer_error(pairs, K, k), bounds=(lo, hi), method="bounded",
                           options={"xatol": 1e-3})
    k1, err = (float(best.x), float(best.fun)) if best.fun <= costs[i] else (float(grid[i]), float(costs[i]))
    err0 = transfer_error(pairs, K, 0.0)
    gain = 1 - err / err0 if err0 > 0 else 0.0
    info = {"pairs": len(pairs), "k1_at_guess": round(k1, 4), "transfer_error_px": round(err, 3),
            "transfer_error_without_px": round(err0, 3), "gain": round(gain, 3)}
    return (k1 if gain >= MIN_GAIN else 0.0), info


def undistort_frames(images, masks, K: np.ndarray, k1: float):
    """The frames (and their feature masks) as the pinhole camera ``K`` would have seen them."""
    d = np.array([k1, 0.0, 0.0, 0.0])
    h, w = images[0].shape[:2]
    maps = cv2.initUndistortRectifyMap(K, d, None, K, (w, h), cv2.CV_32FC1)
    out = [cv2.remap(im, *maps, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT) for im in images]
    # where the undistorted frame has no source (the corners of a barrel's), no features either
    valid = cv2.remap(np.full((h, w), 255, np.uint8), *maps, cv2.INTER_NEAREST, borderValue=0)
    out_masks = []
    for m in masks:
        mm = valid if m is None else cv2.remap(m, *maps, cv2.INTER_NEAREST, borderValue=0) & valid
        out_masks.append(mm)
    return out, out_masks
