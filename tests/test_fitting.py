"""Energy terms, gradients, the stage schedule, and scale recovery on synthetic sequences."""
import dataclasses

import numpy as np
import pytest
import roma
import torch

from egomocap.body.anny_body import AnnyBody
from egomocap.config import FitConfig
from egomocap.fitting.optimise import METHODS, Fitter
from egomocap.fitting.terms import Contact, FitState, Reprojection, Temporal, geman_mcclure, project
from egomocap.synth.sequence import SynthSpec, make_sequence
from egomocap.types import SceneMesh


@pytest.fixture(scope="module")
def body():
    return AnnyBody(torch.float32)


def _state(**kw):
    z = torch.zeros(3, 2, 3)
    base = dict(keypoints_cam=z, keypoints_world=z, contact_world=z, shape=torch.zeros(1, 6),
                body_pose=torch.zeros(3, 19, 3), scale=torch.tensor(1.0))
    base.update(kw)
    return FitState(**base)


def test_geman_mcclure_values():
    e2 = torch.tensor([0.0, 1.0, 1e6])
    np.testing.assert_allclose(geman_mcclure(e2, 1.0).numpy(), [0.0, 0.5, 1.0], atol=1e-5)


def test_reprojection_zero_on_its_keypoints():
    K = torch.tensor([[500.0, 0, 320], [0, 500, 180], [0, 0, 1]])
    X = torch.tensor([[[0.1, 0.2, 3.0], [-0.3, 0.1, 2.0]]]).repeat(3, 1, 1)
    obs = torch.cat([project(X, K), torch.ones(3, 2, 1)], -1)
    term = Reprojection(obs, K, 100.0, torch.ones(2))
    e, per = term(_state(keypoints_cam=X))
    assert float(e) == 0.0 and per.shape == (3,)
    e2, _ = term(_state(keypoints_cam=X + torch.tensor([0.05, 0, 0])))
    assert float(e2) > 0


def test_contact_zero_on_scene_and_temporal_zero_at_constant_velocity():
    v = np.array([[-5, -5, 0], [5, -5, 0], [5, 5, 0], [-5, 5, 0.0]]) * 2.0  # a plane at z = 0, SfM units
    scene = SceneMesh(vertices=v, faces=np.array([[0, 1, 2], [0, 2, 3]]))
    c = Contact(scene, 0.05, samples=1000)
    on = torch.tensor([[[0.3, 0.2, 0.0], [1.0, -2.0, 0.0]]]).repeat(3, 1, 1)
    assert float(c(_state(contact_world=on, scale=torch.tensor(2.0)))[0]) == pytest.approx(0.0, abs=1e-9)
    above = on + torch.tensor([0, 0, 0.05])  # 5 cm above: rho = 0.5 per vertex
    assert float(c(_state(contact_world=above, scale=torch.tensor(2.0)))[0]) == pytest.approx(3.0, rel=1e-4)
    t = torch.arange(5.0)[:, None, None]
    lin = torch.cat([t * 0.1, t * 0.0, t * 0.02], -1).repeat(1, 2, 1)
    temporal = Temporal(torch.zeros(5, 2), 0.05)
    assert float(temporal(_state(keypoints_world=lin))[0]) == pytest.approx(0.0, abs=1e-9)
    jerk = lin.clone()
    jerk[2] += 0.1
    assert float(temporal(_state(keypoints_world=jerk))[0]) > 0
    # confident keypoints are not smoothed: weight (1 - w) is 0
    assert float(Temporal(torch.ones(5, 2), 0.05)(_state(keypoints_world=jerk))[0]) == 0.0


