"""An interactive 4D viewer file: a rerun recording (``RUN/render/motion.rrd``).

Open it with ``rerun RUN/render/motion.rrd`` (the ``rerun`` viewer comes with the
``rerun-sdk`` package) and scrub the ``frame`` timeline. It holds, in the metric world (+Z up):
the scene mesh; per frame the egocentric camera (pose and pinhole, with the input frame and the
detected keypoints in its image) and the fitted body mesh, and each other person fitted
(``--people``: ``world/person_<id>``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def write_recording(run: Path, verts_world: np.ndarray, faces: np.ndarray, metric_world_from_cam: np.ndarray,
                    path: Path | None = None, people: dict[int, np.ndarray] | None = None) -> Path:
    """``people``: the world vertices [T, V, 3] of each person fitted besides the partner and the
    frames they are shown in [T] (``run_render.shown_frames``), by track id (``world/person_<id>``)."""
    import rerun as rr

    from ..workspace import Workspace
    from .run_render import person_colour

    ws = Workspace(run)
    path = path or ws.render_dir / "motion.rrd"
    bodies, cams, kps, scene, frames = ws.bodies(), ws.cameras(), ws.keypoints(required=False), ws.scene(), ws.frames()
    rec = rr.RecordingStream("egomocap")
    rec.save(str(path))
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    if scene is not None and len(scene.faces):
        rec.log("world/scene", rr.Mesh3D(vertex_positions=bodies.to_metric(scene.vertices),
                                         triangle_indices=scene.faces,
                                         vertex_colors=np.tile([160, 155, 140], (len(scene.vertices), 1))),
                static=True)
    W, H = (int(v) for v in cams.image_size)
    rec.log("world/camera", rr.Pinhole(image_from_camera=cams.K, resolution=[W, H],
                                       camera_xyz=rr.ViewCoordinates.RDF), static=True)
    for t in range(len(bodies)):
        rec.set_time("frame", sequence=int(bodies.frame_indices[t]))
        T = metric_world_from_cam[t]
        rec.log("world/camera", rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]))
        if frames is not None and ws.frame_image(frames, t).exists():
            rec.log("world/camera/image", rr.EncodedImage(path=ws.frame_image(frames, t)))
        if kps is not None:
            seen = kps.xyc[t, :, 2] > 0
            rec.log("world/camera/image/keypoints", rr.Points2D(kps.xyc[t, seen, :2], radii=2.0))
        rec.log("world/body", rr.Mesh3D(vertex_positions=verts_world[t], triangle_indices=faces,
                                        vertex_colors=np.tile([140, 190, 255], (len(verts_world[t]), 1))))
        for k, (tid, (v, shown)) in enumerate((people or {}).items()):
            if not shown[t]:
                rec.log(f"world/person_{tid}", rr.Clear(recursive=False))
                continue
            colour = (np.array(person_colour(k + 1)[:3]) * 255).astype(np.uint8)
            rec.log(f"world/person_{tid}", rr.Mesh3D(vertex_positions=v[t], triangle_indices=faces,
                                                     vertex_colors=np.tile(colour, (len(v[t]), 1))))
    rec.flush()
    return path
