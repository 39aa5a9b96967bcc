"""Scene textures cut from real photographs, for rendered scenes that look like places.

A texture is a mosaic: the square is split, guillotine fashion, into rectangles (slabs of
pavement, panels of a facade), and each rectangle holds a crop of one photograph at its own
scale, mirrored or not, with its own colour balance. Crops that are nearly flat (sky, a
white wall in shade) are drawn again a few times, so that a wall is not all sky, but are
not excluded: real places have blank stretches and SfM must live with them.

Any folder of photographs works (``SynthSpec.scene_photos``); the shared
``../shared/data/sfm/sacre_coeur`` holds ten of streets and a church. Photographs are never
copied into the project: they are read from the folder the user names.
"""

from __future__ import annotations

import functools
from pathlib import Path

import cv2
import numpy as np

PHOTO_SUFFIXES = (".jpg", ".jpeg", ".png")
LONG_SIDE = 1024  # px: photographs are read at most this large (crops are resized anyway)
FLAT_GRADIENT = 6.0  # mean |Sobel| of a grey crop below which it is drawn again (sky measures 1-3)
REDRAWS = 6


@functools.lru_cache(maxsize=8)
def photographs(folder: str) -> tuple[np.ndarray, ...]:
    """The folder's photographs (sorted by name), BGR, the long side at most ``LONG_SIDE``."""
    paths = sorted(p for p in Path(folder).iterdir() if p.suffix.lower() in PHOTO_SUFFIXES) \
        if Path(folder).is_dir() else []
    out = []
    for p in paths:
        im = cv2.imread(str(p), cv2.IMREAD_COLOR)
        if im is None:
            raise ValueError(f"{p}: not a readable image (scene photographs)")
        s = LONG_SIDE / max(im.shape[:2])
        out.append(cv2.resize(im, None, fx=s, fy=s, interpolation=cv2.INTER_AREA) if s < 1 else im)
    if not out:
        raise ValueError(f"{folder}: no photographs ({', '.join(PHOTO_SUFFIXES)}) to texture the scene with")
    for im in out:
        im.flags.writeable = False
    return tuple(out)


def split(width: int, height: int, rng: np.random.Generator, smallest: int, largest: int
          ) -> list[tuple[int, int, int, int]]:
    """Rectangles (x0, y0, x1, y1) that tile a ``width`` x ``height`` texture: each cut along its
    longer side between 30% and 70%, always while that side is over ``largest``, then at random,
    none cut thinner than ``smallest``."""
    todo, done = [(0, 0, width, height)], []
    while todo:
        x0, y0, x1, y1 = todo.pop()
        w, h = x1 - x0, y1 - y0
        if max(w, h) < 2 * smallest or (max(w, h) <= largest and rng.random() < 0.4):
            done.append((x0, y0, x1, y1))
            continue
        if w >= h:
            x = x0 + int(np.clip(rng.uniform(0.3, 0.7) * w, smallest, w - smallest))
            todo += [(x0, y0, x, y1), (x, y0, x1, y1)]
        else:
            y = y0 + int(np.clip(rng.uniform(0.3, 0.7) * h, smallest, h - smallest))
            todo += [(x0, y0, x1, y), (x0, y, x1, y1)]
    return done


def crop(photo: np.ndarray, w: int, h: int, rng: np.random.Generator) -> np.ndarray:
    """A ``w`` x ``h`` patch of ``photo``: a crop of 0.4 to 1.5 times that size (as the photo
    allows; mostly details, so that one building is not on every wall), resized to it, mirrored
    half the time, its channels scaled by 0.85-1.15."""
    ph, pw = photo.shape[:2]
    s = min(rng.uniform(0.4, 1.5), pw / w, ph / h)
    cw, ch = max(2, int(w * s)), max(2, int(h * s))
    x, y = int(rng.integers(0, pw - cw + 1)), int(rng.integers(0, ph - ch + 1))
    patch = cv2.resize(photo[y:y + ch, x:x + cw], (w, h), interpolation=cv2.INTER_AREA if s > 1 else cv2.INTER_LINEAR)
    if rng.random() < 0.5:
        patch = patch[:, ::-1]
    gain = rng.uniform(0.85, 1.15, 3) * rng.uniform(0.8, 1.2)
    return np.clip(patch * gain, 0, 255).astype(np.uint8)


def flatness(patch: np.ndarray) -> float:
    grey = cv2.cvtColor(patch, cv2.COLOR_BGR2GRAY).astype(np.float32)
    gx, gy = cv2.Sobel(grey, cv2.CV_32F, 1, 0), cv2.Sobel(grey, cv2.CV_32F, 0, 1)
    return float(np.abs(gx).mean() + np.abs(gy).mean()) / 2


PATCH_M = (0.3, 1.5)  # m: the smallest and largest side of a mosaic's pieces (paving slabs, facade panels)
PX_PER_M = 128  # a mosaic's resolution: a metre at 2 m fills 210 px of a 420 px-focal frame, so this is sharp to ~4 m
MAX_SIDE = 4096


@functools.lru_cache(maxsize=32)
def photo_texture(width: int, height: int, seed: int, folder: str, smallest: int, largest: int) -> np.ndarray:
    """A ``width`` x ``height`` mosaic of the folder's photographs, pieces of ``smallest`` to
    about ``largest`` px a side, the same for the same seed (read-only, kept per process as
    ``noise_texture`` is). Row 0 is the top of the photographs."""
    photos = photographs(folder)
    rng = np.random.default_rng([seed, 31])
    out = np.empty((height, width, 3), np.uint8)
    for x0, y0, x1, y1 in split(width, height, rng, smallest, largest):
        for _ in range(REDRAWS):
            patch = crop(photos[rng.integers(len(photos))], x1 - x0, y1 - y0, rng)
            if flatness(patch) >= FLAT_GRADIENT:
                break
        out[y0:y1, x0:x1] = patch
    out.flags.writeable = False
    return out


def scene_texture(size: int, seed: int, photos: str | None = None, extent: tuple[float, float] = (1.0, 1.0),
                  upright: bool = False) -> np.ndarray:
    """The texture of one surface ``extent`` metres (along its u, v edges): a mosaic of the
    photographs in the folder ``photos`` where given (``PX_PER_M``, its aspect the surface's, so
    that nothing is stretched; ``upright``: a vertical surface whose v points up, so the
    photographs' tops are at its top), else ``size`` px square dead-leaves noise (as every
    render before the photographs)."""
    if photos is None:
        from .textured_scene import noise_texture

        return noise_texture(size, seed)
    px_per_m = min(PX_PER_M, MAX_SIDE / max(extent))
    w, h = (max(8, round(e * px_per_m)) for e in extent)
    smallest, largest = (max(4, round(m * px_per_m)) for m in PATCH_M)
    tex = photo_texture(w, h, seed, str(photos), smallest, largest)
    return np.ascontiguousarray(tex[::-1]) if upright else tex  # the render's rows run along v: up a wall
