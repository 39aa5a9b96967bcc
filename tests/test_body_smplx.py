"""The SMPL-X adapter on a generated model file in SMPL-X's format; a real file when given."""

import dataclasses
import os

import numpy as np
import pytest
import torch

from egomocap.body import joint_sets
from egomocap.errors import InputError
from smplx_model import write_test_smplx


@pytest.fixture(scope="module")
def body(tmp_path_factory):
    from egomocap.body.smplx_body import SmplxBody

    path = write_test_smplx(tmp_path_factory.mktemp("smplx") / "SMPLX_NEUTRAL.npz")
    return SmplxBody(path.parent)  # a folder holding SMPLX_NEUTRAL.npz


def test_keypoints_come_from_smplx_joints(body):
    p = body.zero_params(2)
    p.body_pose[0, 15] = torch.tensor([0, 0, 0.8])  # bend the left elbow of the first body
    p.transl[1] = torch.tensor([0.1, 0.2, 3.0])
    out = body(p, "body25+hands", full_mesh=True)
    names = joint_sets.names("body25+hands")
    assert out.keypoints.shape == (2, len(names), 3) and out.vertices.shape == (2, 10475, 3)
    J = dict(zip(body.joint_names, out.joints.unbind(1)))
    torch.testing.assert_close(out.keypoints[:, names.index("LShoulder")], J["left_shoulder"])
    torch.testing.assert_close(out.keypoints[:, names.index("Neck")], (J["left_shoulder"] + J["right_shoulder"]) / 2)
    torch.testing.assert_close(out.keypoints[:, names.index("left_hand_f2_1")], J["left_index1"])
    assert not torch.allclose(out.keypoints[0, names.index("LWrist")], out.keypoints[1, names.index("LWrist")] - p.transl[1])
    # translation moves everything rigidly
    torch.testing.assert_close(out.vertices[1] - out.vertices[1].mean(0),
                               body(body.zero_params(1), "coco17", full_mesh=True).vertices[0]
                               - body(body.zero_params(1), "coco17", full_mesh=True).vertices[0].mean(0))


def test_contact_soles_are_the_lowest_vertices(body):
    from egomocap.body.contact import vertex_normals

    v = body.rest_vertices.numpy()
    ids = body.contact_vertex_ids.numpy()
    assert len(ids) >= 100
    y = v[ids, 1]
    soles = ids[y < v[:, 1].min() + 0.02]
    assert len(soles) >= 20  # a region of soles within 2 cm of the ground (lowest point)
    n = vertex_normals(v, body.faces.numpy())
    assert (n[soles, 1] < -0.7).all()


def test_gradients_reach_pose_shape_and_translation(body):
    p = body.zero_params(1)
    for k in ("global_orient", "transl", "body_pose", "shape"):
        getattr(p, k).requires_grad_(True)
    body(p, "mediapipe33").keypoints.square().sum().backward()
    for k in ("global_orient", "transl", "body_pose", "shape"):
        g = getattr(p, k).grad
        assert g is not None and torch.isfinite(g).all() and g.abs().sum() > 0, k


def test_fit_recovers_a_pose_from_its_own_keypoints(body):
    from egomocap.config import FitConfig
    from egomocap.fitting.optimise import Fitter
    from egomocap.types import CameraTrack, Keypoints2D

    T = 3
    p = body.zero_params(T)
    p.global_orient[:] = torch.tensor([np.pi, 0, 0])  # SMPL-X +Y up -> camera -y (up), facing us
    p.transl[:] = torch.tensor([0.0, 0.3, 4.0])
    p.body_pose[:, 15] = torch.tensor([0, 0, 0.6])
    K = np.array([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]])
    kp = body(p, "body25").keypoints.detach().numpy()
    uv = kp @ K.T
    xyc = np.concatenate([uv[..., :2] / uv[..., 2:], np.ones(kp.shape[:2] + (1,))], -1)
    kps = Keypoints2D(xyc=xyc, joint_set="body25", frame_indices=np.arange(T), image_size=(640, 480))
    w2c = np.tile(np.diag([1.0, -1.0, -1.0, 1.0]), (T, 1, 1))  # world +Z up = camera -y
    cams = CameraTrack(world_from_cam=w2c, K=K, registered=np.ones(T, bool), frame_indices=np.arange(T),
                       image_size=(640, 480))
    cfg = FitConfig(body="smplx", method="em")
    cfg.stages[0].iterations = 150
    r = Fitter(body, kps, cams, None, cfg).run()
    proj = r.keypoints_cam @ K.T
    err = np.linalg.norm(proj[..., :2] / proj[..., 2:] - xyc[..., :2], axis=-1)
    assert np.median(err) < 3.0, np.median(err)


