"""Per-joint anatomical limits as a soft pose prior.

A joint's rotation vector ``r`` (axis-angle, radians, in the rest-pose axes) is expressed in the
joint's own frame ``F`` (rows: flexion axis, segment direction, side-bending axis):
``(flex, twist, side) = F r``. Each component outside its range costs the square of the excess;
inside the range a small L2 (``rest_weight``) prefers the rest pose. This is a proxy, exact only
for one-axis rotations; it is what anny needs in place of VPoser, which anny does not have.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass
class JointLimit:
    bone: str
    frame: torch.Tensor  # [3, 3] rows: flexion axis, segment direction, side axis
    flex: tuple[float, float]
    twist: tuple[float, float]
    side: tuple[float, float]


def limit_energy(body_pose: torch.Tensor, limits: list[JointLimit], rest_weight: float = 0.01) -> torch.Tensor:
    """body_pose [B, P, 3] -> [B] energy; ``limits`` in the order of the pose joints."""
    frames = torch.stack([lim.frame for lim in limits]).to(body_pose)  # [P, 3, 3]
    lo = torch.tensor([[lim.flex[0], lim.twist[0], lim.side[0]] for lim in limits]).to(body_pose)
    hi = torch.tensor([[lim.flex[1], lim.twist[1], lim.side[1]] for lim in limits]).to(body_pose)
    local = torch.einsum("pij,bpj->bpi", frames, body_pose)
    excess = torch.relu(lo - local) + torch.relu(local - hi)
    return (excess ** 2).sum((1, 2)) + rest_weight * (body_pose ** 2).sum((1, 2))
