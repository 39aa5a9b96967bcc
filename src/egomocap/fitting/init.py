"""Per-frame initialisation of depth, position and orientation (the paper leaves it open).

Choices, each checked on the synthetic benchmark (``egomocap bench``):

* **Orientation**: the partner stands upright, so the body's up axis starts as the world's up
  (+Z of the gravity-aligned SfM world) seen from each camera. The facing direction comes from
  the image order of the left and right shoulders and hips: a person whose left side appears
  on the image's right faces the camera. A 5-frame majority vote removes single-frame flips.
* **Depth** by similar triangles: for each visible rigid segment (shoulders, hips, torso sides,
  thighs, shins, upper arms) ``z = f * L / l`` with L its rest length and l its image length.
  Foreshortening only shortens l, so each estimate is too far; the lower quartile of the
  estimates is used.
* Frames without enough joints take their neighbours' values (linear interpolation).
"""

from __future__ import annotations

import numpy as np
import torch

from ..body import joint_sets

SEGMENTS = [("left_shoulder", "right_shoulder"), ("left_hip", "right_hip"),
            ("left_shoulder", "left_hip"), ("right_shoulder", "right_hip"),
            ("left_hip", "left_knee"), ("right_hip", "right_knee"),
            ("left_knee", "left_ankle"), ("right_knee", "right_ankle"),
            ("left_shoulder", "left_elbow"), ("right_shoulder", "right_elbow")]

# joint names differ between sets; map the coco-style names above onto each set
_ALIASES = {"body25": {"left_shoulder": "LShoulder", "right_shoulder": "RShoulder", "left_hip": "LHip",
                       "right_hip": "RHip", "left_knee": "LKnee", "right_knee": "RKnee",
                       "left_ankle": "LAnkle", "right_ankle": "RAnkle", "left_elbow": "LElbow",
                       "right_elbow": "RElbow"}}
_ALIASES["coco18"] = _ALIASES["body25"]

# Foreshortening makes each similar-triangle estimate too far, a gross detector error (a joint
# 30-130 px off) too near. Full bench (egomocap bench) with the median instead of the lower
# quartile: full MPJPE 144 against 147 mm, W-MPJPE 300 against 293 mm, S error 0.080 against
# 0.079: no better, so the quartile stays.
DEPTH_QUANTILE = 0.25


def _index(joint_set: str, name: str) -> int | None:
    ns = joint_sets.names(joint_set)
    n = _ALIASES.get(joint_set, {}).get(name, name)
    return ns.index(n) if n in ns else None


def _interp_missing(values: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """Fill rows where ``ok`` is False by linear interpolation in time (edges: nearest)."""
    if ok.all():
        return values
    if not ok.any():
        return values
    t = np.arange(len(values))
    out = values.copy()
    for d in range(values.shape[1]):
        out[~ok, d] = np.interp(t[~ok], t[ok], values[ok, d])
    return out


def initial_params(body, xyc: np.ndarray, joint_set: str, K: np.ndarray, cam_from_world_rot: np.ndarray,
                   min_conf: float = 0.3) -> dict[str, np.ndarray]:
    """Camera-frame ``global_orient`` [T, 3] and ``transl`` [T, 3] for each frame.

    xyc: [T, J, 3] keypoints; K: [3, 3]; cam_from_world_rot: [T, 3, 3] rotations of the cameras.
    """
    import roma

    T = xyc.shape[0]
    f = 0.5 * (K[0, 0] + K[1, 1])
    with torch.no_grad():
        rest = body(body.zero_params(1, body.dtype), joint_set).keypoints[0].double().numpy()
    vis = xyc[..., 2] > min_conf
    depth = np.full(T, np.nan)
    for t in range(T):
        est = []
        for a, b in SEGMENTS:
            i, j = _index(joint_set, a), _index(joint_set, b)
            if i is None or j is None or not (vis[t, i] and vis[t, j]):
                continue
            l_px = np.linalg.norm(xyc[t, i, :2] - xyc[t, j, :2])
            if l_px > 2.0:
                est.append(f * np.linalg.norm(rest[i] - rest[j]) / l_px)
        if len(est) >= 2:
            depth[t] = np.quantile(est, DEPTH_QUANTILE)
    ok = np.isfinite(depth)
    if not ok.any():
        depth[:] = 3.0  # nothing visible anywhere: a social distance
        ok[:] = True
    depth = _interp_missing(depth[:, None], ok)[:, 0]

    # orientation: body up = world up seen from the camera; facing from the left/right order
    up_cam = cam_from_world_rot @ np.array([0.0, 0.0, 1.0])  # [T, 3]
    facing = np.zeros(T)
    pairs = [("left_shoulder", "right_shoulder"), ("left_hip", "right_hip")]
    for t in range(T):
        s = 0.0
        for a, b in pairs:
            i, j = _index(joint_set, a), _index(joint_set, b)
            if i is not None and j is not None and vis[t, i] and vis[t, j]:
                s += xyc[t, i, 0] - xyc[t, j, 0]
        facing[t] = np.sign(s)
    sm = np.array([np.sign(facing[max(0, t - 2):t + 3].sum()) for t in range(T)])
    sm[sm == 0] = 1.0  # no evidence: assume the partner faces the camera (a social interaction)
    R = np.zeros((T, 3, 3))
    for t in range(T):
        z_b = up_cam[t] / np.linalg.norm(up_cam[t])
        x_b = sm[t] * np.array([1.0, 0.0, 0.0])
        x_b = x_b - z_b * (x_b @ z_b)
        x_b /= np.linalg.norm(x_b)
        y_b = np.cross(z_b, x_b)
        R[t] = np.stack([x_b, y_b, z_b], axis=1)
    # R is written for anny's body axes (+Z up, -Y forward); other models say how theirs map
    R = R @ getattr(body, "axes_to_anny", np.eye(3))

    # translation: the visible joints' 2D centroid back-projected at the depth, minus the rest
    # centroid of the same joints rotated into the camera
    transl = np.zeros((T, 3))
    Kinv = np.linalg.inv(K)
    for t in range(T):
        v = vis[t]
        if v.sum() == 0:
            uv, c3 = np.array([K[0, 2], K[1, 2]]), rest.mean(0)
        else:
            uv, c3 = xyc[t, v, :2].mean(0), rest[v].mean(0)
        ray = Kinv @ np.array([uv[0], uv[1], 1.0])
        transl[t] = ray * depth[t] - R[t] @ c3
    orient = roma.rotmat_to_rotvec(torch.as_tensor(R)).numpy()
    return {"global_orient": orient, "transl": transl}
