"""Other people in a rendered sequence: walkers crossing in front of and behind the partner, and
bystanders standing about, so that detection, tracking and the choice of the partner are
measured where they fail (issue 17, deliverable 5).

Each distractor is an adult drawn as the partners are (``population.py``) with a procedural gait
(``motion.py``) or a standing pose. Walkers cross the wearer's line of sight to the partner at a
random time, nearer than the partner (occluding them) or farther (behind them); bystanders stand
somewhere in that direction, turned towards the wearer give or take a quarter turn. Nobody comes
within 0.7 m of the wearer or 0.6 m of the partner (no one walks through anyone), and every
distractor's draw is its own seeded stream, so adding one leaves the others as they were.

Only the renders see them: the keypoint-level sequence is the partner's alone. Their joints
(``gt.npz: distractor_joints_world``) and their silhouettes in every frame
(``people.npz``, :func:`egomocap.synth.render_frames.render_sequence`) are the truth that
``benchmarks/detect_crowd.py`` scores the detect stage against.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .motion import _gait, relaxed_pose
from .population import sample_adult_shape

WALKER_CHANCE = 0.7
IN_FRONT_CHANCE = 0.35  # of the walkers: cross between the wearer and the partner
CLEAR_OF_WEARER_M = 0.7
CLEAR_OF_PARTNER_M = 0.6
# clothing colours (RGBA); the partner's own blue is among them, as in a real crowd
PALETTE = ((0.2, 0.3, 0.55), (0.7, 0.15, 0.15), (0.15, 0.45, 0.2), (0.85, 0.85, 0.8), (0.1, 0.1, 0.1),
           (0.8, 0.6, 0.2), (0.45, 0.3, 0.55), (0.5, 0.5, 0.5))
SKINS = ((0.86, 0.68, 0.56), (0.62, 0.44, 0.32), (0.40, 0.27, 0.19))


@dataclass
class Distractor:
    body_pose: np.ndarray  # [T, P, 3]
    heading: np.ndarray  # [T] yaw about +Z (0: faces -Y), as motion.Motion
    root_xy: np.ndarray  # [T, 2]
    shape: torch.Tensor  # [1, D]
    clothes: tuple[float, float, float, float]
    skin: tuple[float, float, float, float]
    walking: bool


def draw_distractor(k: int, seed: int, eye: np.ndarray, partner_xy: np.ndarray, fps: float,
                    pose_names: list[str], body) -> Distractor:
    """Distractor ``k`` of the sequence seeded ``seed`` (its own stream), given the wearer's eye
    [T, 3] and the partner's pelvis on the ground [T, 2]."""
    rng = np.random.default_rng([seed, 5, k])
    T = len(eye)
    t = np.arange(T) / fps
    mid = T // 2
    e, p = eye[mid, :2], partner_xy[mid]
    L = max(float(np.linalg.norm(p - e)), 0.5)
    u = (p - e) / L
    perp = np.array([-u[1], u[0]])
    walking = bool(rng.random() < WALKER_CHANCE)
    shape, _ = sample_adult_shape(body, rng)
    clothes = (*PALETTE[rng.integers(len(PALETTE))], 1.0)
    skin = (*SKINS[rng.integers(len(SKINS))], 1.0)
    pose, idx = relaxed_pose(pose_names, T)
    root = None
    for _ in range(200):
        if walking:
            f = rng.uniform(0.45, 0.8) if rng.random() < IN_FRONT_CHANCE else rng.uniform(1.3, 1.0 + 6.0 / L)
            c = e + f * L * u + rng.uniform(-1.0, 1.0) * perp
            ang = np.arctan2(perp[1], perp[0]) + rng.choice([0.0, np.pi]) + rng.normal(0, np.radians(30))
            v = rng.uniform(0.9, 1.5) * np.array([np.cos(ang), np.sin(ang)])
            tc = rng.uniform(0.2, 0.8) * T / fps
            cand = c + (t - tc)[:, None] * v
            head = np.full(T, np.arctan2(v[0], -v[1]))
        else:
            f = rng.uniform(1.2, 1.0 + 6.0 / L)
            c = e + f * L * u + rng.uniform(-3.0, 3.0) * perp
            cand = np.tile(c, (T, 1))
            to_wearer = e - c
            head = np.full(T, np.arctan2(to_wearer[0], -to_wearer[1]) + rng.uniform(-np.pi / 2, np.pi / 2))
        if (np.linalg.norm(cand - eye[:, :2], axis=1).min() > CLEAR_OF_WEARER_M
                and np.linalg.norm(cand - partner_xy, axis=1).min() > CLEAR_OF_PARTNER_M):
            root = cand
            break
    if root is None:  # nowhere clear in 200 draws: stand far behind the partner
        root = np.tile(e + (L + 6.0) * u, (T, 1))
        head = np.zeros(T)
        walking = False
    if walking:
        _gait(pose, idx, 2 * np.pi * 0.9 * t + rng.uniform(0, 2 * np.pi), 1.0)
    else:  # a bystander shifts weight and moves the arms a little
        sway = np.sin(2 * np.pi * rng.uniform(0.2, 0.5) * t + rng.uniform(0, 2 * np.pi))
        pose[:, idx["spine03"], 2] = 0.08 * sway
        pose[:, idx["upperarm01.R"], 0] = rng.uniform(-0.6, 0.2) + 0.1 * sway
    return Distractor(pose, head, root, shape, clothes, skin, walking)


def draw_crowd(n: int, seed: int, eye: np.ndarray, partner_xy: np.ndarray, fps: float, body) -> list[Distractor]:
    return [draw_distractor(k, seed, eye, partner_xy, fps, body.pose_joint_names, body) for k in range(n)]
