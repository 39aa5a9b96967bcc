"""Sitting on a bench, leaning on a wall, walking up steps: the fit with the furniture in its
scene against the ground alone (issue 19, acceptance 2, at the keypoint level).

    python benchmarks/furniture_contact.py [--seeds 2] [--frames 40] [--starts 1] [--quick] [--out DIR]

Keypoint-level sequences of the furniture interactions (``synth/furniture.py``), other seeds and
scene scales. Each is fitted by the full method twice: with the scene the dense step gives when
it sees the furniture (the true boxes as mesh, ``Sequence.scene``), and with the ground alone,
what the height field knows (``sequence.scene_without_furniture``). Per sequence and per
interaction: W-MPJPE and MPJPE (mm), |S error| (%), penetration (the deepest contact vertex
inside the ground or furniture, mean over frames, mm; target <= 20) and the fraction of the
frames in contact (seated, leaning, on the steps) whose labelled region is on its surface, both
of the body as placed in its own scene (``eval/contact_metrics.py: scene_frame``). With
``--starts N`` each fit runs from N starts a micrometre apart (``synth.bench.jitter_start``): the
means are over them, and beneath them the standard deviation over the starts of each
interaction's mean, the size a difference must exceed to mean anything. Writes
``DIR/furniture_contact.json`` and ``.md``.
"""
import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from egomocap.body.anny_body import AnnyBody
from egomocap.config import FitConfig
from egomocap.eval.contact_metrics import contact_held, penetration, scene_frame
from egomocap.eval.evaluate import evaluate_result
from egomocap.fitting.optimise import Fitter
from egomocap.synth.bench import jitter_start, quick_config
from egomocap.synth.furniture import Box
from egomocap.synth.sequence import SynthSpec, make_sequence, scene_without_furniture

KINDS = [("sitting", 2.0), ("leaning", 2.0), ("steps", 3.5)]
SCENES = ("ground only", "with furniture")
COLS = ["W-MPJPE", "MPJPE", "S err %", "penetr. mm", "contact held"]


def score(fitter: Fitter, r, seq) -> dict:
    gt = seq.gt
    m = evaluate_result(r, gt, seq.spec.image_size)
    with torch.no_grad():
        cw = scene_frame(fitter.state().contact_world.double().numpy(), r.scale, r.world_from_cam, gt["world_from_cam"])
    boxes = [Box.from_array(a) for a in gt["furniture_boxes"]]
    groups = fitter.body.contact_groups.numpy()
    return {"W-MPJPE": m["W-MPJPE"], "MPJPE": m["MPJPE"], "S err %": 100 * m["scale_error"],
            "penetr. mm": penetration(cw, boxes), "contact held": contact_held(cw, groups, gt["contact_label"], boxes)}


def table(rows: list[dict], key: str) -> str:
    lines = [f"| {key} | scene | " + " | ".join(COLS) + " |", "|" + "---|" * (len(COLS) + 2)]
    for r in rows:
        lines.append(f"| {r[key]} | {r['scene']} | " + " | ".join(
            f"{r[c]:.2f}" if c == "contact held" else f"{r[c]:.1f}" if c in ("S err %", "penetr. mm") else f"{r[c]:.0f}"
            for c in COLS) + " |")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=2, help="sequences per interaction")
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--starts", type=int, default=1, help="fits per sequence and scene, from starts 1e-6 m apart")
    ap.add_argument("--quick", action="store_true", help="a third of the iterations")
    ap.add_argument("--out", type=Path, default=Path("furniture_contact_out"))
    args = ap.parse_args()
    torch.set_num_threads(2)
    body = AnnyBody(torch.float32)
    rng = np.random.default_rng(19)
    per_seq = []
    for k in range(args.seeds):
        for inter, d in KINDS:
            scale = float(np.exp(rng.uniform(np.log(0.3), np.log(4.0))))
            spec = SynthSpec(interaction=inter, distance=d, frames=args.frames, scene_scale=scale, seed=900 + k)
            seq = make_sequence(spec, body)
            for name, scene in zip(SCENES, (scene_without_furniture(seq.scene), seq.scene)):
                for start in range(args.starts):
                    cfg = FitConfig()
                    if args.quick:
                        quick_config(cfg)
                    t0 = time.perf_counter()
                    f = Fitter(body, seq.keypoints, seq.cameras, scene, cfg)
                    jitter_start(f, start)
                    r = f.run()
                    label = f"{inter} seed {900 + k}" + (f" start {start}" if args.starts > 1 else "")
                    row = {"sequence": label, "interaction": inter, "scene": name, "start": start,
                           **score(f, r, seq), "fit_s": time.perf_counter() - t0}
                    per_seq.append(row)
                    print(f"{row['sequence']:18s} {name:15s} start {start} "
                          + "  ".join(f"{c} {row[c]:.3g}" for c in COLS) + f"  fit {row['fit_s']:.0f} s", flush=True)
    means, spread = [], []
    for inter, _ in KINDS:
        for name in SCENES:
            rs = [r for r in per_seq if r["interaction"] == inter and r["scene"] == name]
            means.append({"interaction": inter, "scene": name,
                          **{c: float(np.nanmean([r[c] for r in rs])) for c in COLS}})
            per_start = [[r for r in rs if r["start"] == k] for k in range(args.starts)]
            spread.append({"interaction": inter, "scene": name,
                           **{c: float(np.std([np.nanmean([r[c] for r in p]) for p in per_start], ddof=1))
                              if args.starts > 1 else float("nan") for c in COLS}})
    md = (f"Means over {args.seeds} seeds and {args.starts} start(s), {args.frames} frames at 10 fps, the full method:"
          "\n\n" + table(means, "interaction"))
    if args.starts > 1:
        md += f"\nStandard deviation over the {args.starts} starts of each mean:\n\n" + table(spread, "interaction")
    md += "\nPer sequence:\n\n" + table(per_seq, "sequence")
    print("\n" + md)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "furniture_contact.json").write_text(json.dumps({"per_sequence": per_seq, "means": means,
                                                                 "spread": spread}, indent=1))
    (args.out / "furniture_contact.md").write_text(md)


if __name__ == "__main__":
    main()
