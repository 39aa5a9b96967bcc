"""The partner moved by real motion capture: BVH clips retargeted onto the body model.

Each interaction draws its clips from a folder of BVH files by the action in their names
(``ACTIONS``; the shared BNC clips are named ``dataset-1_<action>_<style>_<take>.bvh``): touring
by walks, jogging by runs, greeting by bows and waves, throw-and-catch by arm actions. A clip is
retargeted at the sequence's frame rate onto the partner's own shape (``body/retarget.py``), a
window of the sequence's length is cut from it at random, and the window is placed in the
world: walks turned so that they travel along +Y beside the wearer (``distance`` to the right),
standing actions turned to face the wearer at ``distance``. The recording's root trajectory
and foot contacts are kept (one constant shift puts the lowest sole of the window on the
ground, so the feet may lift), so the truth's feet in stance stay where they were planted.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import roma
import torch

from ..errors import InputError

# interaction -> the action words of its clips (a file's name, split at '_', has one of them)
ACTIONS = {"touring": ("walk",), "jogging": ("run", "jog"),
           "greeting": ("bow", "bye", "byebye", "wave", "greet"),
           "throw_catch": ("call", "guide", "respond", "throw", "catch", "point")}


def clips_for(folder: Path, interaction: str) -> list[Path]:
    """The BVH files in ``folder`` for ``interaction``: those whose names carry one of its action
    words; where no file in the folder is named so (CMU's ``02_01.bvh``, say), those whose
    motion is of its kind (:func:`kind_of_motion`)."""
    files = sorted(Path(folder).glob("*.bvh"))
    words = ACTIONS[interaction]
    named = [p for p in files if any(tok in words for tok in re.split(r"[_\s.]+", p.stem.lower()))]
    if named:
        return named
    if not any(any(tok in w for w in ACTIONS.values() for tok in re.split(r"[_\s.]+", p.stem.lower()))
               for p in files):
        found = [p for p in files if interaction in kind_of_motion(p)]
        if found:
            return found
    raise InputError(f"{folder}: no BVH clip for {interaction} (a file name with one of the words "
                     f"{', '.join(words)} between underscores, or, where no name says, a clip that "
                     f"moves like one: {KIND_RULE})")


# statures per second of the hips' horizontal travel (a 1.7 m adult: walking 1.2 m/s is 0.7,
# running 2.5 m/s is 1.5)
RUN_SPEED, WALK_SPEED = 1.1, 0.3
KIND_RULE = f"travelling at over {RUN_SPEED} statures/s runs, over {WALK_SPEED} walks, slower stands"


def kind_of_motion(path: Path) -> tuple[str, ...]:
    """The interactions a clip can stand for, by how fast its joints' centroid travels
    (``KIND_RULE``): the clip's own units do not matter, speed is in statures per second (the
    skeleton's height in its first frame); unreadable clips stand for nothing."""
    from ..export.bvh import read_bvh

    try:
        bvh = read_bvh(path)
        P = bvh.positions()
    except Exception:  # a file that is not a BVH clip is skipped, not fatal
        return ()
    up = 1  # BVH's +Y, as the retargeting reads it (``retarget.Y_UP_TO_Z_UP``)
    stature = float(np.ptp(P[0][:, up]))  # about the stature: the joints span the feet to the head
    # the joints' centroid (a root joint may stay at the origin while the hips carry the motion),
    # its median travel over one-second windows
    centre = P.mean(1)[:, [k for k in range(3) if k != up]]
    step = max(1, int(round(1.0 / bvh.frame_time)))
    if stature <= 0 or len(P) <= step:
        return ()
    speed = float(np.median(np.linalg.norm(centre[step:] - centre[:-step], axis=1))) / (step * bvh.frame_time) / stature
    if speed > RUN_SPEED:
        return ("jogging",)
    if speed > WALK_SPEED:
        return ("touring",)
    return ("greeting", "throw_catch")


def _yaw(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def mocap_partner(body, shape: torch.Tensor, folder: Path, interaction: str, distance: float, T: int, fps: float,
                  rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
    """Body pose [T, P, 3], global orientation [T, 3] (rotation vectors) and root translation
    [T, 3] of the partner in the sequence's world, and the clip used (its file name and window)."""
    from ..body.base import BodyParams
    from ..body.retarget import retarget

    clips = clips_for(folder, interaction)
    order = rng.permutation(len(clips))
    for i in order:
        r = retarget(body, clips[i], fps=fps, shape=shape)
        if r.frames >= T:
            break
    else:
        raise InputError(f"{folder}: no {interaction} clip lasts {T} frames at {fps:g} fps "
                         f"({len(clips)} tried); use fewer frames")
    start = int(rng.integers(0, r.frames - T + 1))
    pose, orient, transl = (a[start:start + T].astype(np.float64) for a in (r.body_pose, r.global_orient, r.transl))
    R = roma.rotvec_to_rotmat(torch.as_tensor(orient)).numpy()
    if interaction in ("touring", "jogging"):  # travel along +Y, the partner to the wearer's right
        d = transl[-1, :2] - transl[0, :2]
        turn = np.arctan2(d[0], d[1]) if np.linalg.norm(d) > 0.2 else 0.0
        A = _yaw(turn)  # the direction of travel onto +Y
        anchor = np.array([distance, 0.4])
        pin = transl[0, :2]
    else:  # face the wearer, who stands at the origin looking along +Y: anny faces -Y at rest
        f = R[0] @ np.array([0.0, -1.0, 0.0])
        A = _yaw(-np.arctan2(f[0], -f[1]))  # the facing direction onto -Y
        anchor = np.array([0.0, distance])
        pin = transl[:, :2].mean(0)
    R = A @ R
    transl = transl - np.r_[pin, 0.0]
    transl = transl @ A.T + np.r_[anchor, 0.0]
    orient = roma.rotmat_to_rotvec(torch.as_tensor(R)).numpy()
    # one shift for the whole window: its lowest sole touches the ground
    dt = body.dtype
    with torch.no_grad():
        out = body(BodyParams(torch.as_tensor(orient, dtype=dt), torch.as_tensor(transl, dtype=dt),
                              torch.as_tensor(pose, dtype=dt), shape.to(dt)), "coco17")
    transl[:, 2] -= float(out.contact[..., 2].min())
    return pose, orient, transl, f"{clips[i].name} frames {start}-{start + T - 1} at {fps:g} fps"
