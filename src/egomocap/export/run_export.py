"""``egomocap export RUN``: the fitted motion for other tools, in the metric world.

Writes into ``RUN/export/``:

* ``motion.glb``: an animated glTF 2.0 binary of the body over the scene. glTF has no vertex
  animation short of morph targets, so each frame is its own mesh node and a STEP scale
  animation shows exactly one of them at a time (opens in Blender and browser viewers).
* ``scene.ply``: the scene mesh in metres (SfM world divided by S).
* ``params.npz``: per-frame body parameters, world joints and keypoints, camera poses (metric),
  S, fps and frame indices; for SMPL-X also ``amass.npz`` with AMASS-style keys
  (:func:`amass_params`).
* ``motion.bvh``: the skeleton's motion at the video's frame rate (:mod:`.bvh`).
* with people fitted besides the partner (``--people``): each one in ``motion.glb`` beside the
  partner, and ``motion_<id>.bvh`` and ``params_<id>.npz`` per track id.
* ``obj/NNNNNN.obj`` per frame with ``--obj``.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from ..atomic import atomic_path, write_npz
from ..rigid import transform
from ..types import BodySequence


def metric_body_vertices(run: Path, bodies: BodySequence) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World vertices [T, V, 3] in metres, faces, and metric world_from_cam [T, 4, 4]."""
    from ..viz.run_render import body_vertices

    verts_cam, faces = body_vertices(bodies)
    from ..workspace import Workspace

    w2c = bodies.world_from_cam if bodies.world_from_cam is not None else Workspace(run).cameras().world_from_cam
    return bodies.cam_to_metric_world(verts_cam, w2c), faces, bodies.metric_world_from_cam(w2c)


def write_glb(path: Path, frames_vertices: np.ndarray, faces: np.ndarray, fps: float,
              scene: tuple[np.ndarray, np.ndarray] | None = None, others: list[np.ndarray] = (),
              others_shown: list[np.ndarray] | None = None) -> None:
    """Animated GLB: one mesh node per frame, shown one at a time by STEP scale keys; ``others``:
    the world vertices [T, V, 3] of the people fitted besides the partner, one primitive each
    in the meshes of the frames they are shown in (``others_shown`` [T] each; default all), in
    their own colours."""
    T = len(frames_vertices)
    blob = bytearray()
    views, accessors, meshes, nodes = [], [], [], []

    def add(data: np.ndarray, target: int | None, comp: int, typ: str, minmax: bool = False) -> int:
        while len(blob) % 4:
            blob.append(0)
        raw = np.ascontiguousarray(data).tobytes()
        view = {"buffer": 0, "byteOffset": len(blob), "byteLength": len(raw)}
        if target is not None:
            view["target"] = target
        views.append(view)
        blob.extend(raw)
        acc = {"bufferView": len(views) - 1, "componentType": comp, "count": int(len(data)), "type": typ}
        if minmax:
            acc["min"] = data.min(0).tolist()
            acc["max"] = data.max(0).tolist()
        accessors.append(acc)
        return len(accessors) - 1

    FLOAT, UINT = 5126, 5125
    ARRAY, ELEMENT = 34962, 34963
    body_idx = add(faces.astype(np.uint32).reshape(-1), ELEMENT, UINT, "SCALAR")
    from ..viz.run_render import person_colour

    material = [{"pbrMetallicRoughness": {"baseColorFactor": [0.62, 0.6, 0.55, 1.0], "metallicFactor": 0.0,
                                          "roughnessFactor": 1.0}}]  # the scene's; then one per person
    material += [{"pbrMetallicRoughness": {"baseColorFactor": list(person_colour(k)), "metallicFactor": 0.0,
                                           "roughnessFactor": 0.8}} for k in range(1 + len(others))]
    for t in range(T):
        prims = []
        shown = [None, *(others_shown if others_shown is not None else [None] * len(others))]
        for k, (v, m) in enumerate(zip([frames_vertices, *others], shown)):
            if m is not None and not m[t]:
                continue
            pos = add(v[t].astype(np.float32), ARRAY, FLOAT, "VEC3", minmax=True)
            prims.append({"attributes": {"POSITION": pos}, "indices": body_idx, "material": 1 + k})
        meshes.append({"name": f"body_{t:06d}", "primitives": prims})
        nodes.append({"name": f"frame_{t:06d}", "mesh": t, "scale": [1.0, 1.0, 1.0] if t == 0 else [0.0, 0.0, 0.0]})
    if scene is not None:
        sv, sf = scene
        pos = add(sv.astype(np.float32), ARRAY, FLOAT, "VEC3", minmax=True)
        idx = add(sf.astype(np.uint32).reshape(-1), ELEMENT, UINT, "SCALAR")
        meshes.append({"name": "scene", "primitives": [{"attributes": {"POSITION": pos}, "indices": idx, "material": 0}]})
        nodes.append({"name": "scene", "mesh": len(meshes) - 1})
    times = add((np.arange(T, dtype=np.float32) / fps).reshape(-1), None, FLOAT, "SCALAR")
    accessors[times]["min"], accessors[times]["max"] = [0.0], [float((T - 1) / fps)]
    samplers, channels = [], []
    for t in range(T):
        keys = np.zeros((T, 3), np.float32)
        keys[t] = 1.0
        out = add(keys, None, FLOAT, "VEC3")
        samplers.append({"input": times, "output": out, "interpolation": "STEP"})
        channels.append({"sampler": t, "target": {"node": t, "path": "scale"}})
    # the world is +Z up; glTF is +Y up: one root node turns it
    root = {"name": "world_z_up", "rotation": [-0.7071067811865476, 0.0, 0.0, 0.7071067811865476],
            "children": list(range(len(nodes)))}
    nodes.append(root)
    gltf = {"asset": {"version": "2.0", "generator": "egomocap"}, "scene": 0,
            "scenes": [{"nodes": [len(nodes) - 1]}], "nodes": nodes, "meshes": meshes,
            "materials": material, "accessors": accessors, "bufferViews": views,
            "buffers": [{"byteLength": len(blob)}],
            "animations": [{"name": "motion", "samplers": samplers, "channels": channels}] if T > 1 else []}
    js = json.dumps(gltf, separators=(",", ":")).encode()
    js += b" " * ((4 - len(js) % 4) % 4)
    while len(blob) % 4:
        blob.append(0)
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        f.write(struct.pack("<III", 0x46546C67, 2, 12 + 8 + len(js) + 8 + len(blob)))
        f.write(struct.pack("<II", len(js), 0x4E4F534A) + js)
        f.write(struct.pack("<II", len(blob), 0x004E4942) + bytes(blob))


