"""Two people rendered together and fitted with ``--people all``: both W-MPJPE, and the scale
error with two people against the partner alone (issue 17, deliverable 4).

    python benchmarks/people_rendered.py --out DIR [--interactions touring jogging] [--seeds 0 1]
                                         [--frames 40] [--companions 1]

Each sequence is rendered with companions beside the partner (``synth.companions``: their own
shapes, poses and clothes, the same cameras), then the whole pipeline runs on the frames as a
user's video (``egomocap run DIR/rgb --people all``: detection of everyone, SfM, everyone fitted
in one world); then the partner alone is fitted on the same cameras (``fit_alone/``), so the
two fits differ only in the people. Prints per sequence: the people fitted, whether the person
chosen as the partner is the partner (not a companion beside them), the partner's detection
rate, the partner's W-MPJPE and the scale error both ways, everyone's W-MPJPE (every fitted
person matched one to one to a person of the truth, ``eval.evaluate.people_metrics``), and the
fit's time both ways. Renders are cached in DIR/render.
"""
import argparse
import json
import time
from pathlib import Path

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, required=True)
    # walking wearers: SfM gives their world, whose similarity to the true cameras is the true S (a
    # standing wearer's rotation world has no such similarity: its S error is not printed)
    ap.add_argument("--interactions", nargs="+", default=["touring", "jogging"])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--distance", type=float, default=2.0)
    ap.add_argument("--companions", type=int, default=1)
    args = ap.parse_args()

    from egomocap.config import RunConfig
    from egomocap.errors import EgomocapError
    from egomocap.eval.evaluate import evaluate_run
    from egomocap.fitting.stage import run_fit
    from egomocap.stages import Inputs, run_stages
    from egomocap.synth.run_folder import write_synthetic_run
    from egomocap.synth.sequence import SynthSpec
    from egomocap.workspace import Workspace

    rows = []
    print(f"{'sequence':18s} {'fitted':>6s} {'partner right':>13s} {'partner det':>11s} {'|S err| alone %':>15s} "
          f"{'|S err| all %':>13s} {'W alone mm':>10s} {'W all mm':>9s} {'everyone W mm':>15s} {'fit s alone':>11s} "
          f"{'fit s all':>9s}")
    for inter in args.interactions:
        for seed in args.seeds:
            spec = SynthSpec(interaction=inter, distance=args.distance, frames=args.frames, seed=seed,
                             companions=args.companions)
            key = f"{inter}_{args.distance:g}m_s{seed}_c{args.companions}_f{args.frames}"
            syn = args.out / "render" / key
            if not (syn / "gt.npz").exists() or not (syn / "rgb").is_dir():
                write_synthetic_run(syn, spec, render=True)
            cfg = RunConfig()
            cfg.video.fps = None
            cfg.detect.people = "all"
            ws = Workspace(args.out / "runs" / key)
            try:
                rep = run_stages(ws, cfg, Inputs(video=syn / "rgb", source_fps=spec.fps))
            except EgomocapError as e:
                print(f"{key}: {str(e).splitlines()[0][:160]}")
                continue
            m_all = evaluate_run(ws.root, syn / "gt.npz", write=False)
            alone = ws.root / "fit_alone" / "bodies.npz"
            kept = json.loads((alone.parent / "summary.json").read_text()) if alone.exists() else {}
            if "fit_s" in kept and alone.stat().st_mtime > ws.bodies_npz.stat().st_mtime:  # this run's: kept
                fit_alone_s = kept["fit_s"]
            else:
                t0 = time.perf_counter()
                run_fit(ws, cfg.fit, out_dir=alone.parent, with_people=False)
                fit_alone_s = time.perf_counter() - t0
                summary = json.loads((alone.parent / "summary.json").read_text())
                (alone.parent / "summary.json").write_text(json.dumps({**summary, "fit_s": fit_alone_s}))
            m_alone = evaluate_run(ws.root, syn / "gt.npz", fit_dir="fit_alone", write=False)
            det = rep["detect"].get("info", {})
            if rep["sfm"].get("info", {}).get("mode", "sfm") != "sfm":
                m_all["scale_error"] = m_alone["scale_error"] = float("nan")
            row = {"sequence": key, "fitted": 1 + len(det.get("people_fitted", {})),
                   # whether the detect stage chose the partner, not a companion beside them
                   "partner_right": bool(m_all.get("partner_matched_partner", 1.0) == 1.0),
                   "partner_detected": det.get("detection_rate"),
                   "S_alone": 100 * m_alone["scale_error"], "S_all": 100 * m_all["scale_error"],
                   "W_alone": m_alone["W-MPJPE"], "W_all": m_all["W-MPJPE"],
                   # everyone fitted against everyone in the truth, matched one to one
                   "W_everyone": m_all.get("everyone_W-MPJPE", float("nan")),
                   "fit_s_alone": fit_alone_s, "fit_s_all": rep["fit"].get("wall_s", float("nan"))}
            rows.append(row)
            print(f"{key[:18]:18s} {row['fitted']:6d} {'yes' if row['partner_right'] else 'no':>13s} "
                  f"{row['partner_detected']:11.2f} {row['S_alone']:15.1f} "
                  f"{row['S_all']:13.1f} {row['W_alone']:10.0f} {row['W_all']:9.0f} {row['W_everyone']:15.0f} "
                  f"{row['fit_s_alone']:11.0f} {row['fit_s_all']:9.0f}", flush=True)
    if rows:
        mean = lambda k: float(np.nanmean([r[k] for r in rows]))  # noqa: E731
        print(f"\nmean over {len(rows)}: |S err| alone {mean('S_alone'):.2f}%, all {mean('S_all'):.2f}%; "
              f"partner W-MPJPE alone {mean('W_alone'):.0f} mm, all {mean('W_all'):.0f} mm; everyone "
              f"{mean('W_everyone'):.0f} mm; the partner chosen right in {sum(r['partner_right'] for r in rows)}")
        (args.out / "people_rendered.json").write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
