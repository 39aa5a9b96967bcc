"""The reprojection and contact terms against naive per-element references, and their gradients
against finite differences (torch.autograd.gradcheck, float64)."""

import numpy as np
import pytest
import torch

from egomocap.fitting.terms import Contact, FitState, Reprojection, Temporal
from egomocap.types import SceneMesh

rng = np.random.default_rng(3)


def _state(T, **kw):
    z = torch.zeros(T, 2, 3, dtype=torch.float64)
    base = dict(keypoints_cam=z, keypoints_world=z, contact_world=z, shape=torch.zeros(1, 6, dtype=torch.float64),
                body_pose=torch.zeros(T, 19, 3, dtype=torch.float64), scale=torch.tensor(1.0, dtype=torch.float64))
    base.update(kw)
    return FitState(**base)


def _reprojection_case(T=4, J=6):
    K = torch.tensor([[500.0, 0, 320], [0, 480.0, 240], [0, 0, 1]], dtype=torch.float64)
    X = torch.as_tensor(np.c_[rng.uniform(-1, 1, (T * J, 2)), rng.uniform(2, 5, T * J)].reshape(T, J, 3))
    obs = np.c_[rng.uniform(100, 540, (T * J, 2)), rng.uniform(0, 1, T * J)].reshape(T, J, 3)
    k = torch.as_tensor(rng.uniform(0.5, 2.0, J))
    return K, X, torch.as_tensor(obs), k


def test_reprojection_equals_a_per_keypoint_loop():
    K, X, obs, k = _reprojection_case()
    sigma = 40.0
    e, per_frame = Reprojection(obs, K, sigma, k)(_state(4, keypoints_cam=X))
    Kn, Xn, on, kn = K.numpy(), X.numpy(), obs.numpy(), k.numpy()
    ref = np.zeros(len(Xn))
    for t in range(len(Xn)):
        for j in range(Xn.shape[1]):
            x, y, z = Xn[t, j]
            u, v = Kn[0, 0] * x / z + Kn[0, 2], Kn[1, 1] * y / z + Kn[1, 2]
            r2 = (u - on[t, j, 0]) ** 2 + (v - on[t, j, 1]) ** 2
            ref[t] += kn[j] * on[t, j, 2] * r2 / (sigma ** 2 + r2)
    np.testing.assert_allclose(per_frame.numpy(), ref, rtol=1e-10)
    assert float(e) == pytest.approx(ref.sum(), rel=1e-10)


def test_reprojection_gradient_matches_finite_differences():
    K, X, obs, k = _reprojection_case()
    term = Reprojection(obs, K, 40.0, k)
    X = X.clone().requires_grad_(True)
    assert torch.autograd.gradcheck(lambda x: term(_state(4, keypoints_cam=x))[0], (X,), eps=1e-6, atol=1e-5)


