"""Stills of the rendered benchmark's frames, as the detector and SfM see them: the same moment of
one sequence with the scene in dead-leaves noise and in mosaics of photographs, each as a
pinhole render and through a headset's camera (``synth/camera_effects.py``), with other people
about; the people dressed (``synth/outfit.py``) and in the sun (``synth/shadows.py``).

    python benchmarks/render_stills.py [--photos DIR] [--out OUT.png]   (default docs/render_stills.png)
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    from egomocap.synth.run_folder import write_synthetic_run
    from egomocap.synth.sequence import SynthSpec

    ap = argparse.ArgumentParser()
    ap.add_argument("--photos", default=str(ROOT.parent / "shared" / "data" / "sfm" / "sacre_coeur"))
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "render_stills.png")
    ap.add_argument("--frame", type=int, default=9)
    args = ap.parse_args()
    tiles = []
    with tempfile.TemporaryDirectory() as tmp:
        for photos in (None, args.photos):
            for effects in (False, True):
                spec = SynthSpec(interaction="touring", distance=2.5, frames=args.frame + 1, seed=11, distractors=3,
                                 wearer="walk_stop_look", camera_effects=effects, scene_photos=photos)
                ws, _ = write_synthetic_run(Path(tmp) / f"{photos is None}{effects}", spec, render=True)
                img = cv2.imread(str(ws.root / "rgb" / f"{args.frame:06d}.png"))
                label = ("photographs" if photos else "dead leaves") + (", headset camera" if effects else ", pinhole")
                cv2.putText(img, label, (10, 28), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (0, 0, 0), 4, cv2.LINE_AA)
                cv2.putText(img, label, (10, 28), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (255, 255, 255), 2, cv2.LINE_AA)
                tiles.append(img)
    sheet = np.vstack([np.hstack(tiles[:2]), np.hstack(tiles[2:])])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(args.out), sheet)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
