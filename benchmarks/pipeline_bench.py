"""The whole pipeline on rendered synthetic sequences: detection, SfM and the full fit, scored in 3D.

    python benchmarks/pipeline_bench.py [--out DIR] [--frames N]

For each interaction it renders a seeded sequence (``synth --render``), runs ``egomocap run`` on
the frames and ``eval`` against the truth, and prints one table row: detection and registration
rates, camera error after a similarity alignment, and the fit's metrics. A sequence whose SfM
fails is reported as such (the run stops before the fit), not dropped.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

SUITE = [("touring", 2.5), ("jogging", 3.0), ("throw_catch", 3.0), ("greeting", 2.0)]


def main() -> None:
    from egomocap.config import RunConfig
    from egomocap.errors import EgomocapError
    from egomocap.eval.evaluate import evaluate_run
    from egomocap.eval.metrics import similarity_through_cameras
    from egomocap.stages import Inputs, run_stages
    from egomocap.synth.run_folder import write_synthetic_run
    from egomocap.synth.sequence import SynthSpec
    from egomocap.types import CameraTrack
    from egomocap.workspace import Workspace

    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--frames", type=int, default=30)
    args = ap.parse_args()
    root = args.out or Path(tempfile.mkdtemp(prefix="pipeline_bench_"))
    rows = []
    for k, (interaction, distance) in enumerate(SUITE):
        spec = SynthSpec(interaction=interaction, distance=distance, frames=args.frames, seed=100 + k)
        t0 = time.perf_counter()
        syn_ws, seq = write_synthetic_run(root / f"{interaction}_syn", spec, render=True)
        cfg = RunConfig()
        cfg.video.fps = None
        ws = Workspace(root / f"{interaction}_run")
        row = {"sequence": f"{interaction} {distance} m"}
        try:
            rep = run_stages(ws, cfg, Inputs(video=syn_ws.root / "rgb", source_fps=spec.fps))
            row.update(det=rep["detect"]["info"]["detection_rate"], reg=rep["sfm"]["info"]["registration_rate"])
            cams = CameraTrack.load(ws.cameras_npz)
            gt = seq.gt["world_from_cam"]
            s, R, t = similarity_through_cameras(cams.world_from_cam, gt)
            c = s * cams.world_from_cam[:, :3, 3] @ R.T + t
            row["cam_cm"] = 100 * float(np.linalg.norm(c - gt[:, :3, 3], axis=1).mean())
            from scipy.spatial.transform import Rotation

            rel = [Rotation.from_matrix(R @ e[:3, :3] @ g[:3, :3].T).magnitude() for e, g in zip(cams.world_from_cam, gt)]
            row["rot_deg"] = float(np.degrees(np.median(rel)))
            row["mode"] = rep["sfm"]["info"].get("mode", "sfm")
            import json

            w = json.loads((ws.fit_dir / "summary.json").read_text()).get("plausibility") or {}
            row["world"] = "plausible" if w.get("ok") else "; ".join(w.get("problems", []))
            row.update(evaluate_run(ws.root, syn_ws.root / "gt.npz"))
        except EgomocapError as e:
            info = ws.stage_status("detect").get("info", {})
            row.update(det=info.get("detection_rate", float("nan")), reg=float("nan"), failed=str(e)[:80])
        row["wall_s"] = time.perf_counter() - t0
        rows.append(row)
        print(row, flush=True)
    print(f"\nrendered synthetic sequences, {args.frames} frames at 10 fps, whole pipeline (full method); {root}")
    print("| sequence | detected | posed | cameras by | camera err cm | rotation err deg | W-MPJPE mm | MPJPE mm | "
          "PA-MPJPE mm | PJE-U px | scale err | world check | wall s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        if "failed" in r:
            print(f"| {r['sequence']} | {r['det']:.0%} | failed: {r['failed']} | | | | | | | | | | {r['wall_s']:.0f} |")
            continue
        # in a rotation-only world the cameras hardly move, so no camera similarity fixes the
        # truth's scale: the world error says how metric it is
        scale = f"{r['scale_error']:.3f}" if r["mode"] == "sfm" else "n/a (no baseline)"
        print(f"| {r['sequence']} | {r['det']:.0%} | {r['reg']:.0%} | {r['mode']} | {r['cam_cm']:.1f} | {r['rot_deg']:.2f} | "
              f"{r['W-MPJPE']:.0f} | {r['MPJPE']:.0f} | {r['PA-MPJPE']:.0f} | {r['PJE-U']:.1f} | {scale} | "
              f"{r['world']} | {r['wall_s']:.0f} |")


if __name__ == "__main__":
    main()
