"""Named keypoint sets and how each keypoint is made from a body model's primitives.

A keypoint is a *recipe*: a weighted sum of named base keypoints (the body model's regressed
COCO-WholeBody body+feet points, bone heads, and named surface vertices). Adapters supply the
base points; this module only says how detector joints combine them, so the same recipes serve
anny and SMPL-X.

Base names used here:
    coco names (``nose``, ``left_eye`` ... ``right_heel``): regressed by the body model.
    ``bone:NAME``: the head of a skeleton bone (e.g. ``bone:finger2-1.L``).
    ``tip:NAME``: the surface vertex furthest along bone NAME (a finger tip).
"""

from __future__ import annotations

COCO23 = ["nose", "left_eye", "right_eye", "left_ear", "right_ear", "left_shoulder", "right_shoulder",
          "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hip", "right_hip",
          "left_knee", "right_knee", "left_ankle", "right_ankle", "left_big_toe", "right_big_toe",
          "left_small_toe", "right_small_toe", "left_heel", "right_heel"]

Recipe = dict[str, float]


def _one(name: str) -> Recipe:
    return {name: 1.0}


def _mid(a: str, b: str) -> Recipe:
    return {a: 0.5, b: 0.5}


COCO17: list[tuple[str, Recipe]] = [(n, _one(n)) for n in COCO23[:17]]

BODY25: list[tuple[str, Recipe]] = [
    ("Nose", _one("nose")), ("Neck", _mid("left_shoulder", "right_shoulder")),
    ("RShoulder", _one("right_shoulder")), ("RElbow", _one("right_elbow")), ("RWrist", _one("right_wrist")),
    ("LShoulder", _one("left_shoulder")), ("LElbow", _one("left_elbow")), ("LWrist", _one("left_wrist")),
    ("MidHip", _mid("left_hip", "right_hip")),
    ("RHip", _one("right_hip")), ("RKnee", _one("right_knee")), ("RAnkle", _one("right_ankle")),
    ("LHip", _one("left_hip")), ("LKnee", _one("left_knee")), ("LAnkle", _one("left_ankle")),
    ("REye", _one("right_eye")), ("LEye", _one("left_eye")), ("REar", _one("right_ear")), ("LEar", _one("left_ear")),
    ("LBigToe", _one("left_big_toe")), ("LSmallToe", _one("left_small_toe")), ("LHeel", _one("left_heel")),
    ("RBigToe", _one("right_big_toe")), ("RSmallToe", _one("right_small_toe")), ("RHeel", _one("right_heel")),
]

# OpenPose BODY_25B (the 25 body points of the 135-point model): COCO-17 order, then
# upper neck, head top, and the six foot points.
BODY25B: list[tuple[str, Recipe]] = COCO17 + [
    ("UpperNeck", _one("bone:neck03")), ("HeadTop", _one("tip:head")),
    ("LBigToe", _one("left_big_toe")), ("LSmallToe", _one("left_small_toe")), ("LHeel", _one("left_heel")),
    ("RBigToe", _one("right_big_toe")), ("RSmallToe", _one("right_small_toe")), ("RHeel", _one("right_heel")),
]

# OpenPose COCO-18: COCO-17 reordered with a neck.
COCO18: list[tuple[str, Recipe]] = [BODY25[i] for i in (0, 1, 2, 3, 4, 5, 6, 7, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18)]


def _mediapipe33() -> list[tuple[str, Recipe]]:
    out: list[tuple[str, Recipe]] = [("nose", _one("nose"))]
    for side in ("left", "right"):
        e = f"{side}_eye"
        out += [(f"{side}_eye_inner", _one(e)), (e, _one(e)), (f"{side}_eye_outer", _one(e))]
    out += [("left_ear", _one("left_ear")), ("right_ear", _one("right_ear")),
            # the mouth corners lie just below the nose; offset towards the ears' height
            ("mouth_left", {"nose": 0.85, "left_ear": 0.15}), ("mouth_right", {"nose": 0.85, "right_ear": 0.15})]
    for a in ("shoulder", "elbow", "wrist"):
        out += [(f"left_{a}", _one(f"left_{a}")), (f"right_{a}", _one(f"right_{a}"))]
    for mp, bone in (("pinky", "finger5-1"), ("index", "finger2-1"), ("thumb", "finger1-3")):
        out += [(f"left_{mp}", _one(f"bone:{bone}.L")), (f"right_{mp}", _one(f"bone:{bone}.R"))]
    for a in ("hip", "knee", "ankle", "heel"):
        out += [(f"left_{a}", _one(f"left_{a}")), (f"right_{a}", _one(f"right_{a}"))]
    out += [("left_foot_index", _one("left_big_toe")), ("right_foot_index", _one("right_big_toe"))]
    return out


MEDIAPIPE33 = _mediapipe33()


