"""The 'detect' stage: 2D keypoints of the partner in every kept frame.

Sources: the MediaPipe detector (default), a folder of OpenPose JSON (``openpose:DIR``), or a
``keypoints.npz`` written by this package. Every source goes through the same cleaning
(:func:`clean`) and is written as ``keypoints.npz``, ``keypoints.png`` (contact sheet),
``keypoints_tracks.json`` (the people seen and which one was followed) and ``openpose/`` (one
OpenPose JSON per frame, BODY_25 with hands, for SMPLify-X-style tools).

Inputs are read and checked completely before anything is written, so a bad input leaves the
run folder as it was.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ..atomic import write_json
from ..body import joint_sets
from ..config import DetectConfig
from ..errors import EgomocapError, InputError
from ..io import openpose
from ..io.video import probe
from ..types import Frames, Keypoints2D
from .tracking import (LINK_APPEARANCE, MIN_IOU, Track, appearance, area, box_of, build_tracks, choose_partner,
                       diagonal, intersection, iou, look_distance, near, typical_look)
from .image_motion import ImageMotion
from .mediapipe_detector import CROP_GROW
from .truncation import inside_image, partial_frames
from ..progress import bar

log = logging.getLogger(__name__)
SHEET_FRAMES = 6


def clean(kps: Keypoints2D, min_confidence: float) -> Keypoints2D:
    """Zero the confidence of joints outside the image or below ``min_confidence``; label frames.

    The partial label is computed *before* the confidence threshold: a frame is partial when the
    body is cut by the frame edge (joints reported outside the image, or not reported at all),
    not when a joint is merely self-occluded (low visibility in a side view). Measured on the
    rendered touring sequence: thresholding first labelled 40 of 40 frames partial, where the
    truth has 30%.
    """
    body_n = len(joint_sets.names(joint_sets.body_set(kps.joint_set)))
    partial = partial_frames(kps.xyc[:, :body_n], joint_sets.body_set(kps.joint_set), kps.image_size)
    xyc = kps.xyc.copy()
    bad = (xyc[..., 2] < min_confidence) | ~inside_image(xyc[..., :2], kps.image_size)
    xyc[bad] = 0.0
    face = None
    if kps.face is not None:
        face = kps.face.copy()
        face[(face[..., 2] < min_confidence) | ~inside_image(face[..., :2], kps.image_size)] = 0.0
    return Keypoints2D(xyc=xyc, joint_set=kps.joint_set, frame_indices=kps.frame_indices,
                       image_size=kps.image_size, partial=partial, face=face, pose3d=kps.pose3d)


# -- MediaPipe ------------------------------------------------------------------------------

def detect_mediapipe(frames: Frames, frames_dir: Path, cfg: DetectConfig) -> tuple[Keypoints2D, dict]:
    """The partner's keypoints in every kept frame, never fewer than plain MediaPipe finds.

    1. *Plain*: Holistic on the full frame, video mode, every frame: exactly what a user of
       MediaPipe alone gets (with a per-image retry where tracking found nobody).
    2. *People scan* every ``scan_every`` frames (``max_people`` > 1): everyone in view. Its
       boxes and plain's (one per frame; a scan box on plain's person is the same detection)
       are linked into tracks (:mod:`.tracking`), so plain's frame-to-frame tracking carries
       a person's identity between scans.
    3. The partner is the track plain MediaPipe followed most (it locks onto the dominant
       person), or by size and centrality when it followed nobody for long, or ``--person``.
    4. Per frame: plain's detection where it is on the partner; else Holistic on a crop
       around the partner's box with the others painted out; else plain's detection where it
       matches no other person, or looks like the partner where the partner's track is not
       elsewhere (:func:`looks_like`). So a frame where plain found the partner has them.

    Measured on the shared real clips: ``python benchmarks/detect_real.py`` (docs/decisions.md).
    """
    from .mediapipe_detector import JOINT_SET, MediaPipeDetector

    def load(i: int) -> np.ndarray:
        img = cv2.imread(str(frames_dir / frames.paths[i]))
        if img is None:
            raise InputError(f"{frames_dir / frames.paths[i]}: cannot read the frame")
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)

    T = len(frames)
    plain = np.zeros((T, 75, 3))
    plain_face = np.zeros((T, 468, 3))
    plain_3d = np.zeros((T, 33, 4))
    boxes: list[list[np.ndarray]] = []
    plain_member: list[int | None] = []
    looks: list[list[np.ndarray | None]] = []
    motion = ImageMotion()
    with MediaPipeDetector(cfg.mode) as det:
        t0 = time.perf_counter()
        for i in bar(range(T), desc="detect:plain", unit="frame", leave=False):
            rgb = load(i)
            motion.add(rgb)
            plain[i], plain_face[i], plain_3d[i] = det.holistic(rgb)
            people: list[np.ndarray] = []
            if cfg.max_people > 1 and (i % cfg.scan_every == 0 or i == T - 1):
                people = det.scan_people(rgb, cfg.max_people)
            fb, member, fk = frame_detections(plain[i], people)
            boxes.append(fb)
            plain_member.append(member)
            looks.append([appearance(rgb[:, :, ::-1], b, k) for b, k in zip(fb, fk)])  # the image in hand (BGR view)
        t1 = time.perf_counter()
        tracks = build_tracks(boxes, looks, motion.offsets)
        owner = plain_owners(tracks, plain_member)
        followed = [sum(o is tr for o in owner) for tr in tracks]
        partner, rule = choose_partner_by_plain(tracks, followed, frames.image_size, cfg.person)
        xyc, face, pose3d = plain.copy(), plain_face.copy(), plain_3d.copy()
        source = np.where((plain[:, :, 2] > 0).any(1), "plain", "none").astype(object)
        rejected = 0
        # alone in view too: a rendered partner at 3.5 m, in shorts, that plain Holistic missed in
        # six frames where the scan had them (a crop round their box found them)
        if partner is not None:
            partner_look = typical_look(partner)
            for i in bar(range(T), desc="detect:partner", unit="frame", leave=False):
                if owner[i] is partner:
                    plain_box = boxes[i][plain_member[i]]
                    if shrunk(partner, i, plain_box):
                        kp = resized_partner(det, load(i), i, partner, tracks, plain_box)
                        if kp[0] is not None:
                            xyc[i], face[i], pose3d[i], source[i] = *kp, "crop (plain shrunk)"
                    continue
                box = partner.box_at(i)
                if box is not None:
                    rgb = load(i)
                    kp, fc, w3 = person_crop(det, rgb, i, partner, tracks)
                    if kp is not None:
                        xyc[i], face[i], pose3d[i], source[i] = kp, fc, w3, "crop"
                        crop_box = box_of(kp[:33])
                        if shrunk(partner, i, crop_box):
                            again = resized_partner(det, rgb, i, partner, tracks, crop_box, video_crop=False)
                            if again[0] is not None:
                                xyc[i], face[i], pose3d[i], source[i] = *again, "crop (per image, shrunk)"
                        continue
                    if not (plain[i, :, 2] > 0).any():
                        kp, fc, w3 = searched_partner(det, rgb, i, partner, tracks, partner_look)
                        if kp is not None:
                            xyc[i], face[i], pose3d[i], source[i] = kp, fc, w3, "crop (searched)"
                            continue
                if (plain[i, :, 2] > 0).any() and owner[i] is None:
                    continue  # plain's detection is nobody's track (too brief to be one): kept
                if plain_member[i] is not None and (box is None or iou(boxes[i][plain_member[i]], box) >= MIN_IOU) \
                        and looks_like(looks[i][plain_member[i]], partner_look):
                    continue  # where the partner's track is not elsewhere, plain's look is theirs: kept
                if (plain[i, :, 2] > 0).any():
                    rejected += 1  # plain was on someone else, and the crop found nobody
                xyc[i], face[i], pose3d[i], source[i] = 0.0, 0.0, 0.0, "none"
        others = {tr.id: others_keypoints(det, load, tr, tracks, owner, plain, plain_face, plain_3d)
                  for tr in people_besides(tracks, partner, cfg.people)}
        others, info_people = distinct_people(others, xyc, 33, cfg.min_detected)
    info = tracks_info(tracks, partner, frames.image_size)
    info["rule"] = rule
    info["plain_frames_per_track"] = {str(tr.id): int(n) for tr, n in zip(tracks, followed)}
    info["rejected_other_person"] = rejected
    info["source_per_frame"] = [str(s) for s in source]
    info["plain_detected"] = int((plain[:, :, 2] > 0).any(1).sum())
    # every tracked person's box per frame (observed or interpolated): the sfm stage masks them all
    info["people_boxes"] = [[[round(float(v), 1) for v in b] for b in (tr.box_at(i) for tr in tracks) if b is not None]
                            for i in range(T)]
    info["scan_ms_per_frame"] = round(1000 * (t1 - t0) / T, 1)  # plain + scan
    kps = Keypoints2D(xyc=xyc, joint_set=JOINT_SET, frame_indices=frames.frame_indices,
                      image_size=frames.image_size, face=face, pose3d=pose3d)
    info["people_fitted"] = list(others)
    info["people_skipped"] = info_people
    info["keypoints_ms_per_frame"] = round(1000 * (time.perf_counter() - t1) / T, 1)
    return kps, info, {tid: Keypoints2D(xyc=a, joint_set=JOINT_SET, frame_indices=frames.frame_indices,
                                        image_size=frames.image_size, face=f, pose3d=w)
                       for tid, (a, f, w) in others.items()}


def boxes_besides(tracks: list[Track], person: Track, t: int) -> list[np.ndarray]:
    """Every other track's box at frame t (observed or interpolated), where it has one."""
    return [b for b in (tr.box_at(t) for tr in tracks if tr is not person) if b is not None]


