"""MediaPipe (0.10.21, ``mp.solutions``, models inside the wheel): body, hands and face per frame.

Two MediaPipe graphs run:

* **Holistic** gives the final keypoints: BlazePose's 33 body points with visibility, 21 points
  per hand and 468 face landmarks. In ``video`` mode it tracks between frames (its region of
  interest follows the person), in ``image`` mode every frame is detected afresh.
* **A people scan** finds everyone in view: BlazePose sees one person per call, so the scan
  runs it, paints that person's box grey, and runs it again, up to ``max_people`` times. The
  tracker (:mod:`.tracking`) links these boxes over time and picks the partner. With one person
  in view Holistic runs on the full frame; with several it runs on a square crop around the
  partner's box with the others painted out, so it cannot jump to them (and the stage discards
  a result that matches another track better than the partner's,
  :func:`egomocap.keypoints.stage.belongs_to_partner`).

Coordinates: MediaPipe's normalised ``(x, y)`` are fractions of the image width and height with
the origin at the image's top-left *corner*, which is this package's convention, so pixels are
exactly ``x * W`` and ``y * H`` (:func:`landmarks_to_pixels`).
"""

from __future__ import annotations

import cv2
import numpy as np

from ..body import joint_sets
from .tracking import box_of, intersection

JOINT_SET = "mediapipe33+hands"
N_BODY = 33
N_HAND = 21
N_FACE = 468
SCAN_FILL = 127
SCAN_GROW = 0.15  # grow a found person's box by this fraction per side before painting it out
CROP_GROW = 1.6  # the partner's crop is this many times their box's long side
CROP_SIZE = 512


def landmarks_to_pixels(landmarks, width: int, height: int, visibility: bool = True) -> np.ndarray:
    """[N, 3] pixel x, y and confidence from a MediaPipe NormalizedLandmarkList."""
    out = np.array([[lm.x * width, lm.y * height, lm.visibility if visibility else 1.0]
                    for lm in landmarks.landmark], dtype=np.float64)
    out[:, 2] = np.clip(out[:, 2], 0.0, 1.0)
    return out


# A face whose body looks away is on the back of a head: BlazePose's metric 3D points put the
# nose this far (metres) behind the ears' midpoint, seen from the camera, or more. Measured on
# the shared clips (nose minus ears' depth, Holistic in video mode): the egocentric partner
# facing the wearer -0.10 to -0.13 in every frame with a face; the walker of the pexels
# follow-shot, seen from behind, +0.15 in all 60, and Holistic's face mesh on the back of his
# head in 2 of them. A face turned by yaw q gives about -0.11 cos q: 0.03 is q of about 105 deg,
# past the profile (where a face's features are still seen) and short of the back.
FACE_AWAY_M = 0.03


def faces_away(world: np.ndarray) -> bool:
    """Whether the body of BlazePose's metric 3D points ``world`` [33, 3+] (x, y, z: z away from
    the camera) faces away from the camera: its nose ``FACE_AWAY_M`` or more behind its ears."""
    w = np.asarray(world, np.float64)
    return bool(w[0, 2] - (w[7, 2] + w[8, 2]) / 2 >= FACE_AWAY_M)


# BlazePose's metric 3D body points (``pose_world_landmarks``): metres, the origin between the hips,
# axes the image's (x right, y down, z away from the camera), so a bone's direction in them is its
# direction in the camera frame. Against the truth on the 12 dressed rendered sequences (``python
# benchmarks/pose3d_bones.py``): 13 deg median over the limbs and the trunk (arms 18-28, legs 10-14),
# where the fit without them had 15 (arms 23-38); turned onto the ray through the person (the network
# sees a crop round them) they were no closer (docs/decisions.md, *BlazePose's 3D bones*).


def grow(box: np.ndarray, frac: float, width: int, height: int) -> tuple[int, int, int, int]:
    w, h = box[2] - box[0], box[3] - box[1]
    x0 = int(max(0, np.floor(box[0] - frac * w)))
    y0 = int(max(0, np.floor(box[1] - frac * h)))
    x1 = int(min(width, np.ceil(box[2] + frac * w)))
    y1 = int(min(height, np.ceil(box[3] + frac * h)))
    return x0, y0, x1, y1