def _tilted_plane(normal, offset, half=20.0):
    """Two triangles of the plane n.x + offset = 0 (SfM units), and n, offset."""
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    a = np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0])
    a /= np.linalg.norm(a)
    b = np.cross(n, a)
    c = -offset * n
    v = np.array([c + half * (sa * a + sb * b) for sa, sb in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
    return SceneMesh(vertices=v, faces=np.array([[0, 1, 2], [0, 2, 3]])), n, offset


def _contact_by_loop(pts, S, n, off, sigma, groups, centre):
    """The contact term per frame, written plainly: the nearest group; each region's nearest group
    within ``terms.BAND``; every vertex inside the surface (seen from the camera) by less than
    ``terms.INSIDE``."""
    from egomocap.body.contact import REGIONS
    from egomocap.fitting import terms

    g = groups.numpy()
    side = np.sign(n @ centre + off)  # the camera's side of the plane
    out = []
    for t in range(len(pts)):
        d = np.array([side * (n @ (p * S) + off) / S for p in pts[t].numpy()])  # metres, + towards the camera
        rho = d * d / (sigma ** 2 + d * d)
        keep = g == min(set(g), key=lambda k: rho[g == k].mean())
        for region in set(REGIONS[k] for k in set(g)):
            ks = [k for k in set(g) if REGIONS[k] == region]
            k = min(ks, key=lambda k: np.abs(d[g == k]).mean())
            if np.abs(d[g == k]).mean() < terms.BAND:
                keep |= g == k
        keep |= (d < 0) & (d > -terms.INSIDE)
        out.append(rho[keep].sum())
    return np.array(out)


def test_contact_with_groups_equals_a_per_frame_loop_on_a_tilted_plane():
    scene, n, off = _tilted_plane([0.2, -0.1, 1.0], 0.3)
    T, C, S, sigma = 5, 8, 2.5, 0.05
    groups = torch.tensor([0, 0, 0, 1, 1, 2, 2, 2])
    pts = torch.as_tensor(rng.uniform(-1, 1, (T, C, 3)) * [1, 1, 0.08])
    pts = pts - torch.as_tensor(n * off / S)  # near the plane (metric): some groups on it, some up, some in
    centre = 2.0 * n - off * n
    cams = torch.as_tensor(np.tile(centre, (T, 1)))
    e, per_frame = Contact(scene, sigma, samples=2000, groups=groups, centres=cams)(
        _state(T, contact_world=pts, scale=torch.tensor(S, dtype=torch.float64)))
    ref = _contact_by_loop(pts, S, n, off, sigma, groups, centre)
    np.testing.assert_allclose(per_frame.numpy(), ref, rtol=1e-8, atol=1e-12)
    assert float(e) == pytest.approx(ref.sum(), rel=1e-8)


def test_contact_holds_a_seat_beside_the_feet_and_pushes_out_what_is_inside():
    from egomocap.fitting import terms

    scene, n, off = _tilted_plane([0.2, -0.1, 1.0], 0.3)
    T, S, sigma = 4, 2.5, 0.05
    groups = torch.tensor([0, 0, 0, 1, 1, 1, 2, 2, 2])  # two soles, the buttocks
    up = rng.uniform(-0.01, 0.01, (T, 9))  # metres above the plane: a sole on it,
    up[:, 3:6] += [0.25, 0.3, -0.08]  # the other in the air with a vertex 8 cm inside,
    up[:, 6:] += 0.06  # the buttocks 6 cm above it (a seat)
    foot = rng.uniform(-1, 1, (T, 9, 3)) * [1, 1, 0] - n * off
    foot -= np.outer(foot.reshape(-1, 3) @ n + off, n).reshape(T, 9, 3)  # on the plane (SfM units)
    pts = torch.as_tensor((foot + up[..., None] * S * n) / S)
    centre = 3.0 * n - off * n  # a camera 3 units above the plane
    cams = torch.as_tensor(np.tile(centre, (T, 1)))
    state = _state(T, contact_world=pts, scale=torch.tensor(S, dtype=torch.float64))
    _, per_frame = Contact(scene, sigma, samples=2000, groups=groups, centres=cams)(state)
    ref = _contact_by_loop(pts, S, n, off, sigma, groups, centre)
    np.testing.assert_allclose(per_frame.numpy(), ref, rtol=1e-6)
    without_cameras, _ = Contact(scene, sigma, samples=2000, groups=groups)(state)  # no side: nothing inside
    assert terms.BAND > 0.06 and terms.INSIDE > 0.08  # the seat and the sunk vertex count
    assert float(per_frame.sum()) > float(without_cameras) + T * 0.5  # the sunk vertex: rho 0.72 a frame
    # the camera on the plane's other side: what was 8 cm inside is 8 cm outside, and the rest inside
    flipped = torch.as_tensor(np.tile(-3.0 * n - off * n, (T, 1)))
    _, pf2 = Contact(scene, sigma, samples=2000, groups=groups, centres=flipped)(state)
    np.testing.assert_allclose(pf2.numpy(), _contact_by_loop(pts, S, n, off, sigma, groups, -3.0 * n - off * n),
                               rtol=1e-6)


def test_contact_gradient_in_the_body_points_and_the_scale_matches_finite_differences():
    scene, n, off = _tilted_plane([0.1, 0.3, 1.0], -0.2)
    term = Contact(scene, 0.05, samples=2000)
    pts = (torch.as_tensor(rng.uniform(-1, 1, (3, 4, 3)) * [1, 1, 0.05]) - torch.as_tensor(n * off / 2.0))
    pts = pts.clone().requires_grad_(True)
    S = torch.tensor(2.0, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda p, s: term(_state(3, contact_world=p, scale=s))[0], (pts, S),
                                    eps=1e-7, atol=1e-5)


def test_temporal_equals_a_per_keypoint_loop_and_its_gradient_is_right():
    T, J, sigma = 6, 3, 0.05
    x = torch.as_tensor(rng.normal(0, 0.05, (T, J, 3)).cumsum(0))
    conf = torch.as_tensor(rng.uniform(0, 1, (T, J)))
    term = Temporal(conf, sigma, floor=0.1)
    e, _ = term(_state(T, keypoints_world=x))
    w = 1 - conf.numpy()
    ref = 0.0
    for t in range(1, T - 1):
        for j in range(J):
            a = x[t + 1, j].numpy() - 2 * x[t, j].numpy() + x[t - 1, j].numpy()
            a2 = a @ a
            ref += ((w[t - 1, j] + w[t, j] + w[t + 1, j]) / 3 + 0.1) * a2 / (sigma ** 2 + a2)
    assert float(e) == pytest.approx(ref, rel=1e-10)
    xg = x.clone().requires_grad_(True)
    assert torch.autograd.gradcheck(lambda v: term(_state(T, keypoints_world=v))[0], (xg,), eps=1e-6, atol=1e-5)


def test_hand_shape_ignores_the_hands_place_and_size_and_sees_its_shape():
    from egomocap.fitting.terms import HandShape
    from egomocap.projection import project

    K = torch.tensor([[500.0, 0, 320], [0, 480.0, 240], [0, 0, 1]], dtype=torch.float64)
    T, n = 3, 21
    X = torch.as_tensor(np.c_[rng.uniform(-0.1, 0.1, (T * n, 2)), rng.uniform(1.9, 2.1, T * n)].reshape(T, n, 3))
    uv = project(X, K)
    # the detection: the same hand shifted and 1.5 times larger in the image, one point not seen
    obs = torch.cat([1.5 * uv + torch.tensor([40.0, -25.0], dtype=torch.float64),
                     torch.ones(T, n, 1, dtype=torch.float64)], -1)
    obs[:, 3, 2] = 0.0
    obs[:, 3, :2] = 0.0
    term = HandShape(obs, K, [list(range(n))], sigma=0.1)
    e, per_frame = term(_state(T, keypoints_cam=X))
    assert float(e) < 1e-12 and per_frame.shape == (T,)
    # a finger moved in the detection (in the hand's own proportions) costs in that frame only
    bent = obs.clone()
    bent[1, 10:14, :2] += torch.tensor([15.0, 10.0], dtype=torch.float64)
    e, per_frame = HandShape(bent, K, [list(range(n))], sigma=0.1)(_state(T, keypoints_cam=X))
    assert float(per_frame[1]) > 0.1 and float(per_frame[0]) < 1e-12 and float(per_frame[2]) < 1e-12
    # a hand with fewer than 5 points seen has no shape in that frame: no energy there, and the
    # gradient stays finite
    few = bent.clone()
    few[1, 5:, 2] = 0.0
    Xg = X.clone().requires_grad_(True)
    e, per_frame = HandShape(few, K, [list(range(n))], sigma=0.1)(_state(T, keypoints_cam=Xg + 0.001))
    e.backward()
    per_frame = per_frame.detach()
    assert float(per_frame[1]) == 0.0 and float(per_frame[0]) > 0 and torch.isfinite(Xg.grad).all()


def test_hand_shape_of_both_hands_at_once_equals_one_hand_at_a_time_and_follows_dropping():
    """The term works out every (frame, hand) pair in one pass; the obvious loop over the hands
    (each on its own, frames with fewer than 5 points left out) gives the same energy per frame."""
    from egomocap.fitting.terms import HandShape, geman_mcclure, normalised, rotated_onto
    from egomocap.projection import project

    K = torch.tensor([[500.0, 0, 320], [0, 480.0, 240], [0, 0, 1]], dtype=torch.float64)
    T, n = 6, 21
    X = torch.as_tensor(np.c_[rng.uniform(-0.3, 0.3, (T * 2 * n, 2)), rng.uniform(1.9, 2.1, T * 2 * n)]
                        .reshape(T, 2 * n, 3))
    obs = torch.cat([project(X, K) + torch.as_tensor(rng.normal(0, 3, (T, 2 * n, 2))),
                     torch.as_tensor(rng.uniform(0.3, 1.0, (T, 2 * n, 1)))], -1)
    obs[2, :n - 3, 2] = 0.0  # the first hand lost in frame 2
    obs[4, n + 2:n + 9, 2] = 0.0  # the second partly seen in frame 4
    hands = [list(range(n)), list(range(n, 2 * n))]

    def one_at_a_time(conf, Xc):
        uv = project(Xc, K)
        per_frame = torch.zeros(T, dtype=torch.float64)
        for idx in hands:
            frames = torch.nonzero((conf[:, idx] > 0).sum(1) >= 5)[:, 0]
            w = conf[frames][:, idx]
            x = normalised(obs[frames][:, idx, :2], w)
            u = rotated_onto(normalised(uv[frames][:, idx], w), x, w)
            per_frame = per_frame.index_add(0, frames, (w * geman_mcclure((u - x).square().sum(-1), 0.3)).sum(-1))
        return per_frame

    term = HandShape(obs, K, hands, sigma=0.3)
    Xs = X + 0.002 * torch.as_tensor(rng.normal(size=X.shape))
    torch.testing.assert_close(term(_state(T, keypoints_cam=Xs))[1], one_at_a_time(obs[..., 2], Xs), atol=1e-12, rtol=0)
    assert float(term(_state(T, keypoints_cam=Xs))[1][2]) > 0  # frame 2 still has the second hand
    dropped = obs[..., 2].clone()
    dropped[:, n:] = 0.0  # the second hand dropped everywhere
    other = term.dropping(dropped)
    assert term.dropping(dropped) is other  # the same detections: the same term, not worked out again
    torch.testing.assert_close(other(_state(T, keypoints_cam=Xs))[1], one_at_a_time(dropped, Xs), atol=1e-12, rtol=0)
    assert float(other(_state(T, keypoints_cam=Xs))[1][2]) == 0.0


def _bones3d_case(T=3):
    """Keypoints [T, 33, 3] of a random body-sized cloud in the camera frame, MediaPipe's 33 points."""
    X = torch.as_tensor(np.c_[rng.uniform(-0.5, 0.5, (T * 33, 2)), rng.uniform(2, 4, T * 33)].reshape(T, 33, 3))
    return X


def test_bones3d_equals_a_per_bone_loop_and_ignores_the_3d_points_place_and_size():
    from egomocap.body import joint_sets
    from egomocap.fitting.terms import BONES_3D, Bones3D, geman_mcclure

    T = 3
    X = _bones3d_case(T)
    names = joint_sets.names("mediapipe33")
    other = _bones3d_case(T)  # the detector's 3D: another body, moved and scaled (metres about the hips)
    vis = torch.as_tensor(rng.uniform(0, 1, (T, 33)))
    conf = torch.as_tensor(rng.uniform(0, 1, (T, 33)))
    conf[1, names.index("left_knee")] = 0.0  # a joint the 2D did not give: its bones are not there
    pose3d = torch.cat([other, vis[..., None]], -1)
    term = Bones3D(pose3d, "mediapipe33", 0.5, conf)
    e, per = term(_state(T, keypoints_cam=X))
    ref = torch.zeros(T, dtype=torch.float64)
    for t in range(T):
        for a, b in BONES_3D:
            i, j = names.index(a), names.index(b)
            u = (X[t, j] - X[t, i]) / (X[t, j] - X[t, i]).norm()
            v = (other[t, j] - other[t, i]) / (other[t, j] - other[t, i]).norm()
            w = min(vis[t, i], vis[t, j]) * min(conf[t, i], conf[t, j])
            ref[t] += w * geman_mcclure((u - v).square().sum(), 0.5)
    torch.testing.assert_close(per, ref)
    assert float(e) == pytest.approx(float(ref.sum()))
    # its own directions, the points moved and scaled: nothing to pay
    ones = torch.ones(T, 33, 1, dtype=X.dtype)
    same = Bones3D(torch.cat([0.3 * X - 2.0, ones], -1), "mediapipe33", 0.5, ones[..., 0])
    assert float(same(_state(T, keypoints_cam=X))[0]) == pytest.approx(0.0, abs=1e-12)
    # the joint set's extra points (the hands) do not move which points the bones use
    hands = Bones3D(pose3d, "mediapipe33+hands", 0.5, torch.cat([conf, torch.ones(T, 42, dtype=X.dtype)], 1))
    Xh = torch.cat([X, torch.zeros(T, 42, 3, dtype=X.dtype)], 1)
    torch.testing.assert_close(hands(_state(T, keypoints_cam=Xh))[1], ref)


def test_bones3d_gradient_matches_finite_differences():
    from egomocap.fitting.terms import Bones3D

    X = _bones3d_case(2).requires_grad_(True)
    pose3d = torch.cat([_bones3d_case(2), torch.ones(2, 33, 1, dtype=torch.float64)], -1)
    term = Bones3D(pose3d, "mediapipe33", 0.5, torch.ones(2, 33, dtype=torch.float64))
    assert torch.autograd.gradcheck(lambda x: term(_state(2, keypoints_cam=x))[0], (X,))
