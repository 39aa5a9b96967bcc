"""Cameras and scene: interpolation, name matching, ground and gravity, mesh, real COLMAP runs."""

import json

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from conftest import shared
from egomocap.config import RunConfig, SfmConfig
from egomocap.errors import EgomocapError, InputError
from egomocap.eval.metrics import similarity_through_cameras
from egomocap.scene.cameras import interpolate_poses, match_frames
from egomocap.scene.ground import fit_ground, gravity_alignment, transform_plane
from egomocap.scene.mesh import height_field
from egomocap.stages import Inputs, run_stages
from egomocap.synth.textured_scene import default_scene, render, walk_cameras
from egomocap.types import CameraTrack, SceneMesh
from egomocap.workspace import Workspace


def _pose(yaw_deg, centre):
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("z", yaw_deg, degrees=True).as_matrix()
    T[:3, 3] = centre
    return T


def test_unregistered_frames_are_slerped_between_neighbours_and_held_at_the_ends():
    poses = np.stack([_pose(10 * t, [t, 2 * t, 0]) for t in range(8)])
    reg = np.array([False, True, True, False, False, True, True, False])
    holes = poses.copy()
    holes[~reg] = np.nan
    out = interpolate_poses(holes, reg)
    np.testing.assert_allclose(out[3], poses[3], atol=1e-9)  # rotation about one axis: slerp is exact
    np.testing.assert_allclose(out[4], poses[4], atol=1e-9)
    np.testing.assert_allclose(out[0], poses[1], atol=1e-9)  # before the first: the first's pose
    np.testing.assert_allclose(out[7], poses[6], atol=1e-9)
    np.testing.assert_array_equal(out[reg], poses[reg])


def test_model_images_match_frames_by_name_stem_or_number():
    model = {"000010.jpg": 1, "000020.png": 2, "frame_0030.jpg": 3}
    ids = match_frames(model, ["000010.jpg", "000020.jpg", "000030.jpg", "000040.jpg"], [10, 20, 30, 40])
    assert ids == [1, 2, 3, None]


def _ground_scene(rng, tilt_deg=12.0):
    """Points on a tilted ground, on a wall, and clutter; cameras 1.6 above the ground."""
    R = Rotation.from_euler("x", tilt_deg, degrees=True).as_matrix()
    ground = np.c_[rng.uniform(-5, 5, (800, 2)), rng.normal(0, 0.005, 800)]
    wall = np.c_[rng.uniform(-5, 5, 1500), np.full(1500, 4.0), rng.uniform(0, 3, 1500)]  # more points than ground
    clutter = rng.uniform(-5, 5, (200, 3)) + [0, 0, 2.5]
    pts = np.concatenate([ground, wall, clutter]) @ R.T
    cams = np.stack([_pose(0, [x, 0, 1.6]) for x in np.linspace(-2, 2, 10)])
    cams[:, :3, :3] = np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0.0]])  # looking along +y, image up = +z
    cams = np.stack([np.block([[R, np.zeros((3, 1))], [0, 0, 0, 1]]) @ c for c in cams])
    return pts, cams, R @ np.array([0, 0, 1.0])


def test_ground_is_found_despite_a_larger_wall_and_gravity_aligned_to_z():
    rng = np.random.default_rng(0)
    pts, cams, normal = _ground_scene(rng)
    plane, inliers, tau = fit_ground(pts, cams)
    assert np.degrees(np.arccos(plane[:3] @ normal)) < 0.5
    assert inliers[:800].mean() > 0.95 and inliers[800:2300].mean() < 0.05
    A = gravity_alignment(plane, cams)
    aligned = A @ cams
    np.testing.assert_allclose(transform_plane(plane, A)[:3], [0, 0, 1], atol=1e-9)
    np.testing.assert_allclose(aligned[:, 2, 3], 1.6, atol=0.02)  # cameras 1.6 above z = 0
    # rotation and translation only: distances (the SfM scale) are kept
    d0 = np.linalg.norm(cams[0, :3, 3] - cams[-1, :3, 3])
    assert np.linalg.norm(aligned[0, :3, 3] - aligned[-1, :3, 3]) == pytest.approx(d0)


