"""The pipeline's stages and the resume logic of ``egomocap run``.

Each stage reads earlier stages' files from the run folder and writes its own. Its fingerprint
hashes its config section, its external inputs and the fingerprints of the stages it reads, so
changing an option re-runs that stage and everything downstream, and nothing else.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import cv2
import numpy as np

from .atomic import atomic_path
from .config import RunConfig
from .errors import EgomocapError
from .io.video import iter_frames
from .types import Frames
from .workspace import STAGES, Workspace, file_fingerprint, fingerprint
from .progress import bar, check_interrupted

log = logging.getLogger(__name__)


@dataclass
class Inputs:
    """What the user handed to ``run``: the video and optional replacements for stages."""

    video: Path
    keypoints: str | None = None  # "openpose:DIR" or a keypoints.npz
    colmap_model: Path | None = None
    scene_mesh: Path | None = None
    source_fps: float | None = None
    trajectory: Path | None = None  # a headset's camera trajectory (TUM or Aria MPS) instead of SfM

    def to_dict(self) -> dict[str, Any]:
        return {k: (str(v) if isinstance(v, Path) else v) for k, v in dataclasses.asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Inputs":
        paths = {"video", "colmap_model", "scene_mesh", "trajectory"}
        return cls(**{k: (Path(v) if k in paths and v is not None else v) for k, v in d.items()})


# -- stage bodies ----------------------------------------------------------------------------

def extract_frames(ws: Workspace, cfg: RunConfig, inputs: Inputs) -> dict[str, Any]:
    """Decode, subsample and downscale the video into ``frames/``."""
    ws.frames_dir.mkdir(parents=True, exist_ok=True)
    indices, times, paths = [], [], []
    scale, size = 1.0, None
    for idx, t, img, scale in bar(iter_frames(inputs.video, cfg.video.fps, cfg.video.max_size,
                                               cfg.video.max_frames, inputs.source_fps),
                                   desc="frames", unit="frame", leave=False):
        name = f"{idx:06d}.jpg"
        with atomic_path(ws.frames_dir / name) as tmp:
            if not cv2.imwrite(str(tmp), img, [cv2.IMWRITE_JPEG_QUALITY, 95]):
                raise EgomocapError(f"{ws.frames_dir / name}: could not write the frame")
        indices.append(idx)
        times.append(t)
        paths.append(name)
        size = (img.shape[1], img.shape[0])
    from .io.video import probe

    info = probe(inputs.video)
    src_fps = inputs.source_fps if inputs.source_fps is not None else info.fps  # NaN: image folder
    kept_fps = (cfg.video.fps if cfg.video.fps is not None and np.isfinite(src_fps)
                and cfg.video.fps < src_fps else src_fps)
    frames = Frames(frame_indices=indices, times=times, paths=paths, image_size=size,
                    fps=float(kept_fps), source_fps=float(src_fps), scale=float(scale),
                    source=str(inputs.video))
    frames.save(ws.frames_npz)
    return {"frames": len(frames), "image_size": list(size), "fps": frames.fps}


def _detect(ws: Workspace, cfg: RunConfig, inputs: Inputs) -> dict[str, Any]:
    from .keypoints.stage import run_detect

    return run_detect(ws, cfg.detect, inputs.keypoints)


def _sfm(ws: Workspace, cfg: RunConfig, inputs: Inputs) -> dict[str, Any]:
    from .scene.stage import run_sfm

    return run_sfm(ws, cfg.sfm, inputs.colmap_model, inputs.scene_mesh, inputs.trajectory)


def _fit(ws: Workspace, cfg: RunConfig, inputs: Inputs) -> dict[str, Any]:
    from .fitting.stage import run_fit

    return run_fit(ws, cfg.fit)


STAGE_FUNCS: dict[str, Callable[[Workspace, RunConfig, Inputs], dict[str, Any]]] = {
    "frames": extract_frames,
    "detect": _detect,
    "sfm": _sfm,
    "fit": _fit,
}


def stage_fingerprints(cfg: RunConfig, inputs: Inputs) -> dict[str, str]:
    """Fingerprint of every stage, chained through the stages it reads."""
    ext = lambda p: file_fingerprint(p) if p is not None and Path(p).exists() else str(p)  # noqa: E731
    fps: dict[str, str] = {}
    fps["frames"] = fingerprint("frames", dataclasses.asdict(cfg.video), ext(inputs.video),
                                inputs.source_fps)
    kp_src = inputs.keypoints
    if kp_src and kp_src.startswith("openpose:"):
        kp_src = "openpose:" + ext(kp_src.split(":", 1)[1])
    fps["detect"] = fingerprint("detect", dataclasses.asdict(cfg.detect), fps["frames"], kp_src)
    # the thread count changes how fast COLMAP runs, not what it is asked to compute: a batch that
    # gives each clip fewer cores must not redo a finished SfM
    sfm_cfg = {k: v for k, v in dataclasses.asdict(cfg.sfm).items() if k != "threads"}
    fps["sfm"] = fingerprint("sfm", sfm_cfg, fps["frames"],
                             fps["detect"],  # people masks, and the partner's ground where SfM has none
                             ext(inputs.colmap_model), ext(inputs.scene_mesh), ext(inputs.trajectory))
    fps["fit"] = fingerprint("fit", dataclasses.asdict(cfg.fit), fps["detect"], fps["sfm"])
    return fps


def given_fingerprints(ws: Workspace, cfg: RunConfig, given: tuple[str, ...]) -> dict[str, str]:
    """Fingerprints where the stages in ``given`` were not run but their files brought (a
    synthetic sequence, keypoints and cameras from elsewhere): each such stage's is its files'
    own, and the later stages chain on them as usual."""
    fps: dict[str, str] = {}
    for s in given:
        fps[s] = fingerprint(s, "given", [file_fingerprint(p) for p in ws.outputs(s) if p.exists()])
    fps.setdefault("frames", fingerprint("frames", "none"))
    fps.setdefault("detect", fingerprint("detect", dataclasses.asdict(cfg.detect), fps["frames"]))
    fps.setdefault("sfm", fingerprint("sfm", fps["frames"], fps["detect"]))
    fps["fit"] = fingerprint("fit", dataclasses.asdict(cfg.fit), fps["detect"], fps["sfm"])
    return fps


def run_stages(ws: Workspace, cfg: RunConfig, inputs: Inputs | None, force: tuple[str, ...] = (),
               until: str | None = None, given: tuple[str, ...] = ()) -> dict[str, dict[str, Any]]:
    """Run every stage up to ``until`` in order, skipping the ones already done.

    A stage whose status is "done" with an unchanged fingerprint is skipped. Once one stage
    runs, every later stage runs too, since it reads that stage's new files; ``force`` names
    stages to redo regardless. ``given`` names stages whose files were brought rather than made
    (``inputs`` is then None): they are recorded as given and never run; the fit of a synthetic
    sequence runs this way.
    """
    for s in force:
        if s not in STAGES:
            raise EgomocapError(f"--force {s}: unknown stage; stages are {', '.join(STAGES)}")
    if given:
        for s in given:
            if not any(p.exists() for p in ws.outputs(s)) and s != "frames":
                raise EgomocapError(f"{ws.root}: no {ws.outputs(s)[0].name}; the '{s}' stage's files are needed")
        ws.set_config(cfg.to_dict(), ws.saved_inputs or {})
        fps = given_fingerprints(ws, cfg, given)
    else:
        ws.set_config(cfg.to_dict(), inputs.to_dict())
        fps = stage_fingerprints(cfg, inputs)
    report: dict[str, dict[str, Any]] = {}
    redo_rest = False
    for stage in STAGES:
        fp = fps[stage]
        if stage in given:
            if ws.stage_status(stage).get("fingerprint") != fp:
                ws.mark_given(stage, fp)
            report[stage] = {**ws.stage_status(stage), "status": "given"}
            if stage == until:
                break
            continue
        if not redo_rest and stage not in force and ws.is_done(stage, fp):
            log.info("%s: done, skipped", stage)
            report[stage] = {**ws.stage_status(stage), "status": "skipped"}
        else:
            redo_rest = True  # everything after a re-run stage reads new files
            check_interrupted()  # a Ctrl-C swallowed on its way (progress.catch_interrupts)
            log.info("%s: running", stage)
            ws.mark_running(stage, fp)
            t0 = time.perf_counter()
            try:
                info = STAGE_FUNCS[stage](ws, cfg, inputs)
            except EgomocapError as e:
                ws.mark_failed(stage, fp, str(e))
                raise
            except BaseException as e:
                ws.mark_failed(stage, fp, f"{type(e).__name__}: {e}")
                raise
            wall = time.perf_counter() - t0
            ws.mark_done(stage, fp, wall, info)
            for later in STAGES[STAGES.index(stage) + 1:]:  # they read this stage's old files
                if ws.stage_status(later):
                    ws.invalidate(later)
            report[stage] = {"status": "done", "wall_s": wall, "info": info}
        if stage == until:
            break
    return report
