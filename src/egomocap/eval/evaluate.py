"""Evaluate a fit against the truth of a synthetic sequence (``egomocap eval``)."""

from __future__ import annotations

import numpy as np

from ..body import joint_sets
from . import metrics


def project(points_cam: np.ndarray, K: np.ndarray) -> np.ndarray:
    z = np.clip(points_cam[..., 2:3], 1e-3, None)
    return points_cam[..., :2] / z * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]


FEET = {"body25": ["LAnkle", "RAnkle", "LBigToe", "RBigToe", "LHeel", "RHeel"],
        "mediapipe33": ["left_ankle", "right_ankle", "left_heel", "right_heel", "left_foot_index",
                        "right_foot_index"]}
HIPS = {"body25": ["LHip", "RHip"], "mediapipe33": ["left_hip", "right_hip"], "coco17": ["left_hip", "right_hip"]}


def evaluate(fit: dict, gt: dict, image_size) -> dict[str, float]:
    """All metrics for one sequence.

    fit: ``keypoints_cam`` [T, K, 3] (metric), ``keypoints_world`` [T, K, 3] (metric world),
    ``world_from_cam`` [T, 4, 4] (SfM units), ``scale``; gt: a ``gt.npz`` dict.
    """
    js = str(gt["joint_set"])
    names = joint_sets.names(js)
    K = gt["K"]
    pred_2d = project(fit["keypoints_cam"], K)
    gt_2d = gt["keypoints_2d"][..., :2]
    visible = gt["keypoints_2d"][..., 2] > 0
    partial = gt["partial"].astype(bool)
    hips = [names.index(n) for n in HIPS.get(js, []) if n in names] or None
    # the method's metric world is its SfM world divided by S; align it to the truth by cameras
    cams_pred = fit["world_from_cam"].copy()
    cams_pred[:, :3, 3] /= fit["scale"]
    R, t = metrics.align_through_cameras(cams_pred, gt["world_from_cam"])
    aligned = fit["keypoints_world"] @ R.T + t
    feet = [names.index(n) for n in FEET.get(js, []) if n in names]
    out = {
        "PJE-P": metrics.pje(pred_2d, gt_2d, visible, partial),
        "PJE-U": metrics.pje(pred_2d, gt_2d, visible, ~partial),
        "smoothness": metrics.smoothness(fit["keypoints_world"]),
        "MPJPE": metrics.mpjpe(fit["keypoints_cam"], gt["keypoints_cam"], hips),
        "PA-MPJPE": metrics.pa_mpjpe(fit["keypoints_cam"], gt["keypoints_cam"]),
        "W-MPJPE": metrics.w_mpjpe(fit["keypoints_world"], gt["keypoints_world"], R, t),
        "scale_error": metrics.scale_error(fit["scale"], float(gt["scene_scale"])),
        "foot_skating": metrics.foot_skating(aligned[:, feet]) if feet else float("nan"),
        "ground_penetration": metrics.ground_penetration(aligned[:, feet]) if feet else float("nan"),
        "gt_smoothness": metrics.smoothness(gt["keypoints_world"]),
        "partial_frames": float(partial.mean()),
    }
    return out
