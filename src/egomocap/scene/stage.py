"""The 'sfm' stage: cameras for every kept frame and a scene mesh, gravity-aligned.

Writes ``sfm/`` (COLMAP database, ``model/`` the kept COLMAP model, ``colmap.log``, ``masks/``,
``report.json``, ``points.ply`` the aligned sparse points, ``scene.png`` a picture of the mesh and
the camera path), ``cameras.npz`` (CameraTrack), ``scene.npz`` and ``scene.ply``.

Inputs are checked before anything is written. A run where fewer than ``min_registered`` of the
frames register writes its report and model, then stops with an error before the fitting.
"""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path
from typing import Any

import numpy as np

from ..atomic import atomic_path, write_json
from ..config import SfmConfig
from ..errors import EgomocapError, InputError
from ..native_log import native_stderr_to
from ..types import CameraTrack, Frames, Keypoints2D, SceneMesh
from .cameras import interpolate_poses, poses_from_model
from .ground import fit_ground, gravity_alignment, transform_plane
from .mesh import height_field
from .path_jump import MAX_JUMP_SHARE, model_path_jump
from .rotation import FOV_RANGE, field_of_view_deg, plausible_fov

log = logging.getLogger(__name__)
MASK_GROW = 0.15  # the partner's keypoint box grows by this much per side for the feature mask
MIN_TRACK_LENGTH = 3  # sparse points seen in fewer images are too noisy for the ground and mesh
EXHAUSTIVE_MAX = 60  # frames up to which a retry matches every pair (1770 pairs; beyond, sequential x3)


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


def grown(lo: np.ndarray, hi: np.ndarray, size) -> np.ndarray:
    """The box (lo, hi) grown by ``MASK_GROW`` of its size and 2% of the image per side."""
    g = MASK_GROW * (hi - lo) + 0.02 * np.asarray(size, float)
    return np.concatenate([lo - g, hi + g])


def partner_boxes(kps: Keypoints2D | None, T: int, size) -> list[np.ndarray | None]:
    if kps is None:
        return [None] * T
    out = []
    for xyc in kps.xyc:
        ok = xyc[:, 2] > 0
        out.append(grown(xyc[ok, :2].min(0), xyc[ok, :2].max(0), size) if ok.sum() >= 2 else None)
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


def people_boxes(ws, T: int) -> list[list[np.ndarray]]:
    """Every tracked person's box per frame from the detect stage (none for other sources)."""
    import json

    path = ws.tracks_json
    try:
        boxes = json.loads(path.read_text()).get("people_boxes") if path.exists() else None
    except (OSError, ValueError):
        boxes = None
    if not boxes or len(boxes) != T:
        return [[] for _ in range(T)]
    return [[np.asarray(b, float) for b in fb] for fb in boxes]


def masks_for(ws, frames: Frames) -> list[list[np.ndarray]]:
    """Boxes to mask per frame: the partner's keypoints and everyone the tracker saw, grown."""
    T = len(frames)
    kps = ws.keypoints(required=False)
    partner = partner_boxes(kps, T, frames.image_size)
    return [([] if pb is None else [pb]) + [grown(b[:2], b[2:], frames.image_size) for b in others]
            for pb, others in zip(partner, people_boxes(ws, T))]


def attempts(cfg: SfmConfig, T: int) -> list:
    """The ways COLMAP is tried, in order, until one registers every frame.

    1. as configured (sequential matching, people masked), keyframes first where the verified
       pairs say neighbouring frames are too close for parallax (a camera walking towards
       distant scenery): the frames at the smallest gap whose pairs have it are mapped, then the
       others registered into that model (``colmap_sfm.keyframe_stride``);
    2. keyframes first whatever the pairs say (skipped when the first attempt mapped keyframes);
    3. wider matching (exhaustive up to ``EXHAUSTIVE_MAX`` frames, else 3x the sequential overlap)
       with a relaxed initialisation, for a wearer who stands and turns (little parallax);
    4. and 5. plain COLMAP's own settings, no masks, with the configured matcher and then the
       wider one: so the product never registers fewer frames than the raw tool run either way
       (measured by ``benchmarks/camera_real.py``; on the shared rugby clip plain sequential
       matching registered 17 of 30 frames where every masked attempt stopped at 15).
    """
    from .colmap_sfm import Attempt

    first = Attempt("as configured", matcher=cfg.matcher, masks=cfg.mask_person,
                    auto_keyframes=cfg.matcher == "sequential")
    if not cfg.retry:
        return [first]
    wide = "exhaustive" if T <= EXHAUSTIVE_MAX else "sequential"
    tried = [first, Attempt("keyframes spaced for parallax, then the rest", matcher=cfg.matcher, masks=cfg.mask_person,
                            keyframes=True),
             Attempt(f"{wide}, relaxed init", matcher=wide, masks=cfg.mask_person, relaxed=True, overlap=30),
             Attempt(f"plain COLMAP ({cfg.matcher}, no masks)", matcher=cfg.matcher, masks=False, plain=True),
             Attempt(f"plain COLMAP ({wide}, no masks)", matcher=wide, masks=False, overlap=30, plain=True)]
    key = lambda a: (a.masks, a.plain, a.relaxed, a.keyframes, a.matcher,  # noqa: E731
                     a.overlap if a.matcher != "exhaustive" else 0)
    return [a for k, a in enumerate(tried) if key(a) not in map(key, tried[:k])]  # e.g. no masks configured