def person_crop(det, rgb: np.ndarray, i: int, person: Track, tracks: list[Track]):
    """Holistic on a crop around ``person``'s box at frame i with everyone else painted out:
    (keypoints [75, 3], face [468, 3], 3D body points [33, 4]) where it found someone who is that
    person (:func:`belongs_to_partner`), else (None, None, None)."""
    kp, fc, w3 = det.holistic_crop(rgb, person.box_at(i), paint=boxes_besides(tracks, person, i))
    if (kp[:, 2] > 0).any() and belongs_to_partner(kp, i, person, tracks):
        return kp, fc, w3
    return None, None, None


# plain's box this much smaller (diagonal) than the partner's boxes in the frames around it: video-mode
# Holistic's region of interest can collapse onto part of a person (glamr-basketball, a dribbler
# bending over two balls: 85 and 52 px tall skeletons on his legs where the scan's boxes are 156-177)
SHRUNK = 0.75


def shrunk(partner: Track, i: int, box_now: np.ndarray | None) -> bool:
    """Whether a detection of the partner at frame i (its box ``box_now``) is ``SHRUNK`` against
    their track's boxes in the frames around it (where the track has such boxes)."""
    size = partner.expected_size(i)
    return box_now is not None and size is not None and partner.box_without(i) is not None \
        and diagonal(box_now) < SHRUNK * size


