"""The 'sfm' stage: cameras for every kept frame and a scene mesh, gravity-aligned.

Writes ``sfm/`` (COLMAP database, ``model/`` the kept COLMAP model, ``colmap.log``, ``masks/``,
``report.json``, ``points.ply`` the aligned sparse points, ``scene.png`` a picture of the mesh and
the camera path), ``cameras.npz`` (CameraTrack), ``scene.npz`` and ``scene.ply``.

Inputs are checked before anything is written. A run where fewer than ``min_registered`` of the
frames register writes its report and model, then stops with an error before the fitting.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np

from ..atomic import atomic_path, write_json
from ..config import SfmConfig
from ..errors import EgomocapError, InputError
from ..types import CameraTrack, Frames, Keypoints2D, SceneMesh
from .cameras import interpolate_poses, poses_from_model
from .ground import fit_ground, gravity_alignment, transform_plane
from .mesh import height_field

log = logging.getLogger(__name__)
MASK_GROW = 0.15  # the partner's keypoint box grows by this much per side for the feature mask
MIN_TRACK_LENGTH = 3  # sparse points seen in fewer images are too noisy for the ground and mesh


def read_model(path: Path):
    import pycolmap

    path = Path(path)
    if not path.is_dir():
        raise InputError(f"{path}: COLMAP model folder not found")
    for sub in (path, path / "0", path / "sparse" / "0", path / "sparse"):
        if (sub / "images.bin").exists() or (sub / "images.txt").exists():
            try:
                return pycolmap.Reconstruction(sub)
            except Exception as e:  # pycolmap raises plain RuntimeErrors on bad files
                raise InputError(f"{sub}: not a readable COLMAP model ({e})") from e
    raise InputError(f"{path}: no COLMAP model (cameras, images, points3D .bin or .txt) here or in 0/, sparse/0/")


def read_mesh(path: Path) -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: scene mesh not found")
    try:
        m = trimesh.load(path, force="mesh", process=False)
    except Exception as e:
        raise InputError(f"{path}: not a readable mesh ({e})") from e
    if len(m.faces) == 0:
        raise InputError(f"{path}: the mesh has no faces")
    return np.asarray(m.vertices, float), np.asarray(m.faces, int)


def partner_boxes(kps: Keypoints2D | None, T: int, size) -> list[np.ndarray | None]:
    if kps is None:
        return [None] * T
    out = []
    w, h = size
    for xyc in kps.xyc:
        ok = xyc[:, 2] > 0
        if ok.sum() < 2:
            out.append(None)
            continue
        lo, hi = xyc[ok, :2].min(0), xyc[ok, :2].max(0)
        g = MASK_GROW * (hi - lo) + 0.02 * np.array([w, h])
        out.append(np.concatenate([lo - g, hi + g]))
    return out


def model_points(rec) -> tuple[np.ndarray, np.ndarray]:
    """xyz [N, 3] and colour [N, 3] of the model's points seen in enough images."""
    xyz, rgb = [], []
    points = rec.points3D
    for pid in sorted(points):  # by id, so RANSAC sees the same order after a model round trip
        p = points[pid]
        if p.track.length() >= MIN_TRACK_LENGTH:
            xyz.append(p.xyz)
            rgb.append(p.color)
    return np.asarray(xyz, float).reshape(-1, 3), np.asarray(rgb, np.uint8).reshape(-1, 3)


