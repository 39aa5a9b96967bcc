"""Is the fitted world physically possible? Checked on every fit, reported, never silent.

A pan with almost no translation once gave SfM a wrong structure, a tilted ground and a wrong
gravity: "30/30 registered", a fit that converged, an overlay that looked right, and in the world
the partner upside down in the air above the camera. The fit's own numbers cannot see that; the
world can. In the metric, gravity-aligned world (+Z up) of a finished fit:

* **upright**: the partner's body within ``MAX_TILT_DEG`` of +Z, median over the detected frames
  where they stand or walk (both knees straighter than ``STRAIGHT_KNEE_DEG``: a sitter or a crouch
  leans on purpose). The trunk (mid-hip to mid-shoulder) is the measure where the hips are straight
  too; where the partner bends forward at the hips on straight legs (a dribbling player, a bow)
  it is the legs (mid-ankle to mid-hip). Both angles are the body's own, so an upside-down or
  tilted world still counts its frames;
* **on the ground**: the lower ankle's height above the ground plane, minus an ankle's height
  over the sole, within ``MAX_FOOT_OFFSET_M`` (median over frames), neither under the ground nor
  floating;
* **camera height**: the camera above the ground at a height a person can hold, within
  ``CAMERA_HEIGHT_M`` (median over frames).

And, not failing the check but warned about: **jumps**, frames between which the partner's
mid-hip moves faster than ``MAX_SPEED_M_S`` (a fit that put one frame's body metres deeper: a
confident detection of part of the person, a static camera's depth from size alone).

The result goes to ``fit/summary.json`` (``plausibility``), the report and a warning line.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..body import joint_sets

MAX_TILT_DEG = 20.0
STRAIGHT_KNEE_DEG = 150.0  # hip-knee-ankle angle above which a leg is straight (standing, walking)
# shoulder-hip-knee angle above which the trunk continues the legs; glamr-basketball's dribbler, seen
# leaning forward in the overlay, fits 80-135 deg on straight knees and his trunk was called 68 deg tilted
STRAIGHT_HIP_DEG = 150.0
MIN_STANDING_FRAMES = 3
# the length of the mean of the frames' unit up directions below which a tilt is the body fit's, frame to
# frame, rather than a wrong world's (the same in every frame); glamr-basketball's: 0.56-0.58, a turned world: ~1
TILT_AGREEMENT = 0.9
MAX_FOOT_OFFSET_M = 0.10
ANKLE_ABOVE_SOLE_M = 0.08  # an adult's ankle joint over the sole (anny and SMPL-X: 7-9 cm)
CAMERA_HEIGHT_M = (0.3, 2.5)
# a sprinter's top speed is 10-12 m/s; a partner's mid-hip faster than this between two detected
# frames jumped (glamr-basketball's session-31 fit: 14 m between two frames 0.1 s apart)
MAX_SPEED_M_S = 10.0
JUMPS_LISTED = 5


def _angle_deg(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """The angle at ``b`` between ``a`` and ``c`` [N, 3], in degrees."""
    u, v = a - b, c - b
    cos = (u * v).sum(1) / np.maximum(np.linalg.norm(u, axis=1) * np.linalg.norm(v, axis=1), 1e-9)
    return np.degrees(np.arccos(np.clip(cos, -1, 1)))


def jumps(hips_world: np.ndarray, detected: np.ndarray, times: np.ndarray, frame_indices: np.ndarray
          ) -> list[dict[str, Any]]:
    """Between consecutive detected frames, where the mid-hip [T, 3] (metric) moves faster than
    ``MAX_SPEED_M_S``: the video frames (``frame_indices``), the distance (m) and the speed."""
    det = np.flatnonzero(detected)
    out = []
    for a, b in zip(det[:-1], det[1:]):
        dt = float(times[b] - times[a])
        d = float(np.linalg.norm(hips_world[b] - hips_world[a]))
        if dt > 0 and d / dt > MAX_SPEED_M_S:
            out.append({"frames": [int(frame_indices[a]), int(frame_indices[b])], "metres": round(d, 2),
                        "speed_m_s": round(d / dt, 1)})
    return out


def check_world(keypoints_world: np.ndarray, joint_set: str, detected: np.ndarray,
                ground: np.ndarray | None, camera_centres: np.ndarray, metric: bool = True,
                times: np.ndarray | None = None, frame_indices: np.ndarray | None = None) -> dict[str, Any]:
    """The three checks on a metric world; ``ground`` is the plane (n, d) in that world.

    ``keypoints_world`` [T, K, 3] and ``camera_centres`` [T, 3] are metric; ``detected`` [T]
    marks the frames whose body rests on keypoints (filled frames are not evidence). A method
    that does not solve the scale (``em``, ``em+et``: S = 1) has no metric world: only the
    upright check applies (``metric=False``). ``times`` [T] (seconds) and ``frame_indices`` [T]:
    the jumps are looked for (:func:`jumps`), in a metric world.
    """
    out: dict[str, Any] = {"problems": []}
    tilt_varies = False  # the tilt is over the limit and differs frame to frame: the pose's, not the world's
    if not metric:
        ground = None
    frames = np.flatnonzero(detected)
    if len(frames) == 0:
        out["problems"].append("no detected frame to check")
        out["ok"], out["likely_cause"] = False, "the detections (none in this fit)"
        return out
    kw = keypoints_world[frames]
    body = joint_sets.body_set(joint_set)
    hips, shoulders = joint_sets.part_indices(body, "hip"), joint_sets.part_indices(body, "shoulder")
    knees, ankles = joint_sets.part_indices(body, "knee"), joint_sets.part_indices(body, "ankle")
    up = np.array([0.0, 0.0, 1.0]) if ground is None else np.asarray(ground[:3], float)
    up = up / np.linalg.norm(up)
    standing, straight_hips = np.ones(len(kw), bool), np.ones(len(kw), bool)
    if len(hips) == len(knees) == len(ankles) == len(shoulders) == 2:
        for s, h, k, a in zip(shoulders, hips, knees, ankles):
            standing &= _angle_deg(kw[:, h], kw[:, k], kw[:, a]) > STRAIGHT_KNEE_DEG
            straight_hips &= _angle_deg(kw[:, s], kw[:, h], kw[:, k]) > STRAIGHT_HIP_DEG
    out["standing_frames"] = int(standing.sum())
    if hips and shoulders and standing.sum() < MIN_STANDING_FRAMES:
        out["upright"] = "not checked: the partner never stands straight (bent knees in every frame)"
    elif hips and shoulders:
        st = kw[standing]
        trunk = st[:, shoulders].mean(1) - st[:, hips].mean(1)
        if ankles:  # bent forward at the hips on straight legs: the legs are the upright part
            legs = st[:, hips].mean(1) - st[:, ankles].mean(1)
            trunk = np.where(straight_hips[standing][:, None], trunk, legs)
        out["bent_at_hips_frames"] = int((standing & ~straight_hips).sum())
        unit = trunk / np.maximum(np.linalg.norm(trunk, axis=1, keepdims=True), 1e-9)
        tilt = float(np.degrees(np.arccos(np.clip(np.median(unit @ up), -1, 1))))
        # 1 where every frame's body points the same way: a tilt shared by all frames is the world's
        agree = float(np.linalg.norm(unit.mean(0)))
        out["tilt_deg"], out["tilt_agreement"] = round(tilt, 1), round(agree, 3)
        if tilt > MAX_TILT_DEG:
            out["problems"].append(f"the partner's body is {tilt:.0f} deg from upright (over {MAX_TILT_DEG:.0f}"
                                   f"{'; upside down' if tilt > 120 else ''})")
            tilt_varies = agree < TILT_AGREEMENT
    d = 0.0 if ground is None else float(ground[3])
    if ankles and ground is not None:
        foot = (kw[:, ankles] @ up + d).min(1) - ANKLE_ABOVE_SOLE_M
        off = float(np.median(foot))
        out["foot_offset_m"] = round(off, 3)
        if abs(off) > MAX_FOOT_OFFSET_M:
            out["problems"].append(f"the partner's feet are {abs(off):.2f} m {'under' if off < 0 else 'above'} "
                                   f"the ground (over {MAX_FOOT_OFFSET_M:.2f} m)")
    if ground is not None:
        h = float(np.median(camera_centres @ up + d))
        out["camera_height_m"] = round(h, 3)
        lo, hi = CAMERA_HEIGHT_M
        if not lo <= h <= hi:
            out["problems"].append(f"the camera is {h:.2f} m {'above' if h >= 0 else 'under'} the ground "
                                   f"(a person holds it {lo}-{hi} m up)")
    elif metric:
        out["problems"].append("no ground plane: feet and camera height not checked")
    if metric and times is not None and hips:
        jumped = jumps(keypoints_world[:, hips].mean(1), detected, np.asarray(times),
                       np.arange(len(detected)) if frame_indices is None else np.asarray(frame_indices))
        out["jumps"] = len(jumped)
        if jumped:
            worst = sorted(jumped, key=lambda j: -j["metres"])[:JUMPS_LISTED]
            out["largest_jumps"] = worst
            out["warnings"] = [f"the partner jumps in {len(jumped)} of {int(detected.sum()) - 1} steps between "
                               f"detected frames (over {MAX_SPEED_M_S:.0f} m/s), the largest "
                               + ", ".join(f"{j['metres']:.1f} m between frames {j['frames'][0]} and {j['frames'][1]}"
                                           for j in worst[:3])]
    out["ok"] = not out["problems"]
    if not out["ok"]:
        out["likely_cause"] = ("the body's 3D pose in some frames (the tilt varies frame to frame)"
                               if tilt_varies and len(out["problems"]) == 1 else "the cameras, the ground or the scale")
    return out
