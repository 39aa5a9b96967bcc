"""Where the remaining pose error is: PA-MPJPE by body part, by visibility and by sequence.

Runs the keypoint-level suite (``egomocap bench --level keypoints``: the four methods on 8
seeded sequences) and breaks each method's PA-MPJPE down (``eval/evaluate.py: pa_breakdown``):
the joints whose true projection is in the image against those outside it (or behind the
camera), and per body part; then em against full per sequence (interaction and distance).

    python benchmarks/pa_breakdown.py [--out DIR] [--motions BVH_DIR] [--quick]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from egomocap.eval.evaluate import BODY_PARTS  # noqa: E402
from egomocap.synth.bench import METHOD_ROWS, run_bench  # noqa: E402

COLUMNS = ["PA-MPJPE", "PA-MPJPE_in_view", "PA-MPJPE_out_of_view"] + [f"PA-MPJPE_{p}" for p in BODY_PARTS]


def _mean(ms: list[dict], c: str) -> float:
    v = [m[c] for m in ms if np.isfinite(m.get(c, np.nan))]
    return float(np.mean(v)) if v else float("nan")


def _f(v: float) -> str:
    return "–" if not np.isfinite(v) else f"{v:.0f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--motions", type=Path, default=None, help="a BVH folder that moves the partner")
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="pa_breakdown_"))
    res = run_bench(out, quick=args.quick, motions=args.motions, log=lambda s: print(s, flush=True))
    per = res["per_sequence"]
    heads = ["all", "in view", "out of view"] + [p.replace("_", " + ") for p in BODY_PARTS]
    print("\nPA-MPJPE mm (mean over sequences; out of view: where the truth projects outside the image)\n")
    print("| method | " + " | ".join(heads) + " |")
    print("|---|" + "---|" * len(heads))
    for method, label in METHOD_ROWS:
        print(f"| {label} | " + " | ".join(_f(_mean(per[method], c)) for c in COLUMNS) + " |")
    print("\nPer sequence, E_M against full (all / in view / out of view / wrists / feet):\n")
    print("| sequence | E_M | full |")
    print("|---|---|---|")
    cols = ["PA-MPJPE", "PA-MPJPE_in_view", "PA-MPJPE_out_of_view", "PA-MPJPE_wrists", "PA-MPJPE_feet"]
    for k, m in enumerate(per["em"]):
        f = per["full"][k]
        print(f"| {m['sequence']} | " + " / ".join(_f(m[c]) for c in cols) + " | "
              + " / ".join(_f(f[c]) for c in cols) + " |")
    print(f"\n{res['wall_s']:.0f} s; bench.json in {out}")


if __name__ == "__main__":
    main()
