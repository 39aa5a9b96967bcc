"""The multi-stage optimisation of the paper (Sec. 3.5), all frames together, batched.

The pieces: the variables (:class:`FitVariables`), the energy of each stage
(:mod:`.energy`: one preset of terms per method, a pure weighted sum), the scale's cues
(:mod:`.scale_prior`), and :class:`Fitter`, which runs the stages with their hooks (before a
stage: one shared shape, the initial scale, undetected frames placed; during the data stage: the
limbs' weights annealed and gross detections dropped).

Variables: per-frame camera-frame body pose, orientation and translation (metric, the paper's
gamma); the shape (per frame in the data stage, then the median of those, shared); the scale
S (scene units per metre, optimised as log S); and a per-frame correction of world_from_cam.
Stages are :class:`~egomocap.config.FitStage` objects; ``method`` picks the paper's ablation rows.

Several people (``--people``) are several Fitters run together (:func:`run_together`): the sum
of their energies, with S and the camera corrections shared (``SHARED``).

World coordinates: ``X_world_sfm = world_from_cam (S X_cam)``; the metric world is the SfM world
divided by S, which is where contact and acceleration are measured.
"""

from __future__ import annotations

import copy
import dataclasses
import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np
import roma
import torch

from ..body import face_landmarks, joint_sets
from ..config import FitConfig, FitStage, check_height
from ..errors import EgomocapError
from ..types import CameraTrack, Keypoints2D, SceneMesh
from . import energy as energies
from . import scale_prior
from .energy import METHODS  # noqa: F401 - the methods' stages, imported from here by callers
from .init import initial_params
from .terms import (Bones3D, Contact, FaceShape, FitState, HandShape, Motion, PosePrior, Reprojection, ShapePrior,
                    Smoothness, Stature, Temporal)

log = logging.getLogger(__name__)

# Torso joints lead the first part of the data stage (SMPLify-X's annealing of per-joint weights):
# limbs start at this weight and reach 1 after ANNEAL_FRACTION of the iterations.
LIMB_WEIGHT_START = 0.1
ANNEAL_FRACTION = 0.3
# Detections the part-fitted body cannot reach are dropped at these fractions of the data stage
# (see Fitter.reject_outliers).
REJECT_AT = (0.3, 0.5, 0.7)
# A frame with fewer detected joints than this is placed between its neighbours (fill_undetected).
MIN_FOUND = 3
# A hand with fewer of its 20 finger points detected is given its neighbours' finger pose (fill_hands).
MIN_HAND_FOUND = 5
EDGE_FRAMES = 5
TORSO = ("shoulder", "hip", "neck", "midhip")  # joint_sets.part_indices: both sides, any convention


def metric_world(points_cam: torch.Tensor, R: torch.Tensor, t: torch.Tensor, S) -> torch.Tensor:
    """[T, N, 3] camera-frame points (metres) in the metric world, through each frame's camera
    (rotation R [T, 3, 3], centre t [T, 3] in SfM units): ``R x + t / S``. Differentiable in
    all four; the fit's one camera-to-world map."""
    return torch.einsum("tij,tnj->tni", R, points_cam) + (t / S)[:, None]


def between_found(found: torch.Tensor):
    """For the frames not ``found`` [T] (bool): the found frames ``idx``, the missing ones
    ``miss``, the found frames before (a) and after (b) each, and its weight w between them
    (before the first or after the last found frame a == b and w = 0: held)."""
    idx = torch.nonzero(found)[:, 0]
    miss = torch.nonzero(~found)[:, 0]
    a = idx[(torch.searchsorted(idx, miss) - 1).clamp(min=0)]
    b = idx[torch.searchsorted(idx, miss).clamp(max=len(idx) - 1)]
    w = torch.where(b > a, (miss - a).double() / (b - a).clamp(min=1).double(), torch.zeros(len(miss), dtype=torch.float64))
    return idx, miss, a, b, w