def test_contact_pulls_only_the_group_nearest_the_scene():
    v = np.array([[-5, -5, 0], [5, -5, 0], [5, 5, 0], [-5, 5, 0.0]])
    scene = SceneMesh(vertices=v, faces=np.array([[0, 1, 2], [0, 2, 3]]))
    # frame 0: group 0 (a stance sole) on the ground, group 1 (the swing sole) 5 cm up;
    # frame 1: the other way round
    pts = torch.tensor([[[0.0, 0, 0], [0.2, 0, 0], [1.0, 0, 0.05], [1.2, 0, 0.05]],
                        [[0.0, 0, 0.05], [0.2, 0, 0.05], [1.0, 0, 0.0], [1.2, 0, 0.0]]])
    groups = torch.tensor([0, 0, 1, 1])
    st = _state(contact_world=pts, body_pose=torch.zeros(2, 19, 3))
    nearest = Contact(scene, 0.05, samples=1000, groups=groups)
    assert float(nearest(st)[0]) == pytest.approx(0.0, abs=1e-9)
    paper = Contact(scene, 0.05, samples=1000)  # every vertex: two at rho 0.5 per frame
    assert float(paper(st)[0]) == pytest.approx(2.0, rel=1e-4)
    lifted = _state(contact_world=pts + torch.tensor([0, 0, 0.05]), body_pose=torch.zeros(2, 19, 3))
    assert float(nearest(lifted)[0]) == pytest.approx(2.0, rel=1e-4)  # the nearer pair, now 5 cm up


def test_only_methods_with_the_temporal_term_fill_undetected_frames(body):
    """Filling a lost frame from its neighbours is temporal evidence: the per-frame rows leave it
    at its own start (there is no data term to move it), em+et and full fill it."""
    spec = SynthSpec(interaction="touring", distance=2.0, frames=12, seed=2, gross_errors=0.0, hallucinated=0.0,
                     lost_run_chance=0.0)
    seq = make_sequence(spec, body)
    seq.keypoints.xyc[4:7] = 0.0
    cfg = FitConfig()
    for s in cfg.stages:
        s.iterations = 20
    for method, fills in (("em", False), ("em+ec", False), ("em+et", True), ("full", True)):
        f = Fitter(body, seq.keypoints, seq.cameras, seq.scene, dataclasses.replace(cfg, method=method))
        assert f.fills() == fills, method
        start = f.v["transl"][4:7].clone()
        f.run()
        if method == "em":
            torch.testing.assert_close(f.v["transl"][4:7], start)
        if method == "full":
            assert (f.v["transl"][4:7] - start).norm(dim=-1).min() > 0.01


@pytest.mark.slow
def test_gross_detector_errors_are_dropped_during_the_data_stage(body):
    spec = SynthSpec(interaction="touring", distance=1.5, frames=16, seed=1, hallucinated=0.0, lost_run_chance=0.0)
    seq = make_sequence(spec, body)
    det, gt = seq.keypoints.xyc, seq.gt["keypoints_2d"]
    gross = (det[..., 2] > 0) & (np.linalg.norm(det[..., :2] - gt[..., :2], axis=-1) > 25)
    cfg = FitConfig(method="em")  # the default 300 data iterations
    f = Fitter(body, seq.keypoints, seq.cameras, seq.scene, cfg)
    f.run()
    dropped = f.rejected.numpy()
    assert (dropped & gross).sum() >= 0.4 * gross.sum()  # most gross errors found
    assert (dropped & gross).sum() >= 0.5 * dropped.sum()  # most of what is dropped is gross
    assert float(f.reproj.conf[torch.as_tensor(dropped)].abs().sum()) == 0.0
    clean = make_sequence(dataclasses.replace(spec, gross_errors=0.0), body)
    f = Fitter(body, clean.keypoints, clean.cameras, clean.scene, cfg)
    f.run()
    # on clean detections little is dropped (3 of 314 here: hips the fit has not yet reached)
    assert f.rejected.sum() <= 0.02 * (clean.keypoints.xyc[..., 2] > 0).sum()


