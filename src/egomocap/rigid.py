"""Rotations and similarity alignments on NumPy arrays, through roma (one implementation each).

:func:`nearest_rotation` is the rotation closest to a matrix (special Procrustes: Kabsch's
last step); :func:`similarity` the (s, R, t) minimising ``|s R x + t - y|^2`` (Umeyama).
"""

from __future__ import annotations

import numpy as np
import roma
import torch


def nearest_rotation(M: np.ndarray) -> np.ndarray:
    """The rotation(s) R closest to M [..., 3, 3] in the Frobenius norm (det R = +1)."""
    return roma.special_procrustes(torch.as_tensor(np.asarray(M, np.float64))).numpy()


def kabsch(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation R minimising sum_i |R a_i - b_i|^2 over rows (no centring: pass centred rows)."""
    return nearest_rotation(np.asarray(b, np.float64).T @ np.asarray(a, np.float64))


def similarity(x: np.ndarray, y: np.ndarray, scale: bool = True) -> tuple[float, np.ndarray, np.ndarray]:
    """(s, R, t) minimising sum_i |s R x_i + t - y_i|^2; x, y [N, 3]; s = 1 without ``scale``."""
    out = roma.rigid_points_registration(torch.as_tensor(np.asarray(x, np.float64)),
                                         torch.as_tensor(np.asarray(y, np.float64)), compute_scaling=scale)
    R, t = out[0], out[1]
    return (float(out[2]) if scale else 1.0), R.numpy(), t.numpy()
