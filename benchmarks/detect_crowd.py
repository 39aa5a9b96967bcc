"""The detect stage in a crowd: rendered sequences with other people walking and standing about.

Each sequence is one of the rendered suite's interactions with 3-8 distractors (``synth/crowd.py``:
walkers crossing in front of and behind the partner, bystanders), rendered once into
``--out/render`` (cached by spec). On the rendered frames it runs the product's detect stage as
``egomocap run`` does and plain MediaPipe Pose (video mode), and scores both against every
person's rendered silhouette (``people.npz``; ``egomocap.eval.crowd``): a frame's detection is
on the person whose silhouette box it overlaps most (box IoU >= 0.3), else on nobody.

Columns, over the frames where the partner is visible (at least half of their silhouette
unoccluded, and 1000 px of them):

* *on partner*: frames whose keypoints are on the partner, over the visible frames (recall);
* *precision*: of the visible frames where keypoints were given, those on the partner;
* *switches*: changes of the person the keypoints are on, between consecutive frames that
  have keypoints (all frames; on nobody counts as a person);
* *tracks*: people the product tracked, and the track it chose.

Targets (issue 17): on partner >= 95%, precision >= 98%, at most one switch per sequence.

    python benchmarks/detect_crowd.py [--out DIR] [--quick] [--seed N]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from egomocap.config import RunConfig  # noqa: E402
from egomocap.eval.crowd import on_whom, partner_visible, score  # noqa: E402
from egomocap.synth.motion import INTERACTIONS  # noqa: E402
from egomocap.synth.pipeline_bench import rendered, spec_key  # noqa: E402
from egomocap.synth.sequence import SynthSpec  # noqa: E402
from egomocap.stages import Inputs, run_stages  # noqa: E402
from egomocap.types import Keypoints2D  # noqa: E402
from egomocap.workspace import Workspace  # noqa: E402


def crowd_suite(quick: bool = False, seed: int = 600) -> list[SynthSpec]:
    """Each interaction with 3 distractors at 2.5 m and with 8 at 3 m (quick: two sequences),
    seeded ``seed``, ``seed + 1``, ..."""
    pairs = [(i, 2.5, 3) for i in INTERACTIONS] + [(i, 3.0, 8) for i in INTERACTIONS]
    if quick:
        pairs = [("greeting", 2.5, 3), ("touring", 3.0, 8)]
    return [SynthSpec(interaction=i, distance=d, frames=30, seed=seed + k, distractors=n)
            for k, (i, d, n) in enumerate(pairs)]


def measure(spec: SynthSpec, out: Path) -> dict:
    from detect_real import plain_pose  # noqa: E402  (beside this file)
    import cv2

    syn = rendered(spec, out / "render")
    people = np.load(syn / "people.npz")
    vis = partner_visible(people)
    boxes = people["silhouette_box"]  # [n, T, 4]
    cfg = RunConfig()
    cfg.video.fps = None
    ws = Workspace(out / "runs" / spec_key(spec))
    t = time.perf_counter()
    run_stages(ws, cfg, Inputs(video=syn / "rgb", source_fps=spec.fps), until="detect", force=("detect",))
    wall = time.perf_counter() - t
    kps = Keypoints2D.load(ws.keypoints_npz)
    T = len(kps.xyc)
    product = score([on_whom(kps.xyc[i], boxes[:, i]) for i in range(T)], vis)
    images = [cv2.cvtColor(cv2.imread(str(p)), cv2.COLOR_BGR2RGB) for p in sorted((syn / "rgb").glob("*.png"))]
    plain = score([on_whom(p, boxes[:, i]) for i, p in enumerate(plain_pose(images, static=False))], vis)
    info = json.loads((ws.root / "keypoints_tracks.json").read_text())
    return {"sequence": f"{spec.interaction} {spec.distance:g} m, {spec.distractors} others", "product": product,
            "plain": plain, "tracks": len(info.get("tracks", [])), "rule": info.get("rule", ""),
            "ms_per_frame": round(1000 * wall / T)}


def pct(a: int, b: int) -> str:
    return "–" if b == 0 else f"{a}/{b} ({100 * a / b:.0f}%)"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None, help="renders and run folders (kept; renders are reused)")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--seed", type=int, default=600, help="the first sequence's seed (600: the suite "
                    "the tracker's thresholds were chosen on; others: held out)")
    args = ap.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="detect_crowd_"))
    rows = []
    for spec in crowd_suite(args.quick, args.seed):
        rows.append(measure(spec, out))
        r = rows[-1]
        print(f"{r['sequence']}: product {pct(r['product']['on_partner'], r['product']['visible'])}, "
              f"plain {pct(r['plain']['on_partner'], r['plain']['visible'])}", flush=True)
    print("\n| sequence | partner visible | product on partner | product precision | product switches | "
          "plain on partner | plain precision | plain switches | tracks | detect ms/frame |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    tot = {w: {k: 0 for k in ("visible", "on_partner", "given_visible", "switches")} for w in ("product", "plain")}
    for r in rows:
        p, q = r["product"], r["plain"]
        for w in tot:
            for k in tot[w]:
                tot[w][k] += r[w][k]
        print(f"| {r['sequence']} | {p['visible']} | {pct(p['on_partner'], p['visible'])} | "
              f"{pct(p['on_partner'], p['given_visible'])} | {p['switches']} | {pct(q['on_partner'], q['visible'])} | "
              f"{pct(q['on_partner'], q['given_visible'])} | {q['switches']} | {r['tracks']} | {r['ms_per_frame']} |")
    p, q = tot["product"], tot["plain"]
    print(f"| all | {p['visible']} | {pct(p['on_partner'], p['visible'])} | {pct(p['on_partner'], p['given_visible'])} | "
          f"{p['switches']} | {pct(q['on_partner'], q['visible'])} | {pct(q['on_partner'], q['given_visible'])} | "
          f"{q['switches']} | | |")
    print(f"\nrenders and run folders in {out}")


if __name__ == "__main__":
    main()
