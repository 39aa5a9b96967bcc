"""Each metric on hand-made cases with known values."""
import numpy as np
import pytest

from egomocap.eval import metrics


def test_pje_on_selected_frames():
    gt = np.zeros((2, 2, 2))
    pred = gt.copy()
    pred[0, :, 0] = 3.0  # frame 0: every joint 3 px off
    pred[1, 0] = [3.0, 4.0]  # frame 1: joint 0 5 px off, joint 1 exact
    vis = np.ones((2, 2), bool)
    assert metrics.pje(pred, gt, vis, np.array([True, False])) == pytest.approx(3.0)
    assert metrics.pje(pred, gt, vis, np.array([False, True])) == pytest.approx(2.5)
    vis[1, 1] = False  # an invisible joint does not count
    assert metrics.pje(pred, gt, vis, np.array([False, True])) == pytest.approx(5.0)
    assert np.isnan(metrics.pje(pred, gt, vis, np.array([False, False])))


def test_smoothness_constant_velocity_is_zero_and_parabola_known():
    t = np.arange(10, dtype=float)
    lin = np.stack([t, 2 * t, 0 * t], -1)[:, None]
    assert metrics.smoothness(lin) == pytest.approx(0.0)
    par = np.stack([0.5 * 0.01 * t ** 2, 0 * t, 0 * t], -1)[:, None]  # a = 0.01 m/frame^2
    assert metrics.smoothness(par) == pytest.approx(10.0)


def test_mpjpe_and_pa_mpjpe():
    rng = np.random.default_rng(0)
    gt = rng.normal(size=(3, 17, 3))
    assert metrics.mpjpe(gt + [1.0, 0, 0], gt, root=[0, 1]) == pytest.approx(0.0, abs=1e-9)
    assert metrics.mpjpe(gt + [0.01, 0, 0], gt) == pytest.approx(10.0)
    # a similarity-transformed copy has zero PA-MPJPE
    R = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]])
    assert metrics.pa_mpjpe(2.0 * gt @ R.T + 5.0, gt) == pytest.approx(0.0, abs=1e-6)


def test_camera_alignment_and_w_mpjpe():
    rng = np.random.default_rng(1)
    T = 6
    gt = np.tile(np.eye(4), (T, 1, 1))
    gt[:, :3, 3] = 0.01 * rng.normal(size=(T, 3))  # a wearer standing still: centres nearly equal
    ang = 0.7
    R = np.array([[np.cos(ang), -np.sin(ang), 0], [np.sin(ang), np.cos(ang), 0], [0, 0, 1]])
    t = np.array([1.0, -2.0, 0.5])
    pred = gt.copy()  # pred world = R^T (gt world - t)
    pred[:, :3, :3] = R.T @ gt[:, :3, :3]
    pred[:, :3, 3] = (gt[:, :3, 3] - t) @ R
    Ra, ta = metrics.align_through_cameras(pred, gt)
    np.testing.assert_allclose(Ra, R, atol=1e-9)
    np.testing.assert_allclose(ta, t, atol=1e-9)
    joints_gt = rng.normal(size=(T, 5, 3))
    joints_pred = (joints_gt - t) @ R
    assert metrics.w_mpjpe(joints_pred, joints_gt, Ra, ta) == pytest.approx(0.0, abs=1e-6)
    assert metrics.w_mpjpe(joints_pred + R.T @ [0, 0, 0.02], joints_gt, Ra, ta) == pytest.approx(20.0)


def test_scale_skating_penetration():
    assert metrics.scale_error(1.03, 1.0) == pytest.approx(0.03)
    feet = np.zeros((6, 2, 3))
    feet[:3, 0, 0] = [0.0, 0.01, 0.02]  # foot 0 slides 10 mm per frame on the ground,
    feet[3:, 0, 2] = 0.5  # then swings, 0.1 m per frame in the air (not skating)
    feet[3:, 0, 0] = [0.1, 0.2, 0.3]
    feet[:, 1, 2] = 0.3  # foot 1 stays in the air, moving
    feet[:, 1, 1] = np.arange(6) * 0.2
    assert metrics.foot_skating(feet) == pytest.approx(10.0)
    feet[..., 2] += 0.2  # the whole body floats (a scale error): the same skating
    assert metrics.foot_skating(feet) == pytest.approx(10.0)
    feet[:3, 0, 0] = 0.0  # planted: no skating
    assert metrics.foot_skating(feet) == 0.0
    pts = np.array([[[0, 0, -0.01], [0, 0, 0.3]]])
    assert metrics.ground_penetration(pts) == pytest.approx(5.0)