def start_from(a, k: int, tried: list, sfm: Path):
    """Attempt ``a`` (the k-th) started from the latest earlier attempt's database that holds the
    same features (same masks, and plain COLMAP's only from plain COLMAP's) and a subset of its
    pairs, completed (``matched``): no features extracted again, only the pairs that one did not
    match; ``a`` itself when there is none."""
    for j in range(k - 1, -1, -1):
        b, db = tried[j], sfm / f"attempt{j}" / "database.db"
        if ((b.masks, b.plain) == (a.masks, a.plain) and not b.keyframes and a.covers(b)
                and (db.parent / "matched").exists()):
            same = b.covers(a)
            return dataclasses.replace(a, database=str(db), match_more=not same)
    return a


def attempt_outcomes(records: list[dict]) -> list[str]:
    """``name: registered`` (or ``failed``, ``skipped``; ``(mapping cut at N s)`` where the time
    budget ended it) for each attempt record of ``sfm/report.json``."""
    return [f"{a['name']}: {a.get('registered', 'skipped' if 'skipped' in a else 'failed')}"
            + (f" (mapping cut at {a['mapping_budget_cut_s']:.0f} s)" if "mapping_budget_cut_s" in a else "")
            for a in records]


def _rank(a: dict) -> tuple:
    # a model whose focal length is implausible is degenerate however many frames it registered
    # (pexels, 30 frames: 30 registered at a 104 px focal length, a 156 deg field of view); so is
    # one whose camera path jumps (path_jump.py)
    return (a.get("focal_plausible", True), a.get("path_jump", 0.0) < MAX_JUMP_SHARE, a.get("registered", -1),
            a.get("points3D", 0) > 0, -a.get("index", 0))


def focal_of(rec) -> tuple[float, bool]:
    """The model's (first) camera's mean focal length in pixels, and whether its field of view
    lies in the plausible range (``rotation.FOV_RANGE``)."""
    cam = next(iter(rec.cameras.values()))
    f = float(cam.mean_focal_length())
    return f, plausible_fov(field_of_view_deg(f, (cam.width, cam.height)))


def reconstruct(ws, frames: Frames, names: list[str], cfg: SfmConfig):
    """Run the attempts (:func:`attempts`) and keep the one that registered most frames: that
    model, its record, its step times, and every attempt's record."""
    import shutil

    from .colmap_sfm import run_colmap_isolated, write_masks

    sfm = ws.sfm_dir
    mask_dir = None
    if cfg.mask_person:
        mask_dir = sfm / "masks"
        write_masks(mask_dir, names, masks_for(ws, frames), frames.image_size)
    records: list[dict[str, Any]] = []
    best, best_record, timings = None, None, {}
    last_error: EgomocapError | None = None
    tried = attempts(cfg, len(names))
    for k, a in enumerate(tried):
        if a.keyframes and any(r.get("keyframe_stride", 1) > 1 for r in records):
            records.append({"index": k, "name": a.name, "skipped": "an earlier attempt mapped these keyframes first"})
            continue
        work = sfm / f"attempt{k}"
        a = start_from(a, k, tried, sfm)
        log.info("sfm: attempt %d, %s", k, a.name)
        try:
            out = run_colmap_isolated(ws.frames_dir, names, work, cfg, mask_dir if a.masks else None,
                                      log_path=sfm / "colmap.log", attempt=a)
        except EgomocapError as e:
            records.append({"index": k, "name": a.name, "error": str(e)})
            last_error = e
            continue
        rec = out.reconstruction
        focal, plausible = focal_of(rec)
        jump = model_path_jump(rec, names)
        r = {"index": k, "name": a.name, "registered": int(rec.num_reg_images()), "points3D": int(rec.num_points3D()),
             "focal_px": round(focal, 1), "focal_plausible": plausible, "path_jump": round(jump, 3),
             "models": out.num_models, "model_sizes": out.model_sizes,
             **{key: round(v, 2) for key, v in out.timings.items()}}
        records.append(r)
        if "mapping_budget_cut_s" in r and r["registered"] < len(names):
            log.warning("sfm: attempt %d (%s): COLMAP's mapping stopped at its time budget (%.0f s) with %d of %d "
                        "frames registered; sfm.mapping_budget_s_per_frame gives it more (0: no limit)",
                        k, a.name, r["mapping_budget_cut_s"], r["registered"], len(names))
        if best is None or _rank(r) > _rank(best_record):
            best, best_record, timings = rec, r, out.timings
        if r["registered"] == len(names) and r["points3D"] > 0 and plausible and jump < MAX_JUMP_SHARE:
            break
        shutil.rmtree(work / "models", ignore_errors=True)
    write_json(sfm / "report.json", {"frames": len(names), "attempts": records})
    if best is None:
        assert last_error is not None
        raise EgomocapError(f"{last_error} (all {len(records)} attempts failed; see {sfm / 'report.json'})")
    return best, best_record, timings, records


