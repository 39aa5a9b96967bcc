"""Detection rate and time per frame of the detect stage on a video (default: the pexels clip).

    python benchmarks/detect_speed.py [VIDEO] [--fps F]

Prints one table row per configuration: kept frames, frames with a detection, scan and
Holistic time per frame, and the stage's wall time.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from egomocap.config import RunConfig
from egomocap.stages import Inputs, run_stages
from egomocap.workspace import Workspace

DEFAULT = Path(__file__).resolve().parents[1].parent / "shared/data/video/pexels-walking-dynamic-5738706.mp4"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("video", nargs="?", type=Path, default=DEFAULT)
    ap.add_argument("--fps", type=float, default=None, help="kept frame rate (default: every frame)")
    args = ap.parse_args()
    rows = []
    for label, scan_every, max_people in (("scan every 3rd frame (default)", 3, 3), ("scan every frame", 1, 3),
                                          ("no scan (one person)", 1, 1)):
        cfg = RunConfig()
        cfg.video.fps = args.fps
        cfg.detect.scan_every, cfg.detect.max_people = scan_every, max_people
        with tempfile.TemporaryDirectory() as d:
            ws = Workspace(d)
            run_stages(ws, cfg, Inputs(video=args.video), until="frames")
            t0 = time.perf_counter()
            info = run_stages(ws, cfg, Inputs(video=args.video), until="detect")["detect"]["info"]
            wall = time.perf_counter() - t0
            tracks = json.loads((ws.root / "keypoints_tracks.json").read_text())
        rows.append((label, info["frames"], info["detected"], info.get("scan_ms_per_frame", 0.0),
                     info.get("keypoints_ms_per_frame", 0.0), wall, len(tracks["tracks"])))
    print(f"video: {args.video.name}, fps: {args.fps or 'all'}")
    print("| configuration | frames | detected | rate | scan ms/frame | holistic ms/frame | stage s | tracks |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r[0]} | {r[1]} | {r[2]} | {r[2] / r[1]:.1%} | {r[3]:.0f} | {r[4]:.0f} | {r[5]:.1f} | {r[6]} |")


if __name__ == "__main__":
    main()