def amass_params(bodies: BodySequence, metric_world_from_cam: np.ndarray, fps: float) -> dict[str, np.ndarray]:
    """SMPL-X parameters in the metric world with the keys AMASS-style tools read.

    ``poses`` [T, 165] (root, 21 body joints, jaw, eyes, 2 x 15 hand joints; the jaw and the
    hands as fitted, zero where they were not, the eyes at zero), ``root_orient``, ``pose_body``,
    ``pose_jaw``, ``pose_hand``, ``expression`` (zero where the face was not fitted), ``trans``,
    ``betas``, ``mocap_framerate``, ``gender``. The fit's parameters are camera-frame; SMPL-X rotates about the rest pelvis J0,
    so the world translation is ``R_wc (transl + J0) + t_wc - J0`` for the orientation
    ``R_wc R_body``.
    """
    import torch

    from ..body.smplx_body import SmplxBody

    body = SmplxBody(None)
    p = bodies.params
    betas = np.asarray(p["shape"])[0]
    with torch.no_grad():
        b = torch.as_tensor(betas[None], dtype=torch.float32)
        v = body.model.v_template + torch.einsum("bl,mkl->bmk", b, body.model.shapedirs[..., :b.shape[1]])
        J0 = (body.model.J_regressor[0] @ v[0]).double().numpy()
    R_wc, t_wc = metric_world_from_cam[:, :3, :3], metric_world_from_cam[:, :3, 3]
    R_b = Rotation.from_rotvec(np.asarray(p["global_orient"], float)).as_matrix()
    root = Rotation.from_matrix(R_wc @ R_b).as_rotvec()
    trans = np.einsum("tij,tj->ti", R_wc, np.asarray(p["transl"], float) + J0) + t_wc - J0
    T = len(root)
    body_pose = np.asarray(p["body_pose"], float).reshape(T, -1)
    hands = np.asarray(p["hand_pose"], float).reshape(T, -1) if "hand_pose" in p else np.zeros((T, 90))
    face = np.asarray(p["face"], float) if "face" in p else np.zeros((T, body.num_face_params))
    jaw, eyes = face[:, :3], np.zeros((T, 6))
    poses = np.concatenate([root, body_pose, jaw, eyes, hands], 1)
    return {"poses": poses, "root_orient": root, "pose_body": body_pose, "pose_jaw": jaw, "pose_hand": hands,
            "expression": face[:, 3:], "trans": trans, "betas": betas,
            "mocap_framerate": np.array(fps), "gender": np.array("neutral"), "surface_model_type": np.array("smplx")}


