"""anny adapter: keypoints where named, fast path equals full mesh, gradients, contact set, priors."""
import pytest
import torch

from egomocap.body import joint_sets
from egomocap.body.anny_body import AnnyBody
from egomocap.body.contact import contact_regions
from egomocap.errors import InputError


@pytest.fixture(scope="module")
def body64():
    return AnnyBody(torch.float64)


def _random_params(body, B, seed=0, scale=0.3):
    g = torch.Generator().manual_seed(seed)
    p = body.zero_params(B, torch.float64)
    p.body_pose = scale * torch.randn(p.body_pose.shape, generator=g, dtype=torch.float64)
    p.shape = torch.randn(p.shape.shape, generator=g, dtype=torch.float64)
    p.global_orient = torch.randn(B, 3, generator=g, dtype=torch.float64)
    p.transl = torch.randn(B, 3, generator=g, dtype=torch.float64)
    return p


@pytest.mark.parametrize("js", sorted(joint_sets.JOINT_SETS))
def test_fast_path_equals_full_mesh(body64, js):
    p = _random_params(body64, 4)
    fast, full = body64(p, js), body64(p, js, full_mesh=True)
    assert fast.keypoints.shape == (4, len(joint_sets.names(js)), 3)
    torch.testing.assert_close(fast.keypoints, full.keypoints, atol=1e-5, rtol=0)
    torch.testing.assert_close(fast.contact, full.contact, atol=1e-5, rtol=0)
    torch.testing.assert_close(fast.joints, full.joints, atol=1e-5, rtol=0)
    # contact points are mesh vertices
    torch.testing.assert_close(full.contact, full.vertices[:, body64.contact_vertex_ids], atol=1e-12, rtol=0)


def test_keypoints_sit_where_named(body64):
    out = body64(body64.zero_params(1, torch.float64), "mediapipe33", full_mesh=True)
    k = dict(zip(joint_sets.names("mediapipe33"), out.keypoints[0]))
    v = out.vertices[0]
    # anny: -Y forward, +Z up, +X the body's left
    head = v[v[:, 2] > k["left_shoulder"][2] + 0.1]
    assert k["nose"][1] < k["left_ear"][1] - 0.05 and k["nose"][1] < head[:, 1].quantile(0.05)
    assert k["nose"][2] > k["left_shoulder"][2] + 0.1
    for side in ("left", "right"):
        assert k[f"{side}_ankle"][2] > k[f"{side}_heel"][2]
        assert k[f"{side}_knee"][2] > k[f"{side}_ankle"][2] + 0.3
        assert k[f"{side}_hip"][2] > k[f"{side}_knee"][2] + 0.3
    for part in ("shoulder", "elbow", "wrist", "hip", "knee", "ankle", "eye", "ear"):
        assert k[f"left_{part}"][0] > 0 > k[f"right_{part}"][0], part
    # every keypoint is within 9 cm of the mesh surface (the hip centres of the 1.69 m prior adult
    # sit ~8 cm deep; a misplaced keypoint is tens of cm off)
    for name, p in k.items():
        assert (v - p).norm(dim=1).min() < 0.09, name


def test_gradcheck_keypoints(body64):
    p = _random_params(body64, 2, seed=1)
    sub = [0, 6, 14]  # a spine, an elbow and a knee bone

    def f(orient, transl, pose_sub, shape):
        pose = p.body_pose.clone()
        pose[:, sub] = pose_sub
        q = type(p)(orient, transl, pose, shape)
        return body64(q, "body25").keypoints

    inputs = tuple(t.clone().requires_grad_(True) for t in
                   (p.global_orient, p.transl, p.body_pose[:, sub], p.shape))
    assert torch.autograd.gradcheck(f, inputs, eps=1e-6, atol=1e-5)


def test_soles_are_lowest_vertices_standing(body64):
    out = body64(body64.zero_params(1, torch.float64), "coco17", full_mesh=True)
    v = out.vertices[0]
    regions = contact_regions(body64, body64.contact_vertex_ids.numpy())
    soles = v[torch.as_tensor(regions["soles"])]
    assert len(soles) >= 30
    ground = v[:, 2].min()
    assert (soles[:, 2] - ground).max() < 0.02
    back = v[torch.as_tensor(regions["back"])]
    assert len(back) >= 30 and (back[:, 1] > 0.02).all()  # the back faces +Y (backwards)


def test_contact_groups_split_the_soles_by_side(body64):
    v = body64.rest_vertices.double()[body64.contact_vertex_ids]
    g = body64.contact_groups
    assert g.shape == body64.contact_vertex_ids.shape and int(g.max()) + 1 == 6
    ground = body64.rest_vertices[:, 2].min()
    soles = [k for k in range(6) if (v[g == k, 2] - ground).max() < 0.02]
    assert len(soles) == 2  # a left and a right sole, nothing else at the ground
    left, right = (v[g == k] for k in soles)
    assert (left[:, 0] > 0).all() != (right[:, 0] > 0).all()  # one on each side of x = 0


