"""Rendered RGB frames of a synthetic sequence: the textured scene and the dressed bodies, lit
by a sun, with their shadows on the ground.

The scene (ground, walls, crates; :mod:`.textured_scene`, textured with noise or photographs:
:mod:`.photo_textures`) is ray-cast with its depth; the people's shadows darken the ground
(:mod:`.shadows`); the bodies, dressed (:mod:`.outfit`), are rasterised with moderngl
(:mod:`egomocap.viz.render`) with their depth; each pixel shows the nearer. Cameras and body
come from the sequence's metric truth, so SfM and detection on these frames can be scored
against ``gt.npz``.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from .camera_effects import (CameraEffects, canvas_margin, distortion_maps, log_gains, rolling_shutter_maps,
                             rotation_blur, sensor)
from .furniture import Box
from .outfit import Outfit, body_parts, face_parts, outfit
from .photo_textures import scene_texture
from .shadows import SHADE, on_ground, shadow_mask, sun_towards
from .textured_scene import Plane, box_planes, render

SKIN = (0.86, 0.68, 0.56, 1.0)
CLOTHES = (0.2, 0.3, 0.55, 1.0)  # the partner's top


def scene_for(gt: dict, seed: int = 0, photos: str | None = None) -> list[Plane]:
    """Ground around the action, four walls 7 m out, the partner's furniture (``gt``'s
    ``furniture_boxes``, if any), and crates kept clear of everyone's paths and the furniture;
    textured with mosaics of the photographs in the folder ``photos`` (``photo_textures.py``),
    or with dead-leaves noise where None."""
    rng = np.random.default_rng(seed)
    paths = np.concatenate([gt["world_from_cam"][:, :2, 3], gt["joints_world"][:, 0, :2]])
    c = paths.mean(0)
    if "distractor_joints_world" in gt and len(gt["distractor_joints_world"]):  # the crowd's too (not the centre)
        paths = np.concatenate([paths, gt["distractor_joints_world"][:, :, 0, :2].reshape(-1, 2)])
    planes = [Plane(np.array([c[0] - 15, c[1] - 15, 0.0]), np.array([30.0, 0, 0]), np.array([0, 30.0, 0]),
                    scene_texture(2048, seed, photos, (30.0, 30.0)))]
    # each wall its own texture: with one for all four, a head that turned from one wall to the
    # next matched the same pattern there and SfM registered those frames 62 deg off
    # (benchmarks/camera_motion.py, walk_stop_look, docs/decisions.md)
    for k, (o, u) in enumerate((((-7, -7), (14, 0)), ((-7, 7), (14, 0)), ((-7, -7), (0, 14)), ((7, -7), (0, 14)))):
        wall = scene_texture(1024, seed + 10 + k, photos, (14.0, 3.0), upright=True)
        planes.append(Plane(np.array([c[0] + o[0], c[1] + o[1], 0.0]), np.array([u[0], u[1], 0.0]),
                            np.array([0, 0, 3.0]), wall))
    boxes = [Box.from_array(a) for a in gt.get("furniture_boxes", np.zeros((0, 6)))]
    for k, b in enumerate(boxes):  # the furniture the partner uses (furniture.py), each its own texture
        tex = scene_texture(512, seed + 20 + k, photos, (max(b.sx, b.sy), b.sz), upright=True)
        planes += box_planes((b.cx, b.cy), (b.sx, b.sy, b.sz), tex)
    clear = np.concatenate([paths] + [np.array([[b.cx + x * b.sx / 2, b.cy + y * b.sy / 2] for x in (-1, 0, 1)
                                                for y in (-1, 0, 1)]) for b in boxes])
    crate = scene_texture(256, seed + 2, photos, (0.7, 0.7), upright=True)
    placed = 0
    while placed < 12:
        p = c + rng.uniform(-6, 6, 2)
        if np.linalg.norm(clear - p, axis=1).min() > 1.5:
            planes += box_planes(p, rng.uniform(0.4, 1.0, 3), crate)
            placed += 1
    return planes


def body_meshes(v_world: np.ndarray, faces: np.ndarray, c2w: np.ndarray, outfit: Outfit, part_of_face: np.ndarray
                ) -> list:
    """A dressed body in the camera frame: one mesh per part of the outfit (``outfit.py``)."""
    from ..viz.render import Mesh

    v_cam = v_world @ c2w[:3, :3].T + c2w[:3, 3]
    return [Mesh(v_cam, faces[part_of_face == k], colour) for k, colour in enumerate(outfit.colours)
            if (part_of_face == k).any()]


def render_sequence(gt: dict, body, image_size, out_dir: Path, seed: int = 0,
                    crowd: list = (), crowd_vertices: list = (), people: Path | None = None,
                    effects: CameraEffects | None = None, fps: float = 10.0, photos: str | None = None
                    ) -> list[Path]:
    """One PNG per frame into ``out_dir``; returns their paths.

    ``body``: the body model whose vertices ``gt`` and ``crowd_vertices`` hold (its faces, and the
    skinning that dresses each person: ``outfit.py``).
    ``crowd``/``crowd_vertices``: other people (``crowd.py``), each in their own outfit round
    their own top and skin colours.
    ``people``: where to write each person's silhouette per frame (``people.npz``; row 0 the
    partner, then the crowd): ``silhouette_px`` (pixels of the body in the image, whatever is in
    front), ``visible_px`` (those nothing is in front of) and their boxes ``silhouette_box`` and
    ``visible_box`` (x0, y0, x1, y1; NaN where none), in the frame as written (with ``effects``'
    lens distortion where given).
    ``effects``: a headset camera's motion blur, lens, exposure, noise and JPEG
    (:mod:`.camera_effects`; ``fps`` times the blur); None: the pinhole image as rendered.
    ``photos``: a folder of photographs that texture the scene (``scene_for``).
    """
    from ..viz.render import Mesh, Renderer

    out_dir.mkdir(parents=True, exist_ok=True)
    planes = scene_for(gt, seed, photos)
    W, H = image_size
    K = gt["K"]
    if effects is not None:  # rendered on a wider pinhole canvas, then through the lens onto the frame
        margin = canvas_margin(K, image_size, effects.k1)
        lens = distortion_maps(K, image_size, effects.k1, margin)
        gains = log_gains(len(gt["world_from_cam"]), effects, np.random.default_rng([seed, 8]))
        K = K.copy()
        K[0, 2] += margin[0]
        K[1, 2] += margin[1]
        W, H = W + 2 * margin[0], H + 2 * margin[1]
    r = Renderer(W, H)
    sun = sun_towards(np.random.default_rng([seed, 43]))
    paths = []
    faces = body.faces.numpy()
    looks = [(CLOTHES, SKIN)] + [(d.clothes, d.skin) for d in crowd]
    outfits = [outfit(top, skin, [seed, 41, k]) for k, (top, skin) in enumerate(looks)]
    bodies = [(V, o, face_parts(faces, body_parts(body, o)))
              for V, o in zip([gt["vertices_world"], *crowd_vertices], outfits)]
    T, n = len(gt["vertices_world"]), len(bodies)
    sil_px, vis_px = np.zeros((n, T), int), np.zeros((n, T), int)
    sil_box, vis_box = np.full((n, T, 4), np.nan), np.full((n, T, 4), np.nan)
    try:
        for t in range(T):
            w2c = gt["world_from_cam"][t]
            bg, zbuf = render(planes, w2c, K, (W, H), return_depth=True)
            c2w = np.linalg.inv(w2c)
            light = w2c[:3, :3].T @ sun  # towards the sun, camera frame
            shadows = [Mesh(on_ground(V[t], sun) @ c2w[:3, :3].T + c2w[:3, 3], faces) for V, _, _ in bodies]
            _, shadow_z = r.draw(shadows, K, depth=True)
            img = bg.copy()
            shade = shadow_mask(shadow_z, zbuf)
            img[shade] = (img[shade] * SHADE).astype(np.uint8)
            # the people at the shutter's close, and with effects also earlier while it was open
            backs = [0.0] if effects is None or t == 0 else \
                people_blur_steps(bodies, t, c2w, K, min(1.0, effects.exposure_s * fps), effects.blur_samples_per_px)
            drawn = [_draw_people(r, bodies, t, s, faces, c2w, K, light, img, zbuf) for s in backs]
            _, label, masks = drawn[0]  # the truth's moment: who is where
            img = drawn[0][0] if len(drawn) == 1 else \
                np.clip(np.mean([d[0] for d in drawn], axis=0) + 0.5, 0, 255).astype(np.uint8)
            if effects is not None:
                img, label, masks = _through_camera(img, label, masks, gt["world_from_cam"], t, K, lens, gains[t],
                                                    effects, fps, np.random.default_rng([seed, 7, t]))
            for k, drawn in enumerate(masks):
                sil_px[k, t], sil_box[k, t] = _box(drawn)
                vis_px[k, t], vis_box[k, t] = _box(label == k)
            p = out_dir / f"{t:06d}.png"
            cv2.imwrite(str(p), img)
            paths.append(p)
    finally:
        r.release()
    if people is not None:
        from ..atomic import write_npz

        write_npz(people, silhouette_px=sil_px, visible_px=vis_px, silhouette_box=sil_box, visible_box=vis_box)
    return paths


def people_blur_steps(bodies, t: int, c2w: np.ndarray, K: np.ndarray, fraction: float, samples_per_px: float
                      ) -> list[float]:
    """The moments (of the way back from this frame towards the previous one, 0 first) at which
    the people are drawn while the shutter is open: enough that their fastest vertex moves at
    most ``1 / samples_per_px`` px between two (at most 8; one where nobody moves)."""
    span = 0.0
    for V, _, _ in bodies:
        a, b = (v @ c2w[:3, :3].T + c2w[:3, 3] for v in (V[t], V[t - 1]))
        ok = (a[:, 2] > 0.1) & (b[:, 2] > 0.1)
        if ok.any():
            pa, pb = (K[0, 0] * p[ok, :2] / p[ok, 2:] for p in (a, b))
            span = max(span, float(np.linalg.norm(pa - pb, axis=1).max()) * fraction)
    n = int(np.clip(np.ceil(span * samples_per_px), 1, 8))
    return [0.0] if n == 1 else list(np.linspace(0.0, fraction, n))


def _draw_people(r, bodies, t: int, back: float, faces, c2w, K, light, img, zbuf):
    """The people drawn over ``img`` (whose depth is ``zbuf``), each body's vertices ``back`` of
    the way from frame ``t``'s towards frame ``t - 1``'s: the image, the person label of each
    pixel (-1: none) and each person's silhouette."""
    img, label, masks = img.copy(), np.full(zbuf.shape, -1), []
    for k, (V, o, part_of_face) in enumerate(bodies):
        v = V[t] if back == 0.0 else V[t] + back * (V[t - 1] - V[t])
        rgba, z = r.draw(body_meshes(v, faces, c2w, o, part_of_face), K, depth=True, light=light)
        drawn = rgba[..., 3] > 0
        front = drawn & (z < zbuf)
        img[front] = rgba[front][:, 2::-1]
        zbuf = np.where(front, z, zbuf)
        label[front] = k
        masks.append(drawn)
    return img, label, masks


