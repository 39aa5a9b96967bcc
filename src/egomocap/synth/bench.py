"""The synthetic benchmark: the paper's four methods on a fixed, seeded suite (``egomocap bench``).

The suite covers the four interactions at close and far range; every sequence has its own
seeded unknown scene scale between 0.3 and 4. All four methods share the data stage (it is the
same computation), which runs once per sequence.
"""

from __future__ import annotations

import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from ..atomic import write_json, write_text
from ..config import FitConfig
from ..eval.evaluate import evaluate_result
from .sequence import SynthSpec, make_sequence

METHOD_ROWS = [("em", "E_M (SMPLify-X style)"), ("em+ec", "E_M + E_C"), ("em+et", "E_M + E_T"),
               ("full", "E_M + E_C + E_T (full)")]
# The full method again, told the partner's true height (``fit.partner_height``): the body's size
# is one of S's two cues, so this row shows the scale error once the partner's size is known; the
# full row fuses the adult size prior with the wearer's eye height, each spread by ~5.7%.
HEIGHT_ROW = ("full+height", "full, partner height given")
# And told the camera wearer's true height (``fit.wearer_height``, what a user recording their own
# video knows): the camera's height above the ground then measures S.
WEARER_ROW = ("full+wearer", "full, wearer height given")
TOLD = {HEIGHT_ROW[0]: ("partner_height", "stature"), WEARER_ROW[0]: ("wearer_height", "wearer_height")}
PAPER = {"em": (73.14, 22.19, 5.33), "em+ec": (87.74, 30.09, 5.72), "em+et": (75.14, 23.93, 2.23),
         "full": (66.03, 24.03, 1.82)}
COLUMNS = ["PJE-P", "PJE-U", "smoothness", "MPJPE", "PA-MPJPE", "W-MPJPE", "W-MPJPE_true_S", "scale_error",
           "foot_skating", "stance_slide", "ground_penetration"]
HEAD = {"PJE-P": "PJE-P px", "PJE-U": "PJE-U px", "smoothness": "smooth mm/f²", "MPJPE": "MPJPE mm",
        "PA-MPJPE": "PA-MPJPE mm", "W-MPJPE": "W-MPJPE mm", "W-MPJPE_true_S": "W-MPJPE at true S mm",
        "scale_error": "scale err", "foot_skating": "skate mm/f", "stance_slide": "stance slide mm/f",
        "ground_penetration": "penetr. mm"}


def cell(row: dict, column: str) -> str:
    """A table cell: millimetre errors to the mm, the scale error to 0.001, the rest to 0.1; "–"
    where there is no value (no frames of that kind)."""
    v = row[column]
    digits = 3 if column == "scale_error" else 0 if "MPJPE" in column else 1
    return "–" if not np.isfinite(v) else f"{v:.{digits}f}"


def mean_row(metrics: list[dict], columns=COLUMNS) -> dict[str, float]:
    """Each column's mean over the sequences where it has a value (NaN where none has)."""
    out = {}
    for c in columns:
        vals = [m[c] for m in metrics if np.isfinite(m.get(c, np.nan))]
        out[c] = float(np.mean(vals)) if vals else float("nan")
    return out


def suite(quick: bool = False, motions: str | None = None) -> list[SynthSpec]:
    """The seeded sequences; ``motions``: a folder of BVH clips that move the partner (else the
    procedural motions)."""
    rng = np.random.default_rng(2024)
    if quick:
        specs = [("greeting", 1.2), ("touring", 2.0)]
        frames = 20
    else:
        specs = [(i, d) for i in ("greeting", "touring", "jogging", "throw_catch") for d in (1.0, 3.0)]
        frames = 30
    out = []
    for k, (inter, d) in enumerate(specs):
        scale = float(np.exp(rng.uniform(np.log(0.3), np.log(4.0))))
        out.append(SynthSpec(interaction=inter, distance=d, frames=frames, scene_scale=scale, seed=100 + k,
                             motions=None if motions is None else str(motions)))
    return out


# ``--starts N``: each sequence fitted N times, start k > 0 with every frame's starting translation
# moved by this much (a micrometre: nothing a measurement could tell apart). The fit is chaotic in
# its start (a micrometre moved one sequence's MPJPE, with hands, over 88-105 mm: the outlier rejection drops a
# different handful of detections; docs/decisions.md, session 21), so a difference between two
# settings means something only beyond the spread over starts that this prints.
START_JITTER_M = 1e-6
SPREAD_COLUMNS = ["MPJPE", "PA-MPJPE", "W-MPJPE", "scale_error"]


def jitter_start(fitter, k: int, size: float = START_JITTER_M) -> None:
    """Start ``k`` of a fit: its translations moved by ``size`` (normal, seeded by ``k``); start 0
    as it is."""
    import torch

    if k:
        g = torch.Generator().manual_seed(k)
        t = fitter.v["transl"]
        moved = t.detach() + size * torch.randn(t.shape, generator=g, dtype=t.dtype)
        fitter.v["transl"] = moved.requires_grad_(t.requires_grad)  # a leaf, as the fit made it