def run_sfm(ws, cfg: SfmConfig, colmap_model: Path | None = None, scene_mesh: Path | None = None,
            trajectory: Path | None = None) -> dict[str, Any]:
    import cv2

    # OpenCV's RANSAC (the motion test, the rotation track, the bridge) draws from one global RNG:
    # seeded here, the stage gives the same cameras whatever ran before it in the process (two
    # rotation tracks of one clip in a row differed by 0.05 deg; tests/test_scene.py)
    cv2.setRNGSeed(0)
    frames = Frames.load(ws.require(ws.frames_npz, "frames"))
    if trajectory is not None:
        return trajectory_world(ws, frames, cfg, Path(trajectory))
    names = [str(p) for p in frames.paths]
    rec = read_model(colmap_model) if colmap_model is not None else None
    given_mesh = read_mesh(scene_mesh) if scene_mesh is not None else None
    sfm = ws.sfm_dir
    sfm.mkdir(parents=True, exist_ok=True)
    timings: dict[str, float] = {}
    report: dict[str, Any] = {"frames": len(frames)}
    images_masks = None  # read once, for the motion test and the rotation world
    if rec is None and cfg.rotation_fallback:
        import time

        from .rotation import ROTATION_DOMINANT, rotation_dominance

        t0 = time.perf_counter()
        images_masks = _images_and_masks(ws, frames)
        ratio, pairs = rotation_dominance(*images_masks)
        report.update({"h_over_f": round(ratio, 3), "h_over_f_pairs": pairs,
                       "motion_test_s": round(time.perf_counter() - t0, 2)})
        if ratio >= ROTATION_DOMINANT:
            why = (f"one homography explains the frame pairs as well as epipolar geometry (H/F inlier ratio "
                   f"{ratio:.2f} >= {ROTATION_DOMINANT}): the camera turns without travelling")
            log.warning("sfm: %s; no SfM", why)
            return rotation_world(ws, frames, cfg, report, why, images_masks)
    if rec is None:
        rec, best, timings, attempts_report = reconstruct(ws, frames, names, cfg)
        report.update({"attempts": attempts_report, "kept_attempt": best["name"], "models": best["models"],
                       "model_sizes": best["model_sizes"], "path_jump": best.get("path_jump", 0.0)})
    else:
        report.update({"models": 1, "model_sizes": [rec.num_reg_images()], "source": str(colmap_model)})
    (sfm / "model").mkdir(exist_ok=True)
    rec.write(sfm / "model")

    src_size = (round(frames.image_size[0] / frames.scale), round(frames.image_size[1] / frames.scale))
    try:
        poses = poses_from_model(rec, names, frames.frame_indices, frames.image_size, src_size)
    except EgomocapError as e:
        raise InputError(f"{colmap_model or sfm / 'model'}: {e}") from None
    if colmap_model is not None:
        check_given_model(rec, poses, ws, frames, colmap_model, report)
    rate = float(poses.registered.mean())
    report.update({"registered": int(poses.registered.sum()), "registration_rate": rate,
                   "unregistered_frames": [int(frames.frame_indices[t]) for t in np.flatnonzero(~poses.registered)],
                   "mean_reprojection_error_px": float(rec.compute_mean_reprojection_error()),
                   "points3D": int(rec.num_points3D()), "mean_track_length": float(rec.compute_mean_track_length()),
                   "K": poses.K.tolist(), "distortion": poses.dist.tolist(), **timings})
    report["parallax"] = parallax_ratio(rec)
    write_json(sfm / "report.json", report)
    why = why_not_sfm(report, cfg, frames.image_size) if colmap_model is None else None
    bridged_poses = None
    if why is not None and cfg.rotation_fallback and mergeable(report, poses.registered, cfg, frames.image_size):
        # too few frames registered, but a sound model: the other frames turned from its cameras
        from .bridge import bridge

        images_masks = images_masks or _images_and_masks(ws, frames)
        bridged_poses = bridge(*images_masks, poses.K, poses.world_from_cam, poses.registered)
        posed = poses.registered | bridged_poses[1]
        report["merge_posed"] = int(posed.sum())
        if posed.mean() >= cfg.min_registered:
            log.warning("sfm: %s, but the model is sound and %d of %d frames are posed with the others turned "
                        "from its cameras; merged", why, int(posed.sum()), len(frames))
            report["merged"] = why
            why = None
        else:
            bridged_poses = None
    if why is not None and cfg.rotation_fallback:
        log.warning("sfm: %s; posing the frames as a camera that turns without travelling", why)
        return rotation_world(ws, frames, cfg, report, why, images_masks)
    if rate < cfg.min_registered and bridged_poses is None:
        raise EgomocapError(f"{sfm / 'report.json'}: only {report['registered']} of {len(frames)} frames "
                            f"registered ({rate:.0%} < sfm.min_registered {cfg.min_registered:.0%}); stopping "
                            "before the fit. Try --matcher exhaustive, more texture in view, or --colmap-model")
    if report["points3D"] == 0 and given_mesh is None:
        # seen on a rendered throw-and-catch whose wearer stands still: 17 frames registered in a
        # model with no 3D points left after COLMAP's filtering
        raise EgomocapError(f"{sfm / 'report.json'}: COLMAP registered {report['registered']} of {len(frames)} "
                            "frames but kept no 3D points, so there is no scene: the camera moved too little "
                            "for parallax. Walk while filming, or give --colmap-model and --scene-mesh")
    world_from_cam, bridged = poses.world_from_cam, np.zeros(len(frames), bool)
    if bridged_poses is None and not poses.registered.all() and poses.registered.any():
        from .bridge import bridge

        images_masks = images_masks or _images_and_masks(ws, frames)
        bridged_poses = bridge(*images_masks, poses.K, poses.world_from_cam, poses.registered)
    if bridged_poses is not None:  # a merged model's, or the left-out frames of a sound one
        world_from_cam, bridged = bridged_poses
        report["bridged"] = int(bridged.sum())
    world_from_cam = interpolate_poses(world_from_cam, poses.registered | bridged)

    points, colours = model_points(rec)
    plane, inliers, tau = fit_ground(points, world_from_cam)
    A = gravity_alignment(plane, world_from_cam)
    world_from_cam = A @ world_from_cam
    tilt = camera_tilt_deg(world_from_cam[poses.registered])
    report["camera_tilt_deg"] = round(tilt, 1)
    write_json(sfm / "report.json", report)
    if colmap_model is None and cfg.rotation_fallback and tilt > MAX_CAMERA_TILT_DEG:
        why = (f"the cameras are {tilt:.0f} deg from upright in the SfM world (over {MAX_CAMERA_TILT_DEG:.0f}): "
               "its ground, and so its gravity, is not the real one")
        log.warning("sfm: %s; posing the frames as a camera that turns without travelling", why)
        return rotation_world(ws, frames, cfg, report, why, images_masks)
    points = points @ A[:3, :3].T + A[:3, 3]
    ground = transform_plane(plane, A) if plane is not None else None
    face_kind = None
    if given_mesh is not None:
        verts = given_mesh[0] @ A[:3, :3].T + A[:3, 3]
        faces = given_mesh[1]
        n_ground = len(faces)
    elif ground is not None:
        verts, faces = height_field(points, tau, world_from_cam[:, :2, 3])
        n_ground = len(faces)
        verts, faces, face_kind = with_dense(ws, frames, cfg, poses, world_from_cam, points, images_masks, A,
                                             report, verts, faces)
        write_json(sfm / "report.json", report)
    else:
        raise EgomocapError(f"{sfm}: no ground plane among {len(points)} SfM points, so no scene mesh; "
                            "give one with --scene-mesh FILE")
    warn_focal(poses.K, frames.image_size)
    source = np.where(poses.registered, "sfm" if colmap_model is None else "given",
                      np.where(bridged, "merged", "interpolated"))
    cams = CameraTrack(world_from_cam=world_from_cam, K=poses.K, registered=poses.registered | bridged, pose_source=source,
                       frame_indices=frames.frame_indices, image_size=frames.image_size, dist=poses.dist)
    cams.save(ws.cameras_npz)
    SceneMesh(vertices=verts, faces=faces, ground=ground, face_kind=face_kind).save(ws.scene_npz)
    _write_ply(ws.scene_ply, verts, faces)
    _write_points(sfm / "points.ply", points, colours)
    write_json(sfm / "aligned_from_sfm.json", {"aligned_from_sfm": A.tolist(),
                                               "ground_inliers": int(inliers.sum()), "inlier_threshold": tau})
    try:
        from ..viz.scene_plot import plot_scene

        plot_scene(verts, faces[:n_ground], world_from_cam, points, sfm / "scene.png")  # the ground's height field
    except Exception as e:  # a picture is not worth failing the stage for
        log.warning("scene picture not written: %s", e)
    return {"registered": report["registered"], "registration_rate": rate,
            "mode": "sfm" if "merged" not in report else "merged",
            "reprojection_error_px": report["mean_reprojection_error_px"], "models": report["models"],
            "ground": ground is not None, "mesh_vertices": len(verts), **timings,
            **({"dense_faces": report["dense"].get("faces", 0)} if "dense" in report else {})}


