"""Contact vertices in the spirit of PROX's contact set: soles, buttocks and back of the thighs,
back, and palms.

Derived from the model's own skinning weights (which bone a vertex follows) and rest-pose
surface normals, so no annotation file is needed: a sole vertex follows a foot or toe bone and
faces down; a buttock vertex follows the pelvis or an upper leg, faces backwards and lies near
the hips; and so on. Each region is thinned to about ``per_region`` vertices spread over it.
"""

from __future__ import annotations

import numpy as np
import torch


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals [V, 3] of a triangle mesh."""
    n = np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]], vertices[faces[:, 2]] - vertices[faces[:, 0]])
    vn = np.zeros_like(vertices)
    for i in range(3):
        np.add.at(vn, faces[:, i], n)
    return vn / np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-12)


def farthest_points(points: np.ndarray, k: int, seed: int = 0) -> np.ndarray:
    """Indices of ``k`` points spread over ``points`` by farthest-point sampling (deterministic)."""
    if len(points) <= k:
        return np.arange(len(points))
    chosen = [int(np.argmin(points[:, 2]))] if seed == 0 else [seed % len(points)]
    d = np.linalg.norm(points - points[chosen[0]], axis=1)
    for _ in range(k - 1):
        i = int(np.argmax(d))
        chosen.append(i)
        d = np.minimum(d, np.linalg.norm(points - points[i], axis=1))
    return np.array(chosen)


# Regions split by side: a walking partner has one sole on the ground and the other in the air,
# and the contact term pulls only the nearest group in each frame (see fitting.terms.Contact).
SIDED = ("soles", "palms")
# The region of each automatic contact group id (the regions' order below, sided ones split in two).
REGIONS = ("soles", "soles", "buttocks_thighs", "back", "palms", "palms")


def region_mask(groups: np.ndarray, name: str) -> np.ndarray:
    """Mask over contact vertices (their automatic group ids) of one region of :data:`REGIONS`."""
    return np.isin(groups, [i for i, r in enumerate(REGIONS) if r == name])


def _thin_and_group(v: np.ndarray, regions: dict[str, np.ndarray], per_region: int,
                    lateral: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Thin each region to ``per_region`` spread vertices; label groups (sided regions split by
    the sign of ``lateral``, the body's left-right rest coordinate)."""
    ids, groups = [], []
    for name, mask in regions.items():
        idx = np.nonzero(mask)[0]
        idx = idx[farthest_points(v[idx], per_region)]
        base = int(groups[-1].max()) + 1 if groups else 0
        g = np.full(len(idx), base)
        if name in SIDED:
            g[lateral[idx] > 0] = base + 1
        ids.append(idx)
        groups.append(g)
    return np.concatenate(ids), np.concatenate(groups)


def anny_contact_vertices(body, per_region: int = 60) -> tuple[np.ndarray, np.ndarray]:
    """Contact vertex ids of an :class:`~egomocap.body.anny_body.AnnyBody` (anny axes: +Z up,
    -Y forward, +X the body's left) and their contact group ids (left sole, right sole,
    buttocks and thighs, back, left palm, right palm)."""
    v = body.rest_vertices.detach().cpu().double().numpy()
    f = body.faces.cpu().numpy()
    n = vertex_normals(v, f)
    labels = body._labels
    dom = body.dense_vbw.argmax(1).cpu().numpy()
    dom_name = np.array([labels[i] for i in dom])
    is_ = lambda *prefixes: np.array([any(s.startswith(p) for p in prefixes) for s in dom_name])  # noqa: E731
    zmin = v[:, 2].min()
    hip_z = float(body._rest_bone_heads[labels.index("upperleg01.L"), 2])
    regions = {
        "soles": is_("foot", "toe") & (n[:, 2] < -0.7) & (v[:, 2] < zmin + 0.04),
        "buttocks_thighs": is_("pelvis", "root", "upperleg") & (n[:, 1] > 0.6) & (v[:, 2] < hip_z + 0.05)
        & (v[:, 2] > hip_z - 0.35),
        "back": is_("spine") & (n[:, 1] > 0.7),
        "palms": is_("wrist", "finger", "metacarpal") & (n[:, 2] < -0.5),
    }
    return _thin_and_group(v, regions, per_region, lateral=v[:, 0])


def contact_regions(body, ids: torch.Tensor | np.ndarray) -> dict[str, np.ndarray]:
    """Split contact ids into regions by dominant bone (for tests and visualisation)."""
    ids = np.asarray(ids)
    dom = body.dense_vbw.argmax(1).cpu().numpy()[ids]
    names = np.array([body._labels[i] for i in dom])
    return {
        "soles": ids[np.char.startswith(names, "foot") | np.char.startswith(names, "toe")],
        "back": ids[np.char.startswith(names, "spine")],
    }


def smplx_contact_vertices(body, per_region: int = 60) -> tuple[np.ndarray, np.ndarray]:
    """Contact vertex ids and group ids of a :class:`~egomocap.body.smplx_body.SmplxBody` (+Y up,
    +Z forward, +X the body's left).

    The same rules as for anny, on SMPL-X's skinning weights and its joint names.
    """
    v = body.rest_vertices.detach().cpu().double().numpy()
    f = body.faces.cpu().numpy()
    n = vertex_normals(v, f)
    names = np.array(body.joint_names)[body.lbs_weights.argmax(1).cpu().numpy()]
    is_ = lambda *prefixes: np.array([any(s.startswith(p) for p in prefixes) for s in names])  # noqa: E731
    ymin = v[:, 1].min()
    joints = {n_: i for i, n_ in enumerate(body.joint_names)}
    J = (body.model.J_regressor @ body.model.v_template).detach().cpu().double().numpy()
    hip_y = float(J[joints["left_hip"], 1])
    regions = {
        "soles": is_("left_foot", "right_foot", "left_ankle", "right_ankle") & (n[:, 1] < -0.7) & (v[:, 1] < ymin + 0.04),
        "buttocks_thighs": is_("pelvis", "left_hip", "right_hip") & (n[:, 2] < -0.6) & (v[:, 1] < hip_y + 0.05)
        & (v[:, 1] > hip_y - 0.35),
        "back": is_("spine") & (n[:, 2] < -0.7),
        "palms": is_("left_wrist", "right_wrist", "left_index", "right_index", "left_middle", "right_middle",
                     "left_ring", "right_ring", "left_pinky", "right_pinky", "left_thumb", "right_thumb") & (n[:, 1] < -0.5),
    }
    return _thin_and_group(v, regions, per_region, lateral=v[:, 0])
