"""OpenPose JSON keypoint files (format 1.x): read a folder, write one file per frame.

A file holds ``{"version": 1.3, "people": [{"pose_keypoints_2d": [x, y, c, ...],
"hand_left_keypoints_2d": [...], "hand_right_keypoints_2d": [...], "face_keypoints_2d": [...]}]}``.
The skeleton is known only from the number of pose points: 18 is COCO-18, 25 is BODY_25 *or*
BODY_25B, which are told apart by where point 1 lies (BODY_25's neck sits between the shoulders,
BODY_25B's point 1 is the left eye), unless the caller names the skeleton.

OpenPose puts the pixel origin at the first pixel's centre; this package puts it at its corner
(see :mod:`egomocap.types`), so reading adds 0.5 and writing subtracts it. A point with
confidence 0 is written as ``0, 0, 0`` as OpenPose does.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from ..atomic import write_text
from ..body import joint_sets
from ..errors import InputError

OPENPOSE_OFFSET = 0.5
SKELETONS = {18: ("coco18",), 25: ("body25", "body25b")}
HAND_POINTS = 21


def to_internal_pixels(xy: np.ndarray) -> np.ndarray:
    """OpenPose / OpenCV pixel coordinates (origin at the first pixel's centre) to ours."""
    return xy + OPENPOSE_OFFSET


def to_openpose_pixels(xy: np.ndarray) -> np.ndarray:
    return xy - OPENPOSE_OFFSET


def frame_number(path: Path) -> int:
    """The frame number in a file name: the last group of digits (``cam01.0042.json`` -> 42)."""
    digits = re.findall(r"\d+", path.name.replace("_keypoints", ""))
    if not digits:
        raise InputError(f"{path}: no frame number in the file name")
    return int(digits[-1])


def list_files(folder: Path) -> list[Path]:
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"{folder}: OpenPose folder not found")
    files = sorted(folder.glob("*.json"), key=frame_number)
    if not files:
        raise InputError(f"{folder}: no *.json OpenPose files")
    return files


def _points(path: Path, person: dict, key: str, n: int | None) -> np.ndarray | None:
    values = person.get(key) or []
    if len(values) == 0:
        return None
    if len(values) % 3:
        raise InputError(f"{path}: '{key}' has {len(values)} values, not a multiple of 3 (x, y, c)")
    a = np.asarray(values, dtype=np.float64).reshape(-1, 3)
    if n is not None and len(a) != n:
        raise InputError(f"{path}: '{key}' has {len(a)} points, expected {n}")
    return a


def read_file(path: Path) -> list[dict[str, np.ndarray | None]]:
    """The people of one file: dicts with 'pose' [J, 3] and 'hand_left'/'hand_right' [21, 3] or None.

    Coordinates are converted to this package's pixel convention; zero-confidence points are
    kept with confidence 0.
    """
    try:
        d = json.loads(Path(path).read_text())
    except json.JSONDecodeError as e:
        raise InputError(f"{path}: not valid JSON ({e.msg} at line {e.lineno} column {e.colno})") from e
    except OSError as e:
        raise InputError(f"{path}: cannot read ({e.strerror})") from e
    if not isinstance(d, dict) or not isinstance(d.get("people"), list):
        raise InputError(f"{path}: not an OpenPose file (no 'people' list)")
    people = []
    for p in d["people"]:
        if not isinstance(p, dict):
            raise InputError(f"{path}: an entry of 'people' is not an object")
        pose = _points(path, p, "pose_keypoints_2d", None)
        if pose is None:
            continue
        if len(pose) not in SKELETONS:
            raise InputError(f"{path}: {len(pose)} pose points is not a known OpenPose skeleton "
                             f"(18 = COCO-18, 25 = BODY_25 or BODY_25B)")
        out = {"pose": pose}
        for side in ("left", "right"):
            out[f"hand_{side}"] = _points(path, p, f"hand_{side}_keypoints_2d", HAND_POINTS)
        for a in out.values():
            if a is not None:
                a[:, :2] = np.where(a[:, 2:] > 0, to_internal_pixels(a[:, :2]), 0.0)
        people.append(out)
    return people


def guess_skeleton(poses: list[np.ndarray]) -> str:
    """COCO-18, BODY_25 or BODY_25B, from the point count and the geometry of point 1."""
    n = len(poses[0])
    if n == 18:
        return "coco18"
    # BODY_25: point 1 (neck) is the midpoint of points 2 and 5 (shoulders).
    # BODY_25B: point 1 is the left eye, 2 the right eye, 5 the left shoulder.
    ratios = []
    for p in poses:
        if (p[[1, 2, 5], 2] > 0).all():
            width = np.linalg.norm(p[2, :2] - p[5, :2])
            if width > 1:
                ratios.append(np.linalg.norm(p[1, :2] - 0.5 * (p[2, :2] + p[5, :2])) / width)
    if not ratios:
        return "body25"
    return "body25" if np.median(ratios) < 0.2 else "body25b"


def write_frame(path: Path, body: np.ndarray, hand_left: np.ndarray | None = None,
                hand_right: np.ndarray | None = None) -> None:
    """One OpenPose file with one person; arrays in this package's pixel convention."""

    def flat(a: np.ndarray | None) -> list[float]:
        if a is None:
            return []
        a = np.asarray(a, dtype=np.float64).copy()
        seen = a[:, 2] > 0
        a[:, :2] = np.where(seen[:, None], to_openpose_pixels(a[:, :2]), 0.0)
        a[~seen] = 0.0
        return [float(v) for v in a.reshape(-1)]

    person = {"person_id": [-1], "pose_keypoints_2d": flat(body), "face_keypoints_2d": [],
              "hand_left_keypoints_2d": flat(hand_left), "hand_right_keypoints_2d": flat(hand_right),
              "pose_keypoints_3d": [], "face_keypoints_3d": [], "hand_left_keypoints_3d": [],
              "hand_right_keypoints_3d": []}
    write_text(path, json.dumps({"version": 1.3, "people": [person]}))


def split_hands(xyc: np.ndarray, joint_set: str) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Split a ``NAME+hands`` array [..., J, 3] into body, left hand, right hand."""
    if not joint_set.endswith(joint_sets.HANDS_SUFFIX):
        return xyc, None, None
    nb = len(joint_sets.names(joint_sets.body_set(joint_set)))
    return xyc[..., :nb, :], xyc[..., nb:nb + HAND_POINTS, :], xyc[..., nb + HAND_POINTS:, :]
