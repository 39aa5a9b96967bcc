"""How far the whole image moved between consecutive frames: the head's turn, seen in pixels.

A head turn throws everyone in view across the image together (a rendered greeting through a
headset: 170 px in one frame, where the people's boxes are 60-120 px wide), so a box from the
frame before overlaps nobody and the tracker splits every track there. Phase correlation of the
two frames, downscaled (``SCALE``), gives that common shift: on the crowd renders it predicted the
partner's move within 10 px on jumps of 80-170 px (docs/decisions.md, *The image's own motion in
the tracker*). People moving on their own, or a camera that follows one person (the background
streams, the person stays), are not a shift of the whole image; the tracker therefore matches a
box where it was first, and where the image's motion puts it only for what is left unmatched
(:mod:`.tracking`).
"""

from __future__ import annotations

import cv2
import numpy as np

SCALE = 4  # the frames are compared at 1/SCALE of their size (about 1 ms a pair at 960 px)
# a step shorter than this fraction of the frame's width is taken as none: on the shared static-camera
# clip (glamr-basketball) phase correlation drifts 1-5 px a frame, 200 px over 100 frames, and a box
# that moves this little still overlaps itself, so the tracker needs no help there
MIN_STEP = 0.02


class ImageMotion:
    """Feed frames in order (:meth:`add`); :attr:`offsets` is then [T, 2], the image's cumulative
    shift in pixels (x right, y down) from the first frame to each."""

    def __init__(self) -> None:
        self._prev: np.ndarray | None = None
        self._window: np.ndarray | None = None
        self._steps: list[np.ndarray] = []

    def add(self, rgb: np.ndarray) -> np.ndarray:
        """The shift from the previous frame to this one (zero for the first frame, where the
        frames differ in size, or under ``MIN_STEP``)."""
        grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
        small = cv2.resize(grey, (max(grey.shape[1] // SCALE, 8), max(grey.shape[0] // SCALE, 8)),
                           interpolation=cv2.INTER_AREA).astype(np.float32)
        step = np.zeros(2)
        if self._prev is not None and self._prev.shape == small.shape:
            if self._window is None or self._window.shape != small.shape:
                self._window = cv2.createHanningWindow(small.shape[::-1], cv2.CV_32F)
            (dx, dy), _ = cv2.phaseCorrelate(self._prev, small, self._window)
            step = np.array([dx, dy]) * (grey.shape[1] / small.shape[1], grey.shape[0] / small.shape[0])
            if np.hypot(*step) < MIN_STEP * grey.shape[1]:
                step = np.zeros(2)
        self._prev = small
        self._steps.append(step)
        return step

    @property
    def offsets(self) -> np.ndarray:
        return np.cumsum(np.array(self._steps).reshape(-1, 2), axis=0)