def run_sfm(ws, cfg: SfmConfig, colmap_model: Path | None = None, scene_mesh: Path | None = None) -> dict[str, Any]:
    frames = Frames.load(ws.require(ws.frames_npz, "frames"))
    names = [str(p) for p in frames.paths]
    rec = read_model(colmap_model) if colmap_model is not None else None
    given_mesh = read_mesh(scene_mesh) if scene_mesh is not None else None
    sfm = ws.sfm_dir
    sfm.mkdir(parents=True, exist_ok=True)
    timings: dict[str, float] = {}
    report: dict[str, Any] = {"frames": len(frames)}
    if rec is None:
        from .colmap_sfm import run_colmap_isolated, write_masks

        mask_dir = None
        if cfg.mask_person and ws.keypoints_npz.exists():
            kps = Keypoints2D.load(ws.keypoints_npz)
            mask_dir = sfm / "masks"
            write_masks(mask_dir, names, partner_boxes(kps, len(frames), frames.image_size), frames.image_size)
        out = run_colmap_isolated(ws.frames_dir, names, sfm, cfg, mask_dir, log_path=sfm / "colmap.log")
        rec = out.reconstruction
        timings = out.timings
        report.update({"models": out.num_models, "model_sizes": out.model_sizes})
    else:
        report.update({"models": 1, "model_sizes": [rec.num_reg_images()], "source": str(colmap_model)})
    (sfm / "model").mkdir(exist_ok=True)
    rec.write(sfm / "model")

    src_size = (round(frames.image_size[0] / frames.scale), round(frames.image_size[1] / frames.scale))
    try:
        poses = poses_from_model(rec, names, frames.frame_indices, frames.image_size, src_size)
    except EgomocapError as e:
        raise InputError(f"{colmap_model or sfm / 'model'}: {e}") from None
    rate = float(poses.registered.mean())
    report.update({"registered": int(poses.registered.sum()), "registration_rate": rate,
                   "unregistered_frames": [int(frames.frame_indices[t]) for t in np.flatnonzero(~poses.registered)],
                   "mean_reprojection_error_px": float(rec.compute_mean_reprojection_error()),
                   "points3D": int(rec.num_points3D()), "mean_track_length": float(rec.compute_mean_track_length()),
                   "K": poses.K.tolist(), "distortion": poses.dist.tolist(), **timings})
    write_json(sfm / "report.json", report)
    if rate < cfg.min_registered:
        raise EgomocapError(f"{sfm / 'report.json'}: only {report['registered']} of {len(frames)} frames "
                            f"registered ({rate:.0%} < sfm.min_registered {cfg.min_registered:.0%}); stopping "
                            "before the fit. Try --matcher exhaustive, more texture in view, or --colmap-model")
    if report["points3D"] == 0 and given_mesh is None:
        # seen on a rendered throw-and-catch whose wearer stands still: 17 frames registered in a
        # model with no 3D points left after COLMAP's filtering
        raise EgomocapError(f"{sfm / 'report.json'}: COLMAP registered {report['registered']} of {len(frames)} "
                            "frames but kept no 3D points, so there is no scene: the camera moved too little "
                            "for parallax. Walk while filming, or give --colmap-model and --scene-mesh")
    world_from_cam = interpolate_poses(poses.world_from_cam, poses.registered)

    points, colours = model_points(rec)
    plane, inliers, tau = fit_ground(points, world_from_cam)
    A = gravity_alignment(plane, world_from_cam)
    world_from_cam = A @ world_from_cam
    points = points @ A[:3, :3].T + A[:3, 3]
    ground = transform_plane(plane, A) if plane is not None else None
    if given_mesh is not None:
        verts = given_mesh[0] @ A[:3, :3].T + A[:3, 3]
        faces = given_mesh[1]
    elif ground is not None:
        verts, faces = height_field(points, tau, world_from_cam[:, :2, 3])
    else:
        raise EgomocapError(f"{sfm}: no ground plane among {len(points)} SfM points, so no scene mesh; "
                            "give one with --scene-mesh FILE")
    cams = CameraTrack(world_from_cam=world_from_cam, K=poses.K, registered=poses.registered,
                       frame_indices=frames.frame_indices, image_size=frames.image_size, dist=poses.dist)
    cams.save(ws.cameras_npz)
    SceneMesh(vertices=verts, faces=faces, ground=ground).save(ws.scene_npz)
    _write_ply(ws.scene_ply, verts, faces)
    _write_points(sfm / "points.ply", points, colours)
    write_json(sfm / "aligned_from_sfm.json", {"aligned_from_sfm": A.tolist(),
                                               "ground_inliers": int(inliers.sum()), "inlier_threshold": tau})
    try:
        from ..viz.scene_plot import plot_scene

        plot_scene(verts, faces, world_from_cam, points, sfm / "scene.png")
    except Exception as e:  # a picture is not worth failing the stage for
        log.warning("scene picture not written: %s", e)
    return {"registered": report["registered"], "registration_rate": rate,
            "reprojection_error_px": report["mean_reprojection_error_px"], "models": report["models"],
            "ground": ground is not None, "mesh_vertices": len(verts), **timings}


def _write_ply(path: Path, verts: np.ndarray, faces: np.ndarray) -> None:
    import trimesh

    with atomic_path(path) as tmp:
        trimesh.Trimesh(verts, faces, process=False).export(tmp)


def _write_points(path: Path, points: np.ndarray, colours: np.ndarray) -> None:
    import trimesh

    with atomic_path(path) as tmp:
        trimesh.PointCloud(points, colors=colours).export(tmp)
