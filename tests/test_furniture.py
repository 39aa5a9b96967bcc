"""Furniture in the synthetic world (synth/furniture.py): the partner sits on a bench, leans on a
wall, walks up steps; the truth touches what it uses and goes into nothing, the scores of
contact (eval/contact_metrics.py) tell a body on its seat from one that is not, and the body cue
to S finds a partner standing above the ground (fitting/scale_prior.py: Support)."""

import numpy as np
import pytest
import torch

from egomocap.body.base import BodyParams
from egomocap.body.contact import REGIONS
from egomocap.eval.contact_metrics import contact_held, penetration
from egomocap.synth.furniture import Box, FURNITURE_INTERACTIONS, scene_signed_distance
from egomocap.synth.sequence import SynthSpec, make_sequence, scene_without_furniture
from egomocap.types import SceneMesh


@pytest.fixture(scope="module")
def body():
    from egomocap.body.anny_body import AnnyBody

    return AnnyBody(torch.float32)


@pytest.fixture(scope="module")
def sequences(body):
    return {(i, seed): make_sequence(SynthSpec(interaction=i, distance=3.5 if i == "steps" else 2.0, frames=40,
                                               seed=seed), body)
            for i in FURNITURE_INTERACTIONS for seed in (1, 2)}


def truth_points(body, gt, vertices=False):
    dt = body.dtype
    with torch.no_grad():
        out = body(BodyParams(*(torch.as_tensor(gt[k], dtype=dt) for k in
                                ("global_orient_world", "transl_world", "body_pose", "shape"))), "body25",
                   full_mesh=vertices)
    return (out.vertices if vertices else out.contact).double().numpy()


def test_a_box_signed_distance_is_negative_inside_and_its_mesh_faces_out():
    b = Box(1.0, 2.0, 2.0, 1.0, 0.5)
    p = np.array([[1.0, 2.0, 0.25], [1.0, 2.0, 0.8], [3.0, 2.0, 0.25]])
    assert np.allclose(b.signed_distance(p), [-0.25, 0.3, 1.0])
    v, f = b.mesh()
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    out = (v[f].mean(1) - [1.0, 2.0, 0.25])
    assert len(f) == 12 and ((n * out).sum(1) > 0).all()
    # the ground is part of the solid: a point under it is inside, whatever the boxes
    assert scene_signed_distance(np.array([5.0, 5.0, -0.1]), [b]) == pytest.approx(-0.1)


@pytest.mark.parametrize("interaction", FURNITURE_INTERACTIONS)
def test_the_truth_touches_what_it_uses_and_goes_into_nothing(body, sequences, interaction):
    for seed in (1, 2):
        gt = sequences[interaction, seed].gt
        boxes = [Box.from_array(a) for a in gt["furniture_boxes"]]
        label = gt["contact_label"]
        assert (label >= 0).mean() > 0.4 and set(label[label >= 0]) == {
            {"sitting": REGIONS.index("buttocks_thighs"), "leaning": REGIONS.index("back"),
             "steps": REGIONS.index("soles")}[interaction]}
        c = truth_points(body, gt)
        assert penetration(c, boxes) < 1.0  # mm
        # (a skin vertex off the contact set may sink up to ~1.3 cm: a thigh over the seat's front edge)
        assert scene_signed_distance(truth_points(body, gt, vertices=True), boxes).min() > -0.02
        assert contact_held(c, body.contact_groups.numpy(), label, boxes) == 1.0
        if interaction != "steps":  # standing feet stay planted
            soles = np.isin(body.contact_groups.numpy(), [0, 1])
            centre = c[:, soles, :2].mean(1)
            assert np.abs(centre - centre[0]).max() < 0.01


def test_the_seat_is_as_high_as_a_seated_body_and_the_partner_stands_before_sitting(body, sequences):
    gt = sequences["sitting", 1].gt
    seat = Box.from_array(gt["furniture_boxes"][0])
    assert 0.35 < seat.sz < 0.55
    butt = np.isin(body.contact_groups.numpy(), [REGIONS.index("buttocks_thighs")])
    c = truth_points(body, gt)
    assert c[0, butt, 2].min() > seat.sz + 0.1  # standing at first
    assert abs(c[-1, butt, 2].min() - seat.sz) < 0.01  # seated at the end


def test_contact_scores_tell_a_body_on_its_seat_from_one_above_or_in_it(body, sequences):
    gt = sequences["sitting", 1].gt
    boxes = [Box.from_array(a) for a in gt["furniture_boxes"]]
    c, g = truth_points(body, gt), body.contact_groups.numpy()
    assert contact_held(c + [0, 0, 0.1], g, gt["contact_label"], boxes) == 0.0
    assert penetration(c - [0, 0, 0.05], boxes) == pytest.approx(50.0, abs=1.0)
    assert np.isnan(contact_held(c, g, np.full(len(c), -1), boxes))


