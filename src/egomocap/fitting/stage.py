"""The 'fit' stage: bodies from keypoints.npz, cameras.npz and scene.npz of a run folder."""

from __future__ import annotations

import dataclasses
import functools
import logging
from pathlib import Path
from typing import Any

import numpy as np

from ..atomic import atomic_path, write_json
from ..config import FitConfig
from ..errors import EgomocapError, InputError
from ..types import BodySequence, Keypoints2D, metric_cameras, metric_plane
from ..progress import bar

log = logging.getLogger(__name__)


def make_body(cfg: FitConfig):
    import torch

    if cfg.body == "anny":
        from ..body.anny_body import AnnyBody

        return AnnyBody(torch.float32)
    if cfg.body == "smplx":
        from ..body.smplx_body import SmplxBody

        return SmplxBody(cfg.body_model_path, torch.float32)
    raise InputError(f"--body {cfg.body}: unknown body model; expected anny or smplx")


@functools.lru_cache(maxsize=4)
def body_named(model: str, model_path: str | None = None):
    """The body model of that name (and SMPL-X path), built once per process (6 s for anny here):
    the fits of several methods, and render, compare and export of one run, share it. A fit
    changes nothing in the model."""
    return make_body(FitConfig(body=model, body_model_path=model_path))


def usable_keypoints(kps: Keypoints2D, path) -> Keypoints2D:
    """``kps`` if it can be fitted: finite, and someone observed in some frame."""
    if not np.isfinite(kps.xyc).all():
        bad = np.flatnonzero(~np.isfinite(kps.xyc).all(axis=(1, 2)))
        raise InputError(f"{path}: keypoints hold NaN or infinite values (frames {bad[:5].tolist()}"
                         f"{'...' if len(bad) > 5 else ''}); fix or re-detect them")
    if not (kps.xyc[..., 2] > 0).any():
        raise InputError(f"{path}: no joint has a confidence above 0 in any of the {len(kps)} frames: "
                         "nobody to fit")
    return kps


def pinhole_keypoints(kps: Keypoints2D, cams) -> Keypoints2D:
    """``kps`` as the pinhole camera ``cams.K`` would see them: the lens distortion the camera
    stage estimated (``cams.dist``) taken out of every point, body, hands and face, so that the
    fit, which projects through ``K`` alone, matches them everywhere in the frame (a wide lens's
    barrel moves a point at the corner of a 640x360 frame by 40 px at k1 = -0.12)."""
    from ..projection import opencv_distortion, undistort_seen

    if not np.any(opencv_distortion(cams.dist)):
        return kps
    return dataclasses.replace(kps, xyc=undistort_seen(kps.xyc, cams.K, cams.dist),
                               face=None if kps.face is None else undistort_seen(kps.face, cams.K, cams.dist))


def frame_rate(ws) -> float | None:
    """The kept frames' rate: ``frames.npz``'s, or a synthetic run's own; None where neither says."""
    frames = ws.frames()
    if frames is not None:
        return float(frames.fps)
    fps = ((ws.saved_inputs or {}).get("synthetic") or {}).get("fps")
    return float(fps) if fps is not None else None