def resized_partner(det, rgb: np.ndarray, i: int, partner: Track, tracks: list[Track], box_now: np.ndarray,
                    video_crop: bool = True):
    """For a :func:`shrunk` detection of the partner (its box ``box_now``), Holistic on a crop
    round the box their neighbouring frames expect, by the crops' video-mode graph
    (``video_crop``; it tracks from crop to crop, and its region collapses too) and then by the
    per-image one: the (keypoints, face, 3D points) of the one that found the partner at a size
    nearest the expected one, where nearer than ``box_now``; else (None, None, None): the
    detection is kept. A partner who really crouches or leaves the view is found small in the
    crops too, and keeps the detection."""
    size, box = partner.expected_size(i), partner.box_without(i)
    paint = boxes_besides(tracks, partner, i)
    best, err = (None, None, None), abs(np.log(diagonal(box_now) / size))
    for static in ((False, True) if video_crop else (True,)):
        kp, fc, w3 = det.holistic_crop(rgb, box, paint=paint, static=static)
        found = box_of(kp[:33])
        if found is None or not belongs_to_partner(kp, i, partner, tracks, own=box):
            continue
        e = abs(np.log(diagonal(found) / size))
        if e < err:
            best, err = (kp, fc, w3), e
        if diagonal(found) >= SHRUNK * size:
            break
    return best


# where the crop round the partner's expected box finds nobody (and plain found nobody), crops moved
# sideways by these fractions of the crop's side: a head turn (mostly a yaw) throws the partner
# across the image faster than the boxes between two scans interpolate (a rendered walk at 3.5 m
# through a headset's camera: the partner 110 px right of the interpolated box)
SEARCH_SHIFTS = (0.25, -0.25, 0.5, -0.5)
SEARCH_SIZE = (0.6, 1.6)  # a searched find's box diagonal over the partner's expected one


