"""The camera stage for every head motion, on rendered sequences with their true cameras.

    python benchmarks/camera_motion.py [--out DIR] [--frames N] [--only MOTION ...] [--no-fit] [--camera-effects]

For each wearer motion (``synth/wearer.py``: walking, standing still, standing and turning the
head up to +-60 deg at up to 300 deg/s, sitting, walk-stop-look-walk) it renders a seeded
sequence, runs ``egomocap run`` on the frames (detection, cameras, the full fit) and prints one
row: the frames posed and by what, the rotation error (median, deg) and camera-centre error after
a similarity alignment (cm, and as a share of the true path), the sfm stage's time, and the fit's
W-MPJPE and scale error. ``--camera-effects`` renders the frames through a headset's camera
(``synth/camera_effects.py``: motion blur, a barrel lens, exposure drift, noise, JPEG) and adds
the lens the camera stage estimated beside the true one. Issue 16's targets: >=95% posed, rotation <=1 deg, centre <=3% of the
path (<=5 cm when the path is under 1 m), and a fit for every motion.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np

# (row, partner's interaction, wearer motion, partner distance m)
MOTIONS = [("walking", "touring", "interaction", 2.5), ("standing", "greeting", "standing", 2.0),
           ("turning", "greeting", "turning", 2.0), ("sitting", "throw_catch", "sitting", 2.5),
           ("walk_stop_look", "touring", "walk_stop_look", 2.5),
           # round a standing partner, loop after loop: the long-clip row (--frames 600 and more)
           ("orbiting", "greeting", "orbiting", 2.5)]


def main() -> None:
    from egomocap.config import RunConfig
    from egomocap.errors import EgomocapError
    from egomocap.eval.evaluate import evaluate_run
    from egomocap.eval.metrics import camera_errors
    from egomocap.stages import Inputs, run_stages
    from egomocap.synth.camera_effects import HEADSET
    from egomocap.synth.pipeline_bench import rendered
    from egomocap.synth.sequence import SynthSpec
    from egomocap.types import metric_cameras
    from egomocap.workspace import Workspace

    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--only", nargs="*", default=None)
    ap.add_argument("--no-fit", action="store_true", help="cameras only: detection and sfm")
    ap.add_argument("--motions", default=None, help="a folder of BVH clips that move the partner "
                    "(e.g. ../shared/data/mocap/bandai1); default: the procedural motions")
    ap.add_argument("--camera-effects", action="store_true", help="render through a headset's camera "
                    "(motion blur, barrel lens, exposure, noise, JPEG)")
    ap.add_argument("--scene-photos", default=None, help="a folder of photographs whose mosaics texture the scene "
                    "(e.g. ../shared/data/sfm/sacre_coeur); default: dead-leaves noise")
    args = ap.parse_args()
    root = args.out or Path(tempfile.mkdtemp(prefix="camera_motion_"))
    rows = []
    for k, (name, interaction, wearer, distance) in enumerate(MOTIONS):
        if args.only and name not in args.only:
            continue
        spec = SynthSpec(interaction=interaction, distance=distance, frames=args.frames, seed=300 + k, wearer=wearer,
                         motions=args.motions, camera_effects=args.camera_effects,
                         scene_photos=args.scene_photos)
        syn = rendered(spec, root / "render")  # rendered once per spec
        gt = dict(np.load(syn / "gt.npz"))
        cfg = RunConfig()
        cfg.video.fps = None
        ws = Workspace(root / f"{name}_run")
        row = {"motion": name}
        t0 = time.perf_counter()
        try:
            rep = run_stages(ws, cfg, Inputs(video=syn / "rgb", source_fps=spec.fps),
                             until="sfm" if args.no_fit else None)
            cams = ws.cameras()
            row["posed"] = float((cams.pose_source != "interpolated").mean())
            row["sources"] = ", ".join(f"{s} {n}" for s, n in Counter(cams.pose_source.tolist()).most_common())
            row["sfm_s"] = rep["sfm"].get("wall_s", float("nan"))
            row["k1"] = float(cams.dist[0]) if len(cams.dist) else 0.0
            row["focal"] = float(cams.K[0, 0])
            S = 1.0
            if not args.no_fit:
                S = float(ws.fit_summary_of("fit")["scale"])
                row.update(evaluate_run(ws.root, syn / "gt.npz"))
            row.update(camera_errors(metric_cameras(cams.world_from_cam, S), gt["world_from_cam"]))
        except EgomocapError as e:
            row["failed"] = str(e)[:100]
        row["wall_s"] = time.perf_counter() - t0
        rows.append(row)
        print(row, flush=True)
    partner = f"partner moved by {args.motions}" if args.motions else "procedural partner"
    lens = (f"through a headset's camera (true focal {SynthSpec().focal:.0f} px, k1 {HEADSET.k1})" if args.camera_effects
            else f"pinhole renders (true focal {SynthSpec().focal:.0f} px, k1 0)")
    scene = f"scene textured from {args.scene_photos}" if args.scene_photos else "dead-leaves scene"
    print(f"\nrendered wearer motions, {args.frames} frames at 10 fps, {partner}, {lens}, {scene}, "
          "whole pipeline (full method); "
          f"{root}")
    print("| wearer motion | posed | posed by | rotation err deg | centre err cm | of path | path m | focal px | k1 | sfm s | "
          "W-MPJPE mm | scale err | foot slide mm/frame (truth) | wall s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        if "failed" in r:
            print(f"| {r['motion']} | failed: {r['failed']} | | | | | | | | | | | | {r['wall_s']:.0f} |")
            continue
        # a rotation world's cameras hardly move, so no similarity through them says the true S
        scale = f"{r['scale_error']:.3f}" if r["sources"].startswith("sfm") and "scale_error" in r else "n/a"
        fit = (f"{r['W-MPJPE']:.0f} | {scale} | {r['stance_slide']:.0f} ({r['gt_stance_slide']:.0f})"
               if "W-MPJPE" in r else "- | - | -")
        print(f"| {r['motion']} | {r['posed']:.0%} | {r['sources']} | {r['rot_deg']:.2f} | {r['centre_cm']:.1f} | "
              f"{r['centre_of_path']:.1%} | {r['path_m']:.2f} | {r['focal']:.0f} | {r['k1']:.3f} | {r['sfm_s']:.0f} | {fit} | "
              f"{r['wall_s']:.0f} |")


if __name__ == "__main__":
    main()
