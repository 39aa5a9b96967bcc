"""``egomocap render RUN``: overlay video, world videos (chase and top view) and stills.

Writes ``RUN/render/overlay.mp4`` (the fitted mesh from the egocentric camera over each frame,
semi-transparent and lit, with the detected keypoints), ``RUN/render/world_chase.mp4`` and
``world_top.mp4`` (scene mesh, camera path with frusta, body, in the metric world), a few
PNG stills of each beside them, and ``motion.rrd``, a rerun recording to scrub through
(:mod:`.rrd`).
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ..errors import EgomocapError
from ..look_at import look_at
from ..projection import lens_maps
from ..rigid import transform
from ..types import BodySequence, Frames
from .contact_sheet import draw_keypoints
from .render import Mesh, Renderer, composite

log = logging.getLogger(__name__)
BODY_COLOUR = (0.55, 0.75, 1.0, 1.0)
# the people fitted besides the partner (--people), in turn
PEOPLE_COLOURS = ((1.0, 0.6, 0.45, 1.0), (0.55, 0.9, 0.55, 1.0), (0.95, 0.85, 0.45, 1.0), (0.85, 0.6, 0.95, 1.0))
SCENE_COLOUR = (0.62, 0.6, 0.55, 1.0)
WORLD_SIZE = (640, 480)
STILLS = 3


def body_vertices(bodies: BodySequence, batch: int = 32) -> tuple[np.ndarray, np.ndarray]:
    """Full-mesh vertices [T, V, 3] in each frame's camera (metres) and the faces."""
    import torch

    from ..body.base import BodyParams
    from ..fitting.stage import body_named

    body = body_named(bodies.model)
    p = {k: np.asarray(v) for k, v in bodies.params.items()}
    out = []
    with torch.no_grad():
        for s in range(0, len(bodies), batch):
            bp = BodyParams.from_arrays(p, slice(s, s + batch))  # with the fingers where fitted
            out.append(body(bp, "coco17", full_mesh=True).vertices.numpy())
    return np.concatenate(out), body.faces.numpy()


def chase_camera(wearer: np.ndarray, partner: np.ndarray) -> np.ndarray:
    """cam_from_world 2.5 m behind the wearer and 1.5 m above, looking at the partner's middle."""
    back = wearer - partner
    back[2] = 0
    back = back / max(np.linalg.norm(back), 1e-6)
    return np.linalg.inv(look_at(wearer + 2.5 * back + np.array([0, 0, 1.5]), partner + [0, 0, 0.8]))


def frustum_segments(world_from_cam: np.ndarray, K: np.ndarray, size, depth: float) -> np.ndarray:
    """[8, 2, 3] segments of a camera frustum (apex to corners, and the far rectangle)."""
    w, h = size
    corners = np.array([[0, 0], [w, 0], [w, h], [0, h]], float)
    rays = np.c_[(corners - K[:2, 2]) / np.diag(K)[:2], np.ones(4)] * depth
    pts = rays @ world_from_cam[:3, :3].T + world_from_cam[:3, 3]
    apex = world_from_cam[:3, 3]
    segs = [(apex, p) for p in pts] + [(pts[i], pts[(i + 1) % 4]) for i in range(4)]
    return np.array(segs)


def person_colour(k: int) -> tuple[float, float, float, float]:
    """The colour of person ``k`` in the renders: 0 the partner, then the others in turn."""
    return BODY_COLOUR if k == 0 else PEOPLE_COLOURS[(k - 1) % len(PEOPLE_COLOURS)]


def shown_frames(bodies: BodySequence) -> np.ndarray:
    """[T] the frames from a person's first detection to their last (``filled`` is False at both):
    where a person fitted besides the partner is drawn and exported. Before and after, the fit
    carried them on at constant velocity, which is no sighting."""
    seen = np.flatnonzero(~np.asarray(bodies.filled, bool)) if bodies.filled is not None else np.arange(len(bodies))
    out = np.zeros(len(bodies), bool)
    if len(seen):
        out[seen[0]:seen[-1] + 1] = True
    return out


