"""Energy terms of the paper (Sec. 3.1-3.4), one small object each.

Every term is called with a :class:`FitState` view of the current bodies and returns the scalar
energy and its per-frame breakdown ``[T]``, so the optimiser can log, ablate and debug terms by
name. Units: pixels for reprojection, metres for contact and acceleration (the metric world, i.e.
the SfM world divided by the scale S).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
import torch

from ..projection import project  # noqa: F401 - the fit's projection, imported from here by tests
from ..threads import budget


def geman_mcclure(e2: torch.Tensor, sigma: float) -> torch.Tensor:
    """rho(e) = e^2 / (sigma^2 + e^2), given the squared residual e^2 (the paper's robust kernel)."""
    return e2 / (sigma ** 2 + e2)


@dataclass
class FitState:
    """What the terms see at one iteration (all leading axis T)."""

    keypoints_cam: torch.Tensor  # [T, K, 3] metric, camera frame
    keypoints_world: torch.Tensor  # [T, K, 3] metric world
    contact_world: torch.Tensor | None  # [T, C, 3] metric world; None in a stage without the contact term
    shape: torch.Tensor  # [T or 1, S]
    body_pose: torch.Tensor  # [T, P, 3]
    scale: torch.Tensor  # scalar S
    hand_pose: torch.Tensor | None = None  # [T, H, 3] when the fingers are fitted
    face_cam: torch.Tensor | None = None  # [T, 51, 3] the face points, camera frame, when the face is fitted
    face: torch.Tensor | None = None  # [T, F] the face parameters (SMPL-X's jaw and expression)


class Reprojection:
    """E_J = sum_i k_i w_i rho_J(|Pi_K(X_i) - x_i|): confidence-weighted Geman-McClure (px)."""

    name = "reprojection"

    def __init__(self, observed: torch.Tensor, K: torch.Tensor, sigma_px: float, joint_weights: torch.Tensor,
                 image_size=None, border_px: float = 0.0):
        self.xy = observed[..., :2]
        self.observed_conf = observed[..., 2]
        self.conf = self.observed_conf  # the detections in use (see dropping)
        self.K = K
        self.sigma = sigma_px
        self.k = joint_weights  # [K], annealed by the optimiser
        # a detection within border_px of the image edge says "here or beyond the edge"
        self.border = None
        if image_size is not None and border_px > 0:
            W, H = float(image_size[0]), float(image_size[1])
            x, y = self.xy[..., 0], self.xy[..., 1]
            self.border = (x < border_px, x > W - border_px, y < border_px, y > H - border_px)

    def weighted(self, joint_weights: torch.Tensor) -> "Reprojection":
        """The same term with other per-joint weights (the data stage's annealing)."""
        other = copy.copy(self)
        other.k = joint_weights
        return other

    def dropping(self, mask: torch.Tensor) -> "Reprojection":
        """The same term without the detections in ``mask`` [T, K] (confidence 0), judged from
        the original detections: one dropped before and not in ``mask`` returns."""
        other = copy.copy(self)
        other.conf = torch.where(mask, torch.zeros_like(self.observed_conf), self.observed_conf)
        return other

    def residuals(self, s: FitState) -> torch.Tensor:
        """Model minus detection [T, K, 2] in pixels (zero toward the outside at the border)."""
        r = project(s.keypoints_cam, self.K) - self.xy
        if self.border is not None:
            left, right, top, bottom = self.border
            rx, ry = r[..., 0], r[..., 1]
            rx = torch.where(left, rx.clamp(min=0), torch.where(right, rx.clamp(max=0), rx))
            ry = torch.where(top, ry.clamp(min=0), torch.where(bottom, ry.clamp(max=0), ry))
            r = torch.stack([rx, ry], -1)
        return r

    def __call__(self, s: FitState) -> tuple[torch.Tensor, torch.Tensor]:
        e2 = self.residuals(s).square().sum(-1)
        per_frame = (self.k * self.conf * geman_mcclure(e2, self.sigma)).sum(-1)
        return per_frame.sum(), per_frame


class HandShape:
    """The hands' 2D shape: each detected hand's points about their median and divided by their
    size, against the fit's the same way (over the same points) and turned onto them, under
    Geman-McClure.

    The reprojection term sees a hand 20-80 px long (a partner 1-3 m away) through 21 points of
    low weight, and a few pixels of error in where the arm puts the wrist are as large as what
    a finger's curl changes, so the fingers bent to absorb the hand's misplacement (clean
    keypoints, greeting at 1 m: hand PA-MPJPE 9.9 mm straight, 9.3 fitted). Without the
    translation and the size, what is left is the hand's shape, which the fingers (and the
    wrist's rotation) explain; with the size (the detected hand's only) it pulled the hand to the
    depth where the fitted hand's size matched, and the arm with it (clean: hand 2D error 9 ->
    38 px). ``hands``: the point indices of each hand.
    """

    name = "hands"
    MIN_POINTS = 5  # a hand with fewer detected points has no shape

    def __init__(self, observed: torch.Tensor, K: torch.Tensor, hands: list[list[int]], sigma: float):
        self.K, self.sigma = K, sigma
        self.xy = observed[..., :2]
        self.idx = torch.as_tensor(hands, dtype=torch.long)  # [H, n]: every hand has the same points
        self._last: tuple[torch.Tensor, HandShape] | None = None
        self._prepare(observed[..., 2])

    def _prepare(self, conf: torch.Tensor) -> None:
        """The (frame, hand) pairs with a shape, their weights and their detected shapes: fixed
        until the detections in use change, so worked out once for them, not every iteration."""
        self.conf = conf
        w = conf[:, self.idx]  # [T, H, n]
        t, h = torch.nonzero((w > 0).sum(-1) >= self.MIN_POINTS, as_tuple=True)
        self.rows, self.points, self.w = t, self.idx[h], w[t, h]  # [R], [R, n], [R, n]
        self.target = normalised(self.xy[t[:, None], self.points], self.w)

    def dropping(self, conf: torch.Tensor) -> "HandShape":
        """The same term on the detections in use (the reprojection term's, after dropping); the
        same object again for the same ``conf``."""
        if self._last is not None and self._last[0] is conf:
            return self._last[1]
        other = copy.copy(self)
        other._last = None
        other._prepare(conf)
        self._last = (conf, other)
        return other

    def __call__(self, s: FitState) -> tuple[torch.Tensor, torch.Tensor]:
        uv = project(s.keypoints_cam, self.K)
        per_frame = uv.new_zeros(uv.shape[0])
        if len(self.rows):
            u = rotated_onto(normalised(uv[self.rows[:, None], self.points], self.w), self.target, self.w)
            r2 = (u - self.target).square().sum(-1)
            per_frame = per_frame.index_add(0, self.rows, (self.w * geman_mcclure(r2, self.sigma)).sum(-1))
        return per_frame.sum(), per_frame


# The bones whose direction BlazePose's 3D points give (MediaPipe's 33-point names): the limbs, the
# trunk's sides, the hip and shoulder lines.
BONES_3D = (("left_shoulder", "left_elbow"), ("left_elbow", "left_wrist"), ("right_shoulder", "right_elbow"),
            ("right_elbow", "right_wrist"), ("left_hip", "left_knee"), ("left_knee", "left_ankle"),
            ("right_hip", "right_knee"), ("right_knee", "right_ankle"), ("left_hip", "left_shoulder"),
            ("right_hip", "right_shoulder"), ("right_hip", "left_hip"), ("right_shoulder", "left_shoulder"))


class Bones3D:
    """E_B = sum_b w_b rho(|u_b - v_b|^2): each bone's direction u_b in the camera frame (the fit's
    keypoints) against v_b, the same bone in BlazePose's metric 3D points (``Keypoints2D.pose3d``,
    whose axes are the camera's), under Geman-McClure.

    The reprojection term sees where a bone lies across the image, not whether it points towards
    the camera or away (a seated partner's thighs, an arm reaching forward); the detector's own 3D
    says which. w_b: the lower of the two end points' visibilities in the 3D and their confidences
    in the 2D detections (``conf`` [T, K]; a joint the detector did not give has no bone). The
    data stage's dropping of 2D outliers does not drop the bones: a standing fit of a seated
    partner puts the knees 15 px and more from their detections, which were dropped, and with
    them the one term that would have sat the body down (the rendered suite scored the same
    either way; docs/decisions.md, *BlazePose's 3D bones*). Not a term of the paper's: it is part
    of every method's data term, as the detections are.
    """

    name = "bones3d"

    def __init__(self, pose3d: torch.Tensor, joint_set: str, sigma: float, conf: torch.Tensor):
        from ..body import joint_sets

        names = joint_sets.names(joint_set)
        mp = joint_sets.names("mediapipe33")
        self.a = torch.tensor([names.index(a) for a, _ in BONES_3D])
        self.b = torch.tensor([names.index(b) for _, b in BONES_3D])
        pa = torch.tensor([mp.index(a) for a, _ in BONES_3D])
        pb = torch.tensor([mp.index(b) for _, b in BONES_3D])
        d = pose3d[:, pb, :3] - pose3d[:, pa, :3]
        n = d.norm(dim=-1, keepdim=True)
        self.target = d / n.clamp(min=1e-9)  # [T, B, 3]
        seen = torch.minimum(pose3d[:, pa, 3], pose3d[:, pb, 3]) * (n[..., 0] > 1e-6)
        self.w = seen * torch.minimum(conf[:, self.a], conf[:, self.b])  # [T, B]
        self.sigma = sigma

    def __call__(self, s: FitState) -> tuple[torch.Tensor, torch.Tensor]:
        d = s.keypoints_cam[:, self.b] - s.keypoints_cam[:, self.a]
        u = d / d.norm(dim=-1, keepdim=True).clamp(min=1e-9)
        per_frame = (self.w * geman_mcclure((u - self.target).square().sum(-1), self.sigma)).sum(-1)
        return per_frame.sum(), per_frame


def rotated_onto(u: torch.Tensor, x: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    """2D points u [T, n, 2] turned about the origin by the angle that best lays them on x
    (weighted least squares, weights [T, n]; closed form: the angle of sum w (u . x, u x x))."""
    dot = (w * (u * x).sum(-1)).sum(1)
    cross = (w * (u[..., 0] * x[..., 1] - u[..., 1] * x[..., 0])).sum(1)
    a = torch.atan2(cross, dot)[:, None]
    c, s = torch.cos(a), torch.sin(a)
    return torch.stack([c * u[..., 0] - s * u[..., 1], s * u[..., 0] + c * u[..., 1]], -1)


def normalised(x: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    """2D points [T, n, 2] about their median, divided by their median distance from it, over the
    points of weight > 0 (weights [T, n]): the shape of a point set without its place and size.
    Medians, as a hand detector's gross errors (a finger's points on another finger, or off the
    hand) are common, and one of them moves a mean and a root-mean-square a long way."""
    c, size = centre_and_size(x, w)
    return (x - c) / size[..., None]


def centre_and_size(x: torch.Tensor, w: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The median [T, 1, 2] of 2D points [T, n, 2] of weight > 0 and their median distance from
    it [T, 1] (at least 1e-6)."""
    seen = (w > 0)[..., None]
    c = torch.where(seen, x, torch.nan).nanmedian(1, keepdim=True).values
    r = torch.where(seen[..., 0], (x - c).square().sum(-1).clamp(min=1e-12).sqrt(), torch.nan)
    return c, r.nanmedian(1, keepdim=True).values.clamp(min=1e-6)


class FaceShape:
    """The face's 2D shape: the detected face's 51 points (``body.face_landmarks``) about their
    median and divided by their size, against the fit's face points the same way (over the same
    points), under Geman-McClure (sigma in units of the face's size).

    Without the place and the size (which the body's head joints and the partner's size set)
    what is left is how the face is turned (yaw and pitch foreshorten the layout, roll turns it:
    not removed, unlike the hands') and, for SMPL-X, the jaw and the expression. The place is
    left out on a measurement: on the shared egocentric clip MediaPipe Pose's nose and eyes sat
    14 px (a quarter of the face's height) below the face mesh's, and a term that kept the place
    moved the face onto the mesh's by pitching the head up, 26 -> 39 deg from the PnP head
    direction (docs/decisions.md, *The face*). A frame needs 10 of the 51 points. Used in the
    face's own stage (``energy.face_stage``), which turns only the neck and the head.
    """

    name = "face"
    MIN_POINTS = 10

    def __init__(self, observed: torch.Tensor, K: torch.Tensor, sigma: float):
        self.K, self.sigma = K, sigma
        xy, conf = observed[..., :2], observed[..., 2]
        self.frames = torch.nonzero((conf > 0).sum(1) >= self.MIN_POINTS)[:, 0]
        self.w = conf[self.frames]
        self.target = normalised(xy[self.frames], self.w)

    def __call__(self, s: FitState) -> tuple[torch.Tensor, torch.Tensor]:
        uv = project(s.face_cam, self.K)
        per_frame = uv.new_zeros(uv.shape[0])
        if len(self.frames):
            r2 = (normalised(uv[self.frames], self.w) - self.target).square().sum(-1)
            per_frame = per_frame.index_add(0, self.frames, (self.w * geman_mcclure(r2, self.sigma)).sum(-1))
        return per_frame.sum(), per_frame


class Smoothness:
    """sum_t |x_{t+1} - x_t|^2 over one per-frame variable of :class:`FitState` (``attr``).

    The fingers (``hand_pose``, radians): a hand's 21 points are a few pixels apart, so per-frame
    detection noise is a large part of what a finger's curl changes, and a frame-by-frame fit bent
    the fingers to follow it (hand suite: docs/decisions.md, *Fingers*). The face's parameters
    (``face``) the same way: a face is 20-80 px across."""

    def __init__(self, name: str, attr: str):
        self.name, self.attr = name, attr

    def __call__(self, s: FitState) -> tuple[torch.Tensor, torch.Tensor]:
        h = getattr(s, self.attr)
        v = (h[1:] - h[:-1]).square().reshape(max(len(h) - 1, 0), -1).sum(1)
        per_frame = torch.cat([v.new_zeros(1), v])
        return per_frame.sum(), per_frame


class ShapePrior:
    name = "shape"

    def __init__(self, body):
        self.body = body

    def __call__(self, s: FitState) -> tuple[torch.Tensor, torch.Tensor]:
        e = self.body.shape_prior(s.shape)
        per_frame = e.expand(s.body_pose.shape[0]) if e.shape[0] == 1 else e
        return per_frame.sum(), per_frame


class Stature:
    """((stature(shape) - H) / sigma)^2 per frame: a partner height the user measured (metres).

    The size of the body is what fixes the scale S (a body k times larger k times farther gives
    the same image), so a known height turns the size prior into a measurement.
    """

    name = "stature"

    def __init__(self, body, height_m: float, sigma_m: float = 0.01):
        self.body, self.height, self.sigma = body, height_m, sigma_m

    def __call__(self, s: FitState) -> tuple[torch.Tensor, torch.Tensor]:
        e = ((self.body.stature(s.shape) - self.height) / self.sigma).square()
        per_frame = e.expand(s.body_pose.shape[0]) if e.shape[0] == 1 else e
        return per_frame.sum(), per_frame


class PosePrior:
    """The body's own pose prior (anny: joint limits and an L2 towards the rest pose), plus a
    learned mixture when given, plus the fingers' (``body.hand_prior``) when they are fitted and
    the face's (``body.face_prior``) when it has parameters.

    The mixture's negative log-likelihood is shifted by its value at the mixture's best mean,
    so a likely pose costs about 0, and weighted by ``gmm_weight`` against the limits.
    """

    name = "pose"

    def __init__(self, body, gmm=None, gmm_weight: float = 0.01, hand_weight=None):
        self.body = body
        self.gmm = gmm
        self.gmm_weight = gmm_weight
        self.hand_weight = hand_weight  # the fingers' pull towards the relaxed hand (None: the body's own)
        if gmm is not None:
            self.offset = float(gmm.nll(gmm.means).min())

    def __call__(self, s: FitState) -> tuple[torch.Tensor, torch.Tensor]:
        e = self.body.pose_prior(s.body_pose)
        if self.gmm is not None:
            e = e + self.gmm_weight * (self.gmm.torch_nll(s.body_pose) - self.offset)
        if s.hand_pose is not None:
            e = e + self.body.hand_prior(s.hand_pose, self.hand_weight)
        if s.face is not None and s.face.shape[-1]:
            e = e + self.body.face_prior(s.face)
        return e.sum(), e


class Motion:
    """A learned motion prior's cost of the joint rotations' motion (:mod:`egomocap.body.motion_prior`):
    0.5 e_t' Sigma^-1 e_t of each frame's second-order residual, charged to the triple's middle frame."""

    name = "motion"

    def __init__(self, prior):
        self.prior = prior

    def __call__(self, s: FitState) -> tuple[torch.Tensor, torch.Tensor]:
        p = s.body_pose
        if p.shape[0] < 3:
            z = p.sum() * 0
            return z, torch.zeros(p.shape[0], dtype=p.dtype)
        per = self.prior.torch_nll(p)
        return per.sum(), torch.cat([per.new_zeros(1), per, per.new_zeros(1)])


# Besides the nearest group, each region's nearest group whose vertices lie within BAND metres of
# the scene on average: a seated partner's buttocks on the seat while the feet stand on the
# ground, a leaning back on the wall (one sole of two, so a swing foot is never pulled).
# benchmarks/furniture_contact.py: contact held sitting 0.50 -> 0.74, leaning 0.58 -> 0.83;
# 0.05 held less (docs/decisions.md, *Contact with more than one surface*).
BAND = 0.10
# ... and every contact vertex inside a surface (the nearest sample's normal turned towards the
# frame's camera) by less than INSIDE metres: the band's pull alone pressed a back 4 cm into the wall.
INSIDE = 0.15


class Contact:
    """E_C = sum_t sum_v rho_C(dist(v, scene)) over contact vertices, in metres.

    ``groups`` (one id per contact vertex: left sole, right sole, buttocks, back, palms; see
    :mod:`egomocap.body.contact`) restricts the sum in each frame to the group nearest the scene
    (lowest mean rho), each region's nearest group within :data:`BAND` of it, and, where the
    cameras' centres are given, the vertices inside a surface by less than :data:`INSIDE`. The
    paper sums over every contact vertex in every frame; for a walking partner that pulls the
    swing foot, 5-20 cm up, onto the ground as hard as the stance foot, and the cheapest way to
    lower both is a larger S (measured: docs/decisions.md, *The contact term's nearest group*).
    ``groups=None`` is the paper's sum; ``fit.contact: all`` selects it.

    ``min over the scene`` is a KD-tree query (scipy) over points sampled densely on the mesh
    surface, with their face normals; the residual is the point-to-plane distance to the
    nearest sample, exact on planar patches and differentiable in the body point. (The paper's
    KD-tree over the scene *vertices* fails on coarse meshes such as a ground plane of large
    triangles, whose vertices are metres apart.)
    """

    name = "contact"

    def __init__(self, scene, sigma_m: float, samples: int = 200_000, seed: int = 0,
                 groups: torch.Tensor | None = None, centres: torch.Tensor | None = None):
        import trimesh
        from scipy.spatial import cKDTree

        mesh = trimesh.Trimesh(scene.vertices, scene.faces, process=False)
        pts, face = trimesh.sample.sample_surface(mesh, samples, seed=seed)
        self.points = torch.as_tensor(np.concatenate([pts, scene.vertices]))
        self.normals = torch.as_tensor(np.concatenate([mesh.face_normals[face], mesh.vertex_normals]))
        self.tree = cKDTree(self.points.numpy())
        self.sigma = sigma_m
        self.onehot = None  # [C, G] contact vertex -> group, when there are several groups
        self.kinds: list[torch.Tensor] = []  # the group ids of each region
        if groups is not None and int(groups.max()) > 0:
            self.onehot = torch.nn.functional.one_hot(groups.long(), int(groups.max()) + 1).double()
            from ..body.contact import REGIONS

            G = self.onehot.shape[1]
            names = REGIONS[:G] if G <= len(REGIONS) else [str(g) for g in range(G)]
            self.kinds = [torch.tensor([g for g in range(G) if names[g] == r]) for r in dict.fromkeys(names)]
        self._idx: torch.Tensor | None = None
        self._calls = 0
        self.centres = None if centres is None else torch.as_tensor(centres, dtype=torch.float64)  # [T, 3] SfM units

    # The nearest scene sample of each contact vertex is looked up again every REFRESH calls and
    # reused in between: the vertices move little per Adam step, the residual stays an exact
    # point-to-plane distance to a nearby sample, and the KD-tree query was 40% of an iteration
    # (155 of ~400 ms at 60 frames x 240 vertices, measured on the pexels clip).
    REFRESH = 5

    def __call__(self, s: FitState) -> tuple[torch.Tensor, torch.Tensor]:
        T, C, _ = s.contact_world.shape
        pts_sfm = (s.contact_world * s.scale).reshape(-1, 3)  # the scene lives in SfM units
        if self._idx is None or len(self._idx) != len(pts_sfm) or self._calls % self.REFRESH == 0:
            _, idx = self.tree.query(pts_sfm.detach().double().cpu().numpy(), workers=budget() or -1)
            self._idx = torch.as_tensor(idx)
        self._calls += 1
        idx = self._idx
        c, n = self.points[idx].to(pts_sfm), self.normals[idx].to(pts_sfm)
        oriented = self.centres is not None and len(self.centres) == T
        if oriented:  # each normal turned towards its frame's camera
            towards = ((self.centres.to(pts_sfm)[:, None] - c.view(T, C, 3)) * n.view(T, C, 3)).sum(-1)
            n = n * torch.where(towards < 0, -1.0, 1.0).to(n).reshape(-1, 1)
        d = ((pts_sfm - c) * n).sum(-1) / s.scale  # metres
        rho = geman_mcclure(d.square(), self.sigma).reshape(T, C)
        if self.onehot is not None:
            onehot = self.onehot.to(rho)
            mean = (rho.detach() @ onehot) / onehot.sum(0)  # [T, G]
            keep = onehot[:, mean.argmin(1)].T  # the nearest group's vertices
            near = (d.detach().abs().reshape(T, C) @ onehot) / onehot.sum(0)  # [T, G] mean distance, m
            for cols in self.kinds:
                g = cols[near[:, cols].argmin(1)]  # each region's nearest group (one sole of two)
                keep = torch.maximum(keep, onehot[:, g].T * (near[torch.arange(T), g] < BAND)[:, None].to(rho))
            if oriented:
                inside = d.detach().reshape(T, C)
                keep = torch.maximum(keep, ((inside < 0) & (inside > -INSIDE)).to(rho))
            rho = rho * keep
        per_frame = rho.sum(-1)
        return per_frame.sum(), per_frame


class Temporal:
    """E_T = sum_t sum_v (1 - w_v) rho_T(|a_v,t|): zero-acceleration prior on world keypoints.

    Acts where the 2D evidence is weak: ``w`` is the detection confidence of each keypoint (for
    a keypoint, the nearest keypoint is itself), in metres per frame^2 of the metric world.
    """

    name = "temporal"

    def __init__(self, conf: torch.Tensor, sigma_m: float, floor: float = 0.0):
        # weight of the acceleration at t: (1 - w) averaged over the three frames it spans
        w = 1.0 - conf
        self.w = (w[:-2] + w[1:-1] + w[2:]) / 3.0 + floor
        self.sigma = sigma_m

    def __call__(self, s: FitState) -> tuple[torch.Tensor, torch.Tensor]:
        x = s.keypoints_world
        T = x.shape[0]
        if T < 3:
            z = x.sum() * 0
            return z, torch.zeros(T, dtype=x.dtype)
        acc2 = (x[2:] - 2 * x[1:-1] + x[:-2]).square().sum(-1)
        per = (self.w * geman_mcclure(acc2, self.sigma)).sum(-1)
        per_frame = torch.cat([per.new_zeros(1), per, per.new_zeros(1)])
        return per.sum(), per_frame
