"""The CPU dense scene (scene/dense.py): plane-sweep depth, consistency, TSDF fusion, the stage's
use of it, and the surface metrics of benchmarks/dense_scene.py."""

from __future__ import annotations

import logging
from types import SimpleNamespace

import numpy as np
import pytest

from egomocap.eval.scene_metrics import sample_mesh, seen_by, surface_scores
from egomocap.scene import dense
from egomocap.synth.textured_scene import default_scene, render, walk_cameras
from egomocap.types import SceneMesh

W, H = 320, 240
K = np.array([[250.0, 0, 160], [0, 250.0, 120], [0, 0, 1]])


@pytest.fixture(scope="module")
def walk():
    """Eight frames of a walk through the textured scene, with their true depth."""
    cams = walk_cameras(8, step=0.3)
    planes = default_scene(0)
    out = [render(planes, c, K, (W, H), return_depth=True) for c in cams]
    return cams, [o[0] for o in out], [o[1] for o in out]


def _points_seen(cams, depths, n=3000):
    """World points on the true surfaces (for the depth range), from the true depth maps."""
    rng = np.random.default_rng(0)
    pts = []
    for c, d in zip(cams, depths):
        ys, xs = np.nonzero(np.isfinite(d))
        k = rng.choice(len(xs), n // len(cams))
        z = d[ys[k], xs[k]]
        X = np.stack([(xs[k] + 0.5 - K[0, 2]) / K[0, 0] * z, (ys[k] + 0.5 - K[1, 2]) / K[1, 1] * z, z], 1)
        pts.append(X @ c[:3, :3].T + c[:3, 3])
    return np.concatenate(pts)


def test_zncc_is_one_for_the_same_patch_and_minus_one_for_its_negative():
    img = np.random.default_rng(0).random((40, 50)).astype(np.float32)
    stats = dense.ref_stats(img, 7)
    assert np.allclose(dense.zncc(stats, img.copy(), 7)[5:-5, 5:-5], 1.0, atol=1e-2)
    assert np.allclose(dense.zncc(stats, 1.0 - img, 7)[5:-5, 5:-5], -1.0, atol=1e-2)


def test_depth_map_of_a_rendered_walk_matches_the_true_depth(walk):
    cams, images, depths = walk
    t = 3
    nb = dense.choose_neighbours(t, cams, np.ones(len(cams), bool), 4.0)
    assert nb and t not in nb
    near, far, _ = dense.depth_range(_points_seen(cams, depths), np.linalg.inv(cams[t]), K, (W, H))
    d, score = dense.depth_map(images[t], [images[s] for s in nb], K, np.linalg.inv(cams[t]),
                               [np.linalg.inv(cams[s]) for s in nb], near, far)
    ok = (d > 0) & np.isfinite(depths[t])
    assert ok.mean() > 0.5  # measured 0.70
    rel = np.abs(d[ok] - depths[t][ok]) / depths[t][ok]
    assert np.median(rel) < 0.01 and (rel < 0.03).mean() > 0.8  # measured 0.4%, 88%
    # the same sweep with a neighbour's pose wrong by 20 cm sideways finds other depths
    bad = np.linalg.inv(cams[nb[0]])
    bad[:3, 3] += bad[:3, :3] @ np.array([0.0, 0.2, 0.0])
    d2, _ = dense.depth_map(images[t], [images[nb[0]]], K, np.linalg.inv(cams[t]), [bad], near, far)
    ok2 = (d2 > 0) & np.isfinite(depths[t])
    assert (np.abs(d2[ok2] - depths[t][ok2]) / depths[t][ok2] < 0.03).mean() < 0.5


def test_depth_that_other_keyframes_do_not_see_is_dropped():
    d = np.full((30, 40), 2.0, np.float32)
    cams = np.stack([np.eye(4)] * 4)
    cams[:, 0, 3] = [0.0, 0.05, 0.1, 0.15]
    bad = d.copy()
    bad[:, :20] = 3.0  # half of this map sees a surface the others do not
    kept = dense.consistent({0: d, 1: d.copy(), 2: d.copy(), 3: bad}, cams,
                            np.array([[40.0, 0, 20], [0, 40.0, 15], [0, 0, 1]]))
    assert (kept[3][:, :18] == 0).all() and (kept[3][:, 24:36] > 0).mean() > 0.9
    # the good maps keep their depth where two others agree (all but the strip the others do not see)
    assert (kept[1][:, 5:35] > 0).mean() > 0.9


def _plane_depth(Kp: np.ndarray, size, n: np.ndarray, c: float) -> np.ndarray:
    """Depth [H, W] of the plane n . X = c seen by a camera at the origin."""
    ys, xs = np.mgrid[0:size[1], 0:size[0]] + 0.5
    rays = np.stack([(xs - Kp[0, 2]) / Kp[0, 0], (ys - Kp[1, 2]) / Kp[1, 1], np.ones_like(xs)], -1)
    return (c / (rays @ n)).astype(np.float32)


def test_the_surface_behind_a_person_is_the_plane_around_them():
    Kp = np.array([[100.0, 0, 80], [0, 100.0, 60], [0, 0, 1]])
    truth = _plane_depth(Kp, (160, 120), np.array([0.0, 0.6, 0.8]), 1.6)  # a floor-like tilted plane
    usable = np.full((120, 160), 255, np.uint8)
    usable[30:90, 60:100] = 0  # a person
    usable[10:20, :30] = 0  # a person cut by the image's left edge
    seen = np.where(usable > 0, truth, 0)
    seen[:, 56:60] = 0  # no depth right beside the person (the ZNCC window over their edge)
    fill = dense.fill_hidden(seen, usable)
    assert (fill[usable > 0] == 0).all()
    body = fill[30:90, 60:100]
    assert (body > 0).all() and np.abs(body - truth[30:90, 60:100]).max() < 1e-3 * truth.max()
    assert (fill[10:20, :30] == 0).all()  # no kept depth on its left: nothing to continue
    far = seen.copy()
    far[:, 50:60] = 0  # the nearest kept depth 11 px from the run, beyond FILL_REACH (5 px here)
    assert (dense.fill_hidden(far, usable)[30:90] == 0).all()


def test_a_surface_behind_a_person_is_kept_only_where_the_keyframes_agree_on_it():
    Kp = np.array([[100.0, 0, 80], [0, 100.0, 60], [0, 0, 1]])
    cams = np.stack([np.eye(4)] * 4)
    cams[:, 0, 3] = [0.0, 0.05, 0.1, 0.15]
    kept, masks = {}, []
    for t in range(4):  # a wall at z = 2 m, a person 1 m away in front of x = 0.2 m
        d = np.full((120, 160), 2.0, np.float32)
        m = np.full((120, 160), 255, np.uint8)
        u = round(80 + 100 * (0.2 - cams[t, 0, 3]) / 1.0)
        m[20:100, u - 15:u + 15] = 0
        d[m == 0] = 0
        kept[t] = d
        masks.append(m)
    kept[3][:, round(80 + 100 * 0.05) + 15:] = 3.0  # this view sees another surface on the right
    out, added = dense.with_hidden(kept, masks, cams, Kp)
    for t in range(3):
        hole = masks[t] == 0
        assert (out[t][hole] > 0).mean() > 0.9 and np.abs(out[t][hole][out[t][hole] > 0] - 2.0).max() < 0.04
    hole3 = masks[3] == 0
    # the slope from 2 m to 3 m across the person in view 3: the others see 2 m there; kept only
    # where it is still within AGREE of 2 m, at its left end
    assert (out[3][hole3] > 0).mean() < 0.3 and np.abs(out[3][hole3][out[3][hole3] > 0] - 2.0).max() < 0.04
    assert added == sum(int(((kept[t] == 0) & (out[t] > 0)).sum()) for t in range(4))
    assert dense.with_hidden(kept, None, cams, Kp) == (kept, 0)


def _consistent_by_counting_every_keyframe(depths, world_from_cam, Ks):
    """The consistency test written plainly: every other keyframe counted, in the given order."""
    out = {}
    for t, d in depths.items():
        ys, xs = np.nonzero(d > 0)
        z = d[ys, xs]
        K = Ks[t]
        Xw = np.stack([(xs + 0.5 - K[0, 2]) / K[0, 0] * z, (ys + 0.5 - K[1, 2]) / K[1, 1] * z, z], 1) \
            @ world_from_cam[t, :3, :3].T + world_from_cam[t, :3, 3]
        agree = np.zeros(len(z), int)
        for s, ds_map in depths.items():
            if s == t:
                continue
            cfw = np.linalg.inv(world_from_cam[s])
            Xs = Xw @ cfw[:3, :3].T + cfw[:3, 3]
            with np.errstate(divide="ignore", invalid="ignore"):
                u = np.floor(Xs[:, 0] / Xs[:, 2] * Ks[s, 0, 0] + Ks[s, 0, 2])
                v = np.floor(Xs[:, 1] / Xs[:, 2] * Ks[s, 1, 1] + Ks[s, 1, 2])
            ok = (Xs[:, 2] > 0) & (u >= 0) & (u < ds_map.shape[1]) & (v >= 0) & (v < ds_map.shape[0])
            ds = np.zeros(len(z))
            ds[ok] = ds_map[v[ok].astype(int), u[ok].astype(int)]
            agree += ok & (ds > 0) & (np.abs(ds - Xs[:, 2]) < dense.AGREE * Xs[:, 2])
        keep = np.zeros_like(d)
        sel = agree >= min(dense.MIN_AGREE, len(depths) - 1)
        keep[ys[sel], xs[sel]] = d[ys[sel], xs[sel]]
        out[t] = keep
    return out


def test_the_fast_consistency_test_keeps_what_counting_every_keyframe_keeps(walk):
    cams, _, depths = walk
    rng = np.random.default_rng(3)
    noisy = {}
    for t in (0, 2, 3, 5, 7):  # the true depth, 0.5% noise, a fifth of it wrong, holes
        d = np.where(np.isfinite(depths[t]), depths[t], 0).astype(np.float32)
        d *= 1 + 0.005 * rng.standard_normal(d.shape).astype(np.float32)
        wrong = rng.random(d.shape) < 0.2
        d[wrong] *= rng.uniform(0.5, 1.5, wrong.sum()).astype(np.float32)
        d[rng.random(d.shape) < 0.3] = 0
        noisy[t] = d
    Ks = dense.per_frame(K, len(cams))
    fast, slow = dense.consistent(noisy, cams, K), _consistent_by_counting_every_keyframe(noisy, cams, Ks)
    for t in noisy:
        np.testing.assert_array_equal(fast[t], slow[t])
        assert 0.1 < (fast[t] > 0).mean() < (noisy[t] > 0).mean()  # some kept (measured from 0.15), some dropped


def test_the_sweeps_shortcuts_give_the_plain_formulas():
    rng = np.random.default_rng(0)
    for n, k in ((4, 2), (3, 2), (4, 4), (5, 2)):
        x = rng.standard_normal((n, 20, 30)).astype(np.float32)
        np.testing.assert_allclose(dense.top_k_mean(x, k), np.sort(x, 0)[-k:].mean(0), atol=1e-6)
    ref, warped = rng.random((2, 40, 50)).astype(np.float32)
    w = dense.WINDOW
    m, mr = dense.box(warped, w), dense.box(ref, w)
    sd = np.sqrt(np.maximum(dense.box(warped * warped, w) - m * m, 0))
    sr = np.sqrt(np.maximum(dense.box(ref * ref, w) - mr * mr, 0))
    plain = (dense.box(warped * ref, w) - mr * m) / (sr * sd + dense.EPS)
    np.testing.assert_allclose(dense.zncc(dense.ref_stats(ref, w), warped, w), plain, atol=1e-4)


def test_fusion_of_a_plane_is_a_plane():
    Kp = np.array([[100.0, 0, 80], [0, 100.0, 60], [0, 0, 1]])
    cams = np.stack([np.eye(4)] * 3)
    cams[:, 0, 3] = [0.0, 0.1, 0.2]
    depths = {k: np.full((120, 160), 2.0, np.float32) for k in range(3)}
    images = [np.full((120, 160, 3), 128, np.uint8)] * 3
    v, f, = dense.fuse(depths, images, cams, Kp, 2.0)
    assert len(f) > 100
    assert np.abs(v[:, 2] - 2.0).max() < 2 * dense.VOXEL * 2.0


def test_the_stage_joins_the_dense_mesh_to_the_ground_and_labels_the_faces(walk, caplog):
    from egomocap.config import SfmConfig
    from egomocap.scene.stage import with_dense

    cams, images, depths = walk
    cfg = SfmConfig(dense="colmap", dense_keyframes=8)  # no CUDA here: the CPU step, with a warning
    poses = SimpleNamespace(K=K, dist=np.zeros(0), registered=np.ones(len(cams), bool))
    ground_v = np.array([[-10, -10, 0], [10, -10, 0], [10, 10, 0], [-10, 10, 0.0]])
    ground_f = np.array([[0, 1, 2], [0, 2, 3]])
    report: dict = {}
    masks = [np.full((H, W), 255, np.uint8)] * len(cams)
    with caplog.at_level(logging.WARNING):
        v, f, kind = with_dense(None, None, cfg, poses, cams, _points_seen(cams, depths), (images, masks), np.eye(4),
                                report, ground_v, ground_f)
    assert "no CUDA" in caplog.text and report["dense"]["mode"] == "cpu"
    assert kind is not None and (kind[:2] == SceneMesh.GROUND).all() and (kind[2:] == SceneMesh.DENSE).all()
    assert len(f) == 2 + report["dense"]["faces"] and report["dense"]["faces"] > 1000
    # the walls at y = +-4 m are in the mesh: dense vertices that high up and that far out
    dv = v[np.unique(f[kind == SceneMesh.DENSE])]
    wall = (dv[:, 2] > 0.5) & (np.abs(np.abs(dv[:, 1]) - 4.0) < 0.1)
    assert wall.sum() > 100
    # and nothing else changes with sfm.dense none
    v0, f0, k0 = with_dense(None, None, SfmConfig(dense="none"), poses, cams, None, None, np.eye(4), {},
                            ground_v, ground_f)
    assert k0 is None and len(f0) == 2


def test_the_dense_mesh_is_the_same_surface_every_time(walk):
    """Not bit for bit: Open3D's threads gave the same surface with a few vertices otherwise
    (seen once in three runs of this test); within a millimetre everywhere."""
    cams, images, depths = walk
    pts = _points_seen(cams, depths)
    a = dense.dense_mesh(images, None, K, cams, np.ones(len(cams), bool), pts, keyframes=6)
    b = dense.dense_mesh(images, None, K, cams, np.ones(len(cams), bool), pts, keyframes=6)
    assert len(a[1]) > 1000 and abs(len(a[1]) - len(b[1])) < 0.01 * len(a[1])
    from scipy.spatial import cKDTree

    d, _ = cKDTree(b[0]).query(a[0])
    assert (d < 1e-3).mean() > 0.98


def test_canonical_order_keeps_the_surface_and_its_orientation():
    v = np.array([[1.0, 0, 0], [0, 0, 0], [0, 1, 0], [1, 1, 0]])
    f = np.array([[1, 0, 3], [1, 3, 2]])
    cv, cf = dense.canonical(v, f, 0.01)
    n = lambda vv, ff: np.cross(vv[ff[:, 1]] - vv[ff[:, 0]], vv[ff[:, 2]] - vv[ff[:, 0]])  # noqa: E731
    assert np.allclose(sorted(map(tuple, cv[cf].reshape(-1, 3))), sorted(map(tuple, v[f].reshape(-1, 3))))
    assert (n(cv, cf)[:, 2] > 0).all() and (n(v, f)[:, 2] > 0).all()
    perm = np.array([2, 0, 3, 1])  # the same mesh, its vertices in another order
    inv = np.argsort(perm)
    cv2_, cf2 = dense.canonical(v[perm], inv[f][::-1], 0.01)
    np.testing.assert_array_equal(cv, cv2_)
    np.testing.assert_array_equal(cf, cf2)


def test_scene_mesh_keeps_face_kinds_and_checks_their_length(tmp_path):
    v = np.random.default_rng(0).random((4, 3))
    f = np.array([[0, 1, 2], [1, 2, 3]])
    SceneMesh(vertices=v, faces=f, face_kind=np.array([0, 1])).save(tmp_path / "s.npz")
    assert SceneMesh.load(tmp_path / "s.npz").face_kind.tolist() == [0, 1]
    with pytest.raises(ValueError, match="face_kind"):
        SceneMesh(vertices=v, faces=f, face_kind=np.array([0]))


def test_surface_scores_reward_the_surface_and_punish_an_offset():
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.0]])
    f = np.array([[0, 1, 2], [0, 2, 3]])
    truth = sample_mesh(v, f, 20000, seed=1)
    same = surface_scores(sample_mesh(v, f, 20000, seed=2), truth)
    assert same["F@5cm"] > 0.99 and same["chamfer_cm"] < 1.0
    shifted = surface_scores(sample_mesh(v + [0, 0, 0.1], f, 20000, seed=2), truth)
    assert shifted["F@5cm"] == 0.0 and shifted["F@10cm"] < 0.6
    half = surface_scores(sample_mesh(v * [0.5, 1, 1], f, 20000, seed=2), truth)
    assert half["P@5cm"] > 0.99 and half["R@5cm"] < 0.6  # accurate but half complete


def test_seen_by_counts_only_unhidden_points():
    cams = np.stack([np.eye(4)] * 2)
    Kp = np.array([[10.0, 0, 5], [0, 10.0, 5], [0, 0, 1]])
    depth = np.full((10, 10), 2.0)
    pts = np.array([[0, 0, 2.0], [0, 0, 3.0], [0, 0, -1.0]])  # on the surface, behind it, behind the camera
    assert seen_by(pts, [depth, depth], cams, Kp).tolist() == [2, 0, 0]


def test_sfm_dense_is_validated():
    from egomocap.config import RunConfig, validate
    from egomocap.errors import InputError

    cfg = RunConfig()
    cfg.sfm.dense = "gpu"
    with pytest.raises(InputError, match="sfm.dense"):
        validate(cfg)