def windows(width: int, height: int) -> list[tuple[int, int, int]]:
    """Square windows (x0, y0, side) along the long side of the image, overlapping by half."""
    side = min(width, height)
    long = max(width, height)
    if long < 1.2 * side:
        return []
    starts = sorted({*range(0, long - side, side // 2), long - side})
    return [(s, 0, side) if width >= height else (0, s, side) for s in starts]


def merge_fragments(people: list[np.ndarray], contained: float = 0.5) -> list[np.ndarray]:
    """Drop a detection whose box lies mostly inside a larger one's (duplicates included).

    BlazePose in image mode sometimes fits a fragment of a person (the legs, say); painting the
    fragment out and detecting again then finds the rest of the same person. Two boxes sharing
    more than ``contained`` of the smaller one's area are one person; the larger box is kept.
    """
    boxes = [box_of(p) for p in people]
    area = lambda b: max(b[2] - b[0], 1e-6) * max(b[3] - b[1], 1e-6)  # noqa: E731
    order = sorted(range(len(people)), key=lambda i: -area(boxes[i]))
    kept: list[int] = []
    for i in order:
        b = boxes[i]
        if all(intersection(b, boxes[k]) / area(b) <= contained for k in kept):
            kept.append(i)
    return [people[i] for i in sorted(kept)]


class MediaPipeDetector:
    """Holistic keypoints of one person per frame, and a scan for everyone in view."""

    def __init__(self, mode: str = "video"):
        import mediapipe as mp

        if mode not in ("video", "image"):
            raise ValueError(f"mode must be video or image, got {mode}")
        self._mode = mode
        self._holistic = mp.solutions.holistic.Holistic(static_image_mode=(mode == "image"),
                                                        model_complexity=1)
        self._static = None  # a per-image Holistic for retries, made when first needed
        self._crop = None  # a video-mode Holistic for crops around the partner (its own tracking)
        # only the model_complexity=1 landmark model ships inside the wheel (0 and 2 are downloaded)
        self._scan = mp.solutions.pose.Pose(static_image_mode=True, model_complexity=1)

    def close(self) -> None:
        self._holistic.close()
        self._scan.close()
        for g in (self._static, self._crop):
            if g is not None:
                g.close()

    def __enter__(self) -> "MediaPipeDetector":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _find_all(self, rgb: np.ndarray, max_people: int) -> list[np.ndarray]:
        """Repeated detection, painting each person found out before the next call."""
        h, w = rgb.shape[:2]
        img, people = rgb, []
        for _ in range(max_people):
            r = self._scan.process(img)
            if r.pose_landmarks is None:
                break
            kp = landmarks_to_pixels(r.pose_landmarks, w, h)
            box = box_of(kp)
            if box is None:
                break
            people.append(kp)
            x0, y0, x1, y1 = grow(box, SCAN_GROW, w, h)
            img = img.copy() if img is rgb else img
            img[y0:y1, x0:x1] = SCAN_FILL
        return people

    def scan_people(self, rgb: np.ndarray, max_people: int) -> list[np.ndarray]:
        """Body keypoints [33, 3] of each person found in the frame and in square windows of it.

        BlazePose's detector can miss everyone in a frame that holds two people (measured: a
        960x410 frame with a person on each side gives no detection, while each half alone gives
        its person), so the scan also looks in overlapping square windows across the long side.
        """
        h, w = rgb.shape[:2]
        people = self._find_all(rgb, max_people)
        for x0, y0, side in windows(w, h):
            crop = np.ascontiguousarray(rgb[y0:y0 + side, x0:x0 + side])
            for kp in self._find_all(crop, max_people):
                people.append(kp + np.array([x0, y0, 0.0]))
        return merge_fragments(people)[:max_people]

    def holistic(self, rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Keypoints [75, 3] (body 33, left hand 21, right hand 21), face [468, 3] and BlazePose's
        metric 3D body points [33, 4] (``Keypoints2D.pose3d``'s axes) of one frame.

        In video mode, a frame where tracking finds nobody is tried again by a fresh per-image
        Holistic: measured, after two empty frames video-mode Holistic missed the walker for
        the next four frames, which the per-image graph finds. Nobody found: all-zero arrays.
        """
        out = self._run_holistic(rgb)
        if self._mode == "video" and not (out[0][:, 2] > 0).any():
            out = self._run_holistic(rgb, static=True)
        return out

    def holistic_crop(self, rgb: np.ndarray, box: np.ndarray, paint: list[np.ndarray] = (), static: bool = False
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Holistic on a square crop around ``box`` (others painted out), in full-image pixels (the
        3D points as they come: the crop is the image's axes, unrotated).

        The crop is ``CROP_GROW`` times the box's long side, padded grey where it leaves the
        image, and resized to ``CROP_SIZE`` so that video mode sees frames of one size. The crops
        have their own video-mode graph, which tracks from crop to crop; ``static``: the per-image
        graph instead (no tracking: a fresh detection).
        """
        h, w = rgb.shape[:2]
        img = rgb
        if len(paint):
            img = rgb.copy()
            for b in paint:
                x0, y0, x1, y1 = grow(b, 0.05, w, h)
                img[y0:y1, x0:x1] = SCAN_FILL
            x0, y0, x1, y1 = grow(box, 0.05, w, h)
            img[y0:y1, x0:x1] = rgb[y0:y1, x0:x1]
        side = int(np.ceil(max(box[2] - box[0], box[3] - box[1], 32) * CROP_GROW))
        cx0 = int(round((box[0] + box[2]) / 2 - side / 2))
        cy0 = int(round((box[1] + box[3]) / 2 - side / 2))
        canvas = np.full((side, side, 3), SCAN_FILL, np.uint8)
        sx0, sy0, sx1, sy1 = max(cx0, 0), max(cy0, 0), min(cx0 + side, w), min(cy0 + side, h)
        if sx1 > sx0 and sy1 > sy0:
            canvas[sy0 - cy0:sy1 - cy0, sx0 - cx0:sx1 - cx0] = img[sy0:sy1, sx0:sx1]
        canvas = cv2.resize(canvas, (CROP_SIZE, CROP_SIZE), interpolation=cv2.INTER_AREA)
        kps, face, world = self._run_holistic(canvas, static=static, crop=not static)
        for a in (kps, face):  # crop pixels (corner origin) to image pixels: exact affine map
            seen = a[:, 2] > 0
            a[seen, :2] = a[seen, :2] * (side / CROP_SIZE) + np.array([cx0, cy0])
        return kps, face, world

    def _run_holistic(self, img: np.ndarray, static: bool = False, crop: bool = False
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        import mediapipe as mp

        h, w = img.shape[:2]
        if static and self._static is None:
            self._static = mp.solutions.holistic.Holistic(static_image_mode=True, model_complexity=1)
        if crop and self._crop is None:
            self._crop = mp.solutions.holistic.Holistic(static_image_mode=(self._mode == "image"), model_complexity=1)
        graph = self._static if static else self._crop if crop else self._holistic
        r = graph.process(img)
        kps = np.zeros((N_BODY + 2 * N_HAND, 3))
        face = np.zeros((N_FACE, 3))
        world3d = np.zeros((N_BODY, 4))
        if r.pose_landmarks is None:
            return kps, face, world3d
        body = landmarks_to_pixels(r.pose_landmarks, w, h)
        kps[:N_BODY] = body
        names = joint_sets.names("mediapipe33")
        # hand landmarks carry no visibility: they inherit that of the pose's wrist
        for k, (side, lms) in enumerate((("left", r.left_hand_landmarks), ("right", r.right_hand_landmarks))):
            if lms is not None:
                hand = landmarks_to_pixels(lms, w, h, visibility=False)
                hand[:, 2] = body[names.index(f"{side}_wrist"), 2]
                kps[N_BODY + k * N_HAND:N_BODY + (k + 1) * N_HAND] = hand
        world = r.pose_world_landmarks
        if world is not None:
            world3d[:] = [(lm.x, lm.y, lm.z, lm.visibility) for lm in world.landmark]
            world3d[:, 3] = np.clip(world3d[:, 3], 0.0, 1.0)
        away = world is not None and faces_away(world3d)
        if r.face_landmarks is not None and not away:  # a face mesh on the back of a head is no face
            face[:] = landmarks_to_pixels(r.face_landmarks, w, h, visibility=False)
            face[:, 2] = body[0, 2]  # the nose's visibility
        return kps, face, world3d