def with_dense(ws, frames: Frames, cfg: SfmConfig, poses, world_from_cam: np.ndarray, points: np.ndarray,
               images_masks, A: np.ndarray, report: dict[str, Any], verts: np.ndarray, faces: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """The ground's height field joined by the dense mesh (``sfm.dense``), and each face's kind.

    The dense step failing (no depth range, Open3D missing) leaves the height field, with the
    reason in the log and in ``sfm/report.json: dense``.
    """
    import time

    if cfg.dense == "none":
        return verts, faces, None
    t0 = time.perf_counter()
    try:
        mode = cfg.dense
        if mode == "colmap":
            from .dense_colmap import available, colmap_dense_mesh

            if available():
                dv, df = colmap_dense_mesh(ws.sfm_dir / "model", ws.frames_dir, ws.sfm_dir / "dense")
                dv = dv @ A[:3, :3].T + A[:3, 3]
                rep = {"mode": "colmap", "faces": len(df)}
            else:
                log.warning("sfm.dense colmap: the installed pycolmap has no CUDA, which COLMAP's patch-match "
                            "stereo needs; using the CPU dense step")
                mode = "cpu"
        if mode == "cpu":
            from contextlib import ExitStack

            from .dense import dense_mesh, undistorted, undistorted_masks
            from .person_mask import Segmenter

            frames_bgr, masks = images_masks or _images_and_masks(ws, frames)
            images = undistorted(frames_bgr, poses.K, poses.dist)
            with ExitStack() as stack:
                if ws is not None:  # a run folder: the partner's silhouette, not their box (given masks: as given)
                    masks = dense_masks(ws, frames, frames_bgr, stack.enter_context(Segmenter()))
                dv, df, rep = dense_mesh(images, undistorted_masks(masks, poses.K, poses.dist), poses.K,
                                         world_from_cam, poses.registered, points, cfg.dense_keyframes)
            rep["mode"] = "cpu"
    except (ValueError, ImportError, RuntimeError, OSError) as e:
        log.warning("sfm: no dense scene mesh (%s); the scene is the ground's height field", e)
        report["dense"] = {"mode": cfg.dense, "error": str(e)}
        return verts, faces, None
    rep["seconds"] = round(time.perf_counter() - t0, 1)
    report["dense"] = rep
    if not len(df):
        log.warning("sfm: the dense step found no surface that two keyframes agree on (%d depth maps); the scene "
                    "is the ground's height field", rep.get("depth_maps", 0))
        return verts, faces, None
    kind = np.r_[np.full(len(faces), SceneMesh.GROUND), np.full(len(df), SceneMesh.DENSE)]
    return np.concatenate([verts, dv]), np.concatenate([faces, df + len(verts)]), kind


# A head-mounted or hand-held camera filming a person is carried upright: its up-vector (the
# image's -y) within this many degrees of the world's up. An SfM world whose ground puts the mean
# camera up-vector farther off has the wrong ground (the shared pexels clip, 20 frames: 148 deg,
# the partner 111 deg from upright after the fit; the rotation worlds of the other shared clips:
# 1-14 deg; docs/decisions.md).
MAX_CAMERA_TILT_DEG = 60.0


def camera_tilt_deg(world_from_cam: np.ndarray) -> float:
    """The angle between the cameras' mean up-vector and the world's +Z, degrees."""
    from .ground import camera_up

    return float(np.degrees(np.arccos(np.clip(camera_up(world_from_cam) @ [0.0, 0.0, 1.0], -1.0, 1.0))))


# A model whose cameras spread over less than this fraction of the scene's depth has too little
# parallax for its structure (and so its ground and gravity) to be trusted; docs/decisions.md.
PARALLAX_MIN = 0.05


def check_given_model(rec, poses, ws, frames: Frames, colmap_model: Path, report: dict[str, Any]) -> None:
    """Refuse a given model whose observations do not look alike in the kept frames
    (``scene.model_check``): a model of other images that matches by name and size."""
    from .model_check import MIN_MEDIAN_ZNCC, observation_agreement

    cam = next(rec.cameras[rec.images[i].camera_id] for i in poses.image_ids if i is not None)
    scale = (frames.image_size[0] / cam.width, frames.image_size[1] / cam.height)
    zncc, n = observation_agreement(rec, poses.image_ids, [ws.frames_dir / str(p) for p in frames.paths], scale)
    report.update({"model_check_zncc": None if not np.isfinite(zncc) else round(zncc, 3), "model_check_pairs": n})
    if n >= 20 and zncc < MIN_MEDIAN_ZNCC:
        raise InputError(f"{colmap_model}: its images do not look like the kept frames where the model saw the same "
                         f"3D points (median patch correlation {zncc:.2f} over {n} observation pairs, under "
                         f"{MIN_MEDIAN_ZNCC}): the model is of other images. Give the model of this video, or "
                         "run without --colmap-model")


def parallax_ratio(rec) -> float:
    """The registered cameras' spread (largest distance between two centres) over the median
    distance of the 3D points from the cameras' centroid; 0 without points."""
    centres = np.array([im.projection_center() for im in rec.images.values() if im.has_pose]).reshape(-1, 3)
    pts, _ = model_points(rec)
    if len(centres) < 2 or len(pts) == 0:
        return 0.0
    from scipy.spatial.distance import pdist

    spread = float(pdist(centres).max())  # not [T, T, 3] at once: 860 MB for a 6,000-frame clip
    depth = float(np.median(np.linalg.norm(pts - centres.mean(0), axis=1)))
    return spread / depth if depth > 0 else 0.0


# a model with fewer registered frames than this is not merged with frames turned from it
MERGE_MIN_REGISTERED = 8


def mergeable(report: dict[str, Any], registered: np.ndarray, cfg: SfmConfig, size) -> bool:
    """Whether a model that registered too few frames (under ``sfm.min_registered``) may still
    give the clip's world, the other frames turned from its cameras (``scene/bridge.py``): at
    least ``MERGE_MIN_REGISTERED`` frames, in one run (a model of two far-apart pieces is no
    segment), and nothing else wrong with it (:func:`why_not_sfm`'s other checks)."""
    reg = np.flatnonzero(registered)
    if report["registration_rate"] >= cfg.min_registered or len(reg) < MERGE_MIN_REGISTERED:
        return False
    if reg[-1] - reg[0] + 1 > 2 * len(reg):  # scattered over the clip, not a segment
        return False
    return why_not_sfm(report, cfg, size, check_rate=False) is None


def why_not_sfm(report: dict[str, Any], cfg: SfmConfig, size, check_rate: bool = True) -> str | None:
    """Why the SfM model cannot give this clip's world, or None when it can (``check_rate``
    False: whatever the share of frames it registered)."""
    if check_rate and report["registration_rate"] < cfg.min_registered:
        return (f"COLMAP registered {report['registered']} of {report['frames']} frames (under sfm.min_registered "
                f"{cfg.min_registered:.0%})")
    if report["points3D"] == 0:
        return "COLMAP kept no 3D points"
    fov = field_of_view_deg(report["K"][0][0], size)
    if not plausible_fov(fov):
        # seen on 30 frames of the pexels walk: 30/30 registered with a 107 px focal length (155
        # deg), the partner upside down in that world
        return (f"COLMAP's focal length {report['K'][0][0]:.0f} px gives a {fov:.0f} deg field of view (outside "
                f"{FOV_RANGE[0]:.0f}-{FOV_RANGE[1]:.0f}): a degenerate reconstruction")
    if report.get("path_jump", 0.0) >= MAX_JUMP_SHARE:
        return (f"the camera path leaps {report['path_jump']:.0%} of its length in two frames and hardly moves "
                f"elsewhere (over {MAX_JUMP_SHARE:.0%}): a degenerate reconstruction")
    if report["parallax"] < PARALLAX_MIN:
        return (f"the registered cameras spread over {report['parallax']:.3f} of the scene's depth (under "
                f"{PARALLAX_MIN}): too little parallax for SfM's structure, ground and gravity")
    return None


def warn_focal(K: np.ndarray, size) -> None:
    fov = field_of_view_deg(K[0, 0], size)
    lo, hi = FOV_RANGE
    if not plausible_fov(fov):
        log.warning("sfm: the focal length %.0f px gives a %.0f deg field of view along the long side (outside %g-%g); "
                    "give --intrinsics if you know the camera", K[0, 0], fov, lo, hi)


def _images_and_masks(ws, frames: Frames):
    """The kept frames (BGR) and their feature masks (0 on every tracked person), each read or
    drawn when a step uses it (``frame_images``: a long clip's frames do not fit in memory)."""
    from .colmap_sfm import box_mask
    from .frame_images import LazyImages, read_frames

    boxes = masks_for(ws, frames)
    return (read_frames([ws.frames_dir / p for p in frames.paths]),
            LazyImages(lambda t: box_mask(boxes[t], frames.image_size), len(boxes)))


# a tracked box overlapping the partner's keypoints' box this much is the partner's own track
PARTNER_TRACK_IOU = 0.5


def dense_masks(ws, frames: Frames, frames_bgr, seg):
    """The dense step's masks (255: scene, 0: a person), made when used: every other tracked
    person's grown box, the partner's silhouette (:mod:`.person_mask`; their grown box in a frame
    without the trunk's keypoints). ``seg``: an open :class:`.person_mask.Segmenter`."""
    from ..keypoints.tracking import box_of, iou
    from .colmap_sfm import box_mask
    from .frame_images import LazyImages
    from .person_mask import partner_silhouette

    T, size = len(frames), frames.image_size
    kps = ws.keypoints(required=False)
    partner = partner_boxes(kps, T, size)
    people = people_boxes(ws, T)
    if kps is not None and not kps.joint_set.startswith("mediapipe33"):
        kps = None  # another skeleton (OpenPose's): no silhouette drawn, the partner's box masked

    def make(t: int) -> np.ndarray:
        kp = None if kps is None else kps.xyc[t, :33]
        own = None if kp is None else box_of(kp, 0.0)
        others = [grown(b[:2], b[2:], size) for b in people[t] if own is None or iou(b, own) < PARTNER_TRACK_IOU]
        m = box_mask(others, size)
        sil = None if partner[t] is None else partner_silhouette(kp, partner[t], frames_bgr[t], seg, size)
        if sil is not None:
            m[sil > 0] = 0
        elif partner[t] is not None:
            m &= box_mask([partner[t]], size)
        return m

    return LazyImages(make, T)


def _given_K(cfg: SfmConfig) -> np.ndarray | None:
    """The intrinsics the user gave (``--intrinsics``), as K, or None."""
    if cfg.intrinsics is None:
        return None
    fx, fy, cx, cy = cfg.intrinsics
    return np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]])


