"""A dense scene mesh on the CPU: plane-sweep depth maps for keyframes, fused by Open3D's TSDF.

COLMAP's patch-match stereo needs CUDA, so the CPU path has its own dense step (issue 19):

1. **Keyframes** evenly spaced over the posed frames; for each, **neighbours**: other posed
   frames whose baseline makes an angle of ``MIN_ANGLE``-``MAX_ANGLE`` degrees at the scene's
   median depth, the closest to ``BEST_ANGLE`` first (too small a baseline gives no depth
   resolution, too wide a one changes the view too much to match).
2. **Depth by plane sweep** (:func:`sweep`): for hypotheses of inverse depth, each neighbour is
   warped into the keyframe through the hypothesis and compared by ZNCC over a small window;
   the cost of a hypothesis is the mean of the best ``TOP_K`` neighbours (so one occluded view
   does not veto a depth). Coarse to fine: a full sweep at ``COARSE_WIDTH`` px, then a narrow
   per-pixel sweep around it at the kept frames' size, with a parabola through the best three
   for sub-hypothesis depth. People are masked out: the partner by their silhouette, everyone
   else by their box (``scene/person_mask.py``, ``stage.dense_masks``).
3. **Consistency**: a keyframe's depth is kept where at least ``MIN_AGREE`` other keyframes see
   the same surface (their depth at the reprojected pixel within ``AGREE`` of it).
   **Behind the people** (:func:`with_hidden`): the surface round a person continued across
   them, row by row (:func:`fill_hidden`), kept where the other keyframes' continuations agree
   by the same test: the seat under a seated partner is hidden in every view.
4. **Fusion** (:func:`fuse`) with Open3D's TSDF voxel-block grid and marching cubes; components
   below ``MIN_COMPONENT`` of the triangles are dropped and the mesh is simplified by vertex
   clustering to at most ``MAX_TRIANGLES``, then put in a canonical order (:func:`canonical`).

Everything is in the SfM world's units; the voxel is a fraction of the median depth. The
measurements behind each choice: docs/decisions.md (*A dense scene mesh on the CPU*);
accuracy on rendered truth: ``benchmarks/dense_scene.py``.
"""

from __future__ import annotations

import time

import cv2
import numpy as np

MIN_ANGLE, BEST_ANGLE, MAX_ANGLE = 1.5, 6.0, 20.0  # degrees, at the median depth
NEIGHBOURS = 4
TOP_K = 2
COARSE_WIDTH = 320
COARSE_HYPOTHESES = 64
FINE_HYPOTHESES = 9
WINDOW = 7  # ZNCC window, pixels (at either level)
MIN_ZNCC = 0.5
# a window flatter than this (standard deviation, intensities 0-1) has no depth: ZNCC of sky and
# blank walls is noise (the shared sacre_coeur photos grew a blob out of the sky)
MIN_TEXTURE = 0.01
AGREE = 0.02  # relative depth difference between keyframes that still agree
MIN_AGREE = 2
VOXEL = 1 / 200  # of the median depth
MIN_COMPONENT = 0.01
MIN_WEIGHT = 1.5  # a voxel is meshed where at least two depth maps saw it
MIN_PIXELS = 100  # a depth map with fewer valid pixels is not fused
MAX_TRIANGLES = 200_000
# behind a person: a masked run of a row is filled where a kept depth lies within this fraction of
# the width of either end (the mask is grown past the body, and the ZNCC window fails at its edge)
FILL_REACH = 0.03
FILL_BORDER = 5  # kept pixels on each side whose median inverse depth is the run's end


def _gray(img: np.ndarray) -> np.ndarray:
    g = img.astype(np.float32).mean(-1) if img.ndim == 3 else img.astype(np.float32)
    return np.ascontiguousarray(g / 255.0, dtype=np.float32)


def box(x: np.ndarray, w: int) -> np.ndarray:
    """Mean over w x w windows of one image [H, W] (OpenCV's box filter: ten times torch's
    avg_pool2d on 2 cores, measured)."""
    return cv2.blur(x, (w, w), borderType=cv2.BORDER_REPLICATE)