def test_priors(body64):
    z = body64.zero_params(2, torch.float64)
    assert torch.all(body64.shape_prior(z.shape) == 0) and torch.all(body64.pose_prior(z.body_pose) == 0)
    knee = body64.pose_joint_names.index("lowerleg01.L")
    good, bad = z.body_pose.clone(), z.body_pose.clone()
    good[:, knee, 0] = 1.2  # flex the knee: the shin goes back
    bad[:, knee, 0] = -1.2  # hyperextend it
    assert body64.pose_prior(bad)[0] > 10 * body64.pose_prior(good)[0]
    # within the limits a bend still costs its L2 towards the rest pose (which holds the fit's
    # limbs in the image plane instead of bent towards the camera)
    assert float(body64.pose_prior(good)[0]) == pytest.approx(body64.POSE_L2 * 1.2 ** 2, rel=1e-6)
    spine = body64.pose_joint_names.index("spine03")
    twist = z.body_pose.clone()
    twist[:, spine, 2] = 1.0
    assert body64.pose_prior(twist)[0] > 0.3
    # flexing the knee by +x moves the ankle backwards (+Y) and up
    out = body64(type(z)(z.global_orient, z.transl, good, z.shape), "coco17")
    rest = body64(z, "coco17")
    ank = joint_sets.names("coco17").index("left_ankle")
    assert out.keypoints[0, ank, 1] > rest.keypoints[0, ank, 1] + 0.2


def test_wrong_shapes_name_the_parameter(body64):
    p = body64.zero_params(2, torch.float64)
    p.body_pose = torch.zeros(2, 5, 3, dtype=torch.float64)
    with pytest.raises(InputError, match=r"body_pose has shape \[2, 5, 3\], expected \[2, 19, 3\]"):
        body64(p)
    p = body64.zero_params(2, torch.float64)
    p.shape = torch.zeros(2, 10, dtype=torch.float64)
    with pytest.raises(InputError, match="shape has shape"):
        body64(p)
    with pytest.raises(InputError, match="unknown joint set 'body99'"):
        body64(body64.zero_params(1, torch.float64), "body99")


def test_stature_fast_equals_mesh_extent_and_prior_is_an_adult(body64):
    from egomocap.body.base import BodyModel

    g = torch.Generator().manual_seed(3)
    shapes = torch.cat([torch.zeros(1, 6, dtype=torch.float64),
                        0.7 * torch.randn(4, 6, generator=g, dtype=torch.float64)])
    fast, mesh = body64.stature(shapes), BodyModel.stature(body64, shapes)
    torch.testing.assert_close(fast, mesh, atol=2e-3, rtol=0)
    assert abs(float(fast[0]) - 1.69) < 0.01  # the prior's centre: a 1.69 m adult
    assert float(body64.phenotypes(shapes[:1])[0, 1]) > 2 / 3  # older than anny's 'young' anchor
    # the code round-trips through the phenotypes
    torch.testing.assert_close(body64.shape_code(body64.phenotypes(shapes)), shapes, atol=1e-6, rtol=0)


def test_our_target_reader_gives_annys_tensors(tmp_path):
    """The fast reader of anny's first build (``body.anny_targets``) against anny's own, on a
    spread of anny's target files (empty ones included), and on what a file could hold."""
    import glob
    import gzip
    import os

    import anny

    from egomocap.body.anny_targets import annys_own_reader, load_blend_shape

    class Decimetres:  # anny's world transformation: any linear map of the offsets
        def apply(self, x):
            return x * 0.1

    files = sorted(glob.glob(os.path.join(os.path.dirname(anny.__file__), "data", "**", "*.target.gz"), recursive=True))
    assert len(files) > 1000
    empty = [f for f in files if gzip.open(f).read().strip() == b""][:1]
    assert empty
    own = annys_own_reader()
    for f in files[::97] + empty:
        for dtype in (torch.float32, torch.float64):
            assert torch.equal(load_blend_shape(f, 20000, Decimetres(), dtype), own(f, 20000, Decimetres(), dtype)), f
    twice = tmp_path / "twice.target.gz"  # a vertex listed twice: its last row, as anny's reader leaves it
    with gzip.open(twice, "wt") as g:
        g.write("3 0.1 0.2 0.3\n1 1 2 3\n3 -0.5 0.25 7e-3\n")
    assert torch.equal(load_blend_shape(twice, 5, Decimetres(), torch.float64), own(twice, 5, Decimetres(), torch.float64))
    bad = tmp_path / "bad.target.gz"
    with gzip.open(bad, "wt") as g:
        g.write("7 0.1 0.2 0.3\n")
    with pytest.raises(ValueError, match="bad.target.gz: vertex ids outside 0..4"):
        load_blend_shape(bad, 5, Decimetres(), torch.float64)


