"""The rendered world's motions: the wearer's head (synth/wearer.py) and the partner moved by
real motion capture (synth/mocap.py), whose planted feet must stay planted."""

import numpy as np
import pytest
import torch

from egomocap.scene.rotation import PIVOT_IN_CAMERA
from egomocap.synth.sequence import SynthSpec, make_sequence


@pytest.fixture(scope="module")
def body():
    from egomocap.body.anny_body import AnnyBody

    return AnnyBody(torch.float32)


def _yaw_of(w2c: np.ndarray) -> np.ndarray:
    f = w2c[:, :3, 2]  # the optical axis in the world
    return np.unwrap(np.arctan2(f[:, 1], f[:, 0]))


def test_turning_head_is_fast_bounded_and_swings_the_eyes_about_the_neck(body):
    spec = SynthSpec(interaction="greeting", frames=60, fps=30.0, seed=3, wearer="turning")
    gt = make_sequence(spec, body).gt
    w2c = gt["world_from_cam"]
    yaw = _yaw_of(w2c)
    turned = np.degrees(np.ptp(yaw))
    speed = np.degrees(np.abs(np.diff(yaw))).max() * spec.fps
    assert 20 < turned <= 2 * 60 + 15  # it turns, within +-60 deg of the partner's direction (who moves)
    assert speed <= 300 * 1.25  # saccade-like, capped (plus the gaze following the partner)
    # the pivot, not the eye, stays put: the camera centre minus its offset from the neck
    pivot = w2c[:, :3, 3] + np.einsum("tij,j->ti", w2c[:, :3, :3], PIVOT_IN_CAMERA)
    eyes = w2c[:, :3, 3]
    assert np.ptp(pivot[:, :2], axis=0).max() < 0.03  # the 1 cm sway
    assert np.ptp(eyes[:, :2], axis=0).max() > 0.05  # the eyes swing with the turn
    assert abs(np.median(eyes[:, 2]) - gt["wearer_eye_height"]) < 0.05


def test_walk_stop_look_stands_in_the_middle_third(body):
    spec = SynthSpec(interaction="touring", distance=2.5, frames=60, fps=10.0, seed=4, wearer="walk_stop_look")
    c = make_sequence(spec, body).gt["world_from_cam"][:, :3, 3]
    step = np.linalg.norm(np.diff(c[:, :2], axis=0), axis=1)
    assert np.median(step[:18]) > 0.09 and np.median(step[-18:]) > 0.09  # 1.2 m/s at 10 fps
    assert np.median(step[22:38]) < 0.03  # standing, the head turning
    yaw = _yaw_of(make_sequence(spec, body).gt["world_from_cam"])
    assert np.degrees(np.ptp(yaw[22:38])) > 15


def test_an_orbiting_wearer_walks_round_the_partner_loop_after_loop_looking_at_them(body):
    spec = SynthSpec(interaction="greeting", distance=2.5, frames=400, fps=10.0, seed=6, wearer="orbiting")
    gt = make_sequence(spec, body).gt
    w2c, root = gt["world_from_cam"], gt["joints_world"][:, 0]
    c = w2c[:, :3, 3]
    r = np.linalg.norm(c[:, :2] - root[:, :2].mean(0), axis=1)
    assert np.ptp(r) < 0.5 and 2.0 < np.median(r) < 3.0  # a circle round the partner, at the distance
    around = np.unwrap(np.arctan2(*(c[:, :2] - root[:, :2].mean(0)).T[::-1]))
    assert abs(np.degrees(around[-1] - around[0])) > 360  # more than one loop in 40 s
    step = np.linalg.norm(np.diff(c[:, :2], axis=0), axis=1)
    assert 0.04 < np.median(step) < 0.08  # a slow walk, 0.6 m/s at 10 fps
    to_partner = root - c
    cos = (w2c[:, :3, 2] * to_partner).sum(1) / np.linalg.norm(to_partner, axis=1)
    assert np.median(cos) > 0.95  # the gaze on the partner


def test_sitting_wearer_is_lower(body):
    stand = make_sequence(SynthSpec(frames=10, seed=5, wearer="standing"), body).gt
    sit = make_sequence(SynthSpec(frames=10, seed=5, wearer="sitting"), body).gt
    ratio = np.median(sit["world_from_cam"][:, 2, 3]) / np.median(stand["world_from_cam"][:, 2, 3])
    assert 0.65 < ratio < 0.8