def test_height_field_follows_a_step_and_covers_the_camera_path():
    rng = np.random.default_rng(1)
    xy = rng.uniform(-4, 4, (6000, 2))
    z = np.where(xy[:, 0] > 1.0, 0.15, 0.0) + rng.normal(0, 0.003, len(xy))
    verts, faces = height_field(np.c_[xy, z], tau=0.03, camera_xy=np.array([[-3.0, 0], [3.0, 0]]))
    assert len(faces) > 100 and faces.max() < len(verts)
    low = verts[(verts[:, 0] < 0.5) & (np.abs(verts[:, 1]) < 3)]
    high = verts[(verts[:, 0] > 1.6) & (np.abs(verts[:, 1]) < 3)]
    assert np.abs(low[:, 2]).max() < 0.02 and np.abs(high[:, 2] - 0.15).max() < 0.02
    n = np.cross(verts[faces[:, 1]] - verts[faces[:, 0]], verts[faces[:, 2]] - verts[faces[:, 0]])
    assert (n[:, 2] > 0).all()  # faces point up


# -- COLMAP on rendered frames with known cameras --------------------------------------------

K_SYN = np.array([[300.0, 0, 240], [0, 300.0, 135], [0, 0, 1]])


def _rendered_run(root, truth, K):
    """Frames rendered from the default scene through cameras ``truth`` into ``root/frames_in``,
    and a run folder ``root/run`` with its frames stage done (every frame kept)."""
    scene = default_scene(0)
    frames = root / "frames_in"
    frames.mkdir()
    for i, M in enumerate(truth):
        cv2.imwrite(str(frames / f"{i:04d}.png"), render(scene, M, K, (480, 270)))
    cfg = RunConfig()
    cfg.video.fps = None
    ws = Workspace(root / "run")
    run_stages(ws, cfg, Inputs(video=frames), until="frames")
    return ws, cfg


@pytest.fixture(scope="module")
def synthetic_sfm(tmp_path_factory):
    root = tmp_path_factory.mktemp("synsfm")
    truth = walk_cameras(24, step=0.3)  # see walk_cameras on why 0.3 m per frame
    ws, cfg = _rendered_run(root, truth, K_SYN)
    cfg.sfm.mask_person = False
    cfg.sfm.threads = 1  # deterministic (COLMAP's multi-threaded mapper is not: see the test below)
    ws.mark_done("detect", "none", 0.0)  # no person in these frames: detection is not needed
    from egomocap.scene.stage import run_sfm

    info = run_sfm(ws, cfg.sfm)
    return ws, truth, info


@pytest.mark.slow
def test_sfm_recovers_known_cameras_and_the_ground(synthetic_sfm):
    ws, truth, info = synthetic_sfm
    cams = CameraTrack.load(ws.cameras_npz)
    assert cams.registered.all() and info["registration_rate"] == 1.0
    c_est, c_true = cams.world_from_cam[:, :3, 3], truth[:, :3, 3]
    s, R, t = similarity_through_cameras(cams.world_from_cam, truth)
    c_al = s * c_est @ R.T + t
    extent = np.linalg.norm(c_true - c_true.mean(0), axis=1).max()
    assert np.linalg.norm(c_al - c_true, axis=1).max() / extent < 0.02
    rot_err = [np.degrees(Rotation.from_matrix(R @ e[:3, :3] @ g[:3, :3].T).magnitude())
               for e, g in zip(cams.world_from_cam, truth)]
    assert max(rot_err) < 1.0
    # the aligned world's +Z is the true up, within 2 degrees
    assert np.degrees(np.arccos((R @ [0, 0, 1.0])[2])) < 2.0
    scene = SceneMesh.load(ws.scene_npz)
    np.testing.assert_allclose(scene.ground[:3], [0, 0, 1], atol=1e-9)
    # the ground's height field lies on the true ground: true z of its vertices near 0 (true units)
    v_true = s * scene.vertices @ R.T + t
    ground = np.unique(scene.faces[scene.face_kind == SceneMesh.GROUND])
    assert np.median(np.abs(v_true[ground, 2])) < 0.05
    # the dense mesh (sfm.dense cpu, the default) lies on the true surfaces: the ground, the
    # walls at y = +-4 m and the crates; most of its samples within 10 cm of one of them
    from egomocap.eval.scene_metrics import sample_mesh

    dense_faces = scene.faces[scene.face_kind == SceneMesh.DENSE]
    assert len(dense_faces) > 1000
    planes = default_scene(0)
    truth_pts = np.concatenate([sample_mesh(np.array([p.origin, p.origin + p.u, p.origin + p.u + p.v, p.origin + p.v]),
                                            np.array([[0, 1, 2], [0, 2, 3]]), 20000, seed=k)
                                for k, p in enumerate(planes)])
    from scipy.spatial import cKDTree

    d, _ = cKDTree(truth_pts).query(sample_mesh(v_true, dense_faces, 20000))
    assert (d < 0.10).mean() > 0.55  # measured 0.66 (480x270 frames; the rendered bench: 0.98, docs)
    assert (np.abs(np.abs(v_true[np.unique(dense_faces), 1]) - 4.0) < 0.1).sum() > 100  # a wall is there
    # camera heights above the estimated ground match the true eye heights (1.6 m, head bob)
    np.testing.assert_allclose(s * cams.world_from_cam[:, 2, 3], truth[:, 2, 3], atol=0.03)
    report = json.loads((ws.sfm_dir / "report.json").read_text())
    assert report["mean_reprojection_error_px"] < 1.5
    assert (ws.sfm_dir / "colmap.log").stat().st_size > 0 and (ws.sfm_dir / "scene.png").exists()