def write_skeleton_bvh(path: Path, bodies: BodySequence, metric_world_from_cam: np.ndarray, fps: float) -> None:
    """BVH of the fitted skeleton: rest bones from the fitted shape, motion in the metric world."""
    import torch

    from ..body.base import BodyParams
    from ..fitting.stage import body_named
    from .bvh import write_bvh

    body = body_named(bodies.model)
    shape = torch.as_tensor(np.asarray(bodies.params["shape"])[:1], dtype=torch.float32)
    rest_params = body.zero_params(1)
    # standing in our world (+Z up): anny's body axes already are; others map through axes_to_anny
    A = np.asarray(getattr(body, "axes_to_anny", np.eye(3)))
    rest_params.global_orient[0] = torch.as_tensor(Rotation.from_matrix(A).as_rotvec(), dtype=torch.float32)
    with torch.no_grad():
        rest = body(BodyParams(rest_params.global_orient, rest_params.transl, rest_params.body_pose, shape),
                    "coco17").joints[0].double().numpy()
    posed = transform(metric_world_from_cam, bodies.joints_cam)
    write_bvh(path, list(body.joint_names), body.skeleton_parents, rest, posed, fps)


def person_params(bodies: BodySequence, metric: np.ndarray, fps: float) -> dict[str, np.ndarray]:
    """``params.npz``'s arrays of one person: parameters, world joints and keypoints, metric cameras."""
    return {**{f"param_{k}": np.asarray(v) for k, v in bodies.params.items()},
            "joints_world": bodies.joints_world, "keypoints_world": bodies.keypoints_world,
            "joint_set": np.array(bodies.joint_set), "world_from_cam": metric, "scale": np.array(bodies.scale),
            "fps": np.array(fps), "frame_indices": bodies.frame_indices, "model": np.array(bodies.model)}


def export_run(run: Path, obj: bool = False) -> dict[str, Any]:
    import trimesh

    run = Path(run)
    from ..workspace import Workspace

    ws = Workspace(run)
    bodies, frames, scene = ws.bodies(), ws.frames(), ws.scene()
    fps = float(frames.fps) if frames is not None and np.isfinite(frames.fps) else 10.0  # unknown: 10
    out = ws.export_dir
    out.mkdir(exist_ok=True)
    verts, faces, metric = metric_body_vertices(run, bodies)
    from ..viz.run_render import shown_frames

    people = ws.people_bodies()  # besides the partner (--people): in the GLB, and a BVH and params each
    for old in [*out.glob("motion_[0-9]*.bvh"), *out.glob("params_[0-9]*.npz")]:  # an earlier fit's
        old.unlink()
    others = []
    for tid, b in people.items():
        v, _, m = metric_body_vertices(run, b)
        others.append(v)
        write_npz(out / f"params_{tid}.npz", **person_params(b, m, fps))
        write_skeleton_bvh(out / f"motion_{tid}.bvh", b, m, fps)
    scene_m = (bodies.to_metric(scene.vertices), scene.faces) if scene is not None and len(scene.faces) else None
    write_glb(out / "motion.glb", verts, faces, fps, scene_m, others, [shown_frames(b) for b in people.values()])
    if scene_m is not None:
        with atomic_path(out / "scene.ply") as tmp:
            trimesh.Trimesh(*scene_m, process=False).export(tmp)
    write_npz(out / "params.npz", **person_params(bodies, metric, fps))
    write_skeleton_bvh(out / "motion.bvh", bodies, metric, fps)
    if bodies.model == "smplx":
        write_npz(out / "amass.npz", **amass_params(bodies, metric, fps))
    if obj:
        (out / "obj").mkdir(exist_ok=True)
        for t in range(len(bodies)):
            with atomic_path(out / "obj" / f"{int(bodies.frame_indices[t]):06d}.obj") as tmp:
                trimesh.Trimesh(verts[t], faces, process=False).export(tmp)
    return {"frames": len(bodies), "files": sorted(p.name for p in out.iterdir())}
