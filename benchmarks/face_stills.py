"""Crops of the partner's face in a run: the detected face points (green) and the fitted body's
face points projected, with the face fitted (red) and without (blue, a second fit folder), one
crop per chosen frame, the head's direction drawn from the face's centre of each fit.

    python benchmarks/face_stills.py RUN --compare fit_noface --frames 2 10 20 30 -o docs/face_stills.png
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from egomocap.body.face_landmarks import fitted_points  # noqa: E402
from egomocap.projection import project  # noqa: E402
from egomocap.types import BodySequence, CameraTrack, Frames, Keypoints2D  # noqa: E402


def face_in_image(b: BodySequence, K: np.ndarray, t: int) -> tuple[np.ndarray, np.ndarray]:
    """The fitted face points [51, 2] and the head's direction's tip [2], in pixels of frame t."""
    w = b.metric_world_from_cam()[t]
    cam = (b.face_world[t] - w[:3, 3]) @ w[:3, :3]
    tip = cam.mean(0) + 0.15 * (w[:3, :3].T @ b.body_head_forward_world[t])
    return project(cam[None], K)[0], project(tip[None, None], K)[0, 0]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("--compare", default="fit_noface")
    ap.add_argument("--frames", type=int, nargs="+", default=[2, 10, 20, 30])
    ap.add_argument("-o", "--out", type=Path, default=Path("face_stills.png"))
    ap.add_argument("--size", type=int, default=260)
    args = ap.parse_args()
    frames = Frames.load(args.run / "frames" / "frames.npz")
    kps = Keypoints2D.load(args.run / "keypoints.npz")
    K = CameraTrack.load(args.run / "cameras.npz").K
    det = fitted_points(kps.face)
    fits = [(BodySequence.load(args.run / "fit" / "bodies.npz"), (0, 0, 255)),
            (BodySequence.load(args.run / args.compare / "bodies.npz"), (255, 128, 0))]
    tiles = []
    for t in args.frames:
        img = cv2.imread(str(args.run / "frames" / str(frames.paths[t])))
        seen = det[t, :, 2] > 0
        centre = det[t, seen, :2].mean(0) if seen.any() else face_in_image(fits[0][0], K, t)[0].mean(0)
        span = max(40.0, 2.2 * np.ptp(det[t, seen, :2], axis=0).max()) if seen.any() else 120.0
        x0, y0 = (centre - span / 2).astype(int)
        x0, y0 = max(x0, 0), max(y0, 0)
        crop = img[y0:y0 + int(span), x0:x0 + int(span)]
        k = args.size / crop.shape[0]
        crop = cv2.resize(crop, (int(round(crop.shape[1] * k)), args.size))
        at = lambda q: tuple(int(round(v)) for v in (np.asarray(q) - (x0, y0)) * k)  # noqa: E731
        for b, colour in fits[::-1]:
            pts, tip = face_in_image(b, K, t)
            for q in pts:
                cv2.circle(crop, at(q), 2, colour, -1)
            cv2.arrowedLine(crop, at(pts.mean(0)), at(tip), colour, 2, tipLength=0.2)
        for q in det[t, seen, :2]:
            cv2.circle(crop, at(q), 2, (0, 200, 0), -1)
        cv2.putText(crop, f"frame {frames.frame_indices[t]}", (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1)
        crop = cv2.copyMakeBorder(crop, 0, 0, 0, max(0, args.size - crop.shape[1]), cv2.BORDER_CONSTANT)
        tiles.append(crop)
    sheet = np.concatenate(tiles, 1)
    cv2.putText(sheet, "green: detected face points; red: face fitted; blue: face not fitted (arrows: head direction)",
                (6, args.size - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(args.out), sheet)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
