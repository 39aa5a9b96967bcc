"""Convert keypoints between detector joint sets (MediaPipe BlazePose 33 to OpenPose BODY_25).

A BODY_25 point is one MediaPipe point or the midpoint of two (neck, mid-hip), with the lower
confidence of the two. BODY_25's small toes have no MediaPipe counterpart and get confidence 0.
"""

from __future__ import annotations

import numpy as np

from ..body import joint_sets
from ..errors import InputError

# BODY_25 name -> the MediaPipe names it is made of (one, or two to average, or none)
MEDIAPIPE_TO_BODY25: dict[str, tuple[str, ...]] = {
    "Nose": ("nose",), "Neck": ("left_shoulder", "right_shoulder"),
    "RShoulder": ("right_shoulder",), "RElbow": ("right_elbow",), "RWrist": ("right_wrist",),
    "LShoulder": ("left_shoulder",), "LElbow": ("left_elbow",), "LWrist": ("left_wrist",),
    "MidHip": ("left_hip", "right_hip"),
    "RHip": ("right_hip",), "RKnee": ("right_knee",), "RAnkle": ("right_ankle",),
    "LHip": ("left_hip",), "LKnee": ("left_knee",), "LAnkle": ("left_ankle",),
    "REye": ("right_eye",), "LEye": ("left_eye",), "REar": ("right_ear",), "LEar": ("left_ear",),
    "LBigToe": ("left_foot_index",), "LSmallToe": (), "LHeel": ("left_heel",),
    "RBigToe": ("right_foot_index",), "RSmallToe": (), "RHeel": ("right_heel",),
}


def to_body25(xyc: np.ndarray, joint_set: str) -> np.ndarray:
    """[..., J, 3] body keypoints of ``joint_set`` as [..., 25, 3] BODY_25."""
    if joint_set == "body25":
        return xyc
    if joint_set != "mediapipe33":
        raise InputError(f"no conversion from joint set '{joint_set}' to body25")
    src = {n: i for i, n in enumerate(joint_sets.names("mediapipe33"))}
    out = np.zeros(xyc.shape[:-2] + (25, 3), dtype=xyc.dtype)
    for j, name in enumerate(joint_sets.names("body25")):
        parts = MEDIAPIPE_TO_BODY25[name]
        if not parts:
            continue
        pts = xyc[..., [src[p] for p in parts], :]
        out[..., j, :2] = pts[..., :2].mean(-2)
        out[..., j, 2] = pts[..., 2].min(-1)
    out[..., :2] *= out[..., 2:] > 0
    return out