def _partner_xyc(ws, T: int) -> tuple[np.ndarray, str]:
    """The partner's keypoints and joint set (no keypoints: none seen)."""
    kps = ws.keypoints(required=False)
    return (kps.xyc, kps.joint_set) if kps is not None else (np.zeros((T, 33, 3)), "mediapipe33")


def _gravity_and_ground(images, masks, K: np.ndarray, world_from_cam: np.ndarray, posed: np.ndarray,
                        xyc: np.ndarray, joint_set: str, up: np.ndarray | None = None, up_from: str | None = None
                        ) -> tuple[np.ndarray, str, str, int, bool]:
    """Up and the ground of a world without scene structure: up as given (``up_from`` names its
    source), else from vertical lines (``scene.vertical``), else from the partner's stance; the
    ground from the partner (``scene.partner_ground``). Returns the plane, how up and the ground
    were found, the frames the ground rests on, and whether up came from the partner or the
    cameras alone (no line, no given up)."""
    from .ground import camera_up
    from .partner_ground import partner_ground
    from .vertical import vertical_direction

    if up is None:
        up, n_lines, n_line_frames = vertical_direction(images, masks, K, world_from_cam, camera_up(world_from_cam[posed]))
        if up is not None:
            up_from = f"vertical lines ({n_lines} segments in {n_line_frames} frames)"
    plane, ground_from, n_frames = partner_ground(xyc, joint_set, K, world_from_cam, posed, up)
    from_stance = up_from is None
    if from_stance:
        up_from = "the partner's stance" if ground_from == "partner" else "the cameras' mean up-vector"
    return plane, up_from, ground_from, n_frames, from_stance