@pytest.mark.slow
def test_existing_colmap_model_gives_the_same_cameras(synthetic_sfm, tmp_path):
    ws, truth, _ = synthetic_sfm
    cfg = RunConfig()
    cfg.video.fps = None
    cfg.sfm.dense = "none"  # the cameras are the question here, not the dense mesh
    ws2 = Workspace(tmp_path / "run2")
    run_stages(ws2, cfg, Inputs(video=ws.root.parent / "frames_in"), until="frames")
    from egomocap.scene.stage import run_sfm

    run_sfm(ws2, cfg.sfm, colmap_model=ws.sfm_dir / "model")
    a, b = CameraTrack.load(ws.cameras_npz), CameraTrack.load(ws2.cameras_npz)
    np.testing.assert_allclose(a.world_from_cam, b.world_from_cam, atol=1e-6)
    with pytest.raises(InputError, match="no COLMAP model"):
        run_sfm(ws2, cfg.sfm, colmap_model=tmp_path)


@pytest.mark.slow
def test_too_few_registered_frames_stop_before_the_fit(synthetic_sfm, tmp_path):
    ws, _, _ = synthetic_sfm
    cfg = SfmConfig(min_registered=1.01)
    from egomocap.scene.stage import run_sfm

    with pytest.raises(EgomocapError, match="frames registered .* stopping before the fit"):
        run_sfm(ws, cfg, colmap_model=ws.sfm_dir / "model")


@pytest.mark.slow
def test_a_model_without_3d_points_stops_with_a_clear_error(synthetic_sfm, tmp_path):
    """A wearer who stands still can leave COLMAP with registered frames but no points."""
    import pycolmap

    ws, _, _ = synthetic_sfm
    rec = pycolmap.Reconstruction(str(ws.sfm_dir / "model"))
    for pid in list(rec.point3D_ids()):
        rec.delete_point3D(pid)
    assert rec.num_points3D() == 0 and rec.num_reg_images() > 0
    (tmp_path / "empty").mkdir()
    rec.write(str(tmp_path / "empty"))
    cfg = RunConfig()
    cfg.video.fps = None
    ws2 = Workspace(tmp_path / "run2")  # not the fixture's run folder, which other tests read
    run_stages(ws2, cfg, Inputs(video=ws.root.parent / "frames_in"), until="frames")
    from egomocap.scene.stage import run_sfm

    with pytest.raises(EgomocapError, match="kept no 3D points.*moved too little"):
        run_sfm(ws2, cfg.sfm, colmap_model=tmp_path / "empty")
    assert json.loads((ws2.sfm_dir / "report.json").read_text())["points3D"] == 0  # the report is kept


@pytest.mark.slow
def test_sacre_coeur_photos_all_register(tmp_path):
    folder = shared("sfm/sacre_coeur")
    from egomocap.scene.colmap_sfm import run_colmap

    names = sorted(p.name for p in folder.iterdir())
    out = run_colmap(folder, names, tmp_path, SfmConfig(matcher="exhaustive"), per_image_cameras=True)
    assert out.reconstruction.num_reg_images() == 10


@pytest.mark.slow
def test_sfm_on_the_same_frames_twice_gives_the_same_cameras(synthetic_sfm, tmp_path):
    """Seeded mapper and triangulation (COLMAP's own default draws a new seed every run): on one
    thread, bit-identical cameras. On all cores COLMAP's mapper is not deterministic: both runs
    register every frame, but their cameras need not agree (a clean-clone run beside the other
    test worker: centres up to 8.3 m apart after the best similarity, over a 9.2 m path; other
    runs within 1%), which is why the bench and the rendered-frames tests run it on one thread."""
    from egomocap.scene.colmap_sfm import run_colmap_isolated

    ws, _, _ = synthetic_sfm
    frames = ws.root.parent / "frames_in"
    names = sorted(p.name for p in frames.iterdir())[:12]
    from egomocap.scene.cameras import poses_from_model

    def cameras(threads, k):
        out = run_colmap_isolated(frames, names, tmp_path / f"t{threads}_{k}", SfmConfig(mask_person=False, threads=threads))
        p = poses_from_model(out.reconstruction, names, list(range(12)), (480, 270))
        assert p.registered.all()
        return p.world_from_cam

    one = [cameras(1, k) for k in range(2)]  # one thread: bit-identical
    np.testing.assert_array_equal(one[0], one[1])
    # all cores: every frame registered again (``cameras`` asserts it)
    assert np.isfinite(cameras(-1, 0)).all()