def test_w_mpjpe_at_the_true_scale_separates_placement_from_scale():
    """The same camera-frame bodies put into the world at the true S score 0 however wrong the
    method's own S is; its own W-MPJPE grows with the scale error."""
    from egomocap.eval.evaluate import w_mpjpe_at_scale
    from egomocap.rigid import transform

    rng = np.random.default_rng(3)
    T, S = 8, 0.4
    gt_cams = np.tile(np.eye(4), (T, 1, 1))
    gt_cams[:, :3, 3] = np.c_[np.zeros(T), 0.3 * np.arange(T), np.full(T, 1.6)]  # walking, metric
    kw = rng.normal(size=(T, 5, 3)) + [2.0, 0, 1.0]
    kc = transform(np.linalg.inv(gt_cams), kw)
    sfm = gt_cams.copy()
    sfm[:, :3, 3] *= S  # SfM units: S per metre
    gt = {"world_from_cam": gt_cams, "keypoints_world": kw}
    fit = {"world_from_cam": sfm, "keypoints_cam": kc}
    assert w_mpjpe_at_scale(fit, gt, S) == pytest.approx(0.0, abs=1e-6)
    assert w_mpjpe_at_scale(fit, gt, 2 * S) > 100.0  # half the distances: metres off


def test_pa_breakdown_puts_an_error_in_its_part_and_its_visibility():
    from egomocap.eval.evaluate import pa_breakdown

    rng = np.random.default_rng(0)
    gt = rng.normal(0, 0.3, (6, 25, 3)) + [0, 0, 3.0]
    pred = gt.copy()
    pred[:, 4] += [0.0, 0.05, 0]  # the right wrist (body25 index 4) 5 cm off in every frame
    in_view = np.ones((6, 25), bool)
    in_view[:, 4] = False  # ... and outside the image
    out = pa_breakdown(pred, gt, in_view, "body25")
    err = metrics.pa_errors(pred, gt)
    assert abs(err.mean() - metrics.pa_mpjpe(pred, gt)) < 1e-9
    assert out["PA-MPJPE_wrists"] > 15 and out["PA-MPJPE_out_of_view"] > 30
    assert out["PA-MPJPE_in_view"] < out["PA-MPJPE_out_of_view"] / 5
    assert out["PA-MPJPE_knees"] < out["PA-MPJPE_wrists"] / 3
    none_out = pa_breakdown(gt, gt, np.ones((6, 25), bool), "body25")
    assert np.isnan(none_out["PA-MPJPE_out_of_view"]) and none_out["PA-MPJPE_in_view"] < 1e-6


def test_hand_errors_align_the_wrist_and_the_hand():
    from scipy.spatial.transform import Rotation

    from egomocap.eval.metrics import hand_errors

    rng = np.random.default_rng(2)
    gt = rng.normal(0, 0.05, (4, 21, 3))
    moved = gt + [0.3, -0.1, 0.2]  # the whole hand elsewhere: no error once the wrists meet
    e = hand_errors(moved, gt)
    assert e["MPJPE"] < 1e-9 and e["PA-MPJPE"] < 1e-9
    turned = gt @ Rotation.from_rotvec([0, 0, 0.5]).as_matrix().T  # turned about the camera's axis
    e = hand_errors(turned, gt)
    assert e["MPJPE"] > 5 and e["PA-MPJPE"] < 1e-9
    bent = gt.copy()
    bent[:, 5:9] += [0.02, 0, 0]  # one finger 20 mm off
    e = hand_errors(bent, gt)
    assert abs(e["MPJPE"] - 20 * 4 / 20) < 1e-6 and 0 < e["PA-MPJPE"] < np.sqrt(4 * 20 ** 2 / 21)


def test_comparison_table_means_each_variant_then_lists_the_sequences():
    from egomocap.eval.tables import comparison_table

    results = {"a": [{"PA-MPJPE": 10.0, "scale_error": 0.01}, {"PA-MPJPE": 20.0, "scale_error": float("nan")}],
               "b": [{"PA-MPJPE": 1.0, "scale_error": 0.02}, {"PA-MPJPE": 3.0, "scale_error": 0.04}]}
    lines = comparison_table(["s1", "s2"], [("a", "A"), ("b", "B")], results,
                             [("PA-MPJPE", "PA mm"), ("scale_error", "scale err")], "fit", ("seen", ["50%", "70%"], "60%"))
    assert lines[0] == "| sequence | seen | fit | PA mm | scale err |" and lines[1] == "|---|---|---|---|---|"
    assert lines[2] == "| **mean** | 60% | A | 15.0 | 0.010 |"  # the NaN left out of the mean
    assert lines[3] == "| **mean** | 60% | B | 2.0 | 0.030 |"
    assert lines[5] == "| s1 | 50% | B | 1.0 | 0.020 |" and lines[6] == "| s2 | 70% | A | 20.0 | – |"
