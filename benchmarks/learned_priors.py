"""The learned priors against the default ones, on motions the priors never saw (issue 18, deliverable 6).

    python benchmarks/learned_priors.py --train TRAIN_BVH_DIR --suite SUITE_BVH_DIR --out DIR
        [--weights 0.01 0.1] [--motion-prior FILE] [--pose-prior FILE]

Learns (or takes) the GMM pose prior and the motion prior (``body/motion_prior.py``) from the BVH
clips of ``--train``, then fits the keypoint-level suite (``egomocap bench --level keypoints``'s 8
sequences) whose partner moves by the clips of ``--suite`` (held out: none of them in ``--train``),
and prints one table: E_M + E_T and the full method with the default priors, with the motion prior at
each weight (``fit.w_motion``), and E_M and full with the GMM pose prior (``fit.pose_prior_file``).
The motion prior acts in the temporal stage only, so its rows branch from one data and contact
computation per sequence; the GMM acts in every stage, so its rows are fits of their own. Compare
differences with the spread over starts (``bench --starts 3``: 0.1-0.6 mm on the suite's means).
"""
import argparse
import time
from pathlib import Path

import torch

from egomocap.atomic import write_json
from egomocap.body.anny_body import AnnyBody
from egomocap.body.gmm_prior import train_prior
from egomocap.config import FitConfig
from egomocap.eval.evaluate import evaluate_result
from egomocap.fitting.optimise import Fitter
from egomocap.synth.bench import mean_row, suite
from egomocap.synth.sequence import make_sequence

COLUMNS = ["MPJPE", "PA-MPJPE", "W-MPJPE", "PJE-P", "PJE-U", "smoothness", "stance_slide", "scale_error"]


def score(r, seq, spec) -> dict:
    return evaluate_result(r, seq.gt, spec.image_size)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--train", type=Path, required=True, help="BVH clips the priors learn from")
    ap.add_argument("--suite", type=Path, required=True, help="BVH clips that move the suite's partner")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--weights", type=float, nargs="+", default=[0.01, 0.1])
    ap.add_argument("--motion-prior", type=Path, help="a motion prior already learned from --train")
    ap.add_argument("--pose-prior", type=Path, help="a GMM pose prior already learned from --train")
    ap.add_argument("--no-gmm", action="store_true", help="leave out the GMM pose prior's rows")
    a = ap.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    body = AnnyBody(torch.float32)
    train = {p.resolve() for p in a.train.glob("*.bvh")}
    shared = train & {p.resolve() for p in a.suite.glob("*.bvh")}
    if shared:
        print(f"note: {len(shared)} clips are in both folders: the suite is not held out")
    motion_file, pose_file = a.motion_prior, a.pose_prior
    if motion_file is None or pose_file is None:
        motion_file, pose_file = a.out / "motion_prior.npz", a.out / "pose_prior.npz"
        train_prior(body, a.train, pose_file, fps=10.0, log=print, motion_out=motion_file)
    rows: dict[str, list[dict]] = {}
    t0 = time.perf_counter()
    for spec in suite(motions=a.suite):
        seq = make_sequence(spec, body)
        cfg = FitConfig(method="em", motion_prior_file=str(motion_file))
        base = Fitter(body, seq.keypoints, seq.cameras, seq.scene, cfg, spec.fps)
        base.run_stage(base.stages()[0])
        rows.setdefault("E_M", []).append(score(base.branch("em", seq.cameras).run(), seq, spec))
        for method, label in (("em+et", "E_M + E_T"), ("full", "full")):
            for w in [0.0, *a.weights]:
                f = base.branch(method, seq.cameras)
                f.cfg.w_motion = w
                name = label + (f", motion prior {w:g}" if w else "")
                rows.setdefault(name, []).append(score(f.run(), seq, spec))
        if not a.no_gmm:
            gcfg = FitConfig(method="em", pose_prior_file=str(pose_file))
            g = Fitter(body, seq.keypoints, seq.cameras, seq.scene, gcfg, spec.fps)
            g.run_stage(g.stages()[0])
            rows.setdefault("E_M, GMM pose prior", []).append(score(g.branch("em", seq.cameras).run(), seq, spec))
            rows.setdefault("full, GMM pose prior", []).append(score(g.branch("full", seq.cameras).run(), seq, spec))
        print(f"{spec.interaction}@{spec.distance:g}m done ({time.perf_counter() - t0:.0f} s): "
              + "  ".join(f"{k}: PA {v[-1]['PA-MPJPE']:.0f}" for k, v in rows.items()), flush=True)
    head = "| prior | " + " | ".join(COLUMNS) + " |"
    lines = [head, "|" + "---|" * (len(COLUMNS) + 1)]
    for name, ms in rows.items():
        m = mean_row(ms, COLUMNS)
        lines.append(f"| {name} | " + " | ".join(f"{m[c]:.3f}" if c == "scale_error" else f"{m[c]:.1f}"
                                                  for c in COLUMNS) + " |")
    table = "\n".join(lines)
    print(table)
    (a.out / "learned_priors.md").write_text(table + "\n")
    write_json(a.out / "per_sequence.json", rows)
    print(f"{time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