def ref_stats(ref: np.ndarray, w: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The reference image, its window means and window standard deviations."""
    m = box(ref, w)
    return ref, m, np.sqrt(np.maximum(box(ref * ref, w) - m * m, 0))


def zncc(ref: tuple[np.ndarray, np.ndarray, np.ndarray], warped: np.ndarray, w: int) -> np.ndarray:
    """ZNCC of the reference (``ref_stats``) against a warped image [H, W] over w x w windows
    (the three window sums in one three-channel box filter)."""
    img, mr, sr = ref
    sums = box(np.dstack([warped, warped * warped, warped * img]), w)
    m = sums[..., 0]
    sd = np.sqrt(np.maximum(sums[..., 1] - m * m, 0))
    return (sums[..., 2] - mr * m) / (sr * sd + EPS)


def top_k_mean(scores: np.ndarray, k: int) -> np.ndarray:
    """Mean of the k largest of scores [n, ...] along the first axis; without ``np.partition``
    (a fifth of the sweep's time) for the counts the sweep uses."""
    n = len(scores)
    if k >= n:
        return scores.mean(0)
    if k == n - 1:
        return (scores.sum(0) - scores.min(0)) / k
    if n == 4 and k == 2:  # the sum less the two smallest, by a sorting network's first stages
        a, b = np.minimum(scores[0], scores[1]), np.maximum(scores[0], scores[1])
        c, d = np.minimum(scores[2], scores[3]), np.maximum(scores[2], scores[3])
        return (scores.sum(0) - np.minimum(a, c) - np.minimum(np.maximum(a, c), np.minimum(b, d))) / 2
    return -np.partition(-scores, k - 1, axis=0)[:k].mean(0)


EPS = 1e-4  # on the product of window standard deviations (intensities in 0-1): flat patches score ~0


def pixel_rays(K: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """[3, H*W] camera-frame rays (z = 1) through the pixel centres."""
    w, h = size
    xs, ys = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    return np.stack([(xs - K[0, 2]) / K[0, 0], (ys - K[1, 2]) / K[1, 1], np.ones_like(xs)]).reshape(3, -1).astype(np.float32)


def warp(src: np.ndarray, K_src: np.ndarray, src_from_ref: np.ndarray, rays: np.ndarray, depth: np.ndarray
         ) -> tuple[np.ndarray, np.ndarray]:
    """The source image seen at each ref pixel through the depth [H, W]; and where that sample lies
    inside the source image, in front of it."""
    H, W = depth.shape
    X = rays * depth.reshape(1, -1)
    Xs = src_from_ref[:3, :3].astype(np.float32) @ X + src_from_ref[:3, 3:4].astype(np.float32)
    z = np.maximum(Xs[2], 1e-6)
    # remap samples at integer pixel positions: this package's pixel centres are at +0.5
    u = (K_src[0, 0] * Xs[0] / z + K_src[0, 2] - 0.5).reshape(H, W).astype(np.float32)
    v = (K_src[1, 1] * Xs[1] / z + K_src[1, 2] - 0.5).reshape(H, W).astype(np.float32)
    h, w = src.shape
    out = cv2.remap(src, u, v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    ok = (Xs[2].reshape(H, W) > 0) & (u >= 0) & (u <= w - 1) & (v >= 0) & (v <= h - 1)
    return out, ok


def sweep(ref: np.ndarray, srcs: list[np.ndarray], K: np.ndarray, src_from_ref: list[np.ndarray],
          inv_depths: np.ndarray, K_srcs: list[np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Best hypothesis per pixel among inverse depths [D, H, W] (or [D] for all pixels); the
    sources' intrinsics are ``K_srcs`` (default: the reference's K).

    Returns the inverse depth [H, W] (sub-hypothesis by a parabola through the best three) and
    its score (mean ZNCC of the best ``TOP_K`` neighbours, -1 where no neighbour sees it).
    """
    H, W = ref.shape
    if inv_depths.ndim == 1:
        inv_depths = np.broadcast_to(inv_depths[:, None, None], (len(inv_depths), H, W))
    D = inv_depths.shape[0]
    rays = pixel_rays(K, (W, H))
    k = min(TOP_K, len(srcs))
    stats = ref_stats(ref, WINDOW)
    cost = np.empty((D, H, W), np.float32)
    scores = np.empty((len(srcs), H, W), np.float32)
    for d in range(D):
        depth = 1.0 / np.maximum(inv_depths[d], 1e-6)
        for j, (src, m) in enumerate(zip(srcs, src_from_ref)):
            img, ok = warp(src, K if K_srcs is None else K_srcs[j], m, rays, depth)
            scores[j] = np.where(ok, zncc(stats, img, WINDOW), -1.0)
        cost[d] = top_k_mean(scores, k)
    best = cost.argmax(0)
    take = lambda a, i: np.take_along_axis(a, i[None], 0)[0]  # noqa: E731
    score = take(cost, best)
    # parabola through the best and its two neighbours, in hypothesis index
    lo, hi = np.clip(best - 1, 0, D - 1), np.clip(best + 1, 0, D - 1)
    c0, c2 = take(cost, lo), take(cost, hi)
    denom = c0 - 2 * score + c2
    inner = (best > 0) & (best < D - 1) & (denom < -1e-6)
    offset = np.clip(np.where(inner, 0.5 * (c0 - c2) / np.where(inner, denom, 1.0), 0.0), -0.5, 0.5)
    i0 = take(inv_depths, best)
    step = np.where(offset >= 0, take(inv_depths, hi) - i0, i0 - take(inv_depths, lo))
    return i0 + offset * step, score


def depth_map(ref_img: np.ndarray, src_imgs: list[np.ndarray], K: np.ndarray, ref_from_world: np.ndarray,
              src_from_world: list[np.ndarray], near: float, far: float, mask: np.ndarray | None = None,
              K_srcs: list[np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Depth [H, W] (0 where unknown) and score of one keyframe, coarse to fine (module docstring).
    ``K_srcs``: the sources' intrinsics where they differ from the keyframe's (photos)."""
    H, W = ref_img.shape[:2]
    K_srcs = [K] * len(src_imgs) if K_srcs is None else list(K_srcs)
    rel = [s @ np.linalg.inv(ref_from_world) for s in src_from_world]
    f = min(1.0, COARSE_WIDTH / W)

    def small(im: np.ndarray, Ki: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        h, w = im.shape[:2]
        wc, hc = max(8, round(w * f)), max(8, round(h * f))
        return _gray(cv2.resize(im, (wc, hc), interpolation=cv2.INTER_AREA)), np.diag([wc / w, hc / h, 1.0]) @ Ki

    ref_c, Kc = small(ref_img, K)
    srcs_c = [small(im, Ki) for im, Ki in zip(src_imgs, K_srcs)]
    hyps = np.linspace(1.0 / far, 1.0 / near, COARSE_HYPOTHESES, dtype=np.float32)
    inv_c, _ = sweep(ref_c, [a for a, _ in srcs_c], Kc, rel, hyps, [k for _, k in srcs_c])
    step = float(hyps[1] - hyps[0])
    inv0 = cv2.resize(inv_c.astype(np.float32), (W, H), interpolation=cv2.INTER_LINEAR) if f < 1.0 else inv_c
    offsets = np.linspace(-1.5 * step, 1.5 * step, FINE_HYPOTHESES, dtype=np.float32)
    fine = np.maximum(inv0[None] + offsets[:, None, None], 0.5 / far)
    ref = _gray(ref_img)
    inv, score = sweep(ref, [_gray(s) for s in src_imgs], K, rel, fine, K_srcs)
    depth = 1.0 / np.maximum(inv, 1e-6)
    bad = (score < MIN_ZNCC) | (depth < near) | (depth > far) | (ref_stats(ref, WINDOW)[2] < MIN_TEXTURE)
    if mask is not None:
        bad |= ~mask.astype(bool)
    depth[bad] = 0.0
    return depth.astype(np.float32), score


def undistorted(images, K: np.ndarray, dist: np.ndarray):
    """The images without the lens's radial distortion (COLMAP's k1, k2 are OpenCV's), same K;
    each undistorted when used (``frame_images.mapped``)."""
    from ..projection import opencv_distortion
    from .frame_images import mapped

    d = opencv_distortion(dist)
    if not np.any(d):
        return images
    return mapped(images, lambda im: cv2.undistort(im, K, d))


def undistorted_masks(masks, K: np.ndarray, dist: np.ndarray):
    """Masks moved as :func:`undistorted` moves their images (nearest pixel: a mask stays 0 or
    255); the masks are drawn in the frames as recorded, where the keypoints and boxes are."""
    from ..projection import opencv_distortion
    from .frame_images import mapped

    d = opencv_distortion(dist)
    if masks is None or not np.any(d):
        return masks

    maps: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}  # by mask size: made once

    def one(m: np.ndarray) -> np.ndarray:
        h, w = m.shape[:2]
        if (w, h) not in maps:
            maps[w, h] = cv2.initUndistortRectifyMap(K, d, None, K, (w, h), cv2.CV_32FC1)
        return cv2.remap(m, *maps[w, h], cv2.INTER_NEAREST)  # outside the recorded frame: 0, nothing to use

    return mapped(masks, one)


def choose_keyframes(posed: np.ndarray, n: int) -> np.ndarray:
    idx = np.flatnonzero(posed)
    if len(idx) <= n:
        return idx
    return idx[np.unique(np.linspace(0, len(idx) - 1, n).round().astype(int))]


def choose_neighbours(t: int, world_from_cam: np.ndarray, posed: np.ndarray, median_depth: float,
                      n: int = NEIGHBOURS) -> list[int]:
    """Up to n posed frames whose baseline to frame t subtends MIN-MAX_ANGLE deg at the median
    depth, and whose optical axis is within 30 deg of t's; the closest to BEST_ANGLE first."""
    c = world_from_cam[:, :3, 3]
    z = world_from_cam[:, :3, 2]
    cand = []
    for s in np.flatnonzero(posed):
        if s == t:
            continue
        ang = np.degrees(np.arctan2(np.linalg.norm(c[s] - c[t]), median_depth))
        axis = np.degrees(np.arccos(np.clip(z[s] @ z[t], -1, 1)))
        if MIN_ANGLE <= ang <= MAX_ANGLE and axis < 30:
            cand.append((abs(ang - BEST_ANGLE), int(s)))
    return [s for _, s in sorted(cand)[:n]]


def depth_range(points: np.ndarray, cam_from_world: np.ndarray, K: np.ndarray, size) -> tuple[float, float, float] | None:
    """Near, far and median depth of the SfM points seen by a camera (None: fewer than 20)."""
    X = points @ cam_from_world[:3, :3].T + cam_from_world[:3, 3]
    z = X[:, 2]
    front = z > 0
    uv = (X[front, :2] / z[front, None]) * K[[0, 1], [0, 1]] + K[:2, 2]
    inside = (uv[:, 0] >= 0) & (uv[:, 0] < size[0]) & (uv[:, 1] >= 0) & (uv[:, 1] < size[1])
    zz = z[front][inside]
    if len(zz) < 20:
        return None
    lo, med, hi = np.percentile(zz, [2, 50, 98])
    return float(lo * 0.7), float(hi * 1.5), float(med)


def consistent(depths: dict[int, np.ndarray], world_from_cam: np.ndarray, Ks: np.ndarray,
               only: dict[int, np.ndarray] | None = None) -> dict[int, np.ndarray]:
    """Each keyframe's depth kept where at least MIN_AGREE other keyframes agree (module docstring);
    ``Ks``: one K for all frames, or one per frame; ``only``: the pixels to test (the rest: 0).

    The other keyframes are visited nearest camera first, and a pixel leaves the test once enough
    of them agree (the same result as counting every keyframe: ``tests/test_dense.py``; the test
    was a third of the dense step on a real walk)."""
    out = {}
    keys = list(depths)
    Ks = per_frame(Ks, len(world_from_cam))
    need = min(MIN_AGREE, len(keys) - 1)
    cam_from_world = {s: np.linalg.inv(world_from_cam[s]) for s in keys}
    centres = world_from_cam[:, :3, 3]
    for t in keys:
        d, K = depths[t], Ks[t]
        ys, xs = np.nonzero((d > 0) if only is None else (d > 0) & only[t])
        if not len(xs):
            out[t] = d
            continue
        z = d[ys, xs]
        Xc = np.stack([(xs + 0.5 - K[0, 2]) / K[0, 0] * z, (ys + 0.5 - K[1, 2]) / K[1, 1] * z, z], 1)
        Xw = Xc @ world_from_cam[t, :3, :3].T + world_from_cam[t, :3, 3]
        agree = np.zeros(len(z), int)
        todo = np.arange(len(z))  # the pixels still short of ``need``
        others = sorted((s for s in keys if s != t), key=lambda s: float(np.linalg.norm(centres[s] - centres[t])))
        for s in others:
            if not len(todo):
                break
            cfw = cam_from_world[s]
            Xs = Xw[todo] @ cfw[:3, :3].T + cfw[:3, 3]
            zs = Xs[:, 2]
            Hs, Ws = depths[s].shape
            with np.errstate(divide="ignore", invalid="ignore"):
                u = np.floor(Xs[:, 0] / zs * Ks[s, 0, 0] + Ks[s, 0, 2])
                v = np.floor(Xs[:, 1] / zs * Ks[s, 1, 1] + Ks[s, 1, 2])
            ok = (zs > 0) & (u >= 0) & (u < Ws) & (v >= 0) & (v < Hs)
            u, v = np.where(ok, u, 0).astype(np.int64), np.where(ok, v, 0).astype(np.int64)
            ds = np.zeros(len(todo))
            ds[ok] = depths[s][v[ok], u[ok]]
            agree[todo] += ok & (ds > 0) & (np.abs(ds - zs) < AGREE * zs)
            todo = todo[agree[todo] < need]
        keep = np.zeros_like(d)
        sel = agree >= need
        keep[ys[sel], xs[sel]] = d[ys[sel], xs[sel]]
        out[t] = keep
    return out


def fill_hidden(depth: np.ndarray, usable: np.ndarray) -> np.ndarray:
    """Depth hypotheses [H, W] for the masked pixels (``usable`` 0: a person), 0 elsewhere.

    Each masked run of a row gets the inverse depth interpolated linearly between the kept
    depths at its two ends (:data:`FILL_REACH`, :data:`FILL_BORDER`): a plane's inverse depth is
    affine in the pixel, so a seat, a floor or a wall that shows on both sides of a person is
    continued exactly behind them. Where the two ends lie on different surfaces the hypothesis is
    wrong, and other keyframes' hypotheses of the same place disagree with it: the caller keeps
    only the ones that :func:`consistent` keeps.
    """
    W = depth.shape[1]
    hidden = ~np.asarray(usable).astype(bool)
    out = np.zeros_like(depth)
    reach, k = max(2, round(FILL_REACH * W)), FILL_BORDER
    for y in np.flatnonzero(hidden.any(1)):
        edges = np.diff(np.r_[0, hidden[y].astype(np.int8), 0])
        valid = np.flatnonzero(depth[y] > 0)
        if len(valid) < 2:
            continue
        inv = 1.0 / depth[y, valid]
        for s, e in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)):  # the run [s, e)
            i, j = np.searchsorted(valid, s), np.searchsorted(valid, e)
            if i == 0 or j == len(valid) or s - valid[i - 1] > reach or valid[j] - (e - 1) > reach:
                continue  # an end at the image's edge, or no kept depth near it
            left, right = float(np.median(inv[max(0, i - k):i])), float(np.median(inv[j:j + k]))
            a = (np.arange(s, e) - valid[i - 1]) / (valid[j] - valid[i - 1])
            out[y, s:e] = 1.0 / ((1 - a) * left + a * right)
    return out


def with_hidden(kept: dict[int, np.ndarray], masks, world_from_cam: np.ndarray, Ks: np.ndarray
                ) -> tuple[dict[int, np.ndarray], int]:
    """The kept depth maps with the surfaces behind the people (:func:`fill_hidden`) where the
    other keyframes' hypotheses agree (:func:`consistent`), and how many pixels were added."""
    if masks is None or len(kept) < 2:
        return kept, 0
    hyp = {t: fill_hidden(d, masks[t]) for t, d in kept.items()}
    agreed = consistent({t: np.where(d > 0, d, hyp[t]) for t, d in kept.items()}, world_from_cam, Ks,
                        only={t: hyp[t] > 0 for t in kept})
    out, added = {}, 0
    for t, d in kept.items():
        new = (d == 0) & (agreed[t] > 0)
        out[t] = np.where(new, agreed[t], d).astype(d.dtype)
        added += int(new.sum())
    return out, added


def per_frame(K: np.ndarray, T: int) -> np.ndarray:
    """[T, 3, 3]: one K for every frame, or the per-frame Ks as given."""
    K = np.asarray(K, float)
    return np.broadcast_to(K, (T, 3, 3)) if K.ndim == 2 else K


def fuse(depths: dict[int, np.ndarray], images: list[np.ndarray], world_from_cam: np.ndarray, Ks: np.ndarray,
         median_depth: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and faces of the TSDF fusion of the depth maps (Open3D), cleaned and decimated."""
    import open3d as o3d
    from open3d.core import Tensor, float32, float64

    voxel = VOXEL * median_depth
    # the tensor VoxelBlockGrid: the legacy ScalableTSDFVolume of open3d-cpu 0.20 extracts no
    # triangle at all (measured: a plane seen 5 times, 0 triangles; the uniform volume and this
    # grid both mesh it)
    vbg = o3d.t.geometry.VoxelBlockGrid(attr_names=("tsdf", "weight", "color"), attr_dtypes=(float32, float32, float32),
                                        attr_channels=((1), (1), (3)), voxel_size=voxel, block_resolution=8,
                                        block_count=50_000)
    Ks = per_frame(Ks, len(world_from_cam))
    integrated = 0
    for t, d in depths.items():
        if (d > 0).sum() < MIN_PIXELS:
            continue
        K = Ks[t]
        # Open3D's pixel (u, v) is at x = (u - cx) / fx: this package's pixel centres are at +0.5
        intr = Tensor([[K[0, 0], 0, K[0, 2] - 0.5], [0, K[1, 1], K[1, 2] - 0.5], [0, 0, 1.0]], float64)
        far = float(d.max()) * 1.01
        depth = o3d.t.geometry.Image(Tensor(np.ascontiguousarray(d, np.float32)))
        colour = o3d.t.geometry.Image(Tensor(np.ascontiguousarray(images[t][:, :, ::-1], np.float32) / 255.0))
        extr = Tensor(np.linalg.inv(world_from_cam[t]), float64)
        blocks = vbg.compute_unique_block_coordinates(depth, intr, extr, 1.0, far)
        vbg.integrate(blocks, depth, colour, intr, intr, extr, 1.0, far)
        integrated += 1
    if integrated < 2:  # nothing, or one view: no voxel reaches MIN_WEIGHT (and Open3D raises on an empty grid)
        return np.zeros((0, 3)), np.zeros((0, 3), int)
    mesh = vbg.extract_triangle_mesh(weight_threshold=MIN_WEIGHT).to_legacy()
    if len(mesh.triangles) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3), int)
    cluster, counts, _ = mesh.cluster_connected_triangles()
    cluster, counts = np.asarray(cluster), np.asarray(counts)
    small = counts[cluster] < MIN_COMPONENT * len(cluster)
    mesh.remove_triangles_by_mask(small)
    mesh.remove_unreferenced_vertices()
    if len(mesh.triangles) > MAX_TRIANGLES:
        # vertex clustering: quadric decimation took 8.6 of 16 s on 12 keyframes, for the same F-score
        cell = voxel * np.sqrt(len(mesh.triangles) / MAX_TRIANGLES)
        mesh = mesh.simplify_vertex_clustering(cell)
        mesh.remove_degenerate_triangles()
        mesh.remove_unreferenced_vertices()
    return canonical(np.asarray(mesh.vertices, float), np.asarray(mesh.triangles, int), voxel)


def canonical(verts: np.ndarray, faces: np.ndarray, voxel: float) -> tuple[np.ndarray, np.ndarray]:
    """The mesh in an order that does not depend on Open3D's threads: vertices rounded to
    1/1000 of a voxel and sorted, each face starting at its smallest index (orientation kept),
    faces sorted. Open3D's threads give the surface in another order from one run to the next
    (and now and then a few vertices otherwise), and the contact term's samples, so the fit,
    followed the order (tests/test_pipeline_bench.py saw W-MPJPE 221.3 against 221.8 mm)."""
    q = voxel / 1000.0
    verts = np.round(verts / q) * q
    order = np.lexsort(verts.T[::-1])
    rank = np.empty(len(order), int)
    rank[order] = np.arange(len(order))
    f = rank[faces]
    roll = f.argmin(1)
    f = np.stack([f[np.arange(len(f)), (roll + k) % 3] for k in range(3)], 1)
    return verts[order], f[np.lexsort(f.T[::-1])]


def dense_mesh(images: list[np.ndarray], masks: list[np.ndarray] | None, K: np.ndarray, world_from_cam: np.ndarray,
               posed: np.ndarray, points: np.ndarray, keyframes: int = 30) -> tuple[np.ndarray, np.ndarray, dict]:
    """The scene mesh (vertices, faces) from the posed frames, and a report (module docstring).

    ``K``: one [3, 3] for a video's frames, or [T, 3, 3] for photos of several cameras.
    """
    t0 = time.perf_counter()
    Ks = per_frame(K, len(images))
    keys = choose_keyframes(posed, keyframes)
    ranges = {int(t): depth_range(points, np.linalg.inv(world_from_cam[t]), Ks[t], images[t].shape[1::-1])
              for t in keys}
    medians = [r[2] for r in ranges.values() if r is not None]
    if not medians:
        raise ValueError("no keyframe sees 20 SfM points: no depth range")
    median = float(np.median(medians))
    depths: dict[int, np.ndarray] = {}
    key_masks: dict[int, np.ndarray] = {}  # each drawn once (a silhouette runs the segmentation)
    for t in keys:
        t = int(t)
        nb = choose_neighbours(t, world_from_cam, posed, median)
        if ranges[t] is None or not nb:
            continue
        near, far, _ = ranges[t]
        if masks is not None:
            key_masks[t] = masks[t]
        cfw = [np.linalg.inv(world_from_cam[s]) for s in nb]
        depths[t], _ = depth_map(images[t], [images[s] for s in nb], Ks[t], np.linalg.inv(world_from_cam[t]), cfw,
                                 near, far, key_masks.get(t), [Ks[s] for s in nb])
    t1 = time.perf_counter()
    kept = consistent(depths, world_from_cam, Ks) if len(depths) > 1 else depths
    kept, hidden = with_hidden(kept, None if masks is None else key_masks, world_from_cam, Ks)
    verts, faces = fuse(kept, images, world_from_cam, Ks, median)
    t2 = time.perf_counter()
    report = {"keyframes": len(keys), "depth_maps": len(depths),
              "valid_fraction": round(float(np.mean([(d > 0).mean() for d in kept.values()])) if kept else 0.0, 3),
              "depth_s_per_keyframe": round((t1 - t0) / max(len(depths), 1), 2), "fusion_s": round(t2 - t1, 2),
              "hidden_pixels": hidden,
              "vertices": len(verts), "faces": len(faces), "voxel": VOXEL * median}
    return verts, faces, report