@dataclass
class FitVariables:
    """What Adam moves. Leading axis T (frames) except ``shape`` (T in the data stage with
    ``fit.shape_per_frame``, else 1) and ``log_scale`` (a scalar)."""

    global_orient: torch.Tensor  # [T, 3] axis-angle, camera frame
    transl: torch.Tensor  # [T, 3] metres, camera frame
    body_pose: torch.Tensor  # [T, P, 3]
    shape: torch.Tensor  # [T or 1, D]
    log_scale: torch.Tensor  # log S
    cam_rot: torch.Tensor  # [T, 3] correction of world_from_cam's rotation (axis-angle)
    cam_t: torch.Tensor  # [T, 3] correction of its translation, SfM units
    hand_pose: torch.Tensor  # [T, H, 3] finger joints; H = 0 when the fingers are not fitted
    face: torch.Tensor  # [T, F] the face's parameters; F = 0 when the face is not fitted or has none

    NAMES = ("global_orient", "transl", "body_pose", "shape", "log_scale", "cam_rot", "cam_t", "hand_pose", "face")

    def __getitem__(self, name: str) -> torch.Tensor:
        return getattr(self, name)

    def __setitem__(self, name: str, value: torch.Tensor) -> None:
        setattr(self, name, value)

    def items(self):
        return ((n, getattr(self, n)) for n in self.NAMES)

    def detached(self) -> "FitVariables":
        return FitVariables(**{n: t.detach().clone() for n, t in self.items()})


class FitDivergedError(EgomocapError):
    pass


@dataclass
class FitResult:
    params: dict[str, np.ndarray]
    scale: float
    world_from_cam: np.ndarray  # [T, 4, 4] corrected cameras (SfM units)
    keypoints_world: np.ndarray  # [T, K, 3] metric world
    keypoints_cam: np.ndarray
    joints_world: np.ndarray
    joints_cam: np.ndarray
    face_cam: np.ndarray | None = None  # [T, 51, 3] the body's face points (a body that has them)
    history: dict[str, list[dict[str, float]]] = field(default_factory=dict)
    wall_s: dict[str, float] = field(default_factory=dict)


