"""Video input: decode a video file or an image folder, subsample in time, cap the size.

Every kept frame remembers its index in the original sequence, so results can always be laid
back onto the source video.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import cv2
import numpy as np

from ..errors import InputError

VIDEO_SUFFIXES = {".mp4", ".avi", ".mov", ".mkv", ".m4v", ".webm"}
IMAGE_SUFFIXES = {".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff"}


@dataclass
class VideoInfo:
    path: Path
    fps: float  # NaN for an image folder
    num_frames: int  # as reported by the container (may be approximate for videos)
    size: tuple[int, int]  # (width, height) of the source


def select_indices(num_frames: int, source_fps: float, target_fps: float | None) -> np.ndarray:
    """Indices of the frames to keep so that the kept sequence runs at about ``target_fps``.

    Frame ``i`` (time ``i / source_fps``) is kept when it is the first frame at or after the
    next target sample time ``k / target_fps``. With no target, or a target at or above the
    source rate, every frame is kept.

    >>> select_indices(10, 30.0, 10.0).tolist()
    [0, 3, 6, 9]
    """
    if target_fps is None or not math.isfinite(source_fps) or target_fps >= source_fps:
        return np.arange(num_frames)
    if target_fps <= 0:
        raise ValueError(f"target fps must be positive, got {target_fps}")
    step = source_fps / target_fps
    # the first source index at or after each sample time; a tiny epsilon absorbs float error
    idx = np.ceil(np.arange(0, num_frames, step) - 1e-9).astype(np.int64)
    return np.unique(idx[idx < num_frames])


def resize_to_max(image: np.ndarray, max_size: int | None) -> tuple[np.ndarray, float]:
    """Downscale so that the long side is at most ``max_size``; returns the image and the scale."""
    h, w = image.shape[:2]
    if max_size is None or max(h, w) <= max_size:
        return image, 1.0
    s = max_size / max(h, w)
    size = (max(1, round(w * s)), max(1, round(h * s)))
    return cv2.resize(image, size, interpolation=cv2.INTER_AREA), size[0] / w


def _image_files(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file())


def probe(path: str | Path) -> VideoInfo:
    """Check that ``path`` is a readable video or image folder and describe it."""
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: file not found")
    if path.is_dir():
        files = _image_files(path)
        if not files:
            raise InputError(f"{path}: no images ({', '.join(sorted(IMAGE_SUFFIXES))}) in this folder")
        first = cv2.imread(str(files[0]))
        if first is None:
            raise InputError(f"{files[0]}: cannot be decoded as an image")
        return VideoInfo(path, float("nan"), len(files), (first.shape[1], first.shape[0]))
    if path.suffix.lower() not in VIDEO_SUFFIXES:
        raise InputError(f"{path}: not a video ({', '.join(sorted(VIDEO_SUFFIXES))}) or an image folder")
    if path.stat().st_size == 0:
        raise InputError(f"{path}: empty file")
    cap = cv2.VideoCapture(str(path))
    try:
        ok, frame = cap.read() if cap.isOpened() else (False, None)
        if not ok or frame is None:
            raise InputError(f"{path}: no frame could be decoded (corrupt or unsupported video)")
        fps = cap.get(cv2.CAP_PROP_FPS)
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    finally:
        cap.release()
    if not fps or not math.isfinite(fps) or fps <= 0:
        raise InputError(f"{path}: the video reports no frame rate")
    return VideoInfo(path, float(fps), n, (frame.shape[1], frame.shape[0]))


def iter_frames(path: str | Path, target_fps: float | None = None, max_size: int | None = None,
                max_frames: int | None = None, source_fps: float | None = None,
                ) -> Iterator[tuple[int, float, np.ndarray, float]]:
    """Yield ``(original_index, time_s, image_bgr, scale)`` for each kept frame.

    ``source_fps`` overrides the container's rate, and gives image folders a rate (without it
    an image folder keeps every image and times are frame numbers).
    """
    info = probe(path)
    fps = source_fps if source_fps is not None else info.fps
    if target_fps is not None and not target_fps > 0:
        raise InputError(f"fps {target_fps}: the target frame rate must be positive")
    if max_frames is not None and max_frames < 1:
        raise InputError(f"max_frames {max_frames}: keep at least one frame")
    kept = 0
    if info.path.is_dir():
        files = _image_files(info.path)
        for i in select_indices(len(files), fps, target_fps):
            if max_frames is not None and kept >= max_frames:
                return
            img = cv2.imread(str(files[i]))
            if img is None:
                raise InputError(f"{files[i]}: cannot be decoded as an image")
            if (img.shape[1], img.shape[0]) != info.size:
                raise InputError(f"{files[i]}: {img.shape[1]}x{img.shape[0]} pixels, but {files[0].name} is "
                                 f"{info.size[0]}x{info.size[1]}; the images of a sequence must share one size")
            img, s = resize_to_max(img, max_size)
            kept += 1
            yield int(i), (i / fps if math.isfinite(fps) else float(i)), img, s
        return
    # A video's frame count is only a hint; decode sequentially and select on the fly.
    step = 1.0 if target_fps is None or target_fps >= fps else fps / target_fps
    next_t = 0.0
    cap = cv2.VideoCapture(str(info.path))
    try:
        i = 0
        while True:
            ok, img = cap.read()
            if not ok:
                break
            if i >= next_t - 1e-9:
                if max_frames is not None and kept >= max_frames:
                    break
                next_t += step
                while next_t <= i:  # never fall behind (variable rate / rounding)
                    next_t += step
                img, s = resize_to_max(img, max_size)
                kept += 1
                yield i, i / fps, img, s
            i += 1
    finally:
        cap.release()
    if kept == 0:
        raise InputError(f"{info.path}: no frame could be decoded (corrupt or unsupported video)")
    stopped_early = max_frames is None or kept < max_frames
    if stopped_early and info.num_frames > 0 and i < info.num_frames - max(2, 0.01 * info.num_frames):
        raise InputError(f"{info.path}: decoding stopped at frame {i} of the {info.num_frames} the file "
                         f"declares (truncated or damaged); re-encode it, or keep the first part with "
                         f"--max-frames {kept}")
