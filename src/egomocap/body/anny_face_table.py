"""Where MediaPipe's face-mesh landmarks lie on anny's surface: built by looking at anny.

anny ships no facial landmarks, and MediaPipe's canonical face model is not in the 0.10.21 wheel.
So the correspondence is measured the way it will be used: anny's rest head is rendered from 15
views (yaw -20..20 deg, pitch -10..10 deg, 0.5 m, a skin colour, the package's own renderer),
MediaPipe Face Mesh finds the 468 landmarks in each render, each landmark's pixel is cast as a
ray onto the mesh (Open3D's ray casting), the hits are combined per landmark (median over the
views), and the result is snapped to anny's surface as a triangle and barycentric coordinates.
The table ships as ``body/data/anny_face_landmarks.npz``; ``python -m egomocap.body.anny_face_table``
rebuilds it (``tests/test_face_landmarks.py`` rebuilds it and compares, slow). Needs EGL.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

TABLE = Path(__file__).with_name("data") / "anny_face_landmarks.npz"
YAWS_DEG = (-20, -10, 0, 10, 20)
PITCHES_DEG = (-10, 0, 10)
DISTANCE_M = 0.5
SIZE_PX, FOCAL_PX = 512, 1400.0
SKIN = (0.85, 0.68, 0.58, 1.0)


def _view(centre: np.ndarray, yaw: float, pitch: float) -> tuple[np.ndarray, np.ndarray]:
    """cam_from_world rotation [3, 3] and the camera centre for a camera in front of anny's face
    (anny looks along -Y, +Z up), turned by yaw about +Z and pitch about +X around ``centre``."""
    base = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])  # x right, y down, z along +Y (into the face)
    cy, sy, cp, sp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    Rx = np.array([[1, 0, 0], [0, cp, -sp], [0, sp, cp]])
    world_from_cam = Rz @ Rx @ base.T
    eye = centre + world_from_cam @ np.array([0, 0, -DISTANCE_M])
    return world_from_cam.T, eye


def build(vertices: np.ndarray, faces: np.ndarray, centre: np.ndarray) -> dict[str, np.ndarray]:
    """The table for a mesh (rest vertices [V, 3], triangles [F, 3]) whose face looks along -Y,
    ``centre`` a point inside the head between the eyes: ``triangles`` [468], ``barycentric``
    [468, 3], ``views`` [468] (renders that saw each landmark) and ``spread_m`` [468] (median
    distance of the views' hits from their median)."""
    import mediapipe as mp
    import open3d as o3d

    from ..viz.render import Mesh, Renderer

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(vertices.astype(np.float32)), o3d.core.Tensor(faces.astype(np.uint32)))
    K = np.array([[FOCAL_PX, 0, SIZE_PX / 2], [0, FOCAL_PX, SIZE_PX / 2], [0, 0, 1]])
    hits: list[list[np.ndarray]] = [[] for _ in range(468)]
    renderer = Renderer(SIZE_PX, SIZE_PX)
    try:
        with mp.solutions.face_mesh.FaceMesh(static_image_mode=True, max_num_faces=1) as mesh:
            for yaw in YAWS_DEG:
                for pitch in PITCHES_DEG:
                    R, eye = _view(centre, np.radians(yaw), np.radians(pitch))
                    img = renderer.draw([Mesh((vertices - eye) @ R.T, faces, SKIN)], K, background=(0.3, 0.3, 0.3, 1))
                    res = mesh.process(np.ascontiguousarray(img[..., :3]))
                    if not res.multi_face_landmarks:
                        continue
                    uv = np.array([[p.x * SIZE_PX, p.y * SIZE_PX] for p in res.multi_face_landmarks[0].landmark[:468]])
                    rays_cam = np.c_[(uv - K[:2, 2]) / FOCAL_PX, np.ones(len(uv))]
                    d = rays_cam @ R  # world directions (R is cam_from_world)
                    rays = np.c_[np.tile(eye, (len(d), 1)), d / np.linalg.norm(d, axis=1, keepdims=True)]
                    t = scene.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))["t_hit"].numpy()
                    for k in np.nonzero(np.isfinite(t))[0]:
                        hits[k].append(rays[k, :3] + t[k] * rays[k, 3:])
    finally:
        renderer.release()
    if any(not h for h in hits):
        raise RuntimeError(f"face mesh missed {sum(not h for h in hits)} landmarks in every view")
    med = np.array([np.median(h, axis=0) for h in hits])
    spread = np.array([np.median(np.linalg.norm(np.asarray(h) - m, axis=1)) for h, m in zip(hits, med)])
    closest = scene.compute_closest_points(o3d.core.Tensor(med.astype(np.float32)))
    tri = closest["primitive_ids"].numpy().astype(np.int64)
    u, v = closest["primitive_uvs"].numpy().T.astype(np.float64)
    bary = np.c_[1 - u - v, u, v]
    return {"triangles": tri, "barycentric": bary, "views": np.array([len(h) for h in hits]), "spread_m": spread}


def build_for_anny() -> dict[str, np.ndarray]:
    from .anny_body import AnnyBody

    body = AnnyBody(dtype=__import__("torch").float64)
    labels = body._labels
    eyes = (body._rest_bone_heads[labels.index("eye.L")] + body._rest_bone_heads[labels.index("eye.R")]).numpy() / 2
    centre = eyes + np.array([0.0, 0.05, 0.0])  # 5 cm behind the eyes: the orbit turns about the head
    return build(body.rest_vertices.numpy().astype(np.float64), body.faces.numpy(), centre)


if __name__ == "__main__":
    table = build_for_anny()
    TABLE.parent.mkdir(parents=True, exist_ok=True)
    np.savez(TABLE, triangles=table["triangles"], barycentric=table["barycentric"].astype(np.float32),
             views=table["views"], spread_m=table["spread_m"].astype(np.float32))
    print(f"{TABLE}: 468 landmarks, seen in {table['views'].min()}-{table['views'].max()} of "
          f"{len(YAWS_DEG) * len(PITCHES_DEG)} views, spread median {1000 * np.median(table['spread_m']):.1f} mm "
          f"(90th percentile {1000 * np.percentile(table['spread_m'], 90):.1f} mm)")
