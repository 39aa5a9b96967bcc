"""The CPU dense scene (``sfm.dense: cpu``) against the true surfaces of rendered sequences.

    python benchmarks/dense_scene.py [--out DIR] [--frames N] [--keyframes N] [--only ROW ...]

Each sequence is rendered (cached in ``DIR/render``) and run through detection and the camera
stage with the dense step on; its mesh is then scored against the rendered scene's true planes
(ground, four walls, crates, the furniture of the sitting and steps rows), restricted to the
surfaces that at least three keyframes see (ignoring the people, who hide a little of it):
Chamfer distance, median accuracy and completeness (cm), F-score at 5 and 10 cm
(``eval/scene_metrics.py``), the recall at 5 cm of the furniture's own surfaces, and the time
per keyframe. Two rows per sequence: the dense step on the *true* cameras (the stereo alone), and on
*SfM's* cameras as the product runs (the world aligned to the truth by the similarity of the
camera centres). Issue 19's target: F-score@5 cm >= 0.7. Each SfM run's scene is also drawn
(``DIR/<run>_scene.png``: the ground's height field green, the dense mesh grey, the cameras red).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

# (row, interaction, distance m, wearer motion)
SEQUENCES = [("touring 2.5 m", "touring", 2.5, "interaction"), ("jogging 2.5 m", "jogging", 2.5, "interaction"),
             ("touring 1.5 m", "touring", 1.5, "interaction"), ("walk-stop-look", "touring", 2.5, "walk_stop_look"),
             ("greeting, standing wearer", "greeting", 2.0, "interaction"),
             ("sitting on a bench", "sitting", 2.0, "interaction"), ("steps", "steps", 3.5, "interaction")]
FURNITURE_FIRST_PLANE = 5  # scene_for's planes: the ground, four walls, then each piece of furniture's five
SAMPLES_PER_M2 = 400
VISIBILITY_SCALE = 4  # true depth maps for visibility at 1/4 of the frames' size


def truth_points(planes, world_from_cam: np.ndarray, K: np.ndarray, size, min_views: int = 3) -> np.ndarray:
    """Points on the true planes that at least ``min_views`` of the cameras see."""
    from egomocap.eval.scene_metrics import seen_by
    from egomocap.synth.textured_scene import render

    rng = np.random.default_rng(0)
    pts = []
    for p in planes:
        n = int(np.linalg.norm(np.cross(p.u, p.v)) * SAMPLES_PER_M2)
        a, b = rng.random((2, n))
        pts.append(p.origin + a[:, None] * p.u + b[:, None] * p.v)
    pts = np.concatenate(pts)
    f = 1.0 / VISIBILITY_SCALE
    Ks = np.diag([f, f, 1.0]) @ K
    small = (int(size[0] * f), int(size[1] * f))
    depths = [render(planes, m, Ks, small, return_depth=True)[1] for m in world_from_cam]
    return pts[seen_by(pts, depths, world_from_cam, Ks) >= min_views]


def scene_still(scene, world_from_cam: np.ndarray, path: Path) -> None:
    """Two views of a run's scene mesh (behind and above the camera path, and from the top):
    the ground's height field green, the dense mesh grey, the camera path red."""
    import cv2

    from egomocap.look_at import look_at
    from egomocap.types import SceneMesh
    from egomocap.viz.render import Mesh, Renderer

    c = world_from_cam[:, :3, 3]
    fwd = world_from_cam[:, :3, 2].mean(0)
    fwd[2] = 0
    fwd /= np.linalg.norm(fwd)
    h = float(np.median(c[:, 2]))
    W, H = 800, 500
    K = np.array([[500.0, 0, 400], [0, 500.0, 250], [0, 0, 1]])
    views = [look_at(c.mean(0) - fwd * 2.5 * h + np.array([0, 0, 1.5 * h]), c.mean(0) + fwd * 3 * h),
             look_at(c.mean(0) + np.array([0.01, 0, 6 * h]), c.mean(0) + fwd * 2 * h)]
    kind = scene.face_kind if scene.face_kind is not None else np.zeros(len(scene.faces), int)
    r = Renderer(W, H)
    try:
        out = []
        for v in views:
            cw = np.linalg.inv(v)
            vc = scene.vertices @ cw[:3, :3].T + cw[:3, 3]
            cc = c @ cw[:3, :3].T + cw[:3, 3]
            meshes = [Mesh(vc, scene.faces[kind == SceneMesh.GROUND], (0.55, 0.75, 0.55, 1.0)),
                      Mesh(vc, scene.faces[kind == SceneMesh.DENSE], (0.8, 0.75, 0.7, 1.0))]
            rgba = r.draw(meshes, K, lines=[(np.stack([cc[:-1], cc[1:]], 1), (1, 0, 0, 1))], background=(40, 40, 60, 255))
            out.append(rgba[..., 2::-1])
    finally:
        r.release()
    cv2.imwrite(str(path), np.hstack(out))


