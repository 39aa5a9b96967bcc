"""The body-model interface the fitting code uses, and nothing else.

A body maps parameters (leading batch axis B) to points in its *body frame*: metres, the model's
own axes rotated by ``global_orient`` and moved by ``transl``. The fitting then places the body in
a camera with ``cam_from_body`` = identity (the parameters are camera-frame directly), so
``transl`` is the paper's gamma.

Parameters (:class:`BodyParams`):
    global_orient: [B, 3] axis-angle, radians.
    transl: [B, 3] metres.
    body_pose: [B, P, 3] axis-angle per posed joint (``pose_joint_names``), radians.
    shape: [B, S] unconstrained shape code (the model maps it to its own shape space).
    hand_pose: [B, H, 3] axis-angle per finger joint (``hand_joint_names``: the left hand's 15,
        then the right's), or None: the fingers at rest (straight).
    face: [B, F] the face's parameters (``face_param_names``: SMPL-X's jaw rotation and
        expression coefficients; anny has none), or None: a neutral face.

Face points (``BodyOutput.face``, asked for with ``face=True``): the 51 landmarks of
:mod:`egomocap.body.face_landmarks` on the body's surface. Contact vertices (``BodyOutput.contact``)
unless ``contact=False``: the fit's stages without the contact term do not pay for them.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from ..errors import InputError


@dataclass
class BodyParams:
    global_orient: torch.Tensor  # [B, 3]
    transl: torch.Tensor  # [B, 3]
    body_pose: torch.Tensor  # [B, P, 3]
    shape: torch.Tensor  # [B, S] or [1, S] (shared)
    hand_pose: torch.Tensor | None = None  # [B, H, 3]; None: fingers at rest
    face: torch.Tensor | None = None  # [B, F]; None: a neutral face

    @property
    def batch_size(self) -> int:
        return self.global_orient.shape[0]

    @classmethod
    def from_arrays(cls, params: dict, frames=slice(None), dtype=torch.float32) -> "BodyParams":
        """The parameters of fitted frames (``bodies.npz: params``, a ``FitResult``'s), as tensors;
        ``hand_pose`` when the fit has fingers, ``face`` when it has face parameters."""
        t = lambda k: torch.as_tensor(params[k][frames], dtype=dtype) if k in params else None  # noqa: E731
        return cls(t("global_orient"), t("transl"), t("body_pose"), t("shape"), t("hand_pose"), t("face"))


@dataclass
class BodyOutput:
    keypoints: torch.Tensor  # [B, K, 3] detector keypoints of the requested joint set
    joints: torch.Tensor  # [B, J, 3] skeleton joints (``joint_names``)
    contact: torch.Tensor | None = None  # [B, C, 3] contact vertices (unless ``contact=False`` was asked)
    vertices: torch.Tensor | None = None  # [B, V, 3] full mesh, only when asked for
    face: torch.Tensor | None = None  # [B, 51, 3] face points (``face_landmarks.FITTED``), only when asked for


class BodyModel(torch.nn.Module):
    """Base class of body adapters. Subclasses set the names and implement ``forward``."""

    name: str = "body"
    pose_joint_names: list[str]
    joint_names: list[str]
    shape_dim: int
    hand_joint_names: list[str] = []  # the finger joints ``hand_pose`` rotates; empty: no fingers
    face_param_names: list[str] = []  # what ``face`` holds; empty: no face parameters
    has_face_points: bool = False  # whether ``forward(..., face=True)`` gives the 51 face points

    @property
    def num_pose_joints(self) -> int:
        return len(self.pose_joint_names)

    @property
    def num_hand_joints(self) -> int:
        return len(self.hand_joint_names)

    @property
    def num_face_params(self) -> int:
        return len(self.face_param_names)

    def zero_params(self, batch_size: int, dtype=torch.float32) -> BodyParams:
        z = lambda *s: torch.zeros(*s, dtype=dtype)  # noqa: E731
        return BodyParams(z(batch_size, 3), z(batch_size, 3), z(batch_size, self.num_pose_joints, 3),
                          z(batch_size, self.shape_dim))

    def stature(self, shape: torch.Tensor) -> torch.Tensor:
        """Standing height [Bs] in metres: the extent of the rest-pose mesh along the body's up
        axis (``axes_to_anny`` maps the body's axes to anny's, whose +Z is up)."""
        import numpy as np

        up = torch.as_tensor(np.asarray(getattr(self, "axes_to_anny", np.eye(3))).T @ [0.0, 0.0, 1.0],
                             dtype=shape.dtype)
        p = self.zero_params(shape.shape[0], shape.dtype)
        p.shape = shape
        h = self(p, "coco17", full_mesh=True).vertices @ up
        return h.max(1).values - h.min(1).values

    def check_params(self, p: BodyParams) -> None:
        """Raise a readable error naming the parameter whose shape is wrong."""
        B = p.global_orient.shape[0] if p.global_orient.ndim == 2 else -1
        expected = {"global_orient": (B, 3), "transl": (B, 3),
                    "body_pose": (B, self.num_pose_joints, 3)}
        for name, shape in expected.items():
            t = getattr(p, name)
            if tuple(t.shape) != shape:
                raise InputError(f"{self.name} body: {name} has shape {list(t.shape)}, expected "
                                 f"{list(shape)} (batch {B}, {self.num_pose_joints} posed joints)")
        if p.hand_pose is not None and tuple(p.hand_pose.shape) != (B, self.num_hand_joints, 3):
            raise InputError(f"{self.name} body: hand_pose has shape {list(p.hand_pose.shape)}, expected "
                             f"{[B, self.num_hand_joints, 3]} (batch {B}, {self.num_hand_joints} finger joints)")
        if p.face is not None and tuple(p.face.shape) != (B, self.num_face_params):
            raise InputError(f"{self.name} body: face has shape {list(p.face.shape)}, expected "
                             f"{[B, self.num_face_params]} (batch {B}, {self.num_face_params} face parameters)")
        if p.shape.ndim != 2 or p.shape.shape[1] != self.shape_dim or p.shape.shape[0] not in (1, B):
            raise InputError(f"{self.name} body: shape has shape {list(p.shape.shape)}, expected "
                             f"[{B} or 1, {self.shape_dim}]")

    def forward(self, params: BodyParams, joint_set: str, full_mesh: bool = False, face: bool = False,
                contact: bool = True) -> BodyOutput:
        raise NotImplementedError

    @property
    def faces(self) -> torch.Tensor:
        raise NotImplementedError

    def shape_prior(self, shape: torch.Tensor) -> torch.Tensor:
        """[B] negative log-prior of the shape code (0 at the population mean)."""
        raise NotImplementedError

    def pose_prior(self, body_pose: torch.Tensor) -> torch.Tensor:
        """[B] pose prior energy (0 at rest, grows outside the joints' anatomical range)."""
        raise NotImplementedError

    # The fingers' pull towards the relaxed hand (``anny_hands.RELAXED``), beside their ranges
    # (``anny_hands.RANGES``): per-frame noise in a hand's points is a large part of what a
    # finger's curl changes (``python benchmarks/hand_suite.py``; docs/decisions.md, *Fingers*).
    HAND_L2 = 0.1

    def hand_prior(self, hand_pose: torch.Tensor, weight: float | tuple[float, float, float] | None = None
                   ) -> torch.Tensor:
        """[B] the finger joints' prior energy: their ranges (``self.hand_limits``) and the pull
        towards the relaxed hand (``self.hand_mean``, axis-angle [H, 3]), which a body with
        fingers sets; ``weight`` that pull's (one, or per anatomical axis), else ``HAND_L2``."""
        from .anny_hands import hand_prior

        return hand_prior(hand_pose, self.hand_limits, self.hand_mean, self.HAND_L2 if weight is None else weight)

    def face_prior(self, face: torch.Tensor) -> torch.Tensor:
        """[B] the face parameters' prior energy (0 at a neutral face); a body with face
        parameters overrides it."""
        return face.square().sum(-1)