def _hand21(side: str) -> list[tuple[str, Recipe]]:
    """MediaPipe / OpenPose 21-point hand: wrist, then 4 points per finger from thumb to pinky."""
    s = side[0].upper()
    out: list[tuple[str, Recipe]] = [("wrist", _one(f"bone:wrist.{s}"))]
    for f in range(1, 6):
        # thumb: metacarpal is finger1-1; other fingers start at their first phalanx
        out += [(f"f{f}_1", _one(f"bone:finger{f}-1.{s}")), (f"f{f}_2", _one(f"bone:finger{f}-2.{s}")),
                (f"f{f}_3", _one(f"bone:finger{f}-3.{s}")), (f"f{f}_tip", _one(f"tip:finger{f}-3.{s}"))]
    return out


JOINT_SETS: dict[str, list[tuple[str, Recipe]]] = {
    "coco17": COCO17,
    "coco18": COCO18,
    "body25": BODY25,
    "body25b": BODY25B,
    "mediapipe33": MEDIAPIPE33,
    "hand21_left": _hand21("left"),
    "hand21_right": _hand21("right"),
}

# Per-joint weights k_i for E_J: approximated points count less than regressed ones.
LOW_WEIGHT = {"left_eye_inner", "left_eye_outer", "right_eye_inner",
              "right_eye_outer", "mouth_left", "mouth_right"}


# Hand points in the reprojection term: 21 per hand, so each counts little (0.05: the 21 points
# weigh about one body joint per hand) and they place and orient the hand; the fingers' curl is
# fitted by the hands' shape term (``fitting.terms.HandShape``), which the hand's place and size
# do not enter. ``python benchmarks/hand_suite.py`` measured 0.2-1.0 against 0.05 with the
# fingers fitted by reprojection alone: the body no better, the fingers barely.
HAND_WEIGHT = 0.05


def joint_weights(joint_set: str) -> list[float]:
    return [0.2 if name in LOW_WEIGHT else HAND_WEIGHT if "_hand_" in name else 1.0
            for name, _ in get(joint_set)]


HANDS_SUFFIX = "+hands"


def with_hands(joint_set: str) -> list[tuple[str, Recipe]]:
    """A body set followed by the left and the right 21-point hand (``left_hand_f1_1`` ...)."""
    out = list(JOINT_SETS[joint_set])
    for side in ("left", "right"):
        out += [(f"{side}_hand_{n}", r) for n, r in JOINT_SETS[f"hand21_{side}"]]
    return out


def get(joint_set: str) -> list[tuple[str, Recipe]]:
    """The recipes of a joint set; ``NAME+hands`` appends both hands to body set NAME."""
    from ..errors import InputError

    base = joint_set[: -len(HANDS_SUFFIX)] if joint_set.endswith(HANDS_SUFFIX) else joint_set
    if base not in JOINT_SETS or base.startswith("hand21"):
        if joint_set in JOINT_SETS:
            return JOINT_SETS[joint_set]
        raise InputError(f"unknown joint set '{joint_set}'; known: {', '.join(sorted(JOINT_SETS))}"
                         f" (body sets also with '{HANDS_SUFFIX}')")
    return with_hands(base) if base != joint_set else JOINT_SETS[base]


def hand_points(joint_set: str) -> dict[str, list[int]]:
    """The indices of each hand's 21 points in a joint set (``left``/``right`` -> the wrist
    first, then the finger points thumb to little finger, as ``with_hands`` appends them); empty
    without hands."""
    ns = names(joint_set)
    out = {side: [i for i, n in enumerate(ns) if n.startswith(f"{side}_hand_")] for side in ("left", "right")}
    return {side: idx for side, idx in out.items() if idx}


def body_set(joint_set: str) -> str:
    """The body part of a joint set name (``mediapipe33+hands`` -> ``mediapipe33``)."""
    return joint_set[: -len(HANDS_SUFFIX)] if joint_set.endswith(HANDS_SUFFIX) else joint_set


def names(joint_set: str) -> list[str]:
    return [n for n, _ in get(joint_set)]


def part_indices(joint_set: str, *parts: str) -> list[int]:
    """Indices of the joints that name one of ``parts`` in any of the sets' conventions: both
    sides (``left_hip``/``right_hip``, ``LHip``/``RHip``) and an unsided name (``Neck``)."""
    want = set()
    for part in parts:
        p = part.lower()
        want |= {f"left_{p}", f"right_{p}", f"l{p}", f"r{p}", p}
    return [i for i, n in enumerate(names(joint_set)) if n.lower() in want]


def flip_pairs(joint_set: str) -> list[tuple[int, int]]:
    """Index pairs (left, right) of a joint set, for mirror checks."""
    ns = names(joint_set)
    out = []
    for i, n in enumerate(ns):
        for a, b in (("left", "right"), ("L", "R")):
            if n.startswith(a):
                m = b + n[len(a):]
                if m in ns:
                    out.append((i, ns.index(m)))
    return out
