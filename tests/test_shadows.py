"""The sun of the rendered scene (synth/shadows.py): the people's shadows fall on the ground, away from the sun."""

import numpy as np
import pytest
import torch

from egomocap.synth.shadows import SHADE, on_ground, shadow_mask, sun_towards


def test_vertices_go_along_the_rays_onto_the_ground():
    sun = sun_towards(np.random.default_rng(0))
    assert np.isclose(np.linalg.norm(sun), 1) and np.degrees(np.arcsin(sun[2])) >= 35
    v = np.array([[0.0, 0, 1.7], [1.0, 2, 0.0], [0.5, 0.5, -0.1]])
    g = on_ground(v, sun)
    assert np.allclose(g[:2, 2], 0) and np.allclose(g[1], v[1]) and np.allclose(g[2], v[2])
    away = (g[0] - v[0])[:2]
    assert away @ sun[:2] < 0  # cast away from the sun
    assert np.isclose(np.linalg.norm(away), 1.7 / np.tan(np.arcsin(sun[2])))


def test_shadow_only_where_its_ground_is_seen():
    shadow_z = np.array([[2.0, 2.0, np.inf], [5.0, 5.0, 5.0]])
    scene_z = np.array([[2.005, 1.2, 2.0], [5.0, np.inf, 4.0]])  # a crate in front at [0, 1] and [1, 2]
    assert shadow_mask(shadow_z, scene_z).tolist() == [[True, False, False], [True, False, False]]


def test_rendered_shadow_darkens_the_ground_by_the_shade(tmp_path):
    """The frame equals the scene render where no one and no shadow is, and is SHADE of it over a
    patch of ground (hundreds of pixels, all below the horizon)."""
    import cv2

    from egomocap.body.anny_body import AnnyBody
    from egomocap.synth.render_frames import render_sequence, scene_for
    from egomocap.synth.sequence import SynthSpec, make_sequence
    from egomocap.synth.textured_scene import render

    body = AnnyBody(torch.float32)
    spec = SynthSpec(interaction="greeting", distance=3.5, frames=1, seed=6)
    seq = make_sequence(spec, body)
    render_sequence(seq.gt, body, spec.image_size, tmp_path / "rgb", seed=6)
    img = cv2.imread(str(tmp_path / "rgb" / "000000.png")).astype(float)
    bg = render(scene_for(seq.gt, 6), seq.gt["world_from_cam"][0], seq.gt["K"], spec.image_size).astype(float)
    same = (np.abs(img - bg) < 1).all(-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(bg > 30, img / bg, np.nan).mean(-1)
    shaded = np.abs(ratio - SHADE) < 0.03
    assert same.mean() > 0.7 and shaded.sum() > 200, (same.mean(), shaded.sum())
    ys, xs = np.nonzero(shaded)
    assert ys.min() > spec.image_size[1] * 0.3