@pytest.mark.slow
def test_a_clip_whose_camera_only_turns_is_posed_by_rotations_with_the_partner_on_the_ground(tmp_path):
    """The whole sfm stage on a rendered turning head with a partner's keypoints: no COLMAP, every
    frame posed by rotation, the world gravity-aligned (+Z up) with the camera at its height."""
    import cv2

    from egomocap.scene.rotation import PIVOT_IN_CAMERA
    from egomocap.scene.stage import run_sfm
    from egomocap.body import joint_sets

    T = 12
    K = np.array([[300.0, 0, 240], [0, 300.0, 135], [0, 0, 1]])
    level = np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0.0]])
    truth = []
    for t in range(T):
        R = Rotation.from_euler("zx", [35 * np.sin(t / T * np.pi), 8 * np.sin(t / 2)], degrees=True).as_matrix() @ level
        M = np.eye(4)
        M[:3, :3], M[:3, 3] = R, np.array([0, 0, 1.6]) - R @ PIVOT_IN_CAMERA
        truth.append(M)
    ws, cfg = _rendered_run(tmp_path, truth, K)
    names = joint_sets.names("mediapipe33")
    xyc = np.zeros((T, 33, 3))
    for t, M in enumerate(truth):  # a 1.69 m partner 3 m ahead of the first view, standing still
        for name, z in (("nose", 0.93 * 1.69), ("left_ankle", 0.1), ("right_ankle", 0.1)):
            p = np.linalg.inv(M)[:3] @ np.array([0.0, 3.0, z, 1.0])
            uv = K @ p
            xyc[t, names.index(name)] = [uv[0] / uv[2], uv[1] / uv[2], 0.9]
    from egomocap.types import Keypoints2D

    Keypoints2D(xyc=xyc, joint_set="mediapipe33", frame_indices=np.arange(T), image_size=(480, 270)).save(ws.keypoints_npz)
    info = run_sfm(ws, cfg.sfm)
    assert info["mode"] == "rotation" and info["posed"] == T and info["ground_from"] == "partner"
    report = json.loads((ws.sfm_dir / "report.json").read_text())
    assert report["h_over_f"] >= 0.9 and "attempts" not in report  # COLMAP never ran
    assert (ws.sfm_dir / "rotation.log").exists()  # OpenCV's adjuster's native lines, off the terminal
    cams = CameraTrack.load(ws.cameras_npz)
    assert (cams.pose_source == "rotation").all()
    heights = cams.world_from_cam[:, 2, 3]
    assert abs(np.median(heights) - 1.67) < 0.1  # the eyes, 7 cm above the neck's pivot at 1.6 m
    # gravity: the world's +Z is the truth's up, so each camera's pitch comes back. (This scene
    # has no long vertical lines; the partner's stance gives up, held near the cameras' mean
    # up-vector, which is level here: a constant pitch is not observable from the partner alone.)
    pitch = np.degrees(np.arcsin(cams.world_from_cam[:, 2, 2]))
    np.testing.assert_allclose(pitch, np.degrees(np.arcsin(np.stack(truth)[:, 2, 2])), atol=2.0)
    # the stage again, in the same process (OpenCV's RANSAC has drawn from its global RNG since):
    # the same cameras to the bit
    cv2.randu(np.zeros((100, 1)), 0, 1)  # whatever an earlier caller drew
    run_sfm(ws, cfg.sfm)
    np.testing.assert_array_equal(CameraTrack.load(ws.cameras_npz).world_from_cam, cams.world_from_cam)


