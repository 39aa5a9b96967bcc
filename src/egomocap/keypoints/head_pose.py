"""The partner's head orientation from MediaPipe's face landmarks, and whether they look at the wearer.

Six of the 468 face-mesh landmarks (nose tip, chin, the eyes' outer corners, the mouth's corners)
against a generic 3D face give the head's rotation in the camera by PnP (OpenCV's SQPnP). The
face's forward axis, and the angle between it and the direction from the head to the camera
("does the partner look at the wearer?", a question egocentric researchers ask) follow; the
angle needs only the direction to the head, not its distance, so the generic face's size does
not enter it. The body's ears and nose give the head's yaw coarsely; the face mesh gives pitch
and roll as well.

The generic face is the six-point model commonly used with ``cv2.solvePnP`` for head pose
(millimetres; +X towards the face's left, +Y up, +Z out of the face, the nose tip at the origin).
MediaPipe indices (face mesh topology): nose tip 1, chin 152, right eye outer corner 33, left
eye outer corner 263, right mouth corner 61, left mouth corner 291 (the person's own right/left).
"""

from __future__ import annotations

import numpy as np

from ..projection import opencv_distortion

FACE_LANDMARKS = (1, 152, 33, 263, 61, 291)
FACE_MODEL_MM = np.array([[0.0, 0.0, 0.0],          # nose tip
                          [0.0, -330.0, -65.0],     # chin
                          [-225.0, 170.0, -135.0],  # right eye, outer corner
                          [225.0, 170.0, -135.0],   # left eye, outer corner
                          [-150.0, -150.0, -125.0],  # right mouth corner
                          [150.0, -150.0, -125.0]])  # left mouth corner
FORWARD = np.array([0.0, 0.0, 1.0])  # out of the face, in the model
# a fit whose six points reproject worse than this fraction of the eye-to-eye distance is not trusted
MAX_REPROJECTION = 0.15


def head_rotation(face_xy: np.ndarray, K: np.ndarray, dist=None) -> tuple[np.ndarray, np.ndarray, float] | None:
    """Camera-from-head rotation [3, 3], the head's position [3] (in the generic face's mm: its
    direction is what counts) and the reprojection error (fraction of the eye-to-eye distance)
    from one frame's face landmarks [468, 2+] in pixels; None without a usable face."""
    import cv2

    pts = np.asarray(face_xy, np.float64)[list(FACE_LANDMARKS), :2]
    if pts.shape[0] != 6 or not np.isfinite(pts).all() or (np.abs(pts).sum(1) == 0).any():
        return None
    eyes = np.linalg.norm(pts[2] - pts[3])
    if eyes < 2.0:
        return None
    d = opencv_distortion(dist)
    ok, rvec, tvec = cv2.solvePnP(FACE_MODEL_MM, pts, np.asarray(K, np.float64), d, flags=cv2.SOLVEPNP_SQPNP)
    if not ok:
        return None
    R = cv2.Rodrigues(rvec)[0]
    t = tvec.ravel()
    if t[2] <= 0:  # the head behind the camera: no solution
        return None
    proj, _ = cv2.projectPoints(FACE_MODEL_MM, rvec, tvec, np.asarray(K, np.float64), d)
    err = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - pts) ** 2, 1)))) / eyes
    return R, t, err


def head_directions(face: np.ndarray | None, K: np.ndarray, world_from_cam: np.ndarray | None = None,
                    dist=None, min_conf: float = 0.1, frames: int | None = None) -> dict[str, np.ndarray]:
    """Per frame: ``head_forward_cam`` and ``head_forward_world`` [T, 3] (unit vectors out of the
    face; the world's from ``world_from_cam`` [T, 4, 4]) and ``looks_at_wearer_deg`` [T] (the
    angle between the face's forward axis and the direction from the head to the camera; 0:
    looking straight at the wearer). NaN where no face was found or its fit is not trusted
    (``frames``: the length when ``face`` is None, all NaN)."""
    T = len(face) if face is not None else int(frames or 0)
    fwd = np.full((T, 3), np.nan)
    angle = np.full(T, np.nan)
    for t, f in enumerate(face if face is not None else []):
        if f.shape[-1] > 2 and (f[list(FACE_LANDMARKS), 2] <= min_conf).any():
            continue
        sol = head_rotation(f, K, dist)
        if sol is None or sol[2] > MAX_REPROJECTION:
            continue
        R, pos, _ = sol
        fwd[t] = R @ FORWARD
        to_cam = -pos / np.linalg.norm(pos)
        angle[t] = np.degrees(np.arccos(np.clip(fwd[t] @ to_cam, -1.0, 1.0)))
    out = {"head_forward_cam": fwd, "looks_at_wearer_deg": angle}
    if world_from_cam is not None:
        out["head_forward_world"] = np.einsum("tij,tj->ti", np.asarray(world_from_cam)[:T, :3, :3], fwd)
    return out
