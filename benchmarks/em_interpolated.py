"""The per-frame baseline with and without the gap interpolation of the temporal methods.

    python benchmarks/em_interpolated.py

``em`` is per frame: a frame where the detector lost the partner keeps its own start. The
methods with the temporal term place such frames between their detected neighbours in the
world (``Fitter.fill_undetected``). This prints em both ways on the ``egomocap bench`` suite, so
the part of full's PJE-P gain that is that interpolation can be read off. One table.
"""
import numpy as np
import torch

from egomocap.body.anny_body import AnnyBody
from egomocap.config import FitConfig
from egomocap.eval.evaluate import evaluate_result
from egomocap.fitting.optimise import Fitter
from egomocap.synth.bench import suite
from egomocap.synth.sequence import make_sequence

COLS = ["PJE-P", "PJE-U", "smoothness", "MPJPE", "W-MPJPE"]


def main() -> None:
    body = AnnyBody(torch.float32)
    rows = {"em (per frame)": [], "em, undetected frames interpolated": []}
    for spec in suite(False):
        seq = make_sequence(spec, body)
        f = Fitter(body, seq.keypoints, seq.cameras, seq.scene, FitConfig(method="em"))
        f.run_stage(f.stages()[0])
        for name, fill in zip(rows, (False, True)):
            if fill:
                f.fill_undetected()
            r = f.result()
            rows[name].append(evaluate_result(r, seq.gt, spec.image_size))
    print("| em | " + " | ".join(COLS) + " |")
    print("|---|" + "---|" * len(COLS))
    for name, ms in rows.items():
        vals = [np.mean([m[c] for m in ms if np.isfinite(m[c])]) for c in COLS]
        print(f"| {name} | " + " | ".join(f"{v:.1f}" for v in vals) + " |")


if __name__ == "__main__":
    main()
