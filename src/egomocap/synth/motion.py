"""Procedural motion of the partner and of the camera wearer for the paper's four interactions.

Everything here is metric, in a gravity-aligned world (+Z up, ground at z = 0), and seeded.

Partner: a gait (hips, knees, ankles and arms swinging at the step rate) carried along a path,
or standing with an upper-body action (waving, throwing). Camera wearer: at the given eye height
(drawn per sequence from the adult population by ``sequence.SynthSpec``),
head bob at the step rate, and quick head turns (sudden yaw offsets that relax) that push the
partner towards or past the frame edge, so that partial frames occur at close range.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

INTERACTIONS = ("greeting", "touring", "jogging", "throw_catch")


@dataclass
class Motion:
    body_pose: np.ndarray  # [T, P, 3] local-ref axis-angle for the body's pose joints
    heading: np.ndarray  # [T] yaw about +Z applied to anny's frame (0: the partner faces -Y)
    root_xy: np.ndarray  # [T, 2] pelvis position on the ground plane
    eye: np.ndarray  # [T, 3] camera wearer's eye
    look_yaw_offset: np.ndarray  # [T] head-turn offset added to the gaze (radians)
    look_pitch: np.ndarray  # [T] gaze pitch offset (radians)
    pivot: bool = False  # ``eye`` is the neck's pivot, and the eyes sit in front of it (wearer.py)
    global_orient: np.ndarray | None = None  # [T, 3] and [T, 3]: the partner placed by motion capture
    transl: np.ndarray | None = None  # (mocap.py), replacing heading, root_xy and the standing rule
    source: str = "procedural"
    events: dict = field(default_factory=dict)  # when the arms act (fingers.interaction_hands' masks)
    hand_pose: np.ndarray | None = None  # [T, H, 3] the fingers (fingers.hand_pose); None: straight


def _pose_index(names: list[str]):
    return {n: i for i, n in enumerate(names)}


def _gait(pose: np.ndarray, idx: dict, phase: np.ndarray, amp: float) -> None:
    s, c = np.sin(phase), np.cos(phase)
    for side, sign in (("L", 1.0), ("R", -1.0)):
        ss = sign * s
        pose[:, idx[f"upperleg01.{side}"], 0] = -0.45 * amp * ss  # hip flexion is -x (leg forward)
        # the knee bends while the leg swings forward (hip angle rising: sign * cos > 0), so the
        # straight-kneed stance foot moves backwards under the pelvis while the body moves on.
        # (It bent on the backward swing before, and the stance foot slid forwards: median heel
        # speed in stance 284 mm/frame for touring at 120 mm/frame of root speed, 672 at 260 for
        # jogging; now 70 and 180-200. Not zero: the gait is sinusoidal, with no foot locking.)
        pose[:, idx[f"lowerleg01.{side}"], 0] = amp * (0.15 + 0.55 * np.clip(sign * c, 0, None))
        pose[:, idx[f"foot.{side}"], 0] = -0.15 * amp * ss
        pose[:, idx[f"upperarm01.{side}"], 0] = 0.4 * amp * ss  # arms swing against the legs
        pose[:, idx[f"lowerarm01.{side}"], 0] = 0.0
    pose[:, idx["spine03"], 2] = 0.08 * amp * s  # counter-rotation of the trunk


def relaxed_pose(pose_names: list[str], T: int) -> tuple[np.ndarray, dict]:
    """[T, P, 3] the relaxed standing pose (rest is an A-pose: the arms brought down a little,
    the elbows bent) and the pose joints' index by name."""
    idx = _pose_index(pose_names)
    pose = np.zeros((T, len(pose_names), 3))
    for side, sign in (("L", 1.0), ("R", -1.0)):
        pose[:, idx[f"upperarm01.{side}"], 1] = sign * 0.35
        pose[:, idx[f"lowerarm01.{side}"], 0] = 0.3
    return pose, idx


