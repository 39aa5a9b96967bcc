"""The fit's world check: an upright partner on the ground and a camera at a person's height pass;
the upside-down world of a wrong SfM, a floating body and a buried camera do not."""

import numpy as np

from egomocap.body import joint_sets
from egomocap.fitting.plausibility import check_world

NAMES = joint_sets.names("mediapipe33")


def _standing(T=10, x0=2.0):
    """mediapipe33 keypoints of a person standing at (x0, 0) on z = 0: ankles 8 cm, hips 0.9, shoulders 1.4."""
    kw = np.zeros((T, len(NAMES), 3))
    for side, y in (("left", 0.15), ("right", -0.15)):
        for part, z in (("ankle", 0.08), ("knee", 0.5), ("hip", 0.9), ("shoulder", 1.4), ("heel", 0.03)):
            kw[:, NAMES.index(f"{side}_{part}")] = [x0, y, z]
    kw[:, NAMES.index("nose")] = [x0, 0, 1.6]
    return kw


def test_an_upright_partner_on_the_ground_passes():
    T = 10
    cams = np.c_[np.zeros(T), np.zeros(T), np.full(T, 1.6)]
    w = check_world(_standing(T), "mediapipe33+hands", np.ones(T, bool), np.array([0, 0, 1.0, 0]), cams)
    assert w["ok"] and w["problems"] == [] and w["tilt_deg"] < 1 and abs(w["foot_offset_m"]) < 0.01
    assert w["camera_height_m"] == 1.6


def test_the_upside_down_world_of_a_pan_is_caught():
    T = 10
    kw = _standing(T)
    kw[..., 2] = 3.0 - kw[..., 2]  # the partner hangs head down, 3 m up, above the camera
    cams = np.c_[np.zeros(T), np.zeros(T), np.full(T, 1.6)]
    w = check_world(kw, "mediapipe33", np.ones(T, bool), np.array([0, 0, 1.0, 0]), cams)
    assert not w["ok"] and w["tilt_deg"] > 170
    assert any("upside down" in p for p in w["problems"]) and any("above the ground" in p for p in w["problems"])


def test_floating_feet_and_a_camera_under_the_ground_are_named():
    T = 10
    kw = _standing(T)
    kw[..., 2] += 0.3
    cams = np.c_[np.zeros(T), np.zeros(T), np.full(T, -0.5)]
    w = check_world(kw, "mediapipe33", np.ones(T, bool), np.array([0, 0, 1.0, 0]), cams)
    assert not w["ok"] and w["foot_offset_m"] == 0.3
    assert any("0.30 m above the ground" in p for p in w["problems"])
    assert any("camera is -0.50 m under the ground" in p for p in w["problems"])


def test_only_detected_frames_count_and_a_ground_that_is_not_z_is_used():
    T = 10
    kw = _standing(T)
    kw[5:] = kw[5:] * [1, 1, -1]  # filled frames placed badly: not evidence
    detected = np.r_[np.ones(5, bool), np.zeros(5, bool)]
    cams = np.c_[np.zeros(T), np.zeros(T), np.full(T, 1.6)]
    assert check_world(kw, "mediapipe33", detected, np.array([0, 0, 1.0, 0]), cams)["ok"]
    # the same world with the ground plane tilted 90 deg: the trunk lies along the ground
    w = check_world(kw, "mediapipe33", detected, np.array([1.0, 0, 0, 0]), cams)
    assert not w["ok"] and 80 < w["tilt_deg"] < 100


def test_a_method_without_a_scale_is_checked_for_upright_only():
    T = 10
    kw = _standing(T)
    kw[..., 2] += 3.0  # S = 1: the body floats in SfM units, as em's does
    cams = np.c_[np.zeros(T), np.zeros(T), np.full(T, 6.0)]
    assert check_world(kw, "mediapipe33", np.ones(T, bool), np.array([0, 0, 1.0, 0]), cams, metric=False)["ok"]
    assert not check_world(kw, "mediapipe33", np.ones(T, bool), np.array([0, 0, 1.0, 0]), cams)["ok"]


def test_a_crouching_partner_who_leans_on_purpose_is_not_called_tilted():
    T = 10
    kw = _standing(T)
    for side in ("left", "right"):  # knees forward: 90 deg at the knee; the trunk leans 40 deg
        kw[:, NAMES.index(f"{side}_knee")] += [0.4, 0, -0.1]
        kw[:, NAMES.index(f"{side}_hip")] += [0.0, 0, -0.3]
        kw[:, NAMES.index(f"{side}_shoulder")] = kw[:, NAMES.index(f"{side}_hip")] + [0.32, 0, 0.38]
    cams = np.c_[np.zeros(T), np.zeros(T), np.full(T, 1.6)]
    w = check_world(kw, "mediapipe33", np.ones(T, bool), np.array([0, 0, 1.0, 0]), cams)
    assert w["ok"] and w["standing_frames"] == 0 and "never stands straight" in w["upright"]
    assert "tilt_deg" not in w


