"""Person tracks over a video from per-frame detections, and the choice of the partner.

Detections are boxes (from keypoints). Tracks are built greedily frame by frame: each detection
joins the live track whose last box overlaps it most (IoU at least ``MIN_IOU``) and that looks
like it (torso colours within ``LOOK_GATE``); tracks and detections left over are tried again
with the track's box moved by the image's own motion (a head turn, :mod:`.image_motion`); a
track lives through gaps of up to ``MAX_GAP`` frames, and an unmatched detection starts a new
track. A track whose looks fall in two runs is cut in two (``split_by_look``), then tracks that
continue each other are linked (``link_tracks``). Track ids count up in order of first
appearance, so ``--person ID`` names the same person on a rerun.

The partner, by default, is the track that is *largest and most central over time*: the sum over
its frames of box area (as a fraction of the image) times centrality (1 at the image centre,
0 at a corner). The camera wearer looks at the person they interact with, so that person is
both close (large) and in the middle of the view most of the time.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field

import numpy as np

MIN_IOU = 0.2
MAX_GAP = 5  # frames (of the kept sequence)
# Linking: a track that ends and one that starts within MAX_LINK_GAP frames, with no frame in
# common and boxes that still overlap (IoU >= LINK_IOU), are one person whom the detector lost
# for a while (BlazePose in image mode misses a small person seen from behind for many frames).
MAX_LINK_GAP = 30
LINK_IOU = 0.1
# ... or, within MAX_GAP frames, boxes of about one size (heights within LINK_SIZE_RATIO) whose
# centres are within LINK_DISTANCE box heights: a head turn at 10 fps moved the demo's partner
# 114 px (half a box height) in one frame, overlapping the last box by 11 px (IoU 0.05).
LINK_SIZE_RATIO = 1.5
LINK_DISTANCE = 0.75
# ... or, within MAX_LINK_GAP frames, tracks that look alike (colour histograms of the torso
# within LINK_APPEARANCE, Bhattacharyya) while nobody else is tracked around the gap: a person
# alone in view whom a fast head turn threw across the image or out of it (a rendered walk at
# 3.5 m: 210 px in one frame, plain MediaPipe stayed on them, the tracker split them in two and
# the product fell to 21 of plain's 29 frames; a standing wearer turning +-60 deg: three tracks
# of one person, 13 of plain's 22 frames). On the shared clips the partner's torso histogram
# (from the shoulders and hips, ``torso_polygon``) moved 0.05-0.26 (median) from frame to frame,
# other people in the same frame were 0.62-0.99 away (median; 0.15 at the least, glamr's partner's
# own upper body as a track): the "alone" condition keeps crowds out of this rule.
LINK_APPEARANCE = 0.45
# ... or a short track that lies in another's gap (no frame of it seen by the other), near both
# of the gap's ends (``near``) and not looking apart: one person whom the tracker lost while a
# jog's bob threw their box across the image (a rendered jog at 3.5 m: 73 px in one frame, IoU
# 0.06; the four frames apart became a track of their own, the partner's track crossed them on
# its interpolated box, and the crop there found people in a poster instead).
LOOKS_COMPARED = 3
# A detection never joins a track, nor a track another, whose looks (the nearest of the last
# ``LOOKS_COMPARED``) are farther apart than LOOK_GATE: in rendered crowds a walker crossing in
# front of the partner took over the partner's track by box overlap (benchmarks/detect_crowd.py,
# docs/decisions.md: label changes inside tracks 30 -> 16 on 8 crowd renders). 0.5 split the
# walker of davis-lucia in two; the partner's look moves 0.05-0.33 (median) frame to frame.
LOOK_GATE = 0.6
# A track whose looks fall in two runs, each of one look (the median distance to its own medoid at
# most SPLIT_WITHIN) and apart by more than LOOK_GATE, is two people and is split (``split_by_look``):
# a walker who crosses close in front of the partner passes the gate box by box (the nearest of the
# last three looks), and the track goes on with the walker. On the crowd renders the tracks of two
# people scored 0.80-0.97 apart with 0.14-0.22 within; one person's tracks at most 0.45 apart; the
# shared clips' tracks 0.08-0.63 apart, the one over the gate (dance-circle's) 0.36 within
# (docs/decisions.md, *The image's own motion in the tracker; tracks of two people split by their looks*).
SPLIT_WITHIN = 0.3
SPLIT_SIDE = 3  # looks on each side of a split at least
# A "person" is a track seen in at least this many frames; shorter ones are detector ghosts
# (a head or a pair of legs fitted as a whole person) and are dropped.
MIN_TRACK_FRAMES = 3


@dataclass
class Track:
    id: int
    frames: list[int] = field(default_factory=list)
    boxes: list[np.ndarray] = field(default_factory=list)  # x0, y0, x1, y1
    members: list[int] = field(default_factory=list)       # index of the detection in its frame
    looks: list[np.ndarray | None] = field(default_factory=list)  # appearance (``appearance``) per box

    def box_at(self, t: int) -> np.ndarray | None:
        """The box at frame t: observed, or linearly interpolated inside the track's span."""
        return _interpolated(self.frames, self.boxes, t)

    def box_without(self, t: int) -> np.ndarray | None:
        """The box at frame t from the track's other frames: what its neighbours expect there."""
        keep = [j for j, f in enumerate(self.frames) if f != t]
        return _interpolated([self.frames[j] for j in keep], [self.boxes[j] for j in keep], t)

    def expected_size(self, t: int, window: int = MAX_GAP) -> float | None:
        """The median diagonal of the track's boxes within ``window`` frames of t, t itself left out
        (None with fewer than two)."""
        d = [diagonal(b) for f, b in zip(self.frames, self.boxes) if f != t and abs(f - t) <= window]
        return float(np.median(d)) if len(d) >= 2 else None

    def score(self, image_size) -> float:
        w, h = image_size
        half_diag = 0.5 * np.hypot(w, h)
        s = 0.0
        for b in self.boxes:
            area = max(b[2] - b[0], 0) * max(b[3] - b[1], 0) / (w * h)
            c = np.array([(b[0] + b[2]) / 2 - w / 2, (b[1] + b[3]) / 2 - h / 2])
            s += area * max(0.0, 1.0 - np.linalg.norm(c) / half_diag)
        return float(s)


