"""A headset camera's effects on the renders (synth/camera_effects.py), and the fit seeing the
frames through a pinhole camera when the camera stage estimated a lens (fitting/stage.py)."""

import dataclasses

import numpy as np
import pytest
import torch

from egomocap.projection import distort_pixels, undistort_pixels
from egomocap.synth import camera_effects as fx


def test_the_lens_model_and_its_inverse_agree_and_the_canvas_covers_the_corners():
    K = np.array([[420.0, 0, 320], [0, 420.0, 180], [0, 0, 1]])
    rng = np.random.default_rng(0)
    xy = rng.uniform([0, 0], [640, 360], (200, 2))
    d = distort_pixels(xy, K, [-0.12])
    # barrel: every point moves towards the centre, the corners most (about 40 px)
    r0, r1 = np.linalg.norm(xy - K[:2, 2], axis=1), np.linalg.norm(d - K[:2, 2], axis=1)
    assert (r1 <= r0 + 1e-9).all()
    corner = distort_pixels(np.array([[0.0, 0.0]]), K, [-0.12])
    assert 30 < np.linalg.norm(corner[0]) < 50
    np.testing.assert_allclose(undistort_pixels(d, K, [-0.12]), xy, atol=1e-6)
    mx, my = fx.canvas_margin(K, (640, 360), -0.12)
    mapx, mapy = fx.distortion_maps(K, (640, 360), -0.12, (mx, my))
    assert mapx.min() >= 0 and mapy.min() >= 0 and mapx.max() <= 640 + 2 * mx - 1 and mapy.max() <= 360 + 2 * my - 1
    assert mx > 20 and my > 10  # a barrel lens's frame sees beyond the pinhole frame's edges


def test_the_blur_follows_the_heads_turn():
    """A yaw smears vertical edges sideways and leaves horizontal ones; no turn, no blur."""
    K = np.array([[200.0, 0, 100], [0, 200.0, 100], [0, 0, 1]])
    img = np.zeros((200, 200, 3), np.uint8)
    img[:, 100:] = 255  # a vertical edge
    img[150:, :] = 128  # a horizontal one
    assert fx.rotation_blur(img, K, np.eye(3), 1 / 6) is img
    yaw = np.radians(30.0)
    R = np.array([[np.cos(yaw), 0, np.sin(yaw)], [0, 1, 0], [-np.sin(yaw), 0, np.cos(yaw)]])
    out = fx.rotation_blur(img, K, R, 1 / 6)  # 5 deg: about 17 px at 200 px focal length
    row = out[50, :, 0].astype(int)
    ramp = np.flatnonzero((row > 10) & (row < 245))
    assert 10 <= len(ramp) <= 25
    col = out[:, 50, 0].astype(int)  # across the horizontal edge: still sharp
    assert ((col > 10) & (col < 118)).sum() <= 2


def test_sensor_noise_grows_with_the_signal_and_the_gain_drifts_back():
    rng = np.random.default_rng(1)
    e = fx.CameraEffects(jpeg_quality=100)
    dark, bright = np.full((100, 100, 3), 20, np.uint8), np.full((100, 100, 3), 200, np.uint8)
    sd = [fx.sensor(im, 0.0, e, rng).astype(float).std() for im in (dark, bright)]
    assert 1.5 < sd[0] < sd[1] < 5.0
    g = fx.log_gains(2000, e, np.random.default_rng(2))
    assert g[0] == 0 and 0.05 < g.std() < 0.2 and abs(g.mean()) < 0.05  # mean-reverting, not a runaway walk
    jpeg = fx.sensor(bright, 0.0, fx.HEADSET, rng)
    assert jpeg.dtype == np.uint8 and jpeg.shape == bright.shape


def test_rendered_frames_through_the_headset_camera_keep_their_silhouettes_on_the_lens(tmp_path):
    """The people.npz boxes are on the distorted frames: the partner's true joints, projected and
    put through the lens, fall inside their silhouette's box; the frames differ from the pinhole
    renders, and the truth records the lens."""
    import cv2

    from egomocap.body.anny_body import AnnyBody
    from egomocap.synth.render_frames import render_sequence
    from egomocap.synth.sequence import SynthSpec, make_sequence

    body = AnnyBody(torch.float32)
    spec = SynthSpec(interaction="greeting", distance=2.0, frames=3, seed=4, image_size=(192, 108), focal=126.0,
                     camera_effects=True)
    seq = make_sequence(spec, body)
    assert seq.gt["dist"].tolist() == [fx.HEADSET.k1]
    assert "dist" not in make_sequence(dataclasses.replace(spec, camera_effects=False), body).gt
    render_sequence(seq.gt, body, spec.image_size, tmp_path / "fx", seed=4, people=tmp_path / "fx.npz",
                    effects=fx.HEADSET, fps=spec.fps)
    render_sequence(seq.gt, body, spec.image_size, tmp_path / "pin", seed=4, people=tmp_path / "pin.npz")
    a, b = (cv2.imread(str(tmp_path / d / "000001.png")) for d in ("fx", "pin"))
    assert a.shape == b.shape == (108, 192, 3) and np.abs(a.astype(int) - b).mean() > 5
    box = np.load(tmp_path / "fx.npz")["silhouette_box"][0]
    K = seq.gt["K"]
    cam = seq.gt["joints_cam"]
    uv = cam[..., :2] / cam[..., 2:] * [K[0, 0], K[1, 1]] + K[:2, 2]
    d = distort_pixels(uv, K, [fx.HEADSET.k1])
    for t in range(3):
        inside = ((d[t] >= box[t, :2] - 3) & (d[t] <= box[t, 2:] + 3)).all(1)
        assert inside[(uv[t] > 0).all(1) & (uv[t] < [192, 108]).all(1)].mean() > 0.9