def test_the_sequence_scene_holds_the_furniture_and_the_height_field_view_does_not(sequences):
    seq = sequences["steps", 1]
    kinds = seq.scene.face_kind
    assert (kinds == SceneMesh.DENSE).sum() == 12 * len(seq.gt["furniture_boxes"])
    ground = scene_without_furniture(seq.scene)
    assert ground.face_kind is None and len(ground.faces) == (kinds == SceneMesh.GROUND).sum()
    assert np.allclose(ground.vertices[ground.faces], seq.scene.vertices[seq.scene.faces[kinds == SceneMesh.GROUND]])


def test_the_rendered_scene_has_the_furniture_and_keeps_crates_off_it(body, sequences):
    from egomocap.synth.render_frames import scene_for

    gt = sequences["sitting", 1].gt
    plain = {k: v for k, v in gt.items() if k != "furniture_boxes"}
    assert len(scene_for(gt)) == len(scene_for(plain)) + 5  # the seat's four sides and top
    # crates keep 1.5 m from the furniture too, not only from everyone's paths: beside a 4 m wall,
    # away from the partner, they came within 0.65-1.07 m of it for these seeds without that rule
    for seed in (1, 5, 7):
        gt = make_sequence(SynthSpec(interaction="leaning", distance=2.0, frames=20, seed=seed), body).gt
        wall = Box.from_array(gt["furniture_boxes"][0])
        tops = scene_for(gt, seed)[1 + 4 + 5:][4::5]  # after the ground, four walls and the wall's box
        centres = np.array([p.origin[:2] + (p.u[:2] + p.v[:2]) / 2 for p in tops])
        q = np.abs(centres - [wall.cx, wall.cy]) - [wall.sx / 2, wall.sy / 2]
        assert np.linalg.norm(np.maximum(q, 0), axis=1).min() > 1.2


def test_the_body_cue_finds_a_partner_standing_on_a_step_where_the_plane_puts_them_too_low():
    from egomocap.fitting.scale_prior import Support, body_cue
    from egomocap.synth.furniture import furniture_mesh
    from egomocap.synth.sequence import ground_mesh

    S_true = 2.0  # SfM units per metre; the camera 1.6 m up, the foot on a tread 0.5 m up, 3 m ahead
    gv, gf = ground_mesh()
    fv, ff = furniture_mesh([Box(0.0, 3.0, 1.0, 1.0, 0.5)])
    scene = SceneMesh(vertices=S_true * np.concatenate([gv, fv]), faces=np.concatenate([gf, ff + len(gv)]),
                      ground=np.array([0.0, 0.0, 1.0, 0.0]))
    cam_t = torch.tensor([[0.0, 0.0, 1.6 * S_true]], dtype=torch.float64)
    foot = torch.tensor([[[0.0, 3.0, -1.1], [0.1, 3.0, -1.0]]], dtype=torch.float64)  # metric, from the camera
    S = torch.tensor(1.0, dtype=torch.float64)
    found = torch.tensor([True])
    plane = body_cue(cam_t[:, None] / S + foot, cam_t, S, scene.ground, found)
    on_step = body_cue(cam_t[:, None] / S + foot, cam_t, S, scene.ground, found, Support(scene))
    assert plane == pytest.approx(1.6 * S_true / 1.1)  # 45% too large
    assert on_step == pytest.approx(S_true, rel=1e-4)
    # on flat ground the two agree
    flat = SceneMesh(vertices=S_true * gv, faces=gf, ground=scene.ground)
    low = torch.tensor([[[0.0, 2.0, -1.6]]], dtype=torch.float64)
    on_flat = body_cue(cam_t[:, None] + low, cam_t, S, flat.ground, found, Support(flat))
    assert on_flat == pytest.approx(S_true, rel=1e-4)


def test_an_unknown_interaction_names_the_known_ones_and_furniture_refuses_motion_capture(body):
    with pytest.raises(ValueError, match="known: greeting, touring, jogging, throw_catch, sitting, leaning, steps"):
        make_sequence(SynthSpec(interaction="dancing"), body)
    with pytest.raises(ValueError, match="sitting: the furniture interactions are procedural"):
        make_sequence(SynthSpec(interaction="sitting", motions="/some/bvh"), body)


def test_contact_is_scored_where_the_fit_put_the_body_in_its_scene_whatever_its_scale(sequences):
    from egomocap.eval.contact_metrics import scene_frame

    seq = sequences["steps", 1]
    gt = seq.gt
    s, R, o = float(gt["scene_scale"]), gt["sfm_from_world_R"], gt["sfm_from_world_t"]
    pts = gt["joints_world"][:, :3]  # [T, 3, 3] any points of the truth's world
    sfm = s * (pts @ R.T + o)  # where the sequence's SfM frame has them
    cams = gt["world_from_cam"].copy()
    cams[:, :3, :3] = R @ cams[:, :3, :3]
    cams[:, :3, 3] = s * (cams[:, :3, 3] @ R.T + o)
    for S_fit in (s, 1.3 * s):  # the fit's metric world is its SfM world over its own S, right or not
        assert np.allclose(scene_frame(sfm / S_fit, S_fit, cams, gt["world_from_cam"]), pts, atol=1e-6)