def overlay_frame(ws, frames: Frames | None, t: int, verts_cam: np.ndarray, faces: np.ndarray, K: np.ndarray,
                  renderer: Renderer, opacity: float = 0.7, others: list[np.ndarray | None] = (),
                  lens=None) -> np.ndarray:
    """Kept frame ``t`` (grey without frames) with the body mesh of that frame's camera over it
    (and ``others``' [V, 3], the people fitted besides the partner, each in their colour; None
    for one not shown in this frame). ``lens``: :func:`projection.lens_maps` of the camera's
    distortion, so that the body lies where the lens shows the person."""
    img = cv2.imread(str(ws.frame_image(frames, t))) if frames is not None else None
    if img is None:
        img = np.full((renderer.height, renderer.width, 3), 40, np.uint8)
    meshes = [Mesh(v, faces, person_colour(k)) for k, v in enumerate([verts_cam, *others]) if v is not None]
    rgba = renderer.draw(meshes, K)
    if lens is not None:
        rgba = cv2.remap(rgba, *lens, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    return composite(img, rgba, opacity)


def render_run(run: Path, opacity: float = 0.7, compare: list[str] = ()) -> dict[str, Any]:
    """All renders of a run; ``compare``: other fit folders (``fit_em`` ...) for a side-by-side."""
    run = Path(run)
    from ..workspace import Workspace

    ws = Workspace(run)
    bodies, cams, kps, scene, frames = ws.bodies(), ws.cameras(), ws.keypoints(required=False), ws.scene(), ws.frames()
    people = ws.people_bodies()  # besides the partner (--people), all in the same world
    people_kps = ws.people() if kps is not None and people else {}
    out = ws.render_dir
    out.mkdir(exist_ok=True)
    verts_cam, faces = body_vertices(bodies)
    others_cam = [body_vertices(b)[0] for b in people.values()]
    others_shown = [shown_frames(b) for b in people.values()]
    T = len(bodies)
    W, H = (int(v) for v in cams.image_size)
    fps = float(frames.fps) if frames is not None and np.isfinite(frames.fps) else 10.0  # unknown: 10
    still_at = set(np.unique(np.linspace(0, T - 1, min(STILLS, T)).round().astype(int)).tolist())

    # overlay: the body from each frame's own (corrected) camera, over the frame
    r = Renderer(W, H)
    vw = _writer(out / "overlay.mp4", fps, (W, H))
    lens = lens_maps(cams.K, (W, H), cams.dist)
    for t in range(T):
        img = overlay_frame(ws, frames, t, verts_cam[t], faces, cams.K, r, opacity,
                            [v[t] if m[t] else None for v, m in zip(others_cam, others_shown)], lens=lens)
        for k in [kps, *(people_kps.get(tid) for tid in people)]:
            if k is not None:
                draw_keypoints(img, k.xyc[t], k.joint_set)
        vw.write(img)
        if t in still_at:
            cv2.imwrite(str(out / f"overlay_{int(bodies.frame_indices[t]):06d}.png"), img)
    vw.release()
    r.release()

    # the metric world (types.BodySequence)
    w2c = bodies.world_from_cam if bodies.world_from_cam is not None else cams.world_from_cam
    metric = bodies.metric_world_from_cam(w2c)
    verts_world = bodies.cam_to_metric_world(verts_cam, w2c)
    others_world = [b.cam_to_metric_world(v, w2c) for b, v in zip(people.values(), others_cam)]
    scene_mesh = None
    if scene is not None and len(scene.faces):
        scene_mesh = (bodies.to_metric(scene.vertices), scene.faces)
    root = verts_world.mean(1)
    rw = Renderer(*WORLD_SIZE)
    Kw = np.array([[500.0, 0, WORLD_SIZE[0] / 2], [0, 500.0, WORLD_SIZE[1] / 2], [0, 0, 1]])
    views = {"chase": None, "top": None}
    centre = root.mean(0)
    extent = max(np.ptp(np.concatenate([root, metric[:, :3, 3]]), axis=0).max(), 2.0)
    for view in views:
        vw = _writer(out / f"world_{view}.mp4", fps, WORLD_SIZE)
        for t in range(T):
            if view == "chase":
                cam_from_world = chase_camera(metric[t, :3, 3], root[t])
            else:
                eye = centre + np.array([0, 0, 0.9 * extent + 2.0])
                cam_from_world = np.linalg.inv(look_at(eye, centre, up=(1.0, 0.0, 0.0)))
            meshes = [Mesh(transform(cam_from_world, v[t]), faces, person_colour(k))
                      for k, (v, m) in enumerate(zip([verts_world, *others_world], [None, *others_shown]))
                      if m is None or m[t]]
            if scene_mesh is not None:
                meshes.append(Mesh(transform(cam_from_world, scene_mesh[0]), scene_mesh[1], SCENE_COLOUR))
            path = np.stack([metric[:-1, :3, 3], metric[1:, :3, 3]], 1)
            fr = frustum_segments(metric[t], cams.K, (W, H), 0.3)
            lines = [(transform(cam_from_world, path.reshape(-1, 3)).reshape(-1, 2, 3), (1.0, 0.2, 0.2, 1.0)),
                     (transform(cam_from_world, fr.reshape(-1, 3)).reshape(-1, 2, 3), (1.0, 0.9, 0.1, 1.0))]
            rgba = rw.draw(meshes, Kw, lines=lines, background=(0.12, 0.12, 0.14, 1.0))
            img = np.ascontiguousarray(rgba[..., 2::-1])
            vw.write(img)
            if t in still_at:
                cv2.imwrite(str(out / f"world_{view}_{int(bodies.frame_indices[t]):06d}.png"), img)
        vw.release()
    rw.release()
    if compare:
        render_side_by_side(run, ["fit", *compare], out / "compare_chase.mp4", fps, cams.K, (W, H))
    from .rrd import write_recording

    write_recording(run, verts_world, faces, metric, out / "motion.rrd",
                    {tid: (v, m) for tid, v, m in zip(people, others_world, others_shown)})
    return {"frames": T, "files": sorted(p.name for p in out.iterdir())}


def render_side_by_side(run: Path, fit_dirs: list[str], path: Path, fps: float, K: np.ndarray, size) -> None:
    """The chase view of several fits of one run, side by side, each labelled with its method (and
    its folder, where two have one method)."""
    from ..workspace import Workspace

    ws = Workspace(run)
    scene = ws.scene()
    seqs = []
    methods = [ws.fit_summary_of(d).get("method", d) for d in fit_dirs]
    for d, method in zip(fit_dirs, methods):
        p = run / d / "bodies.npz"
        if not p.exists():
            raise EgomocapError(f"{p}: not found; fit that method into {run / d} first "
                                f"(egomocap fit {run} --method M --fit-dir {d})")
        b = ws.bodies(d)
        v, faces = body_vertices(b)
        m = b.metric_world_from_cam()
        vw_ = b.cam_to_metric_world(v)
        label = method if methods.count(method) == 1 else f"{d}: {method}"  # two fits of one method: by folder
        seqs.append((label, vw_, faces, m, scene, b))
    T = min(len(s[1]) for s in seqs)
    rw = Renderer(*WORLD_SIZE)
    Kw = np.array([[500.0, 0, WORLD_SIZE[0] / 2], [0, 500.0, WORLD_SIZE[1] / 2], [0, 0, 1]])
    vw = _writer(path, fps, (WORLD_SIZE[0] * len(seqs), WORLD_SIZE[1]))
    ref = seqs[0]
    for t in range(T):
        # one chase camera for all panels (the first fit's), so differences are the bodies'
        cam_from_world = chase_camera(ref[3][t, :3, 3], ref[1][t].mean(0))
        panels = []
        for label, verts, faces, m, scene, b in seqs:
            meshes = [Mesh(transform(cam_from_world, verts[t]), faces, BODY_COLOUR)]
            if scene is not None and len(scene.faces):
                meshes.append(Mesh(transform(cam_from_world, b.to_metric(scene.vertices)), scene.faces, SCENE_COLOUR))
            img = np.ascontiguousarray(rw.draw(meshes, Kw, background=(0.12, 0.12, 0.14, 1.0))[..., 2::-1])
            cv2.putText(img, label, (12, 28), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (255, 255, 255), 2, cv2.LINE_AA)
            panels.append(img)
        frame = np.hstack(panels)
        vw.write(frame)
        if t == T // 2:
            cv2.imwrite(str(path.with_suffix(".png")), frame)
    vw.release()
    rw.release()


def _writer(path: Path, fps: float, size) -> cv2.VideoWriter:
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, tuple(int(s) for s in size))
    if not vw.isOpened():
        raise EgomocapError(f"{path}: cannot write a video here")
    return vw