def _interpolated(frames: list[int], boxes: list[np.ndarray], t: int) -> np.ndarray | None:
    """The box at frame t, linearly interpolated between ``boxes`` at ``frames`` (None outside them)."""
    if not frames or t < frames[0] or t > frames[-1]:
        return None
    f, b = np.asarray(frames), np.stack(boxes)
    return np.array([np.interp(t, f, b[:, k]) for k in range(4)])


def box_of(xyc: np.ndarray, min_conf: float = 0.1) -> np.ndarray | None:
    """Bounding box [x0, y0, x1, y1] of the confident keypoints of one person, or None."""
    ok = xyc[:, 2] > min_conf
    if ok.sum() < 2:
        return None
    p = xyc[ok, :2]
    return np.concatenate([p.min(0), p.max(0)])


def diagonal(b: np.ndarray) -> float:
    return float(np.hypot(b[2] - b[0], b[3] - b[1]))


def near(a: np.ndarray, b: np.ndarray) -> bool:
    """Boxes of about one size whose centres are close (see ``LINK_DISTANCE``)."""
    ha, hb = a[3] - a[1], b[3] - b[1]
    if min(ha, hb) <= 0 or max(ha, hb) > LINK_SIZE_RATIO * min(ha, hb):
        return False
    ca, cb = (a[:2] + a[2:]) / 2, (b[:2] + b[2:]) / 2
    return bool(np.linalg.norm(ca - cb) <= LINK_DISTANCE * 0.5 * (ha + hb))


def intersection(a: np.ndarray, b: np.ndarray) -> float:
    """The area two boxes [x0, y0, x1, y1] share."""
    return max(0.0, min(a[2], b[2]) - max(a[0], b[0])) * max(0.0, min(a[3], b[3]) - max(a[1], b[1]))


def area(a: np.ndarray) -> float:
    return (a[2] - a[0]) * (a[3] - a[1])


