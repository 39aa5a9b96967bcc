"""How the camera wearer's head moves, independently of what the partner does.

The four interactions (``motion.py``) each come with their own wearer (walking beside a touring
partner, standing before a greeting one). The camera stage must work for every head motion, so
the benchmark of cameras (``benchmarks/camera_motion.py``) pairs an interaction with one of
these wearer motions:

- ``standing``: eyes at standing height, a 1 cm sway, the gaze on the partner;
- ``turning``: standing, and the head turns away and back, up to +-60 deg of yaw and +-15 deg
  of pitch, each turn a minimum-jerk saccade whose peak speed is at most 300 deg/s;
- ``sitting``: seated eye height (0.72 of standing), small turns of +-20 deg;
- ``walk_stop_look``: walks along +Y, stops a third of the way in and looks around (turns of
  +-50 deg), walks on for the last third;
- ``orbiting``: walks round the partner at a slow walk, the gaze on them, loop after loop: a
  clip of any length that stays inside the rendered room (long clips, issue 16).

Every one of them turns the head about the neck: the eyes sit ``rotation.PIVOT_IN_CAMERA`` in
front of and above the pivot, so a turn also moves the camera (``Motion.pivot``). ``interaction``
keeps the interaction's own wearer (and its old seeds' truth).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..scene.rotation import PIVOT_IN_CAMERA
from .motion import Motion

WEARER_MOTIONS = ("interaction", "standing", "turning", "sitting", "walk_stop_look", "orbiting")
SITTING_EYE_RATIO = 0.72  # seated over standing eye height (about 1.2 m for a 1.65 m eye)
SACCADE_PEAK_DEG_S = 300.0
WALK_SPEED = 1.2  # m/s
ORBIT_SPEED = 0.6  # m/s: a slow walk round someone


def min_jerk(t: np.ndarray, t0: float, duration: float) -> np.ndarray:
    """0 before t0, 1 after t0 + duration, the minimum-jerk profile between (peak speed 1.875 /
    duration)."""
    s = np.clip((t - t0) / duration, 0.0, 1.0)
    return s ** 3 * (10 - 15 * s + 6 * s ** 2)


def head_turns(t: np.ndarray, rng: np.random.Generator, max_yaw_deg: float, max_pitch_deg: float,
               start: float = 0.0, stop: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Yaw and pitch offsets (radians) of a head that looks somewhere, holds 0.4-1.0 s, and looks
    somewhere else, between ``start`` and ``stop`` seconds; back to 0 at ``stop``."""
    stop = float(t[-1]) if stop is None else stop
    yaw, pitch = np.zeros_like(t), np.zeros_like(t)
    now, cur_y, cur_p = start, 0.0, 0.0
    while now < stop:
        last = now + 1.2 >= stop
        new_y = 0.0 if last else np.radians(rng.uniform(-max_yaw_deg, max_yaw_deg))
        new_p = 0.0 if last else np.radians(rng.uniform(-max_pitch_deg, max_pitch_deg))
        amp = np.degrees(max(abs(new_y - cur_y), abs(new_p - cur_p)))
        duration = max(0.15, 1.875 * amp / SACCADE_PEAK_DEG_S)
        s = min_jerk(t, now, duration)
        yaw += (new_y - cur_y) * s
        pitch += (new_p - cur_p) * s
        cur_y, cur_p = new_y, new_p
        now += duration + rng.uniform(0.4, 1.0)
        if last:
            break
    return yaw, pitch


def apply_wearer(m: Motion, wearer: str, fps: float, eye_height: float, rng: np.random.Generator) -> Motion:
    """``m`` with the wearer's eye path and head offsets replaced by ``wearer``'s."""
    if wearer not in WEARER_MOTIONS:
        raise ValueError(f"unknown wearer motion '{wearer}'; known: {', '.join(WEARER_MOTIONS)}")
    if wearer == "interaction":
        return m
    T = len(m.eye)
    t = np.arange(T) / fps
    pivot = np.zeros((T, 3))
    below = PIVOT_IN_CAMERA[1]  # the pivot sits this far under the eyes (camera y points down)
    pivot[:, 2] = eye_height - below + 0.01 * np.sin(2 * np.pi * 0.3 * t)
    pivot[:, 0] = 0.01 * np.sin(2 * np.pi * 0.2 * t + 1.0)
    yaw, pitch = np.zeros(T), np.zeros(T)
    if wearer == "turning":
        yaw, pitch = head_turns(t, rng, 60.0, 15.0, start=0.3)
    elif wearer == "sitting":
        pivot[:, 2] = SITTING_EYE_RATIO * eye_height - below + 0.005 * np.sin(2 * np.pi * 0.3 * t)
        yaw, pitch = head_turns(t, rng, 20.0, 8.0, start=0.5)
    elif wearer == "walk_stop_look":
        t_stop, t_go = t[-1] / 3, 2 * t[-1] / 3
        walked = WALK_SPEED * (np.minimum(t, t_stop) + np.clip(t - t_go, 0, None))
        pivot[:, 1] = walked
        phase = 2 * np.pi * 1.8 / 2 * walked / WALK_SPEED  # head bob at the step rate while walking
        moving = (t < t_stop) | (t > t_go)
        pivot[:, 2] += 0.02 * np.sin(2 * phase) * moving
        yaw, pitch = head_turns(t, rng, 50.0, 10.0, start=t_stop, stop=t_go)
    elif wearer == "orbiting":
        centre = m.root_xy.mean(0) if m.transl is None else m.transl[:, :2].mean(0)
        start = m.eye[0, :2] - centre
        r = max(float(np.linalg.norm(start)), 1.0)
        a = np.arctan2(start[1], start[0]) + ORBIT_SPEED / r * t
        pivot[:, :2] = centre + r * np.stack([np.cos(a), np.sin(a)], 1)
        pivot[:, 2] += 0.02 * np.sin(2 * np.pi * 1.8 * t)  # head bob at the step rate
    pitch = pitch + np.radians(rng.uniform(-3, 3))
    return replace(m, eye=pivot, look_yaw_offset=yaw, look_pitch=pitch, pivot=True)
