"""Synthetic egocentric sequences with full 3D ground truth, at the keypoint level.

A sequence is built in a metric, gravity-aligned world (+Z up, ground z = 0), then handed to the
method as SfM would: cameras with SfM-like noise, in a frame that is rotated about the vertical,
shifted, and **scaled by an unknown factor** ``scene_scale`` (SfM units per metre), with the
scene mesh in that same frame. The truth (``gt.npz``) stays metric.

Keypoints are the true projections with the errors of a real detector (noise, gross errors,
hallucinated out-of-view joints, runs of lost frames; see ``SynthSpec``) and truncation: a joint
outside the image has confidence 0 unless the detector model reports it inside the border.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import roma
import torch

from ..atomic import write_npz
from ..body.base import BodyParams
from ..keypoints.truncation import inside_image, partial_frames
from ..look_at import look_along
from ..projection import project
from ..rigid import transform, yaw_matrices
from ..types import CameraTrack, Keypoints2D, SceneMesh
from ..scene.rotation import PIVOT_IN_CAMERA
from .furniture import FURNITURE_INTERACTIONS, furniture_mesh, furniture_motion
from .motion import INTERACTIONS, make_motion
from .population import EYE_HEIGHT_RATIO, sample_adult_shape, sample_eye_height
from .wearer import apply_wearer


@dataclass
class SynthSpec:
    interaction: str = "greeting"
    distance: float = 2.0
    frames: int = 40
    fps: float = 10.0
    scene_scale: float = 0.5
    seed: int = 0
    image_size: tuple[int, int] = (640, 360)
    focal: float = 420.0  # px: about 75 degrees of horizontal field of view, a head-mounted camera
    joint_set: str = "body25"
    # The detector's errors, as measured for MediaPipe on our rendered sequences (benchmarks/
    # detector_errors.py over five 30-frame renders: median joint error 4.5 px; 11% of the
    # visible core joints off by more than 30 px and 2-3% by more than 80 px, with confidences
    # as high as the good ones (median 0.95 against 1.0); 28% of the out-of-view joints reported
    # inside the image near the border at confidence ~0.86; the person lost for whole runs of
    # 9-14 frames in 2 of 5 sequences, 15% of the frames in all).
    pixel_noise: float = 2.0  # px, at confidence 1 (grows to 4x as confidence falls to 0)
    dropout: float = 0.05  # a joint missing at random
    gross_errors: float = 0.10  # a visible joint off by 30-130 px (log-uniform), confident
    hallucinated: float = 0.28  # an out-of-view joint reported just inside the border
    lost_run_chance: float = 0.4  # the person lost for 5-15 consecutive frames, once
    cam_rot_noise_deg: float = 0.3
    cam_t_noise_m: float = 0.015
    motions: str | None = None
    """a folder of BVH clips that move the partner (``mocap.py``; the shared BNC clips:
    ``../shared/data/mocap/bandai1``); None: the procedural motion of ``motion.py``."""
    wearer: str = "interaction"
    """the wearer's head motion (``wearer.WEARER_MOTIONS``); ``interaction``: the interaction's own."""
    fingers: bool = False
    """the partner's fingers move (``fingers.py``: waving, pointing, grasping, fists, counting;
    the truth then has ``hand_pose``); False: straight, as every sequence before them."""
    hand_lost: float = 0.25
    """with hand keypoints in ``joint_set``: the fraction of frames in which the detector loses
    each hand (in runs of 2-8 frames, each hand on its own), as MediaPipe's hand tracker does
    when a hand turns edge-on, blurs or leaves the view."""
    face: bool = False
    """face landmarks too: the body's 51 face points (``body.face_landmarks``) with the
    detector-error model of ``face_detections``, in ``keypoints.face`` (MediaPipe's 468 layout,
    the other points unseen); the truth then has ``face_cam``."""
    distractors: int = 0
    """other people in the renders (``crowd.py``): walkers crossing in front of and behind the
    partner, bystanders standing; the keypoints stay the partner's alone."""
    companions: int = 0
    """other people with the partner, beside them (``companions.py``): seen by the same cameras,
    with keypoints of their own (``Sequence.companions``) and truth (``gt``'s ``companion_*``), for
    fitting everyone in one world; 0: the partner alone."""
    camera_effects: bool = False
    """the renders go through a headset's camera (``camera_effects.HEADSET``): motion blur of the
    head's turns, a wide lens's barrel distortion (the truth then has ``dist``, COLMAP's
    ``SIMPLE_RADIAL`` k1), auto-exposure drift, sensor noise, JPEG; False: sharp pinhole renders.
    The keypoint-level files stay pinhole."""
    scene_photos: str | None = None
    """a folder of photographs whose mosaics texture the rendered scene (``photo_textures.py``;
    the shared ``../shared/data/sfm/sacre_coeur``); None: dead-leaves noise. Renders only."""
    eye_height: float | None = None
    """m, the wearer's standing eye height (the camera above the ground); None: drawn from the
    adult population (``population.sample_eye_height``, from its own seeded stream)."""

    def wearer_eye_height(self) -> float:
        if self.eye_height is not None:
            return float(self.eye_height)
        return sample_eye_height(np.random.default_rng([self.seed, 2]))