class Fitter:
    def __init__(self, body, keypoints: Keypoints2D, cameras: CameraTrack, scene: SceneMesh | None,
                 cfg: FitConfig, fps: float | None = None):
        """``fps``: the frames' rate, which a learned motion prior (``cfg.motion_prior_file``) needs."""
        if len(keypoints) != len(cameras):
            raise EgomocapError(f"keypoints have {len(keypoints)} frames but cameras {len(cameras)}")
        self.body, self.cfg, self.scene = body, cfg, scene
        # a metric world (a headset's trajectory): S is 1 and stays; its cues become checks
        self.metric = bool(getattr(cameras, "metric", False))
        eye = scale_prior.eye_height(cfg.wearer_height)[0]
        self.S_eye = scale_prior.initial_scale(cameras, scene, eye) if scene is not None else None
        self.joint_set = keypoints.joint_set
        dt = body.dtype
        self.T = len(keypoints)
        self.obs = torch.as_tensor(keypoints.xyc, dtype=dt)
        self.K = torch.as_tensor(cameras.K, dtype=dt)
        w = torch.as_tensor(cameras.world_from_cam, dtype=dt)
        self.R_wc0, self.t_wc0 = w[:, :3, :3], w[:, :3, 3]
        names = joint_sets.names(self.joint_set)
        self.base_k = torch.tensor(joint_sets.joint_weights(self.joint_set), dtype=dt)
        self.torso = torch.zeros(len(names), dtype=torch.bool)
        self.torso[joint_sets.part_indices(self.joint_set, *TORSO)] = True
        init = initial_params(body, keypoints.xyc, self.joint_set, cameras.K,
                              np.transpose(cameras.world_from_cam[:, :3, :3], (0, 2, 1)))
        T, P = self.T, body.num_pose_joints
        # the fingers are fitted where the keypoints have both hands and the body has finger joints
        hands = joint_sets.hand_points(self.joint_set)  # each hand's 21 points, the wrist first
        self.fingers = bool(cfg.fingers and body.num_hand_joints and len(hands) == 2)
        self.hand_points = [hands[side][1:] for side in ("left", "right")] if self.fingers else None
        # the face is fitted where the keypoints have face landmarks and the body has face points
        face_obs = face_landmarks.fitted_points(keypoints.face)
        self.face = bool(cfg.face and body.has_face_points and face_obs is not None
                         and ((face_obs[..., 2] > 0).sum(1) >= FaceShape.MIN_POINTS).any())
        F = body.num_face_params if self.face else 0
        self.head_joints = torch.tensor([any(w in n.lower() for w in ("neck", "head")) for n in body.pose_joint_names])
        self.v = FitVariables(
            global_orient=torch.tensor(init["global_orient"], dtype=dt),
            transl=torch.tensor(init["transl"], dtype=dt),
            body_pose=torch.zeros(T, P, 3, dtype=dt),
            shape=torch.zeros(T if cfg.shape_per_frame else 1, body.shape_dim, dtype=dt),
            log_scale=self._initial_log_scale(cfg.method, cameras),
            cam_rot=torch.zeros(T, 3, dtype=dt),
            cam_t=torch.zeros(T, 3, dtype=dt),
            hand_pose=torch.zeros(T, body.num_hand_joints if self.fingers else 0, 3, dtype=dt),
            face=torch.zeros(T, F, dtype=dt))
        self.reproj = Reprojection(self.obs, self.K, cfg.sigma_joint_px, self.base_k.clone(),
                                   keypoints.image_size, cfg.border_px)
        # the detector's 3D bone directions, where the keypoints are MediaPipe's and carry them
        has_3d = keypoints.pose3d is not None and self.joint_set.startswith("mediapipe33") \
            and bool((keypoints.pose3d[..., 3] > 0).any())
        self.bones3d = Bones3D(torch.as_tensor(keypoints.pose3d, dtype=dt), self.joint_set, cfg.sigma_bones3d,
                               self.obs[..., 2]) if has_3d else None
        gmm = None
        if cfg.pose_prior_file:
            from ..body.gmm_prior import GmmPrior

            gmm = GmmPrior.load(cfg.pose_prior_file)
            if gmm.model != body.name or gmm.means.shape[1] != 3 * body.num_pose_joints:
                raise EgomocapError(f"{cfg.pose_prior_file}: a prior for the '{gmm.model}' body "
                                    f"({gmm.means.shape[1]} values), not for '{body.name}'")
        self.shape_prior, self.pose_prior = ShapePrior(body), PosePrior(body, gmm)
        self.motion = None
        if cfg.motion_prior_file:
            from ..body.motion_prior import MotionPrior

            motion = MotionPrior.load(cfg.motion_prior_file)
            if motion.model != body.name or motion.dim != 3 * body.num_pose_joints:
                raise EgomocapError(f"{cfg.motion_prior_file}: a motion prior for the '{motion.model}' body "
                                    f"({motion.dim} values), not for '{body.name}'")
            if fps is None:
                raise EgomocapError(f"{cfg.motion_prior_file}: a motion prior needs the frames' rate, "
                                    "and none was given")
            motion.check_rate(fps, cfg.motion_prior_file)
            self.motion = Motion(motion)
        # the fingers' stage's prior: its own pull towards the relaxed hand (built only where it runs)
        self.finger_stage_prior = PosePrior(body, gmm, hand_weight=energies.FINGER_STAGE_HAND_L2) \
            if self.fingers else self.pose_prior
        check_height(cfg.partner_height, "fit.partner_height")
        self.stature = Stature(body, cfg.partner_height) if cfg.partner_height is not None else None
        check_height(cfg.wearer_height, "fit.wearer_height")
        self.camera_height = scale_prior.camera_height(cameras, scene)  # SfM units, or None
        if cfg.contact not in ("nearest", "all"):
            raise EgomocapError(f"fit.contact '{cfg.contact}': expected 'nearest' or 'all'")
        groups = getattr(body, "contact_groups", None) if cfg.contact == "nearest" else None
        self.contact = Contact(scene, cfg.sigma_contact, groups=groups,
                               centres=torch.as_tensor(cameras.world_from_cam[:, :3, 3])) \
            if scene is not None and len(scene.faces) else None
        self.support = None  # the scene's upward surfaces for the body cue (scale_prior.Support), built when asked
        self.temporal = Temporal(self.obs[..., 2], cfg.sigma_temporal)
        self.hand_shape = HandShape(self.obs, self.K, list(hands.values()), cfg.sigma_hand_shape) \
            if self.fingers else None
        self.finger_smoothness = Smoothness("finger_smoothness", "hand_pose") if self.fingers else None
        self.face_shape = FaceShape(torch.as_tensor(face_obs, dtype=dt), self.K, cfg.sigma_face) if self.face else None
        self.face_smoothness = Smoothness("face_smoothness", "face") if F else None
        self.history: dict[str, list[dict[str, float]]] = {}
        self.wall: dict[str, float] = {}
        self.scale_init: float | None = None  # S when the first scale-solving stage began
        self.scale_cues: dict | None = None  # the two cues to S that scale_init came from
        self.rejected: torch.Tensor | None = None  # detections dropped by the last reject_outliers

    # -- forward ----------------------------------------------------------------------------
    def params(self):
        from ..body.base import BodyParams

        v = self.v
        return BodyParams(v["global_orient"], v["transl"], v["body_pose"], v["shape"],
                          v["hand_pose"] if self.fingers else None, v["face"] if v["face"].shape[1] else None)

    def cameras(self) -> tuple[torch.Tensor, torch.Tensor]:
        R = self.R_wc0 @ roma.rotvec_to_rotmat(self.v["cam_rot"])
        return R, self.t_wc0 + self.v["cam_t"]

    def state(self, face: bool = False, contact: bool = True) -> FitState:
        """The bodies at the current variables (``face``: with their face points; ``contact``: with
        their contact vertices, else ``contact_world`` is None)."""
        v = self.v
        params = self.params()
        out = self.body(params, self.joint_set, face=face, contact=contact)
        S = v["log_scale"].exp()
        R, t = self.cameras()
        to_world = lambda x: metric_world(x, R, t, S)  # noqa: E731
        self._joints_cam = out.joints
        return FitState(keypoints_cam=out.keypoints, keypoints_world=to_world(out.keypoints),
                        contact_world=None if out.contact is None else to_world(out.contact),
                        shape=v["shape"], body_pose=v["body_pose"],
                        scale=S, hand_pose=params.hand_pose, face_cam=out.face, face=params.face)

    def energy(self, stage: FitStage, camera_prior: bool = True) -> tuple[torch.Tensor, dict[str, float]]:
        """This stage's energy (:mod:`.energy`) at the current variables (``camera_prior``: with the
        camera corrections' prior, which people fitted together count once)."""
        hands = self.hand_shape.dropping(self.reproj.conf) if self.hand_shape is not None else None
        pose = self.finger_stage_prior if stage.name == energies.FINGER_STAGE else self.pose_prior
        terms = {"reprojection": self.reproj, "bones3d": self.bones3d, "shape": self.shape_prior, "pose": pose,
                 "stature": self.stature, "contact": self.contact, "temporal": self.temporal, "motion": self.motion,
                 "hands": hands,
                 "finger_smoothness": self.finger_smoothness, "face": self.face_shape,
                 "face_smoothness": self.face_smoothness}
        weights = energies.stage_weights(self.cfg, stage, self.contact is not None, self.stature is not None)
        camera = (self.v.cam_rot, self.v.cam_t) if stage.optimise_cameras and camera_prior else None
        # the hands' and the face's terms are there only when the fingers and the face are fitted
        return energies.energy(self.state(face="face" in weights and self.face_shape is not None,
                                          contact="contact" in weights and self.contact is not None),
                               {k: (w, terms[k]) for k, w in weights.items() if terms[k] is not None}, camera)

    # -- the schedule -----------------------------------------------------------------------
    def stages(self) -> list[FitStage]:
        """The detector's 3D start when the keypoints have BlazePose's 3D (:meth:`start_stages`),
        the method's stages, then the fingers' (:func:`energies.finger_stage`) and the face's
        (:func:`energies.face_stage`) when they are fitted."""
        fingers = [energies.finger_stage(self.cfg)] if self.fingers and self.cfg.finger_iterations > 0 else []
        return self.start_stages() + energies.stages(self.cfg) + fingers + \
            ([energies.face_stage(self.cfg)] if self.face else [])

    def start_stages(self) -> list[FitStage]:
        """The stages before the method's: the detector's 3D start (:func:`energies.pose3d_stage`)
        where the keypoints carry BlazePose's 3D and the term is on."""
        on = self.bones3d is not None and self.cfg.w_bones3d > 0 and self.cfg.pose3d_iterations > 0
        return [energies.pose3d_stage(self.cfg)] if on else []

    def _initial_log_scale(self, method: str, cameras: CameraTrack) -> torch.Tensor:
        # S is solved only with the contact term; without it (em, em+et) the body enters the
        # SfM world with S = 1, as the paper's baseline does
        use_eye = self.S_eye is not None and "contact" in METHODS[method] and not self.metric
        return torch.tensor(math.log(self.S_eye if use_eye else 1.0), dtype=self.body.dtype)

    def run(self, progress=None) -> FitResult:
        """Run every stage of the method that has not run yet (all of them on a new Fitter)."""
        run_together([self], progress)
        return self.result()

    def before_stage(self, stage: FitStage) -> None:
        """The hooks between stages: one shared shape after the data stage (the paper: the median
        of the per-frame shapes); S chosen before the first stage that solves it; undetected
        frames placed between their neighbours at the current S (methods with the temporal term)."""
        before_stage_together([self], stage)

    def place_undetected(self, stage: FitStage) -> None:
        """Undetected frames (and hands) placed between their neighbours, by methods that fill;
        before the face stage too, though the temporal and fingers' stages had moved them: held
        as those stages left them instead, the face suite's lost frames came out no nearer the
        truth and their heads 1 degree farther (docs/decisions.md, *The face stage's fill*)."""
        if self.fills():
            if stage.name != energies.FINGER_STAGE:  # the bodies are held there, as the temporal stage left them
                self.fill_undetected()
            if self.fingers and stage.name != "data":
                self.fill_hands()

    def fills(self) -> bool:
        """Whether this method places undetected frames between their neighbours: only one with
        the temporal term. Filling from neighbouring frames is temporal evidence, so the
        per-frame rows (``em``, ``em+ec``) leave such a frame where its own start put it, as a
        per-frame fit (SMPLify-X) would."""
        return self.cfg.fill_undetected and any(
            "temporal" in energies.stage_weights(self.cfg, s, self.contact is not None, False) for s in self.stages())

    def fill_undetected(self) -> None:
        """Place the bodies of frames with fewer than ``MIN_FOUND`` detected joints between their
        detected neighbours, in the metric world at the current S.

        Such frames (the detector lost the person, or only a hallucinated joint or two) have no
        data term; their camera-frame start is a guess in front of the camera, which a head
        turn swings metres away in the world, and the temporal term's robust kernel saturates
        (sigma 5 cm/frame^2) and cannot pull them back. Called before every stage, as S changes
        where a camera-frame body lands. Position: linear in the world, and at constant velocity
        before the first and after the last detected frame; orientation: slerp in the world;
        pose: linear in axis-angle (the nearest detected frame's at the ends).
        """
        found = (self.reproj.conf > 0).sum(1) >= MIN_FOUND
        if bool(found.all()) or not bool(found.any()):
            return
        with torch.no_grad():
            S = self.v["log_scale"].exp()
            R, t = self.cameras()
            O = roma.rotvec_to_rotmat(self.v["global_orient"])
            W = R @ O  # world_from_body rotations
            tau = metric_world(self.v["transl"][:, None], R, t, S)[:, 0]
            idx, miss, a, b, w = between_found(found)
            w = w.to(S)
            tau_m = tau[a] + w[:, None] * (tau[b] - tau[a])
            # before the first and after the last detected frame: constant velocity (that of the
            # nearest EDGE_FRAMES detected frames), so a partner walking in or out keeps walking
            for edge, sign, other in ((idx[0], -1, idx[min(EDGE_FRAMES, len(idx) - 1)]),
                                      (idx[-1], 1, idx[max(-EDGE_FRAMES - 1, -len(idx))])):
                m = (miss - edge) * sign > 0
                if m.any() and other != edge:
                    vel = (tau[edge] - tau[other]) / float(edge - other)
                    tau_m[m] = tau[edge] + (miss[m] - edge).to(S)[:, None] * vel
            qa, qb = roma.rotmat_to_unitquat(W[a]), roma.rotmat_to_unitquat(W[b])
            qb = torch.where((qa * qb).sum(-1, keepdim=True) < 0, -qb, qb)
            q = qa + w[:, None] * (qb - qa)  # normalised lerp: slerp to within a degree here
            W_m = roma.unitquat_to_rotmat(q / q.norm(dim=-1, keepdim=True))
            pose = self.v["body_pose"]
            pose_m = pose[a] + w[:, None, None] * (pose[b] - pose[a])
            R_m = R[miss]
            orient = self.v["global_orient"].detach().clone()
            transl = self.v["transl"].detach().clone()
            body_pose = pose.detach().clone()
            orient[miss] = roma.rotmat_to_rotvec(R_m.transpose(1, 2) @ W_m)
            transl[miss] = torch.einsum("tji,tj->ti", R_m, tau_m - t[miss] / S)
            body_pose[miss] = pose_m
            self.v["global_orient"], self.v["transl"], self.v["body_pose"] = orient, transl, body_pose

    def fill_hands(self) -> None:
        """Give each hand, in frames where fewer than ``MIN_HAND_FOUND`` of its finger points are
        detected, the finger pose of its detected neighbours (linear between them, held before
        the first and after the last): a hand the detector loses for a while keeps its last pose
        instead of falling back to straight fingers. After the data stage, before the others."""
        H = self.body.num_hand_joints // 2
        with torch.no_grad():
            pose = self.v["hand_pose"].detach().clone()
            for h, pts in enumerate(self.hand_points):
                found = (self.reproj.conf[:, pts] > 0).sum(1) >= MIN_HAND_FOUND
                if bool(found.all()) or not bool(found.any()):
                    continue
                _, miss, a, b, w = between_found(found)
                w = w.to(pose)
                sl = slice(h * H, (h + 1) * H)
                pose[miss, sl] = pose[a, sl] + w[:, None, None] * (pose[b, sl] - pose[a, sl])
            self.v["hand_pose"] = pose

    def solves_scale(self) -> bool:
        """Whether this method solves S: only with the contact term and a scene (em and em+et keep
        S = 1, as the paper's baselines do)."""
        return self.contact is not None and "contact" in energies.METHOD_TERMS[self.cfg.method]

    @property
    def scale_held(self) -> bool:
        """S was solved in closed form and stays (``fit.hold_scale``), or is known (a metric world)."""
        return self.metric or bool(self.cfg.hold_scale and self.scale_cues and self.scale_cues["contact"] is not None)

    def choose_initial_scale(self) -> None:
        """S before the first stage with the contact term (:func:`choose_initial_scale_together`)."""
        choose_initial_scale_together([self])

    def rescale_body(self, k: float) -> None:
        """Make every body k times larger and k times farther from its camera (the same image, the
        same place in the SfM world at S / k), and hold it at that stature from now on."""
        with torch.no_grad():
            H = float(self.body.stature(self.v["shape"][:1])[0])
            self.v["shape"] = scale_prior.shape_with_stature(self.body, self.v["shape"][:1], k * H) \
                .expand_as(self.v["shape"]).clone()
            self.v["transl"] = self.v["transl"] * k
        self.stature = Stature(self.body, k * H)

    def contact_scale(self) -> float | None:
        """The body cue to S at the current bodies (:func:`scale_prior.body_cue`), over frames with
        detections; None without a ground plane."""
        if self.scene is None or self.scene.ground is None:
            return None
        if self.support is None and len(self.scene.faces):
            self.support = scale_prior.Support(self.scene)
        with torch.no_grad():
            s = self.state()
            _, t = self.cameras()
            return scale_prior.body_cue(s.contact_world, t, s.scale, self.scene.ground,
                                        (self.reproj.conf > 0).sum(1) >= MIN_FOUND, self.support)

    def branch(self, method: str, cameras: CameraTrack) -> "Fitter":
        """A copy that continues from the current state with another method's later stages.

        The four methods share their first stage, so a benchmark runs it once and branches. The
        copy shares nothing that either changes: variables, config, history, and the terms that
        hold state (the contact term's cached lookups) are its own; the reprojection term is replaced,
        never changed, when its weights or dropped detections change.
        """
        other = copy.copy(self)
        other.cfg = dataclasses.replace(copy.deepcopy(self.cfg), method=method)
        other.v = self.v.detached()
        other.v.log_scale = other._initial_log_scale(method, cameras)
        other.contact = copy.copy(self.contact)
        other.history = {k: list(v) for k, v in self.history.items()}
        other.wall = dict(self.wall)
        other.scale_init, other.scale_cues = None, None
        return other

    def trainable(self, stage: FitStage) -> list[str]:
        if stage.name == energies.POSE3D_STAGE:
            return ["global_orient", "body_pose"]
        if stage.name == energies.FACE_STAGE:  # the neck's and head's rotations (run_stage) and the face's own
            return ["body_pose"] + (["face"] if self.v.face.shape[1] else [])
        if stage.name == energies.FINGER_STAGE:
            return ["hand_pose"]
        names = ["global_orient", "transl", "body_pose", "shape"] + (["hand_pose"] if self.fingers else [])
        if stage.optimise_scale and self.solves_scale() and not self.scale_held:
            names.append("log_scale")
        if stage.optimise_cameras:
            names += ["cam_rot", "cam_t"]
        return names

    def reject_outliers(self) -> torch.Tensor:
        """Drop detections far from the current fit: residual above ``outlier_px`` and above
        ``outlier_ratio`` times the frame's median residual. Each call judges every detection
        again (one dropped early, when the fit was rough, may return). Returns the dropped mask
        [T, K], also kept as ``self.rejected``.

        Why: a detector's gross errors, as confident as the rest, pull the body towards them and
        inflate its size, so it is fitted too close and S comes out too large (the measurements:
        docs/decisions.md, *Dropping gross detections*).
        """
        with torch.no_grad():
            e = self.reproj.residuals(self.state(contact=False)).norm(dim=-1)
            c = self.obs[..., 2]  # every pass judges all detections anew: one dropped early may return
            obs = c > 0
            med = torch.where(obs, e, torch.nan).nanmedian(dim=1, keepdim=True).values.nan_to_num(0.0)
            bad = obs & (e > self.cfg.outlier_px) & (e > self.cfg.outlier_ratio * med)
            self.reproj = self.reproj.dropping(bad)
        self.rejected = bad
        return bad

    def run_stage(self, stage: FitStage, progress=None) -> None:
        run_stage_together([self], stage, progress)

    def prepare_iteration(self, stage: FitStage, it: int) -> None:
        """The data stage's per-iteration weights: limbs annealed in, gross detections dropped at
        ``REJECT_AT``; every later stage at the base weights."""
        if stage.name == "data":
            a = min(1.0, it / max(1, ANNEAL_FRACTION * stage.iterations))
            limb = LIMB_WEIGHT_START + (1 - LIMB_WEIGHT_START) * a
            self.reproj = self.reproj.weighted(self.base_k * torch.where(self.torso, 1.0, limb).to(self.base_k))
            if self.cfg.outlier_px is not None and it in {int(f * stage.iterations) for f in REJECT_AT}:
                self.reject_outliers()
        elif self.reproj.k is not self.base_k:
            self.reproj = self.reproj.weighted(self.base_k)

    def result(self) -> FitResult:
        with torch.no_grad():
            s = self.state(face=self.body.has_face_points)
            R, t = self.cameras()
            S = float(s.scale)
            joints_cam = self._joints_cam
            joints_world = metric_world(joints_cam, R, t, S)
            w = torch.eye(4, dtype=R.dtype).repeat(self.T, 1, 1)
            w[:, :3, :3], w[:, :3, 3] = R, t
            face_cam = s.face_cam
        shape = self.v["shape"].detach()
        return FitResult(
            params={"global_orient": self.v["global_orient"].detach().numpy(),
                    "transl": self.v["transl"].detach().numpy(),
                    "body_pose": self.v["body_pose"].detach().numpy(),
                    "shape": shape.expand(self.T, -1).numpy(),
                    **({"hand_pose": self.v["hand_pose"].detach().numpy()} if self.fingers else {}),
                    **({"face": self.v["face"].detach().numpy()} if self.v.face.shape[1] else {})},
            scale=S, world_from_cam=w.numpy(), keypoints_world=s.keypoints_world.numpy(),
            keypoints_cam=s.keypoints_cam.numpy(), joints_world=joints_world.numpy(),
            joints_cam=joints_cam.numpy(), face_cam=None if face_cam is None else face_cam.numpy(),
            history=self.history, wall_s=self.wall)


