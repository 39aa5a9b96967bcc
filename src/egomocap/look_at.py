"""The one look-at of the package: an OpenCV camera (x right, y down, z forward) at a point,
looking along a direction or at a target, with a world up vector (+Z by default)."""

from __future__ import annotations

import numpy as np


def look_along(eye: np.ndarray, forward: np.ndarray, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """world_from_cam [4, 4] of a camera at ``eye`` whose optical axis is ``forward``."""
    z = np.asarray(forward, float)
    z = z / np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, float))
    if np.linalg.norm(x) < 1e-9:  # looking straight along up: any right vector will do
        x = np.cross(z, [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye
    return T


def look_at(eye: np.ndarray, target: np.ndarray, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """world_from_cam [4, 4] of a camera at ``eye`` looking at ``target``."""
    return look_along(eye, np.asarray(target, float) - np.asarray(eye, float), up)