def test_undetected_frames_are_placed_between_their_neighbours_in_the_world(body):
    spec = SynthSpec(interaction="touring", distance=2.0, frames=12, seed=2, gross_errors=0.0, hallucinated=0.0,
                     lost_run_chance=0.0, dropout=0.0)
    seq = make_sequence(spec, body)
    seq.keypoints.xyc[4:7] = 0.0  # the detector loses the partner for three frames
    seq.keypoints.xyc[10:] = 0.0  # and for the last two
    f = Fitter(body, seq.keypoints, seq.cameras, seq.scene, FitConfig(method="em"))
    with torch.no_grad():  # detected frames at known world places: walking along x at 0.1 m/frame
        R, t = f.cameras()
        S = f.v["log_scale"].exp()
        tau = torch.zeros(f.T, 3)
        tau[:, 0] = 0.1 * torch.arange(f.T)
        f.v["transl"] = torch.einsum("tji,tj->ti", R, tau - t / S)
    before = f.v["transl"][[0, 3, 7, 9]].clone()
    f.fill_undetected()
    R, t = f.cameras()
    world = torch.einsum("tij,tj->ti", R, f.v["transl"]) + t / S
    torch.testing.assert_close(world[:, 0], 0.1 * torch.arange(f.T).to(world), atol=1e-4, rtol=0)
    torch.testing.assert_close(f.v["transl"][[0, 3, 7, 9]], before)  # detected frames untouched
    # world orientation of a filled frame lies between its neighbours'
    W = R @ roma.rotvec_to_rotmat(f.v["global_orient"])
    ang = lambda a, b: float(roma.rotmat_geodesic_distance(W[a], W[b]))  # noqa: E731
    assert ang(3, 5) <= ang(3, 7) + 1e-5 and ang(5, 7) <= ang(3, 7) + 1e-5


def test_stage_schedule_freezes_and_frees_what_the_paper_says(body):
    seq = make_sequence(SynthSpec(frames=6, seed=3, lost_run_chance=0.0), body)
    f = Fitter(body, seq.keypoints, seq.cameras, seq.scene, FitConfig(method="full"))
    st = {s.name: s for s in f.stages()}
    assert list(st) == ["data", "contact", "temporal"]
    assert "log_scale" not in f.trainable(st["data"]) and "cam_rot" not in f.trainable(st["data"])
    assert "log_scale" in f.trainable(st["contact"]) and "cam_rot" not in f.trainable(st["contact"])
    assert {"log_scale", "cam_rot", "cam_t"} <= set(f.trainable(st["temporal"]))
    assert METHODS["em"] == ("data",) and METHODS["em+et"] == ("data", "temporal")
    # once S is solved in closed form it is held (fit.hold_scale), unless the paper's way is asked for
    f.choose_initial_scale()
    assert f.scale_cues["contact"] is not None and f.scale_held
    assert "log_scale" not in f.trainable(st["contact"]) and "log_scale" not in f.trainable(st["temporal"])
    paper = Fitter(body, seq.keypoints, seq.cameras, seq.scene, FitConfig(method="full", hold_scale=False))
    paper.choose_initial_scale()
    assert not paper.scale_held and "log_scale" in paper.trainable(st["contact"])


def test_em_et_has_no_contact_term_and_keeps_s_at_one(body):
    """E_M + E_T shares the temporal stage (which carries the contact weight) but not E_C."""
    seq = make_sequence(SynthSpec(interaction="touring", frames=6, seed=3), body)
    cfg = FitConfig(method="em+et")
    for s in cfg.stages:
        s.iterations = 5
    f = Fitter(body, seq.keypoints, seq.cameras, seq.scene, cfg)
    r = f.run()
    assert "contact" not in f.history["temporal"][-1] and "temporal" in f.history["temporal"][-1]
    assert r.scale == 1.0 and f.scale_init is None


def test_gradients_reach_every_parameter_including_scale(body):
    seq = make_sequence(SynthSpec(frames=6, seed=4), body)
    f = Fitter(body, seq.keypoints, seq.cameras, seq.scene, FitConfig(method="full"))
    stage = f.stages()[2]
    names = f.trainable(stage)
    for k in names:
        f.v[k] = f.v[k].detach().requires_grad_(True)
    f.v["cam_rot"] = f.v["cam_rot"] + 1e-3  # off the prior's minimum
    f.v["cam_rot"].retain_grad()
    total, _ = f.energy(stage)
    total.backward()
    for k in names:
        g = f.v[k].grad
        assert g is not None and torch.isfinite(g).all() and g.abs().sum() > 0, k


