"""The depth bias of the data stage against the weight of anny's L2 pose prior.

    python benchmarks/pose_prior_depth.py [--weights 0.01 0.1] [--detector]

On the ``egomocap bench`` suite, with the partner's height given (so the body's size is right)
and clean detections (pixel noise only; ``--detector``: the whole detector model), it runs the
data stage and prints, per weight, the median over sequences of (fitted depth / true depth),
its range, and the mean camera-frame keypoint error (mm, not root-aligned, so depth errors
count). A fit whose limbs bend out of the image plane comes out too close: depth ratio < 1,
which the contact term turns into too large an S. The weight lives in
``egomocap.body.anny_body.AnnyBody.POSE_L2``. One table.
"""
import argparse
import dataclasses

import numpy as np
import torch

from egomocap.body.anny_body import AnnyBody
from egomocap.config import FitConfig
from egomocap.eval import metrics
from egomocap.fitting.optimise import Fitter
from egomocap.synth.bench import suite
from egomocap.synth.sequence import make_sequence

CLEAN = dict(gross_errors=0.0, hallucinated=0.0, lost_run_chance=0.0, dropout=0.0)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--weights", type=float, nargs="+", default=[0.01, AnnyBody.POSE_L2])
    ap.add_argument("--detector", action="store_true", help="the whole detector model, not clean detections")
    args = ap.parse_args()
    body = AnnyBody(torch.float32)
    specs = [s if args.detector else dataclasses.replace(s, **CLEAN) for s in suite(False)]
    print("| L2 weight | depth ratio, median | range | camera-frame error mm |")
    print("|---|---|---|---|")
    for w in args.weights:
        body.POSE_L2 = w  # this instance's prior only
        ratios, errors = [], []
        for spec in specs:
            seq = make_sequence(spec, body)
            cfg = FitConfig(method="em", partner_height=float(seq.gt["stature"]))
            f = Fitter(body, seq.keypoints, seq.cameras, seq.scene, cfg)
            f.run_stage(f.stages()[0])
            with torch.no_grad():
                kc = f.state().keypoints_cam.double().numpy()
            true = seq.gt["keypoints_cam"]
            ratios.append(np.median(np.median(kc[..., 2], 1) / np.median(true[..., 2], 1)))
            errors.append(metrics.mpjpe(kc, true))
        print(f"| {w:g} | {np.median(ratios):.3f} | {min(ratios):.3f}-{max(ratios):.3f} | {np.mean(errors):.0f} |")


if __name__ == "__main__":
    main()
