"""Sitting, leaning, steps through the whole pipeline: the dense scene (``sfm.dense: cpu``)
against the height field (``none``) (issue 19, acceptance 2).

    python benchmarks/furniture_pipeline.py [--out DIR] [--frames 30] [--only sitting ...]

Each furniture sequence (``synth/furniture.py``; the seat, the wall and the steps textured like
the rest of the rendered room) is rendered (cached in ``DIR/render``), then run as ``egomocap
run`` runs it, once with each scene: MediaPipe, the camera stage, the full fit. Per run: frames
detected and posed, the scale error and W-MPJPE (``egomocap eval``), the penetration of the
fitted contact vertices into the true solids (mm, mean over frames of the deepest; target <= 20)
and the fraction of the frames in contact (seated, leaning, on the steps) whose region is on its
surface, of the body as placed in its own SfM world (``eval/contact_metrics.py: scene_frame``);
how the cameras were posed (``sfm``, or a rotation-only world, where neither the scale error nor
the contact scores are given), the scene's faces from the dense step and the stage times.
Writes ``DIR/furniture_pipeline.json`` and ``.md``.
"""
import argparse
import json
import time
from pathlib import Path

import numpy as np

from egomocap.config import RunConfig
from egomocap.errors import EgomocapError
from egomocap.eval.contact_metrics import contact_held, fitted_contact_in_truth, penetration
from egomocap.eval.evaluate import evaluate_run
from egomocap.fitting.stage import make_body
from egomocap.stages import Inputs, run_stages
from egomocap.synth.furniture import Box
from egomocap.synth.pipeline_bench import rendered, spec_key
from egomocap.synth.sequence import SynthSpec
from egomocap.threads import use_threads
from egomocap.types import SceneMesh
from egomocap.workspace import Workspace

KINDS = [("sitting", 2.0), ("leaning", 2.0), ("steps", 3.5)]
SCENES = ("none", "cpu")


def run_one(spec: SynthSpec, out: Path, dense: str, body) -> dict:
    syn = rendered(spec, out / "render")
    cfg = RunConfig()
    cfg.video.fps = None
    cfg.sfm.threads = 1
    cfg.sfm.dense = dense
    ws = Workspace(out / "runs" / f"{spec_key(spec)}_{dense}")
    row = {"sequence": f"{spec.interaction} {spec.distance:g} m", "interaction": spec.interaction, "dense": dense}
    t0 = time.perf_counter()
    try:
        rep = run_stages(ws, cfg, Inputs(video=syn / "rgb", source_fps=spec.fps))
    except EgomocapError as e:
        return {**row, "failed": str(e).splitlines()[0][:160]}
    with np.load(syn / "gt.npz") as z:
        truth = {k: z[k] for k in z.files}
    m = evaluate_run(ws.root, syn / "gt.npz", write=False)
    bodies = ws.bodies()
    cw = fitted_contact_in_truth(bodies, truth, body)
    boxes = [Box.from_array(a) for a in truth["furniture_boxes"]]
    groups = body.contact_groups.numpy()
    cams, scene = ws.cameras(), SceneMesh.load(ws.scene_npz)
    dense_faces = int((scene.face_kind == SceneMesh.DENSE).sum()) if scene.face_kind is not None else 0
    mode = str(rep["sfm"].get("info", {}).get("mode", "sfm"))
    return {**row, "detected": float(rep["detect"].get("info", {}).get("detection_rate", np.nan)),
            "posed": float((cams.pose_source != "interpolated").mean()), "cameras by": mode, "W-MPJPE": m["W-MPJPE"],
            # a rotation world's cameras hardly move: no similarity to the truth's says the true S
            # (and no similarity of camera paths takes the body into the truth's world: no contact scores)
            "S err %": 100 * m["scale_error"] if mode == "sfm" else float("nan"),
            "penetr. mm": penetration(cw, boxes) if mode == "sfm" else float("nan"),
            "contact held": contact_held(cw, groups, truth["contact_label"], boxes) if mode == "sfm" else float("nan"),
            "dense faces": dense_faces,
            "sfm_s": float(rep["sfm"].get("wall_s", np.nan)), "fit_s": float(rep["fit"].get("wall_s", np.nan)),
            "wall_s": time.perf_counter() - t0}


COLS = [("detected", "{:.0%}"), ("posed", "{:.0%}"), ("cameras by", "{}"), ("W-MPJPE", "{:.0f}"), ("S err %", "{:.1f}"),
        ("penetr. mm", "{:.0f}"), ("contact held", "{:.2f}"), ("dense faces", "{:d}"), ("sfm_s", "{:.0f}"),
        ("fit_s", "{:.0f}")]


def table(rows: list[dict]) -> str:
    lines = ["| sequence | scene | " + " | ".join(c for c, _ in COLS) + " |", "|" + "---|" * (len(COLS) + 2)]
    for r in rows:
        if "failed" in r:
            lines.append(f"| {r['sequence']} | {r['dense']} | failed: {r['failed']} |" + " |" * (len(COLS) - 1))
            continue
        cells = ["–" if isinstance(r[c], float) and not np.isfinite(r[c]) else f.format(r[c]) for c, f in COLS]
        lines.append(f"| {r['sequence']} | {r['dense']} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=Path("furniture_pipeline_out"))
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--only", nargs="+", default=None, help="interactions to run (default: all three)")
    args = ap.parse_args()
    use_threads(2)
    body = make_body(RunConfig().fit)  # the model every run fits (the default's), posed again to score
    rows = []
    for k, (inter, d) in enumerate(KINDS):
        if args.only and inter not in args.only:
            continue
        spec = SynthSpec(interaction=inter, distance=d, frames=args.frames, seed=950 + k)
        for dense in SCENES:
            rows.append(run_one(spec, args.out, dense, body))
            print(table(rows[-1:]).splitlines()[-1], flush=True)
    md = table(rows)
    print("\n" + md)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "furniture_pipeline.json").write_text(json.dumps(rows, indent=1))
    (args.out / "furniture_pipeline.md").write_text(md)


if __name__ == "__main__":
    main()