def iou(a: np.ndarray, b: np.ndarray) -> float:
    inter = intersection(a, b)
    union = area(a) + area(b) - inter
    return float(inter / union) if union > 0 else 0.0


def appearance(image: np.ndarray, box: np.ndarray, kp: np.ndarray | None = None) -> np.ndarray | None:
    """A person's look: the hue-saturation histogram (16 x 8, sums to 1) of their torso, or None
    where that is under 4 px across.

    The torso is the band between the shoulders and the hips of ``kp`` (MediaPipe's 33 body
    points, :func:`torso_polygon`) where those four are seen; else the middle half across, 15-60%
    down, of ``box``. The box's fractions miss the torso wherever the box is not a standing
    person's (arms raised, legs cut by the frame, or the scan's box of one person taller than
    plain MediaPipe's)."""
    import cv2

    poly = None if kp is None else torso_polygon(kp)
    if poly is None:
        x0, y0, x1, y1 = box
        w, h = x1 - x0, y1 - y0
        poly = np.array([[x0 + 0.25 * w, y0 + 0.15 * h], [x1 - 0.25 * w, y0 + 0.15 * h],
                         [x1 - 0.25 * w, y0 + 0.6 * h], [x0 + 0.25 * w, y0 + 0.6 * h]])
    H, W = image.shape[:2]
    X0, Y0 = np.floor(poly.min(0)).astype(int).clip(0, [W, H])
    X1, Y1 = np.ceil(poly.max(0)).astype(int).clip(0, [W, H])
    if X1 - X0 < 4 or Y1 - Y0 < 4:
        return None
    mask = np.zeros((Y1 - Y0, X1 - X0), np.uint8)
    cv2.fillConvexPoly(mask, np.round(poly - [X0, Y0]).astype(np.int32), 255)
    if cv2.countNonZero(mask) < 16:
        return None
    hsv = cv2.cvtColor(np.ascontiguousarray(image[Y0:Y1, X0:X1]), cv2.COLOR_BGR2HSV)
    hist = cv2.calcHist([hsv], [0, 1], mask, [16, 8], [0, 180, 0, 256])
    return cv2.normalize(hist, None, 1, 0, cv2.NORM_L1)


SHOULDERS, HIPS = (11, 12), (23, 24)  # MediaPipe's body points
TORSO_SEEN = 0.5  # the four points' visibility for the torso to be read from them
# the torso's width where shoulders and hips are seen side-on, as a fraction of its length (a body
# seen from the side is about this deep): at 0.4 the band held little but the swinging arm of the
# shared pan clip's walker, whose track split in two (21 of 30 frames); 0.5-0.6 kept every shared
# clip at least at plain MediaPipe, 0.8 lost dance-circle's spectator (34 of 53; docs/decisions.md)
TORSO_MIN_WIDTH = 0.6


def torso_polygon(kp: np.ndarray) -> np.ndarray | None:
    """The torso of one detection [>= 33, 3] as a quad [4, 2]: along the line from the shoulders'
    midpoint to the hips' (10-90% of it, clear of the neck and the belt), as wide as the wider of
    shoulders and hips, and at least ``TORSO_MIN_WIDTH`` of its length; None where a shoulder or
    a hip is not seen."""
    pts = kp[list(SHOULDERS + HIPS)]
    if len(kp) < 33 or (pts[:, 2] < TORSO_SEEN).any():
        return None
    ls, rs, lh, rh = pts[:, :2]
    top, bottom = (ls + rs) / 2, (lh + rh) / 2
    axis = bottom - top
    length = float(np.linalg.norm(axis))
    if length < 4:
        return None
    d = axis / length
    n = np.array([-d[1], d[0]])
    half = 0.5 * max(np.linalg.norm(ls - rs), np.linalg.norm(lh - rh), TORSO_MIN_WIDTH * length)
    a, b = top + 0.1 * axis, top + 0.9 * axis
    return np.array([a - half * n, a + half * n, b + half * n, b - half * n])