def searched_partner(det, rgb: np.ndarray, i: int, partner: Track, tracks: list[Track], partner_look):
    """Holistic per image on crops round the partner's expected box moved sideways by ``SEARCH_SHIFTS``:
    the first find that is about their size (``SEARCH_SIZE``), overlaps no other track's box by
    ``MIN_IOU`` and has the partner's look (:func:`looks_like`); else (None, None, None)."""
    box = partner.box_at(i)
    if box is None or partner_look is None:
        return None, None, None
    size = partner.expected_size(i) or diagonal(box)
    side = max(box[2] - box[0], box[3] - box[1], 32) * CROP_GROW
    others = boxes_besides(tracks, partner, i)
    for shift in SEARCH_SHIFTS:
        kp, fc, w3 = det.holistic_crop(rgb, box + side * np.array([shift, 0, shift, 0]), paint=others, static=True)
        found = box_of(kp[:33])
        if found is None or not SEARCH_SIZE[0] <= diagonal(found) / size <= SEARCH_SIZE[1]:
            continue
        if max((iou(found, b) for b in others), default=0.0) >= MIN_IOU:
            continue
        if looks_like(appearance(rgb[:, :, ::-1], found, kp[:33]), partner_look):
            return kp, fc, w3
    return None, None, None


def people_besides(tracks: list[Track], partner: Track | None, people: str) -> list[Track]:
    """The tracks fitted besides the partner (``detect.people``): none, all, or those ids (an id
    no track has is an error naming the ids there are)."""
    from ..config import people_ids

    want = people_ids(people)
    if want == "partner":
        return []
    if want == "all":
        return [tr for tr in tracks if tr is not partner]
    ids = {tr.id: tr for tr in tracks}
    missing = [i for i in want if i not in ids]
    if missing:
        raise InputError(f"--people {people}: no track {', '.join(map(str, missing))}; the tracks are "
                         f"{', '.join(map(str, sorted(ids))) or 'none'} (see keypoints_tracks.png)")
    return [ids[i] for i in want if ids[i] is not partner]


# a detection whose box lies this much inside another's (intersection over its own area) at the
# same time is a part of that person (the glamr-basketball partner's upper body as a track of its
# own: its box within the partner's in 32 frames, IoU 0.4-0.6); the scan's own fragments of one
# image are merged the same way, at half (mediapipe_detector.merge_fragments)
CONTAINED = 0.8


