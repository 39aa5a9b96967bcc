"""The product's partner detection beside plain MediaPipe on every real clip in ../shared/data/video.

For each clip, the product's frames stage keeps its frames (default 10 fps, 960 px); on those same
frames this prints how often plain MediaPipe Pose finds a person (video mode, and image mode:
each frame alone), how often the product's detect stage finds the partner, how many of the
product's frames are on the person plain MediaPipe found (box IoU >= 0.3, where both found one),
and the detect stage's time per frame. The rule (issue 17): the product never below plain.

    python benchmarks/detect_real.py [--clips DIR] [--out DIR] [--max-frames N] [--fps F (0: every frame)]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from egomocap.config import RunConfig  # noqa: E402
from egomocap.keypoints.tracking import box_of, iou  # noqa: E402
from egomocap.native_log import native_stderr_to  # noqa: E402
from egomocap.stages import Inputs, run_stages  # noqa: E402
from egomocap.types import Frames, Keypoints2D  # noqa: E402
from egomocap.workspace import Workspace  # noqa: E402


def plain_pose(images: list[np.ndarray], static: bool) -> list[np.ndarray | None]:
    """Body keypoints [33, 3] (pixels, visibility) of plain MediaPipe Pose per image, or None."""
    import mediapipe as mp

    out = []
    with mp.solutions.pose.Pose(static_image_mode=static, model_complexity=1) as pose:
        for rgb in images:
            r = pose.process(rgb)
            if r.pose_landmarks is None:
                out.append(None)
                continue
            h, w = rgb.shape[:2]
            out.append(np.array([[lm.x * w, lm.y * h, lm.visibility] for lm in r.pose_landmarks.landmark]))
    return out


def measure(clip: Path, work: Path, max_frames: int | None, fps: float | None) -> dict:
    cfg = RunConfig()
    cfg.video.max_frames, cfg.video.fps = max_frames, fps
    ws = Workspace(work / clip.stem)
    run_stages(ws, cfg, Inputs(video=clip), until="frames")
    frames = Frames.load(ws.frames_npz)
    images = [cv2.cvtColor(cv2.imread(str(ws.frames_dir / p)), cv2.COLOR_BGR2RGB) for p in frames.paths]
    with native_stderr_to(ws.root / "plain_mediapipe.log"):  # MediaPipe's own lines, as the detect stage's
        video = plain_pose(images, static=False)
        image = plain_pose(images, static=True)
    t = time.perf_counter()
    run_stages(ws, cfg, Inputs(video=clip), until="detect", force=("detect",))
    wall = time.perf_counter() - t
    kps = Keypoints2D.load(ws.keypoints_npz)
    found = (kps.xyc[..., 2] > 0).any(1)
    same = both = 0
    for t_, p in enumerate(video):
        if p is None or not found[t_]:
            continue
        a, b = box_of(p), box_of(kps.xyc[t_, :33])
        if a is None or b is None:
            continue
        both += 1
        same += iou(a, b) >= 0.3
    info = json.loads((ws.root / "keypoints_tracks.json").read_text())
    return {"clip": clip.name, "frames": len(frames), "plain_video": sum(p is not None for p in video),
            "plain_image": sum(p is not None for p in image), "product": int(found.sum()),
            "same_person": f"{same}/{both}", "tracks": len(info.get("tracks", [])),
            "rule": info.get("rule", ""), "ms_per_frame": round(1000 * wall / len(frames))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clips", type=Path, default=ROOT.parent / "shared" / "data" / "video")
    ap.add_argument("--out", type=Path, default=None, help="keep the run folders here")
    ap.add_argument("--max-frames", type=int, default=None)
    ap.add_argument("--fps", type=float, default=None, help="kept frame rate (default: the product's; 0: every frame)")
    args = ap.parse_args()
    clips = sorted(p for p in args.clips.iterdir() if p.suffix.lower() in (".mp4", ".mov", ".avi"))
    pose2sim = args.clips.parent / "openpose_json" / "pose2sim_cam01.mp4"
    if pose2sim.exists():
        clips.append(pose2sim)
    work = args.out or Path(tempfile.mkdtemp(prefix="detect_real_"))
    fps = RunConfig().video.fps if args.fps is None else (args.fps or None)  # None: every frame
    rows = [measure(c, work, args.max_frames, fps) for c in clips]
    print("| clip | kept frames | plain MediaPipe, video mode | plain, image mode | product (partner) | "
          "product on plain's person | tracks | partner chosen by | detect ms/frame |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        ok = "" if r["product"] >= r["plain_video"] else " **below plain**"
        print(f"| {r['clip']} | {r['frames']} | {r['plain_video']} | {r['plain_image']} | {r['product']}{ok} | "
              f"{r['same_person']} | {r['tracks']} | {r['rule']} | {r['ms_per_frame']} |")
    print(f"\nrun folders in {work}")


if __name__ == "__main__":
    main()
