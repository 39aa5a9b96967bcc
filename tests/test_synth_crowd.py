"""Other people in the rendered sequences (synth/crowd.py): where they walk, that they leave the
partner's sequence as it was, and the silhouettes the crowd benchmark scores against."""

import dataclasses
import json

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
    render_sequence(seq.gt, body, spec.image_size, tmp_path / "rgb", seed=spec.seed, crowd=seq.crowd,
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
    render_sequence(seq.gt, body, spec.image_size, tmp_path / "alone", seed=spec.seed,
                    people=tmp_path / "alone.npz")
    a = np.load(tmp_path / "alone.npz")
    assert a["silhouette_px"].shape == (1, 4)
    np.testing.assert_array_equal(a["silhouette_px"][0], sil[0])
    assert (a["visible_px"][0] >= vis[0]).all()


def test_on_whom_and_score_count_frames_on_the_partner_and_switches():
    from egomocap.eval.crowd import NO_DETECTION, NOBODY, on_whom, score

    boxes = np.array([[100.0, 50, 200, 300], [400, 60, 480, 280], [np.nan] * 4])
    kp = np.zeros((33, 3))
    kp[:, 2] = 1.0
    kp[:, 0], kp[:, 1] = np.linspace(105, 195, 33), np.linspace(60, 290, 33)
    assert on_whom(kp, boxes) == 0
    kp[:, 0] += 300
    assert on_whom(kp, boxes) == 1
    kp[:, 0] += 600
    assert on_whom(kp, boxes) == NOBODY and on_whom(None, boxes) == NO_DETECTION
    s = score([0, 0, NO_DETECTION, 1, 0, NOBODY], np.array([1, 1, 1, 1, 0, 1], bool))
    assert s == {"visible": 5, "on_partner": 2, "given_visible": 4, "switches": 3}


@pytest.mark.slow
def test_detect_stays_on_the_partner_among_walkers_at_least_as_often_as_plain_mediapipe(tmp_path):
    """The crowd benchmark's first sequence (benchmarks/detect_crowd.py: greeting at 2.5 m, three
    others). Measured 29 of 30 visible frames on the partner, plain MediaPipe 28, when the people
    were drawn in two tones; dressed and in the sun (session 25), 24 and 24: the people scan does
    not find the partner, 60 px wide in dark clothes, in the first four frames, where plain
    MediaPipe follows a walker in front (issue 17), and two frames later both take the walker
    beside the partner, who is cut by the frame's edge."""
    import cv2
    import mediapipe as mp

    from egomocap.config import RunConfig
    from egomocap.eval.crowd import on_whom, partner_visible, score
    from egomocap.keypoints.mediapipe_detector import landmarks_to_pixels
    from egomocap.stages import Inputs, run_stages
    from egomocap.synth.run_folder import write_synthetic_run
    from egomocap.types import Keypoints2D
    from egomocap.workspace import Workspace

    spec = SynthSpec(interaction="greeting", distance=2.5, frames=30, seed=600, distractors=3)
    syn, _ = write_synthetic_run(tmp_path / "syn", spec, render=True)
    people = dict(np.load(syn.root / "people.npz"))
    vis, boxes = partner_visible(people), people["silhouette_box"]
    cfg = RunConfig()
    cfg.video.fps = None
    run = Workspace(tmp_path / "run")
    run_stages(run, cfg, Inputs(video=syn.root / "rgb", source_fps=spec.fps), until="detect")
    kps = Keypoints2D.load(run.keypoints_npz)
    product = score([on_whom(kps.xyc[t], boxes[:, t]) for t in range(spec.frames)], vis)
    labels = []
    with mp.solutions.pose.Pose(static_image_mode=False, model_complexity=1) as pose:
        for t, p in enumerate(sorted((syn.root / "rgb").glob("*.png"))):
            rgb = cv2.cvtColor(cv2.imread(str(p)), cv2.COLOR_BGR2RGB)
            r = pose.process(rgb)
            kp = None if r.pose_landmarks is None else landmarks_to_pixels(r.pose_landmarks, *spec.image_size)
            labels.append(on_whom(kp, boxes[:, t]))
    plain = score(labels, vis)
    print("product", product, "plain", plain)
    assert product["visible"] >= 25
    assert product["on_partner"] >= plain["on_partner"]
    assert product["on_partner"] >= 0.8 * product["visible"]
    assert product["on_partner"] >= 0.9 * product["given_visible"]


@pytest.mark.slow
def test_a_partner_alone_in_view_whom_plain_misses_is_found_by_the_crop(tmp_path):
    """The pipeline bench's greeting at 3.5 m through photographs (the partner in shorts, alone):
    plain Holistic missed them in frames 0-5 and 13 of 30 where the people scan had them; the
    crop round the scan's box now runs with one track too (it ran only among several: 23 of 30)."""
    from conftest import shared
    from egomocap.config import RunConfig
    from egomocap.eval.crowd import on_whom
    from egomocap.stages import Inputs, run_stages
    from egomocap.synth.pipeline_bench import pipeline_suite
    from egomocap.synth.run_folder import write_synthetic_run
    from egomocap.types import Keypoints2D
    from egomocap.workspace import Workspace

    spec = pipeline_suite(motions=shared("mocap/bandai1"), scene_photos=shared("sfm/sacre_coeur"))[2]
    assert (spec.interaction, spec.distance) == ("greeting", 3.5)
    syn, _ = write_synthetic_run(tmp_path / "syn", spec, render=True)
    boxes = np.load(syn.root / "people.npz")["silhouette_box"]
    cfg = RunConfig()
    cfg.video.fps = None
    run = Workspace(tmp_path / "run")
    run_stages(run, cfg, Inputs(video=syn.root / "rgb", source_fps=spec.fps), until="detect")
    info = json.loads((run.root / "keypoints_tracks.json").read_text())
    kps = Keypoints2D.load(run.keypoints_npz)
    on = [on_whom(kps.xyc[t], boxes[:, t]) for t in range(spec.frames)]
    print(info["source_per_frame"], on)
    assert info["plain_detected"] <= spec.frames - 3  # plain misses the partner in several frames
    assert on == [0] * spec.frames and "crop" in info["source_per_frame"]