def spread_rows(per_method: dict[str, list[dict]], starts: int, columns=SPREAD_COLUMNS) -> list[dict]:
    """Per method: the standard deviation, over the starts, of each column's suite mean (rows of
    ``per_method`` carry their ``start``); NaN with one start."""
    out = []
    for method, rows in per_method.items():
        means = [mean_row([r for r in rows if r["start"] == k], columns) for k in range(starts)]  # one per start
        row = {"method": method}
        for c in columns:
            row[c] = float(np.std([m[c] for m in means], ddof=1)) if starts > 1 else float("nan")
        out.append(row)
    return out


def quick_config(cfg: FitConfig) -> FitConfig:
    for s in cfg.stages:
        s.iterations = max(20, s.iterations // 3)
    return cfg


def run_bench(out_dir: Path, quick: bool = False, log=print, fit_cfg: FitConfig | None = None,
              motions: Path | None = None, starts: int = 1) -> dict:
    """``fit_cfg``: the fit settings to measure (its method is replaced row by row); default settings if None.
    ``starts``: fits per sequence (:func:`jitter_start`); the table is their mean, ``spread`` their spread."""
    import copy

    import torch

    from ..body.anny_body import AnnyBody
    from ..fitting.optimise import Fitter

    out_dir = Path(out_dir)
    body = AnnyBody(torch.float32)
    rows_used = METHOD_ROWS + [HEIGHT_ROW, WEARER_ROW]
    per_method: dict[str, list[dict]] = {m: [] for m, _ in rows_used}
    t0 = time.perf_counter()
    specs = suite(quick, motions)
    for spec in specs:
        seq = make_sequence(spec, body)
        cfg = copy.deepcopy(fit_cfg) if fit_cfg is not None else FitConfig()
        cfg.method = "em"
        if quick:
            quick_config(cfg)
        for k in range(starts):
            base = Fitter(body, seq.keypoints, seq.cameras, seq.scene, cfg, spec.fps)
            jitter_start(base, k)
            base.run_stage(base.stages()[0])
            for method, _ in rows_used:
                if method in TOLD:  # full, told a true height: a fit of its own from the data stage on
                    key, gt_key = TOLD[method]
                    tcfg = copy.deepcopy(cfg)
                    tcfg.method = "full"
                    setattr(tcfg, key, float(seq.gt[gt_key]))
                    told = Fitter(body, seq.keypoints, seq.cameras, seq.scene, tcfg, spec.fps)
                    jitter_start(told, k)
                    r = told.run()
                else:
                    r = base.branch(method, seq.cameras).run()
                m = evaluate_result(r, seq.gt, spec.image_size)
                m["sequence"] = f"{spec.interaction}@{spec.distance}m"
                m["scale"] = r.scale
                m["start"] = k
                per_method[method].append(m)
            log(f"{spec.interaction:12s} d={spec.distance:.1f} m  S_true={spec.scene_scale:.3f}"
                + (f"  start {k}" if starts > 1 else "") + "  "
                + "  ".join(f"{meth}: W-MPJPE {per_method[meth][-1]['W-MPJPE']:.0f} mm S {per_method[meth][-1]['scale']:.3f}"
                            for meth, _ in rows_used))
    rows = [{"method": method, "label": label, **mean_row(per_method[method])} for method, label in rows_used]
    labels = dict(rows_used)
    spread = [{"label": labels[r["method"]], **r} for r in spread_rows(per_method, starts)]
    result = {"suite": [asdict(s) for s in specs], "rows": rows, "starts": starts, "spread": spread,
              "per_sequence": per_method, "wall_s": time.perf_counter() - t0, "quick": quick,
              "fit": asdict(fit_cfg if fit_cfg is not None else FitConfig())}
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(out_dir / "bench.json", result)
    md = table_markdown(rows) + (spread_markdown(spread, starts) if starts > 1 else "")
    write_text(out_dir / "bench.md", md)
    return result


def table_markdown(rows: list[dict]) -> str:
    head = "| method | " + " | ".join(HEAD[c] for c in COLUMNS) + " | paper PJE-P / PJE-U / smooth |"
    lines = [head, "|" + "---|" * (len(COLUMNS) + 2)]
    for r in rows:
        p = PAPER.get(r["method"], ("–", "–", "–"))
        lines.append(f"| {r['label']} | " + " | ".join(cell(r, c) for c in COLUMNS) + f" | {p[0]} / {p[1]} / {p[2]} |")
    return "\n".join(lines) + "\n"


def spread_markdown(spread: list[dict], starts: int) -> str:
    """The spread over starts (:func:`spread_rows`) as a table under the means."""
    lines = ["", f"Spread over {starts} starts (standard deviation of the suite mean; the table above is the mean):", "",
             "| method | " + " | ".join(HEAD[c] for c in SPREAD_COLUMNS) + " |", "|" + "---|" * (len(SPREAD_COLUMNS) + 1)]
    for r in spread:
        lines.append(f"| {r['label']} | " + " | ".join("–" if not np.isfinite(r[c]) else
                                                       f"{r[c]:.{3 if c == 'scale_error' else 1}f}"
                                                       for c in SPREAD_COLUMNS) + " |")
    return "\n".join(lines) + "\n"