def main() -> None:
    from egomocap.config import RunConfig
    from egomocap.errors import EgomocapError
    from egomocap.eval.metrics import similarity_through_cameras
    from egomocap.eval.scene_metrics import sample_mesh, surface_scores
    from egomocap.scene import dense
    from egomocap.scene.stage import _images_and_masks
    from egomocap.stages import Inputs, run_stages
    from egomocap.synth.pipeline_bench import rendered
    from egomocap.synth.render_frames import scene_for
    from egomocap.synth.sequence import SynthSpec
    from egomocap.types import Frames, SceneMesh
    from egomocap.workspace import Workspace

    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--keyframes", type=int, default=30)
    ap.add_argument("--only", nargs="+", default=None, help="sequence rows to run (names as in the table)")
    args = ap.parse_args()
    root = args.out or Path(tempfile.mkdtemp(prefix="dense_scene_"))
    rows = []
    for k, (name, interaction, distance, wearer) in enumerate(SEQUENCES):
        if args.only and name not in args.only:
            continue
        spec = SynthSpec(interaction=interaction, distance=distance, frames=args.frames, seed=700 + k, wearer=wearer)
        syn = rendered(spec, root / "render")
        gt = dict(np.load(syn / "gt.npz"))
        cfg = RunConfig()
        cfg.video.fps = None
        cfg.sfm.threads = 1
        cfg.sfm.dense_keyframes = args.keyframes
        ws = Workspace(root / "runs" / name.replace(" ", "_").replace(",", ""))
        try:
            run_stages(ws, cfg, Inputs(video=syn / "rgb", source_fps=spec.fps), until="sfm")
        except EgomocapError as e:
            rows.append({"sequence": name, "cameras": "sfm", "note": str(e).splitlines()[0][:90]})
            continue
        frames = Frames.load(ws.frames_npz)
        planes = scene_for(gt, spec.seed)
        truth = truth_points(planes, gt["world_from_cam"], gt["K"], frames.image_size)
        n_furniture = 5 * len(gt.get("furniture_boxes", ()))
        furniture = truth_points(planes[FURNITURE_FIRST_PLANE:FURNITURE_FIRST_PLANE + n_furniture],
                                 gt["world_from_cam"], gt["K"], frames.image_size) if n_furniture else np.zeros((0, 3))

        def furniture_recall(mesh_points: np.ndarray) -> dict:
            """recall@5 cm of the furniture's own surfaces seen by three keyframes (the seat, the treads)."""
            if not len(furniture) or not len(mesh_points):
                return {}
            return {"furniture_R@5cm": surface_scores(mesh_points, furniture)["R@5cm"],
                    "furniture_points": len(furniture)}
        # the stereo alone: true cameras, true K, the run's frames and people masks
        images, masks = _images_and_masks(ws, frames)
        t0 = time.perf_counter()
        v, f, rep = dense.dense_mesh(images, masks, gt["K"], gt["world_from_cam"], np.ones(len(images), bool),
                                     truth[np.random.default_rng(1).choice(len(truth), min(len(truth), 20000))],
                                     args.keyframes)
        pts = sample_mesh(v, f, 200_000) if len(f) else np.zeros((0, 3))
        rows.append({"sequence": name, "cameras": "true", "truth_points": len(truth),
                     "s_per_keyframe": rep["depth_s_per_keyframe"], "fusion_s": rep["fusion_s"],
                     "total_s": time.perf_counter() - t0, "faces": len(f), **surface_scores(pts, truth),
                     **furniture_recall(pts)})
        print(rows[-1], flush=True)
        # as the product runs: SfM's cameras and mesh, aligned to the truth through the cameras
        cams = ws.cameras()
        scene = SceneMesh.load(ws.scene_npz)
        report = json.loads((ws.sfm_dir / "report.json").read_text())
        row = {"sequence": name, "cameras": "sfm", "truth_points": len(truth)}
        if "dense" not in report or scene.face_kind is None or not (scene.face_kind == SceneMesh.DENSE).any():
            why = report.get("dense", {}).get("error") or ("no SfM world: frames posed by "
                                                           + ", ".join(sorted(set(cams.pose_source.tolist()))))
            row["note"] = f"no dense mesh ({why})"
            rows.append(row)
            print(row, flush=True)
            continue
        scene_still(scene, cams.world_from_cam, root / f"{ws.root.name}_scene.png")
        reg = cams.pose_source == "sfm"
        s, R, t = similarity_through_cameras(cams.world_from_cam[reg], gt["world_from_cam"][reg])
        dv = s * scene.vertices @ R.T + t
        df = scene.faces[scene.face_kind == SceneMesh.DENSE]
        d = report["dense"]
        pts = sample_mesh(dv, df, 200_000)
        row.update({"s_per_keyframe": d["depth_s_per_keyframe"], "fusion_s": d["fusion_s"], "total_s": d["seconds"],
                    "faces": len(df), **surface_scores(pts, truth), **furniture_recall(pts)})
        rows.append(row)
        print(row, flush=True)
    print(table(rows))
    (root / "dense_scene.md").write_text(table(rows) + "\n")
    print(f"\nwrote {root / 'dense_scene.md'}")


def table(rows: list[dict]) -> str:
    cols = [("sequence", "sequence"), ("cameras", "cameras"), ("F@5cm", "F@5 cm"), ("F@10cm", "F@10 cm"),
            ("P@5cm", "precision@5"), ("R@5cm", "recall@5"), ("furniture_R@5cm", "furniture recall@5"),
            ("chamfer_cm", "Chamfer cm"),
            ("accuracy_cm", "acc. median cm"), ("completeness_cm", "comp. median cm"),
            ("s_per_keyframe", "s / keyframe"), ("fusion_s", "fusion s"), ("faces", "faces"), ("note", "note")]
    out = ["| " + " | ".join(h for _, h in cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        cells = []
        for key, _ in cols:
            v = r.get(key, "")
            cells.append(f"{v:.3g}" if isinstance(v, float) else str(v))
        out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out)


if __name__ == "__main__":
    main()
