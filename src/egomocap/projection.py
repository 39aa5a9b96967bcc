"""The pinhole projection, for NumPy arrays and torch tensors alike (one convention, one clamp).

Pixels are in the internal convention (the centre of the top-left pixel at (0.5, 0.5); see
``io/openpose.py``). Depth is clamped at ``MIN_DEPTH``: a point behind the camera would otherwise
flip through the image, and in the fit give the optimiser a gradient pointing the wrong way.
"""

from __future__ import annotations

MIN_DEPTH = 0.01  # metres


def opencv_distortion(dist):
    """OpenCV's (k1, k2, p1, p2) from this package's ``dist`` (COLMAP's model order: radial k1,
    k2 first, as OpenCV's); zeros where there is none."""
    import numpy as np

    d = np.zeros(4)
    if dist is not None:
        d[:min(len(dist), 4)] = np.asarray(dist, float)[:4]
    return d


def distort_pixels(xy, K, dist):
    """Pinhole pixels [..., 2] of ``K`` as the lens ``dist`` (COLMAP's order: radial k1, k2)
    images them: ``x_d = x_u (1 + k1 r^2 + k2 r^4)`` in normalised coordinates."""
    import numpy as np

    xy = np.asarray(xy, np.float64)
    k1, k2 = opencv_distortion(dist)[:2]
    x = (xy[..., 0] - K[0, 2]) / K[0, 0]
    y = (xy[..., 1] - K[1, 2]) / K[1, 1]
    r2 = x ** 2 + y ** 2
    s = 1 + k1 * r2 + k2 * r2 ** 2
    return np.stack([x * s * K[0, 0] + K[0, 2], y * s * K[1, 1] + K[1, 2]], -1)


def undistort_seen(xyc, K, dist):
    """Keypoints [..., 3] (x, y, confidence) with the lens ``dist`` taken out of every point seen
    (confidence above 0; :func:`undistort_pixels`), the others as they were; a copy."""
    import numpy as np

    out = np.array(xyc, copy=True)
    seen = out[..., 2] > 0
    out[seen, :2] = undistort_pixels(out[seen, :2], K, dist)
    return out


def undistort_pixels(xy, K, dist):
    """Pixels [..., 2] seen through the lens ``dist`` (COLMAP's order) as the pinhole camera ``K``
    would see them (OpenCV's iterative inverse, to 1e-9 of a normalised unit)."""
    import cv2
    import numpy as np

    xy = np.asarray(xy, np.float64)
    d = opencv_distortion(dist)
    if not np.any(d) or xy.size == 0:
        return xy.copy()
    K = np.asarray(K, np.float64)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-9)
    out = cv2.undistortPointsIter(xy.reshape(-1, 1, 2), K, d, None, K, criteria)
    return out.reshape(xy.shape)


def lens_maps(K, size, dist):
    """``cv2.remap`` maps that put a pinhole image (``K``, ``size``) through the lens ``dist``:
    for each pixel of the lens's frame, where the pinhole image sees it; None without a lens."""
    import numpy as np

    if not np.any(opencv_distortion(dist)):
        return None
    w, h = (int(v) for v in size)
    # pixel (i, j)'s centre is at (i + 0.5, j + 0.5) in this package's convention
    u, v = np.meshgrid(np.arange(w, dtype=np.float64) + 0.5, np.arange(h, dtype=np.float64) + 0.5)
    src = (undistort_pixels(np.stack([u, v], -1), K, dist) - 0.5).astype(np.float32)
    return src[..., 0], src[..., 1]


def project(points_cam, K):
    """[..., 3] camera-frame points -> [..., 2] pixels; ``points_cam`` and ``K`` both NumPy or
    both torch (differentiable)."""
    try:
        import torch
    except ImportError:  # pragma: no cover - torch is a dependency
        torch = None
    if torch is not None and isinstance(points_cam, torch.Tensor):
        z = points_cam[..., 2:3].clamp(min=MIN_DEPTH)
        return points_cam[..., :2] / z * torch.stack([K[0, 0], K[1, 1]]) + torch.stack([K[0, 2], K[1, 2]])
    import numpy as np

    z = np.clip(points_cam[..., 2:3], MIN_DEPTH, None)
    return points_cam[..., :2] / z * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]