def _through_camera(img, label, masks, world_from_cam, t: int, K, lens, log_gain: float, effects: CameraEffects,
                    fps: float, rng):
    """A pinhole canvas (``img``, its person ``label`` map and silhouette ``masks``) as the
    headset's camera records it: its rows read one after another as the head turns, blurred by
    the head's turn, through the lens onto the frame, then the sensor's gain, noise and JPEG
    (:mod:`.camera_effects`)."""
    if t > 0:
        cam_from_prev = world_from_cam[t, :3, :3].T @ world_from_cam[t - 1, :3, :3]
        if effects.readout_s > 0:
            rows = rolling_shutter_maps(K, img.shape[1::-1], cam_from_prev, effects.readout_s * fps)
            img, label, masks = _remapped(img, label, masks, rows)
        img = rotation_blur(img, K, cam_from_prev, min(1.0, effects.exposure_s * fps), effects.blur_samples_per_px)
    img, label, masks = _remapped(img, label, masks, lens)
    return sensor(img, log_gain, effects, rng), label, masks


def _remapped(img, label, masks, maps):
    """The image (bilinear), its person labels and silhouettes (nearest) through one ``cv2.remap``."""
    img = cv2.remap(img, *maps, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    label = cv2.remap(label.astype(np.float32), *maps, cv2.INTER_NEAREST, borderValue=-1).astype(int)
    masks = [cv2.remap(m.astype(np.uint8), *maps, cv2.INTER_NEAREST) > 0 for m in masks]
    return img, label, masks


def _box(mask: np.ndarray) -> tuple[int, np.ndarray]:
    ys, xs = np.nonzero(mask)
    if not len(xs):
        return 0, np.full(4, np.nan)
    return len(xs), np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], float)