@pytest.mark.slow
@pytest.mark.parametrize("scale", [0.3, 4.0])
def test_full_method_recovers_scale(body, scale):
    """S within 2% when the partner's size is known and the keypoints carry pixel noise and
    dropouts (seed 11: -0.8% at both scales; seed 12: 0.0%); within 4% under the whole detector
    model (gross errors, hallucinated joints, a lost run) with neither height known (seed 11:
    -2.6% at both; seed 12: +4.2%). A body twice as large twice as far looks the same, so without
    a known height S is only as good as its two cues, the adult size prior and the wearer's eye
    height, each spread by ~5.7% among adults."""
    spec = SynthSpec(interaction="touring", distance=1.5, frames=16, scene_scale=scale, seed=11,
                     gross_errors=0.0, hallucinated=0.0, lost_run_chance=0.0)
    seq = make_sequence(spec, body)
    cfg = FitConfig(method="full", partner_height=float(seq.gt["stature"]))  # the default schedule
    r = Fitter(body, seq.keypoints, seq.cameras, seq.scene, cfg).run()
    em = Fitter(body, seq.keypoints, seq.cameras, seq.scene, dataclasses.replace(cfg, method="em"))
    assert em.v["log_scale"].item() == 0.0  # em cannot recover S: it stays 1
    assert abs(r.scale / scale - 1) < 0.02, r.scale

    seq = make_sequence(dataclasses.replace(spec, gross_errors=0.10, hallucinated=0.28, lost_run_chance=0.4), body)
    r = Fitter(body, seq.keypoints, seq.cameras, seq.scene, dataclasses.replace(cfg, partner_height=None)).run()
    assert abs(r.scale / scale - 1) < 0.04, r.scale


@pytest.mark.slow
def test_wearer_height_given_fixes_the_scale(body):
    """The wearer's height makes the camera's height above the ground a measurement of S: under
    the whole detector model, with the partner's size unknown, S within 1% (seed 11: -0.16%),
    and it stays where the closed form put it through the later stages."""
    spec = SynthSpec(interaction="touring", distance=1.5, frames=16, scene_scale=2.0, seed=11)
    seq = make_sequence(spec, body)
    cfg = FitConfig(method="full", wearer_height=float(seq.gt["wearer_height"]))
    f = Fitter(body, seq.keypoints, seq.cameras, seq.scene, cfg)
    r = f.run()
    assert f.scale_cues["p_at_eye"] == 1.0 and abs(r.scale / 2.0 - 1) < 0.01, (r.scale, f.scale_cues)
    held = [h["scale"] for st in ("contact", "temporal") for h in f.history[st]]
    assert max(abs(x / r.scale - 1) for x in held) < 1e-6 and r.scale == pytest.approx(f.scale_init)


@pytest.mark.slow
def test_high_camera_scale_is_found_from_ground_contact(body):
    """A camera 2.1 m up: the eye-height guess of S is 33% off and would leave the feet ~0.5 m
    from the ground, where the contact term is flat. The two cues disagree by more than a camera
    at eye height allows, so S comes from where the body stands on the ground."""
    spec = SynthSpec(interaction="touring", distance=2.0, frames=16, scene_scale=0.5, seed=3, eye_height=2.1)
    seq = make_sequence(spec, body)
    cfg = FitConfig(method="em+ec")
    for s in cfg.stages:
        s.iterations = {"data": 150, "contact": 100, "temporal": 60}[s.name]
    f = Fitter(body, seq.keypoints, seq.cameras, seq.scene, cfg)
    r = f.run()
    assert f.scale_init is not None and abs(f.scale_init / 0.5 - 1) < 0.15, f.scale_init
    assert f.scale_cues["p_at_eye"] < 0.1 and abs(f.scale_cues["eye"] / 0.5 - 1) > 0.25, f.scale_cues
    assert abs(r.scale / 0.5 - 1) < 0.1, r.scale