def _save_flat_world(ws, frames: Frames, K: np.ndarray, world_from_cam: np.ndarray, posed: np.ndarray,
                     source: np.ndarray, plane: np.ndarray, metric: bool = False,
                     dist: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, int]:
    """Align the world to the ground (rigid: ``gravity_alignment``), and write its cameras (with
    the lens ``dist``, if any), a flat ground mesh under them and the scene picture. Returns the
    aligned cameras, the alignment and the mesh's vertex count."""
    from .partner_ground import flat_ground_mesh

    A = gravity_alignment(plane, world_from_cam)
    world_from_cam = A @ world_from_cam
    verts, faces = flat_ground_mesh()
    verts[:, :2] += world_from_cam[:, :2, 3].mean(0)
    CameraTrack(world_from_cam=world_from_cam, K=K, registered=posed, pose_source=source,
                frame_indices=frames.frame_indices, image_size=frames.image_size,
                dist=np.zeros(0) if dist is None else dist, metric=metric).save(ws.cameras_npz)
    SceneMesh(vertices=verts, faces=faces, ground=transform_plane(plane, A)).save(ws.scene_npz)
    _write_ply(ws.scene_ply, verts, faces)
    try:
        from ..viz.scene_plot import plot_scene

        plot_scene(verts, faces, world_from_cam, np.zeros((0, 3)), ws.sfm_dir / "scene.png")
    except Exception as e:  # a picture is not worth failing the stage for
        log.warning("scene picture not written: %s", e)
    return world_from_cam, A, len(verts)