def one_person(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two detections [N, 3] of one frame are one person: :func:`same_person`, or one's
    box lies ``CONTAINED`` inside the other's."""
    if same_person(a, b):
        return True
    ba, bb = box_of(a), box_of(b)
    if ba is None or bb is None:
        return False
    smaller = min(area(ba), area(bb))
    return bool(smaller > 0 and intersection(ba, bb) / smaller >= CONTAINED)


def distinct_people(others: dict[int, tuple], partner_xyc: np.ndarray, body_n: int, floor: float
                    ) -> tuple[dict[int, tuple], dict[str, str]]:
    """The people besides the partner worth fitting, and why the others were left out.

    A frame of a person whose body points lie on the partner's there (or on an earlier kept
    person's; :func:`one_person`) is dropped from that person: a track broken in two, or a part
    of a person tracked on its own, gives one person two tracks that overlap for a while, and a
    body fitted to each (the shared glamr-basketball clip: the partner's upper body is track 2,
    inside the partner's box for 32 frames, then on after the partner's track ends). A person then
    seen in fewer than ``floor`` (``detect.min_detected``) of the frames is not fitted: a fit
    over the clip would invent where they are. ``others``: id -> (keypoints [T, J, 3], ...)."""
    kept, skipped, taken = {}, {}, [partner_xyc]
    for tid, (xyc, *rest) in others.items():
        xyc = xyc.copy()
        dup = [i for i in range(len(xyc)) if any(one_person(xyc[i, :body_n], b[i, :body_n]) for b in taken)]
        xyc[dup] = 0.0
        seen = float((xyc[:, :body_n, 2] > 0).any(1).mean())
        if seen < floor or seen == 0:
            skipped[str(tid)] = (f"seen in {seen:.0%} of the frames (below detect.min_detected {floor:.0%})"
                                 + (f" once {len(dup)} frames on a person already fitted were dropped" if dup else ""))
            log.warning("person %d: %s; not fitted", tid, skipped[str(tid)])
            continue
        rest = [r.copy() for r in rest]  # the person's other arrays per frame (face, 3D points): dropped alike
        for r in rest:
            r[dup] = 0.0
        kept[tid] = (xyc, *rest)
        taken.append(xyc)
    return kept, skipped


def others_keypoints(det, load, person: Track, tracks: list[Track], owner: list, plain: np.ndarray,
                     plain_face: np.ndarray, plain_3d: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The keypoints [T, 75, 3], face [T, 468, 3] and 3D body points [T, 33, 4] of a person other
    than the partner: plain MediaPipe's detection where it is on them, else a crop around their
    box with the others painted out (:func:`person_crop`), else nothing (a frame between their
    sightings is filled by the fit, never given someone else's detection)."""
    T = len(plain)
    xyc, face, pose3d = np.zeros_like(plain), np.zeros_like(plain_face), np.zeros_like(plain_3d)
    for i in bar(range(T), desc=f"detect:person {person.id}", unit="frame", leave=False):
        if owner[i] is person:
            xyc[i], face[i], pose3d[i] = plain[i], plain_face[i], plain_3d[i]
        elif person.box_at(i) is not None:
            kp, fc, w3 = person_crop(det, load(i), i, person, tracks)
            if kp is not None:
                xyc[i], face[i], pose3d[i] = kp, fc, w3
    return xyc, face, pose3d


DUPLICATE_IOU = 0.5  # a scan box overlapping plain's box this much is the same person
# ... as is one whose joints lie on plain's: median distance over the joints both see within this
# fraction of the box height (plain's box of a person seen side-on was half as wide as the scan's,
# IoU 0.45, and the two boxes became two tracks of one person in the rendered crowds)
DUPLICATE_JOINTS = 0.1


def same_person(a: np.ndarray, b: np.ndarray, min_conf: float = 0.1) -> bool:
    """Whether two detections [33, 3] are of one person: their boxes overlap by DUPLICATE_IOU,
    or the joints both see lie within DUPLICATE_JOINTS box heights of each other (median)."""
    ba, bb = box_of(a, min_conf), box_of(b, min_conf)
    if ba is None or bb is None:
        return False
    if iou(ba, bb) >= DUPLICATE_IOU:
        return True
    both = (a[:, 2] > min_conf) & (b[:, 2] > min_conf)
    if both.sum() < 4:
        return False
    h = max(ba[3] - ba[1], bb[3] - bb[1])
    return bool(np.median(np.linalg.norm(a[both, :2] - b[both, :2], axis=1)) <= DUPLICATE_JOINTS * h)


def frame_detections(plain_t: np.ndarray, people_t: list[np.ndarray]
                     ) -> tuple[list[np.ndarray], int | None, list[np.ndarray]]:
    """One frame's boxes: plain's body box first (when it found someone), then the scan's other
    boxes; the index of plain's box in that list (0, or None); and each box's body points."""
    pb = box_of(plain_t[:33])
    fb, fk = ([], []) if pb is None else ([pb], [plain_t[:33]])
    for p in people_t:
        b = box_of(p)
        if b is not None and not (pb is not None and same_person(plain_t[:33], p)):
            fb.append(b)
            fk.append(p)
    return fb, None if pb is None else 0, fk


def plain_owners(tracks: list[Track], plain_member: list[int | None]) -> list[Track | None]:
    """The track that holds plain's detection at each frame (None: nobody found, or a ghost)."""
    owner: list[Track | None] = [None] * len(plain_member)
    for tr in tracks:
        for t, j in zip(tr.frames, tr.members):
            if plain_member[t] is not None and j == plain_member[t]:
                owner[t] = tr
    return owner


# plain MediaPipe "follows" a track when it was on it in at least this fraction of its frames
# with a detection; below, it wandered, and size and centrality choose.
FOLLOWED_FRACTION = 0.3


def choose_partner_by_plain(tracks: list[Track], followed: list[int], image_size,
                            person: int | None = None) -> tuple[Track | None, str]:
    """The partner and the rule that chose it (see :func:`detect_mediapipe`)."""
    if person is not None or not tracks:
        return choose_partner(tracks, image_size, person), ("--person" if person is not None else "nobody seen")
    total = sum(followed)
    if total and max(followed) >= FOLLOWED_FRACTION * total:
        best = max(range(len(tracks)), key=lambda k: (followed[k], tracks[k].score(image_size)))
        return tracks[best], "the person plain MediaPipe followed most"
    return choose_partner(tracks, image_size), "largest and most central over time (sum of box area x centrality)"


def looks_like(look: np.ndarray | None, typical: np.ndarray | None) -> bool:
    """Whether a detection's look is a track's: within ``LINK_APPEARANCE`` of its
    :func:`typical_look`.

    For frames where plain MediaPipe's detection went to another track but is the partner, and
    the partner's track is not elsewhere (it has no box there, or one that plain's overlaps): a
    walker crossing close in front hides the partner for a few frames, and the tracks of the two
    swap or break there (rendered crowds, ``benchmarks/detect_crowd.py``: after the crossing,
    plain was back on the partner in 6-8 frames that the product dropped). Where the partner's
    track has a box elsewhere, plain is on someone else and it is not asked (measured on the
    crowd renders: asked everywhere, 196 frames on the partner and 25 switches; as kept, 195
    and 23; the real clips the same either way)."""
    return look is not None and typical is not None and look_distance(look, typical) <= LINK_APPEARANCE


def belongs_to_partner(kp: np.ndarray, t: int, partner: Track, tracks: list[Track],
                       own: np.ndarray | None = None) -> bool:
    """Whether a detection at frame t is the partner: it must not match another track's box
    (observed or interpolated) better than the partner's, nor lie away from the partner's box
    (overlapping it less than ``MIN_IOU`` and not ``near`` it: a crop round the partner's box is
    larger than the box, and in a rendered jog it found a poster's people in a corner of it,
    placed 11 m away by the fit).

    Frames where the scan missed everyone keep the detection (video-mode Holistic tracks the
    person it followed in the frames before, which were the partner's). ``own``: the partner's box
    to judge by, where not their track's box at t.
    """
    box = box_of(kp)
    if box is None:
        return True  # nobody: an all-zero entry either way
    others = boxes_besides(tracks, partner, t)
    best_other = max((iou(box, b) for b in others), default=0.0)
    own = partner.box_at(t) if own is None else own
    mine = iou(box, own) if own is not None else 0.0
    if own is not None and mine < MIN_IOU and not near(box, own):
        return False
    return not (best_other >= MIN_IOU and best_other > mine)


def tracks_info(tracks: list[Track], partner: Track | None, image_size) -> dict[str, Any]:
    return {"partner": None if partner is None else partner.id,
            "rule": "largest and most central over time (sum of box area x centrality)",
            "tracks": [{"id": tr.id, "first_frame": tr.frames[0], "last_frame": tr.frames[-1],
                        "frames_seen": len(tr.frames), "score": round(tr.score(image_size), 4),
                        **_largest_view(tr)}
                       for tr in tracks]}


def _largest_view(tr: Track) -> dict[str, Any]:
    """The frame where the track's box is largest, and that box: its picture in keypoints_tracks.png."""
    areas = [max(b[2] - b[0], 0) * max(b[3] - b[1], 0) for b in tr.boxes]
    k = int(np.argmax(areas))
    return {"view_frame": int(tr.frames[k]), "view_box": [round(float(v), 1) for v in tr.boxes[k]]}


# -- OpenPose JSON --------------------------------------------------------------------------

def read_openpose_folder(folder: Path, frames: Frames, cfg: DetectConfig,
                         skeleton: str | None = None) -> tuple[Keypoints2D, dict]:
    """The partner's keypoints from an OpenPose folder with one file per video frame.

    The folder holds either one file per frame of the source video (the kept frames are
    picked by their original index) or one per kept frame. Coordinates are scaled to the kept
    frames' size.
    """
    files = openpose.list_files(folder)
    n_source = probe(frames.source).num_frames if Path(frames.source).exists() else None
    if len(files) == len(frames):
        chosen = files
    elif n_source is not None and abs(len(files) - n_source) <= 1 and frames.frame_indices.max() < len(files):
        # containers report frame counts to within a frame; one file per decoded frame is required
        chosen = [files[i] for i in frames.frame_indices]
    else:
        raise InputError(f"{folder}: {len(files)} OpenPose files, but the video {frames.source} has "
                         f"{n_source if n_source is not None else '?'} frames ({len(frames)} kept); "
                         "expected one file per video frame or per kept frame")
    per_frame = [openpose.read_file(f) for f in chosen]
    poses = [p["pose"] for ps in per_frame for p in ps]
    if not poses:
        raise InputError(f"{folder}: no person in any of the {len(chosen)} files")
    n0 = len(poses[0])
    for f, ps in zip(chosen, per_frame):
        for p in ps:
            if len(p["pose"]) != n0:
                raise InputError(f"{f}: {len(p['pose'])} pose points, but other files have {n0}; "
                                 "one skeleton per folder")
    body = skeleton or openpose.guess_skeleton(poses)
    if n0 != len(joint_sets.names(body)):
        raise InputError(f"{folder}: {n0} pose points per person, but skeleton {body} has "
                         f"{len(joint_sets.names(body))}")
    has_hands = any(p["hand_left"] is not None or p["hand_right"] is not None for p in
                    (q for ps in per_frame for q in ps))
    joint_set = body + (joint_sets.HANDS_SUFFIX if has_hands else "")
    J = len(joint_sets.names(joint_set))
    s = frames.scale
    boxes = [[b for b in (box_of(p["pose"]) for p in ps)] for ps in per_frame]
    for fb in boxes:  # people without two confident points cannot be tracked; keep list positions
        for k, b in enumerate(fb):
            if b is None:
                fb[k] = np.array([-1e6, -1e6, -1e6 + 1, -1e6 + 1])
    tracks = build_tracks([[b * s for b in fb] for fb in boxes])
    partner = choose_partner(tracks, frames.image_size, cfg.person)

    def person(tr: Track | None) -> Keypoints2D:
        xyc = np.zeros((len(chosen), J, 3))
        for t, j in zip(tr.frames, tr.members) if tr is not None else ():
            p = per_frame[t][j]
            parts = [p["pose"]]
            if has_hands:
                parts += [p["hand_left"] if p["hand_left"] is not None else np.zeros((21, 3)),
                          p["hand_right"] if p["hand_right"] is not None else np.zeros((21, 3))]
            a = np.concatenate(parts)
            a[:, :2] *= s
            xyc[t] = a
        return Keypoints2D(xyc=xyc, joint_set=joint_set, frame_indices=frames.frame_indices,
                           image_size=frames.image_size)

    info = tracks_info(tracks, partner, frames.image_size)
    info["skeleton"] = body
    mine = person(partner)
    others, info["people_skipped"] = distinct_people({tr.id: (person(tr).xyc,) for tr in people_besides(
        tracks, partner, cfg.people)}, mine.xyc, n0, cfg.min_detected)
    info["people_fitted"] = list(others)
    return mine, info, {tid: Keypoints2D(xyc=a, joint_set=joint_set, frame_indices=frames.frame_indices,
                                         image_size=frames.image_size) for tid, (a,) in others.items()}


# -- writing --------------------------------------------------------------------------------

def write_openpose_folder(kps: Keypoints2D, frames: Frames, folder: Path) -> None:
    """Our keypoints as OpenPose BODY_25 (+ hands) JSON, one file per kept frame."""
    from .convert import to_body25

    body, left, right = openpose.split_hands(kps.xyc, kps.joint_set)
    base = joint_sets.body_set(kps.joint_set)
    if base in ("body25", "mediapipe33"):
        body = to_body25(body, base)
    folder.mkdir(parents=True, exist_ok=True)
    for t in range(len(kps)):
        name = Path(str(frames.paths[t])).stem + "_keypoints.json"
        openpose.write_frame(folder / name, body[t], None if left is None else left[t],
                             None if right is None else right[t])


def write_contact_sheet(kps: Keypoints2D, frames: Frames, frames_dir: Path, path: Path) -> None:
    from ..viz.contact_sheet import contact_sheet

    T = len(kps)
    pick = np.unique(np.linspace(0, T - 1, min(SHEET_FRAMES, T)).round().astype(int))
    images = [cv2.imread(str(frames_dir / frames.paths[t])) for t in pick]
    labels = [f"frame {frames.frame_indices[t]}{' partial' if kps.partial[t] else ''}"
              f"{' none' if not (kps.xyc[t, :, 2] > 0).any() else ''}" for t in pick]
    ok = [i for i, im in enumerate(images) if im is not None]
    contact_sheet([images[i] for i in ok], [kps.xyc[pick[i]] for i in ok], [labels[i] for i in ok],
                  kps.joint_set, path)


WARN_DETECTED = 0.6  # below this fraction of kept frames, a warning (the fit has many gaps)


def check_detection_rate(found: np.ndarray, floor: float, source: str, frames: Frames, ws) -> None:
    """Stop when the partner is in fewer than ``floor`` of the frames: fitting them invents a result.

    The keypoints and the contact sheet are written before, so what was seen can be looked at.
    """
    n, T = int(found.sum()), len(found)
    what = frames.source if source == "mediapipe" else source
    if n == 0 or n < floor * T:
        hint = ("is a person in view, large enough (try --max-size 1920 for a small one)? "
                if source == "mediapipe" else "")
        raise EgomocapError(f"{what}: the partner was found in {n} of {T} kept frames ({n / T:.0%}, below "
                            f"detect.min_detected {floor:.0%}); nothing to fit. {hint}See {ws.keypoints_png}")
    if n < WARN_DETECTED * T:
        log.warning("%s: the partner was found in only %d of %d kept frames (%.0f%%); the fit fills the rest "
                    "from their neighbours; see %s", what, n, T, 100 * n / T, ws.keypoints_png)


def run_detect(ws, cfg: DetectConfig, source: str | None = None) -> dict[str, Any]:
    frames = Frames.load(ws.require(ws.frames_npz, "frames"))
    others: dict[int, Keypoints2D] = {}
    if source is None or source == "mediapipe":
        from ..native_log import native_stderr_to

        with native_stderr_to(ws.detect_log):  # MediaPipe's own lines, not the terminal's
            kps, info, others = detect_mediapipe(frames, ws.frames_dir, cfg)
    elif source.startswith("openpose:"):
        kps, info, others = read_openpose_folder(Path(source.split(":", 1)[1]), frames, cfg,
                                         None if cfg.openpose_skeleton == "auto" else cfg.openpose_skeleton)
    elif source.endswith(".npz"):
        kps = Keypoints2D.load(source)
        if len(kps) != len(frames):
            raise InputError(f"{source}: {len(kps)} frames, but the run has {len(frames)} kept frames")
        if tuple(kps.image_size) != tuple(frames.image_size):
            raise InputError(f"{source}: keypoints for {kps.image_size[0]}x{kps.image_size[1]} images, but the kept "
                             f"frames are {frames.image_size[0]}x{frames.image_size[1]}")
        from ..fitting.stage import usable_keypoints

        usable_keypoints(kps, source)
        if cfg.people != "partner":
            raise InputError(f"--people {cfg.people}: {source} holds one person's keypoints; detect everyone "
                             "(the default detector, or openpose:DIR) to fit several")
        info = {}
    else:
        raise InputError(f"--keypoints {source}: expected openpose:DIR or a keypoints .npz file")
    kps = clean(kps, cfg.min_confidence)
    found = (kps.xyc[..., 2] > 0).any(1)
    kps.save(ws.keypoints_npz)
    for old in ws.root.glob("keypoints_[0-9]*.npz"):  # an earlier detect's other people
        old.unlink()
    for tid, other in others.items():
        clean(other, cfg.min_confidence).save(ws.person_keypoints_npz(tid))
    write_json(ws.tracks_json, info)
    write_contact_sheet(kps, frames, ws.frames_dir, ws.keypoints_png)
    if info.get("tracks"):
        from ..viz.contact_sheet import tracks_sheet

        tracks_sheet(info, [ws.frames_dir / str(p) for p in frames.paths], ws.tracks_png)
    write_openpose_folder(kps, frames, ws.openpose_dir)
    check_detection_rate(found, cfg.min_detected, source or "mediapipe", frames, ws)
    return {"joint_set": kps.joint_set, "frames": len(kps), "detected": int(found.sum()),
            "detection_rate": float(found.mean()), "partial": int(kps.partial.sum()),
            "partner_track": info.get("partner"), "tracks": len(info.get("tracks", [])),
            "people_fitted": {str(t): round(float((k.xyc[..., 2] > 0).any(1).mean()), 3) for t, k in others.items()},
            **{k: info[k] for k in ("scan_ms_per_frame", "keypoints_ms_per_frame") if k in info}}