def test_missing_or_broken_model_file_is_named(tmp_path, monkeypatch):
    from egomocap.body.smplx_body import SmplxBody

    monkeypatch.delenv("EGOMOCAP_SMPLX_PATH", raising=False)
    with pytest.raises(InputError, match="--body-model-path"):
        SmplxBody(None)
    with pytest.raises(InputError, match="no SMPLX_NEUTRAL.npz"):
        SmplxBody(tmp_path)
    bad = tmp_path / "SMPLX_NEUTRAL.npz"
    np.savez(bad, v_template=np.zeros((3, 3)))
    with pytest.raises(InputError, match="not a readable SMPL-X model file"):
        SmplxBody(bad)


@pytest.mark.skipif(not os.environ.get("EGOMOCAP_SMPLX_PATH"), reason="set EGOMOCAP_SMPLX_PATH to test a real SMPL-X file")
def test_real_smplx_file():
    from egomocap.body.smplx_body import SmplxBody

    body = SmplxBody(None)
    out = body(body.zero_params(1), "body25", full_mesh=True)
    assert out.vertices.shape[1] == 10475
    v = body.rest_vertices.numpy()
    soles = body.contact_vertex_ids.numpy()
    assert (v[soles, 1] < v[:, 1].min() + 0.02).sum() >= 20


def test_amass_export_reproduces_the_world_vertices(body, monkeypatch):
    from scipy.spatial.transform import Rotation

    from egomocap.export.run_export import amass_params
    from egomocap.body.base import BodyParams
    from egomocap.types import BodySequence

    monkeypatch.setenv("EGOMOCAP_SMPLX_PATH", str(body.model_path_used))
    T = 2
    p = body.zero_params(T)
    p.global_orient[:] = torch.tensor([np.pi, 0.2, 0])
    p.transl[:] = torch.tensor([[0.1, 0.3, 4.0], [0.2, 0.3, 4.2]])
    p.body_pose[:, 3] = torch.tensor([0.5, 0, 0])
    p.shape[:] = torch.linspace(-1, 1, 10)
    p.face = torch.zeros(T, body.num_face_params)
    p.face[:, 0], p.face[:, 3:5] = 0.25, torch.tensor([1.0, -0.5])  # the jaw open, an expression
    w2c = np.tile(np.eye(4), (T, 1, 1))
    w2c[:, :3, :3] = Rotation.from_euler("x", -90, degrees=True).as_matrix()
    w2c[:, :3, 3] = [1.0, 2.0, 1.6]
    z = np.zeros((T, 3, 3))
    seq = BodySequence(model="smplx", params={k: getattr(p, k).numpy() for k in ("global_orient", "transl", "body_pose", "shape", "face")},
                       joints_world=z, joints_cam=z, keypoints_world=z, joint_set="coco17", scale=1.0,
                       frame_indices=np.arange(T), world_from_cam=w2c)
    a = amass_params(seq, w2c, 30.0)
    assert a["poses"].shape == (T, 165) and a["trans"].shape == (T, 3) and float(a["mocap_framerate"]) == 30.0
    np.testing.assert_allclose(a["poses"][:, 66:69], p.face[:, :3].numpy())  # SMPL-X's jaw slot
    np.testing.assert_allclose(a["expression"], p.face[:, 3:].numpy())
    with torch.no_grad():
        cam = body(p, "coco17", full_mesh=True).vertices.double().numpy()
        world = np.einsum("tij,tvj->tvi", w2c[:, :3, :3], cam) + w2c[:, None, :3, 3]
        q = BodyParams(torch.as_tensor(a["root_orient"], dtype=torch.float32), torch.as_tensor(a["trans"], dtype=torch.float32),
                       torch.as_tensor(a["pose_body"].reshape(T, 21, 3), dtype=torch.float32),
                       torch.as_tensor(a["betas"][None], dtype=torch.float32),
                       face=torch.as_tensor(np.c_[a["pose_jaw"], a["expression"]], dtype=torch.float32))
        again = body(q, "coco17", full_mesh=True).vertices.double().numpy()
    np.testing.assert_allclose(again, world, atol=1e-4)