def rotation_world(ws, frames: Frames, cfg: SfmConfig, report: dict[str, Any], why: str,
                   images_masks: tuple | None = None) -> dict[str, Any]:
    """The world of a camera that turns without travelling (``scene.rotation``), its gravity and
    ground from the partner (``scene.partner_ground``), metric as far as the partner is an
    average adult. ``images_masks``: the frames and feature masks, when already read."""
    import time

    from .bridge import bridge
    from .rotation import FOCAL_GUESS, PIVOT_IN_CAMERA, rotation_track
    from ..projection import undistort_seen
    from .rotation_lens import radial_k1, undistort_frames

    sfm = ws.sfm_dir
    w, h = frames.image_size
    images, masks = images_masks if images_masks is not None else _images_and_masks(ws, frames)
    K_given = _given_K(cfg)
    t0 = time.perf_counter()
    # the lens first (scene.rotation_lens): the frames undistorted, the rotations from them
    guess = FOCAL_GUESS * max(w, h)
    K0 = K_given if K_given is not None else np.array([[guess, 0, w / 2], [0, guess, h / 2], [0, 0, 1.0]])
    f0 = float(K0[0, 0])
    k1, lens = radial_k1(images, masks, K0)
    if k1 != 0.0:
        images, masks = undistort_frames(images, masks, K0, k1)
    with native_stderr_to(sfm / "rotation.log", stdout=True):  # LAPACK's lines (on stdout) from OpenCV's adjuster
        rt = rotation_track(images, masks, K_given)
    K = K_given if K_given is not None else np.array([[rt.focal, 0, w / 2], [0, rt.focal, h / 2], [0, 0, 1.0]])
    # the same lens in the final focal length's units: k1 r^2 is a property of the pixels
    dist = np.array([k1 * (K[0, 0] / f0) ** 2]) if k1 != 0.0 else np.zeros(0)
    lens["distortion"] = dist.tolist()
    warn_focal(K, frames.image_size)
    world_from_cam, bridged = bridge(images, masks, K, rt.world_from_cam, rt.posed)
    # a bridged frame's eyes swing about the same pivot as the track's
    world_from_cam[bridged, :3, 3] = -np.einsum("tij,j->ti", world_from_cam[bridged, :3, :3], PIVOT_IN_CAMERA)
    posed = rt.posed | bridged
    world_from_cam = interpolate_poses(world_from_cam, posed)
    if posed.mean() < cfg.min_registered:
        raise EgomocapError(f"{sfm / 'report.json'}: {why}, and only {int(posed.sum())} of {len(frames)} frames "
                            "could be related by rotations either; stopping before the fit. Try --fps 5, "
                            "more texture in view, or --colmap-model")
    xyc, joint_set = _partner_xyc(ws, len(frames))
    if k1 != 0.0:  # the partner's feet as the undistorted frames show them
        xyc = undistort_seen(xyc, K0, [k1])
    plane, gravity_from, ground_from, n_frames, _ = _gravity_and_ground(
        images, masks, K, world_from_cam, posed, xyc, joint_set)
    mode = "static" if rt.static else "rotation"
    world_from_cam, A, n_verts = _save_flat_world(ws, frames, K, world_from_cam, posed,
                                                  np.where(posed, mode, "interpolated"), plane, dist=dist)
    report.update({"mode": mode, "why_not_sfm": why, "posed": int(posed.sum()), "bridged": int(bridged.sum()),
                   "focal_px": float(K[0, 0]), "focal_source": rt.focal_source, "distortion": dist.tolist(),
                   "lens": lens,
                   "max_rotation_deg": round(rt.max_angle_deg, 2), "ground_from": ground_from,
                   "gravity_from": gravity_from,
                   "ground_frames": n_frames, "camera_height_m": round(float(np.median(world_from_cam[:, 2, 3])), 3),
                   "rotation_s": round(time.perf_counter() - t0, 2), "K": K.tolist()})
    write_json(sfm / "report.json", report)
    write_json(sfm / "aligned_from_sfm.json", {"aligned_from_sfm": A.tolist(), "mode": mode})
    return {"registered": int(report.get("registered", 0)), "posed": int(posed.sum()), "mode": mode,
            "registration_rate": float(posed.mean()), "focal_px": float(K[0, 0]), "ground_from": ground_from,
            "gravity_from": gravity_from,
            "why_not_sfm": why, "mesh_vertices": n_verts}


