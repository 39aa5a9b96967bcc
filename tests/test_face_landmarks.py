"""The 51 face points: MediaPipe's face mesh to them and back, on anny's surface (where the
renders put them), the face's forward direction, and the face's 2D shape term."""

import numpy as np
import pytest
import torch

from egomocap.body import face_landmarks as fl


def test_mediapipe_pairs_average_and_take_the_lower_confidence():
    rng = np.random.default_rng(0)
    face = np.concatenate([rng.uniform(0, 500, (2, 468, 2)), rng.uniform(0.5, 1, (2, 468, 1))], -1)
    out = fl.from_mediapipe(face)
    assert out.shape == (2, 51, 3)
    k = fl.FITTED.index(27)  # the nose bridge's top: face-mesh points 168 and 6
    np.testing.assert_allclose(out[:, k, :2], (face[:, 168, :2] + face[:, 6, :2]) / 2)
    np.testing.assert_allclose(out[:, k, 2], np.minimum(face[:, 168, 2], face[:, 6, 2]))
    face[0, 6, 2] = 0.0  # one of the pair unseen: the point is unseen
    assert (fl.from_mediapipe(face)[0, k] == 0).all()
    # the synthetic detections' layout goes back to the same points
    np.testing.assert_allclose(fl.from_mediapipe(fl.to_mediapipe(out)), out)
    np.testing.assert_allclose(fl.fitted_points(fl.to_mediapipe(out)), out)
    assert fl.fitted_points(None) is None
    from egomocap.errors import InputError

    with pytest.raises(InputError, match="468"):
        fl.fitted_points(np.zeros((1, 60, 3)))


def test_face_forward_turns_with_the_face():
    pts = np.zeros((51, 3))
    pts[fl.EYES[:6], 0], pts[fl.EYES[6:], 0] = -0.03, 0.03  # right eye at -x, left at +x
    pts[:31, 1] += 0.05  # brows, nose, eyes above the mouth (+y up)
    f = fl.face_forward(pts)
    np.testing.assert_allclose(f, [0, 0, 1], atol=1e-12)
    a = np.radians(30)
    R = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    np.testing.assert_allclose(fl.face_forward(pts @ R.T), R @ f, atol=1e-12)


@pytest.fixture(scope="module")
def anny():
    from egomocap.body.anny_body import AnnyBody

    return AnnyBody(torch.float64)


def test_anny_face_points_sit_on_the_face(anny):
    """At rest: each eye's six points around its eye bone, the brows above the eyes, the nose's
    tip in front, the mouth below the nose, and the face looking along anny's -Y."""
    tri, bary = fl.anny_table()  # on anny's rest mesh, whose bones are _rest_bone_heads
    face = np.einsum("kpj,kpjd->kd", bary, anny.rest_vertices.numpy()[anny.faces.numpy()[tri]]) / 2
    heads = anny._rest_bone_heads.numpy()
    for side, idx in (("R", fl.EYES[:6]), ("L", fl.EYES[6:])):
        eye = heads[anny._labels.index(f"eye.{side}")]
        assert np.linalg.norm(face[list(idx)].mean(0) - eye) < 0.02, side
    brows, nose, eyes, mouth = face[:10], face[10:19], face[list(fl.EYES)], face[list(fl.MOUTH)]
    assert brows[:, 2].mean() > eyes[:, 2].mean() > nose[-5:, 2].mean() > mouth[:, 2].mean()
    assert (eyes[:6, 0] < 0).all() and (eyes[6:, 0] > 0).all()  # the right eye on the body's right (-X)
    assert fl.face_forward(face) @ np.array([0, -1.0, 0]) > np.cos(np.radians(10))


def test_anny_face_points_fast_path_equals_full_mesh(anny):
    g = torch.Generator().manual_seed(3)
    p = anny.zero_params(3, torch.float64)
    p.body_pose = 0.3 * torch.randn(p.body_pose.shape, generator=g, dtype=torch.float64)
    p.shape = torch.randn(p.shape.shape, generator=g, dtype=torch.float64)
    p.global_orient = torch.randn(3, 3, generator=g, dtype=torch.float64)
    p.hand_pose = 0.2 * torch.randn(3, anny.num_hand_joints, 3, generator=g, dtype=torch.float64)
    fast, full = anny(p, "coco17", face=True).face, anny(p, "coco17", full_mesh=True, face=True).face
    torch.testing.assert_close(fast, full, atol=1e-5, rtol=0)
    assert anny(p, "coco17").face is None  # only when asked for


def test_face_term_is_zero_at_the_truth_and_grows_as_the_head_turns(anny):
    from egomocap.fitting.terms import FaceShape, FitState
    from egomocap.projection import project

    p = anny.zero_params(1, torch.float64)
    p.global_orient[0] = torch.tensor([-np.pi / 2, 0, 0], dtype=torch.float64)  # the face towards the camera
    p.transl[0] = torch.tensor([0.0, 0.0, 1.5], dtype=torch.float64)
    face = anny(p, "coco17", face=True).face
    K = torch.tensor([[900.0, 0, 320], [0, 900, 240], [0, 0, 1]], dtype=torch.float64)
    obs = torch.cat([project(face, K), torch.ones(1, 51, 1, dtype=torch.float64)], -1)
    term = FaceShape(obs, K, sigma=0.3)
    state = lambda f: FitState(None, None, None, p.shape, p.body_pose, torch.tensor(1.0), face_cam=f)  # noqa: E731
    assert float(term(state(face))[0]) < 1e-12
    energies = []
    for deg in (5, 15, 30):
        a = np.radians(deg)
        R = torch.tensor([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]], dtype=torch.float64)
        c = face.mean(1, keepdim=True)
        energies.append(float(term(state((face - c) @ R.T + c))[0]))
    assert 0 < energies[0] < energies[1] < energies[2]
    # the face's place and size do not count (the body's joints, size and distance set them): a
    # detected face 30% larger about its median, or 1 cm to the side, costs (next to) nothing
    uv = obs[..., :2]
    c2 = uv.median(1, keepdim=True).values
    larger = FaceShape(torch.cat([c2 + 1.3 * (uv - c2), obs[..., 2:]], -1), K, sigma=0.3)
    assert float(larger(state(face))[0]) < 1e-9
    assert float(term(state(face + torch.tensor([0.01, 0.0, 0.0], dtype=torch.float64)))[0]) < 0.1 * energies[0]


@pytest.mark.slow
def test_the_shipped_anny_table_is_what_the_renders_give():
    """Rebuild the table (renders of anny, MediaPipe's face mesh, ray casts; ~10 s) and compare:
    the shipped file is the measurement, not a hand-made list."""
    from egomocap.body.anny_face_table import TABLE, build_for_anny

    from egomocap.body.anny_body import AnnyBody

    body = AnnyBody(torch.float64)
    V, F = body.rest_vertices.numpy(), body.faces.numpy()
    shipped = np.load(TABLE)
    rebuilt = build_for_anny()
    point = lambda t: np.einsum("kj,kjd->kd", t["barycentric"], V[F[t["triangles"]]])  # noqa: E731
    d = np.linalg.norm(point(shipped) - point(rebuilt), axis=1)
    assert np.median(d) < 0.001 and np.percentile(d, 95) < 0.003
