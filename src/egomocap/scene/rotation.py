"""Cameras for a head that turns but does not travel: rotations from homographies, no SfM.

A wearer who stands and looks around, a handheld pan, or a camera on a tripod gives SfM too
little parallax: COLMAP registers a few frames, none, or (worse) a wrong structure. Between two
frames of a camera that only rotates, image points map by a homography ``H = K R K^-1``; OpenCV's
stitching module estimates exactly this model: features and pairwise homographies
(``cv2.detail.BestOf2NearestRangeMatcher``), rotations and the focal length from them
(``HomographyBasedEstimator``), refined jointly by a bundle adjustment over rotations and focal
length (``BundleAdjusterRay``). People are masked out of the features.

The camera centre is not held still: a turning head swings the eyes about the neck, which sits
``PIVOT_IN_CAMERA`` behind and below them, so ``c_t = -R_t @ PIVOT_IN_CAMERA`` about a pivot at
the origin (metres). A camera whose rotation stays within ``STATIC_DEG`` of its first frame is
labelled static.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import cv2
import numpy as np

from ..errors import EgomocapError
from ..rigid import nearest_rotation

log = logging.getLogger(__name__)
PIVOT_IN_CAMERA = np.array([0.0, 0.07, -0.10])  # the neck's pivot: 7 cm below, 10 cm behind the eyes
STATIC_DEG = 1.0
MATCH_RANGE = 3  # each frame's homographies to its next MATCH_RANGE frames
CONF_THRESH = 0.5  # pairwise confidence below which a pair does not connect frames
FOCAL_GUESS = 0.8  # of the long side (a 64 deg field of view), where nothing measures the focal length
FOCAL_MIN_ROTATION_DEG = 10.0  # turns below this leave the homographies' focal length unmeasured
FOV_RANGE = (40.0, 120.0)  # a field of view outside is taken as unmeasured (wider: fisheye, not this model)
STILL_PX = 2.0  # a camera whose frames all map onto each other within this is still
BA_ITERATIONS = 30  # an ill-conditioned adjustment (a nearly still camera) ran 0.6 s an iteration


@dataclass
class RotationTrack:
    world_from_cam: np.ndarray  # [T, 4, 4], metres, first frame's axes, pivot at the origin
    posed: np.ndarray  # [T] bool: in the largest connected set of frames
    focal: float
    focal_source: str  # "homographies" or "given"
    static: bool
    max_angle_deg: float


def rotation_track(images: list[np.ndarray], masks: list[np.ndarray | None], K: np.ndarray | None = None,
                   ) -> RotationTrack:
    """Rotations (and the focal length unless ``K`` is given) of a camera that only turns.

    ``images`` BGR, ``masks`` uint8 (255 where features may be taken) or None per image.
    """
    T = len(images)
    h, w = images[0].shape[:2]
    finder = cv2.SIFT_create(nfeatures=800)
    features = []
    for i, (img, m) in enumerate(zip(images, masks)):
        f = cv2.detail.computeImageFeatures2(finder, img, m)
        f.img_idx = i
        features.append(f)
    if T == 1:
        return _still_track(1, np.zeros(1, int), K, w, h)
    matcher = cv2.detail_BestOf2NearestRangeMatcher(range_width=MATCH_RANGE, try_use_gpu=False, match_conf=0.3)
    pairwise = _keep_close_pairs(matcher.apply2(features))
    matcher.collectGarbage()
    keep = np.asarray(cv2.detail.leaveBiggestComponent(features, pairwise, CONF_THRESH)).ravel().astype(int)
    if len(keep) < 2:
        raise EgomocapError(f"no two of the {T} frames overlap enough to relate them by a rotation "
                            "(blank, dark or unmatchable frames)")
    if _still(pairwise, w, h):
        return _still_track(T, keep, K, w, h)
    sub_features = [features[i] for i in keep]
    sub_pairs = pairwise
    if len(keep) < T:  # matched again among the kept frames, indexed 0..len(keep)-1
        for k, f in enumerate(sub_features):
            f.img_idx = k
        sub_pairs = _keep_close_pairs(matcher.apply2(sub_features))
    estimator = cv2.detail_HomographyBasedEstimator()
    ok, cameras = estimator.apply(sub_features, sub_pairs, None)
    if not ok or not all(np.isfinite(c.R).all() for c in cameras):
        raise EgomocapError(f"the rotations of the {T} frames could not be estimated from their homographies")
    focals = [c.focal for c in cameras if np.isfinite(c.focal) and c.focal > 0]
    focal = float(K[0, 0]) if K is not None else float(np.median(focals)) if focals else float("nan")
    if K is not None:
        cameras, focal_source = _adjust(sub_features, sub_pairs, cameras, focal, False, K), "given"
    else:
        cameras, focal, focal_source = _focal_and_rotations(sub_features, sub_pairs, cameras, focal, (w, h))
    R = np.stack([np.asarray(c.R, np.float64) for c in cameras])  # OpenCV stitching: R maps camera to world
    R = np.einsum("ij,tjk->tik", R[0].T, R)  # the first kept frame's axes are the world's
    R = nearest_rotation(R)  # exactly orthonormal
    out = np.tile(np.eye(4), (T, 1, 1))
    posed = np.zeros(T, bool)
    posed[keep] = True
    for k, t in enumerate(keep):
        out[t, :3, :3] = R[k]
        out[t, :3, 3] = -R[k] @ PIVOT_IN_CAMERA
    angles = np.array([_angle_deg(np.eye(3), r) for r in R])  # from the first kept frame
    static = bool(angles.max() < STATIC_DEG)
    return RotationTrack(out, posed, focal, focal_source, static, float(angles.max()))


def _focal_and_rotations(features, pairs, cameras, focal: float, size) -> tuple[list, float, str]:
    """The adjusted cameras, the focal length and where it came from, with no focal length given:
    the homographies' where the camera turned at least ``FOCAL_MIN_ROTATION_DEG`` and their field
    of view is plausible, else ``FOCAL_GUESS`` of the long side, held. The turn is read from the
    homographies' chain and, where that says the camera hardly turned, again from the rotations
    adjusted at the guess: where the frames of a fast, blurred turn link poorly, the chain can
    say "still" of a 45 deg turn (a rendered turning head through a headset's camera: every frame
    within 1 deg of the first; adjusted, 45 deg, and the focal length 451 px of a true 420 where
    the guess is 512)."""
    w, h = size
    guess = FOCAL_GUESS * max(w, h)
    fov = field_of_view_deg(focal, size) if np.isfinite(focal) else float("nan")
    turned = _turn_deg(cameras)
    held = None
    if plausible_fov(fov) and turned < FOCAL_MIN_ROTATION_DEG:
        held = _adjust(features, pairs, cameras, guess, False, None)
        turned = max(turned, _turn_deg(held))
    if plausible_fov(fov) and turned >= FOCAL_MIN_ROTATION_DEG:
        adjusted = _adjust(features, pairs, cameras, focal, True, None)
        f = _median_focal(adjusted)
        if plausible_fov(field_of_view_deg(f, size)):
            return adjusted, f, "homographies"
        fov = field_of_view_deg(f, size)
    # small turns do not measure it, and a field of view outside FOV_RANGE is not a body or head
    # camera's: davis-lucia's 16 deg handheld pan (which also travels) gave 1390 px (26 deg) where
    # SfM says 587; the rendered greeting's 22 deg turn gave 419 for 420 (docs/decisions.md)
    why = ("a still camera" if turned < STATIC_DEG else f"turns of {turned:.0f} deg do not measure it"
           if turned < FOCAL_MIN_ROTATION_DEG else f"a {fov:.0f} deg field of view is implausible")
    if held is None:
        held = _adjust(features, pairs, cameras, guess, False, None)
    return held, guess, f"guess ({why}; homographies said {focal:.0f} px)"


def _adjust(features, pairs, cameras, focal: float, refine_focal: bool, K: np.ndarray | None) -> list:
    """The rotations (and, with ``refine_focal``, the focal length from ``cameras``' own) after
    OpenCV's ray bundle adjustment; the cameras as they were where it does not converge."""
    cams = []
    for src in cameras:  # copies: the estimator's cameras stay as they were for a second adjustment
        c = cv2.detail.CameraParams()
        c.focal, c.aspect, c.ppx, c.ppy = src.focal, src.aspect, src.ppx, src.ppy
        c.R = np.asarray(src.R).astype(np.float32)
        c.t = np.asarray(src.t).astype(np.float64)
        if not refine_focal:
            c.focal = focal
        if K is not None:
            c.ppx, c.ppy, c.aspect = float(K[0, 2]), float(K[1, 2]), float(K[1, 1] / K[0, 0])
        cams.append(c)
    adjuster = cv2.detail_BundleAdjusterRay()
    adjuster.setConfThresh(CONF_THRESH)
    adjuster.setTermCriteria((cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, BA_ITERATIONS, 1e-3))
    mask = np.zeros((3, 3), np.uint8)
    mask[0, 0] = int(refine_focal)  # the ray adjuster refines fx (when asked) and the rotations
    adjuster.setRefinementMask(mask)
    t0 = time.perf_counter()
    ok, refined = adjuster.apply(features, pairs, cams)
    log.info("rotation bundle adjustment: %.1f s", time.perf_counter() - t0)
    if ok and all(np.isfinite(c.R).all() and c.focal > 0 for c in refined):
        return list(refined)
    log.warning("rotation bundle adjustment did not converge; keeping the homography estimate")
    return cams


def _turn_deg(cameras) -> float:
    return max(_angle_deg(np.asarray(c.R, np.float64), np.asarray(cameras[0].R, np.float64)) for c in cameras)


def _median_focal(cameras) -> float:
    return float(np.median([c.focal for c in cameras]))


def field_of_view_deg(focal: float, size) -> float:
    """The field of view along the image's long side, degrees."""
    return float(np.degrees(2 * np.arctan(max(size) / (2 * focal))))


def plausible_fov(fov_deg: float) -> bool:
    """Whether a field of view (degrees; NaN is not) lies in ``FOV_RANGE``."""
    return FOV_RANGE[0] <= fov_deg <= FOV_RANGE[1]


def _still_track(T: int, keep: np.ndarray, K: np.ndarray | None, w: int, h: int) -> RotationTrack:
    """A camera that holds still: every kept frame at the first one's pose, eyes ahead of the pivot;
    its focal length the given one, or a guess (its images cannot measure it)."""
    posed = np.zeros(T, bool)
    posed[keep] = True
    out = np.tile(np.eye(4), (T, 1, 1))
    out[:, :3, 3] = -PIVOT_IN_CAMERA
    if K is not None:
        return RotationTrack(out, posed, float(K[0, 0]), "given", True, 0.0)
    return RotationTrack(out, posed, FOCAL_GUESS * max(w, h), "guess (a still camera)", True, 0.0)


def _still(pairwise, w: int, h: int) -> bool:
    """Whether every matched pair's homography moves the image corners by under ``STILL_PX``
    (the matcher's homographies act on points centred on the image)."""
    corners = np.array([[-w / 2, -h / 2, 1], [w / 2, -h / 2, 1], [w / 2, h / 2, 1], [-w / 2, h / 2, 1.0]]).T
    moved = []
    for m in pairwise:
        if m.confidence <= 0 or m.H is None or np.size(m.H) != 9:
            continue
        p = np.asarray(m.H, float) @ corners
        moved.append(np.abs(p[:2] / p[2] - corners[:2]).max())
    return bool(moved) and max(moved) < STILL_PX


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(a.T @ b) - 1) / 2, -1, 1))))