def look_distance(a: np.ndarray | None, b: np.ndarray | None) -> float:
    """Bhattacharyya distance of two looks (0 alike, 1 disjoint; 1 where either is missing)."""
    import cv2

    if a is None or b is None:
        return 1.0
    return float(cv2.compareHist(a, b, cv2.HISTCMP_BHATTACHARYYA))


def build_tracks(boxes: list[list[np.ndarray]], looks: list[list[np.ndarray | None]] | None = None,
                 motion: np.ndarray | None = None) -> list[Track]:
    """Tracks from per-frame lists of boxes (and their looks, :func:`appearance`, and the image's
    cumulative shift per frame [T, 2], :class:`.image_motion.ImageMotion`): associated, linked
    over gaps, ghosts dropped."""
    tracks = link_tracks([part for tr in associate(boxes, looks, motion) for part in split_by_look(tr)], motion)
    tracks = [tr for tr in tracks if len(tr.frames) >= min(MIN_TRACK_FRAMES, len(boxes))]
    for k, tr in enumerate(sorted(tracks, key=lambda tr: tr.frames[0])):
        tr.id = k
    return sorted(tracks, key=lambda tr: tr.id)


def look_distances(looks: list[np.ndarray]) -> np.ndarray:
    """[n, n] :func:`look_distance` of every pair of looks (none missing), at once: OpenCV's
    Bhattacharyya distance is sqrt(1 - sum(sqrt(a * b))) of the histograms scaled to sum 1."""
    h = np.stack([np.asarray(x, np.float64).ravel() for x in looks])
    r = np.sqrt(h / np.maximum(h.sum(1, keepdims=True), 1e-12))
    return np.sqrt(np.clip(1.0 - r @ r.T, 0.0, 1.0))


