"""Metrics: the paper's (PJE-P, PJE-U, smoothness) and 3D ones the synthetic truth allows.

Units: pixels for PJE, millimetres for joint errors, mm/frame^2 for smoothness (joint
acceleration in the metric world, i.e. after dividing the SfM world by the method's scale).
All functions take numpy arrays with time first.
"""

from __future__ import annotations

import numpy as np

from ..rigid import nearest_rotation, similarity


def pje(pred_2d: np.ndarray, gt_2d: np.ndarray, visible: np.ndarray, frames: np.ndarray) -> float:
    """Mean 2D joint error (px) over visible ground-truth joints of the selected frames.

    pred_2d, gt_2d: [T, J, 2]; visible: [T, J] bool; frames: [T] bool.
    """
    m = visible & frames[:, None]
    if not m.any():
        return float("nan")
    return float(np.linalg.norm(pred_2d - gt_2d, axis=-1)[m].mean())


def smoothness(joints_world: np.ndarray) -> float:
    """Mean joint acceleration magnitude |x_{t+1} - 2 x_t + x_{t-1}|, mm/frame^2 (input metres)."""
    if len(joints_world) < 3:
        return float("nan")
    a = joints_world[2:] - 2 * joints_world[1:-1] + joints_world[:-2]
    return float(1000 * np.linalg.norm(a, axis=-1).mean())


def mpjpe(pred: np.ndarray, gt: np.ndarray, root: list[int] | None = None) -> float:
    """Mean per-joint position error (mm) after aligning the mean of the ``root`` joints."""
    if root is not None:
        pred = pred - pred[:, root].mean(1, keepdims=True)
        gt = gt - gt[:, root].mean(1, keepdims=True)
    return float(1000 * np.linalg.norm(pred - gt, axis=-1).mean())


def procrustes(x: np.ndarray, y: np.ndarray, scale: bool = True) -> tuple[float, np.ndarray, np.ndarray]:
    """Similarity (s, R, t) minimising |s R x + t - y|^2 (Umeyama). x, y: [N, 3]."""
    return similarity(x, y, scale)