@pytest.mark.slow
def test_a_colmap_model_of_other_images_with_the_same_names_and_size_is_refused(synthetic_sfm, tmp_path):
    """The model of the rendered walk given to a run on other frames of the same size and names
    (the walk's frames mirrored): its observations do not look alike there."""
    import cv2

    ws, truth, _ = synthetic_sfm
    report = json.loads((ws.sfm_dir / "report.json").read_text())
    other = tmp_path / "other_frames"
    other.mkdir()
    for p in sorted((ws.root.parent / "frames_in").iterdir()):
        cv2.imwrite(str(other / p.name), cv2.flip(cv2.imread(str(p)), 1))
    cfg = RunConfig()
    cfg.video.fps = None
    cfg.sfm.dense = "none"  # the model check is the question here, not the dense mesh
    ws2 = Workspace(tmp_path / "run_other")
    run_stages(ws2, cfg, Inputs(video=other), until="frames")
    from egomocap.scene.stage import run_sfm

    with pytest.raises(InputError, match="do not look like the kept frames"):
        run_sfm(ws2, cfg.sfm, colmap_model=ws.sfm_dir / "model")
    # the model's own frames pass, with a high correlation recorded
    ws3 = Workspace(tmp_path / "run_same")
    run_stages(ws3, cfg, Inputs(video=ws.root.parent / "frames_in"), until="frames")
    run_sfm(ws3, cfg.sfm, colmap_model=ws.sfm_dir / "model")
    assert json.loads((ws3.sfm_dir / "report.json").read_text())["model_check_zncc"] > 0.6
    assert report["registered"] > 0


def test_keyframes_are_spaced_where_most_pairs_first_have_parallax():
    import pycolmap

    from egomocap.scene.colmap_sfm import HOMOGRAPHY_CONFIGS, stride_from_pairs

    T = pycolmap.TwoViewGeometryConfiguration
    assert HOMOGRAPHY_CONFIGS == (int(T.PLANAR), int(T.PANORAMIC), int(T.PLANAR_OR_PANORAMIC))

    H, F = 6, 3  # PLANAR_OR_PANORAMIC, UNCALIBRATED
    walk = [(1, F)] * 9 + [(1, H)]  # parallax between neighbours: no keyframes
    assert stride_from_pairs(walk + [(2, F)] * 5, 40) == 1
    forward = [(1, H)] * 20 + [(2, H)] * 8 + [(2, F)] * 2 + [(3, H)] * 4 + [(3, F)] * 6 + [(4, F)] * 9
    assert stride_from_pairs(forward, 40) == 3  # the first gap where most pairs have it
    assert stride_from_pairs(forward, 16) == 2  # 8 keyframes at most 2 apart: the gap with the most parallax
    assert stride_from_pairs([(1, H)] * 10 + [(2, H)] * 4, 40) == 1  # none anywhere: no keyframes


@pytest.mark.parametrize("first_matched", [True, False])
def test_later_attempts_start_from_an_earlier_attempts_features_and_matches(tmp_path, monkeypatch, first_matched):
    """Every attempt that fails: each later one starts from the latest completed database with the
    same masks whose pairs its own matching includes, and matches only what that one did not."""
    from egomocap.scene import colmap_sfm, stage

    seen = []

    def no_model(image_dir, names, work, cfg, mask_dir=None, log_path=None, attempt=None):
        seen.append(attempt)
        work.mkdir(parents=True, exist_ok=True)
        (work / "database.db").write_bytes(b"features and matches")
        if first_matched and not attempt.keyframes:  # got as far as mapping; keyframe matches are not marked
            (work / "matched").touch()
        raise EgomocapError(f"{work}: COLMAP could not reconstruct any model")

    monkeypatch.setattr(colmap_sfm, "run_colmap_isolated", no_model)
    ws = Workspace(tmp_path / "run")
    ws.sfm_dir.mkdir(parents=True)
    names = [f"{i:04d}.png" for i in range(20)]
    with pytest.raises(EgomocapError, match="all 5 attempts failed"):
        stage.reconstruct(ws, None, names, SfmConfig(mask_person=False))
    report = json.loads((ws.sfm_dir / "report.json").read_text())
    assert [r["name"] for r in report["attempts"]] == [  # no masks, but the product's own mapping first
        "as configured", "keyframes spaced for parallax, then the rest", "exhaustive, relaxed init",
        "plain COLMAP (sequential, no masks)", "plain COLMAP (exhaustive, no masks)"]
    db = lambda k: str(ws.sfm_dir / f"attempt{k}" / "database.db") if first_matched else None  # noqa: E731
    # plain COLMAP's attempts start afresh, as the raw tool would
    assert [a.database for a in seen] == [None, db(0), db(0), None, db(3)]
    assert [a.match_more for a in seen] == ([False, False, True, False, True] if first_matched else [False] * 5)


