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
    """The BVH files in ``folder`` whose names carry one of ``interaction``'s action words."""
    words = ACTIONS[interaction]
    found = [p for p in sorted(Path(folder).glob("*.bvh"))
             if any(tok in words for tok in re.split(r"[_\s.]+", p.stem.lower()))]
    if not found:
        raise InputError(f"{folder}: no BVH clip for {interaction} (a file name with one of the words "
                         f"{', '.join(words)} between underscores)")
    return found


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
