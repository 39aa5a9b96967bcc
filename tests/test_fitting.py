"""Energy terms, gradients, the stage schedule, and scale recovery on synthetic sequences."""
import dataclasses

import numpy as np
import pytest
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


def test_stage_schedule_freezes_and_frees_what_the_paper_says(body):
    seq = make_sequence(SynthSpec(frames=6, seed=3), body)
    f = Fitter(body, seq.keypoints, seq.cameras, seq.scene, FitConfig(method="full"))
    st = {s.name: s for s in f.stages()}
    assert list(st) == ["data", "contact", "temporal"]
    assert "log_scale" not in f.trainable(st["data"]) and "cam_rot" not in f.trainable(st["data"])
    assert "log_scale" in f.trainable(st["contact"]) and "cam_rot" not in f.trainable(st["contact"])
    assert {"log_scale", "cam_rot", "cam_t"} <= set(f.trainable(st["temporal"]))
    assert METHODS["em"] == ("data",) and METHODS["em+et"] == ("data", "temporal")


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


@pytest.mark.parametrize("scale", [0.3, 4.0])
def test_full_method_recovers_scale(body, scale):
    spec = SynthSpec(interaction="touring", distance=1.5, frames=16, scene_scale=scale, seed=11)
    seq = make_sequence(spec, body)
    cfg = FitConfig(method="full")
    for s in cfg.stages:
        s.iterations = {"data": 150, "contact": 100, "temporal": 60}[s.name]
    r = Fitter(body, seq.keypoints, seq.cameras, seq.scene, cfg).run()
    em = Fitter(body, seq.keypoints, seq.cameras, seq.scene, dataclasses.replace(cfg, method="em"))
    assert em.v["log_scale"].item() == 0.0  # em cannot recover S: it stays 1
    assert abs(r.scale / scale - 1) < 0.03, r.scale


def test_high_camera_scale_is_found_from_ground_contact(body):
    """A camera 2.1 m up: the eye-height guess of S is 27% off and leaves the feet ~0.5 m from
    the ground, where the contact term is flat; the ground-contact start recovers S."""
    spec = SynthSpec(interaction="touring", distance=2.0, frames=16, scene_scale=0.5, seed=3, eye_height=2.1)
    seq = make_sequence(spec, body)
    cfg = FitConfig(method="em+ec")
    for s in cfg.stages:
        s.iterations = {"data": 150, "contact": 100, "temporal": 60}[s.name]
    f = Fitter(body, seq.keypoints, seq.cameras, seq.scene, cfg)
    r = f.run()
    assert f.scale_init is not None and abs(f.scale_init / 0.5 - 1) < 0.15, f.scale_init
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
