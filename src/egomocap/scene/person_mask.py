"""The partner's silhouette for the dense step: the scene around a person, not their whole box.

The camera stage masks every tracked person's box out of the features (a person moves; a box is
safe). The dense step needs more of the scene than that: a partner who sits on a bench hides the
seat under them in every view, and the box round them hid the rest of it too (the rendered bench,
`benchmarks/furniture_pipeline.py --only sitting`: its top reconstructed at its right end only,
25-36 cm off the mesh everywhere else, so the buttocks had no seat to reach). So for the dense
step the partner is masked by their silhouette: capsules along the body's bones from the
partner's keypoints (a fifth of the trunk's length in radius, where a thigh is about 0.3 of it
across: room for the keypoints' error), joined
with MediaPipe's selfie segmentation inside their box (hair, clothing, a bag), grown by
``GROW`` of the trunk's length. Other people keep their boxes (their keypoints are not at hand,
and a bystander's limbs the segmentation misses would be fused as scene); so does the partner in
a frame without keypoints.
"""

from __future__ import annotations

import numpy as np

# MediaPipe's 33 body points: the bones drawn as capsules (ears, eyes and mouth are in the head's disc)
BONES = [(11, 12), (11, 13), (13, 15), (12, 14), (14, 16), (15, 17), (15, 19), (15, 21), (16, 18), (16, 20),
         (16, 22), (11, 23), (12, 24), (23, 24), (23, 25), (25, 27), (24, 26), (26, 28), (27, 29), (27, 31),
         (29, 31), (28, 30), (28, 32), (30, 32)]
HEAD = (0, 2, 5, 7, 8)  # nose, eyes, ears
LIMB_RADIUS = 0.2  # of the trunk's length: an upper arm is ~0.1 across it, a thigh ~0.15, so room for error
HEAD_RADIUS = 0.45  # of the trunk's length, round the head's points (a head is ~0.4 of the trunk tall)
GROW = 0.08  # of the trunk's length, round the whole silhouette
SEGMENT_P = 0.5  # selfie segmentation's probability of a person


def trunk_length(kp: np.ndarray) -> float | None:
    """Pixels from the shoulders' midpoint to the hips' (None where one of the four is not seen)."""
    if len(kp) < 33 or (kp[[11, 12, 23, 24], 2] <= 0).any():
        return None
    return float(np.linalg.norm((kp[11, :2] + kp[12, :2]) / 2 - (kp[23, :2] + kp[24, :2]) / 2))


def skeleton_mask(kp: np.ndarray, size) -> np.ndarray | None:
    """uint8 [h, w]: 255 on the person drawn from their body points [>= 33, 3] (capsules along
    ``BONES``, a disc round the head, the trunk filled); None where the trunk is not seen."""
    import cv2

    L = trunk_length(kp)
    if L is None or L < 4:
        return None
    w, h = size
    m = np.zeros((h, w), np.uint8)
    seen = kp[:, 2] > 0
    r = max(1, int(round(LIMB_RADIUS * L)))
    trunk = np.round(kp[[11, 12, 24, 23], :2]).astype(np.int32)
    cv2.fillConvexPoly(m, trunk, 255)
    for a, b in BONES:
        if seen[a] and seen[b]:
            cv2.line(m, tuple(int(v) for v in np.round(kp[a, :2])), tuple(int(v) for v in np.round(kp[b, :2])), 255,
                     thickness=2 * r)
    head = [k for k in HEAD if seen[k]]
    if head:
        c = kp[head, :2].mean(0)
        cv2.circle(m, (int(round(c[0])), int(round(c[1]))), int(round(HEAD_RADIUS * L)), 255, thickness=-1)
    g = max(1, int(round(GROW * L)))
    return cv2.dilate(m, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * g + 1, 2 * g + 1)))


class Segmenter:
    """MediaPipe's selfie segmentation (general model, shipped in the wheel): [h, w] bool person."""

    def __enter__(self) -> "Segmenter":
        import mediapipe as mp

        self._seg = mp.solutions.selfie_segmentation.SelfieSegmentation(model_selection=0)
        return self

    def __exit__(self, *exc) -> None:
        self._seg.close()

    def __call__(self, image_bgr: np.ndarray) -> np.ndarray:
        import cv2

        r = self._seg.process(cv2.cvtColor(image_bgr, cv2.COLOR_BGR2RGB))
        if r.segmentation_mask is None:
            return np.zeros(image_bgr.shape[:2], bool)
        return r.segmentation_mask > SEGMENT_P


def partner_silhouette(kp: np.ndarray | None, box: np.ndarray, image: np.ndarray, segment, size
                       ) -> np.ndarray | None:
    """uint8 [h, w], 255 on the partner: :func:`skeleton_mask` joined with ``segment(image)``'s
    person pixels (a :class:`Segmenter`) inside ``box`` (their grown box) and grown like it; None
    where the skeleton cannot be drawn (the caller masks the box instead; nothing segmented)."""
    import cv2

    m = None if kp is None else skeleton_mask(kp, size)
    if m is None:
        return None
    person = segment(image)
    x0, y0, x1, y1 = (int(v) for v in np.round(box))
    x0, y0 = max(x0, 0), max(y0, 0)
    inside = np.zeros_like(m)
    inside[y0:max(y1, y0), x0:max(x1, x0)] = 255 * person[y0:max(y1, y0), x0:max(x1, x0)]
    g = max(1, int(round(GROW * trunk_length(kp))))
    return m | cv2.dilate(inside, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * g + 1, 2 * g + 1)))