def test_the_fit_sees_keypoints_through_a_pinhole_camera():
    """Keypoints through a lens the camera stage estimated come out where K alone projects them;
    unseen points and a lens-free camera are left as they were."""
    from egomocap.fitting.stage import pinhole_keypoints
    from egomocap.types import CameraTrack, Keypoints2D

    K = np.array([[420.0, 0, 320], [0, 420.0, 180], [0, 0, 1]])
    rng = np.random.default_rng(3)
    uv = rng.uniform([0, 0], [640, 360], (2, 25, 2))
    xyc = np.concatenate([distort_pixels(uv, K, [-0.12]), np.ones((2, 25, 1))], -1)
    xyc[0, 3] = [0.0, 0.0, 0.0]
    kps = Keypoints2D(xyc=xyc, joint_set="body25", frame_indices=np.arange(2), image_size=np.array([640, 360]),
                      face=xyc[:, :10].copy())
    cams = CameraTrack(world_from_cam=np.tile(np.eye(4), (2, 1, 1)), K=K, registered=np.ones(2, bool),
                       frame_indices=np.arange(2), image_size=np.array([640, 360]), dist=np.array([-0.12]))
    out = pinhole_keypoints(kps, cams)
    seen = xyc[..., 2] > 0
    np.testing.assert_allclose(out.xyc[seen, :2], uv[seen], atol=1e-3)
    np.testing.assert_array_equal(out.xyc[0, 3], [0.0, 0.0, 0.0])
    np.testing.assert_allclose(out.face[..., :2][seen[:, :10]], uv[:, :10][seen[:, :10]], atol=1e-3)
    assert pinhole_keypoints(kps, dataclasses.replace(cams, dist=np.zeros(0))) is kps
    with pytest.raises(AssertionError):  # the lens matters: the distorted points are not the pinhole's
        np.testing.assert_allclose(xyc[seen, :2], uv[seen], atol=1.0)


def test_the_lens_maps_put_a_pinhole_image_through_the_lens():
    """A dot drawn at a pinhole pixel lands, through the maps, where the lens images that pixel."""
    import cv2

    from egomocap.projection import lens_maps

    K = np.array([[420.0, 0, 320], [0, 420.0, 180], [0, 0, 1]])
    assert lens_maps(K, (640, 360), np.zeros(0)) is None
    maps = lens_maps(K, (640, 360), np.array([-0.12]))
    img = np.zeros((360, 640), np.float32)
    img[40:44, 60:64] = 1.0  # near the top-left corner: the barrel moves it inwards by ~20 px
    out = cv2.remap(img, *maps, cv2.INTER_LINEAR)
    ys, xs = np.nonzero(out > 0.5)
    expect = distort_pixels(np.array([62.0, 42.0]), K, [-0.12])  # the dot's centre, pixel centres at i + 0.5
    assert np.hypot(xs.mean() + 0.5 - expect[0], ys.mean() + 0.5 - expect[1]) < 0.3
    assert np.hypot(expect[0] - 62.0, expect[1] - 42.0) > 10


def test_rolling_shutter_turns_each_row_by_its_moment():
    K = np.array([[400.0, 0, 320], [0, 400, 180], [0, 0, 1]])
    still = fx.rolling_shutter_maps(K, (640, 360), np.eye(3), 0.2)
    xs, ys = np.meshgrid(np.arange(640), np.arange(360))
    assert np.allclose(still[0], xs, atol=1e-3) and np.allclose(still[1], ys, atol=1e-3)
    a = np.radians(3.0)  # the head turned 3 deg about the camera's y axis since the last frame
    yaw = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    mx, _ = fx.rolling_shutter_maps(K, (640, 360), yaw, 0.2)
    shift = mx[:, 320] - 320  # column shift of each row, at the centre column
    assert abs(shift[180]) < 0.05  # the middle row is the truth's moment
    # the first row was read 10% of a frame before the middle one, the last 10% after: opposite
    # shifts of about f * 3 deg * 0.1, growing down the frame
    expect = 400 * np.tan(a * 0.1 * (359.5 / 360 - 0.5) * 2)
    assert np.sign(shift[0]) == -np.sign(shift[-1]) and np.isclose(abs(shift[0]), expect, rtol=0.05)
    assert np.all(np.diff(shift) * np.sign(shift[-1] - shift[0]) > 0)


def test_people_are_drawn_at_several_moments_only_when_they_move():
    from egomocap.synth.render_frames import people_blur_steps

    K = np.array([[420.0, 0, 320], [0, 420, 180], [0, 0, 1]])
    still = np.zeros((2, 50, 3))
    still[:, :, 2] = 3.0  # three metres in front of the camera
    c2w = np.eye(4)
    assert people_blur_steps([(still, None, None)], 1, c2w, K, 1 / 6, 0.5) == [0.0]
    moving = still.copy()
    moving[0, :, 0] += 0.6  # 0.6 m since the previous frame: 84 px, 14 px while the shutter is open
    steps = people_blur_steps([(still, None, None), (moving, None, None)], 1, c2w, K, 1 / 6, 0.5)
    assert steps[0] == 0.0 and np.isclose(steps[-1], 1 / 6) and len(steps) == 7