def _finger_pose(body, B, seed=0):
    """Random fingers within their ranges: (flexion, twist, side) drawn per joint."""
    from egomocap.body.anny_hands import anatomical_to_rotvec

    g = torch.Generator().manual_seed(seed)
    local = torch.zeros(B, body.num_hand_joints, 3, dtype=torch.float64)
    local[..., 0] = 1.2 * torch.rand(B, body.num_hand_joints, generator=g, dtype=torch.float64)
    local[..., 2] = 0.1 * torch.randn(B, body.num_hand_joints, generator=g, dtype=torch.float64)
    return anatomical_to_rotvec(body.hand_limits, local)


def test_fingers_fast_path_equals_full_mesh_and_none_is_straight(body64):
    p = _random_params(body64, 3, seed=4)
    straight = body64(p, "mediapipe33+hands")
    p.hand_pose = torch.zeros(3, body64.num_hand_joints, 3, dtype=torch.float64)
    torch.testing.assert_close(body64(p, "mediapipe33+hands").keypoints, straight.keypoints, atol=1e-7, rtol=0)
    p.hand_pose = _finger_pose(body64, 3)
    fast, full = body64(p, "mediapipe33+hands"), body64(p, "mediapipe33+hands", full_mesh=True)
    torch.testing.assert_close(fast.keypoints, full.keypoints, atol=1e-5, rtol=0)
    torch.testing.assert_close(fast.joints, full.joints, atol=1e-5, rtol=0)
    names = joint_sets.names("mediapipe33+hands")
    tips = [names.index(f"{s}_hand_f{f}_tip") for s in ("left", "right") for f in range(1, 6)]
    moved = (fast.keypoints[:, tips] - straight.keypoints[:, tips]).norm(dim=-1)
    assert moved.min() > 0.005  # every finger tip moved by more than 5 mm
    # (not the wrists: their regressed points take in vertices the finger bones move)
    body = [names.index(n) for n in ("left_shoulder", "right_elbow", "left_hip", "right_knee")]
    torch.testing.assert_close(fast.keypoints[:, body], straight.keypoints[:, body], atol=1e-7, rtol=0)


def test_flexion_curls_the_fingers_into_the_palm(body64):
    """Each knuckle's flexion moves its finger tip to the palm's side of the hand; a fist brings
    every tip nearer the wrist and costs more under the fingers' prior than the relaxed hand."""
    from egomocap.body.anny_hands import HAND_BONES, anatomical_to_rotvec, palm_direction

    names = joint_sets.names("mediapipe33+hands")
    heads = {n: body64._rest_bone_heads[i].double() for i, n in enumerate(body64._labels)}
    p = body64.zero_params(1, torch.float64)
    straight = body64(p, "mediapipe33+hands").keypoints[0]

    def posed(local):
        p.hand_pose = anatomical_to_rotvec(body64.hand_limits, local)
        return body64(p, "mediapipe33+hands").keypoints[0]

    for side, s in (("left", "L"), ("right", "R")):
        palm = palm_direction(heads, s)
        for f in range(2, 6):
            local = torch.zeros(1, body64.num_hand_joints, 3, dtype=torch.float64)
            local[0, HAND_BONES.index(f"finger{f}-1.{s}"), 0] = 1.2
            k = names.index(f"{side}_hand_f{f}_tip")
            assert float((posed(local)[k] - straight[k]) @ palm) > 0.02
    local = torch.zeros(1, body64.num_hand_joints, 3, dtype=torch.float64)
    local[..., 0] = 1.2
    fist = posed(local)
    for side in ("left", "right"):
        wrist = straight[names.index(f"{side}_hand_wrist")]
        for f in range(2, 6):
            k = names.index(f"{side}_hand_f{f}_tip")
            assert (fist[k] - wrist).norm() < 0.8 * (straight[k] - wrist).norm()
    assert float(body64.hand_prior(p.hand_pose)[0]) > float(body64.hand_prior(body64.hand_mean[None].double())[0])


def test_contact_false_skips_the_contact_vertices_and_leaves_the_keypoints(body64):
    p = _random_params(body64, 3, seed=4)
    p.hand_pose = 0.2 * torch.randn(3, body64.num_hand_joints, 3, generator=torch.Generator().manual_seed(5),
                                    dtype=torch.float64)
    for full_mesh in (False, True):
        with_contact = body64(p, "mediapipe33+hands", full_mesh=full_mesh, face=True)
        without = body64(p, "mediapipe33+hands", full_mesh=full_mesh, face=True, contact=False)
        assert without.contact is None and with_contact.contact.shape == (3, len(body64.contact_ids), 3)
        # the finger tips among the keypoints are skinned either way, at the same place
        torch.testing.assert_close(without.keypoints, with_contact.keypoints, atol=1e-12, rtol=0)
        torch.testing.assert_close(without.joints, with_contact.joints, atol=1e-12, rtol=0)
        torch.testing.assert_close(without.face, with_contact.face, atol=1e-12, rtol=0)
