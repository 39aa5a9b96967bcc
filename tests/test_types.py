import numpy as np
import pytest

from egomocap.errors import InputError
from egomocap.types import BodySequence, CameraTrack, Frames, Keypoints2D, SceneMesh

rng = np.random.default_rng(0)


def _roundtrip(obj, tmp_path):
    p = tmp_path / "x.npz"
    obj.save(p)
    return type(obj).load(p)


def test_keypoints_roundtrip(tmp_path):
    k = Keypoints2D(xyc=rng.random((5, 33, 3)), joint_set="mediapipe33", frame_indices=[0, 3, 6, 9, 12],
                    image_size=(640, 480), partial=[True, False, False, True, False], pose3d=rng.random((5, 33, 4)))
    k2 = _roundtrip(k, tmp_path)
    np.testing.assert_array_equal(k.xyc, k2.xyc)
    np.testing.assert_array_equal(k.pose3d, k2.pose3d)
    assert Keypoints2D(xyc=k.xyc, joint_set="mediapipe33", frame_indices=k.frame_indices, image_size=(640, 480)).pose3d is None
    assert k2.joint_set == "mediapipe33" and isinstance(k2.joint_set, str)
    np.testing.assert_array_equal(k2.partial, k.partial)
    np.testing.assert_array_equal(k2.image_size, [640, 480])


def test_cameras_roundtrip(tmp_path):
    T = 4
    w = np.tile(np.eye(4), (T, 1, 1))
    w[:, :3, 3] = rng.random((T, 3))
    c = CameraTrack(world_from_cam=w, K=np.diag([500.0, 500.0, 1.0]), registered=[1, 1, 0, 1],
                    frame_indices=range(T), image_size=(640, 480), dist=[0.1])
    c2 = _roundtrip(c, tmp_path)
    np.testing.assert_array_equal(c2.world_from_cam, w)
    assert c2.registered.tolist() == [True, True, False, True]
    np.testing.assert_array_equal(c2.dist, [0.1])


def test_scene_frames_bodies_roundtrip(tmp_path):
    s = SceneMesh(vertices=rng.random((10, 3)), faces=rng.integers(0, 10, (7, 3)), ground=[0, 0, 1, 0.2])
    s2 = _roundtrip(s, tmp_path)
    np.testing.assert_array_equal(s2.faces, s.faces)
    np.testing.assert_array_equal(s2.ground, s.ground)
    f = Frames(frame_indices=[0, 2], times=[0, 0.1], paths=["a.jpg", "b.jpg"], image_size=(4, 3),
               fps=10.0, source_fps=20.0, scale=0.5, source="v.mp4")
    f2 = _roundtrip(f, tmp_path)
    assert f2.paths.tolist() == ["a.jpg", "b.jpg"] and f2.fps == 10.0 and f2.source == "v.mp4"
    b = BodySequence(model="anny", params={"pose": rng.random((2, 5, 3)), "shape": rng.random((2, 6))},
                     joints_world=rng.random((2, 4, 3)), joints_cam=rng.random((2, 4, 3)),
                     keypoints_world=rng.random((2, 3, 3)), joint_set="coco17", scale=2.5, frame_indices=[0, 1])
    b2 = _roundtrip(b, tmp_path)
    assert set(b2.params) == {"pose", "shape"} and b2.scale == 2.5
    np.testing.assert_array_equal(b2.params["pose"], b.params["pose"])


def test_wrong_kind_and_corrupt_file(tmp_path):
    p = tmp_path / "k.npz"
    Keypoints2D(xyc=np.zeros((1, 2, 3)), joint_set="coco17", frame_indices=[0], image_size=(2, 2)).save(p)
    with pytest.raises(InputError, match="expected 'cameras'"):
        CameraTrack.load(p)
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"garbage")
    with pytest.raises(InputError, match="bad.npz: not a readable npz"):
        Keypoints2D.load(bad)


def test_shape_checks():
    with pytest.raises(ValueError, match=r"xyc must be \[T, J, 3\]"):
        Keypoints2D(xyc=np.zeros((2, 3)), joint_set="x", frame_indices=[0, 1], image_size=(1, 1))
    with pytest.raises(ValueError, match=r"pose3d must be \[2, 33, 4\]"):
        Keypoints2D(xyc=np.zeros((2, 33, 3)), joint_set="mediapipe33", frame_indices=[0, 1], image_size=(1, 1),
                    pose3d=np.zeros((2, 33, 3)))
    with pytest.raises(ValueError, match="world_from_cam"):
        CameraTrack(world_from_cam=np.zeros((2, 3, 4)), K=np.eye(3), registered=[1, 1],
                    frame_indices=[0, 1], image_size=(1, 1))


def test_the_metric_world_divides_sfm_units_by_s_once():
    T = 2
    w = np.tile(np.eye(4), (T, 1, 1))
    w[:, :3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]  # a quarter turn about z
    w[:, :3, 3] = [[4.0, 0, 2], [6.0, 0, 2]]
    b = BodySequence(model="anny", params={}, joints_world=np.zeros((T, 1, 3)), joints_cam=np.zeros((T, 1, 3)),
                     keypoints_world=np.zeros((T, 1, 3)), joint_set="coco17", scale=2.0, frame_indices=np.arange(T),
                     world_from_cam=w)
    m = b.metric_world_from_cam()
    np.testing.assert_allclose(m[:, :3, 3], [[2, 0, 1], [3, 0, 1]])
    np.testing.assert_allclose(m[:, :3, :3], w[:, :3, :3])
    assert b.world_from_cam[0, 0, 3] == 4.0  # the stored cameras are not changed
    np.testing.assert_allclose(b.to_metric(np.array([[2.0, 4, 6]])), [[1, 2, 3]])
    p = b.cam_to_metric_world(np.array([[[1.0, 0, 0]], [[0, 0, 1.0]]]))
    np.testing.assert_allclose(p, [[[2, 1, 1]], [[3, 0, 2]]])
