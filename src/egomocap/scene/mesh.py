"""A scene mesh from sparse SfM points on the CPU: a height field over the ground.

Dense patch-match stereo needs COLMAP's CUDA build. On the CPU the sparse points are too few and
too noisy for Poisson reconstruction of whole objects (it grows closed blobs around trees and
walls), while the contact term needs, above all, the surface people stand, walk and sit on. So:

1. Take the points within ``BAND`` inlier-distances of the RANSAC ground plane (gravity-aligned
   frame, ground at z = 0), keeping steps, kerbs and gentle slopes.
2. Grid them in xy with a cell size that puts about ``POINTS_PER_CELL`` points in a cell; each
   occupied cell's height is the median z of its points.
3. The mesh covers the convex hull of those points and of the camera path (the partner walks
   where the camera looks and where the wearer walked); empty cells inside take the height of
   the nearest occupied cell, then heights are smoothed over ``SMOOTH_CELLS`` cells.
4. Each grid square inside the region becomes two triangles.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage
from scipy.spatial import Delaunay

BAND = 8.0
POINTS_PER_CELL = 4.0
MAX_CELLS = 256
SMOOTH_CELLS = 1.0


def height_field(points: np.ndarray, tau: float, camera_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vertices [N, 3] and faces [F, 3] of the ground height field (see the module docstring)."""
    near = points[np.abs(points[:, 2]) < BAND * tau]
    if len(near) < 10:
        raise ValueError("too few points near the ground for a mesh")
    xy = np.concatenate([near[:, :2], camera_xy])
    lo, hi = np.percentile(xy, 1, axis=0), np.percentile(xy, 99, axis=0)
    lo = np.minimum(lo, camera_xy.min(0))
    hi = np.maximum(hi, camera_xy.max(0))
    area = float(np.prod(hi - lo))
    cell = max(np.sqrt(area * POINTS_PER_CELL / len(near)), float(np.max(hi - lo)) / MAX_CELLS)
    nx, ny = (np.ceil((hi - lo) / cell).astype(int) + 1)
    ix = np.clip(((near[:, 0] - lo[0]) / cell).astype(int), 0, nx - 1)
    iy = np.clip(((near[:, 1] - lo[1]) / cell).astype(int), 0, ny - 1)
    heights = np.full((nx, ny), np.nan)
    order = np.lexsort((near[:, 2], iy, ix))
    keys = ix[order] * ny + iy[order]
    starts = np.flatnonzero(np.r_[True, keys[1:] != keys[:-1]])
    ends = np.r_[starts[1:], len(keys)]
    for s, e in zip(starts, ends):
        heights.flat[keys[s]] = near[order[(s + e) // 2], 2]  # median of the sorted cell
    filled = ~np.isnan(heights)
    # nearest occupied cell for the empty ones, then a light smoothing
    idx = ndimage.distance_transform_edt(~filled, return_distances=False, return_indices=True)
    heights = heights[idx[0], idx[1]]
    heights = ndimage.gaussian_filter(heights, SMOOTH_CELLS)
    # region: convex hull of the near-ground points and the camera path
    gx, gy = np.meshgrid(lo[0] + cell * np.arange(nx), lo[1] + cell * np.arange(ny), indexing="ij")
    grid = np.stack([gx.ravel(), gy.ravel()], 1)
    hull = Delaunay(xy[np.unique(np.round(xy / cell), axis=0, return_index=True)[1]])
    inside = (hull.find_simplex(grid, tol=cell) >= 0).reshape(nx, ny)
    inside = ndimage.binary_dilation(inside)
    vid = -np.ones((nx, ny), int)
    vid[inside] = np.arange(inside.sum())
    verts = np.stack([gx[inside], gy[inside], heights[inside]], 1)
    a, b, c, d = vid[:-1, :-1], vid[1:, :-1], vid[1:, 1:], vid[:-1, 1:]
    ok = (a >= 0) & (b >= 0) & (c >= 0) & (d >= 0)
    faces = np.concatenate([np.stack([a[ok], b[ok], c[ok]], 1), np.stack([a[ok], c[ok], d[ok]], 1)])
    return verts, faces