def test_unknown_wearer_motion_is_refused(body):
    with pytest.raises(ValueError, match="unknown wearer motion 'moonwalk'"):
        make_sequence(SynthSpec(frames=5, wearer="moonwalk"), body)


def test_stance_slide_metric():
    from egomocap.eval.metrics import stance_slide

    T = 20
    planted = np.zeros((T, 1, 3))
    sliding = np.zeros((T, 1, 3))
    sliding[:, 0, 0] = 0.03 * np.arange(T)  # 30 mm per frame along the ground
    assert stance_slide(planted) == pytest.approx(0.0)
    assert stance_slide(sliding) == pytest.approx(30.0)
    swing = sliding.copy()
    swing[::2, 0, 2] = 0.2  # every other frame in the air: never planted in two frames in a row
    assert np.isnan(stance_slide(swing))


def test_bvh_position_channels_are_local_positions(tmp_path):
    """A joint with position channels is placed at them, not at OFFSET plus them (the shared BNC
    clips write every joint's offset into its position channels)."""
    from egomocap.export.bvh import read_bvh

    text = """HIERARCHY
ROOT Hips
{
  OFFSET 0 90 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Spine
  {
    OFFSET 0 20 0
    CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 10 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.033333
0 90 0 0 0 0 0 20 0 0 0 0
5 91 0 0 0 0 0 20 0 0 0 0
"""
    (tmp_path / "two.bvh").write_text(text)
    p = read_bvh(tmp_path / "two.bvh").positions()
    np.testing.assert_allclose(p[:, 0], [[0, 90, 0], [5, 91, 0]])
    np.testing.assert_allclose(p[:, 1] - p[:, 0], [[0, 20, 0], [0, 20, 0]])  # one bone, not doubled


@pytest.mark.parametrize("interaction", ["touring", "jogging"])
def test_mocap_partner_keeps_planted_feet_planted(body, interaction):
    """Issue 18: the truth's feet in stance slide under 20 mm/frame (median) with the shared BNC
    walks and runs; the procedural gait, which has no foot locking, slides far more."""
    from conftest import shared
    from egomocap.body import joint_sets
    from egomocap.eval.evaluate import FOOT_PARTS
    from egomocap.eval.metrics import stance_slide

    folder = shared("mocap/bandai1")
    feet = joint_sets.part_indices("body25", *FOOT_PARTS)
    spec = SynthSpec(interaction=interaction, distance=2.5, frames=30, seed=1, joint_set="body25")
    mocap = make_sequence(SynthSpec(**{**spec.__dict__, "motions": str(folder)}), body).gt
    procedural = make_sequence(spec, body).gt
    assert str(mocap["motion_source"]).endswith("at 10 fps")
    slide = stance_slide(mocap["keypoints_world"][:, feet])
    assert slide < 20.0
    assert stance_slide(procedural["keypoints_world"][:, feet]) > 2 * slide
    pelvis = mocap["joints_world"][:, 0]
    travel = pelvis[-1] - pelvis[0]
    assert travel[1] > 2.0 and abs(travel[0]) < 0.5  # along +Y beside the wearer
    assert abs(np.median(pelvis[:, 0]) - 2.5) < 0.3
    assert mocap["vertices_world"][..., 2].min() > -0.01  # on the ground, not under it
    from scipy.spatial.transform import Rotation

    facing = Rotation.from_rotvec(mocap["global_orient_world"]).apply([0, -1.0, 0])  # anny faces -Y at rest
    assert np.median(facing[:, 1]) > 0.8  # walking forwards, the way the wearer goes


def test_mocap_greeting_faces_the_wearer(body):
    from conftest import shared

    folder = shared("mocap/bandai1")
    gt = make_sequence(SynthSpec(interaction="greeting", distance=2.0, frames=20, seed=2, motions=str(folder)),
                       body).gt
    assert "bow" in str(gt["motion_source"]) or "bye" in str(gt["motion_source"])
    pelvis = gt["joints_world"][:, 0]
    assert np.linalg.norm(pelvis[:, :2].mean(0) - [0, 2.0]) < 0.3
    from scipy.spatial.transform import Rotation

    facing = Rotation.from_rotvec(gt["global_orient_world"][0]).apply([0, -1.0, 0])  # anny faces -Y
    assert facing[1] < -0.8  # towards the wearer at the origin


def test_mocap_folder_without_matching_clips_names_the_folder(body, tmp_path):
    from egomocap.errors import InputError

    (tmp_path / "cartwheel_001.bvh").write_text("HIERARCHY\n")
    with pytest.raises(InputError, match=f"{tmp_path}: no BVH clip for touring"):
        make_sequence(SynthSpec(interaction="touring", frames=5, motions=str(tmp_path)), body)


