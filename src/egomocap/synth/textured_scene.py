"""A procedural scene of textured planes, ray-cast into pinhole images with known cameras.

For testing SfM and ground estimation against exact truth: a ground plane z = 0 and a few
vertical walls, each with a multi-scale noise texture that SIFT finds plenty of corners in.
Ray casting (numpy, per pixel) is exact for planes: no meshing, no rasteriser needed.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import cv2
import numpy as np

from ..look_at import look_at


@dataclass
class Plane:
    origin: np.ndarray  # a corner
    u: np.ndarray       # first edge (full length)
    v: np.ndarray       # second edge (full length)
    texture: np.ndarray  # [H, W, 3] uint8
    _pyramid: list[np.ndarray] = field(default_factory=list, repr=False)

    def pyramid(self) -> list[np.ndarray]:
        """Mip levels of the texture, each half the size of the one before (built once)."""
        if not self._pyramid:
            self._pyramid.append(self.texture)
            while min(self._pyramid[-1].shape[:2]) > 8:
                self._pyramid.append(cv2.pyrDown(self._pyramid[-1]))
        return self._pyramid


@functools.lru_cache(maxsize=32)
def noise_texture(size: int, seed: int, shapes_per_pixel: float = 0.02) -> np.ndarray:
    """A "dead leaves" texture: overlapping random discs and quads with sizes drawn from a power
    law, so that it has sharp corners at every scale (smooth noise gives SIFT too little: 74
    ratio-test matches between frames 4 apart, measured, against thousands with this).

    Kept per process (read-only): a 2048 px texture takes seconds to draw, and every render
    of a sequence, and every sequence of one seed, draws the same ones."""
    rng = np.random.default_rng(seed)
    base = rng.random((size // 64, size // 64, 3)).astype(np.float32)
    out = (cv2.resize(base, (size, size), interpolation=cv2.INTER_LINEAR) * 255).astype(np.uint8)
    n = int(shapes_per_pixel * size * size)
    r_min, r_max = 2.0, size / 12
    # radius density ~ r^-3 (scale-invariant dead leaves), sampled by inverting its CDF
    u = rng.random(n)
    radii = 1.0 / np.sqrt((1 - u) / r_min**2 + u / r_max**2)
    for r in radii[np.argsort(-radii)]:  # large first, so small ones stay visible
        c = rng.integers(0, size, 2)
        colour = tuple(int(x) for x in rng.integers(0, 256, 3))
        if rng.random() < 0.5:
            cv2.circle(out, (int(c[0]), int(c[1])), int(r), colour, -1, cv2.LINE_AA)
        else:
            ang = rng.uniform(0, 2 * np.pi) + np.array([0, 1.6, 3.1, 4.7]) + rng.uniform(-0.3, 0.3, 4)
            pts = (c + r * np.stack([np.cos(ang), np.sin(ang)], 1)).astype(np.int32)
            cv2.fillConvexPoly(out, pts, colour, cv2.LINE_AA)
    out.flags.writeable = False
    return out


def box_planes(centre, size, texture: np.ndarray) -> list[Plane]:
    """The four sides and the top of an axis-aligned box standing on the ground."""
    cx, cy = centre
    sx, sy, sz = size
    x0, y0 = cx - sx / 2, cy - sy / 2
    o = np.array([x0, y0, 0.0])
    X, Y, Z = np.array([sx, 0, 0.0]), np.array([0, sy, 0.0]), np.array([0, 0, sz])
    return [Plane(o, X, Z, texture), Plane(o + Y, X, Z, texture), Plane(o, Y, Z, texture),
            Plane(o + X, Y, Z, texture), Plane(o + Z, X, Y, texture)]


def default_scene(seed: int = 0) -> list[Plane]:
    """Ground 20 m x 20 m centred at the origin, two walls along y = +-4 m (3 m high), and a few
    crates along the way.

    A textured ground alone is a plane: two views of it fit a homography, whose decomposition
    is ambiguous, and COLMAP then finds a wrong but consistent motion (measured: the camera
    "falling" 3.5 degrees per frame). Walls and crates give the parallax that real scenes have.
    """
    rng = np.random.default_rng(seed)
    g = Plane(np.array([-10.0, -10.0, 0.0]), np.array([20.0, 0, 0]), np.array([0, 20.0, 0]),
              noise_texture(2048, seed))
    planes = [g] + [Plane(np.array([-10.0, y, 0.0]), np.array([20.0, 0, 0]), np.array([0, 0, 3.0]),
                          noise_texture(1024, seed + 1 + k)) for k, y in enumerate((-4.0, 4.0))]
    crate = noise_texture(256, seed + 3)
    for k in range(8):
        x = -2.0 + 1.5 * k + rng.uniform(-0.3, 0.3)
        y = (1 if k % 2 else -1) * rng.uniform(1.5, 3.0)
        planes += box_planes((x, y), rng.uniform(0.4, 0.9, 3), crate)
    return planes


def render(planes: list[Plane], world_from_cam: np.ndarray, K: np.ndarray, size: tuple[int, int],
           return_depth: bool = False, windows: bool = True):
    """BGR image [H, W, 3] of the planes seen by one camera (pixel centres at +0.5), and with
    ``return_depth`` the camera-frame z of each pixel (inf for the sky). ``windows``: cast each
    plane's rays only inside its projection's bounding box (the same image, much faster:
    docs/decisions.md); False casts every pixel at every plane."""
    w, h = size
    xs, ys = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    rays_cam = np.stack([(xs - K[0, 2]) / K[0, 0], (ys - K[1, 2]) / K[1, 1], np.ones_like(xs)], -1)
    R, c = world_from_cam[:3, :3], world_from_cam[:3, 3]
    rays_all = rays_cam @ R.T
    depth_all = np.full((h, w), np.inf)
    out_all = np.full((h, w, 3), 200, np.uint8)  # sky
    for p in planes:
        box = image_box(p, world_from_cam, K, size) if windows else (0, 0, w, h)
        if box is None:
            continue
        # only the pixels inside the plane's projected bounding box can hit it (views, not copies)
        win = np.s_[box[1]:box[3], box[0]:box[2]]
        rays, depth, out = rays_all[win], depth_all[win], out_all[win]
        n = np.cross(p.u, p.v)
        denom = rays @ n
        with np.errstate(divide="ignore", invalid="ignore"):
            t = ((p.origin - c) @ n) / denom
        hit = c + rays * t[..., None] - p.origin
        a = hit @ p.u / (p.u @ p.u)
        b = hit @ p.v / (p.v @ p.v)
        ok = (t > 1e-6) & (t < depth) & (a >= 0) & (a < 1) & (b >= 0) & (b < 1)
        if not ok.any():
            continue
        # mip-mapping: a pixel covers t / f metres across the ray, stretched by 1/cos on the
        # plane; sample the pyramid level whose texels are that large, or distant texture
        # aliases into speckle that changes from frame to frame (and misleads SfM)
        pyramid = p.pyramid()
        th, tw = p.texture.shape[:2]
        cos = np.abs(denom) / (np.linalg.norm(rays, axis=-1) * np.linalg.norm(n))
        footprint = t * np.linalg.norm(rays, axis=-1) / K[0, 0] / np.maximum(cos, 0.05)
        texels = footprint * tw / np.linalg.norm(p.u)
        level = np.clip(np.round(np.log2(np.maximum(texels, 1.0))), 0, len(pyramid) - 1).astype(int)
        for k, tex in enumerate(pyramid):
            sel = ok & (level == k)
            if not sel.any():
                continue
            lh, lw = tex.shape[:2]
            mx = (a[sel] * lw - 0.5).astype(np.float32)
            my = (b[sel] * lh - 0.5).astype(np.float32)
            vals = np.empty((len(mx), 3), np.uint8)
            for s0 in range(0, len(mx), 30000):  # remap's maps must stay under 32767 columns
                sl = slice(s0, s0 + 30000)
                vals[sl] = cv2.remap(tex, mx[None, sl], my[None, sl], cv2.INTER_LINEAR,
                                     borderMode=cv2.BORDER_REFLECT)[0]
            out[sel] = vals
        depth[ok] = t[ok]
    return (out_all, depth_all) if return_depth else out_all  # rays have z = 1: t is the camera-frame z


def image_box(p: Plane, world_from_cam: np.ndarray, K: np.ndarray, size) -> tuple[int, int, int, int] | None:
    """Pixel bounds (x0, y0, x1, y1) of the plane's quad in the image, or None where none of it
    is in view: the quad is clipped to the space in front of the camera (z > 1 mm) and its
    corners projected; the projection of a convex polygon lies inside their bounding box."""
    w, h = size
    corners = np.stack([p.origin, p.origin + p.u, p.origin + p.u + p.v, p.origin + p.v])
    R, c = world_from_cam[:3, :3], world_from_cam[:3, 3]
    cam = (corners - c) @ R  # camera-frame corners
    near = 1e-3
    poly = []
    for a, b in zip(cam, np.roll(cam, -1, axis=0)):  # Sutherland-Hodgman against z > near
        if a[2] > near:
            poly.append(a)
        if (a[2] > near) != (b[2] > near):
            poly.append(a + (b - a) * (near - a[2]) / (b[2] - a[2]))
    if not poly:
        return None
    q = np.asarray(poly)
    x = K[0, 0] * q[:, 0] / q[:, 2] + K[0, 2]
    y = K[1, 1] * q[:, 1] / q[:, 2] + K[1, 2]
    x0, x1 = max(0, int(np.floor(x.min())) - 1), min(w, int(np.ceil(x.max())) + 1)
    y0, y1 = max(0, int(np.floor(y.min())) - 1), min(h, int(np.ceil(y.max())) + 1)
    if x0 >= x1 or y0 >= y1:
        return None
    return x0, y0, x1, y1


def walk_cameras(n: int, eye: float = 1.6, step: float = 0.3, seed: int = 0) -> np.ndarray:
    """A walker's head camera: forward along +x, head bob, small turns left and right.

    ``step`` is metres per frame: 0.3 is a 1.5 m/s walk seen at 5 fps. At 0.12 to 0.15 m per
    frame with these head turns, COLMAP's CPU incremental mapper converges to a wrong, consistent
    motion on this scene (measured: 20 to 40 degrees rotation error, ~1 px reprojection error),
    while at 0.3 it recovers the cameras to 0.4% and 0.1 degree.
    """
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        x = -3.0 + step * i
        c = np.array([x, 0.3 * np.sin(0.15 * i), eye + 0.03 * np.sin(1.3 * i)])
        yaw = 0.35 * np.sin(0.2 * i) + 0.02 * rng.standard_normal()
        target = c + np.array([np.cos(yaw) * 4.0, np.sin(yaw) * 4.0, -1.2])
        out.append(look_at(c, target))
    return np.stack(out)