# -- one world: people fitted together ---------------------------------------------------------

# What people fitted together share: the one scale S and the one correction per camera (every
# person is seen by the same cameras); the rest (pose, place, shape, hands, face) is each one's.
SHARED = ("log_scale", "cam_rot", "cam_t")


def share_world(fitters: list[Fitter]) -> None:
    """Make every fitter hold the first one's shared variables (the same tensors)."""
    for f in fitters[1:]:
        for k in SHARED:
            f.v[k] = fitters[0].v[k]


def run_together(fitters: list[Fitter], progress=None) -> None:
    """Run every stage not run yet of people fitted together (one :class:`Fitter` each, the same
    cameras, scene and method; the first is the partner): the method's stages on all of them at
    once, the sum of their energies, one S; then each one's face stage on its own (it moves the
    neck, the head and the face only). One fitter is the fit of one person."""
    share_world(fitters)
    for f in fitters:  # each one's own start (its joints and turn only)
        for stage in f.start_stages():
            if stage.name not in f.history:
                before_stage_together([f], stage)
                run_stage_together([f], stage, progress)
    for stage in energies.stages(fitters[0].cfg):
        todo = [f for f in fitters if stage.name not in f.history]
        if todo:
            before_stage_together(todo, stage)
            run_stage_together(todo, stage, progress)
    for f in fitters:
        for stage in f.stages():
            if stage.name not in f.history:
                before_stage_together([f], stage)
                run_stage_together([f], stage, progress)


