"""Procedural finger motion for the synthetic partner: hand shapes over time, per interaction.

A hand shape is the (flexion, twist, side) of each of a hand's 15 finger joints (thumb, index,
middle, ring, little finger; three joints each, from the knuckle out), in the anatomical frames
of the body's finger ranges (``body.hand_limits``, ``anny_hands``), so the same shapes drive anny
and SMPL-X. The shapes are the gestures of the issue's list: an open hand (waving), pointing,
grasping (holding a ball), a fist (jogging), counting on the fingers; the interactions use them
at the times their arms do (``motion.make_motion``), blended over ~0.3 s, each joint's flexion
varied per sequence by up to 40%.
"""

from __future__ import annotations

import numpy as np
import torch

from ..body.anny_hands import RELAXED, anatomical_to_rotvec, finger_joint

FINGER_ORDER = ("thumb", "index", "middle", "ring", "little")  # anny's finger1 .. finger5
# flexion (knuckle, middle, end joint) of a finger in each shape; the thumb its own
CURL = {"straight": (0.0, 0.0, 0.0), "relaxed": RELAXED["finger"], "grasp": (0.6, 0.8, 0.5),
        "loose_fist": (1.0, 1.3, 0.6), "fist": (1.4, 1.7, 1.0)}
THUMB = {"straight": (0.0, 0.0, 0.0), "relaxed": RELAXED["thumb"], "grasp": (0.5, 0.3, 0.3),
         "loose_fist": (0.4, 0.4, 0.5), "fist": (0.6, 0.6, 0.8)}
# sideways spread of the knuckles of an open hand, towards the thumb (index) and away (ring, little)
SPREAD = {"index": 0.15, "middle": 0.0, "ring": -0.1, "little": -0.25}


def shape(curls: dict[str, str], spread: float = 0.0, side: str = "R") -> np.ndarray:
    """[15, 3] one hand: ``curls`` names each finger's curl (``CURL`` keys); ``spread`` (0-1)
    opens the knuckles sideways. The left hand's sideways axis is the mirror of the right's."""
    out = np.zeros((15, 3))
    for f, name in enumerate(FINGER_ORDER):
        out[3 * f:3 * f + 3, 0] = (THUMB if name == "thumb" else CURL)[curls.get(name, "relaxed")]
        if name in SPREAD:
            out[3 * f, 2] = spread * SPREAD[name] * (1.0 if side == "L" else -1.0)
    return out


def gesture(name: str, side: str) -> np.ndarray:
    """[15, 3] a named hand shape: open, relaxed, point, grasp, loose_fist, fist, or count1..count5
    (that many fingers up, index first, the thumb last)."""
    if name == "open":
        return shape({f: "straight" for f in FINGER_ORDER}, spread=1.0, side=side)
    if name in CURL:
        return shape({f: name for f in FINGER_ORDER}, side=side)
    if name == "point":
        return shape({"index": "straight", "middle": "fist", "ring": "fist", "little": "fist", "thumb": "grasp"},
                     side=side)
    if name.startswith("count"):
        n = int(name[5:])
        up = ("index", "middle", "ring", "little", "thumb")[:n]
        return shape({f: "straight" if f in up else "fist" for f in FINGER_ORDER}, spread=0.5, side=side)
    raise ValueError(f"unknown hand gesture '{name}'")


def timeline(names: list[str], side: str, fps: float, rng: np.random.Generator, blend_s: float = 0.3) -> np.ndarray:
    """[T, 15, 3] the hand in the gesture ``names[t]`` of each frame, blended over ``blend_s``,
    each joint's flexion scaled by a factor in 0.6-1.4 drawn once for the sequence: people hold
    their hands more open or more closed, and the fit's prior is centred on ``RELAXED``, which
    must not be the truth."""
    target = np.stack([gesture(n, side) for n in names])
    k = max(1, int(round(blend_s * fps)))
    if k > 1 and len(names) > 1:
        pad = np.pad(target, ((k // 2, k - 1 - k // 2), (0, 0), (0, 0)), mode="edge")
        target = np.stack([pad[t:t + k].mean(0) for t in range(len(names))])
    target[..., 0] *= rng.uniform(0.6, 1.4, 15)
    return target


def interaction_hands(interaction: str, t: np.ndarray, fps: float, rng: np.random.Generator,
                      waving: np.ndarray | None = None, throw_cycle: np.ndarray | None = None
                      ) -> tuple[list[str], list[str]]:
    """The gesture of the left and the right hand in each frame: greeting waves with an open
    right hand (``waving`` frames), touring points with the right index for 1-2 s, jogging
    runs with loose fists, throw-and-catch grasps the ball with the right hand, opens it at the
    release (``throw_cycle``: 0-1 through each 2 s throw) and counts on the left hand's fingers."""
    T = len(t)
    left, right = ["relaxed"] * T, ["relaxed"] * T
    if interaction == "greeting" and waving is not None:
        right = ["open" if w else "relaxed" for w in waving]
    elif interaction == "touring":
        start = rng.uniform(0.2, 0.6) * t[-1] if T > 1 else 0.0
        length = rng.uniform(1.0, 2.0)
        right = ["point" if start <= x < start + length else "relaxed" for x in t]
    elif interaction == "jogging":
        left = right = ["loose_fist"] * T
    elif interaction == "throw_catch" and throw_cycle is not None:
        right = ["open" if 0.2 <= c < 0.45 else "grasp" for c in throw_cycle]  # released near the swing's top
        left = [f"count{1 + int(x / 1.5) % 5}" for x in t]  # a finger more every 1.5 s
    return left, right


def hand_pose(limits, interaction: str, T: int, fps: float, rng: np.random.Generator, **masks) -> np.ndarray:
    """[T, H, 3] axis-angle finger pose of the body whose finger ranges are ``limits`` (one per
    finger joint of its hand pose, in its order, named as anny's bones ``fingerF-K.S``)."""
    t = np.arange(T) / fps
    left, right = interaction_hands(interaction, t, fps, rng, **masks)
    local = for_limits(limits, timeline(left, "L", fps, rng), timeline(right, "R", fps, rng))
    return anatomical_to_rotvec(limits, torch.as_tensor(local, dtype=limits[0].frame.dtype)).double().numpy()


def for_limits(limits, left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """[..., H, 3] the two hands' shapes ([..., 15, 3] each, thumb to little finger) in the order
    of a body's finger joints (``limits``, named as anny's bones ``fingerF-K.S``)."""
    hands = {"L": left, "R": right}
    rows = []
    for lim in limits:
        f, k, side = finger_joint(lim.bone)
        rows.append(hands[side][..., 3 * (f - 1) + k - 1, :])
    return np.stack(rows, -2)