def test_the_scale_fusion_can_resize_an_smplx_body(body):
    """The fit rescales the body to the fused S through its stature (fitting.scale_prior)."""
    from egomocap.fitting import scale_prior

    z0 = torch.zeros(1, body.shape_dim)
    H0 = float(body.stature(z0)[0])
    z = scale_prior.shape_with_stature(body, z0, 1.04 * H0)
    assert float(body.stature(z)[0]) == pytest.approx(1.04 * H0, rel=2e-3)


def test_hand_pose_bends_smplx_fingers_and_has_a_prior(body):
    from egomocap.body.anny_hands import anatomical_to_rotvec

    p = body.zero_params(1)
    flat = body(p, "body25+hands").keypoints[0]
    local = torch.zeros(1, body.num_hand_joints, 3)
    local[..., 0] = 1.0
    p.hand_pose = anatomical_to_rotvec(body.hand_limits, local)
    bent = body(p, "body25+hands").keypoints[0]
    names = joint_sets.names("body25+hands")
    tip, wrist = names.index("right_hand_f3_tip"), names.index("RWrist")
    assert (bent[tip] - flat[tip]).norm() > 0.02
    torch.testing.assert_close(bent[wrist], flat[wrist])
    with pytest.raises(InputError, match="hand_pose"):
        p.hand_pose = torch.zeros(1, 3, 3)
        body(p, "coco17")


def test_smplx_jaw_and_expression_move_its_face_landmarks_and_are_fitted_back(body):
    """The face's parameters (jaw rotation, expression) move SMPL-X's own 51 landmarks, and the
    face's 2D shape term recovers a mouth opening and an expression from a camera's view of them."""
    from egomocap.fitting.terms import FaceShape, FitState
    from egomocap.projection import project

    assert body.face_param_names[:3] == ["jaw_x", "jaw_y", "jaw_z"] and body.num_face_params == 13
    p = body.zero_params(1)
    p.transl[0] = torch.tensor([0.0, -1.6, 1.0])  # the face 1 m in front of a camera looking along +Z
    rest = body(p, "coco17", face=True).face[0]
    assert rest.shape == (51, 3)
    true = torch.zeros(1, 13)
    true[0, 0], true[0, 3], true[0, 4] = 0.3, 1.5, -1.0  # mouth open, two expressions
    p.face = true
    posed = body(p, "coco17", face=True).face[0]
    moved = (posed - rest).norm(dim=-1)
    assert moved[31:].min() > 0.005  # every mouth point moved, by the jaw
    assert moved[:31].max() > 0.003  # the expression moves the upper face too
    with pytest.raises(InputError, match="face"):
        body(type(p)(p.global_orient, p.transl, p.body_pose, p.shape, None, torch.zeros(1, 4)), "coco17")
    K = torch.tensor([[800.0, 0, 320], [0, 800, 240], [0, 0, 1]])
    obs = torch.cat([project(posed[None], K), torch.ones(1, 51, 1)], -1)
    term = FaceShape(obs, K, sigma=0.3)
    face = torch.zeros(1, 13, requires_grad=True)
    opt = torch.optim.Adam([face], lr=0.02)
    for _ in range(300):
        p.face = face
        e, _ = term(FitState(None, None, None, p.shape, p.body_pose, torch.tensor(1.0),
                             face_cam=body(p, "coco17", face=True).face, face=face))
        opt.zero_grad()
        (e + 1e-4 * body.face_prior(face).sum()).backward()
        opt.step()
    assert float(e.detach()) < 1e-3
    assert abs(float(face[0, 0]) - 0.3) < 0.05  # the jaw's opening
    assert float(face[0, 3]) > 0.8 and float(face[0, 4]) < -0.5  # the expression's signs and size


