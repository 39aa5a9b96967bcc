"""A long clip's SfM in overlapping chunks: the ranges, the merge of the chunks' models, and a
rendered walk mapped in three chunks."""

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from egomocap.config import RunConfig, validate
from egomocap.errors import InputError
from egomocap.scene.chunks import ChunkMerger, chunk_ranges, subset
from egomocap.synth.textured_scene import walk_cameras


@pytest.mark.parametrize("T", [10, 60, 61, 75, 100, 101, 1000])
def test_chunks_cover_the_clip_share_the_overlap_and_none_is_short(T):
    size, overlap = 40, 10
    ranges = chunk_ranges(T, size, overlap)
    assert ranges[0][0] == 0 and ranges[-1][1] == T
    if T <= 60:
        assert ranges == [(0, T)]
    else:
        assert len(ranges) > 1
    for (a0, b0), (a1, b1) in zip(ranges, ranges[1:]):
        assert b0 - a1 == overlap  # consecutive chunks share exactly the overlap
    assert len(ranges) == 1 or all(b - a >= size // 2 for a, b in ranges)
    assert all(b - a <= size + size // 2 for a, b in ranges)


def test_chunks_off_and_a_bad_overlap_is_one_line():
    assert chunk_ranges(5000, 0, 30) == [(0, 5000)]
    cfg = RunConfig()
    cfg.sfm.chunk_frames, cfg.sfm.chunk_overlap = 100, 50
    with pytest.raises(InputError, match="sfm.chunk_overlap = 50: must be under half of sfm.chunk_frames"):
        validate(cfg)


def _model(world_from_cam, points, image_ids, f=300.0, size=(480, 270), tracks=True):
    """A COLMAP model of cameras ``world_from_cam[i]`` (image id i + 1) for ``image_ids``, each
    image's keypoints the projections of every point (the same index in every image, as one
    database's keypoints would be), and the points seen by two of them."""
    import pycolmap

    rec = pycolmap.Reconstruction()
    cam = pycolmap.Camera(model="SIMPLE_PINHOLE", width=size[0], height=size[1],
                          params=[f, size[0] / 2, size[1] / 2], camera_id=1)
    rec.add_camera_with_trivial_rig(cam)
    seen = {}
    for i in image_ids:
        cam_from_world = np.linalg.inv(world_from_cam[i])[:3]
        pc = points @ cam_from_world[:, :3].T + cam_from_world[:, 3]
        xy = f * pc[:, :2] / pc[:, 2:] + np.array(size) / 2
        rec.add_image_with_trivial_frame(pycolmap.Image(name=f"{i:04d}.png", keypoints=xy, camera_id=1,
                                                        image_id=i + 1), pycolmap.Rigid3d(cam_from_world))
        ok = (pc[:, 2] > 0.1) & (xy >= 0).all(1) & (xy < size).all(1)
        for j in np.flatnonzero(ok):
            seen.setdefault(j, []).append(i + 1)
    for j, ims in seen.items():
        if len(ims) >= 2:
            rec.add_point3D(points[j], pycolmap.Track([pycolmap.TrackElement(i, j) for i in ims]))
    return rec


def _centres(rec):
    return {i: np.asarray(rec.image(i).projection_center()) for i in rec.reg_image_ids()}


@pytest.fixture(scope="module")
def scene():
    rng = np.random.default_rng(3)
    cams = walk_cameras(14, step=0.3)
    pts = np.c_[rng.uniform(-3, 9, 1500), rng.choice([-4.0, 4.0], 1500) + rng.normal(0, 0.2, 1500),
                rng.uniform(0, 3, 1500)]
    return cams, pts


def test_a_chunk_in_another_similarity_is_aligned_and_merged_through_shared_keypoints(scene):
    import pycolmap

    cams, pts = scene
    first = _model(cams, pts, range(0, 8))
    second = _model(cams, pts, range(5, 14))
    R = Rotation.from_euler("xyz", [20, -35, 70], degrees=True).as_matrix()
    moved = pycolmap.Sim3d(2.5, pycolmap.Rotation3d(R), np.array([1.0, -4.0, 7.0]))
    second.transform(moved)  # as if mapped on its own: its own scale, rotation and origin
    merger = ChunkMerger()
    merger.add(first, seeded=False)
    how = merger.add(second, seeded=False)
    assert how.startswith("aligned (scale 0.400)"), how
    (merged,) = merger.models()
    assert sorted(merged.reg_image_ids()) == list(range(1, 15))
    truth = {i + 1: cams[i, :3, 3] for i in range(14)}
    for i, c in _centres(merged).items():
        np.testing.assert_allclose(c, truth[i], atol=1e-6)
    # one point per physical point: the second chunk's points in the shared frames extended the
    # first's tracks instead of being added again
    keypoints = [{el.point2D_idx for el in p.track.elements} for p in merged.points3D.values()]
    assert all(len(k) == 1 for k in keypoints)  # each point's observations are one physical point
    physical = [k.pop() for k in keypoints]
    both = {el.point2D_idx for r in (first, second) for p in r.points3D.values() for el in p.track.elements}
    assert set(physical) == both

    def in_shared(r):
        return {el.point2D_idx for p in r.points3D.values() for el in p.track.elements if el.image_id in (6, 7, 8)}

    linked = in_shared(first) & in_shared(second)  # seen through a shared frame's keypoint in both chunks
    assert len(linked) > 100 and all(physical.count(j) == 1 for j in linked)  # held once, not twice
    assert merged.compute_mean_track_length() > first.compute_mean_track_length()
    merged.update_point_3d_errors()
    assert merged.compute_mean_reprojection_error() < 1e-6


def test_a_chunk_with_too_few_shared_frames_starts_another_model(scene):
    cams, pts = scene
    merger = ChunkMerger()
    merger.add(_model(cams, pts, range(0, 7)), seeded=False)
    assert "another model" in merger.add(_model(cams, pts, range(5, 14)), seeded=False)  # 2 shared
    assert [m.num_reg_images() for m in merger.models()] == [9, 7]


def test_the_seed_is_the_shared_frames_with_their_tracks_cut(scene):
    cams, pts = scene
    merger = ChunkMerger()
    merger.add(_model(cams, pts, range(0, 8)), seeded=False)
    assert merger.seed([7, 8, 9, 10]) is None  # the model so far has two of them (ids 7, 8)
    seed = merger.seed([6, 7, 8, 9, 10])
    assert sorted(seed.reg_image_ids()) == [6, 7, 8]
    assert seed.num_points3D() == _model(cams, pts, range(5, 8)).num_points3D()
    assert all({el.image_id for el in p.track.elements} <= {6, 7, 8} for p in seed.points3D.values())
    assert merger.seed([1, 2, 3]) is not None and subset(merger.current, []).num_reg_images() == 0


@pytest.mark.slow
def test_a_rendered_walk_mapped_in_three_chunks_is_one_model_near_the_truth(tmp_path):
    from conftest import shared  # noqa: F401  (the tests folder on the path)
    from egomocap.eval.metrics import similarity_through_cameras
    from egomocap.scene.stage import run_sfm
    from egomocap.types import CameraTrack
    from test_scene import K_SYN, _rendered_run

    truth = walk_cameras(36, step=0.3)
    ws, cfg = _rendered_run(tmp_path, truth, K_SYN)
    cfg.sfm.mask_person, cfg.sfm.threads, cfg.sfm.dense = False, 1, "none"
    cfg.sfm.chunk_frames, cfg.sfm.chunk_overlap = 16, 4
    ws.mark_done("detect", "none", 0.0)
    run_sfm(ws, cfg.sfm)
    first = json.loads((ws.sfm_dir / "report.json").read_text())["attempts"][0]
    assert first["chunks"] == 3 and first["models"] == 1 and first["registered"] == 36
    cams = CameraTrack.load(ws.cameras_npz)
    assert (cams.pose_source == "sfm").all()
    s, R, t = similarity_through_cameras(cams.world_from_cam, truth)
    c = s * cams.world_from_cam[:, :3, 3] @ R.T + t
    path = np.linalg.norm(np.diff(truth[:, :3, 3], axis=0), axis=1).sum()
    assert np.linalg.norm(c - truth[:, :3, 3], axis=1).max() < 0.01 * path
    rot = [Rotation.from_matrix(R @ e[:3, :3] @ g[:3, :3].T).magnitude() for e, g in zip(cams.world_from_cam, truth)]
    assert np.degrees(max(rot)) < 1.5


def test_a_chunk_mapped_from_the_seed_is_added_without_a_similarity(scene):
    cams, pts = scene
    merger = ChunkMerger()
    merger.add(_model(cams, pts, range(0, 8)), seeded=False)
    assert merger.seed(list(range(6, 15))) is not None
    how = merger.add(_model(cams, pts, range(5, 14)), seeded=True)  # as COLMAP returns it: in the seed's world
    assert how.startswith("continued from the shared frames: 6 frames"), how
    (merged,) = merger.models()
    for i, c in _centres(merged).items():
        np.testing.assert_allclose(c, cams[i - 1, :3, 3], atol=1e-9)