def before_stage_together(fitters: list[Fitter], stage: FitStage) -> None:
    """The hooks between stages (:meth:`Fitter.before_stage`) for people fitted together."""
    for f in fitters:
        if stage.name not in ("data", energies.POSE3D_STAGE) and f.v.shape.shape[0] > 1:
            f.v.shape = f.v.shape.median(0, keepdim=True).values
    lead = fitters[0]
    if "contact" in energies.stage_weights(lead.cfg, stage, lead.contact is not None, False) \
            and lead.scale_init is None:
        choose_initial_scale_together(fitters)
    for f in fitters:
        f.place_undetected(stage)


def choose_initial_scale_together(fitters: list[Fitter]) -> None:
    """S before the first stage with the contact term, for people fitted together.

    Each person's feet on the ground give a body cue to S (:meth:`Fitter.contact_scale`), whose
    error is mostly that person's unknown stature, independent between people: the cues are
    combined in log space weighted by their variances (:func:`scale_prior.combine_body_cues`) and
    fused with the eye cue (:func:`scale_prior.choose`). Every body is then rescaled to S (``k =
    S_c,i / S``) and held at that stature; with ``fit.hold_scale`` S then stays. Without a
    ground plane: the eye-height guess (:func:`scale_prior.initial_scale`), which the stages then
    solve. A metric world (a headset's trajectory) keeps S = 1, its cues logged as checks."""
    lead = fitters[0]
    S_eye = float(lead.v.log_scale.exp())  # initial_scale: camera height / eye height
    cues = [f.contact_scale() for f in fitters]
    given = [(S, scale_prior.body_cue_log_sd(f.cfg.partner_height)) for f, S in zip(fitters, cues) if S is not None]
    S_c, sd_c = scale_prior.combine_body_cues(given) if given else (None, None)
    if lead.metric:  # S is 1; the cues say how far the eye height and the people's size agree
        S_eye = lead.S_eye if lead.S_eye is not None else S_eye
        S0, p_eye = 1.0, None
        if S_c is not None:
            log.info("metric world: S = 1; the people's size says %.3g, the camera's height %.3g", S_c, S_eye)
    else:
        S0, p_eye = scale_prior.choose(S_eye, S_c, lead.camera_height, lead.cfg, sd_body=sd_c)
    for f, S_i in zip(fitters, cues):
        if S_i is not None:
            f.rescale_body(S_i / S0)
    lead.v.log_scale = torch.tensor(math.log(S0), dtype=lead.body.dtype)
    share_world(fitters)
    scale_cues = {"eye": S_eye, "contact": S_c, "p_at_eye": p_eye}
    if len(fitters) > 1:
        scale_cues["contact_per_person"] = cues
    for f in fitters:
        f.scale_init, f.scale_cues = S0, scale_cues


