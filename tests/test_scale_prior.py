"""The wearer's eye height as a cue to S: camera height, the eye height, the fusion with the body cue."""
import math

import numpy as np
import pytest
import torch

from egomocap.body.anny_body import AnnyBody
from egomocap.fitting import scale_prior
from egomocap.synth.population import sample_eye_height
from egomocap.synth.sequence import SynthSpec
from egomocap.types import CameraTrack, SceneMesh


def _cameras(heights) -> CameraTrack:
    w = np.tile(np.eye(4), (len(heights), 1, 1))
    w[:, 2, 3] = heights
    return CameraTrack(world_from_cam=w, K=np.array([[500.0, 0, 320], [0, 500, 180], [0, 0, 1]]),
                       registered=np.ones(len(heights), bool), frame_indices=np.arange(len(heights)),
                       image_size=(640, 360))


def test_camera_height_is_the_median_height_above_the_ground_plane():
    scene = SceneMesh(vertices=np.zeros((3, 3)), faces=np.array([[0, 1, 2]]),
                      ground=np.array([0.0, 0.0, 1.0, 0.5]))  # the plane z = -0.5
    assert scale_prior.camera_height(_cameras([1.0, 1.2, 5.0]), scene) == pytest.approx(1.7)
    assert scale_prior.camera_height(_cameras([1.0]), SceneMesh(vertices=np.zeros((3, 3)), faces=np.array([[0, 1, 2]]))) is None
    assert scale_prior.camera_height(_cameras([-2.0]), scene) is None  # cameras under the ground


def test_eye_height_of_a_given_wearer_and_of_the_population():
    e, sd = scale_prior.eye_height(1.80)
    assert e == pytest.approx(0.936 * 1.80) and sd == scale_prior.GIVEN_LOG_SD
    e, sd = scale_prior.eye_height(None)
    assert 1.55 < e < 1.60 and sd == scale_prior.POPULATION_LOG_SD


def test_fuse_weighs_by_variance_and_falls_back_on_the_body_when_the_cues_disagree():
    S, p = scale_prior.fuse(2.0, 0.05, 2.0 * math.exp(0.02), 0.05)
    assert p > 0.9 and S == pytest.approx(2.0 * math.exp(p * 0.01))  # equal spreads: half-way in log
    S, p = scale_prior.fuse(2.0, 0.03, 2.0 * math.exp(0.02), 0.06)
    assert S == pytest.approx(2.0 * math.exp(p * 0.02 * 0.2))  # weights 1/0.03^2 : 1/0.06^2 = 4 : 1
    ps = [scale_prior.fuse(2.0, 0.06, 2.0 * math.exp(d), 0.057)[1] for d in (0.0, 0.1, 0.2, 0.3, 0.6)]
    assert ps == sorted(ps, reverse=True) and ps[1] > 0.8 and ps[3] < 0.2 and ps[4] < 1e-6, ps
    S, p = scale_prior.fuse(2.0, 0.06, 2.0 * math.exp(-0.35), 0.057)  # a chest camera, 30% low
    assert p < 0.05 and abs(S / 2.0 - 1) < 0.01
    assert scale_prior.body_cue_log_sd(1.7) < scale_prior.body_cue_log_sd(None)


def test_shape_with_stature_reaches_the_target_stature():
    body = AnnyBody(torch.float32)
    z0 = torch.zeros(1, 6)
    H0 = float(body.stature(z0)[0])
    for target in (0.95 * H0, 1.08 * H0):
        z = scale_prior.shape_with_stature(body, z0, target)
        assert float(body.stature(z)[0]) == pytest.approx(target, abs=2e-3)
        assert z.shape == z0.shape and not z.requires_grad


def test_synthetic_wearers_are_drawn_adults_and_deterministic():
    eyes = np.array([SynthSpec(seed=s).wearer_eye_height() for s in range(40)])
    assert 1.50 < eyes.mean() < 1.65 and 0.04 < eyes.std() < 0.15 and eyes.min() > 1.25, eyes
    assert SynthSpec(seed=3).wearer_eye_height() == SynthSpec(seed=3).wearer_eye_height()
    assert SynthSpec(seed=3, eye_height=2.1).wearer_eye_height() == 2.1
    assert sample_eye_height(np.random.default_rng(0)) == sample_eye_height(np.random.default_rng(0))


def test_body_cues_of_several_people_combine_by_variance():
    S, sd = scale_prior.combine_body_cues([(0.5, 0.06), (0.5 * math.exp(0.1), 0.06)])
    assert S == pytest.approx(0.5 * math.exp(0.05)) and sd == pytest.approx(0.06 / math.sqrt(2))
    # a person of given height (sd 0.02) outweighs one of unknown height nine to one
    S, sd = scale_prior.combine_body_cues([(1.0, 0.02), (math.exp(0.1), 0.06)])
    assert math.log(S) == pytest.approx(0.01) and sd == pytest.approx((0.02 ** -2 + 0.06 ** -2) ** -0.5)
    assert scale_prior.combine_body_cues([(0.7, 0.05)]) == (0.7, 0.05)  # one person: their cue as it is