def typical_look(track: Track) -> np.ndarray | None:
    """The medoid of a track's looks (robust to the few frames an occluder's torso stood in for
    it), of at most ~20 spread over the track; None where it has none."""
    seen = [x for x in track.looks if x is not None]
    if not seen:
        return None
    seen = seen[::max(1, len(seen) // 20)]
    return seen[int(np.argmin(look_distances(seen).sum(1)))]


def split_by_look(track: Track) -> list[Track]:
    """The track, or its pieces where its looks say it holds two people (see ``SPLIT_WITHIN``);
    each piece split again where it too holds two."""
    seen = [k for k, x in enumerate(track.looks) if x is not None]
    n = len(seen)
    if n < 2 * SPLIT_SIDE:
        return [track]
    d = look_distances([track.looks[k] for k in seen])
    before = np.cumsum(d, axis=1)  # before[i, c - 1]: distances of look i to looks 0 .. c-1
    best = None
    for c in range(SPLIT_SIDE, n - SPLIT_SIDE + 1):
        a = int(np.argmin(before[:c, c - 1]))
        b = c + int(np.argmin(before[c:, -1] - before[c:, c - 1]))
        within = max(np.median(d[:c, a]), np.median(d[c:, b]))
        if d[a, b] > LOOK_GATE and within <= SPLIT_WITHIN and (best is None or d[a, b] - within > best[0]):
            best = (d[a, b] - within, seen[c])
    if best is None:
        return [track]
    k = best[1]
    head = Track(track.id, track.frames[:k], track.boxes[:k], track.members[:k], track.looks[:k])
    tail = Track(track.id, track.frames[k:], track.boxes[k:], track.members[k:], track.looks[k:])
    return split_by_look(head) + split_by_look(tail)


def moved(box: np.ndarray, motion: np.ndarray | None, f: int, t: int) -> np.ndarray | None:
    """A box seen at frame f, shifted by the image's motion to frame t (None without ``motion``)."""
    if motion is None:
        return None
    d = motion[t] - motion[f]
    return np.asarray(box, float) + np.array([d[0], d[1], d[0], d[1]])


def placements(box: np.ndarray, f: int, t: int, motion: np.ndarray | None) -> list[np.ndarray]:
    """Where a box seen at frame f may be at frame t: where it was, and, with ``motion``, where
    the image's motion moved it (a camera that follows a person keeps them in place while the
    image streams; a head turn moves everyone with the image)."""
    m = moved(box, motion, f, t)
    return [box] if m is None else [box, m]


def fills_gap(a: Track, b: Track, motion: np.ndarray | None = None) -> bool:
    """Whether b lies in a gap of a and continues a on both sides of it (see ``LINK_APPEARANCE``'s
    last rule)."""
    before = [k for k, f in enumerate(a.frames) if f < b.frames[0]]
    if not before or before[-1] + 1 >= len(a.frames) or a.frames[before[-1] + 1] <= b.frames[-1]:
        return False  # not inside a's span, or a is seen somewhere inside b's
    k = before[-1]
    if a.frames[k + 1] - a.frames[k] > MAX_LINK_GAP:
        return False
    if looks_apart(a.looks[max(0, k + 1 - LOOKS_COMPARED):k + 1], b.looks[:LOOKS_COMPARED]) or typically_apart(a, b):
        return False
    return any(near(p, b.boxes[0]) for p in placements(a.boxes[k], a.frames[k], b.frames[0], motion)) and \
        any(near(p, a.boxes[k + 1]) for p in placements(b.boxes[-1], b.frames[-1], a.frames[k + 1], motion))


def merge_into(a: Track, b: Track) -> None:
    """b's boxes into a, in frame order."""
    rows = sorted(zip(a.frames + b.frames, a.boxes + b.boxes, a.members + b.members, a.looks + b.looks),
                  key=lambda r: r[0])
    a.frames, a.boxes, a.members, a.looks = (list(c) for c in zip(*rows))


def link_tracks(tracks: list[Track], motion: np.ndarray | None = None) -> list[Track]:
    """Join tracks that continue each other across a gap (see ``MAX_LINK_GAP``), and short
    tracks that fill another's gap (``fills_gap``); boxes compared where they were and where the
    image's ``motion`` moved them (:func:`placements`)."""
    tracks = sorted(tracks, key=lambda tr: tr.frames[0])
    for b in sorted(tracks, key=lambda tr: len(tr.frames)):
        host = next((a for a in tracks if a is not b and len(a.frames) > len(b.frames) and fills_gap(a, b, motion)),
                    None)
        if host is not None:
            merge_into(host, b)
            tracks.remove(b)
    changed = True
    typical: dict[int, np.ndarray | None] = {}  # typically_apart's, by track; a merged track's dropped
    while changed:
        changed = False
        best = None
        for a in tracks:
            for b in tracks:
                gap = b.frames[0] - a.frames[-1]
                if a is b or gap <= 0 or gap > MAX_LINK_GAP:
                    continue
                if looks_apart(a.looks[-LOOKS_COMPARED:], b.looks[:LOOKS_COMPARED]) or typically_apart(a, b, typical):
                    continue
                v = iou(a.boxes[-1], b.boxes[0])  # the order of candidates: by the box where it was
                where = placements(a.boxes[-1], a.frames[-1], b.frames[0], motion)
                if (any(iou(p, b.boxes[0]) >= LINK_IOU for p in where)
                        or (gap <= MAX_GAP + 1 and any(near(p, b.boxes[0]) for p in where))
                        or alike_and_alone(a, b, tracks)) and \
                        (best is None or (gap, -v) < best[0]):
                    best = ((gap, -v), a, b)
        if best is not None:
            _, a, b = best
            merge_into(a, b)
            tracks.remove(b)
            typical.pop(id(a), None)
            typical.pop(id(b), None)
            changed = True
    return tracks


def looks_apart(a: list[np.ndarray | None], b: list[np.ndarray | None]) -> bool:
    """Whether the nearest of two lists of looks are farther apart than ``LOOK_GATE`` (False
    where either side has no look: no evidence against)."""
    d = [look_distance(x, y) for x in a for y in b if x is not None and y is not None]
    return bool(d) and min(d) > LOOK_GATE


def typically_apart(a: Track, b: Track, cache: dict | None = None) -> bool:
    """Whether two tracks' typical looks (:func:`typical_look`) are farther apart than ``LOOK_GATE``
    (False where either has none): so the pieces of a track that :func:`split_by_look` cut are not
    joined again by their ends, whose looks are the crossing's mixture. ``cache``: typical looks
    by track (``id``), kept by the caller while the tracks do not change."""
    cache = {} if cache is None else cache
    for tr in (a, b):
        if id(tr) not in cache:
            cache[id(tr)] = typical_look(tr)
    ta, tb = cache[id(a)], cache[id(b)]
    return ta is not None and tb is not None and look_distance(ta, tb) > LOOK_GATE


def seen_between(track: Track, lo: int, hi: int) -> bool:
    """Whether the track has a box at a frame in [lo, hi] (its frames are in order)."""
    k = bisect.bisect_left(track.frames, lo)
    return k < len(track.frames) and track.frames[k] <= hi


def alike_and_alone(a: Track, b: Track, tracks: list[Track]) -> bool:
    """Whether b continues a by the camera-turn rule (see ``LINK_APPEARANCE``): nobody else
    tracked within ``MAX_GAP`` frames of the gap (ghosts, too short to be people, aside), and the
    looks alike: the closest of a's last and b's first ``LOOKS_COMPARED`` boxes (one box cut by
    the frame edge shows mostly background, and its size says nothing either)."""
    lo, hi = a.frames[-1] - MAX_GAP, b.frames[0] + MAX_GAP
    if any(len(tr.frames) >= MIN_TRACK_FRAMES and seen_between(tr, lo, hi)
           for tr in tracks if tr is not a and tr is not b):
        return False
    n = LOOKS_COMPARED
    return min((look_distance(x, y) for x in a.looks[-n:] for y in b.looks[:n]), default=1.0) <= LINK_APPEARANCE


def associate(boxes: list[list[np.ndarray]], looks: list[list[np.ndarray | None]] | None = None,
              motion: np.ndarray | None = None) -> list[Track]:
    """Greedy frame-to-frame association by IoU (see the module docstring). Tracks and
    detections left unmatched are then tried once more with each track's last box moved by the
    image's ``motion`` (:func:`moved`): only there, because a camera that follows a person (the
    background streaming past, the people in place) would otherwise move boxes onto a neighbour
    (measured on the shared rugby clip: tried on every box, the partner's track broke in two)."""
    tracks: list[Track] = []
    for t, frame_boxes in enumerate(boxes):
        frame_looks = looks[t] if looks is not None else [None] * len(frame_boxes)
        live = [tr for tr in tracks if t - tr.frames[-1] <= MAX_GAP + 1]
        used_t: set[int] = set()
        used_d: set[int] = set()
        for compensated in (False, True) if motion is not None else (False,):
            pairs = sorted(((iou(moved(tr.boxes[-1], motion, tr.frames[-1], t) if compensated else tr.boxes[-1], b),
                             k, j) for k, tr in enumerate(live) if k not in used_t
                            for j, b in enumerate(frame_boxes) if j not in used_d), reverse=True)
            for v, k, j in pairs:
                if v < MIN_IOU or k in used_t or j in used_d or \
                        looks_apart(live[k].looks[-LOOKS_COMPARED:], [frame_looks[j]]):
                    continue
                used_t.add(k)
                used_d.add(j)
                live[k].frames.append(t)
                live[k].boxes.append(np.asarray(frame_boxes[j], float))
                live[k].members.append(j)
                live[k].looks.append(frame_looks[j])
        for j, b in enumerate(frame_boxes):
            if j not in used_d:
                tracks.append(Track(id=len(tracks), frames=[t], boxes=[np.asarray(b, float)], members=[j],
                                    looks=[frame_looks[j]]))
    return tracks


def choose_partner(tracks: list[Track], image_size, person: int | None = None) -> Track | None:
    """The track to follow: ``person`` by id, or the largest and most central one."""
    from ..errors import InputError

    if person is not None:
        for tr in tracks:
            if tr.id == person:
                return tr
        raise InputError(f"--person {person}: no such track; tracks are "
                         + ", ".join(f"{tr.id} ({len(tr.frames)} frames)" for tr in tracks))
    if not tracks:
        return None
    return max(tracks, key=lambda tr: tr.score(image_size))
