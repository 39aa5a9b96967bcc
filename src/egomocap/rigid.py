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


def yaw_matrices(yaw: np.ndarray) -> np.ndarray:
    """[T, 3, 3] rotations about +Z by each angle of ``yaw`` (radians)."""
    return np.stack([roma.rotvec_to_rotmat(torch.tensor([0.0, 0.0, h], dtype=torch.float64)).numpy() for h in yaw])


def transform(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Points through rigid 4x4 transforms: ``T`` [4, 4] with points [..., 3], or ``T`` [F, 4, 4]
    with points [F, N, 3] (one transform per frame)."""
    T, points = np.asarray(T, np.float64), np.asarray(points, np.float64)
    if T.ndim == 2:
        return points @ T[:3, :3].T + T[:3, 3]
    return np.einsum("fij,fnj->fni", T[:, :3, :3], points) + T[:, None, :3, 3]


def inverse(T: np.ndarray) -> np.ndarray:
    """The inverse of rigid 4x4 transform(s) [..., 4, 4]: (R, t) -> (R^T, -R^T t)."""
    T = np.asarray(T, np.float64)
    out = np.zeros_like(T)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, T[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out