@dataclass
class Sequence:
    spec: SynthSpec
    keypoints: Keypoints2D
    cameras: CameraTrack  # noisy, SfM frame
    scene: SceneMesh  # SfM frame
    gt: dict[str, np.ndarray]
    crowd: list = field(default_factory=list)  # crowd.Distractor of each other person
    crowd_vertices: list = field(default_factory=list)  # [T, V, 3] world vertices of each (renders only)
    companions: list = field(default_factory=list)  # Keypoints2D of each companion (``companions.py``)
    companion_vertices: list = field(default_factory=list)  # [T, V, 3] world vertices of each (renders only)

    def save_gt(self, path: str | Path) -> None:
        write_npz(path, **self.gt, spec=np.array(repr(asdict(self.spec))))


def head_camera(eye: np.ndarray, target: np.ndarray, yaw: float = 0.0, pitch: float = 0.0) -> np.ndarray:
    """world_from_cam of the wearer's camera at eye, gazing at target turned by a head yaw
    (about the vertical) and tilted by pitch."""
    f = target - eye
    f = f / np.linalg.norm(f)
    cy, sy = np.cos(yaw), np.sin(yaw)
    f = np.array([cy * f[0] - sy * f[1], sy * f[0] + cy * f[1], f[2]])
    f[2] += pitch
    return look_along(eye, f)