def test_smplx_face_forward_is_its_plus_z(body):
    """The face's forward direction comes out along SMPL-X's +Z (its faces look along +Z), not
    along another axis or backwards: within 25 deg, as the test model's mouth sits on its jaw's
    small sphere, 2.5 cm behind the face (the direction tilts down by ~17 deg)."""
    from egomocap.body.face_landmarks import face_forward

    f = face_forward(body(body.zero_params(1), "coco17", face=True).face[0].numpy())
    assert f @ np.array([0.0, 0.0, 1.0]) > np.cos(np.radians(25))


def test_the_fit_sets_smplx_jaw_and_expression_from_face_landmarks(body):
    """The whole fitter on SMPL-X with face landmarks (its own, in MediaPipe's 468 layout as the
    detector writes them): the face's stage lays the fitted landmarks on them (with the jaw
    opening; this test model's random expression directions can mimic part of it, so how far
    the jaw alone opens is the direct test's above), the fit's parameters carry ``face``
    [T, 13], and the body's orientation is the body stage's."""
    from egomocap.body.face_landmarks import to_mediapipe
    from egomocap.config import FitConfig
    from egomocap.fitting.optimise import Fitter
    from egomocap.types import CameraTrack, Keypoints2D

    T = 3
    p = body.zero_params(T)
    p.global_orient[:] = torch.tensor([np.pi, 0, 0])  # facing the camera, 2.5 m away, all in view
    p.transl[:] = torch.tensor([0.0, 0.2, 2.5])
    p.face = torch.zeros(T, body.num_face_params)
    p.face[:, 0] = 0.35  # the mouth open
    K = np.array([[900.0, 0, 480], [0, 900.0, 640], [0, 0, 1]])
    out = body(p, "body25", face=True)

    def pixels(x):
        uv = x.detach().numpy() @ K.T
        return np.concatenate([uv[..., :2] / uv[..., 2:], np.ones(x.shape[:2] + (1,))], -1)

    kps = Keypoints2D(xyc=pixels(out.keypoints), joint_set="body25", frame_indices=np.arange(T), image_size=(960, 1280),
                      face=to_mediapipe(pixels(out.face)))
    w2c = np.tile(np.diag([1.0, -1.0, -1.0, 1.0]), (T, 1, 1))
    cams = CameraTrack(world_from_cam=w2c, K=K, registered=np.ones(T, bool), frame_indices=np.arange(T),
                       image_size=(960, 1280))
    cfg = FitConfig(body="smplx", method="em", face_iterations=150)
    cfg.stages[0].iterations = 150
    f = Fitter(body, kps, cams, None, cfg)
    r = f.run()
    assert r.params["face"].shape == (T, body.num_face_params)
    face = f.history["face"]
    assert face[-1]["face"] < 0.05 * face[0]["face"]
    assert (r.params["face"][:, 0] > 0.03).all(), r.params["face"][:, 0]  # the jaw opened
    off = Fitter(body, kps, cams, None, FitConfig(body="smplx", method="em", face=False,
                                                    stages=[dataclasses.replace(cfg.stages[0])])).run()
    assert "face" not in off.params
    np.testing.assert_allclose(r.params["global_orient"], off.params["global_orient"], atol=1e-6)
