"""Whom a frame's keypoints are on, in a rendered sequence with other people (``synth/crowd.py``).

The renders record every person's silhouette per frame (``people.npz``: row 0 the partner). A
detection is on the person whose silhouette box its keypoint box overlaps most (IoU at least
``MATCH_IOU``), else on nobody. The partner is *visible* in a frame where at least
``VISIBLE_FRACTION`` of their silhouette is unoccluded and ``VISIBLE_PX`` pixels of it show.
"""

from __future__ import annotations

import numpy as np

from ..keypoints.tracking import box_of, iou

MATCH_IOU = 0.3
VISIBLE_FRACTION, VISIBLE_PX = 0.5, 1000
NOBODY, NO_DETECTION = -1, -2


def partner_visible(people: dict) -> np.ndarray:
    """[T] bool from ``people.npz``'s arrays."""
    vis, sil = people["visible_px"][0], people["silhouette_px"][0]
    return (vis >= VISIBLE_FRACTION * sil) & (vis >= VISIBLE_PX)


def on_whom(kp: np.ndarray | None, boxes: np.ndarray) -> int:
    """The person (row of ``boxes`` [n, 4], NaN where unseen) a detection [J, 3] is on (its
    first 33 joints: MediaPipe's body), ``NOBODY``, or ``NO_DETECTION``."""
    b = None if kp is None else box_of(kp[:33])
    if b is None:
        return NO_DETECTION
    ious = [iou(b, x) if np.isfinite(x).all() else 0.0 for x in boxes]
    k = int(np.argmax(ious))
    return k if ious[k] >= MATCH_IOU else NOBODY


def score(labels: list[int], visible: np.ndarray) -> dict:
    """Frames visible, on the partner (and visible), with keypoints given (and visible), and the
    switches: changes of the person the keypoints are on between consecutive frames that have
    keypoints (nobody counts as a person)."""
    lab = np.asarray(labels)
    given = lab != NO_DETECTION
    seq = lab[given]
    return {"visible": int(visible.sum()), "on_partner": int(((lab == 0) & visible).sum()),
            "given_visible": int((given & visible).sum()),
            "switches": int((seq[1:] != seq[:-1]).sum()) if len(seq) > 1 else 0}