def make_motion(interaction: str, distance: float, T: int, fps: float, pose_names: list[str],
                rng: np.random.Generator, eye_height: float = 1.65) -> Motion:
    if interaction not in INTERACTIONS:
        raise ValueError(f"unknown interaction '{interaction}'; known: {', '.join(INTERACTIONS)}")
    t = np.arange(T) / fps
    pose, idx = relaxed_pose(pose_names, T)
    speed = {"greeting": 1.1, "touring": 1.2, "jogging": 2.6, "throw_catch": 0.0}[interaction]
    step_hz = {"greeting": 1.8, "touring": 1.8, "jogging": 2.8, "throw_catch": 1.8}[interaction]
    amp = 1.6 if interaction == "jogging" else 1.0
    phase = 2 * np.pi * step_hz / 2 * t + rng.uniform(0, 2 * np.pi)
    heading = np.zeros(T)
    root = np.zeros((T, 2))
    eye = np.zeros((T, 3))
    events = {}
    if interaction == "greeting":
        # the partner walks up from distance + 2.5 m to the given distance, stops and waves
        start = distance + 2.5
        walk_T = int(min(T * 0.6, 2.5 / speed * fps))
        d = np.concatenate([np.linspace(start, distance, walk_T), np.full(T - walk_T, distance)])
        root[:, 1] = d
        heading[:] = 0.0  # anny faces -Y: towards the wearer, who looks along +Y
        walking = np.arange(T) < walk_T
        g = pose.copy()
        _gait(g, idx, phase, amp)
        pose[walking] = g[walking]
        wave = ~walking
        events["waving"] = wave
        pose[wave, idx["upperarm01.R"], 1] = -1.9  # raise the right arm sideways
        pose[wave, idx["lowerarm01.R"], 0] = 1.2 + 0.4 * np.sin(2 * np.pi * 2.0 * t[wave])
        eye[:, :2] = 0.0
    elif interaction in ("touring", "jogging"):
        # side by side: both move along +Y; the partner walks at ``distance`` to the right
        root[:, 0] = distance
        root[:, 1] = speed * t + 0.4
        eye[:, 1] = speed * t
        heading[:] = np.pi  # turned to face +Y, like the wearer
        _gait(pose, idx, phase, amp)
    else:  # throw_catch: standing face to face, throwing with the right arm every 2 s
        root[:, 1] = distance
        heading[:] = 0.0
        cyc = (t % 2.0) / 2.0
        events["throw_cycle"] = cyc
        swing = np.sin(2 * np.pi * cyc)
        pose[:, idx["upperarm01.R"], 0] = -1.2 * np.clip(swing, 0, None) + 0.6 * np.clip(-swing, 0, None)
        pose[:, idx["lowerarm01.R"], 0] = 0.5 + 0.6 * np.abs(swing)
        pose[:, idx["spine03"], 2] = 0.2 * swing
        pose[:, idx["upperleg01.L"], 0] = -0.2 * np.clip(swing, 0, None)
    # camera wearer: eye height, head bob at the step rate, small sway
    eye[:, 2] = eye_height + 0.02 * np.sin(2 * phase) * (speed > 0) + 0.005 * np.sin(2 * np.pi * 0.3 * t)
    eye[:, 0] += 0.02 * np.sin(phase)
    # quick head turns: a few sudden yaw offsets (20-40 degrees) that relax over ~0.7 s
    yaw = np.zeros(T)
    n_turns = max(1, int(T / fps / 2.5))
    for _ in range(n_turns):
        t0 = rng.uniform(0.1, 0.9) * T / fps
        amp_turn = rng.choice([-1, 1]) * np.radians(rng.uniform(20, 40))
        rise = np.clip((t - t0) / 0.15, 0, 1)
        decay = np.exp(-np.clip(t - t0 - 0.15, 0, None) / 0.7)
        yaw += amp_turn * rise * decay
    pitch = np.radians(rng.uniform(-5, 5)) + 0.03 * np.sin(2 * np.pi * 0.5 * t)
    return Motion(pose, heading, root, eye, yaw, pitch, events=events)
