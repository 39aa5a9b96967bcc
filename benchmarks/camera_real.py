"""The product's camera stage beside plain pycolmap on every real clip in ../shared/data/video.

For each clip the product's frames (10 fps, 960 px, at most --max-frames) and detect stages run,
then its sfm stage; on the same frames plain pycolmap runs as a user of COLMAP alone would (SIFT,
no masks, one shared camera, incremental mapper), with sequential and with exhaustive matching.
Printed per clip: frames posed by each source (``cameras.npz: pose_source``), registered by
plain pycolmap, the SfM attempts the product made, the camera path's jitter (median
frame-to-frame acceleration of the camera centre, as a fraction of the median step), the focal
length (and its field of view), and the stage's time. With --fit the fit runs too and its world
check (upright partner, feet on the ground, camera height) and scale cues are printed.

    python benchmarks/camera_real.py [--clips DIR] [--out DIR] [--max-frames 30] [--fps 10] [--fit] [--only NAME]

"sfm s" is the whole camera stage; "dense s" the part of it that builds the dense scene mesh
(issue 19), "colmap s" COLMAP's features, matching and mapping in the kept attempt.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from egomocap.config import RunConfig, SfmConfig  # noqa: E402
from egomocap.errors import EgomocapError  # noqa: E402
from egomocap.scene.colmap_sfm import Attempt, run_colmap_isolated  # noqa: E402
from egomocap.scene.stage import attempt_outcomes  # noqa: E402
from egomocap.stages import Inputs, run_stages  # noqa: E402
from egomocap.types import CameraTrack, Frames  # noqa: E402
from egomocap.workspace import Workspace  # noqa: E402


def plain_pycolmap(ws: Workspace, matcher: str) -> int | str:
    frames = Frames.load(ws.frames_npz)
    work = ws.root / f"plain_{matcher}"
    try:
        out = run_colmap_isolated(ws.frames_dir, [str(p) for p in frames.paths], work,
                                  SfmConfig(matcher=matcher, mask_person=False, retry=False,
                                            max_features=8192), log_path=work / "colmap.log",
                                  attempt=Attempt(f"plain {matcher}", matcher=matcher, masks=False, plain=True,
                                                  budget=False))
    except EgomocapError as e:
        return "crash" if "crashed" in str(e) else "no model"
    return out.reconstruction.num_reg_images()


def jitter(world_from_cam: np.ndarray) -> float:
    c = world_from_cam[:, :3, 3]
    if len(c) < 3:
        return float("nan")
    step = np.median(np.linalg.norm(np.diff(c, axis=0), axis=1))
    acc = np.median(np.linalg.norm(np.diff(c, 2, axis=0), axis=1))
    return float(acc / step) if step > 0 else float("nan")


def measure(clip: Path, work: Path, max_frames: int, fit: bool, fps: float) -> dict:
    cfg = RunConfig()
    cfg.video.max_frames = max_frames
    cfg.video.fps = fps
    ws = Workspace(work / clip.stem)
    row: dict = {"clip": clip.name}
    run_stages(ws, cfg, Inputs(video=clip), until="detect")
    T = len(Frames.load(ws.frames_npz))
    row["frames"] = T
    t = time.perf_counter()
    try:
        run_stages(ws, cfg, Inputs(video=clip), until="fit" if fit else "sfm")
        row["error"] = ""
    except EgomocapError as e:
        row["error"] = str(e)[:160]
    row["sfm_s"] = ws.stage_status("sfm").get("wall_s") or round(time.perf_counter() - t, 1)
    report = json.loads((ws.sfm_dir / "report.json").read_text()) if (ws.sfm_dir / "report.json").exists() else {}
    row["dense_s"] = (report.get("dense") or {}).get("seconds", "")
    kept = [a for a in report.get("attempts", []) if a.get("name") == report.get("kept_attempt")]
    row["colmap_s"] = round(sum(v for k, v in kept[0].items() if k.endswith("_s")), 1) if kept else ""
    row["attempts"] = " / ".join(attempt_outcomes(report.get("attempts", [])))
    if ws.cameras_npz.exists() and ws.stage_status("sfm").get("status") == "done":
        cams = CameraTrack.load(ws.cameras_npz)
        src = getattr(cams, "pose_source", None)
        if src is None:
            src = np.where(cams.registered, "sfm", "interpolated")
        kinds, counts = np.unique(np.asarray(src).astype(str), return_counts=True)
        row["posed"] = ", ".join(f"{k} {c}" for k, c in zip(kinds, counts))
        row["jitter"] = round(jitter(cams.world_from_cam), 2)
        f = float(cams.K[0, 0])
        row["focal"] = f"{f:.0f} px ({np.degrees(2 * np.arctan(cams.image_size[0] / (2 * f))):.0f} deg)"
    else:
        row["posed"], row["jitter"], row["focal"] = "none", "", ""
    if fit and (ws.fit_dir / "summary.json").exists() and ws.stage_status("fit").get("status") == "done":
        s = json.loads(ws.fit_summary.read_text())
        w = s.get("plausibility") or {}
        row["world"] = "plausible" if w.get("ok") else "; ".join(w.get("problems", []))
        cues = s.get("scale_cues") or {}
        row["scale"] = f"S {s['scale']:.3g} (size {cues.get('contact') or float('nan'):.3g}, eye {cues.get('eye') or float('nan'):.3g})"
    row["plain_sequential"] = plain_pycolmap(ws, "sequential")
    row["plain_exhaustive"] = plain_pycolmap(ws, "exhaustive")
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clips", type=Path, default=ROOT.parent / "shared" / "data" / "video")
    ap.add_argument("--out", type=Path, default=None, help="keep the run folders here")
    ap.add_argument("--max-frames", type=int, default=30)
    ap.add_argument("--fps", type=float, default=10.0, help="kept frames per second (13.5 gives the pexels clip 100)")
    ap.add_argument("--fit", action="store_true", help="also fit, and print the world check and S")
    ap.add_argument("--only", default=None, help="only clips whose name contains this")
    args = ap.parse_args()
    clips = sorted(p for p in args.clips.iterdir() if p.suffix.lower() in (".mp4", ".mov", ".avi"))
    pose2sim = args.clips.parent / "openpose_json" / "pose2sim_cam01.mp4"
    if pose2sim.exists():
        clips.append(pose2sim)
    if args.only:
        clips = [c for c in clips if args.only in c.name]
    work = args.out or Path(tempfile.mkdtemp(prefix="camera_real_"))
    rows = []
    for c in clips:
        rows.append(measure(c, work, args.max_frames, args.fit, args.fps))
        print(json.dumps(rows[-1]), flush=True)
    print("\n| clip | frames | posed by | plain pycolmap seq / exh | product attempts (registered) | jitter | focal "
          "| sfm s | colmap s | dense s |" + (" world check | S |" if args.fit else "") + " stopped with |")
    print("|---|---|---|---|---|---|---|---|---|---|" + ("---|---|" if args.fit else "") + "---|")
    for r in rows:
        print(f"| {r['clip']} | {r['frames']} | {r['posed']} | {r['plain_sequential']} / {r['plain_exhaustive']} | "
              f"{r['attempts']} | {r['jitter']} | {r['focal']} | {r['sfm_s']} | {r['colmap_s']} | {r['dense_s']} |"
              + (f" {r.get('world', '')} | {r.get('scale', '')} |" if args.fit else "") + f" {r['error']} |")
    print(f"\nrun folders in {work}")


if __name__ == "__main__":
    main()
