"""The partial / untruncated label of a frame (the paper's PJE-P and PJE-U sets).

Rule: a frame is **partial** when fewer than ``UNTRUNCATED_FRACTION`` of the body's core joints
(shoulders, elbows, wrists, hips, knees, ankles) are observed inside the image. A joint outside
the image, or not reported (confidence 0), is not observed. On synthetic data the rule is applied
to the true projections, on detections to the detector's raw output, before low-visibility
joints are zeroed (self-occlusion does not make a frame partial; the frame edge does).
"""

from __future__ import annotations

import numpy as np

from ..body import joint_sets

UNTRUNCATED_FRACTION = 0.9
CORE = ["shoulder", "elbow", "wrist", "hip", "knee", "ankle"]


def core_indices(joint_set: str) -> list[int]:
    names = joint_sets.names(joint_set)
    out = []
    for i, n in enumerate(names):
        low = n.lower()
        if any(low in (f"left_{c}", f"right_{c}", f"l{c}", f"r{c}") for c in CORE):
            out.append(i)
    return out


def inside_image(xy: np.ndarray, image_size) -> np.ndarray:
    w, h = image_size
    return (xy[..., 0] >= 0) & (xy[..., 0] < w) & (xy[..., 1] >= 0) & (xy[..., 1] < h)


def partial_frames(xyc: np.ndarray, joint_set: str, image_size) -> np.ndarray:
    """[T] bool: True where the frame is partially visible (see module docstring)."""
    idx = core_indices(joint_set)
    seen = (xyc[:, idx, 2] > 0) & inside_image(xyc[:, idx, :2], image_size)
    return seen.mean(1) < UNTRUNCATED_FRACTION
