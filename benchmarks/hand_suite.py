"""Fingers fitted against fingers not fitted: the keypoint-level suite with hands (issue 20).

The eight sequences of the keypoint-level bench (``egomocap bench --level keypoints``: four
interactions at 1 and 3 m, seeded) in MediaPipe's joint set with hands (``mediapipe33+hands``),
the partner's fingers moving (``synth/fingers.py``: waving with an open hand, pointing, holding
and releasing a ball, fists while jogging, counting), hand keypoints with the detector-error
model scaled to the hand (``synth/sequence.py: hand_error_scale``) and each hand lost in a
quarter of the frames. Three rows, the full method each:

* fingers straight: ``fit.fingers: false`` (the hand points only orient the wrists, as before);
* relaxed, not fitted: that fit with the fingers set to the fingers' prior mean (``RELAXED``),
  to show what the prior alone is worth;
* fingers fitted: the default.

Hand MPJPE (wrist-aligned) and PA-MPJPE (21 points per hand, per-frame similarity) in mm, over
all frames and over the frames where the hand is in the image, the hand points' 2D error (px),
the body's metrics over its body points, and the fit's time.

    python benchmarks/hand_suite.py [--quick] [--out DIR]
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

COLUMNS = [("hand_MPJPE", "hand MPJPE mm"), ("hand_PA-MPJPE", "hand PA-MPJPE mm"),
           ("hand_PA-MPJPE_seen", "hand PA-MPJPE in view mm"), ("hand_PJE", "hand 2D px"),
           ("MPJPE", "body MPJPE mm"), ("PA-MPJPE", "body PA-MPJPE mm"), ("W-MPJPE", "W-MPJPE mm"),
           ("scale_error", "scale err"), ("fit_s", "fit s")]
ROWS = [("straight", "fingers straight (fit.fingers: false)"), ("relaxed", "relaxed hand, not fitted"),
        ("fitted", "fingers fitted (default)")]


def measure(body, seq, spec, r, fit_s: float, hand_pose=None) -> dict:
    import torch

    from egomocap.body.base import BodyParams
    from egomocap.eval.evaluate import evaluate

    kc, kw = r.keypoints_cam, r.keypoints_world
    if hand_pose is not None:  # the same bodies with these fingers
        p = BodyParams.from_arrays(r.params)
        p.hand_pose = hand_pose.expand(len(kc), -1, -1).to(p.body_pose)
        with torch.no_grad():
            kc = body(p, spec.joint_set).keypoints.double().numpy()
        R, t = r.world_from_cam[:, :3, :3], r.world_from_cam[:, :3, 3] / r.scale
        kw = np.einsum("tij,tnj->tni", R, kc) + t[:, None]
    m = evaluate({"keypoints_cam": kc, "keypoints_world": kw, "world_from_cam": r.world_from_cam, "scale": r.scale},
                 seq.gt, spec.image_size)
    m["fit_s"] = fit_s
    return m


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the two quick sequences, fewer iterations")
    ap.add_argument("--out", type=Path, default=None, help="write hand_suite.md here")
    args = ap.parse_args()

    import torch

    from egomocap.body.anny_body import AnnyBody
    from egomocap.config import FitConfig
    from egomocap.eval.tables import comparison_table, print_and_write
    from egomocap.fitting.optimise import Fitter
    from egomocap.synth.bench import quick_config, suite
    from egomocap.synth.sequence import make_sequence

    torch.set_num_threads(2)
    body = AnnyBody(torch.float32)
    rows: dict[str, list[dict]] = {k: [] for k, _ in ROWS}
    names = []
    for spec in suite(args.quick):
        spec = replace(spec, joint_set="mediapipe33+hands", fingers=True)
        seq = make_sequence(spec, body)
        names.append(f"{spec.interaction}@{spec.distance:g}m")
        for fingers in (False, True):
            cfg = FitConfig()
            cfg.fingers = fingers
            if args.quick:
                quick_config(cfg)
            t0 = time.perf_counter()
            r = Fitter(body, seq.keypoints, seq.cameras, seq.scene, cfg).run()
            dt = time.perf_counter() - t0
            if fingers:
                rows["fitted"].append(measure(body, seq, spec, r, dt))
            else:
                rows["straight"].append(measure(body, seq, spec, r, dt))
                rows["relaxed"].append(measure(body, seq, spec, r, dt, body.hand_mean[None]))
        print(f"{names[-1]:16s} " + "  ".join(f"{k}: hand PA {rows[k][-1]['hand_PA-MPJPE']:.1f} mm, body PA "
                                               f"{rows[k][-1]['PA-MPJPE']:.0f} mm" for k, _ in ROWS), flush=True)

    lines = comparison_table(names, ROWS, rows, COLUMNS, "fingers")
    straight = np.mean([m["hand_PA-MPJPE"] for m in rows["straight"]])
    fitted = np.mean([m["hand_PA-MPJPE"] for m in rows["fitted"]])
    lines.append(f"\nhand PA-MPJPE, fitted against straight: {100 * (1 - fitted / straight):.0f}% lower (target: 40%)")
    print_and_write(lines, args.out, "hand_suite.md")


if __name__ == "__main__":
    main()
