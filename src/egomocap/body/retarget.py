"""Retarget BVH motion capture onto the body model: fit its joints to the mocap joints over time.

Joints are matched by name (``MATCH``: keyword rules for the usual BVH names, e.g. Hips,
UpperLeg_L, LeftForeArm). The mocap skeleton is turned to our axes (BVH +Y up to +Z up) and
scaled so that its matched bones have the body's total length; then, per frame, the global
orientation starts from the Kabsch rotation between the rest and mocap joints, and Adam fits
orientation, translation and pose to the joint positions (squared distance, with the body's
pose prior as a light regulariser). The residual (mean joint distance after the fit) is
reported in millimetres.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from ..export.bvh import read_bvh
from ..rigid import kabsch

# (regex on the lower-cased BVH name without its side, anny skeleton joint without side suffix)
MATCH = [(r"^(hips|pelvis)$", "root"), (r"^(upperleg|upleg|thigh|hip)$", "upperleg01"),
         (r"^(lowerleg|leg|shin|knee|calf)$", "lowerleg01"), (r"^(foot|ankle)$", "foot"),
         (r"^(upperarm|arm)$", "upperarm01"), (r"^(lowerarm|forearm|elbow)$", "lowerarm01"),
         (r"^(hand|wrist)$", "wrist"), (r"^(shoulder|clavicle|collar)$", "clavicle"),
         (r"^neck$", "neck01"), (r"^head$", "head"), (r"^(chest|spine2|spine1|upperchest)$", "spine01"),
         (r"^spine$", "spine03")]
FOOT_WEIGHT = 10.0
Y_UP_TO_Z_UP = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])  # (x, y, z) -> (x, -z, y)


def side_and_base(name: str) -> tuple[str | None, str]:
    """('L' | 'R' | None, base name): UpperArm_L, LeftForeArm, L_Hip, LHip -> side and the rest."""
    n = name.lower()
    m = re.match(r"^(.+?)[_. ](l|r|left|right)$", n)
    if m:
        return m.group(2)[0].upper(), m.group(1)
    m = re.match(r"^(left|right)[_ ]?(.+)$", n)
    if m:
        return m.group(1)[0].upper(), m.group(2)
    m = re.match(r"^([LR])_?([A-Z].*)$", name)
    if m:
        return m.group(1), m.group(2).lower()
    return None, n


def match_joints(bvh_names: list[str], body_joints: list[str]) -> list[tuple[int, int]]:
    """(bvh index, body joint index) pairs; each body joint used once."""
    pairs, used = [], set()
    for i, name in enumerate(bvh_names):
        side, base = side_and_base(name)
        for pat, target in MATCH:
            if re.match(pat, base):
                full = target if side is None or target in ("root", "neck01", "head", "spine01", "spine03") \
                    else f"{target}.{side}"
                if full in body_joints and full not in used and (side is not None) == ("." in full):
                    pairs.append((i, body_joints.index(full)))
                    used.add(full)
                break
    return pairs


@dataclass
class Retargeted:
    body_pose: np.ndarray     # [T, P, 3]
    global_orient: np.ndarray  # [T, 3]
    transl: np.ndarray        # [T, 3]
    residual_mm: float
    frames: int
    matched: int


def retarget(body, bvh_path: Path, fps: float = 10.0, iterations: int = 150, shape: torch.Tensor | None = None
             ) -> Retargeted:
    """``bvh_path``'s motion on ``body`` (with ``shape`` [1, shape_dim], default the mean body),
    at ``fps``: the mocap scaled to the body's bone lengths, then fitted frame by frame."""
    from scipy.spatial.transform import Rotation

    from .base import BodyParams

    bvh = read_bvh(bvh_path)
    step = max(1, int(round(1.0 / (bvh.frame_time * fps))))
    P = bvh.positions()[::step] @ Y_UP_TO_Z_UP.T
    pairs = match_joints(bvh.names, list(body.joint_names))
    if len(pairs) < 8:
        raise ValueError(f"{bvh_path}: only {len(pairs)} joints match the body's skeleton")
    bi, ji = np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])
    shape = torch.zeros(1, body.shape_dim, dtype=body.dtype) if shape is None else shape.to(body.dtype).reshape(1, -1)
    zero = body.zero_params(1, body.dtype)
    with torch.no_grad():
        rest = body(BodyParams(zero.global_orient, zero.transl, zero.body_pose, shape), "coco17"
                    ).joints[0].double().numpy()[ji]
    parents = list(body.skeleton_parents)
    # scale: matched bones (child to matched ancestor) of the body against the mocap's, frame 0
    lengths_b, lengths_m = [], []
    for k, j in enumerate(ji):
        p = parents[j]
        while p >= 0 and p not in ji:
            p = parents[p]
        if p >= 0:
            kp = int(np.nonzero(ji == p)[0][0])
            lengths_b.append(np.linalg.norm(rest[k] - rest[kp]))
            lengths_m.append(np.linalg.norm(P[0, bi[k]] - P[0, bi[kp]]))
    target = P[:, bi] * (sum(lengths_b) / max(sum(lengths_m), 1e-9))
    T = len(target)
    R0 = np.stack([kabsch(rest - rest.mean(0), target[t] - target[t].mean(0)) for t in range(T)])
    orient = torch.tensor(Rotation.from_matrix(R0).as_rotvec(), dtype=body.dtype, requires_grad=True)
    transl = torch.tensor(target.mean(1) - np.einsum("tij,j->ti", R0, rest.mean(0)), dtype=body.dtype,
                          requires_grad=True)
    pose = torch.zeros(T, body.num_pose_joints, 3, dtype=body.dtype, requires_grad=True)
    tgt = torch.as_tensor(target, dtype=body.dtype)
    # the feet weigh FOOT_WEIGHT times the other joints: the skeletons' proportions differ
    # (about 40 mm of residual on the shared BNC clips whatever the iterations), and a planted
    # mocap foot must stay planted on the body (walk_normal_001 at 10 fps, stance feet's median
    # slide: 16-35 mm/frame at weight 1)
    w = torch.ones(len(ji), dtype=body.dtype)
    w[[k for k, j in enumerate(ji) if body.joint_names[j].startswith("foot")]] = FOOT_WEIGHT
    w = w / w.mean()
    opt = torch.optim.Adam([orient, transl, pose], lr=0.03)
    for _ in range(iterations):
        opt.zero_grad()
        J = body(BodyParams(orient, transl, pose, shape), "coco17").joints[:, ji]
        loss = ((J - tgt).square().sum(-1) * w).mean() + 1e-4 * body.pose_prior(pose).mean()
        loss.backward()
        opt.step()
    with torch.no_grad():
        J = body(BodyParams(orient, transl, pose, shape), "coco17").joints[:, ji]
        res = float((J - tgt).norm(dim=-1).mean()) * 1000
    return Retargeted(pose.detach().numpy(), orient.detach().numpy(), transl.detach().numpy(), res, T, len(pairs))
