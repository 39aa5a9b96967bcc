"""The energy of one stage: which terms, at which weights, for each method (one preset each).

    E = sum_t E_M^t + lambda_C E_C + lambda_T E_T,   E_M = E_J + l_b E_b + l_t E_t

:func:`stage_weights` is the one place that decides a term's weight in a stage: the method's
terms (the paper's ablation rows, :data:`METHOD_TERMS`) at the stage's configured weights. A term
a method does not have is absent in every stage, whatever its configured weight; a term a stage
weights 0 is absent from that stage. :func:`energy` is pure: the weighted sum of the terms on one
:class:`~egomocap.fitting.terms.FitState`, and each term's value for the log.
"""

from __future__ import annotations

import math

import torch

from ..config import FitConfig, FitStage

METHODS = {"em": ("data",), "em+ec": ("data", "contact"), "em+et": ("data", "temporal"),
           "full": ("data", "contact", "temporal")}
# the terms of each method's energy: the data term E_M (reprojection, the detector's 3D bone
# directions where it gave them, the hands' and the face's 2D shape when the fingers and the face
# are fitted, shape and pose priors), and
# the term each later stage is named after; the learned motion prior beside the temporal term
METHOD_TERMS = {m: ("reprojection", "bones3d", "shape", "pose", "hands", "finger_smoothness", "face",
                    "face_smoothness",
                    *(st for st in stages if st != "data"), *(("motion",) if "temporal" in stages else ()))
                for m, stages in METHODS.items()}

# Camera corrections are free in the last stage but tied to SfM by this prior (the paper does
# not say how far they may move): 0.5 degree and 2 cm of standard deviation.
CAM_SIGMA_ROT = math.radians(0.5)
CAM_SIGMA_T = 0.02


def stages(cfg: FitConfig) -> list[FitStage]:
    """The configured stages the method runs, in order."""
    return [s for s in cfg.stages if s.name in METHODS[cfg.method]]


# The face's stage, after the method's when the face is fitted: the face's 2D shape turns the
# neck and the head (every other joint, the body's place and its shape held) and sets the face's
# own parameters, beside the body's reprojection and priors (and the temporal term where the
# method has it). Through every parameter in every stage, the face term turned the whole body
# (greeting at 2.5 m: head 9.9 -> 5.4 deg, the body's PA-MPJPE 76 -> 94 mm; through the neck and
# head only, but in every stage, still 76 -> 84 mm; docs/decisions.md, *The face*).
FACE_STAGE = "face"
FACE_STAGE_TERMS = ("reprojection", "pose", "face", "face_smoothness", "temporal", "motion")


def face_stage(cfg: FitConfig) -> FitStage:
    temporal = [s.w_temporal for s in stages(cfg) if s.w_temporal > 0 and "temporal" in METHOD_TERMS[cfg.method]]
    return FitStage(FACE_STAGE, iterations=cfg.face_iterations, lr=0.03, w_temporal=temporal[-1] if temporal else 0.0)


# The fingers' stage, after the method's when the fingers are fitted: the fingers alone move, the
# body held, under the hands' 2D shape at a weight the body stages cannot carry. Freer fingers in
# every stage (hands 0.1, smoothness 1) fitted the hands better but turned the arms and the body
# (greeting at 1 m: body PA-MPJPE 72 -> 87 mm); the body stages keep the fingers near their prior
# (hands 0.03, smoothness 10) and this stage fits them (docs/decisions.md, *Fingers*).
FINGER_STAGE = "fingers"
FINGER_STAGE_TERMS = ("reprojection", "pose", "hands", "finger_smoothness")
# The fingers' pull towards the relaxed hand in that stage, per anatomical axis (flexion, twist,
# sideways; ``body.hand_prior``): a finger joint flexes, the knuckles spread a little, nothing
# twists. With one weight (0.1) for all three the stage twisted the fingers to follow the points'
# noise (greeting at 1 m: hand PA-MPJPE 3.8 -> 6.3 mm; 4.2 with these). In every stage it turned
# the wrists instead, and the body's W-MPJPE rose by 4 mm (docs/decisions.md, *Fingers*).
FINGER_STAGE_HAND_L2 = (0.1, 30.0, 10.0)


