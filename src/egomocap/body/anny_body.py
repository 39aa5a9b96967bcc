"""The anny body (default): Apache-2.0 code and CC0 assets shipped in its wheel.

anny's frame: metres, +Z up, -Y forward (the face looks along -Y), +X is the body's left; the
origin is the root bone at the pelvis. We pose 19 bones (``POSE_BONES``) with axis-angle
rotations in anny's ``local-ref`` parameterisation, whose axes are the world axes of the rest
pose: a rotation about +X bends a knee, about +Z turns about the vertical. The remaining 85 bones
(fingers, toes, twist bones, eyes) stay at rest.

Two evaluation paths give the same points:

* the **full mesh**: anny's own forward (all 13,718 vertices), then its COCO regressor;
* the **fast path**: under linear blend skinning a keypoint regressed from vertices is
  ``sum_b T_b (sum_v W_kv w_vb [v_rest_v; 1])``, and ``v_rest`` is linear in the blendshape
  coefficients, so each keypoint reduces to a few per-bone homogeneous points precomputed once
  (``_PointBasis``). Contact vertices and finger tips are skinned on their own. Nothing touches
  the other vertices, and the kinematics run through the 19 posed bones (49 with the fingers) and the root only
  (``anny_kinematics.ReducedKinematics``: an unposed bone moves with its nearest posed
  ancestor). ``tests/test_body_anny.py`` checks both paths agree to 1e-5.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import os
from pathlib import Path

import numpy as np
import roma
import torch

from . import joint_sets
from .anny_hands import HAND_BONES, anatomical_to_rotvec, hand_limits, relaxed_local
from .anny_kinematics import ReducedKinematics
from .base import BodyModel, BodyOutput, BodyParams
from .face_landmarks import anny_table
from .pose_limits import JointLimit, limit_energy

log = logging.getLogger(__name__)

POSE_BONES = ["spine05", "spine03", "spine01", "neck01", "head",
              "clavicle.L", "upperarm01.L", "lowerarm01.L", "wrist.L",
              "clavicle.R", "upperarm01.R", "lowerarm01.R", "wrist.R",
              "upperleg01.L", "lowerleg01.L", "foot.L",
              "upperleg01.R", "lowerleg01.R", "foot.R"]

# Skeleton joints reported in ``BodyOutput.joints`` (bone heads): the root, the posed bones and
# the finger bones.
SKELETON = ["root"] + POSE_BONES + HAND_BONES

PHENOTYPES = ["gender", "age", "muscle", "weight", "height", "proportions"]

# The shape code is the logit of the phenotypes minus the logit of this adult mean, so a zero code
# (the start and the prior's centre) is an adult of either gender (0 male, 1 female), about 40
# years old (anny's age anchors: newborn -1/3, baby 0, child 1/3, young 2/3, old 1), standing
# 1.69 m: the mean of adult men (~1.75 m) and women (~1.62 m) in national surveys. (anny's own
# mean phenotype, all 0.5, is a 1.62 m teenager.) The partner's size sets the scale S that the
# method can recover (a body twice as large twice as far gives the same image), so this mean is
# one of the scale's two cues (the other the wearer's eye height: ``fitting.scale_prior``);
# ``fit.partner_height`` replaces it with a measured height.
PRIOR_PHENOTYPES = {"gender": 0.5, "age": 0.75, "muscle": 0.5, "weight": 0.5, "height": 0.3704,
                    "proportions": 0.5}


def default_cache_dir() -> Path:
    return Path(os.environ.get("ANNY_CACHE_DIR", Path.home() / ".cache" / "anny"))


@functools.lru_cache(maxsize=2)
def _load_anny(dtype: torch.dtype):
    try:
        import warp

        # anny's skinning backend greets on stdout and warns of a missing CUDA driver otherwise
        if hasattr(warp.config, "log_level"):  # warp >= 1.10 (``quiet`` is gone)
            warp.config.log_level = warp.LOG_ERROR
        else:
            warp.config.quiet = True
        from ..native_log import native_stderr_to

        with native_stderr_to(Path(os.devnull)):  # its native "no CUDA driver" line on a CPU machine
            warp.init()
    except ImportError:
        pass
    import anny
    from anny.paths import set_anny_cache_path

    from .anny_targets import install

    install()  # a first build (no cache yet) in ~25 s instead of ~135 s
    cache = default_cache_dir()
    set_anny_cache_path(cache)
    with _build_lock(cache):  # one process builds the cache; the others then read it
        model = anny.Anny()
    model = model.to(dtype)
    model.requires_grad_(False)
    coco = anny.KeypointsRegressor.coco(model)
    return model, coco


@contextlib.contextmanager
def _build_lock(cache: Path):
    """Held while anny builds or reads its cache: processes that start together on a fresh
    machine (``egomocap batch``'s workers, parallel tests) would otherwise write the same cache
    files at once, or read one half-written."""
    try:
        import fcntl
    except ImportError:  # not POSIX: no lock
        yield
        return
    cache.mkdir(parents=True, exist_ok=True)
    with open(cache / ".build.lock", "w") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


class _PointBasis(torch.nn.Module):
    """Points that are fixed linear combinations of vertices, reduced to per-bone bases.

    For point k: ``p_k = sum_b R_b Q_kb(c) + t_b s_kb`` with ``Q_kb(c) = Q0_kb + sum_a c_a Qa_akb``
    where ``(R_b, t_b)`` are the skinning transforms and c the blendshape coefficients.
    """

    def __init__(self, weights: torch.Tensor, model, dense_vbw: torch.Tensor):
        super().__init__()
        K = weights.shape[0]
        template, blends = model.template_vertices, model.blendshapes  # [V,3], [A,V,3]
        A, nb = blends.shape[0], dense_vbw.shape[1]
        q0 = torch.zeros(K, nb, 3, dtype=template.dtype)
        qa = torch.zeros(A, K, nb, 3, dtype=template.dtype)
        s = torch.zeros(K, nb, dtype=template.dtype)
        for k in range(K):
            sup = torch.nonzero(weights[k].abs() > 0).squeeze(1)
            wk = weights[k, sup]
            wvb = dense_vbw[sup] * wk[:, None]  # [n, nb]
            q0[k] = wvb.T @ template[sup]
            qa[:, k] = torch.einsum("nb,and->abd", wvb, blends[:, sup])
            s[k] = wvb.sum(0)
        # keep only bones that influence some point
        used = torch.nonzero(s.abs().sum(0) > 0).squeeze(1)
        self.register_buffer("bones", used)
        self.register_buffer("q0", q0[:, used].contiguous())
        self.register_buffer("qa", qa[:, :, used].contiguous())
        self.register_buffer("s", s[:, used].contiguous())

    def rest_points(self, coeffs: torch.Tensor) -> torch.Tensor:
        """q [Bs, K, nb', 3] for coefficients [Bs, A]: the point k is ``sum_b T_b [q_kb; s_kb]``."""
        return self.q0 + torch.einsum("ca,akbd->ckbd", coeffs, self.qa)


class AnnyBody(BodyModel):
    """anny with the fitting interface (see ``body.base``)."""

    name = "anny"
    has_face_points = True

    def __init__(self, dtype: torch.dtype = torch.float32, contact_ids: np.ndarray | None = None):
        super().__init__()
        model, coco = _load_anny(dtype)
        self._model = model  # plain attribute: shared, frozen, not a submodule of every body
        self.dtype = dtype
        self.pose_joint_names = list(POSE_BONES)
        self.hand_joint_names = list(HAND_BONES)
        self.joint_names = list(SKELETON)
        self.shape_dim = len(PHENOTYPES)
        labels = list(model.bone_labels)
        self.register_buffer("pose_bone_idx", torch.tensor([labels.index(b) for b in POSE_BONES + HAND_BONES]))
        self.register_buffer("skeleton_idx", torch.tensor([labels.index(b) for b in SKELETON]))
        self._labels = labels
        self._coco_labels = list(coco.labels)
        self.register_buffer("coco_weights", coco.regression_weights.clone())
        mean = torch.tensor([PRIOR_PHENOTYPES[n] for n in PHENOTYPES], dtype=dtype)
        self.register_buffer("shape_mean", torch.log(mean / (1 - mean)))

        V, nb = model.template_vertices.shape[0], len(labels)
        dense = torch.zeros(V, nb, dtype=dtype)
        dense.scatter_add_(1, model.vertex_bone_indices.long(), model.vertex_bone_weights.to(dtype))
        self.register_buffer("dense_vbw", dense)
        self.coco_basis = _PointBasis(self.coco_weights, model, dense)
        self.kinematics = ReducedKinematics(model, [labels.index(b) for b in POSE_BONES])
        # the same with the fingers posed: used when ``hand_pose`` is given
        self.kinematics_hands = ReducedKinematics(model, [labels.index(b) for b in POSE_BONES + HAND_BONES])

        rest = model()
        self._rest_vertices = rest["vertices"][0].detach()
        self._rest_bone_heads = rest["bone_poses"][0, :, :3, 3].detach()
        self._tips = {f"tip:{b}": self._tip_vertex(b) for b in
                      ["head"] + [f"finger{f}-3.{s}" for f in range(1, 6) for s in "LR"]}
        if contact_ids is None:
            from .contact import anny_contact_vertices

            contact_ids, groups = anny_contact_vertices(self)
        else:
            groups = np.zeros(len(contact_ids), dtype=np.int64)  # user-given: one group
        self.register_buffer("contact_ids", torch.as_tensor(contact_ids, dtype=torch.long))
        self.register_buffer("contact_groups", torch.as_tensor(groups, dtype=torch.long))
        tip_ids = torch.tensor(list(self._tips.values()), dtype=torch.long)
        self.register_buffer("tip_ids", tip_ids)
        self.register_buffer("skin_ids", torch.cat([self.contact_ids, tip_ids]))
        self._heads_needed: dict[str, torch.Tensor] = {}  # joint set -> the bones whose heads it reads
        self._crown = self._rest_vertices[:, 2].argmax().reshape(1)  # the top of the head, for stature
        self.limits = _anny_limits(self._rest_bone_heads, labels)
        self.hand_limits = hand_limits({n: self._rest_bone_heads[i] for i, n in enumerate(labels)},
                                       {b: self._rest_vertices[self._tips[f"tip:{b}"]] for b in HAND_BONES
                                        if b.split(".")[0].endswith("-3")})
        self.hand_mean = anatomical_to_rotvec(self.hand_limits, relaxed_local())
        # the 51 face points (face_landmarks): each the mean of two surface points of anny's mesh,
        # skinned through the vertices of their triangles only
        tri, bary = anny_table()
        corners = self.faces[torch.as_tensor(tri)]  # [51, 2, 3] vertex ids
        ids, inverse = torch.unique(corners.reshape(-1), return_inverse=True)
        fw = torch.zeros(len(tri), len(ids), dtype=dtype)
        fw.index_put_((torch.arange(len(tri)).repeat_interleave(6), inverse),
                      torch.as_tensor(bary, dtype=dtype).reshape(-1) / 2, accumulate=True)
        self.register_buffer("face_ids", ids)
        self.register_buffer("face_weights", fw)  # [51, U]: face point = weights @ those vertices

    # -- topology ---------------------------------------------------------------------------
    @property
    def faces(self) -> torch.Tensor:
        return self._model.get_triangular_faces()

    @property
    def rest_vertices(self) -> torch.Tensor:
        return self._rest_vertices

    @property
    def skeleton_parents(self) -> list[int]:
        """Parent of each ``joint_names`` entry among ``joint_names`` (its nearest listed ancestor)."""
        par = list(self._model.bone_parents)
        out = []
        for name in self.joint_names:
            b = par[self._labels.index(name)]
            while b >= 0 and self._labels[b] not in self.joint_names:
                b = par[b]
            out.append(self.joint_names.index(self._labels[b]) if b >= 0 else -1)
        return out

    @property
    def contact_vertex_ids(self) -> torch.Tensor:
        return self.contact_ids

    def _tip_vertex(self, bone: str) -> int:
        b = self._labels.index(bone)
        dom = self.dense_vbw.argmax(1) == b
        ids = torch.nonzero(dom).squeeze(1)
        head = self._rest_bone_heads[b]
        children = [i for i, p in enumerate(list(self._model.bone_parents)) if p == b]
        if children:
            direction = self._rest_bone_heads[children[0]] - head
        else:  # the bone's own vertices: along their mean offset from the head
            direction = self._rest_vertices[ids].mean(0) - head
        proj = (self._rest_vertices[ids] - head) @ direction
        return int(ids[proj.argmax()])

    # -- evaluation -------------------------------------------------------------------------
    def _coeffs(self, shape: torch.Tensor) -> torch.Tensor:
        """Unconstrained shape code [Bs, 6] -> phenotypes in (0, 1) -> blendshape coeffs [Bs, A]."""
        phen = self.phenotypes(shape)
        _, ph, lc, fa = self._model.get_tensor_inputs(None, phen, None, None)
        return self._model._get_phenotype_blendshape_coefficients(ph, lc, fa)

    def _all_pose(self, params: BodyParams) -> torch.Tensor:
        """[B, 49, 3] the body and finger rotations (fingers at rest when ``hand_pose`` is None)."""
        hand = params.hand_pose if params.hand_pose is not None else params.body_pose.new_zeros(
            params.batch_size, len(HAND_BONES), 3)
        return torch.cat([params.body_pose, hand], 1)

    def _delta_transforms(self, pose: torch.Tensor) -> torch.Tensor:
        B = pose.shape[0]
        delta = torch.eye(4, dtype=pose.dtype).expand(B, len(self._labels), 4, 4).clone()
        delta[:, self.pose_bone_idx, :3, :3] = roma.rotvec_to_rotmat(pose)
        return delta

    def phenotypes(self, shape: torch.Tensor) -> torch.Tensor:
        """Shape code [Bs, 6] -> anny's phenotypes in (0, 1) (``PHENOTYPES`` order)."""
        return torch.sigmoid(shape + self.shape_mean)

    def shape_code(self, phenotypes) -> torch.Tensor:
        """The inverse of :meth:`phenotypes`."""
        p = torch.as_tensor(phenotypes, dtype=self.dtype).clamp(1e-4, 1 - 1e-4)
        return torch.log(p / (1 - p)) - self.shape_mean

    def stature(self, shape: torch.Tensor) -> torch.Tensor:
        """Standing height [Bs] in metres: the top of the head above the lowest sole vertex, at rest."""
        coeffs = self._coeffs(shape)
        kin = self.kinematics
        st = kin.shape_terms(coeffs)
        eye = torch.eye(3, dtype=shape.dtype).expand(shape.shape[0], self.num_pose_joints, 3, 3)
        WR, Wt = kin.posed_frames(st, eye)
        ids = torch.cat([self._crown, self.contact_ids])
        z = self._skin_subset(coeffs, st, WR, Wt, ids)[..., 2]
        return z[:, 0] - z[:, 1:].min(1).values

    def forward(self, params: BodyParams, joint_set: str = "coco17", full_mesh: bool = False,
                face: bool = False, contact: bool = True) -> BodyOutput:
        self.check_params(params)
        face_pts = None
        coeffs = self._coeffs(params.shape)
        if full_mesh:
            delta = self._delta_transforms(self._all_pose(params))
            out = self._model(delta, phenotype_kwargs=self.phenotypes(params.shape).expand(
                params.batch_size, -1))
            verts = out["vertices"]
            bone_poses = out["bone_poses"]
            coco = torch.einsum("kv,bvd->bkd", self.coco_weights, verts)
            skin = verts[:, self.skin_ids]
            heads = bone_poses[..., :3, 3]
            if face:
                face_pts = torch.einsum("ku,bud->bkd", self.face_weights, verts[:, self.face_ids])
        else:
            kin = self.kinematics if params.hand_pose is None else self.kinematics_hands
            pose = params.body_pose if params.hand_pose is None else self._all_pose(params)
            st = kin.shape_terms(coeffs)
            WR, Wt = kin.posed_frames(st, roma.rotvec_to_rotmat(pose))
            cb = self.coco_basis
            Q, S = kin.reduce_points(st, cb.rest_points(coeffs), cb.s, cb.bones.expand(cb.s.shape[0], -1))
            coco = kin.apply(WR, Wt, Q, S)
            # the contact vertices are 240 of the 251 skinned here: skinned only when asked for
            skin = self._skin_subset(coeffs, st, WR, Wt, self.skin_ids if contact else self.tip_ids, kin)
            heads = self._scatter_heads(kin.heads(st, WR, Wt, self._head_bones(joint_set)), joint_set)
            verts = None
            if face:
                fv = self._skin_subset(coeffs, st, WR, Wt, self.face_ids, kin)
                face_pts = torch.einsum("ku,bud->bkd", self.face_weights, fv)
        nc = len(self.contact_ids) if contact or full_mesh else 0
        base = {n: coco[:, i] for i, n in enumerate(self._coco_labels)}
        for i, name in enumerate(self._tips):
            base[name] = skin[:, nc + i]
        kp = self._apply_recipes(joint_set, base, heads)
        R = roma.rotvec_to_rotmat(params.global_orient)  # [B, 3, 3]
        t = params.transl[:, None]
        place = lambda x: torch.einsum("bij,bnj->bni", R, x) + t  # noqa: E731
        return BodyOutput(keypoints=place(kp), joints=place(heads[:, self.skeleton_idx]),
                          contact=place(skin[:, :nc]) if contact else None,
                          vertices=None if verts is None else place(verts),
                          face=None if face_pts is None else place(face_pts))

    def _head_bones(self, joint_set: str) -> torch.Tensor:
        """The bones whose heads a forward pass reports: the skeleton's and the joint set's own."""
        if joint_set not in self._heads_needed:
            named = [self._labels.index(n[5:]) for _, recipe in joint_sets.get(joint_set) for n in recipe
                     if n.startswith("bone:")]
            named = torch.tensor(named, dtype=torch.long)
            self._heads_needed[joint_set] = torch.unique(torch.cat([self.skeleton_idx, named]))
        return self._heads_needed[joint_set]

    def _scatter_heads(self, heads: torch.Tensor, joint_set: str) -> torch.Tensor:
        """[B, 104, 3] with those bones' heads in place (zeros elsewhere: never read)."""
        full = heads.new_zeros(heads.shape[0], len(self._labels), 3)
        return full.index_copy(1, self._head_bones(joint_set), heads)

    def _skin_subset(self, coeffs, st, WR, Wt, ids, kin=None) -> torch.Tensor:
        """Linear blend skinning of the vertices ``ids`` only: [B, n, 3] (``kin``: the
        kinematics ``st``, ``WR`` and ``Wt`` came from; the body's without fingers by default)."""
        kin = self.kinematics if kin is None else kin
        m = self._model
        rest = m.template_vertices[ids] + torch.einsum("ca,and->cnd", coeffs, m.blendshapes[:, ids])
        bi = m.vertex_bone_indices[ids].long()  # [n, 9]
        bw = m.vertex_bone_weights[ids].to(rest.dtype)  # [n, 9]
        Q, S = kin.reduce_points(st, rest[:, :, None] * bw[..., None], bw, bi)
        return kin.apply(WR, Wt, Q, S)

    def _apply_recipes(self, joint_set: str, base: dict[str, torch.Tensor],
                       heads: torch.Tensor) -> torch.Tensor:
        rows = []
        for _, recipe in joint_sets.get(joint_set):
            acc = 0.0
            for name, w in recipe.items():
                if name.startswith("bone:"):
                    p = heads[:, self._labels.index(name[5:])]
                else:
                    p = base[name]
                acc = acc + w * p
            rows.append(acc)
        return torch.stack(rows, 1)

    # -- priors -----------------------------------------------------------------------------
    def shape_prior(self, shape: torch.Tensor) -> torch.Tensor:
        """L2 on the shape code (logits of the phenotypes about ``PRIOR_PHENOTYPES``)."""
        return (shape ** 2).sum(-1)

    # Joint limits alone leave monocular fitting its depth ambiguity: a limb bent towards or
    # away from the camera looks shorter, so the fit bends limbs out of the image plane and
    # brings the body closer, and the contact term turns the short depth into too large an S.
    # An L2 towards the rest pose of 0.1 (SMPL-X's prior here has the same) instead of 0.01
    # removes it. ``python benchmarks/pose_prior_depth.py`` (bench suite, partner height given,
    # data stage; median fitted/true depth, its range, camera-frame error not root-aligned):
    # clean detections 0.01: 0.987 (0.943-1.026), 111 mm; 0.1: 1.006 (0.952-1.021), 92 mm.
    # With ``--detector`` (the whole detector model; measured before the synthetic gait's knee
    # was corrected): 0.01: 0.976, 373 mm; 0.03: 0.985, 326 mm; 0.1: 0.997, 284 mm; 0.3:
    # 1.007, 291 mm.
    POSE_L2 = 0.1

    def pose_prior(self, body_pose: torch.Tensor) -> torch.Tensor:
        return limit_energy(body_pose, self.limits, rest_weight=self.POSE_L2)


def _anny_limits(heads: torch.Tensor, labels: list[str]) -> list[JointLimit]:
    """Anatomical ranges of the posed bones, in each joint's rest frame (radians).

    Each limit names a joint's rest segment direction ``d`` (towards its child) and the direction
    ``b`` its child moves on positive flexion; the rotation vector is split into flexion (about
    d x b), twist (about d) and side bending. Knees and elbows bend one way; the spine twists
    little.
    """
    H = {n: heads[labels.index(n)] for n in labels}
    up, fwd, back = torch.tensor([0, 0, 1.0]), torch.tensor([0, -1.0, 0]), torch.tensor([0, 1.0, 0])
    out: list[JointLimit] = []
    spec = {
        # bone: (child, bend direction, (flex lo, hi), twist max, side max)
        "spine05": ("spine03", fwd, (-0.3, 0.6), 0.25, 0.3),
        "spine03": ("spine01", fwd, (-0.3, 0.6), 0.25, 0.3),
        "spine01": ("neck01", fwd, (-0.3, 0.5), 0.25, 0.3),
        "neck01": ("head", fwd, (-0.6, 0.8), 0.9, 0.5),
        "head": (None, fwd, (-0.5, 0.6), 0.6, 0.4),
    }
    for s in "LR":
        spec |= {
            f"clavicle.{s}": (f"upperarm01.{s}", up, (-0.3, 0.5), 0.3, 0.4),
            f"upperarm01.{s}": (f"lowerarm01.{s}", fwd, (-1.5, 2.6), 1.5, 2.2),
            f"lowerarm01.{s}": (f"wrist.{s}", fwd, (0.0, 2.6), 1.2, 0.25),
            f"wrist.{s}": (f"finger3-1.{s}", fwd, (-1.2, 1.2), 1.0, 0.6),
            f"upperleg01.{s}": (f"lowerleg01.{s}", fwd, (-0.5, 2.2), 0.7, 0.9),
            f"lowerleg01.{s}": (f"foot.{s}", back, (0.0, 2.5), 0.3, 0.15),
            f"foot.{s}": (f"toe3-1.{s}", up, (-0.8, 0.7), 0.4, 0.4),
        }
    for bone in POSE_BONES:
        child, bend, flex, twist, side = spec[bone]
        d = (H[child] - H[bone]) if child else up
        d = d / d.norm()
        a = torch.linalg.cross(d, bend.to(d.dtype))
        a = a / a.norm()
        c = torch.linalg.cross(a, d)
        out.append(JointLimit(bone, torch.stack([a, d, c]), flex, (-twist, twist), (-side, side)))
    return out