def run_fit(ws, cfg: FitConfig, *args, out_dir=None, with_people: bool = True) -> dict[str, Any]:
    """Fit and write ``fit/`` (or ``out_dir``, e.g. ``fit_em/`` to keep another method beside it).

    With people besides the partner (``--people``, :meth:`Workspace.people`) everyone is fitted
    together in one world (:func:`.optimise.run_together`: one S, one camera correction per
    frame); the partner's bodies stay ``bodies.npz``, each other person's is ``bodies_<id>.npz``.
    ``with_people`` False fits the partner alone whoever was detected (to compare)."""
    from .optimise import FitDivergedError, Fitter, run_together

    kps = usable_keypoints(ws.keypoints(), ws.keypoints_npz)
    lens = ws.cameras()
    scene = ws.scene()
    if len(kps) != len(lens):
        raise EgomocapError(f"{ws.keypoints_npz}: {len(kps)} frames, but {ws.cameras_npz} has {len(lens)}")
    # the fit sees the frames through a pinhole camera: the lens taken out of the keypoints
    kps = pinhole_keypoints(kps, lens)
    cams = dataclasses.replace(lens, dist=np.zeros(0))
    others = {}
    for tid, k in (ws.people() if with_people else {}).items():
        if not (k.xyc[..., 2] > 0).any():
            log.warning("%s: person %d was never detected; not fitted", ws.person_keypoints_npz(tid), tid)
        else:
            others[tid] = pinhole_keypoints(usable_keypoints(k, ws.person_keypoints_npz(tid)), lens)
    body = body_named(cfg.body, cfg.body_model_path)
    fps = frame_rate(ws) if cfg.motion_prior_file else None  # the learned motion prior's check
    fitter = Fitter(body, kps, cams, scene, cfg, fps)
    # the partner's height, where given, is the partner's alone
    fitters = [fitter] + [Fitter(body, k, cams, scene, dataclasses.replace(cfg, partner_height=None), fps)
                          for k in others.values()]
    bars: dict[str, Any] = {}

    def progress(stage, it, logs):
        if stage not in bars:
            total = next(s.iterations for s in fitter.stages() if s.name == stage)
            bars[stage] = bar(total=total, desc=f"fit:{stage}", leave=False)
        b = bars[stage]
        b.update(it + 1 - b.n)
        b.set_postfix({k: f"{v:.3g}" for k, v in logs.items() if k in ("total", "reprojection", "scale")})

    out = Path(out_dir) if out_dir is not None else ws.fit_dir
    try:
        run_together(fitters, progress)
    except FitDivergedError as e:
        # kept for inspection, never at the normal path: fit/diverged/ (or FIT_DIR/diverged/)
        where = out / "diverged"
        _write(ws, fitter.result(), kps, cams, cfg, fitter, diverged=True, out_dir=where)
        raise FitDivergedError(f"{ws.keypoints_npz}: {e}; the diverged state is in {where}") from None
    finally:
        for b in bars.values():
            b.close()
    for old in out.glob("bodies_[0-9]*.npz"):  # an earlier fit's other people
        old.unlink()
    people = {tid: _write_person(ws, f.result(), k, cams, cfg, f, out / ws.person_bodies_npz(tid).name)
              for (tid, k), f in zip(others.items(), fitters[1:])}
    return _write(ws, fitter.result(), kps, cams, cfg, fitter, out_dir=out, people=people)


def _write_person(ws, r, kps, cams, cfg, fitter, path: Path) -> dict[str, Any]:
    """One person's bodies (:func:`bodies_of`) at ``path`` and their world check."""
    seq, detected = bodies_of(r, kps, cams, cfg)
    path.parent.mkdir(parents=True, exist_ok=True)
    seq.save(path)
    world = world_check(r, kps, cfg, fitter, detected, path, ws.frames())
    return {"bodies": path.name, "frames_detected": int(detected.sum()), "filled_frames": int((~detected).sum()),
            "plausibility": world, "stature_m": float(fitter.body.stature(fitter.v.shape[:1].detach())[0])}


def bodies_of(r, kps, cams, cfg) -> tuple[BodySequence, np.ndarray]:
    """A fit's :class:`BodySequence` of one person, and the frames with their detections [T]."""
    from ..keypoints.head_pose import head_directions
    from .optimise import MIN_FOUND

    detected = (kps.xyc[..., 2] > 0).sum(1) >= MIN_FOUND
    # the intrinsics the fit used (it corrects the poses only)
    head = head_directions(kps.face, cams.K, r.world_from_cam, dist=cams.dist, frames=len(kps))
    seq = BodySequence(model=cfg.body, params=r.params, joints_world=r.joints_world, joints_cam=r.joints_cam,
                       keypoints_world=r.keypoints_world, joint_set=kps.joint_set, scale=r.scale,
                       frame_indices=kps.frame_indices, world_from_cam=r.world_from_cam, filled=~detected,
                       head_forward_world=head["head_forward_world"], looks_at_wearer_deg=head["looks_at_wearer_deg"],
                       **fitted_face(r))
    return seq, detected


def world_check(r, kps, cfg, fitter, detected, path, frames=None) -> dict[str, Any]:
    """:func:`.plausibility.check_world` of one person's fit, warned about when it fails or the
    partner jumps (``frames``: the run's kept frames, for their times; None: no jump check)."""
    from .plausibility import check_world

    scene = fitter.scene  # the one the fit used
    ground = None
    if scene is not None and scene.ground is not None:
        ground = metric_plane(scene.ground, r.scale)
    timed = frames is not None and len(frames) == len(kps)
    world = check_world(r.keypoints_world, kps.joint_set, detected, ground,
                        metric_cameras(r.world_from_cam, r.scale)[:, :3, 3],
                        metric=cfg.method in ("em+ec", "full"), times=frames.times if timed else None,
                        frame_indices=kps.frame_indices if timed else None)
    if not world["ok"]:
        log.warning("%s: the fitted world is not physically plausible: %s; likely wrong: %s (see the report's "
                    "world check)", path, "; ".join(world["problems"]), world["likely_cause"])
    for w in world.get("warnings", []):
        log.warning("%s: %s: the body's depth is likely wrong in those frames", path, w)
    return world


