"""The face fitted against the face not used: the keypoint-level suite with face landmarks (issue 20).

The two interactions of the keypoint-level bench in which the partner faces the wearer
(greeting, throw-and-catch; in touring and jogging the wearer follows, and the face is never
seen) at 1.5, 2.5 and 3.5 m, seeded (``face_specs``), in MediaPipe's joint set, with the
partner's 51 face points detected where the face is turned towards the camera (``synth/sequence.py: face_detections``:
errors of 4% of the eyes' distance, lost beyond 70 degrees of turn). Rows: ``fit.face: false``
(the head from the body's nose, eyes and ears, as before) and the face fitted at each
(``w_face``, ``sigma_face``) given (the default first). Columns: the head's direction error
(deg; all frames, and the frames where the face was found), the body's metrics, the fit's time.

With ``--hands`` the same sequences in MediaPipe's joint set with hands, the partner's fingers
moving (``synth/fingers.py``) and each hand lost in a quarter of the frames, and three rows: the
body alone (``fit.fingers`` and ``fit.face`` false), the fingers, the fingers and the face, with
the hands' columns too: the issue's "the body metrics do not get worse with the hands and face
on", in one table.

    python benchmarks/face_suite.py [--quick] [--out DIR] [--sweep W,SIGMA ...] [--hands]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

COLUMNS = [("head_deg", "head deg"), ("head_deg_seen", "head deg, face found"), ("MPJPE", "MPJPE mm"),
           ("PA-MPJPE", "PA-MPJPE mm"), ("W-MPJPE", "W-MPJPE mm"), ("scale_error", "scale err"), ("fit_s", "fit s")]


HAND_COLUMNS = [("hand_PA-MPJPE", "hand PA-MPJPE mm")]


def face_specs(quick: bool, hands: bool = False):
    """The sequences: greeting and throw-and-catch at 1.5, 2.5, 3.5 m (quick: greeting at 2 m);
    ``hands``: with hand points and moving fingers."""
    from egomocap.synth.sequence import SynthSpec

    specs = [("greeting", 2.0)] if quick else [(i, d) for i in ("greeting", "throw_catch") for d in (1.5, 2.5, 3.5)]
    rng = np.random.default_rng(2026)
    return [SynthSpec(interaction=i, distance=d, frames=20 if quick else 30, face=True, fingers=hands,
                      joint_set="mediapipe33+hands" if hands else "mediapipe33",
                      scene_scale=float(np.exp(rng.uniform(np.log(0.3), np.log(4.0)))), seed=300 + k)
            for k, (i, d) in enumerate(specs)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one sequence, fewer iterations")
    ap.add_argument("--out", type=Path, default=None, help="write face_suite.md here")
    ap.add_argument("--sweep", nargs="*", default=[], help="more (w_face, sigma_face) rows, as W,SIGMA")
    ap.add_argument("--hands", action="store_true", help="hands and moving fingers too: body alone, fingers, both")
    args = ap.parse_args()

    import torch

    from egomocap.body.anny_body import AnnyBody
    from egomocap.config import FitConfig
    from egomocap.eval.evaluate import evaluate
    from egomocap.eval.tables import comparison_table, print_and_write
    from egomocap.fitting.optimise import Fitter
    from egomocap.synth.bench import quick_config
    from egomocap.synth.sequence import make_sequence

    torch.set_num_threads(2)
    body = AnnyBody(torch.float32)
    default = FitConfig()
    # each row: key, label, config overrides
    if args.hands:
        rows = [("body", "body alone (fit.fingers, fit.face: false)", {"fingers": False, "face": False}),
                ("fingers", "fingers (fit.face: false)", {"fingers": True, "face": False}),
                ("both", "fingers and face (default)", {"fingers": True, "face": True})]
    else:
        rows = [("off", "face not fitted (fit.face: false)", {"face": False}),
                ("on", f"face fitted (default: w {default.w_face:g}, sigma {default.sigma_face:g})", {"face": True})]
    for s in args.sweep:
        w, sigma = (float(x) for x in s.split(","))
        rows.append((s, f"face fitted, w {w:g}, sigma {sigma:g}", {"face": True, "w_face": w, "sigma_face": sigma}))
    results: dict[str, list[dict]] = {k: [] for k, _, _ in rows}
    names, found = [], []
    for spec in face_specs(args.quick, args.hands):
        seq = make_sequence(spec, body)
        names.append(f"{spec.interaction}@{spec.distance:g}m")
        found.append(float(seq.gt["face_found"].mean()))
        for key, _, overrides in rows:
            cfg = FitConfig(**overrides)
            if args.quick:
                quick_config(cfg)
            t0 = time.perf_counter()
            r = Fitter(body, seq.keypoints, seq.cameras, seq.scene, cfg).run()
            m = evaluate({"keypoints_cam": r.keypoints_cam, "keypoints_world": r.keypoints_world,
                          "world_from_cam": r.world_from_cam, "scale": r.scale, "face_cam": r.face_cam},
                         seq.gt, spec.image_size)
            m["fit_s"] = time.perf_counter() - t0
            results[key].append(m)
        print(f"{names[-1]:16s} face found {found[-1]:.0%}  " + "  ".join(
            f"{k}: head {results[k][-1]['head_deg']:.1f} deg, PA {results[k][-1]['PA-MPJPE']:.0f} mm"
            for k, _, _ in rows), flush=True)

    variants = [(k, label) for k, label, _ in rows]
    lines = comparison_table(names, variants, results, COLUMNS + (HAND_COLUMNS if args.hands else []), "fit",
                             ("face found", [f"{f:.0%}" for f in found], f"{np.mean(found):.0%}"))
    print_and_write(lines, args.out, "face_suite.md")


if __name__ == "__main__":
    main()
