"""What a head-mounted camera does to a frame that a ray-cast pinhole image does not have.

The renders (:mod:`.render_frames`) are pinhole images, sharp, evenly exposed, noiseless and
lossless. ``SynthSpec.camera_effects`` puts a headset camera's effects on them, each seeded per
frame, in the order light meets them:

1. **Rolling shutter**: a CMOS sensor reads its rows one after another (``readout_s`` from the
   first to the last), so each row sees the turning head at its own moment and a fast turn
   shears the frame. The truth's pose is the middle row's; row ``y`` is the pinhole image turned
   along the head's rotation by its offset in time (:func:`rolling_shutter_maps`; the head's
   rotation only, at the rate from the previous frame).
2. **Motion blur** from the head's rotation while the shutter is open (``exposure_s``): the
   frame is the mean of the pinhole image turned back along the rotation from the previous frame
   (a homography ``K R K^-1`` per sample). A turning head is what smears a headset's frames
   (300 deg/s for 1/60 s is 5 deg, 37 px at 420 px focal length). The people's own motion
   blurs them too: they are drawn at several moments while the shutter is open, their vertices
   moved back towards the previous frame's, and averaged (``render_frames``). The blur of the
   camera's translation is left out.
3. **Radial lens distortion**, COLMAP's ``SIMPLE_RADIAL`` model (``x_d = x_u (1 + k1 r_u^2)`` in
   normalised coordinates; ``k1 < 0`` is a wide-angle lens's barrel), which SfM must estimate.
   The pinhole image is rendered on a wider canvas (:func:`canvas_margin`) so that a barrel
   lens's corners see what a real one would.
4. **Exposure**: an auto-exposure's gain drifting from frame to frame (a mean-reverting random
   walk of the log gain), clipped as a sensor clips.
5. **Sensor noise**: shot noise (variance growing with the signal) and read noise.
6. **JPEG** compression at a phone's or headset's video quality.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..projection import lens_maps, undistort_pixels


@dataclass(frozen=True)
class CameraEffects:
    exposure_s: float = 1 / 60  # shutter open per frame (indoor video at 30 fps)
    readout_s: float = 0.02  # first row to last: 15-30 ms on phone and headset CMOS sensors
    k1: float = -0.12  # barrel distortion of a wide headset lens: 40 px at a 640x360 frame's corners (f 420 px)
    gain_step: float = 0.06  # std of the log gain's step per frame
    gain_memory: float = 0.8  # how much of the last frame's log gain stays (auto-exposure pulls it back)
    shot_noise: float = 0.06  # variance per unit of signal (8-bit units): 3.4 grey levels of noise at mid grey
    read_noise: float = 2.0  # std, grey levels
    jpeg_quality: int = 80
    blur_samples_per_px: float = 0.5  # samples of the blur per pixel it spans (at least 1, at most 24)


HEADSET = CameraEffects()


def canvas_margin(K: np.ndarray, size, k1: float) -> tuple[int, int]:
    """Pixels to add on each side (x, y) of the pinhole render so that every pixel of the
    distorted frame has a source in it."""
    w, h = size
    edges = np.array([[0.0, 0.0], [w, 0.0], [0.0, h], [w, h], [w / 2, 0.0], [0.0, h / 2]])
    p = undistort_pixels(edges, K, [k1])
    mx = max(0.0, -p[:, 0].min(), p[:, 0].max() - w)
    my = max(0.0, -p[:, 1].min(), p[:, 1].max() - h)
    return int(np.ceil(mx)) + 2, int(np.ceil(my)) + 2


def distortion_maps(K: np.ndarray, size, k1: float, margin: tuple[int, int]):
    """``cv2.remap`` maps from the distorted frame (``size``) into the pinhole canvas, whose
    principal point is shifted by ``margin`` (:func:`projection.lens_maps`, shifted)."""
    mapx, mapy = lens_maps(K, size, [k1])
    return mapx + np.float32(margin[0]), mapy + np.float32(margin[1])


def rotation_blur(img: np.ndarray, K: np.ndarray, cam_from_prev: np.ndarray, fraction: float,
                  samples_per_px: float = 0.5) -> np.ndarray:
    """``img`` (the pinhole image at the shutter's close) averaged over the rotation the camera
    made while the shutter was open: ``fraction`` of ``cam_from_prev`` (the rotation from the
    previous frame's camera to this one's, [3, 3])."""
    import roma
    import torch

    rv = roma.rotmat_to_rotvec(torch.as_tensor(cam_from_prev, dtype=torch.float64)).numpy() * fraction
    span_px = float(np.linalg.norm(rv[:2])) * K[0, 0] + float(abs(rv[2])) * max(img.shape[:2]) / 2
    n = int(np.clip(np.ceil(span_px * samples_per_px), 1, 24))
    if n == 1:
        return img
    Kinv = np.linalg.inv(K)
    acc = np.zeros(img.shape, np.float64)
    for s in np.linspace(0, 1, n):
        R = roma.rotvec_to_rotmat(torch.as_tensor(rv * s)).numpy()
        # the pixel p of the frame s of the way back sees what this frame sees at K R p's direction
        H = K @ R @ Kinv
        acc += cv2.warpPerspective(img, H, (img.shape[1], img.shape[0]), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                                   borderMode=cv2.BORDER_REFLECT)
    return np.clip(acc / n + 0.5, 0, 255).astype(np.uint8)


def rolling_shutter_maps(K: np.ndarray, size, cam_from_prev: np.ndarray, readout_fraction: float):
    """``cv2.remap`` maps (float32 [H, W] each) that make a global-shutter pinhole image (the
    middle row's moment) a rolling-shutter one: row ``y`` was read ``(y / H - 0.5)`` of
    ``readout_fraction`` of a frame interval after the middle row, when the camera had turned that
    much further along ``cam_from_prev`` (the rotation from the previous frame's camera to this
    one's, extrapolated at the same rate)."""
    import roma
    import torch

    w, h = size
    rv = roma.rotmat_to_rotvec(torch.as_tensor(cam_from_prev, dtype=torch.float64))
    back = (0.5 - (np.arange(h) + 0.5) / h) * readout_fraction  # of the way back towards the previous frame
    R = roma.rotvec_to_rotmat(torch.as_tensor(back)[:, None] * rv[None]).numpy()  # [H, 3, 3]
    xs, ys = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    rays = np.stack([xs + 0.5, ys + 0.5, np.ones_like(xs)], -1) @ np.linalg.inv(K).T  # K's pixel centres at +0.5
    q = np.einsum("ij,hjk,hwk->hwi", K, R, rays)
    return (q[..., 0] / q[..., 2] - 0.5).astype(np.float32), (q[..., 1] / q[..., 2] - 0.5).astype(np.float32)


def log_gains(T: int, effects: CameraEffects, rng: np.random.Generator) -> np.ndarray:
    """[T] per-frame log gains of the auto-exposure: x_t = memory x_{t-1} + step noise."""
    x = np.zeros(T)
    for t in range(1, T):
        x[t] = effects.gain_memory * x[t - 1] + rng.normal(0, effects.gain_step)
    return x


def sensor(img: np.ndarray, log_gain: float, effects: CameraEffects, rng: np.random.Generator) -> np.ndarray:
    """The exposure's gain, shot and read noise, clipping, then JPEG's loss; uint8 BGR."""
    signal = img.astype(np.float64) * np.exp(log_gain)
    sigma = np.sqrt(effects.shot_noise * np.clip(signal, 0, 255) + effects.read_noise ** 2)
    noisy = np.clip(signal + rng.normal(0, 1, img.shape) * sigma + 0.5, 0, 255).astype(np.uint8)
    if effects.jpeg_quality >= 100:
        return noisy
    ok, buf = cv2.imencode(".jpg", noisy, [cv2.IMWRITE_JPEG_QUALITY, int(effects.jpeg_quality)])
    assert ok
    return cv2.imdecode(buf, cv2.IMREAD_COLOR)
