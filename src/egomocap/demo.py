"""``egomocap demo``: the built-in job of the Quickstart.

Builds a synthetic greeting sequence with 3D truth (keypoint level: the rendered-RGB path with
the real detector and SfM is issue 7's remaining part), fits it with the paper's full method and
with the per-frame baseline, evaluates both against the truth and writes ``report.md``.
"""

from __future__ import annotations

from pathlib import Path

import typer

from .atomic import write_json
from .config import FitConfig
from .eval.evaluate import evaluate
from .synth.bench import METHOD_ROWS, table_markdown
from .synth.run_folder import write_synthetic_run
from .synth.sequence import SynthSpec

DEMO_SPEC = SynthSpec(interaction="greeting", distance=1.5, frames=30, scene_scale=0.5, seed=7)


def run_demo(out: Path) -> dict:
    import torch

    from .body.anny_body import AnnyBody
    from .fitting.optimise import Fitter
    from .fitting.stage import _write

    body = AnnyBody(torch.float32)
    ws, seq = write_synthetic_run(out, DEMO_SPEC, body)
    typer.echo(f"synthetic sequence: {DEMO_SPEC.frames} frames, {seq.keypoints.partial.mean():.0%} partial, "
               f"true scale {DEMO_SPEC.scene_scale}")
    base = Fitter(body, seq.keypoints, seq.cameras, seq.scene, FitConfig(method="em"))
    base.run_stage(base.stages()[0])
    rows, results = [], {}
    for method, label in METHOD_ROWS:
        f = base.branch(method, seq.cameras)
        r = f.run()
        results[method] = r
        m = evaluate({"keypoints_cam": r.keypoints_cam, "keypoints_world": r.keypoints_world,
                      "world_from_cam": r.world_from_cam, "scale": r.scale}, seq.gt, DEMO_SPEC.image_size)
        rows.append({"method": method, "label": label, **m})
        typer.echo(f"{label:28s} S = {r.scale:.3f}  W-MPJPE {m['W-MPJPE']:.0f} mm  PJE-U {m['PJE-U']:.1f} px")
        if method == "em":  # kept beside the full fit for the side-by-side render
            _write(ws, r, seq.keypoints, f.cfg, f, out_dir=ws.root / "fit_em")
        if method == "full":
            f.cfg.method = "full"
            _write(ws, r, seq.keypoints, f.cfg, f)
            write_json(ws.root / "eval.json", m)
    from .export.run_export import export_run
    from .viz.report import write_report
    from .viz.run_render import render_run

    render_run(ws.root, compare=["fit_em"])
    export_run(ws.root)
    table = table_markdown(rows)
    write_report(ws.root, "Synthetic greeting, keypoint level, true scale "
                 f"S = {DEMO_SPEC.scene_scale}. The four methods against the truth:\n\n{table}\n"
                 "The paper's numbers are for its real EgoMoCap videos, shown for the direction of each "
                 "effect only. Below: the full method's fit (videos in `render/`, exports in `export/`: "
                 "`motion.glb`, `motion.bvh`, `scene.ply`, `params.npz`).\n")
    typer.echo(table)
    typer.echo(f"wrote {ws.root}/report.html, report.md, fit/, render/, export/, eval.json")
    return {"rows": rows}