def test_synthetic_sequence_is_deterministic(body):
    a = make_sequence(SynthSpec(frames=8, seed=5), body)
    b = make_sequence(SynthSpec(frames=8, seed=5), body)
    for k in a.gt:
        np.testing.assert_array_equal(a.gt[k], b.gt[k])
    np.testing.assert_array_equal(a.keypoints.xyc, b.keypoints.xyc)
    np.testing.assert_array_equal(a.cameras.world_from_cam, b.cameras.world_from_cam)
    c = make_sequence(SynthSpec(frames=8, seed=6), body)
    assert not np.array_equal(a.keypoints.xyc, c.keypoints.xyc)


def test_stature_term_zero_at_the_given_height_with_a_gradient(body):
    from egomocap.fitting.terms import Stature

    h0 = float(body.stature(torch.zeros(1, 6))[0])
    shape = torch.zeros(1, 6, requires_grad=True)
    e, per = Stature(body, h0)(_state(shape=shape))
    assert float(e.detach()) == pytest.approx(0.0, abs=1e-6) and per.shape == (3,)
    e, _ = Stature(body, h0 + 0.05)(_state(shape=shape))
    assert float(e.detach()) == pytest.approx(3 * 25.0, rel=1e-3)  # (5 cm / 1 cm)^2 per frame, 3 frames
    e.backward()
    assert shape.grad.abs().sum() > 0


def test_adult_partners_have_survey_statures(body):
    from egomocap.synth.population import sample_adult_shape

    rng = np.random.default_rng(0)
    draws = [sample_adult_shape(body, rng) for _ in range(24)]
    h = np.array([d[1] for d in draws])
    assert 1.62 < h.mean() < 1.75 and 0.04 < h.std() < 0.12 and h.min() > 1.40, h
    for code, stature in draws[:3]:
        assert float(body.stature(code)[0]) == pytest.approx(stature, abs=1e-6)
        assert float(body.phenotypes(code)[0, 1]) >= 0.69  # adult age phenotype


def test_synthetic_detections_have_the_measured_detector_errors(body):
    """The keypoint-level detector model reproduces what benchmarks/detector_errors.py measured
    for MediaPipe on renders: ~11% of visible joints off by > 30 px, ~28% of the out-of-view
    joints reported inside the image."""
    big, hall_frac, lost = [], [], 0
    for seed in range(6):
        seq = make_sequence(SynthSpec(interaction="touring", distance=1.0, frames=30, seed=seed), body)
        gt, det = seq.gt["keypoints_2d"], seq.keypoints.xyc
        found = det[..., 2] > 0
        vis = gt[..., 2] > 0
        e = np.linalg.norm(det[..., :2] - gt[..., :2], axis=-1)
        big.append((e[vis & found] > 30).mean())
        out = ~vis & (seq.gt["keypoints_cam"][..., 2] > 0.05)
        hall_frac.append(found[out].mean())
        lost += int((~found.any(1)).sum())
    assert 0.07 < np.mean(big) < 0.15, big
    assert 0.18 < np.mean(hall_frac) < 0.38, hall_frac
    assert lost > 0  # some sequence loses the person for a run of frames


def test_a_partner_height_that_is_not_a_standing_height_is_refused_by_name(body):
    from egomocap.errors import InputError

    seq = make_sequence(SynthSpec(frames=4, seed=7), body)
    with pytest.raises(InputError, match="fit.partner_height 172"):
        Fitter(body, seq.keypoints, seq.cameras, seq.scene, FitConfig(partner_height=172.0))  # cm, not m
    with pytest.raises(InputError, match="fit.wearer_height 5.8"):
        Fitter(body, seq.keypoints, seq.cameras, seq.scene, FitConfig(wearer_height=5.8))  # feet, not m
    from egomocap.run_options import build_config

    with pytest.raises(InputError, match="--wearer-height 170"):
        build_config(None, wearer_height=170.0)
    assert build_config(None, wearer_height=1.8).fit.wearer_height == 1.8