def pa_errors(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """[T, K] each joint's error (mm) after its frame's similarity (Procrustes) alignment."""
    errs = []
    for p, g in zip(pred, gt):
        s, R, t = procrustes(p, g)
        errs.append(np.linalg.norm(s * p @ R.T + t - g, axis=-1))
    return 1000 * np.asarray(errs)


def hand_errors(pred: np.ndarray, gt: np.ndarray) -> dict[str, float]:
    """One hand's 21 points [T, 21, 3] (the wrist first): the finger points' mean error (mm)
    with both wrists at the same place (``MPJPE``), and after a per-frame similarity of the 21
    points (``PA-MPJPE``), as hand benchmarks report them."""
    aligned = (pred[:, 1:] - pred[:, :1]) - (gt[:, 1:] - gt[:, :1])
    return {"MPJPE": float(1000 * np.linalg.norm(aligned, axis=-1).mean()),
            "PA-MPJPE": float(pa_errors(pred, gt).mean())}


def pa_mpjpe(pred: np.ndarray, gt: np.ndarray) -> float:
    """MPJPE (mm) after a per-frame similarity (Procrustes) alignment."""
    return float(pa_errors(pred, gt).mean())


def align_through_cameras(world_from_cam_pred: np.ndarray, world_from_cam_gt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rigid (R, t) taking the method's metric world onto the truth, through the cameras.

    R is the rotation mean of ``R_gt R_pred^T`` over frames (orientations pin it down even when
    the wearer stands still and the camera centres nearly coincide); t aligns the centres' mean.
    Rigid, not similarity: the method's own scale is part of what is measured.
    Inputs [T, 4, 4] with the predicted translations already in metres (SfM / S).
    """
    R = nearest_rotation(np.einsum("tij,tkj->ik", world_from_cam_gt[:, :3, :3], world_from_cam_pred[:, :3, :3]))
    t = (world_from_cam_gt[:, :3, 3] - world_from_cam_pred[:, :3, 3] @ R.T).mean(0)
    return R, t


def similarity_through_cameras(world_from_cam_pred: np.ndarray, world_from_cam_gt: np.ndarray
                               ) -> tuple[float, np.ndarray, np.ndarray]:
    """Similarity (s, R, t) with ``s R c_pred + t`` close to ``c_gt``: R from the orientations
    (as :func:`align_through_cameras`; camera centres on a near-straight path leave a rotation
    about the path free), then s and t by least squares on the centres given R."""
    R, _ = align_through_cameras(world_from_cam_pred, world_from_cam_gt)
    cp = world_from_cam_pred[:, :3, 3] @ R.T
    cg = world_from_cam_gt[:, :3, 3]
    dp, dg = cp - cp.mean(0), cg - cg.mean(0)
    s = float((dp * dg).sum() / max((dp ** 2).sum(), 1e-12))
    return s, R, cg.mean(0) - s * cp.mean(0)


def camera_errors(world_from_cam_pred: np.ndarray, world_from_cam_gt: np.ndarray) -> dict[str, float]:
    """Rotation error (deg, median) and camera-centre error (cm, mean) after the similarity of
    :func:`similarity_through_cameras`, the true path's length (m) and the centre error as a
    fraction of it: the measures of ``benchmarks/camera_motion.py``."""
    s, R, t = similarity_through_cameras(world_from_cam_pred, world_from_cam_gt)
    gt_c = world_from_cam_gt[:, :3, 3]
    c = s * world_from_cam_pred[:, :3, 3] @ R.T + t
    rel = np.einsum("ij,tjk,tlk->til", R, world_from_cam_pred[:, :3, :3], world_from_cam_gt[:, :3, :3])
    angle = np.arccos(np.clip((np.trace(rel, axis1=1, axis2=2) - 1) / 2, -1, 1))
    path = float(np.linalg.norm(np.diff(gt_c, axis=0), axis=1).sum())
    err = float(np.linalg.norm(c - gt_c, axis=1).mean())
    return {"rot_deg": float(np.degrees(np.median(angle))), "centre_cm": 100 * err, "path_m": path,
            "centre_of_path": err / path if path > 0 else float("nan")}


def w_mpjpe(joints_pred_world: np.ndarray, joints_gt_world: np.ndarray, R: np.ndarray, t: np.ndarray) -> float:
    """World-frame joint error (mm) after the camera alignment (R, t)."""
    aligned = joints_pred_world @ R.T + t
    return float(1000 * np.linalg.norm(aligned - joints_gt_world, axis=-1).mean())


def scale_error(S: float, S_true: float) -> float:
    return float(abs(S / S_true - 1))


def foot_skating(feet_world: np.ndarray, contact_height: float = 0.05) -> float:
    """Mean horizontal foot speed (mm/frame) while a foot is within ``contact_height`` of the
    sequence's own ground level: the 5th percentile of its foot heights.

    feet_world: [T, F, 3] foot joints in a gravity-aligned world (+Z up). Heights count from the
    feet's own level, not from the true z = 0: a scale error floats or sinks the whole body in
    the aligned world, which would otherwise switch the metric off (every foot "in the air")
    or on, whatever the feet do.
    """
    if len(feet_world) < 2:
        return float("nan")
    z = feet_world[..., 2] - np.percentile(feet_world[..., 2], 5)
    v = np.linalg.norm(feet_world[1:, :, :2] - feet_world[:-1, :, :2], axis=-1)
    down = (z[1:] < contact_height) & (z[:-1] < contact_height)
    return float(1000 * v[down].mean()) if down.any() else 0.0


def stance_slide(feet_world: np.ndarray, contact_height: float = 0.02) -> float:
    """Median horizontal speed (mm/frame) of a foot point while it is planted: within
    ``contact_height`` of its own lowest level (5th percentile of its heights) in both frames.
    Each point (ankle, heel, toe) has its own level, so an ankle's stance counts too; a median,
    so that the frames of heel strike and toe-off do not decide it. A planted foot scores 0."""
    if len(feet_world) < 2:
        return float("nan")
    z = feet_world[..., 2] - np.percentile(feet_world[..., 2], 5, axis=0)
    v = np.linalg.norm(feet_world[1:, :, :2] - feet_world[:-1, :, :2], axis=-1)
    down = (z[1:] < contact_height) & (z[:-1] < contact_height)
    return float(1000 * np.median(v[down])) if down.any() else float("nan")


def ground_penetration(points_world: np.ndarray) -> float:
    """Mean depth (mm) below the ground z = 0 over all points (0 when nothing penetrates)."""
    return float(1000 * np.clip(-points_world[..., 2], 0, None).mean())
