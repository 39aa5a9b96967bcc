"""SMPL-X through the ``smplx`` package, for users who have the model files (they cannot ship).

Enabled by ``--body smplx --body-model-path P`` (a ``SMPLX_NEUTRAL.npz`` file or the folder that
holds it) or ``$EGOMOCAP_SMPLX_PATH``. Parameters follow the fitting interface: ``body_pose`` is
SMPL-X's 21 body joints (axis-angle), ``shape`` its first ``NUM_BETAS`` betas, ``hand_pose`` its
2 x 15 finger joints in SMPL-X's order (full axis-angle, not PCA; flat at zero), ``face`` its jaw
rotation (axis-angle, 3) and its expression coefficients (``num_expression_coeffs``, 10 by
default); the eyes stay at rest. The 51 face points are SMPL-X's own static landmarks
(``lmk_faces_idx``, ``lmk_bary_coords``; ``body.face_landmarks``).

Keypoints come from SMPL-X's own joint regressor and the vertex ids ``smplx`` uses for OpenPose
(nose, eyes, ears, toes, heels, finger tips); the joint-set recipes of
:mod:`egomocap.body.joint_sets` are written against anny's names, so ``BONE_NAMES`` translates
them. BODY_25B's head top has no SMPL-X joint: the head joint stands in for it (a few cm low).

Axes: SMPL-X's body frame is +Y up, +Z forward, +X the body's left; ``axes_to_anny`` maps it
to anny's (+Z up, -Y forward) for the fitting's initialisation.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch

from ..errors import InputError
from . import joint_sets
from .anny_hands import anatomical_to_rotvec, hand_limits, relaxed_local
from .base import BodyModel, BodyOutput, BodyParams

NUM_BETAS = 10
FINGERS = {1: "thumb", 2: "index", 3: "middle", 4: "ring", 5: "pinky"}


def _bone_names() -> dict[str, str]:
    out = {"neck03": "neck", "head": "head"}
    for s, side in (("L", "left"), ("R", "right")):
        out[f"wrist.{s}"] = f"{side}_wrist"
        for f, name in FINGERS.items():
            for k in (1, 2, 3):
                out[f"finger{f}-{k}.{s}"] = f"{side}_{name}{k}"
    return out


BONE_NAMES = _bone_names()  # anny bone (recipe "bone:") -> SMPL-X joint
TIP_NAMES = {"head": "head", **{f"finger{f}-3.{s}": f"{side}_{n}" for f, n in FINGERS.items()
                                for s, side in (("L", "left"), ("R", "right"))}}


def resolve_model_path(path: str | None) -> Path:
    path = path or os.environ.get("EGOMOCAP_SMPLX_PATH")
    if not path:
        raise InputError("--body smplx needs --body-model-path P or $EGOMOCAP_SMPLX_PATH "
                         "(the SMPL-X files cannot ship with egomocap; get them from smpl-x.is.tue.mpg.de)")
    p = Path(path)
    if p.is_dir():
        for name in ("SMPLX_NEUTRAL.npz", "smplx/SMPLX_NEUTRAL.npz"):
            if (p / name).is_file():
                return p / name
        raise InputError(f"{p}: no SMPLX_NEUTRAL.npz in this folder (or in smplx/)")
    if not p.is_file():
        raise InputError(f"{p}: SMPL-X model file not found")
    return p


class SmplxBody(BodyModel):
    name = "smplx"
    has_face_points = True

    def __init__(self, model_path: str | Path | None = None, dtype: torch.dtype = torch.float32):
        super().__init__()
        import smplx
        from smplx.joint_names import JOINT_NAMES

        path = resolve_model_path(None if model_path is None else str(model_path))
        self.model_path_used = path
        try:
            self.model = smplx.SMPLX(str(path), num_betas=NUM_BETAS, use_pca=False, flat_hand_mean=True,
                                     dtype=dtype, batch_size=1)
        except (KeyError, AttributeError, ValueError, OSError) as e:
            raise InputError(f"{path}: not a readable SMPL-X model file ({type(e).__name__}: {e})") from e
        for p in self.model.parameters():
            p.requires_grad_(False)
        self.dtype = dtype
        self.pose_joint_names = list(JOINT_NAMES[1:22])
        self.joint_names = list(JOINT_NAMES[:55])
        self.hand_joint_names = list(JOINT_NAMES[25:55])  # left_index1 .. right_thumb3
        self.face_param_names = ["jaw_x", "jaw_y", "jaw_z"] + [
            f"expression_{i}" for i in range(self.model.num_expression_coeffs)]
        self.shape_dim = NUM_BETAS
        self._index = {n: i for i, n in enumerate(JOINT_NAMES)}
        self.axes_to_anny = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])
        from .contact import smplx_contact_vertices

        ids, groups = smplx_contact_vertices(self)
        self.register_buffer("contact_ids", torch.as_tensor(ids, dtype=torch.long))
        self.register_buffer("contact_groups", torch.as_tensor(groups, dtype=torch.long))
        self.hand_limits = self._hand_limits()
        self.hand_mean = anatomical_to_rotvec(self.hand_limits, relaxed_local([lim.bone for lim in self.hand_limits]))

    def _hand_limits(self):
        """anny's finger ranges (``anny_hands``) on SMPL-X's rest joints and finger tips: SMPL-X's
        pose axes are its rest pose's, as anny's are."""
        with torch.no_grad():
            joints = self.model(return_verts=False).joints[0]  # the zero pose and shape
        anny_name = {v: k for k, v in BONE_NAMES.items()}
        heads = {anny_name[n]: joints[self._index[n]] for n in anny_name if n in self._index}
        tips = {b: joints[self._index[n]] for b, n in TIP_NAMES.items() if b != "head"}
        return hand_limits(heads, tips, [anny_name[n] for n in self.hand_joint_names])

    @property
    def faces(self) -> torch.Tensor:
        return torch.as_tensor(np.asarray(self.model.faces, dtype=np.int64))

    @property
    def rest_vertices(self) -> torch.Tensor:
        return self.model.v_template

    @property
    def skeleton_parents(self) -> list[int]:
        return [int(p) for p in self.model.parents[:55]]

    @property
    def lbs_weights(self) -> torch.Tensor:
        return self.model.lbs_weights

    @property
    def contact_vertex_ids(self) -> torch.Tensor:
        return self.contact_ids

    def _point(self, joints: torch.Tensor, name: str) -> torch.Tensor:
        if name.startswith("bone:"):
            key = BONE_NAMES.get(name[5:])
        elif name.startswith("tip:"):
            key = TIP_NAMES.get(name[4:])
        else:
            key = name
        if key is None or key not in self._index:
            raise InputError(f"smplx body: no SMPL-X point for keypoint ingredient '{name}'")
        return joints[:, self._index[key]]

    def forward(self, params: BodyParams, joint_set: str = "coco17", full_mesh: bool = False,
                face: bool = False, contact: bool = True) -> BodyOutput:
        self.check_params(params)
        B = params.batch_size
        z = lambda n: torch.zeros(B, n, dtype=params.transl.dtype)  # noqa: E731
        hand = params.hand_pose.reshape(B, 90) if params.hand_pose is not None else z(90)
        fp = params.face if params.face is not None else z(self.num_face_params)
        out = self.model(betas=params.shape.expand(B, -1), body_pose=params.body_pose.reshape(B, -1),
                         global_orient=params.global_orient, transl=params.transl,
                         left_hand_pose=hand[:, :45], right_hand_pose=hand[:, 45:], jaw_pose=fp[:, :3], leye_pose=z(3),
                         reye_pose=z(3), expression=fp[:, 3:], return_verts=True)
        joints, verts = out.joints, out.vertices
        rows = [sum(w * self._point(joints, n) for n, w in recipe.items()) for _, recipe in joint_sets.get(joint_set)]
        # smplx appends the 51 static face landmarks to its joints, last (no dynamic contour)
        return BodyOutput(keypoints=torch.stack(rows, 1), joints=joints[:, :55],
                          contact=verts[:, self.contact_ids] if contact else None,
                          vertices=verts if full_mesh else None,
                          face=joints[:, -51:] if face else None)

    # The face's prior: the expression coefficients are unit-variance PCA components (an L2, as
    # for the betas); the jaw opens about its x axis, from closed (0) to about 0.5 rad, and
    # hardly turns otherwise (SMPLify-X leaves it to a weak L2; here closing past 0 and turning
    # sideways cost more).
    JAW_SIDEWAYS = 10.0
    JAW_CLOSED = 100.0

    def face_prior(self, face: torch.Tensor) -> torch.Tensor:
        jaw, expr = face[:, :3], face[:, 3:]
        return (expr.square().sum(-1) + jaw[:, 0].square() + self.JAW_SIDEWAYS * jaw[:, 1:].square().sum(-1)
                + self.JAW_CLOSED * torch.relu(-jaw[:, 0]).square())

    def shape_prior(self, shape: torch.Tensor) -> torch.Tensor:
        """The usual L2 on the betas (they are unit-variance PCA coefficients)."""
        return (shape ** 2).sum(-1)

    def pose_prior(self, body_pose: torch.Tensor) -> torch.Tensor:
        """L2 on the body pose (no VPoser ships); a weak pull towards the rest pose."""
        return 0.1 * (body_pose ** 2).sum((-1, -2))