def _hand_sequence(body, **kw):
    spec = SynthSpec(interaction="throw_catch", distance=1.2, frames=10, seed=5, joint_set="mediapipe33+hands",
                     fingers=True, pixel_noise=0.0, dropout=0.0, gross_errors=0.0, hallucinated=0.0,
                     lost_run_chance=0.0, hand_lost=0.0, **kw)
    return make_sequence(spec, body)


def test_fingers_are_fitted_only_with_hand_keypoints_and_a_lost_hand_keeps_its_neighbours_pose(body):
    seq = _hand_sequence(body)
    cfg = FitConfig()
    for s in cfg.stages:
        s.iterations = 5
    assert not Fitter(body, seq.keypoints, seq.cameras, seq.scene, dataclasses.replace(cfg, fingers=False)).fingers
    f = Fitter(body, seq.keypoints, seq.cameras, seq.scene, cfg)
    assert f.fingers and f.v.hand_pose.shape == (10, 30, 3)
    # the right hand lost in frames 3-5: after the data stage it takes its neighbours' pose
    from egomocap.body import joint_sets

    right = [i for i, n in enumerate(joint_sets.names("mediapipe33+hands")) if n.startswith("right_hand_")]
    f.reproj.conf[3:6, right] = 0.0
    with torch.no_grad():
        f.v.hand_pose[:] = torch.linspace(0, 1, 10)[:, None, None] * 0.3
    f.fill_hands()
    torch.testing.assert_close(f.v.hand_pose[3:6, 15:], (torch.tensor([3, 4, 5.0]) / 9 * 0.3)[:, None, None].expand(3, 15, 3))
    torch.testing.assert_close(f.v.hand_pose[4, :15], torch.full((15, 3), 4 / 9 * 0.3))  # the left hand untouched
    # and the fit writes the fingers
    assert "hand_pose" in f.run().params


def test_the_fingers_stage_moves_the_fingers_alone_after_the_methods_stages(body):
    seq = _hand_sequence(body)
    cfg = FitConfig(finger_iterations=5)
    for s in cfg.stages:
        s.iterations = 5
    f = Fitter(body, seq.keypoints, seq.cameras, seq.scene, cfg)
    assert [s.name for s in f.stages()] == ["data", "contact", "temporal", "fingers"]
    without = Fitter(body, seq.keypoints, seq.cameras, seq.scene, dataclasses.replace(cfg, finger_iterations=0))
    assert [s.name for s in without.stages()] == ["data", "contact", "temporal"]
    for st in f.stages()[:-1]:
        f.before_stage(st)
        f.run_stage(st)
    before = {k: t.detach().clone() for k, t in f.v.items()}
    f.before_stage(f.stages()[-1])
    f.run_stage(f.stages()[-1])
    for k, t in before.items():
        if k == "hand_pose":
            assert (f.v[k] - t).abs().max() > 1e-4  # the fingers moved
        else:
            torch.testing.assert_close(f.v[k].detach(), t, rtol=0, atol=0)  # the body, its place and S held
    assert f.history["fingers"] and "hands" in f.history["fingers"][-1]


def test_the_fingers_prior_weighs_each_anatomical_axis(body):
    """One weight per axis equal to the single weight is the same prior; twist and sideways bend
    cost more than flexion under (0.1, 10, 10)."""
    from egomocap.body.anny_hands import anatomical_to_rotvec, hand_prior

    limits, mean = body.hand_limits, body.hand_mean
    local = torch.zeros(1, len(limits), 3)
    local[0, 4, 0] = 0.05  # within every range: only the pull towards the relaxed hand
    pose = mean[None] + anatomical_to_rotvec(limits, local)
    torch.testing.assert_close(hand_prior(pose, limits, mean, (0.1, 0.1, 0.1)), hand_prior(pose, limits, mean, 0.1))
    flexed = hand_prior(pose, limits, mean, (0.1, 10.0, 10.0))
    local = local.roll(1, dims=-1)  # the same angle about the twist axis
    twisted = hand_prior(mean[None] + anatomical_to_rotvec(limits, local), limits, mean, (0.1, 10.0, 10.0))
    torch.testing.assert_close(flexed, torch.tensor([0.1 * 0.05 ** 2]), rtol=1e-4, atol=0)
    assert twisted > 50 * flexed


