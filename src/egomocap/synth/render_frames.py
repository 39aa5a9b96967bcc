"""Rendered RGB frames of a synthetic sequence: the textured scene and the skinned, lit body.

The scene (ground, walls, crates; :mod:`.textured_scene`) is ray-cast with its depth; the body
is rasterised with moderngl (:mod:`egomocap.viz.render`) with its depth; each pixel shows the
nearer. Cameras and body come from the sequence's metric truth, so SfM and detection on these
frames can be scored against ``gt.npz``.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from .textured_scene import Plane, box_planes, noise_texture, render

SKIN = (0.86, 0.68, 0.56, 1.0)
CLOTHES = (0.2, 0.3, 0.55, 1.0)


def scene_for(gt: dict, seed: int = 0) -> list[Plane]:
    """Ground around the action, four walls 7 m out, and crates kept clear of both people's paths."""
    rng = np.random.default_rng(seed)
    paths = np.concatenate([gt["world_from_cam"][:, :2, 3], gt["joints_world"][:, 0, :2]])
    c = paths.mean(0)
    planes = [Plane(np.array([c[0] - 15, c[1] - 15, 0.0]), np.array([30.0, 0, 0]), np.array([0, 30.0, 0]),
                    noise_texture(2048, seed))]
    # each wall its own texture: with one for all four, a head that turned from one wall to the
    # next matched the same pattern there and SfM registered those frames 62 deg off
    # (benchmarks/camera_motion.py, walk_stop_look, docs/decisions.md)
    for k, (o, u) in enumerate((((-7, -7), (14, 0)), ((-7, 7), (14, 0)), ((-7, -7), (0, 14)), ((7, -7), (0, 14)))):
        planes.append(Plane(np.array([c[0] + o[0], c[1] + o[1], 0.0]), np.array([u[0], u[1], 0.0]),
                            np.array([0, 0, 3.0]), noise_texture(1024, seed + 10 + k)))
    crate = noise_texture(256, seed + 2)
    placed = 0
    while placed < 12:
        p = c + rng.uniform(-6, 6, 2)
        if np.linalg.norm(paths - p, axis=1).min() > 1.5:
            planes += box_planes(p, rng.uniform(0.4, 1.0, 3), crate)
            placed += 1
    return planes


def render_sequence(gt: dict, faces: np.ndarray, image_size, out_dir: Path, seed: int = 0) -> list[Path]:
    """One PNG per frame into ``out_dir``; returns their paths."""
    from ..viz.render import Mesh, Renderer

    out_dir.mkdir(parents=True, exist_ok=True)
    planes = scene_for(gt, seed)
    W, H = image_size
    K = gt["K"]
    r = Renderer(W, H)
    paths = []
    # two-tone body: below the shoulders "clothes", above "skin" (detectors like contrast)
    V = gt["vertices_world"]
    try:
        for t in range(len(V)):
            w2c = gt["world_from_cam"][t]
            bg, bg_depth = render(planes, w2c, K, (W, H), return_depth=True)
            c2w = np.linalg.inv(w2c)
            v_cam = V[t] @ c2w[:3, :3].T + c2w[:3, 3]
            head = V[t][:, 2] > np.percentile(V[t][:, 2], 82)
            meshes = [Mesh(v_cam, faces[~head[faces].all(1)], CLOTHES), Mesh(v_cam, faces[head[faces].all(1)], SKIN)]
            rgba, z = r.draw(meshes, K, depth=True)
            front = (rgba[..., 3] > 0) & (z < bg_depth)
            img = bg.copy()
            img[front] = rgba[front][:, 2::-1]
            p = out_dir / f"{t:06d}.png"
            cv2.imwrite(str(p), img)
            paths.append(p)
    finally:
        r.release()
    return paths
