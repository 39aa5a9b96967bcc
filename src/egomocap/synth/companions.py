"""Other people the wearer is with: companions beside the partner, seen by the same cameras, with
keypoints of their own, so that fitting everyone in one world (``--people all``) is measured
against truth (issue 17, deliverable 4).

Companion ``k`` stands or walks beside the partner, ``SIDE_M`` to one side of the wearer's line
of sight (alternating sides, farther for each pair), facing as the partner faces, with its own
adult shape and its own draw of the interaction's procedural pose (a wave, a gait), so that the
two are two people, not one copied. Its detections carry the partner's detector-error model
(``sequence.detections``). Every companion's draws are its own seeded stream, so the partner's
sequence is the same with or without them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from ..body.base import BodyParams
from ..keypoints.truncation import partial_frames
from ..projection import project
from ..rigid import transform
from ..types import Keypoints2D
from .motion import make_motion
from .population import sample_adult_shape

SIDE_M = 0.9  # a companion's offset from the partner, across the line of sight (a pair walking side by side)


def companion_offsets(n: int, eye: np.ndarray, partner_xy: np.ndarray) -> np.ndarray:
    """[n, 2] ground offsets of ``n`` companions from the partner: across the wearer's mean line
    of sight, alternating sides, ``SIDE_M`` farther for each pair."""
    d = (partner_xy - eye[:, :2]).mean(0)
    u = d / max(float(np.linalg.norm(d)), 1e-6)
    perp = np.array([-u[1], u[0]])
    return np.stack([perp * SIDE_M * (k // 2 + 1) * (1 if k % 2 == 0 else -1) for k in range(n)])


def make_companions(spec, body, eye: np.ndarray, partner_xy: np.ndarray, heading: np.ndarray,
                    w_from_c: np.ndarray, K: np.ndarray) -> tuple[list[Keypoints2D], dict[str, np.ndarray], list]:
    """The ``spec.companions`` companions' detections, their truth (``gt``'s ``companion_*``
    arrays, companion first: [n, T, ...]) and their world vertices [T, V, 3] (for the renders)."""
    from .sequence import detections, hands_lost, stand_on_ground

    T = spec.frames
    c_from_w = np.linalg.inv(w_from_c)
    keys = ("keypoints_world", "keypoints_cam", "keypoints_2d", "joints_world", "stature", "shape", "partial")
    kps, verts, truth = [], [], {k: [] for k in keys}
    for k, off in enumerate(companion_offsets(spec.companions, eye, partner_xy)):
        rng = np.random.default_rng([spec.seed, 9, k])
        shape, stature = sample_adult_shape(body, rng)
        m = make_motion(spec.interaction, spec.distance, T, spec.fps, body.pose_joint_names, rng)
        pose = torch.as_tensor(m.body_pose, dtype=body.dtype)
        orient, root = stand_on_ground(body, pose, heading, partner_xy + off, shape, spec.joint_set)
        with torch.no_grad():
            out = body(BodyParams(torch.as_tensor(orient, dtype=body.dtype), torch.as_tensor(root, dtype=body.dtype),
                                  pose, shape), spec.joint_set, full_mesh=True)
        verts.append(out.vertices.float().numpy())
        kp_w = out.keypoints.double().numpy()
        kp_c = transform(c_from_w, kp_w)
        uv = project(kp_c, K)
        xyc, in_view, _ = detections(uv, kp_c, spec, rng, np.random.default_rng([spec.seed, 9, k, 1]),
                                     hands_lost(spec, T))
        true_xyc = np.concatenate([uv, in_view[..., None].astype(float)], -1)
        partial = partial_frames(true_xyc, spec.joint_set, spec.image_size)  # cut by the frame, as the partner's
        kps.append(Keypoints2D(xyc=xyc, joint_set=spec.joint_set, frame_indices=np.arange(T),
                               image_size=spec.image_size, partial=partial))
        for key, v in zip(keys, (kp_w, kp_c, true_xyc, out.joints.double().numpy(), np.array(stature),
                                 shape.double().numpy(), partial)):
            truth[key].append(v)
    return kps, {f"companion_{k}": np.stack(v) for k, v in truth.items()}, verts


@dataclass
class Look:
    """How a companion is drawn (the renders take crowd.Distractor's ``clothes`` and ``skin``, RGBA)."""

    clothes: tuple[float, float, float, float]
    skin: tuple[float, float, float, float]


def looks(n: int) -> list[Look]:
    """The companions' looks in turn: the crowd's palette past the partner's own blue (its first)."""
    from .crowd import PALETTE, SKINS

    return [Look((*PALETTE[1 + k % (len(PALETTE) - 1)], 1.0), (*SKINS[(k + 1) % len(SKINS)], 1.0)) for k in range(n)]


def companion_truth(gt: dict, k: int) -> dict:
    """The truth of companion ``k`` in the partner's ``gt`` layout (its keypoints, joints and
    stature in place of the partner's; the cameras and the scale as they are), for ``evaluate``."""
    out = {key: v for key, v in gt.items() if not key.startswith("companion_")}
    for key in ("keypoints_world", "keypoints_cam", "keypoints_2d", "joints_world", "stature", "shape"):
        out[key] = gt[f"companion_{key}"][k]
    if "companion_partial" in gt:  # gt.npz files written before it: the partner's partial frames stand in
        out["partial"] = gt["companion_partial"][k]
    for key in ("vertices_world", "hand_pose", "face_cam", "face_found", "body_pose"):
        out.pop(key, None)  # the partner's; a companion has none of its own here
    return out
