"""Everyone in one world: the scale S from the partner alone against the partner and companions
fitted together (issue 17, deliverable 4).

    python benchmarks/people_scale.py [--companions 1 2] [--seeds 3] [--quick]

Keypoint-level sequences of the bench's kinds (``synth.bench.suite``) with companions beside the
partner (``synth.companions``: their own shapes, poses and detections, the same cameras), other
seeds and scene scales. Each is fitted by the full method twice: the partner alone, and everyone
together (``fitting.optimise.run_together``: one S, one camera correction per frame). Prints per
sequence and then the means: |S error| (%) alone and together, the partner's W-MPJPE both ways,
the companions' W-MPJPE, and the fit's time. Each person's feet on the ground is a cue to S whose
error is mostly that person's unknown stature (5.7% log sd), so n people should bring the
body cue's part of the error down by about sqrt(n).
"""
import argparse
import time

import numpy as np
import torch

from egomocap.body.anny_body import AnnyBody
from egomocap.config import FitConfig
from egomocap.eval.evaluate import evaluate_result
from egomocap.fitting.optimise import Fitter, run_together
from egomocap.synth.bench import quick_config, suite
from egomocap.synth.companions import companion_truth
from egomocap.synth.sequence import SynthSpec, make_sequence


def w_mpjpe(r, gt, spec) -> float:
    return evaluate_result(r, gt, spec.image_size)["W-MPJPE"]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--companions", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--seeds", type=int, default=3, help="sequences per kind of the bench's suite")
    ap.add_argument("--quick", action="store_true", help="a third of the iterations")
    args = ap.parse_args()
    torch.set_num_threads(2)
    body = AnnyBody(torch.float32)
    rng = np.random.default_rng(17)
    kinds = [(s.interaction, s.distance, s.frames) for s in suite(False)]
    rows = {n: [] for n in args.companions}
    print(f"{'sequence':22s} {'n':>2s} {'S err alone %':>14s} {'S err together %':>17s} {'W alone mm':>11s} "
          f"{'W together mm':>14s} {'companions W mm':>16s} {'s alone':>8s} {'s together':>11s}")
    for k in range(args.seeds * len(kinds)):
        inter, d, T = kinds[k % len(kinds)]
        scale = float(np.exp(rng.uniform(np.log(0.3), np.log(4.0))))
        for n in args.companions:
            spec = SynthSpec(interaction=inter, distance=d, frames=T, scene_scale=scale, seed=500 + k, companions=n)
            seq = make_sequence(spec, body)
            cfg = FitConfig()
            if args.quick:
                quick_config(cfg)
            t0 = time.perf_counter()
            alone = Fitter(body, seq.keypoints, seq.cameras, seq.scene, cfg).run()
            t1 = time.perf_counter()
            fitters = [Fitter(body, kp, seq.cameras, seq.scene, cfg) for kp in [seq.keypoints] + seq.companions]
            run_together(fitters)
            res = [f.result() for f in fitters]
            t2 = time.perf_counter()
            row = {"alone": 100 * (alone.scale / scale - 1), "together": 100 * (res[0].scale / scale - 1),
                   "W_alone": w_mpjpe(alone, seq.gt, spec), "W_together": w_mpjpe(res[0], seq.gt, spec),
                   "W_companions": float(np.mean([w_mpjpe(r, companion_truth(seq.gt, j), spec)
                                                  for j, r in enumerate(res[1:])])),
                   "s_alone": t1 - t0, "s_together": t2 - t1}
            rows[n].append(row)
            print(f"{inter + '@' + str(d) + 'm s' + str(500 + k):22s} {n:2d} {row['alone']:14.1f} {row['together']:17.1f} "
                  f"{row['W_alone']:11.0f} {row['W_together']:14.0f} {row['W_companions']:16.0f} "
                  f"{row['s_alone']:8.1f} {row['s_together']:11.1f}", flush=True)
    print()
    print("| companions | sequences | mean abs S err alone % | together % | partner W-MPJPE alone mm | together mm "
          "| companions' W-MPJPE mm | fit s alone | together |")
    print("|---|---|---|---|---|---|---|---|---|")
    for n, rs in rows.items():
        m = lambda key, f=np.mean: f([r[key] for r in rs])  # noqa: E731
        print(f"| {n} | {len(rs)} | {np.mean([abs(r['alone']) for r in rs]):.2f} | "
              f"{np.mean([abs(r['together']) for r in rs]):.2f} | {m('W_alone'):.0f} | {m('W_together'):.0f} | "
              f"{m('W_companions'):.0f} | {m('s_alone'):.1f} | {m('s_together'):.1f} |")


if __name__ == "__main__":
    main()