def test_the_attempts_are_plain_colmap_last_and_never_twice_the_same():
    from egomocap.scene.stage import attempts

    masked = attempts(SfmConfig(), 30)
    assert [(a.matcher, a.masks, a.relaxed, a.keyframes, a.auto_keyframes, a.plain) for a in masked] == [
        ("sequential", True, False, False, True, False), ("sequential", True, False, True, False, False),
        ("exhaustive", True, True, False, False, False), ("sequential", False, False, False, False, True),
        ("exhaustive", False, False, False, False, True)]
    assert masked[3].overlap == 10  # plain's own sequential matching (benchmarks/camera_real.py)
    assert len(attempts(SfmConfig(mask_person=False), 30)) == 5  # plain COLMAP's mapping differs from the product's
    assert [a.matcher for a in attempts(SfmConfig(), 200)][-1] == "sequential"  # too many frames for every pair
    assert len(attempts(SfmConfig(retry=False), 30)) == 1


def test_an_attempt_with_every_frame_but_an_implausible_focal_length_does_not_end_the_attempts(tmp_path, monkeypatch):
    """pexels, 30 frames: the first attempt registered 30 of 30 at a 104 px focal length (a 156
    deg field of view), the stage then called it degenerate, and no other attempt had run."""
    from types import SimpleNamespace

    from egomocap.scene import colmap_sfm, stage

    class Model:
        def __init__(self, focal, registered):
            self.cameras = {1: SimpleNamespace(mean_focal_length=lambda: focal, width=960, height=540)}
            self.images = {}  # no posed images: no camera path to judge (path_jump 0)
            self.registered = registered

        def num_reg_images(self):
            return self.registered

        def num_points3D(self):
            return 500

    focals = iter([(104.0, 20), (900.0, 20), (900.0, 20)])
    seen = []

    def colmap(image_dir, names, work, cfg, mask_dir=None, log_path=None, attempt=None):
        seen.append(attempt.name)
        f, n = next(focals)
        return colmap_sfm.SfmOutput(Model(f, n), 1, [n], {"mapping_s": 1.0})

    monkeypatch.setattr(colmap_sfm, "run_colmap_isolated", colmap)
    ws = Workspace(tmp_path / "run")
    ws.sfm_dir.mkdir(parents=True)
    rec, best, _, records = stage.reconstruct(ws, None, [f"{i:04d}.png" for i in range(20)], SfmConfig(mask_person=False))
    assert len(seen) == 2 and best["index"] == 1  # on past the degenerate one; the first plausible complete one kept
    assert [(r["focal_px"], r["focal_plausible"]) for r in records] == [(104.0, False), (900.0, True)]
    # a plausible model that registered fewer frames still ranks above a degenerate complete one
    assert stage._rank({**records[0], "registered": 20}) < stage._rank({**records[1], "registered": 5})


def test_the_keyframes_attempt_is_skipped_when_the_first_one_mapped_keyframes(tmp_path, monkeypatch):
    """The first attempt maps keyframes first where the pairs say neighbours lack parallax; the
    second attempt (keyframes whatever the pairs say) would repeat it, so it is not run."""
    from types import SimpleNamespace

    from egomocap.scene import colmap_sfm, stage

    model = SimpleNamespace(cameras={1: SimpleNamespace(mean_focal_length=lambda: 900.0, width=960, height=540)},
                            images={}, num_reg_images=lambda: 12, num_points3D=lambda: 500)
    seen = []

    def colmap(image_dir, names, work, cfg, mask_dir=None, log_path=None, attempt=None):
        seen.append(attempt.name)
        mapped_keyframes = {"keyframe_stride": 4.0} if attempt.auto_keyframes else {}
        return colmap_sfm.SfmOutput(model, 1, [12], {"mapping_s": 1.0, **mapped_keyframes})

    monkeypatch.setattr(colmap_sfm, "run_colmap_isolated", colmap)
    ws = Workspace(tmp_path / "run")
    ws.sfm_dir.mkdir(parents=True)
    _, _, _, records = stage.reconstruct(ws, None, [f"{i:04d}.png" for i in range(20)], SfmConfig(mask_person=False))
    assert "keyframes spaced for parallax, then the rest" not in seen and len(seen) == 4
    assert records[1] == {"index": 1, "name": "keyframes spaced for parallax, then the rest",
                          "skipped": "an earlier attempt mapped these keyframes first"}


