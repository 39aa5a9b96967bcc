"""Face landmarks shared by the detector and the body models: 51 points of the 68-point face.

The fit compares the face in the image with the body's face through the 68-point annotation of
iBUG 300-W (dlib's), less its jaw contour: the 51 inner points (brows 17-26, nose 27-35, eyes
36-47, mouth 48-67, 0-based), which are SMPL-X's static face landmarks (``lmk_faces_idx``) and
sit at fixed places on the skin. (The contour's points slide over the cheek as the head turns;
SMPL-X models that with a dynamic contour, not used here.)

* **From MediaPipe's 468-point face mesh**: each 68-point landmark is one face-mesh point or
  the mean of two (``MEDIAPIPE_68``; the correspondence published with
  github.com/PeizhiYan/Mediapipe_2_Dlib_Landmarks, checked against anny's render in
  ``tests/test_face_landmarks.py``: every eye point near an eye bone, the mouth below the nose).
* **On anny**: the same face-mesh points on anny's surface, measured by rendering anny and
  running MediaPipe on the renders (``body/anny_face_table.py``), then the same means.
* **On SMPL-X**: its own 51 landmarks (``lmk_faces_idx``, ``lmk_bary_coords``), in this order.
"""

from __future__ import annotations

import functools

import numpy as np

# the 68 points in iBUG order as face-mesh indices (one, or two to average)
MEDIAPIPE_68: tuple[tuple[int, ...], ...] = (
    # jaw contour 0-16 (not fitted)
    (127,), (234,), (93,), (132, 58), (58, 172), (136,), (150,), (176,), (152,), (400,), (379,), (365,),
    (397, 288), (361,), (323,), (454,), (356,),
    # brows: the person's right 17-21, left 22-26
    (70,), (63,), (105,), (66,), (107,), (336,), (296,), (334,), (293,), (300,),
    # nose: the bridge 27-30, the base 31-35
    (168, 6), (197, 195), (5,), (4,), (75,), (97,), (2,), (326,), (305,),
    # eyes: right 36-41, left 42-47 (from the outer corner, upper lid first)
    (33,), (160,), (158,), (133,), (153,), (144,), (362,), (385,), (387,), (263,), (373,), (380,),
    # mouth: outer lip 48-59 from the right corner, inner lip 60-67
    (61,), (39,), (37,), (0,), (267,), (269,), (291,), (321,), (314,), (17,), (84,), (91,),
    (78,), (82,), (13,), (312,), (308,), (317,), (14,), (87,),
)
FITTED = tuple(range(17, 68))  # the 51 points the fit uses
NUM_FACE_POINTS = len(FITTED)
EYES = tuple(range(36 - 17, 48 - 17))  # among the 51
MOUTH = tuple(range(48 - 17, 68 - 17))


def _pairs() -> np.ndarray:
    """[51, 2] face-mesh indices per fitted point (a single index repeated)."""
    return np.array([(MEDIAPIPE_68[i] * 2)[:2] for i in FITTED])


def from_mediapipe(face: np.ndarray) -> np.ndarray:
    """[..., 468, 3] face-mesh landmarks (x, y, confidence) -> [..., 51, 3]: the pairs' mean
    position, and their lower confidence (0 where either is missing)."""
    face = np.asarray(face, dtype=np.float64)
    p = _pairs()
    a, b = face[..., p[:, 0], :], face[..., p[:, 1], :]
    out = (a + b) / 2
    out[..., 2] = np.minimum(a[..., 2], b[..., 2])
    out[out[..., 2] <= 0] = 0.0
    return out


def fitted_points(face: np.ndarray | None) -> np.ndarray | None:
    """The fit's 51 face points [T, 51, 3] from ``keypoints.npz: face``: MediaPipe's 468 face-mesh
    points (converted) or the 51 already; None without a face."""
    if face is None:
        return None
    face = np.asarray(face)
    if face.shape[1] == NUM_FACE_POINTS:
        return face.astype(np.float64)
    if face.shape[1] >= 468:
        return from_mediapipe(face[:, :468])
    from ..errors import InputError

    raise InputError(f"keypoints face: {face.shape[1]} landmarks per frame; expected 468 (MediaPipe's face mesh) "
                     f"or {NUM_FACE_POINTS} (body.face_landmarks.FITTED)")


def to_mediapipe(points: np.ndarray) -> np.ndarray:
    """[..., 51, 3] fitted points -> [..., 468, 3] face-mesh points (both of a pair get the
    point; the face-mesh points not among the 51 are zero: not seen). For detectors that give
    only these points, and for the synthetic detections."""
    points = np.asarray(points, dtype=np.float64)
    out = np.zeros(points.shape[:-2] + (468, points.shape[-1]))
    for k, pair in enumerate(_pairs()):
        out[..., pair, :] = points[..., k:k + 1, :]
    return out


def face_forward(points: np.ndarray) -> np.ndarray:
    """[..., 3] the unit direction out of a face from its 51 3D points: across the eyes (the
    person's right to left) crossed with up (the mouth to the eyes and brows), so it does not
    depend on the body model's axes."""
    p = np.asarray(points, dtype=np.float64)
    left = p[..., [i - 17 for i in range(42, 48)], :].mean(-2) - p[..., [i - 17 for i in range(36, 42)], :].mean(-2)
    up = p[..., : 48 - 17, :].mean(-2) - p[..., 48 - 17:, :].mean(-2)
    f = np.cross(left, up)
    return f / np.linalg.norm(f, axis=-1, keepdims=True)


@functools.lru_cache(maxsize=1)
def anny_table() -> tuple[np.ndarray, np.ndarray]:
    """anny's face points as (triangles [51, 2], barycentric [51, 2, 3]): each fitted point is the
    mean of two surface points (the pair), each a triangle of anny's mesh and weights."""
    from .anny_face_table import TABLE

    data = np.load(TABLE)
    p = _pairs()
    return data["triangles"][p], data["barycentric"][p].astype(np.float64)