def ground_mesh(half: float = 25.0, step: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """A flat square grid at z = 0: [N, 3] vertices and [F, 3] faces."""
    g = np.arange(-half, half + 1e-9, step)
    n = len(g)
    xx, yy = np.meshgrid(g, g, indexing="ij")
    v = np.stack([xx.ravel(), yy.ravel(), np.zeros(n * n)], 1)
    i = np.arange(n - 1)
    a = (i[:, None] * n + i[None, :]).ravel()
    faces = np.concatenate([np.stack([a, a + n, a + 1], 1), np.stack([a + 1, a + n, a + n + 1], 1)])
    return v, faces


def with_mocap(m, body, shape: torch.Tensor, spec: SynthSpec, rng: np.random.Generator):
    """``m`` with the partner replaced by a motion-capture clip; a travelling wearer keeps pace
    0.4 m behind the partner's root (smoothed over a second), as in the procedural walk."""
    from dataclasses import replace

    from .mocap import mocap_partner

    pose, orient, transl, source = mocap_partner(body, shape, Path(spec.motions), spec.interaction, spec.distance,
                                                 spec.frames, spec.fps, rng)
    eye = m.eye.copy()
    if spec.interaction in ("touring", "jogging"):
        k = max(1, int(round(spec.fps)))
        y = np.convolve(np.pad(transl[:, 1], (k // 2, k - 1 - k // 2), mode="edge"), np.ones(k) / k, mode="valid")
        eye[:, 1] = y - 0.4
    return replace(m, body_pose=pose, global_orient=orient, transl=transl, eye=eye, source=source)


def stand_on_ground(body, pose: torch.Tensor, heading: np.ndarray, root_xy: np.ndarray, shape: torch.Tensor,
                    joint_set: str) -> tuple[np.ndarray, np.ndarray]:
    """global_orient [T, 3] and root [T, 3] of a body turned by ``heading`` about +Z, over
    ``root_xy``, with its lowest contact vertex (a sole) on z = 0 in every frame."""
    T = len(heading)
    R_wb = yaw_matrices(heading)
    zero = torch.zeros(T, 3, dtype=body.dtype)
    with torch.no_grad():
        local = body(BodyParams(zero, zero, pose, shape), joint_set)
    contact_w = np.einsum("tij,tnj->tni", R_wb, local.contact.double().numpy())
    root = np.concatenate([root_xy, -contact_w[..., 2].min(1, keepdims=True)], 1)
    return roma.rotmat_to_rotvec(torch.as_tensor(R_wb)).numpy(), root


def crowd_in_world(spec: SynthSpec, body, eye: np.ndarray, partner_xy: np.ndarray):
    """The sequence's distractors (``crowd.py``; ``spec.distractors`` > 0), their world joints
    [n, T, J, 3] and vertices."""
    from .crowd import draw_crowd

    crowd = draw_crowd(spec.distractors, spec.seed, eye, partner_xy, spec.fps, body)
    joints, verts = [], []
    for d in crowd:
        pose = torch.as_tensor(d.body_pose, dtype=body.dtype)
        orient, root = stand_on_ground(body, pose, d.heading, d.root_xy, d.shape, spec.joint_set)
        with torch.no_grad():
            out = body(BodyParams(torch.as_tensor(orient, dtype=body.dtype), torch.as_tensor(root, dtype=body.dtype),
                                  pose, d.shape), spec.joint_set, full_mesh=True)
        joints.append(out.joints.double().numpy())
        verts.append(out.vertices.float().numpy())
    return crowd, np.stack(joints), verts


# MediaPipe finds hand landmarks in a crop of the hand resized to 224 px, so their errors scale
# with the hand's size in the image, not with the body's: the body's pixel errors (SynthSpec)
# on a 30-px hand would be a fifth of its length. Hand points get them times this factor per px
# of the hand's length (wrist to middle finger tip): 2 px of noise at confidence 1 is then 3% of
# the hand, gross errors 0.45-2 hand lengths. A model, not a measurement (our renders' hands are
# flat-shaded, with no skin or nails for a hand detector to measure on).
HAND_ERROR_PER_PX = 0.015


def hand_error_scale(uv: np.ndarray, joint_set: str) -> np.ndarray:
    """[T, J] the factor on the detector's pixel errors per point: 1 for body points, the hand's
    length in the image times ``HAND_ERROR_PER_PX`` for a hand's points."""
    from ..body import joint_sets

    names = joint_sets.names(joint_set)
    out = np.ones(uv.shape[:2])
    for side, cols in joint_sets.hand_points(joint_set).items():
        length = np.linalg.norm(uv[:, names.index(f"{side}_hand_f3_tip")] - uv[:, cols[0]], axis=-1)  # cols[0]: wrist
        out[:, cols] = np.maximum(HAND_ERROR_PER_PX * length, 0.05)[:, None]
    return out


# A face landmark's detection error (px) per px of the distance between the eyes' centres:
# face-alignment methods are judged by their error over that distance, 3-5% on 300-W.
FACE_ERROR_PER_PX = 0.04
# the face is found while it is turned at most this far from the camera (MediaPipe's face mesh
# loses a face beyond a profile)
FACE_MAX_TURN_DEG = 70.0


def face_detections(face_cam: np.ndarray, K: np.ndarray, image_size, lost: np.ndarray,
                    rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Detected face points [T, 51, 3] (x, y, confidence) from the true ones [T, 51, 3] in the
    camera frame, and whether each frame's face was found [T]: found while turned towards the
    camera (within ``FACE_MAX_TURN_DEG``), every point in the image and the body not ``lost``;
    Gaussian errors of ``FACE_ERROR_PER_PX`` times the eyes' distance."""
    from ..body.face_landmarks import EYES, face_forward

    uv = project(face_cam, K)
    eyes = np.array(EYES)
    d_eyes = np.linalg.norm(uv[:, eyes[6:]].mean(1) - uv[:, eyes[:6]].mean(1), axis=-1)
    centre = face_cam.mean(1)
    turn = np.degrees(np.arccos(np.clip((face_forward(face_cam) * -centre).sum(-1) / np.linalg.norm(centre, axis=-1),
                                        -1, 1)))
    found = (turn <= FACE_MAX_TURN_DEG) & inside_image(uv, image_size).all(1) & (face_cam[..., 2] > 0.05).all(1) & ~lost
    xy = uv + rng.normal(0, 1, uv.shape) * (FACE_ERROR_PER_PX * d_eyes)[:, None, None]
    conf = np.where(found[:, None], rng.uniform(0.8, 1.0, uv.shape[:2]), 0.0)
    return np.concatenate([np.where(found[:, None, None], xy, 0.0), conf[..., None]], -1), found


def hands_lost(spec: SynthSpec, T: int) -> np.ndarray:
    """[T, J] the hand points of the frames in which the detector loses that hand (``spec.hand_lost``,
    its own stream); all False without hands in the joint set."""
    from ..body import joint_sets

    out = np.zeros((T, len(joint_sets.names(spec.joint_set))), bool)
    if spec.hand_lost <= 0:
        return out
    rng = np.random.default_rng([spec.seed, 7])
    for cols in joint_sets.hand_points(spec.joint_set).values():
        lost = np.zeros(T, bool)
        while lost.mean() < min(spec.hand_lost, 0.95):
            n = int(rng.integers(2, 9))
            start = int(rng.integers(0, max(1, T - n + 1)))
            lost[start:start + n] = True
        out[np.ix_(lost, cols)] = True
    return out


def detections(uv: np.ndarray, kp_c: np.ndarray, spec: SynthSpec, rng: np.random.Generator,
               lost_rng: np.random.Generator, hand_lost: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A detector's keypoints [T, J, 3] from the true projections ``uv`` [T, J, 2] of points
    ``kp_c`` [T, J, 3] in the camera frame, with the errors of ``SynthSpec`` (noise, dropout, gross
    errors, hallucinated out-of-view points, a run of lost frames drawn from ``lost_rng``, the
    ``hand_lost`` [T, J] points); and which points are in view [T, J], and the lost frames [T]."""
    T, J = uv.shape[:2]
    in_view = inside_image(uv, spec.image_size) & (kp_c[..., 2] > 0.05)
    W, H = spec.image_size
    conf = rng.uniform(0.55, 1.0, (T, J))
    px = hand_error_scale(uv, spec.joint_set)  # 1 for body points
    noise = rng.normal(0, 1, (T, J, 2)) * (spec.pixel_noise * px * (1 + 3 * (1 - conf)))[..., None]
    xy = uv + noise
    drop = rng.random((T, J)) < spec.dropout
    gross = (rng.random((T, J)) < spec.gross_errors) & in_view
    size = np.exp(rng.uniform(np.log(30.0), np.log(130.0), gross.sum())) * px[gross]
    ang = rng.uniform(0, 2 * np.pi, gross.sum())
    xy[gross] += size[:, None] * np.stack([np.cos(ang), np.sin(ang)], 1)
    conf[gross] = rng.uniform(0.8, 1.0, gross.sum())  # confidence does not flag them
    # out-of-view joints reported just inside the border, confidently
    hall = ~in_view & (kp_c[..., 2] > 0.05) & (rng.random((T, J)) < spec.hallucinated)
    xy[hall] = np.clip(uv[hall], [0, 0], [W - 1, H - 1]) + rng.normal(0, 8.0, (hall.sum(), 2))
    conf[hall] = rng.uniform(0.6, 1.0, hall.sum())
    # the detector losing the person for a run of frames
    # (its own stream: whether a run is lost must not hang on how many gross errors came before)
    lost = np.zeros(T, bool)
    if T > 1 and lost_rng.random() < spec.lost_run_chance:
        n = int(lost_rng.integers(5, 16))
        start = int(lost_rng.integers(0, max(1, T - n + 1)))
        lost[start:start + n] = True
    conf[drop | (~in_view & ~hall) | lost[:, None] | hand_lost] = 0.0
    xy[conf == 0] = 0.0
    return np.concatenate([xy, conf[..., None]], -1), in_view, lost


def scene_without_furniture(scene: SceneMesh) -> SceneMesh:
    """The ground alone of a sequence's scene: what the height field (``sfm.dense: none``) knows."""
    if scene.face_kind is None:
        return scene
    faces = scene.faces[scene.face_kind == SceneMesh.GROUND]
    used = np.unique(faces)
    remap = np.full(len(scene.vertices), -1)
    remap[used] = np.arange(len(used))
    return SceneMesh(vertices=scene.vertices[used], faces=remap[faces], ground=scene.ground)


def make_sequence(spec: SynthSpec, body) -> Sequence:
    rng = np.random.default_rng(spec.seed)
    T = spec.frames
    eye_height = spec.wearer_eye_height()
    furnished = spec.interaction in FURNITURE_INTERACTIONS
    if spec.interaction not in INTERACTIONS and not furnished:
        raise ValueError(f"unknown interaction '{spec.interaction}'; known: "
                         f"{', '.join(INTERACTIONS + FURNITURE_INTERACTIONS)}")
    if furnished and spec.motions is not None:
        raise ValueError(f"{spec.interaction}: the furniture interactions are procedural; no motion capture "
                         f"(--motions) moves them")
    # (a furniture interaction draws the greeting's wearer first, so that the sequence's other draws
    # come from the same place in the stream as every interaction's)
    m = make_motion("greeting" if furnished else spec.interaction, spec.distance, T, spec.fps,
                    body.pose_joint_names, rng, eye_height)
    dt = body.dtype
    shape, stature = sample_adult_shape(body, rng)
    boxes, contact_label = [], np.full(T, -1)
    if furnished:  # the partner sits, leans or climbs (furniture.py; its own stream)
        m, boxes, contact_label = furniture_motion(spec.interaction, body, shape, spec.distance, T, spec.fps,
                                                   eye_height, np.random.default_rng([spec.seed, 9]))
    if spec.motions is not None:  # real motion capture for the partner (its own stream)
        m = with_mocap(m, body, shape, spec, np.random.default_rng([spec.seed, 4]))
    # its own stream, so that the partner's motion and noise do not hang on the wearer's
    m = apply_wearer(m, spec.wearer, spec.fps, eye_height, np.random.default_rng([spec.seed, 3]))
    if spec.fingers:  # its own stream: the body's motion and detections stay as without fingers
        from .fingers import hand_pose

        m.hand_pose = hand_pose(body.hand_limits, spec.interaction, T, spec.fps, np.random.default_rng([spec.seed, 6]),
                                **m.events)
    pose = torch.as_tensor(m.body_pose, dtype=dt)
    hands = None if m.hand_pose is None else torch.as_tensor(m.hand_pose, dtype=dt)
    if m.transl is not None:
        orient, root = m.global_orient, m.transl
    else:
        orient, root = stand_on_ground(body, pose, m.heading, m.root_xy, shape, spec.joint_set)
    params_world = BodyParams(torch.as_tensor(orient, dtype=dt), torch.as_tensor(root, dtype=dt), pose,
                              shape, hands)
    with torch.no_grad():
        world = body(params_world, spec.joint_set, full_mesh=True, face=spec.face)
    kp_w = world.keypoints.double().numpy()
    joints_w = world.joints.double().numpy()
    pelvis = joints_w[:, 0]
    w_from_c = np.stack([head_camera(m.eye[t], pelvis[t] + [0, 0, 0.15], m.look_yaw_offset[t], m.look_pitch[t])
                         for t in range(T)])
    if m.pivot:  # the head turned about the neck: the eyes sit in front of and above it
        w_from_c[:, :3, 3] -= np.einsum("tij,j->ti", w_from_c[:, :3, :3], PIVOT_IN_CAMERA)
    c_from_w = np.linalg.inv(w_from_c)
    K = np.array([[spec.focal, 0, spec.image_size[0] / 2], [0, spec.focal, spec.image_size[1] / 2], [0, 0, 1.0]])
    kp_c = transform(c_from_w, kp_w)
    uv = project(kp_c, K)

    # detections, modelled on MediaPipe's errors on our rendered sequences (see SynthSpec)
    # (the lost run: its own stream: whether a run is lost must not hang on how many gross errors came before)
    xyc, in_view, lost = detections(uv, kp_c, spec, rng, np.random.default_rng([spec.seed, 1]), hands_lost(spec, T))
    true_xyc = np.concatenate([uv, in_view[..., None].astype(float)], -1)
    partial = partial_frames(true_xyc, spec.joint_set, spec.image_size)
    face = face_cam = face_found = None
    if spec.face:  # its own stream: the body's detections stay as without the face
        from ..body.face_landmarks import to_mediapipe

        face_cam = transform(c_from_w, world.face.double().numpy())
        face51, face_found = face_detections(face_cam, K, spec.image_size, lost, np.random.default_rng([spec.seed, 8]))
        face = to_mediapipe(face51)
    kps = Keypoints2D(xyc=xyc, joint_set=spec.joint_set, frame_indices=np.arange(T),
                      image_size=spec.image_size, partial=partial, face=face)

    # SfM's view of the world: noisy cameras, rotated about +Z, shifted and scaled by s
    s = spec.scene_scale
    yaw = rng.uniform(-np.pi, np.pi)
    R_a = roma.rotvec_to_rotmat(torch.tensor([0.0, 0.0, yaw])).double().numpy()
    o = rng.normal(0, 3.0, 3)
    sfm_from_world = lambda x: s * (x @ R_a.T + o)  # noqa: E731
    noisy = w_from_c.copy()
    for t in range(T):
        dR = roma.rotvec_to_rotmat(torch.as_tensor(rng.normal(0, np.radians(spec.cam_rot_noise_deg), 3))).numpy()
        noisy[t, :3, :3] = noisy[t, :3, :3] @ dR
        noisy[t, :3, 3] += rng.normal(0, spec.cam_t_noise_m, 3)
    sfm_cams = noisy.copy()
    sfm_cams[:, :3, :3] = R_a @ noisy[:, :3, :3]
    sfm_cams[:, :3, 3] = sfm_from_world(noisy[:, :3, 3])
    cams = CameraTrack(world_from_cam=sfm_cams, K=K, registered=np.ones(T, bool), frame_indices=np.arange(T),
                       image_size=spec.image_size)
    gv, gf = ground_mesh()
    gv = gv + [pelvis[:, 0].mean(), pelvis[:, 1].mean(), 0]
    kind = np.full(len(gf), SceneMesh.GROUND)
    if boxes:  # the furniture as the dense scene would give it (scene_without_furniture: the height field's)
        fv, ff = furniture_mesh(boxes)
        gv, gf = np.concatenate([gv, fv]), np.concatenate([gf, ff + len(gv)])
        kind = np.concatenate([kind, np.full(len(ff), SceneMesh.DENSE)])
    scene = SceneMesh(vertices=sfm_from_world(gv), faces=gf, ground=np.array([0, 0, 1.0, -s * o[2]]),
                      face_kind=kind if boxes else None)

    gt = {"keypoints_world": kp_w, "keypoints_cam": kp_c, "keypoints_2d": true_xyc, "joints_world": joints_w,
          "joints_cam": transform(c_from_w, joints_w),
          "vertices_world": world.vertices.float().numpy(), "world_from_cam": w_from_c, "K": K,
          "scene_scale": np.array(s), "sfm_from_world_R": R_a, "sfm_from_world_t": o,
          "global_orient_world": orient, "transl_world": root, "body_pose": m.body_pose,
          "shape": shape.double().numpy(), "stature": np.array(stature),
          "wearer_eye_height": np.array(eye_height), "wearer_height": np.array(eye_height / EYE_HEIGHT_RATIO),
          "partial": partial, "joint_set": np.array(spec.joint_set), "motion_source": np.array(m.source),
          "furniture_boxes": np.array([b.as_array() for b in boxes]).reshape(-1, 6), "contact_label": contact_label}
    if spec.camera_effects:
        from .camera_effects import HEADSET

        gt["dist"] = np.array([HEADSET.k1])
    if m.hand_pose is not None:
        gt["hand_pose"] = m.hand_pose
    if face_cam is not None:
        gt["face_cam"], gt["face_found"] = face_cam, face_found
    crowd, crowd_vertices = [], []
    if spec.distractors:
        crowd, gt["distractor_joints_world"], crowd_vertices = crowd_in_world(spec, body, m.eye, pelvis[:, :2])
    companions, companion_vertices = [], []
    if spec.companions:
        from .companions import make_companions

        R_wb = roma.rotvec_to_rotmat(torch.as_tensor(np.asarray(orient, float))).numpy()
        forward = R_wb @ np.array([0.0, -1.0, 0.0])  # anny faces -Y at heading 0
        heading = np.arctan2(forward[:, 0], -forward[:, 1])
        companions, truth, companion_vertices = make_companions(spec, body, m.eye, pelvis[:, :2], heading, w_from_c, K)
        gt.update(truth)
    return Sequence(spec, kps, cams, scene, gt, crowd, crowd_vertices, companions, companion_vertices)
