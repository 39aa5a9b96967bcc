"""Is a COLMAP model the user gave (``--colmap-model``) a model of *these* frames?

Matching frames by name or number and the camera by size is not enough: a model of another video
at the same resolution, whose images are numbered the same way, passes both, and its cameras
would be used for a scene they never saw. This check looks at the pixels: a 3D point of the
model seen in two of its images is one scene point in both, so where the model says it was
observed, the two *kept frames* must look alike. For the right frames the patches around such
observations correlate strongly (ZNCC); for other images they do not.
"""

from __future__ import annotations

import cv2
import numpy as np

PATCH = 7  # half-size of the compared patches, pixels of the kept frames
MAX_PAIRS = 400
# Median ZNCC of the observation pairs below which the model is refused. The model's own
# frames (rendered walk of tests/test_scene.py): see docs/decisions.md, *A given COLMAP model*.
MIN_MEDIAN_ZNCC = 0.3


def _zncc(a: np.ndarray, b: np.ndarray) -> float:
    a, b = a - a.mean(), b - b.mean()
    d = np.sqrt((a * a).sum() * (b * b).sum())
    return float((a * b).sum() / d) if d > 1e-6 else np.nan


def observation_agreement(rec, ids: list[int | None], frame_paths, scale: tuple[float, float],
                          seed: int = 0) -> tuple[float, int]:
    """The median ZNCC between kept-frame patches at pairs of observations of one 3D point (the
    two frames nearest in time that see it), and the number of pairs compared."""
    frame_of = {i: t for t, i in enumerate(ids) if i is not None and rec.images[i].has_pose}
    grey: dict[int, np.ndarray] = {}

    def image(t: int):
        if t not in grey:
            img = cv2.imread(str(frame_paths[t]), cv2.IMREAD_GRAYSCALE)
            grey[t] = None if img is None else img.astype(np.float64)
        return grey[t]

    pairs = []
    for pid, p in rec.points3D.items():
        obs = sorted((frame_of[e.image_id], e.point2D_idx) for e in p.track.elements if e.image_id in frame_of)
        if len(obs) >= 2:
            pairs.append((obs[0], obs[1]))
    rng = np.random.default_rng(seed)
    if len(pairs) > MAX_PAIRS:
        pairs = [pairs[k] for k in rng.choice(len(pairs), MAX_PAIRS, replace=False)]
    scores = []
    for (ta, ka), (tb, kb) in pairs:
        ia, ib = image(ta), image(tb)
        if ia is None or ib is None:
            continue
        patches = []
        for img, t, k in ((ia, ta, ka), (ib, tb, kb)):
            x, y = rec.images[ids[t]].points2D[k].xy
            # COLMAP's pixel centres are at +0.5 of their integer index, as ours (types.py)
            cx, cy = int(round(x * scale[0] - 0.5)), int(round(y * scale[1] - 0.5))
            if not (PATCH <= cx < img.shape[1] - PATCH and PATCH <= cy < img.shape[0] - PATCH):
                break
            patches.append(img[cy - PATCH:cy + PATCH + 1, cx - PATCH:cx + PATCH + 1])
        if len(patches) == 2:
            z = _zncc(*patches)
            if np.isfinite(z):
                scores.append(z)
    return (float(np.median(scores)) if scores else float("nan")), len(scores)
