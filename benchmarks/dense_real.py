"""The CPU dense scene on real photographs: COLMAP's sparse model, then ``scene/dense.py``.

    python benchmarks/dense_real.py [--photos DIR] [--out DIR] [--max-size PX]

Default: the shared ``sfm/sacre_coeur`` photos (ten tourist photos of one facade, each its own
camera). Registers them with COLMAP (exhaustive matching, one camera per photo), undistorts and
shrinks each photo to ``--max-size``, computes the dense mesh with every registered photo as a
keyframe, and writes ``scene.ply`` and ``scene.png`` (two views of the mesh, coloured by the
photos) with a one-row table: photos registered, depth maps, valid depth, time per keyframe,
faces. There is no truth here: look at the picture.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def photos_and_cameras(rec, folder: Path, names: list[str], max_size: int):
    """Undistorted, shrunk photos, their K and world_from_cam, for the registered ones."""
    images, Ks, poses, kept = [], [], [], []
    by_name = {im.name: im for im in rec.images.values() if im.has_pose}
    for n in names:
        im = by_name.get(n)
        if im is None:
            continue
        cam = rec.cameras[im.camera_id]
        K = np.asarray(cam.calibration_matrix(), float)
        model = str(cam.model).split(".")[-1]
        dist = np.zeros(4)
        if model in ("SIMPLE_RADIAL", "RADIAL"):
            dist[:len(cam.params) - 3] = cam.params[3:]
        img = cv2.imread(str(folder / n))
        img = cv2.undistort(img, K, dist) if dist.any() else img
        f = min(1.0, max_size / max(img.shape[:2]))
        if f < 1.0:
            img = cv2.resize(img, (round(img.shape[1] * f), round(img.shape[0] * f)), interpolation=cv2.INTER_AREA)
            K = np.diag([img.shape[1] / cam.width, img.shape[0] / cam.height, 1.0]) @ K
        cfw = np.eye(4)
        cfw[:3] = im.cam_from_world().matrix()
        images.append(img)
        Ks.append(K)
        poses.append(np.linalg.inv(cfw))
        kept.append(n)
    return images, np.stack(Ks), np.stack(poses), kept


def still(verts: np.ndarray, faces: np.ndarray, colours: np.ndarray, world_from_cam: np.ndarray, path: Path) -> None:
    """Two views of the mesh: from the photographers' mean position and from the side, vertex-coloured (flat shading through the package's renderer is grey)."""
    import open3d as o3d

    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(verts), o3d.utility.Vector3iVector(faces))
    mesh.vertex_colors = o3d.utility.Vector3dVector(colours)
    mesh.compute_vertex_normals()
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
    c = world_from_cam[:, :3, 3].mean(0)
    fwd = world_from_cam[:, :3, 2].mean(0)
    fwd /= np.linalg.norm(fwd)
    up = -world_from_cam[:, :3, 1].mean(0)
    up /= np.linalg.norm(up)
    centre = np.median(verts, axis=0)
    dist = np.linalg.norm(centre - c)
    side = np.cross(fwd, up)
    eyes = [c, centre - 0.6 * dist * side + 0.1 * dist * up - 0.3 * dist * fwd]
    W, H = 640, 480
    out = []
    for eye in eyes:
        rays = o3d.t.geometry.RaycastingScene.create_rays_pinhole(
            fov_deg=60, center=o3d.core.Tensor(centre.astype(np.float32)), eye=o3d.core.Tensor(eye.astype(np.float32)),
            up=o3d.core.Tensor(up.astype(np.float32)), width_px=W, height_px=H)
        hit = scene.cast_rays(rays)
        tri = hit["primitive_ids"].numpy()
        uv = hit["primitive_uvs"].numpy()
        img = np.full((H, W, 3), 40, np.uint8)
        ok = tri != o3d.t.geometry.RaycastingScene.INVALID_ID
        f = faces[tri[ok]]
        w = np.stack([1 - uv[ok, 0] - uv[ok, 1], uv[ok, 0], uv[ok, 1]], 1)
        col = (colours[f] * w[..., None]).sum(1)
        n = hit["primitive_normals"].numpy()[ok]
        shade = 0.6 + 0.4 * np.abs(n @ (-fwd))
        img[ok] = np.clip(255 * col * shade[:, None], 0, 255).astype(np.uint8)[:, ::-1]
        out.append(img)
    cv2.imwrite(str(path), np.hstack(out))


def main() -> None:
    from egomocap.config import SfmConfig
    from egomocap.scene.colmap_sfm import run_colmap
    from egomocap.scene.dense import dense_mesh
    from egomocap.scene.stage import _write_ply

    ap = argparse.ArgumentParser()
    ap.add_argument("--photos", type=Path, default=ROOT.parent / "shared" / "data" / "sfm" / "sacre_coeur")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--max-size", type=int, default=960)
    args = ap.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="dense_real_"))
    out.mkdir(parents=True, exist_ok=True)
    names = sorted(p.name for p in args.photos.iterdir() if p.suffix.lower() in (".jpg", ".jpeg", ".png"))
    t0 = time.perf_counter()
    sfm = run_colmap(args.photos, names, out / "sfm", SfmConfig(matcher="exhaustive"), per_image_cameras=True)
    rec = sfm.reconstruction
    t1 = time.perf_counter()
    images, Ks, poses, kept = photos_and_cameras(rec, args.photos, names, args.max_size)
    points = np.array([p.xyz for p in rec.points3D.values() if p.track.length() >= 3])
    v, f, rep = dense_mesh(images, None, Ks, poses, np.ones(len(images), bool), points, keyframes=len(images))
    t2 = time.perf_counter()
    _write_ply(out / "scene.ply", v, f)
    # vertex colours: the photo that sees the vertex nearest, at its pixel
    colours = np.full((len(v), 3), 0.6)
    best = np.full(len(v), np.inf)
    for img, K, m in zip(images, Ks, poses):
        cfw = np.linalg.inv(m)
        X = v @ cfw[:3, :3].T + cfw[:3, 3]
        with np.errstate(divide="ignore", invalid="ignore"):
            u, w = X[:, 0] / X[:, 2] * K[0, 0] + K[0, 2], X[:, 1] / X[:, 2] * K[1, 1] + K[1, 2]
        ok = (X[:, 2] > 0) & (u >= 0) & (u < img.shape[1]) & (w >= 0) & (w < img.shape[0]) & (X[:, 2] < best)
        colours[ok] = img[w[ok].astype(int), u[ok].astype(int), ::-1] / 255.0
        best[ok] = X[ok, 2]
    if len(f):
        still(v, f, colours, poses, out / "scene.png")
    print(f"| photos | registered | depth maps | valid depth | s / keyframe | fusion s | faces | sfm s | dense s |\n"
          f"|---|---|---|---|---|---|---|---|---|\n"
          f"| {args.photos.name} ({len(names)}) | {len(kept)} | {rep['depth_maps']} | {rep['valid_fraction']:.2f} | "
          f"{rep['depth_s_per_keyframe']} | {rep['fusion_s']} | {rep['faces']} | {t1 - t0:.0f} | {t2 - t1:.0f} |")
    print(f"wrote {out / 'scene.ply'} and {out / 'scene.png'}")


if __name__ == "__main__":
    main()
