"""Bone directions in the camera frame against the truth: BlazePose's own 3D points and the fits.

    python benchmarks/pose3d_bones.py BENCH_DIR [--fits fit_em fit_full]

``BENCH_DIR``: the folder of an ``egomocap bench --out`` run (pipeline level): its ``render/``
(each rendered sequence's truth, ``gt.npz``) and ``runs/`` (each run folder). Per sequence and
per bone (``fitting.terms.BONES_3D``: upper arms, forearms, thighs, shins, the trunk's sides, the
hip and shoulder lines), the angle between the true bone's direction in the camera frame and:

* *detector 3D*: the same bone in the run's ``keypoints.npz: pose3d`` (BlazePose's metric 3D
  points, whose axes are the camera's: ``types.Keypoints2D``), in every
  frame where the detector gave them;
* each fit named by ``--fits``: the fitted keypoints (``bodies.npz``) taken into the camera frame
  of its own corrected cameras, in the same frames.

Prints the median angle per sequence and per bone (means beside), all in degrees: what the fit
gains from a term that pulls it towards the detector's 3D (``fit.w_bones3d``) depends on the
detector's 3D being closer to the truth than the fit is without it.
"""
import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from egomocap.body import joint_sets  # noqa: E402
from egomocap.fitting.terms import BONES_3D  # noqa: E402
from egomocap.types import Keypoints2D  # noqa: E402


def index_of(joint_set: str, mp_name: str) -> int:
    """The point of ``joint_set`` that is MediaPipe's ``mp_name`` (the same body joint: e.g. body25's
    RShoulder for right_shoulder)."""
    recipe = dict(joint_sets.get("mediapipe33"))[mp_name]
    return next(i for i, (_, r) in enumerate(joint_sets.get(joint_set)) if r == recipe)


def directions(points: np.ndarray, joint_set: str) -> np.ndarray:
    """Unit directions [T, B, 3] of ``BONES_3D`` in points [T, J, 3] of ``joint_set``."""
    a = [index_of(joint_set, x) for x, _ in BONES_3D]
    b = [index_of(joint_set, y) for _, y in BONES_3D]
    d = points[:, b] - points[:, a]
    return d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-9)


def angles(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.degrees(np.arccos(np.clip((u * v).sum(-1), -1.0, 1.0)))


def fitted_in_camera(bodies: Path) -> tuple[np.ndarray, str]:
    """A fit's keypoints [T, K, 3] in its own cameras' frames, and their joint set."""
    with np.load(bodies) as z:
        kw, wfc, js = z["keypoints_world"], z["world_from_cam"], str(z["joint_set"])
        scale = float(z["scale"])
    cfw = np.linalg.inv(wfc)  # cameras in SfM units; the keypoints are metric: x S into the SfM world
    kc = np.einsum("tij,tkj->tki", cfw[:, :3, :3], kw * scale) + cfw[:, None, :3, 3]
    return kc, js


def measure(bench: Path, fits: list[str]) -> list[dict]:
    rows = []
    for syn in sorted((bench / "render").iterdir()):
        run = bench / "runs" / syn.name
        if not (run / "keypoints.npz").exists() or not (syn / "gt.npz").exists():
            continue
        kps = Keypoints2D.load(run / "keypoints.npz")
        if kps.pose3d is None:
            print(f"{run / 'keypoints.npz'}: no 3D points (detected before they were kept); skipped")
            continue
        with np.load(syn / "gt.npz") as gt:
            truth = directions(gt["keypoints_cam"], str(gt["joint_set"]))
        seen = (kps.pose3d[..., 3] > 0).any(1)
        row = {"sequence": syn.name, "frames": int(seen.sum()),
               "detector 3D": angles(directions(kps.pose3d[..., :3], "mediapipe33"), truth)[seen]}
        for f in fits:
            if (run / f / "bodies.npz").exists():
                kc, js = fitted_in_camera(run / f / "bodies.npz")
                row[f] = angles(directions(kc, js), truth)[seen]
        rows.append(row)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("bench", type=Path, help="an `egomocap bench --out` folder (pipeline level)")
    ap.add_argument("--fits", nargs="+", default=["fit_em", "fit_full"], help="fit folders of each run to score")
    args = ap.parse_args()
    rows = measure(args.bench, args.fits)
    if not rows:
        sys.exit(f"{args.bench}: no run with BlazePose's 3D points and its truth under render/ and runs/")
    cols = ["detector 3D"] + [f for f in args.fits if any(f in r for r in rows)]
    print("| sequence | frames | " + " | ".join(f"{c} median (mean) deg" for c in cols) + " |")
    print("|---|---|" + "---|" * len(cols))
    for r in rows:
        print(f"| {r['sequence']} | {r['frames']} | "
              + " | ".join(f"{np.median(r[c]):.1f} ({r[c].mean():.1f})" if c in r else "–" for c in cols) + " |")
    print("\n| bone | " + " | ".join(f"{c} median (mean) deg" for c in cols) + " |")
    print("|---|" + "---|" * len(cols))
    pooled = {c: np.concatenate([r[c] for r in rows if c in r]) for c in cols}
    for k, (a, b) in enumerate(BONES_3D):
        print(f"| {a} - {b} | " + " | ".join(f"{np.median(pooled[c][:, k]):.1f} ({pooled[c][:, k].mean():.1f})"
                                             for c in cols) + " |")
    print("| all | " + " | ".join(f"{np.median(pooled[c]):.1f} ({pooled[c].mean():.1f})" for c in cols) + " |")


if __name__ == "__main__":
    main()
