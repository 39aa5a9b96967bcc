"""The kept frames (and their feature masks) as images made when used, not all held at once.

A frame at 960x540 is 1.5 MB as a BGR array and its feature mask 0.5 MB, so a 10-minute clip at
10 fps (6,000 frames) held whole would take 12 GB before any step ran. The camera stage's steps
use each frame once or a few times, near in time (the motion test's pairs, the rotation track's
features, the bridge's neighbours, the dense step's keyframes and their neighbours), so a frame
is read (or its mask drawn) when a step asks for it, and the last few are kept.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

KEEP = 32  # the frames kept after use: the dense step's keyframe and its neighbours, a bridge's reach


class LazyImages(Sequence):
    """``n`` images, image ``i`` made by ``make(i)`` when first asked for; the ``keep`` last used
    stay in memory. Indexing, ``len``, iteration and slices (a list) as a list of arrays."""

    def __init__(self, make: Callable[[int], np.ndarray], n: int, keep: int = KEEP):
        self._make, self._n, self._keep = make, n, keep
        self._cache: OrderedDict[int, np.ndarray] = OrderedDict()

    def __len__(self) -> int:
        return self._n

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(self._n))]
        i = int(i)
        if i < 0:
            i += self._n
        if not 0 <= i < self._n:
            raise IndexError(f"image {i} of {self._n}")
        if i in self._cache:
            self._cache.move_to_end(i)
            return self._cache[i]
        img = self._make(i)
        self._cache[i] = img
        if len(self._cache) > self._keep:
            self._cache.popitem(last=False)
        return img


def read_frames(paths: list[Path]) -> LazyImages:
    """The frames at ``paths`` (BGR, as ``cv2.imread`` reads them), read on use."""
    import cv2

    from ..errors import InputError

    def read(i: int) -> np.ndarray:
        img = cv2.imread(str(paths[i]))
        if img is None:
            raise InputError(f"{paths[i]}: cannot read this frame (missing or not an image); "
                             "run the frames stage again (--force frames)")
        return img

    return LazyImages(read, len(paths))


def mapped(images: Sequence, fn: Callable[[np.ndarray], np.ndarray]) -> LazyImages:
    """``fn`` of each of ``images``, made on use."""
    return LazyImages(lambda i: fn(images[i]), len(images))