def finger_stage(cfg: FitConfig) -> FitStage:
    return FitStage(FINGER_STAGE, iterations=cfg.finger_iterations, lr=0.06)


# The detector's 3D start, before the method's stages where the keypoints carry BlazePose's 3D
# points: the body's joints and its turn (not its place, shape or S) moved onto the 3D bones
# under the pose prior alone. From the rest pose the data stage kept a seated partner standing
# though the 3D said seated (the keypoint-level sitting suite with true 3D: thighs 80 deg from the
# truth with the term at 0.3, 11-16 after 200 iterations of this start; docs/decisions.md,
# *BlazePose's 3D bones*).
POSE3D_STAGE = "pose3d"
POSE3D_STAGE_TERMS = ("bones3d", "pose")
POSE3D_STAGE_W_BONES = 1.0


def pose3d_stage(cfg: FitConfig) -> FitStage:
    return FitStage(POSE3D_STAGE, iterations=cfg.pose3d_iterations, lr=0.05)


def stage_weights(cfg: FitConfig, stage: FitStage, has_scene: bool, has_stature: bool) -> dict[str, float]:
    """Term name -> weight in ``stage`` for ``cfg.method``. The contact term needs a scene; the
    stature term is there whenever the partner's height is known (given, or fixed by the scale)."""
    terms = METHOD_TERMS[cfg.method]
    w = {"reprojection": 1.0, "bones3d": cfg.w_bones3d, "shape": cfg.w_shape, "pose": cfg.w_pose,
         "hands": cfg.w_hand_shape,
         "finger_smoothness": cfg.w_finger_smoothness, "face": cfg.w_face, "face_smoothness": cfg.w_face_smoothness}
    if not w["bones3d"]:
        w.pop("bones3d")
    if has_stature:
        w["stature"] = 1.0
    if "contact" in terms and has_scene and stage.w_contact > 0:
        w["contact"] = stage.w_contact
    if "temporal" in terms and stage.w_temporal > 0:
        w["temporal"] = stage.w_temporal
        if cfg.motion_prior_file and cfg.w_motion > 0:
            w["motion"] = cfg.w_motion
    if stage.name != FACE_STAGE:  # the face's terms are its stage's alone
        w.pop("face"), w.pop("face_smoothness")
    else:  # and that stage has only the terms the neck's and head's rotations change
        w = {k: v for k, v in w.items() if k in FACE_STAGE_TERMS}
    if stage.name == POSE3D_STAGE:  # the 3D bones and the pose prior alone
        w = {k: v for k, v in w.items() if k in POSE3D_STAGE_TERMS}
        if "bones3d" in w:
            w["bones3d"] = POSE3D_STAGE_W_BONES
    if stage.name == FINGER_STAGE:  # the terms the fingers change, the hands' at that stage's weights
        w = {k: v for k, v in w.items() if k in FINGER_STAGE_TERMS}
        w.update(hands=cfg.finger_stage_w_hand_shape, finger_smoothness=cfg.finger_stage_w_smoothness)
    return w


def energy(state, terms: dict[str, tuple[float, object]], camera: tuple[torch.Tensor, torch.Tensor] | None = None
           ) -> tuple[torch.Tensor, dict[str, float]]:
    """sum of weight x term(state), and each term's own value; ``camera``: the per-frame
    (rotation vector, translation in SfM units) corrections, under their Gaussian prior."""
    total = 0.0
    logs: dict[str, float] = {}
    for name, (w, term) in terms.items():
        e, _ = term(state)
        total = total + w * e
        logs[name] = float(e.detach())
    if camera is not None:
        rot, t = camera
        cam = (rot / CAM_SIGMA_ROT).square().sum() + (t / state.scale / CAM_SIGMA_T).square().sum()
        total = total + cam
        logs["camera"] = float(cam.detach())
    return total, logs
