"""From a COLMAP model to one camera pose per kept frame, interpolating frames that did not register.

Model images are matched to frames by name: the exact file name, then the name without its
extension, then the frame number in the name (the last group of digits) against the frame's
index in the original video. Unregistered frames get a pose interpolated between the nearest
registered frames before and after (slerp of the rotation, lerp of the centre), or the nearest
one's pose at either end, and are flagged ``registered = False``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from ..errors import EgomocapError


@dataclass
class ModelPoses:
    world_from_cam: np.ndarray  # [T, 4, 4], NaN where not registered
    registered: np.ndarray      # [T] bool
    K: np.ndarray
    dist: np.ndarray
    image_size: tuple[int, int]
    image_ids: list[int | None]


def _digits(name: str) -> int | None:
    d = re.findall(r"\d+", name)
    return int(d[-1]) if d else None


def match_frames(model_names: dict[str, int], frame_names: list[str], frame_indices) -> list[int | None]:
    """Model image id of each frame, or None (see the module docstring)."""
    by_name = dict(model_names)
    by_stem = {n.rsplit(".", 1)[0]: i for n, i in model_names.items()}
    by_num: dict[int, int] = {}
    for n, i in model_names.items():
        k = _digits(n.rsplit("/", 1)[-1])
        if k is not None:
            by_num.setdefault(k, i)
    out = []
    for name, idx in zip(frame_names, frame_indices):
        stem = name.rsplit(".", 1)[0]
        out.append(by_name.get(name, by_stem.get(stem, by_num.get(int(idx)))))
    return out


def poses_from_model(rec, frame_names: list[str], frame_indices, image_size,
                     source_size: tuple[int, int] | None = None) -> ModelPoses:
    """Per-frame poses from a COLMAP model whose images are these frames.

    The model's camera must be at the kept frames' size or at the source video's
    (``source_size``), whose K is then rescaled; any other size means the model is of other
    images, and is refused.
    """
    names = {im.name: im_id for im_id, im in rec.images.items()}
    ids = match_frames(names, frame_names, frame_indices)
    if all(i is None for i in ids):
        raise EgomocapError(f"no image of the COLMAP model matches a frame by name or number "
                            f"(model has e.g. {sorted(names)[:3]}, frames are e.g. {frame_names[:3]})")
    T = len(frame_names)
    world_from_cam = np.full((T, 4, 4), np.nan)
    registered = np.zeros(T, bool)
    cam = None
    for t, i in enumerate(ids):
        if i is None:
            continue
        im = rec.images[i]
        if not im.has_pose:
            continue
        cam_from_world = np.eye(4)
        cam_from_world[:3] = im.cam_from_world().matrix()
        world_from_cam[t] = np.linalg.inv(cam_from_world)
        registered[t] = True
        cam = cam or rec.cameras[im.camera_id]
    if cam is None:
        raise EgomocapError("no frame of the COLMAP model has a pose")
    K = np.asarray(cam.calibration_matrix(), dtype=np.float64)
    model = str(cam.model).split(".")[-1]
    dist = np.asarray(cam.params[3:] if model in ("SIMPLE_RADIAL", "RADIAL") else
                      cam.params[4:] if model in ("OPENCV", "FULL_OPENCV") else [], dtype=np.float64)
    # the model's camera may be at the source video's resolution: rescale K to the kept frames
    sizes = [tuple(image_size)] + ([tuple(source_size)] if source_size is not None else [])
    if not any(abs(cam.width - w) <= 1 and abs(cam.height - h) <= 1 for w, h in sizes):
        raise EgomocapError(f"the COLMAP model's camera is {cam.width}x{cam.height} pixels, but the frames are "
                            + " or ".join(f"{w}x{h}" for w, h in dict.fromkeys(sizes))
                            + " (kept / source): the model is of other images")
    sx, sy = image_size[0] / cam.width, image_size[1] / cam.height
    if abs(sx - 1) > 1e-6 or abs(sy - 1) > 1e-6:
        K = np.diag([sx, sy, 1.0]) @ K
    return ModelPoses(world_from_cam, registered, K, dist, tuple(image_size), ids)


def interpolate_poses(world_from_cam: np.ndarray, registered: np.ndarray) -> np.ndarray:
    """Fill unregistered frames: slerp/lerp between registered neighbours, nearest at the ends."""
    out = world_from_cam.copy()
    reg = np.flatnonzero(registered)
    if len(reg) == 0:
        raise EgomocapError("no registered frame to interpolate from")
    T = len(out)
    rots = Rotation.from_matrix(world_from_cam[reg, :3, :3])
    centres = world_from_cam[reg, :3, 3]
    if len(reg) == 1:
        out[:] = world_from_cam[reg[0]]
        return out
    slerp = Slerp(reg.astype(float), rots)
    for t in range(T):
        if registered[t]:
            continue
        tc = float(np.clip(t, reg[0], reg[-1]))
        out[t] = np.eye(4)
        out[t, :3, :3] = slerp([tc]).as_matrix()[0]
        out[t, :3, 3] = [np.interp(tc, reg, centres[:, k]) for k in range(3)]
    return out