def test_clips_without_action_names_are_sorted_by_how_they_move(tmp_path):
    """A folder named like CMU's (02_01.bvh): walks, runs and standing actions told apart by the
    speed of the skeleton in statures per second, whatever the clip's units."""
    import shutil

    from conftest import shared
    from egomocap.synth.mocap import clips_for

    src = shared("mocap/bandai1")
    for k, name in enumerate(["walk_normal_001", "run_feminine_001", "bow_normal_001", "call_normal_001"]):
        shutil.copy(src / f"dataset-1_{name}.bvh", tmp_path / f"02_{k:02d}.bvh")
    assert [p.name for p in clips_for(tmp_path, "touring")] == ["02_00.bvh"]
    assert [p.name for p in clips_for(tmp_path, "jogging")] == ["02_01.bvh"]
    assert [p.name for p in clips_for(tmp_path, "greeting")] == ["02_02.bvh", "02_03.bvh"]
    # named clips are taken by their names, and a name for another action keeps content out
    shutil.copy(src / "dataset-1_walk_normal_001.bvh", tmp_path / "02_09_walk.bvh")
    assert [p.name for p in clips_for(tmp_path, "touring")] == ["02_09_walk.bvh"]


def test_moving_fingers_leave_the_body_and_its_detections_as_they_were(body):
    spec = SynthSpec(interaction="throw_catch", frames=20, seed=4)
    plain = make_sequence(spec, body)
    moving = make_sequence(SynthSpec(interaction="throw_catch", frames=20, seed=4, fingers=True), body)
    # the same detections: the same confidences, the same points but the wrists (whose regressed
    # points take in vertices the fingers move), those within a pixel
    np.testing.assert_array_equal(plain.keypoints.xyc[..., 2], moving.keypoints.xyc[..., 2])
    from egomocap.body import joint_sets

    wrists = joint_sets.part_indices("body25", "wrist")
    others = [i for i in range(plain.keypoints.xyc.shape[1]) if i not in wrists]
    np.testing.assert_array_equal(plain.keypoints.xyc[:, others], moving.keypoints.xyc[:, others])
    assert np.abs(plain.keypoints.xyc[:, wrists] - moving.keypoints.xyc[:, wrists]).max() < 1.0
    assert "hand_pose" not in plain.gt and moving.gt["hand_pose"].shape == (20, 30, 3)
    # the right hand holds the ball, then opens at the release: its curl changes over the throw
    from egomocap.body.anny_hands import HAND_BONES

    F = torch.stack([lim.frame for lim in body.hand_limits]).double().numpy()
    flex = np.einsum("hij,thj->thi", F, moving.gt["hand_pose"])[..., 0]
    right_middle = flex[:, HAND_BONES.index("finger3-2.R")]
    assert right_middle.max() > 0.5 and right_middle.min() < 0.15


def test_hand_detections_lose_each_hand_in_runs_and_scale_errors_to_the_hand(body):
    from egomocap.body import joint_sets

    spec = SynthSpec(interaction="greeting", distance=2.0, frames=40, seed=6, joint_set="mediapipe33+hands",
                     fingers=True, hand_lost=0.25, dropout=0.0, lost_run_chance=0.0, gross_errors=0.0,
                     hallucinated=0.0)
    seq = make_sequence(spec, body)
    names = joint_sets.names(spec.joint_set)
    c = seq.keypoints.xyc[..., 2]
    true = seq.gt["keypoints_2d"]
    for side in ("left", "right"):
        h = [i for i, n in enumerate(names) if n.startswith(f"{side}_hand_")]
        seen = (true[:, h, 2] > 0).all(1)
        lost = seen & (c[:, h] == 0).all(1)
        assert 0.15 < lost.sum() / seen.sum() < 0.6
    # the noise on a hand's points is a few percent of the hand, far less than the body's pixels
    h = [i for i, n in enumerate(names) if n.startswith("right_hand_")]
    ok = c[:, h] > 0
    err = np.linalg.norm(seq.keypoints.xyc[:, h, :2] - true[:, h, :2], axis=-1)[ok]
    length = np.linalg.norm(true[:, names.index("right_hand_f3_tip"), :2] - true[:, names.index("right_hand_wrist"), :2],
                            axis=-1)
    assert np.median(err) < 0.1 * np.median(length)