def _bowing(T=10):
    """Straight legs, the trunk bent 60 deg forward at the hips (a dribbling player, a bow)."""
    kw = _standing(T)
    for side in ("left", "right"):
        hip = kw[:, NAMES.index(f"{side}_hip")]
        lean = np.radians(60)
        kw[:, NAMES.index(f"{side}_shoulder")] = hip + 0.5 * np.array([np.sin(lean), 0, np.cos(lean)])
    kw[:, NAMES.index("nose")] = kw[:, NAMES.index("left_shoulder")] + [0.15, 0.15, 0.05]
    return kw


def test_a_partner_bent_at_the_hips_on_straight_legs_is_upright_by_the_legs_and_caught_upside_down():
    T = 10
    cams = np.c_[np.zeros(T), np.zeros(T), np.full(T, 1.6)]
    ground = np.array([0, 0, 1.0, 0])
    w = check_world(_bowing(T), "mediapipe33", np.ones(T, bool), ground, cams)
    assert w["ok"] and w["standing_frames"] == T and w["bent_at_hips_frames"] == T and w["tilt_deg"] < 1
    flipped = _bowing(T)
    flipped[..., 2] = 3.0 - flipped[..., 2]
    w = check_world(flipped, "mediapipe33", np.ones(T, bool), ground, cams)
    assert not w["ok"] and w["tilt_deg"] > 170 and any("upside down" in p for p in w["problems"])


def test_a_tilt_that_varies_frame_to_frame_is_blamed_on_the_pose_and_a_shared_one_on_the_world():
    T = 10
    cams = np.c_[np.zeros(T), np.zeros(T), np.full(T, 1.6)]
    ground = np.array([0, 0, 1.0, 0])
    kw = _standing(T)
    for t in range(6):  # six of ten frames lie on the ground, each in its own direction: bad fits
        a = np.radians(60 * t)
        rot = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]]) @ \
            np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0]])  # lay the body along +x, then turn it about x
        kw[t] = (kw[t] - kw[t, NAMES.index("left_ankle")]) @ rot.T + [2, 0, 0]
        kw[t, :, 2] += 0.08 - min(kw[t, NAMES.index(f"{s}_ankle"), 2] for s in ("left", "right"))  # feet down
    w = check_world(kw, "mediapipe33", np.ones(T, bool), ground, cams)
    assert not w["ok"] and w["tilt_agreement"] < 0.9 and "pose" in w["likely_cause"]
    # the world turned 40 deg about x, every frame alike: the ground or the cameras
    a = np.radians(40)
    rot = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    w = check_world(_standing(T) @ rot.T, "mediapipe33", np.ones(T, bool), ground, cams)
    assert not w["ok"] and w["tilt_agreement"] > 0.99 and "cameras" in w["likely_cause"]


def test_a_body_that_jumps_metres_between_frames_is_warned_about_and_filled_frames_are_not():
    T = 10
    cams = np.c_[np.zeros(T), np.zeros(T), np.full(T, 1.6)]
    ground = np.array([0, 0, 1.0, 0])
    times, frames = np.arange(T) * 0.1, np.arange(T) * 3
    kw = _standing(T)
    kw[4, :, 0] += 3.0  # frame 4's body 3 m deeper: 30 m/s there and back
    w = check_world(kw, "mediapipe33", np.ones(T, bool), ground, cams, times=times, frame_indices=frames)
    assert w["ok"] and w["jumps"] == 2 and w["largest_jumps"][0]["frames"] in ([9, 12], [12, 15])
    assert "jumps in 2 of 9 steps" in w["warnings"][0] and "3.0 m between frames" in w["warnings"][0]
    # the same frame filled (not detected): no evidence, no jump; a walk at 1.5 m/s is no jump either
    detected = np.ones(T, bool)
    detected[4] = False
    assert check_world(kw, "mediapipe33", detected, ground, cams, times=times, frame_indices=frames)["jumps"] == 0
    walk = _standing(T)
    walk[..., 0] += 0.15 * np.arange(T)[:, None]
    w = check_world(walk, "mediapipe33", np.ones(T, bool), ground, cams, times=times, frame_indices=frames)
    assert w["jumps"] == 0 and "warnings" not in w


def test_a_fit_without_a_detected_frame_fails_with_a_cause_to_report():
    T = 4
    cams = np.c_[np.zeros(T), np.zeros(T), np.full(T, 1.6)]
    w = check_world(_standing(T), "mediapipe33", np.zeros(T, bool), np.array([0, 0, 1.0, 0]), cams)
    assert not w["ok"] and w["problems"] == ["no detected frame to check"] and "detections" in w["likely_cause"]