def _write(ws, r, kps, cams, cfg, fitter, diverged: bool = False, out_dir=None,
           people: dict[int, dict] | None = None) -> dict[str, Any]:
    out = Path(out_dir) if out_dir is not None else ws.fit_dir
    out.mkdir(parents=True, exist_ok=True)
    seq, detected = bodies_of(r, kps, cams, cfg)
    seq.save(out / "bodies.npz")
    world = None if diverged else world_check(r, kps, cfg, fitter, detected, out / "bodies.npz", ws.frames())
    summary = {"method": cfg.method, "scale": r.scale, "diverged": diverged, "wall_s": r.wall_s,
               # the two cues S came from (fitting.scale_prior): S from the partner's size ("contact"),
               # from the camera's height at eye level ("eye"), and the chance the camera is at eye level
               "scale_cues": fitter.scale_cues,
               # fitting.plausibility: upright partner, feet on the ground, camera at a person's height
               "plausibility": world, "filled_frames": int((~detected).sum()),
               # the people fitted besides the partner, in the same world (--people), by track id
               "people": {str(t): v for t, v in (people or {}).items()},
               "stages": {name: {"iterations": len(h) and h[-1]["iteration"] + 1, "final": h[-1] if h else {}}
                          for name, h in r.history.items()},
               "history": r.history}
    write_json(out / "summary.json", summary)
    plot_losses(r.history, out / "loss.png")
    return {"scale": r.scale, "method": cfg.method, "frames": len(kps), "filled_frames": int((~detected).sum()),
            "world_ok": None if world is None else world["ok"],
            "world_problems": None if world is None else world["problems"],
            **({"people": {str(t): {"filled_frames": v["filled_frames"], "world_ok": v["plausibility"]["ok"]}
                           for t, v in people.items()}} if people else {})}


def fitted_face(r) -> dict[str, np.ndarray]:
    """The fitted body's face points in the metric world, its head's forward direction and that
    direction's angle to the wearer's camera, per frame (``BodySequence``); empty for a body
    without face points."""
    from ..body.face_landmarks import face_forward
    from ..types import metric_cameras

    if r.face_cam is None:
        return {}
    cams = metric_cameras(r.world_from_cam, r.scale)
    R, c = cams[:, :3, :3], cams[:, :3, 3]
    face_world = np.einsum("tij,tnj->tni", R, r.face_cam) + c[:, None]
    fwd_cam = face_forward(r.face_cam)
    to_cam = -r.face_cam.mean(1)
    cos = (fwd_cam * to_cam).sum(-1) / np.linalg.norm(to_cam, axis=-1)
    return {"face_world": face_world, "body_head_forward_world": np.einsum("tij,tj->ti", R, fwd_cam),
            "body_looks_at_wearer_deg": np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))}


def plot_losses(history: dict[str, list[dict]], path, size=(640, 360)) -> None:
    """Total energy per stage against iteration, log scale, drawn with OpenCV (no plotting deps)."""
    import cv2

    w, h = size
    img = np.full((h, w, 3), 255, np.uint8)
    xs, ys = [], []
    off = 0
    for name, hist in history.items():
        for e in hist:
            xs.append(off + e["iteration"])
            ys.append(np.log10(max(e["total"], 1e-9)))
        off = (xs[-1] + 1) if xs else off
    if len(xs) >= 2:
        x0, x1, y0, y1 = min(xs), max(xs), min(ys), max(ys) + 1e-9
        pts = np.array([[40 + (x - x0) / max(x1 - x0, 1) * (w - 60), h - 30 - (y - y0) / (y1 - y0) * (h - 60)]
                        for x, y in zip(xs, ys)], np.int32)
        cv2.polylines(img, [pts], False, (200, 60, 0), 2)
        cv2.putText(img, f"log10 E: {y0:.2f} .. {y1:.2f}", (45, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1)
        cv2.putText(img, " | ".join(history), (45, h - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1)
    with atomic_path(path) as tmp:
        cv2.imwrite(str(tmp), img)