def test_a_mapping_cut_by_its_time_budget_is_recorded_and_said(tmp_path, monkeypatch, caplog):
    """The mapper stopped by ``max_runtime_seconds`` keeps its partial model silently; the product
    records the cut in the attempt's record (and its outcome line) and warns with the setting that
    gives it more time. A mapping that ends by itself, or one without a budget, is no cut."""
    import time
    from types import SimpleNamespace

    import pycolmap

    from egomocap.scene import colmap_sfm, stage

    def mapper(seconds):
        def run(db, image_dir, out, options=None, **kw):
            time.sleep(seconds)
            return {}
        return run

    for seconds, budget, cut in ((1.0, 1, True), (0.05, 1, False), (1.0, -1, False)):
        monkeypatch.setattr(pycolmap, "incremental_mapping", mapper(seconds))
        timings = {}
        colmap_sfm.incremental_mapping(tmp_path, tmp_path, tmp_path, SimpleNamespace(max_runtime_seconds=budget), timings)
        assert ("mapping_budget_cut_s" in timings) == cut, (seconds, budget)

    model = SimpleNamespace(cameras={1: SimpleNamespace(mean_focal_length=lambda: 900.0, width=960, height=540)},
                            images={}, num_reg_images=lambda: 14, num_points3D=lambda: 500)

    def colmap(image_dir, names, work, cfg, mask_dir=None, log_path=None, attempt=None):
        cut = {"mapping_budget_cut_s": 180.0} if attempt.matcher == "exhaustive" else {}
        return colmap_sfm.SfmOutput(model, 1, [14], {"mapping_s": 1.0, **cut})

    monkeypatch.setattr(colmap_sfm, "run_colmap_isolated", colmap)
    ws = Workspace(tmp_path / "run")
    ws.sfm_dir.mkdir(parents=True)
    with caplog.at_level("WARNING"):
        _, _, _, records = stage.reconstruct(ws, None, [f"{i:04d}.png" for i in range(30)], SfmConfig(mask_person=False))
    cut = [r for r in records if "mapping_budget_cut_s" in r]
    assert [r["name"] for r in cut] == ["exhaustive, relaxed init", "plain COLMAP (exhaustive, no masks)"]
    outcomes = stage.attempt_outcomes(records)
    assert "exhaustive, relaxed init: 14 (mapping cut at 180 s)" in outcomes
    assert "as configured: 14" in outcomes
    said = [m for m in caplog.messages if "stopped at its time budget (180 s) with 14 of 30" in m]
    assert len(said) == 2 and "sfm.mapping_budget_s_per_frame" in said[0]


@pytest.mark.slow
def test_the_lens_adjustment_keeps_a_good_model_and_undoes_a_runaway(synthetic_sfm, monkeypatch):
    """The mapper holds the lens distortion; one adjustment frees it at the end. On the rendered
    walk (no distortion) it stays near 0 and the focal length near the truth; an adjustment that
    runs away (the rugby clip's took the focal length to 0.1 px) is undone."""
    import pycolmap

    from egomocap.scene import colmap_sfm

    ws, _, _ = synthetic_sfm
    rec = pycolmap.Reconstruction(ws.sfm_dir / "model")
    cam = next(iter(rec.cameras.values()))
    f0 = cam.mean_focal_length()
    kept = colmap_sfm.refine_lens(rec, SfmConfig(threads=1))
    k = next(iter(kept.cameras.values()))
    assert abs(k.params[-1]) < 0.05 and abs(k.mean_focal_length() / f0 - 1) < 0.05

    adjusted = []

    def run_away(r, opts):
        for c in r.cameras.values():
            c.params = np.array([0.1, *c.params[1:]])
        adjusted.append(next(iter(r.cameras.values())).mean_focal_length())

    monkeypatch.setattr(pycolmap, "bundle_adjustment", run_away)
    undone = colmap_sfm.refine_lens(pycolmap.Reconstruction(ws.sfm_dir / "model"), SfmConfig(threads=1))
    assert adjusted == [pytest.approx(0.1)]  # the adjustment did run away
    assert abs(next(iter(undone.cameras.values())).mean_focal_length() - f0) < 1e-6


def test_a_sound_model_of_one_segment_is_merged_and_a_scattered_or_unsound_one_is_not():
    from egomocap.scene.stage import MERGE_MIN_REGISTERED, mergeable

    cfg, size = SfmConfig(), (640, 360)
    T = 40
    report = {"frames": T, "points3D": 500, "K": [[420.0, 0, 320], [0, 420.0, 180], [0, 0, 1]], "parallax": 0.5}

    def reg(idx):
        r = np.zeros(T, bool)
        r[idx] = True
        report["registration_rate"], report["registered"] = r.mean(), int(r.sum())
        return r

    assert mergeable(report, reg(np.arange(5, 20)), cfg, size)  # 15 of 40 in one run
    assert not mergeable(report, reg(np.arange(0, 40, 3)), cfg, size)  # 14 of 40, scattered
    assert not mergeable(report, reg(np.arange(MERGE_MIN_REGISTERED - 1)), cfg, size)  # too few
    assert not mergeable(report, reg(np.arange(0, 30)), cfg, size)  # enough registered: nothing to merge
    r = reg(np.arange(5, 20))
    assert not mergeable({**report, "parallax": 0.001}, r, cfg, size)  # no parallax: no structure to keep
    assert not mergeable({**report, "K": [[60.0, 0, 320], [0, 60.0, 180], [0, 0, 1]]}, r, cfg, size)  # a 158-deg lens


