"""Other people in the rendered sequences (synth/crowd.py): where they walk, that they leave the
partner's sequence as it was, and the silhouettes the crowd benchmark scores against."""

import dataclasses

import numpy as np
import pytest
import torch

from egomocap.synth.crowd import CLEAR_OF_PARTNER_M, CLEAR_OF_WEARER_M
from egomocap.synth.sequence import SynthSpec, make_sequence


@pytest.fixture(scope="module")
def body():
    from egomocap.body.anny_body import AnnyBody

    return AnnyBody(torch.float32)


def test_crowd_keeps_clear_stands_on_the_ground_and_leaves_the_partner_as_it_was(body):
    spec = SynthSpec(interaction="touring", distance=2.5, frames=12, seed=3, distractors=5)
    seq = make_sequence(spec, body)
    alone = make_sequence(dataclasses.replace(spec, distractors=0), body)
    for k in ("keypoints_world", "world_from_cam", "keypoints_2d"):
        np.testing.assert_array_equal(seq.gt[k], alone.gt[k])
    np.testing.assert_array_equal(seq.keypoints.xyc, alone.keypoints.xyc)
    assert "distractor_joints_world" not in alone.gt and not alone.crowd
    J = seq.gt["distractor_joints_world"]
    assert J.shape[:2] == (5, 12) and len(seq.crowd_vertices) == 5
    eye = seq.gt["world_from_cam"][:, :2, 3]
    partner = seq.gt["joints_world"][:, 0, :2]
    for k, (d, v) in enumerate(zip(seq.crowd, seq.crowd_vertices)):
        root = J[k, :, 0, :2]
        # the eye sits up to ~10 cm off the neck's pivot; the pelvis a few cm off the root path
        assert np.linalg.norm(root - eye, axis=1).min() > CLEAR_OF_WEARER_M - 0.15
        assert np.linalg.norm(root - partner, axis=1).min() > CLEAR_OF_PARTNER_M - 0.15
        assert np.abs(v[:, :, 2].min(1)).max() < 0.03  # a sole on the ground in every frame
        travel = np.linalg.norm(root[-1] - root[0])
        assert (travel > 0.5) if d.walking else (travel < 0.1)
    # a distractor's draw is its own: adding people leaves the first ones where they were
    more = make_sequence(dataclasses.replace(spec, distractors=6), body)
    np.testing.assert_allclose(more.gt["distractor_joints_world"][:5], J, atol=1e-6)


def test_people_npz_counts_each_persons_silhouette_and_what_is_in_front(body, tmp_path):
    from egomocap.synth.render_frames import render_sequence

    # small frames: the scene is ray-cast per pixel
    spec = SynthSpec(interaction="greeting", distance=2.5, frames=4, seed=7, distractors=4, image_size=(160, 90),
                     focal=105.0)
    seq = make_sequence(spec, body)
    render_sequence(seq.gt, body.faces.numpy(), spec.image_size, tmp_path / "rgb", seed=spec.seed, crowd=seq.crowd,
                    crowd_vertices=seq.crowd_vertices, people=tmp_path / "people.npz")
    z = np.load(tmp_path / "people.npz")
    sil, vis = z["silhouette_px"], z["visible_px"]
    assert sil.shape == (5, 4) and (vis <= sil).all()
    assert (sil[0] > 100).all()  # the camera looks at the partner
    seen = sil > 0
    assert np.isfinite(z["silhouette_box"][seen]).all() and np.isnan(z["silhouette_box"][~seen]).all()
    b = z["visible_box"][vis > 0]
    assert (b[:, 2] > b[:, 0]).all() and (b[:, 3] > b[:, 1]).all()
    # rendered alone, the partner's silhouette is the same; what the crowd hides is what is gone
    render_sequence(seq.gt, body.faces.numpy(), spec.image_size, tmp_path / "alone", seed=spec.seed,
                    people=tmp_path / "alone.npz")
    a = np.load(tmp_path / "alone.npz")
    assert a["silhouette_px"].shape == (1, 4)
    np.testing.assert_array_equal(a["silhouette_px"][0], sil[0])
    assert (a["visible_px"][0] >= vis[0]).all()