def run_stage_together(fitters: list[Fitter], stage: FitStage, progress=None) -> None:
    """One stage of Adam on people fitted together: the sum of their energies (the camera
    corrections' prior counted once), the shared variables moved once. Each fitter's history
    logs its own terms; ``progress`` gets the sum."""
    t0 = time.perf_counter()
    lead = fitters[0]
    params = []
    for f in fitters:
        names = f.trainable(stage)
        for k, t in f.v.items():
            if k in SHARED and f is not lead:
                continue
            f.v[k] = t.detach().requires_grad_(k in names)
            if k in names:
                params.append(f.v[k])
    share_world(fitters)
    opt = torch.optim.Adam(params, lr=stage.lr)
    hists = [f.history.setdefault(stage.name, []) for f in fitters]
    good = [{k: t.detach().clone() for k, t in f.v.items()} for f in fitters]
    first = None
    for it in range(stage.iterations):
        for f in fitters:
            f.prepare_iteration(stage, it)
        opt.zero_grad()
        parts = [f.energy(stage, camera_prior=f is lead) for f in fitters]
        total = sum((e for e, _ in parts[1:]), parts[0][0])
        val = float(total.detach())
        if first is None:
            first = val
        if not math.isfinite(val) or val > 1e4 * max(first, 1.0):
            logs = {k: x for _, lg in parts for k, x in lg.items() if not math.isfinite(x)}
            bad = list(logs) or ["total"]
            for f, g in zip(fitters, good):
                for k, t in g.items():
                    f.v[k] = t
            share_world(fitters)
            raise FitDivergedError(f"fit diverged in stage '{stage.name}' at iteration {it}: "
                                   f"term {bad[0]} = {logs.get(bad[0], val)}")
        total.backward()
        if stage.name == energies.FACE_STAGE:  # only the neck and the head turn (Adam: no gradient, no step)
            for f in fitters:
                f.v.body_pose.grad[:, ~f.head_joints] = 0.0
        opt.step()
        if it % 10 == 0 or it == stage.iterations - 1:
            good = [{k: t.detach().clone() for k, t in f.v.items()} for f in fitters]
            S = float(lead.v["log_scale"].detach().exp())
            for (e, lg), h in zip(parts, hists):
                h.append({"iteration": it, "total": float(e.detach()), **lg, "scale": S})
            if progress is not None:
                summed = {k: sum(lg.get(k, 0.0) for _, lg in parts) for k in parts[0][1]}
                progress(stage.name, it, {"iteration": it, "total": val, **summed, "scale": S})
    wall = time.perf_counter() - t0
    for f in fitters:
        f.wall[stage.name] = wall
