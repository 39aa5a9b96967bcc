"""``egomocap demo``: the built-in job of the Quickstart.

1. Builds a synthetic egocentric sequence with 3D truth (walking side by side, 2.5 m, 30 frames
   at 10 fps) and renders it: textured ground, walls and crates, and the lit partner
   (``DIR/synthetic/``: ``rgb/``, ``gt.npz``).
2. Runs the whole pipeline on the rendered frames into ``DIR``: frames, MediaPipe keypoints,
   COLMAP cameras and scene, and the full method's fit; and the per-frame baseline ``em`` into
   ``DIR/fit_em/`` for comparison.
3. Evaluates both against the truth, renders (overlay, world, side by side, rerun file),
   exports, and writes ``report.html`` / ``report.md``, with the paper-style table of the four
   methods on the same sequence at the keypoint level (the truth's keypoints with detector-like
   noise) for the effect of each term without detector and SfM error.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import typer

from .config import FitConfig, RunConfig
from .eval.evaluate import evaluate_result
from .synth.bench import METHOD_ROWS, table_markdown
from .synth.run_folder import write_synthetic_run
from .synth.sequence import SynthSpec

# 2.5 m rather than closer: at 1.5 m side by side the partner fills the frame and MediaPipe's
# detections fail grossly in some frames (measured: core-joint error 90th percentile 206 px at
# 1.5 m, 8.6 px at 2.5 m; median 11.8 and 4.0 px), which would make the demo about the detector.
DEMO_SPEC = SynthSpec(interaction="touring", distance=2.5, frames=30, scene_scale=0.5, seed=7)


def keypoint_level_table(body, seq) -> list[dict]:
    """The four methods on the sequence's synthetic keypoints and noisy cameras (no detector/SfM)."""
    from .fitting.optimise import Fitter

    base = Fitter(body, seq.keypoints, seq.cameras, seq.scene, FitConfig(method="em"))
    base.run_stage(base.stages()[0])
    rows = []
    for method, label in METHOD_ROWS:
        r = base.branch(method, seq.cameras).run()
        m = evaluate_result(r, seq.gt, DEMO_SPEC.image_size)
        rows.append({"method": method, "label": label, **m})
    return rows


def run_demo(out: Path) -> dict:
    import torch

    from .body.anny_body import AnnyBody
    from .eval.evaluate import evaluate_run
    from .export.run_export import export_run
    from .fitting.stage import run_fit
    from .stages import Inputs, run_stages
    from .viz.report import write_report
    from .viz.run_render import render_run
    from .workspace import Workspace

    out = Path(out)
    body = AnnyBody(torch.float32)
    syn = out / "synthetic"
    typer.echo(f"rendering a synthetic sequence ({DEMO_SPEC.interaction}, {DEMO_SPEC.distance} m, "
               f"{DEMO_SPEC.frames} frames) into {syn}")
    _, seq = write_synthetic_run(syn, DEMO_SPEC, body, render=True)
    cfg = RunConfig()
    cfg.video.fps = None
    ws = Workspace(out)
    typer.echo("running detection, SfM and the fit on the rendered frames")
    report = run_stages(ws, cfg, Inputs(video=syn / "rgb", source_fps=DEMO_SPEC.fps))
    run_fit(ws, dataclasses.replace(cfg.fit, method="em"), out_dir=ws.root / "fit_em")
    full = evaluate_run(ws.root, syn / "gt.npz")
    em = evaluate_run(ws.root, syn / "gt.npz", fit_dir="fit_em", write=False)
    render_run(ws.root, compare=["fit_em"])
    export_run(ws.root)
    rows = keypoint_level_table(body, seq)
    det, sfm = report["detect"]["info"], report["sfm"]["info"]
    summary = ("| | em (per frame) | full (contact + temporal) |\n|---|---|---|\n"
               + "".join(f"| {k} | {em[k]:.3g} | {full[k]:.3g} |\n" for k in ("W-MPJPE", "MPJPE", "PA-MPJPE",
                                                                       "PJE-U", "smoothness", "scale_error")))
    text = (f"Synthetic {DEMO_SPEC.interaction} at {DEMO_SPEC.distance} m, {DEMO_SPEC.frames} rendered frames "
            f"(`synthetic/rgb/`). Detection found the partner in {det['detected']}/{det['frames']} frames; "
            f"COLMAP registered {sfm['registered']}/{DEMO_SPEC.frames} frames "
            f"({sfm['reprojection_error_px']:.2f} px).\n\nThe whole pipeline against the truth "
            f"(mm, px, mm/frame², fraction):\n\n{summary}\nThe four methods at the keypoint level "
            f"(the truth's keypoints with detector-like noise, SfM-like camera noise):\n\n{table_markdown(rows)}\n"
            "The paper's numbers are for its real EgoMoCap videos, shown for the direction of each effect only. "
            "Videos are in `render/` (`compare_chase.mp4`: em beside full), exports in `export/`.\n")
    write_report(ws.root, text)
    typer.echo(text)
    typer.echo(f"wrote {ws.root}/report.html, report.md, fit/, fit_em/, render/, export/, eval.json")
    return {"rows": rows, "full": full, "em": em}