# a TUM trajectory's world axis that points up (sfm.trajectory_up)
TRAJECTORY_UP = {"z": (0, 0, 1.0), "-z": (0, 0, -1.0), "y": (0, 1.0, 0), "-y": (0, -1.0, 0)}


def trajectory_world(ws, frames: Frames, cfg: SfmConfig, path: Path) -> dict[str, Any]:
    """The world of a headset's own trajectory (``scene.trajectory``): metric poses matched to
    the frames by time; gravity from the file (Aria) or, as for a turning camera, from vertical
    lines and the partner; the ground from the partner (``scene.partner_ground``)."""
    import time

    from .partner_ground import partner_ground
    from .trajectory import (device_from_camera, gravity_rotation, level_up, poses_at, read_trajectory,
                             travel_direction)

    t0 = time.perf_counter()
    sfm = ws.sfm_dir
    sfm.mkdir(parents=True, exist_ok=True)
    traj = read_trajectory(path)
    world_from_cam, ok = poses_at(traj, frames.times, cfg.trajectory_offset_s, device_from_camera(cfg.device_from_camera))
    if ok.mean() < cfg.min_registered:
        offset = cfg.trajectory_offset_s if cfg.trajectory_offset_s is not None else traj.times[0] - frames.times[0]
        raise InputError(
            f"{path}: covers {int(ok.sum())} of {len(frames)} kept frames (its samples run from {traj.times[0]:.3f} to "
            f"{traj.times[-1]:.3f} s on its clock; the frames fall at {frames.times[0] + offset:.3f} to "
            f"{frames.times[-1] + offset:.3f} s with offset {offset:.3f} s); set sfm.trajectory_offset_s to the "
            "trajectory's time at the video's start")
    world_from_cam = interpolate_poses(world_from_cam, ok)
    images, masks = _images_and_masks(ws, frames)
    w, h = frames.image_size
    K, focal_source = _given_K(cfg), "given"
    if K is None:
        from .rotation import rotation_track

        with native_stderr_to(ws.sfm_dir / "rotation.log", stdout=True):  # the focal length from the homographies
            rt = rotation_track(images, masks, None)
        K, focal_source = np.array([[rt.focal, 0, w / 2], [0, rt.focal, h / 2], [0, 0, 1.0]]), rt.focal_source
        log.warning("sfm: a trajectory without --intrinsics: the focal length %.0f px comes from %s; give the "
                    "camera's calibration for an exact one", rt.focal, rt.focal_source)
    warn_focal(K, frames.image_size)
    up = up_from = None
    gravity = traj.gravity if traj.gravity is not None else None if cfg.trajectory_up == "estimate" else \
        -np.array(TRAJECTORY_UP[cfg.trajectory_up])
    if gravity is not None:
        G = np.eye(4)
        G[:3, :3] = gravity_rotation(gravity)
        world_from_cam = G @ world_from_cam
        up = np.array([0.0, 0.0, 1.0])
        up_from = (f"the trajectory file ({traj.format})" if traj.gravity is not None
                   else f"the trajectory's {cfg.trajectory_up} axis (sfm.trajectory_up)")
    xyc, joint_set = _partner_xyc(ws, len(frames))
    plane, gravity_from, ground_from, n_frames, from_stance = _gravity_and_ground(
        images, masks, K, world_from_cam, ok, xyc, joint_set, up, up_from)
    travel = travel_direction(world_from_cam[ok, :3, 3]) if from_stance else None
    if travel is not None:  # the head travels level: up is perpendicular to the path
        plane, ground_from, n_frames = partner_ground(xyc, joint_set, K, world_from_cam, ok, level_up(plane[:3], travel))
        gravity_from += ", levelled with the direction of travel"
    world_from_cam, _, n_verts = _save_flat_world(ws, frames, K, world_from_cam, ok,
                                                  np.where(ok, "given", "interpolated"), plane, metric=True)
    report = {"frames": len(frames), "mode": "trajectory", "trajectory": str(path), "trajectory_format": traj.format,
              "posed": int(ok.sum()), "registration_rate": float(ok.mean()), "focal_px": float(K[0, 0]),
              "focal_source": focal_source, "gravity_from": gravity_from, "ground_from": ground_from,
              "ground_frames": n_frames, "camera_height_m": round(float(np.median(world_from_cam[:, 2, 3])), 3),
              "trajectory_s": round(time.perf_counter() - t0, 2), "K": K.tolist()}
    write_json(sfm / "report.json", report)
    return {"mode": "trajectory", "posed": int(ok.sum()), "registration_rate": float(ok.mean()),
            "focal_px": float(K[0, 0]), "gravity_from": gravity_from, "ground_from": ground_from,
            "mesh_vertices": n_verts}


def _write_ply(path: Path, verts: np.ndarray, faces: np.ndarray) -> None:
    import trimesh

    with atomic_path(path) as tmp:
        trimesh.Trimesh(verts, faces, process=False).export(tmp)


def _write_points(path: Path, points: np.ndarray, colours: np.ndarray) -> None:
    import trimesh

    with atomic_path(path) as tmp:
        trimesh.PointCloud(points, colors=colours).export(tmp)
