"""anny's fingers: the 15 finger bones of each hand and their anatomical ranges.

anny has three bones per finger (``finger1-1`` .. ``finger5-3``; the thumb's ``finger1-1`` is its
carpometacarpal joint, the other fingers' ``-1`` their knuckle, with an unposed metacarpal bone
between it and the wrist). ``hand_pose`` rotates them in anny's ``local-ref`` axes, like the body
bones. The ranges are what a hand does (flexion towards the palm at the knuckles up to ~90
degrees, at the middle joints ~110, the end joints ~80; a little sideways spread at the knuckles,
almost none further out; little twist anywhere); the rest pose, straight fingers, is their zero.
"""

from __future__ import annotations

import torch

from .pose_limits import JointLimit, limit_energy

HAND_BONES = [f"finger{f}-{k}.{s}" for s in "LR" for f in range(1, 6) for k in range(1, 4)]

def finger_joint(bone: str) -> tuple[int, int, str]:
    """(finger 1-5 from the thumb, joint 1-3 from the knuckle, side 'L'/'R') of ``fingerF-K.S``."""
    return int(bone[6]), int(bone[8]), bone[-1]


# (flex lo, hi), twist max, side max per joint of a finger, radians; the thumb (finger1) apart
RANGES = {
    "thumb": [((-0.4, 0.9), 0.4, 0.6), ((-0.2, 1.0), 0.2, 0.25), ((-0.3, 1.4), 0.1, 0.1)],
    "finger": [((-0.4, 1.6), 0.15, 0.35), ((-0.05, 1.9), 0.1, 0.1), ((-0.1, 1.4), 0.1, 0.1)],
}


# The relaxed hand (flexion of each finger's three joints, the thumb's apart): how a hand rests
# when nothing holds it open or closed, as MANO's and SMPL-X's mean hand poses are. The fingers'
# prior pulls towards it, not towards the straight rest pose (docs/decisions.md, *Fingers*).
RELAXED = {"thumb": (0.2, 0.2, 0.2), "finger": (0.3, 0.5, 0.3)}


def relaxed_local(bones: list[str] = HAND_BONES) -> torch.Tensor:
    """[H, 3] (flexion, twist, side) of ``RELAXED`` for ``bones``."""
    out = torch.zeros(len(bones), 3)
    for i, bone in enumerate(bones):
        f, k, _ = finger_joint(bone)
        out[i, 0] = RELAXED["thumb" if f == 1 else "finger"][k - 1]
    return out


def hand_prior(hand_pose: torch.Tensor, limits: list[JointLimit], mean: torch.Tensor,
               weight: float | tuple[float, float, float]) -> torch.Tensor:
    """[B] the fingers' prior: squared excess outside each joint's range (``pose_limits``) plus
    ``weight`` times the squared distance from the relaxed hand ``mean`` [H, 3] (axis-angle);
    ``weight`` one number, or one per anatomical axis (flexion, twist, side) of each joint."""
    d = hand_pose - mean.to(hand_pose)
    if isinstance(weight, (int, float)):
        pull = weight * d.square().sum((1, 2))
    else:  # the joint frames' rows are orthonormal: equal weights give the same as one number
        frames = torch.stack([lim.frame for lim in limits]).to(d)
        local = torch.einsum("hij,bhj->bhi", frames, d)
        pull = (torch.tensor(weight).to(d) * local.square()).sum((1, 2))
    return limit_energy(hand_pose, limits, rest_weight=0.0) + pull


def palm_direction(heads: dict[str, torch.Tensor], side: str) -> torch.Tensor:
    """Unit vector out of the palm of hand ``side`` ('L'/'R') in the rest pose: across the hand
    (index knuckle to little finger's) crossed with along it (wrist to middle knuckle); the left
    hand is the mirror image, so its cross product turns round."""
    along = heads[f"finger3-1.{side}"] - heads[f"wrist.{side}"]
    across = heads[f"finger5-1.{side}"] - heads[f"finger2-1.{side}"]
    n = torch.linalg.cross(along, across) * (-1.0 if side == "L" else 1.0)
    return n / n.norm()


def hand_limits(heads: dict[str, torch.Tensor], tips: dict[str, torch.Tensor],
                bones: list[str] = HAND_BONES) -> list[JointLimit]:
    """The limits of ``bones`` (anny's finger bone names, in the order of the body's hand pose),
    from the rest bone heads (and each finger's tip, the end of its last bone), in the frame of
    ``pose_limits`` (flexion, twist, side). Any body whose pose axes are the rest pose's world
    axes can use them (SMPL-X names its joints in anny's terms for this)."""
    out = []
    for bone in bones:
        f, k, side = finger_joint(bone)
        child = tips[bone] if k == 3 else heads[f"finger{f}-{k + 1}.{side}"]
        d = child - heads[bone]
        d = d / d.norm()
        a = torch.linalg.cross(d, palm_direction(heads, side))  # flexion bends the finger into the palm
        a = a / a.norm()
        flex, twist, spread = RANGES["thumb" if f == 1 else "finger"][k - 1]
        out.append(JointLimit(bone, torch.stack([a, d, torch.linalg.cross(a, d)]), flex, (-twist, twist),
                              (-spread, spread)))
    return out


def anatomical_to_rotvec(limits: list[JointLimit], local: torch.Tensor) -> torch.Tensor:
    """[..., H, 3] (flexion, twist, side) per joint, radians -> axis-angle ``hand_pose``."""
    frames = torch.stack([lim.frame for lim in limits]).to(local)
    return torch.einsum("hji,...hj->...hi", frames, local)
