"""The two cues to the scale S, their fusion, and what the fit makes of it.

    python benchmarks/scale_cues.py [--extra N] [--quick] [--know none partner wearer]

Runs the full method on the ``egomocap bench`` suite (and on N more sequences of the same kinds
with other seeds, so a choice made here is not made on the suite alone) knowing nothing, the
partner's true height, or the wearer's. For each it prints the signed error of S (%) of the
body cue S_c (where the data stage's bodies stand on the ground), the eye cue S_e (camera height
over eye height), their fusion S* (``fitting.scale_prior.fuse``), the final S when the stages
move S from S* with Adam as the paper does ("final", ``fit.hold_scale: false``) and when S is
held at S* ("held", the default), then the mean absolute errors. The synthetic
wearers' statures are drawn from the same adult population as the partners
(``synth.population``), so neither cue is flattered.
"""
import argparse
import numpy as np
import torch

from egomocap.body.anny_body import AnnyBody
from egomocap.config import FitConfig
from egomocap.fitting.optimise import Fitter
from egomocap.synth.bench import quick_config, suite
from egomocap.synth.sequence import SynthSpec, make_sequence

COLS = ["S_c", "S_e", "S*", "final", "held"]


def specs(extra: int, quick: bool) -> list[SynthSpec]:
    out = suite(quick)
    rng = np.random.default_rng(7)
    kinds = [(s.interaction, s.distance) for s in suite(False)]
    for k in range(extra):
        inter, d = kinds[k % len(kinds)]
        scale = float(np.exp(rng.uniform(np.log(0.3), np.log(4.0))))
        out.append(SynthSpec(interaction=inter, distance=d, frames=out[0].frames, scene_scale=scale, seed=300 + k))
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--extra", type=int, default=8, help="sequences beyond the bench suite")
    ap.add_argument("--know", nargs="+", default=["none", "partner", "wearer"])
    ap.add_argument("--quick", action="store_true", help="the quick suite and a third of the iterations")
    ap.add_argument("--w-eye", type=float, default=1.0)
    args = ap.parse_args()
    body = AnnyBody(torch.float32)
    errs = {(k, c): [] for k in args.know for c in COLS}
    print("| sequence | stature / eye | " + " | ".join(f"{k}: " + " / ".join(COLS) for k in args.know) + " |")
    print("|---|---|" + "---|" * len(args.know))
    all_specs = specs(args.extra, args.quick)
    for spec in all_specs:
        seq = make_sequence(spec, body)
        cells = []
        for know in args.know:
            cfg = FitConfig(method="full", w_eye_height=args.w_eye)
            if args.quick:
                quick_config(cfg)
            if know == "partner":
                cfg.partner_height = float(seq.gt["stature"])
            elif know == "wearer":
                cfg.wearer_height = float(seq.gt["wearer_height"])
            f = Fitter(body, seq.keypoints, seq.cameras, seq.scene, cfg)
            f.run_stage(f.stages()[0])
            held = f.branch("full", seq.cameras)  # the same data stage, S held (fit.hold_scale)
            f.cfg.hold_scale = False  # the paper's: Adam moves S in the contact and temporal stages
            r = f.run()
            rh = held.run()
            cues = f.scale_cues
            vals = {"S_c": cues["contact"], "S_e": cues["eye"], "S*": f.scale_init, "final": r.scale, "held": rh.scale}
            e = {c: (v / spec.scene_scale - 1 if v is not None else float("nan")) for c, v in vals.items()}
            for c in COLS:
                errs[(know, c)].append(abs(e[c]))
            cells.append(" / ".join(f"{100 * e[c]:+.1f}" for c in COLS) + (f" (p_eye {cues['p_at_eye']:.2f})" if cues["p_at_eye"] < 0.5 else ""))
        print(f"| {spec.interaction}@{spec.distance:g}m s{spec.seed} | "
              f"{float(seq.gt['stature']):.2f} / {float(seq.gt['wearer_eye_height']):.2f} | " + " | ".join(cells) + " |",
              flush=True)
    n = len(suite(args.quick))
    parts = [("bench suite", slice(0, n))] + ([("other seeds", slice(n, None)), ("all", slice(None))] if args.extra else [])
    for name, sl in parts:
        print(f"| **mean abs, {name}** | | " + " | ".join(
            " / ".join(f"{100 * np.nanmean(errs[(k, c)][sl]):.1f}" for c in COLS) for k in args.know) + " |")


if __name__ == "__main__":
    main()