@pytest.mark.slow
def test_fitted_fingers_follow_the_hand_keypoints(body):
    """Clean keypoints: the fitted fingers are nearer the truth than straight fingers and than
    the prior's relaxed hand on the same bodies, and the body no farther."""
    from egomocap.body.base import BodyParams
    from egomocap.eval.evaluate import evaluate

    seq = _hand_sequence(body)

    def score(r, kc=None):
        kc = r.keypoints_cam if kc is None else kc
        R, t = r.world_from_cam[:, :3, :3], r.world_from_cam[:, :3, 3] / r.scale
        kw = np.einsum("tij,tnj->tni", R, kc) + t[:, None]
        return evaluate({"keypoints_cam": kc, "keypoints_world": kw, "world_from_cam": r.world_from_cam,
                         "scale": r.scale}, seq.gt, seq.spec.image_size)

    straight = Fitter(body, seq.keypoints, seq.cameras, seq.scene, FitConfig(fingers=False)).run()
    p = BodyParams.from_arrays(straight.params)
    p.hand_pose = body.hand_mean[None].expand(len(seq.keypoints), -1, -1).clone()
    with torch.no_grad():
        relaxed = score(straight, body(p, seq.keypoints.joint_set).keypoints.double().numpy())
    fitted = score(Fitter(body, seq.keypoints, seq.cameras, seq.scene, FitConfig()).run())
    straight = score(straight)
    assert fitted["hand_PA-MPJPE"] < 0.85 * straight["hand_PA-MPJPE"]
    assert fitted["hand_PA-MPJPE"] < relaxed["hand_PA-MPJPE"]
    assert fitted["PA-MPJPE"] < straight["PA-MPJPE"] + 5