def _keep_close_pairs(pairwise):
    """OpenCV's stitching drops pairs that match too well ("too close images", confidence > 3):
    a camera that holds still is such a pair, and is kept here at the highest confidence."""
    for m in pairwise:
        if m.confidence == 0 and m.num_inliers >= 50 and m.H is not None and np.size(m.H) == 9:
            m.confidence = 2.99
    return pairwise


ROTATION_DOMINANT = 0.9  # median H/F inlier ratio at or above which the head only turns (docs/decisions.md)
PAIR_STEP = 3  # frames between the two images of a test pair
MAX_PAIRS = 40


def rotation_dominance(images: list[np.ndarray], masks: list[np.ndarray | None]) -> tuple[float, int]:
    """Median over frame pairs (t, t + PAIR_STEP) of the homography's RANSAC inliers over the
    fundamental matrix's (model selection as ORB-SLAM's initialisation does): near 1 where one
    homography explains the matches as well as epipolar geometry, i.e. the camera only turned
    (or the scene is one plane); walking gives 0.8 and below. Returns the ratio and the pairs."""
    T = len(images)
    starts = list(range(0, max(T - PAIR_STEP, 0)))
    if len(starts) > MAX_PAIRS:
        starts = [starts[i] for i in np.linspace(0, len(starts) - 1, MAX_PAIRS).round().astype(int)]
    sift = cv2.SIFT_create(nfeatures=2000)
    bf = cv2.BFMatcher()
    cache: dict[int, tuple] = {}

    def feats(t):
        if t not in cache:
            cache[t] = sift_features(sift, images[t], masks[t])
        return cache[t]

    ratios = []
    for t in starts:
        p1, p2 = ratio_matches(bf, feats(t), feats(t + PAIR_STEP))
        if len(p1) < 30:
            continue
        _, mh = cv2.findHomography(p1, p2, cv2.RANSAC, 2.0)
        _, mf = cv2.findFundamentalMat(p1, p2, cv2.FM_RANSAC, 1.0, 0.999)
        if mh is None or mf is None or mf.sum() == 0:
            continue
        ratios.append(float(mh.sum()) / float(mf.sum()))
    return (float(np.median(ratios)) if ratios else float("nan")), len(ratios)


def sift_features(sift, image: np.ndarray, mask: np.ndarray | None) -> tuple:
    """SIFT keypoints and descriptors of a BGR (or grey) image where ``mask`` allows."""
    g = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
    return sift.detectAndCompute(g, mask)


def ratio_matches(bf, fa: tuple, fb: tuple, ratio: float = 0.75) -> tuple[np.ndarray, np.ndarray]:
    """The matched points [N, 2] of two images' (keypoints, descriptors) that pass Lowe's ratio
    test; empty where either image has too few features."""
    (ka, da), (kb, db) = fa, fb
    if da is None or db is None or len(ka) < 2 or len(kb) < 2:
        return np.zeros((0, 2), np.float32), np.zeros((0, 2), np.float32)
    m = [p[0] for p in bf.knnMatch(da, db, k=2) if len(p) == 2 and p[0].distance < ratio * p[1].distance]
    return (np.float32([ka[x.queryIdx].pt for x in m]).reshape(-1, 2),
            np.float32([kb[x.trainIdx].pt for x in m]).reshape(-1, 2))