def test_colmaps_geometric_verification_is_seeded():
    """COLMAP's own RANSAC seed (-1) lets each matching thread draw in whatever order the pairs
    reach it: two runs on the same features of the shared forward walk kept 1,239,865 and
    1,240,165 inlier matches; seeded, both runs' two-view geometries were identical."""
    from egomocap.scene.colmap_sfm import verification_options

    assert verification_options().ransac.random_seed == 0


@pytest.mark.slow
def test_colmaps_log_stays_off_the_terminal_through_a_bundle_adjustment(tmp_path, capfd):
    """pycolmap.bundle_adjustment turns glog's alsologtostderr back on; the sfm stage's log
    context keeps its lines (and every later one) in the file all the same."""
    import pycolmap

    from egomocap.config import SfmConfig
    from egomocap.scene.colmap_log import colmap_log_to
    from egomocap.scene.colmap_sfm import refine_lens

    opts = pycolmap.SyntheticDatasetOptions()
    opts.num_rigs, opts.num_frames_per_rig, opts.num_points3D = 1, 6, 200
    rec = pycolmap.synthesize_dataset(opts)  # six views of 200 points, exact
    log = tmp_path / "sfm" / "colmap.log"
    with colmap_log_to(log):
        refine_lens(rec, SfmConfig())
        pycolmap.logging.info("a line after the adjustment")
    out = capfd.readouterr()
    assert "bundle_adjustment" not in out.err and "a line after" not in out.err
    text = log.read_text()
    assert "Global bundle adjustment" in text and "a line after the adjustment" in text


def test_the_mapper_has_a_time_budget_twice_as_long_for_every_pair_and_none_as_colmap_ships():
    from egomocap.config import SfmConfig
    from egomocap.scene.colmap_sfm import MAPPING_MIN_S, Attempt, incremental_options

    cfg = SfmConfig()
    assert incremental_options(cfg, Attempt("as configured"), frames=100).max_runtime_seconds == 300
    assert incremental_options(cfg, Attempt("as configured"), frames=10).max_runtime_seconds == MAPPING_MIN_S
    assert incremental_options(cfg, Attempt("plain", plain=True), frames=100).max_runtime_seconds == 300
    assert incremental_options(cfg, Attempt("raw tool", plain=True, budget=False), frames=100).max_runtime_seconds == -1
    exhaustive = Attempt("exhaustive, relaxed init", matcher="exhaustive", relaxed=True)
    assert incremental_options(cfg, exhaustive, frames=30).max_runtime_seconds == 2 * MAPPING_MIN_S
    assert incremental_options(cfg, exhaustive, frames=40).max_runtime_seconds == 2 * 3 * 40
    cfg.mapping_budget_s_per_frame = 0
    assert incremental_options(cfg, Attempt("as configured"), frames=100).max_runtime_seconds == -1
    assert incremental_options(cfg, exhaustive, frames=100).max_runtime_seconds == -1


def test_the_mapper_starts_from_the_products_focal_guess_unless_a_prior_is_known(tmp_path):
    """COLMAP starts a camera without EXIF at 1.2 of the long side (45 deg); the product starts
    it at ``rotation.FOCAL_GUESS`` of it (the rendered walk mapped to 850 px of a true 420 from
    COLMAP's start). A camera with a prior focal length keeps it."""
    import pycolmap

    from egomocap.scene.colmap_sfm import start_focal_at_guess
    from egomocap.scene.rotation import FOCAL_GUESS

    db_path = tmp_path / "database.db"
    d = pycolmap.Database.open(db_path)
    video = pycolmap.Camera(model="SIMPLE_RADIAL", width=640, height=360, params=[768.0, 320, 180, 0])
    photo = pycolmap.Camera(model="SIMPLE_RADIAL", width=800, height=600, params=[650.0, 400, 300, 0])
    photo.has_prior_focal_length = True
    ids = [d.write_camera(video), d.write_camera(photo)]
    d.close()
    start_focal_at_guess(db_path)
    d = pycolmap.Database.open(db_path)
    cams = {c.camera_id: c for c in d.read_all_cameras()}
    d.close()
    assert cams[ids[0]].params.tolist() == [FOCAL_GUESS * 640, 320, 180, 0]
    assert not cams[ids[0]].has_prior_focal_length  # still refined by the mapper
    assert cams[ids[1]].params.tolist() == [650.0, 400, 300, 0]