@pytest.mark.slow
def test_the_face_landmarks_turn_the_fitted_head(body):
    """A greeting at 2 m with face landmarks: the face's stage brings the head's direction nearer
    the truth than the body's nose, eyes and ears alone, and turns only the neck and the head:
    the joints below them are where the body's own fit put them."""
    from egomocap.body import joint_sets
    from egomocap.eval.evaluate import face_metrics

    seq = make_sequence(SynthSpec(interaction="greeting", distance=2.0, frames=16, seed=4, joint_set="mediapipe33",
                                  face=True), body)
    assert seq.gt["face_found"].mean() > 0.5

    def cfg(face):
        c = FitConfig(face=face)
        c.stages = [dataclasses.replace(s, iterations=s.iterations // 3) for s in c.stages]
        return c

    off = Fitter(body, seq.keypoints, seq.cameras, seq.scene, cfg(False)).run()
    f = Fitter(body, seq.keypoints, seq.cameras, seq.scene, cfg(True))
    on = f.run()
    assert [s.name for s in f.stages()][-1] == "face" and "face" in on.history
    e_off, e_on = face_metrics({"face_cam": off.face_cam}, seq.gt), face_metrics({"face_cam": on.face_cam}, seq.gt)
    assert e_on["head_deg_seen"] < e_off["head_deg_seen"] - 1.0
    # (not the shoulders: the neck's skinning weights reach the vertices the shoulder points are regressed from)
    below = joint_sets.part_indices("mediapipe33", "hip", "elbow", "wrist", "knee", "ankle")
    seen = (seq.keypoints.xyc[..., 2] > 0).sum(1) >= 3  # (undetected frames are placed anew before each stage)
    np.testing.assert_allclose(on.keypoints_world[seen][:, below], off.keypoints_world[seen][:, below], atol=1e-5)
    turned = [i for i, n in enumerate(body.pose_joint_names) if n in ("neck01", "head")]
    assert np.abs(on.params["body_pose"][:, turned] - off.params["body_pose"][:, turned]).max() > 0.01
    assert "face" not in on.params  # anny has no face parameters


def test_people_fitted_together_share_one_world_and_each_follows_their_own_keypoints(body):
    from egomocap.fitting.optimise import run_together
    from egomocap.projection import project

    spec = SynthSpec(interaction="greeting", frames=12, seed=2, companions=1, lost_run_chance=0.0)
    seq = make_sequence(spec, body)
    assert seq.gt["companion_keypoints_world"].shape == (1, *seq.gt["keypoints_world"].shape)
    # the companion stands beside the partner, not on them
    gap = np.linalg.norm(seq.gt["companion_joints_world"][0, :, 0] - seq.gt["joints_world"][:, 0], axis=-1)
    assert (gap > 0.6).all()
    cfg = FitConfig()
    cfg.stages = [dataclasses.replace(s, iterations=s.iterations // 4) for s in cfg.stages]
    fitters = [Fitter(body, k, seq.cameras, seq.scene, cfg) for k in [seq.keypoints] + seq.companions]
    run_together(fitters)
    a, b = (f.result() for f in fitters)
    assert a.scale == b.scale and np.array_equal(a.world_from_cam, b.world_from_cam)
    assert len(fitters[0].scale_cues["contact_per_person"]) == 2
    # each body lies on its own person's detections, far from the other's
    for r, own, other in ((a, seq.keypoints, seq.companions[0]), (b, seq.companions[0], seq.keypoints)):
        uv = project(r.keypoints_cam, seq.cameras.K)
        err = lambda k: np.median(np.linalg.norm(uv - k.xyc[..., :2], axis=-1)[k.xyc[..., 2] > 0])  # noqa: E731
        assert err(own) < 15 and err(other) > 60
    # and the two stand on the ground, apart, in the metric world
    feet = lambda r: r.keypoints_world[..., 2].min(1)  # noqa: E731 (the world is +Z up, ground at the fit's)
    assert abs(np.median(feet(a)) - np.median(feet(b))) < 0.1
    assert np.median(np.linalg.norm(a.joints_world[:, 0, :2] - b.joints_world[:, 0, :2], axis=-1)) > 0.5


def test_the_detectors_3d_bones_sit_a_seated_partner_down(body):
    """A partner seated on a bench, seen from the front: the 2D is explained as well by a body
    standing lower (the thighs point at the camera), and without the detector's 3D the fit stands
    (docs/decisions.md, *Sitting, leaning, steps*). With BlazePose-like 3D points (here the truth's,
    3 cm of noise) the 3D start and the bones term put the thighs where they are."""
    seq = make_sequence(SynthSpec(interaction="sitting", distance=2.0, frames=30, seed=901, joint_set="mediapipe33"),
                        body)
    kc = seq.gt["keypoints_cam"]
    rng = np.random.default_rng(0)
    p3 = kc - kc[:, [23, 24]].mean(1, keepdims=True) + rng.normal(0, 0.03, kc.shape)
    seq.keypoints.pose3d = np.concatenate([p3, np.ones(kc.shape[:2] + (1,))], -1)
    seated = (seq.gt["contact_label"] >= 0) & (seq.keypoints.xyc[:, [23, 24, 25, 26], 2] > 0).all(1)
    assert seated.sum() >= 8

    def thigh_error(r):
        def d(P):
            v = P[:, [25, 26]] - P[:, [23, 24]]
            return v / np.linalg.norm(v, axis=-1, keepdims=True)
        return float(np.median(np.degrees(np.arccos(np.clip((d(r.keypoints_cam) * d(kc)).sum(-1), -1, 1)))[seated]))

    off = FitConfig(method="em", w_bones3d=0.0)
    without = thigh_error(Fitter(body, seq.keypoints, seq.cameras, seq.scene, off).run())
    f = Fitter(body, seq.keypoints, seq.cameras, seq.scene, FitConfig(method="em"))
    assert [s.name for s in f.stages()][:2] == ["pose3d", "data"]
    with_3d = thigh_error(f.run())
    assert without > 60 and with_3d < 25, (without, with_3d)
