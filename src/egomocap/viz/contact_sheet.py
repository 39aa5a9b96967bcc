"""A contact sheet: a grid of a few frames with the keypoints drawn, to see if detection worked."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from ..atomic import atomic_path
from ..body import joint_sets

# limbs drawn between joints, by name; a pair whose names a joint set lacks is skipped
LIMBS = [("shoulder", "elbow"), ("elbow", "wrist"), ("hip", "knee"), ("knee", "ankle"),
         ("shoulder", "hip"), ("ankle", "heel")]
HAND_CHAINS = [["wrist", f"f{f}_1", f"f{f}_2", f"f{f}_3", f"f{f}_tip"] for f in range(1, 6)]
COLOURS = {"left": (255, 128, 0), "right": (0, 128, 255), "mid": (0, 220, 0)}  # BGR


def _name_index(joint_set: str) -> dict[str, int]:
    out = {}
    for i, n in enumerate(joint_sets.names(joint_set)):
        low = n.lower()
        for side, short in (("left", "l"), ("right", "r")):
            if low.startswith(short) and not low.startswith(side) and n[1:2].isupper():
                low = f"{side}_{n[1:].lower()}"  # OpenPose style: LShoulder -> left_shoulder
        out[low] = i
    return out


def edges(joint_set: str) -> list[tuple[int, int, str]]:
    """(i, j, side) pairs to draw for a joint set."""
    idx = _name_index(joint_set)
    out = []
    for side in ("left", "right"):
        for a, b in LIMBS:
            if f"{side}_{a}" in idx and f"{side}_{b}" in idx:
                out.append((idx[f"{side}_{a}"], idx[f"{side}_{b}"], side))
        for chain in HAND_CHAINS:
            names = [f"{side}_hand_{c}" for c in chain]
            if all(n in idx for n in names):
                out += [(idx[a], idx[b], side) for a, b in zip(names[:-1], names[1:])]
    for a, b in (("left_shoulder", "right_shoulder"), ("left_hip", "right_hip")):
        if a in idx and b in idx:
            out.append((idx[a], idx[b], "mid"))
    return out


def draw_keypoints(img: np.ndarray, xyc: np.ndarray, joint_set: str, min_conf: float = 0.0) -> np.ndarray:
    """Draw one person's keypoints (internal pixel convention) on a BGR image, in place."""
    s = 1 << 4  # sub-pixel drawing: OpenCV pixel centres are at integer coordinates
    to_cv = lambda p: (int(round((p[0] - 0.5) * s)), int(round((p[1] - 0.5) * s)))  # noqa: E731
    for i, j, side in edges(joint_set):
        if xyc[i, 2] > min_conf and xyc[j, 2] > min_conf:
            cv2.line(img, to_cv(xyc[i]), to_cv(xyc[j]), COLOURS[side], 2, cv2.LINE_AA, shift=4)
    for p in xyc:
        if p[2] > min_conf:
            cv2.circle(img, to_cv(p), 3 * s, (255, 255, 255), -1, cv2.LINE_AA, shift=4)
    return img


def contact_sheet(images: list[np.ndarray], xycs: list[np.ndarray], labels: list[str], joint_set: str,
                  path: Path, cols: int = 3, thumb_width: int = 320) -> None:
    tiles = []
    for img, xyc, label in zip(images, xycs, labels):
        img = draw_keypoints(img.copy(), xyc, joint_set)
        s = thumb_width / img.shape[1]
        tile = cv2.resize(img, (thumb_width, max(1, round(img.shape[0] * s))), interpolation=cv2.INTER_AREA)
        cv2.putText(tile, label, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(tile, label, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
        tiles.append(tile)
    if not tiles:
        return
    h = max(t.shape[0] for t in tiles)
    tiles = [cv2.copyMakeBorder(t, 0, h - t.shape[0], 0, 0, cv2.BORDER_CONSTANT) for t in tiles]
    while len(tiles) % cols:
        tiles.append(np.zeros_like(tiles[0]))
    rows = [np.hstack(tiles[r:r + cols]) for r in range(0, len(tiles), cols)]
    with atomic_path(path) as tmp:
        cv2.imwrite(str(tmp), np.vstack(rows))


PARTNER_COLOUR = (60, 200, 60)  # BGR: the followed track's frame
OTHER_COLOUR = (160, 160, 160)


def tracks_sheet(info: dict, frame_paths: list[Path], path: Path, height: int = 200) -> None:
    """``keypoints_tracks.png``: one crop per tracked person (their largest view), labelled with
    the track id, the frames seen and, in green, the partner followed; so ``--person ID`` is a
    glance away."""
    tiles = []
    for tr in info["tracks"]:
        img = cv2.imread(str(frame_paths[tr["view_frame"]]))
        if img is None:
            continue
        x0, y0, x1, y1 = tr["view_box"]
        pad = 0.1 * max(x1 - x0, y1 - y0)
        H, W = img.shape[:2]
        x0, y0 = int(max(0, x0 - pad)), int(max(0, y0 - pad))
        x1, y1 = int(min(W, x1 + pad)), int(min(H, y1 + pad))
        if x1 - x0 < 2 or y1 - y0 < 2:
            continue
        crop = img[y0:y1, x0:x1]
        w = max(1, round(crop.shape[1] * height / crop.shape[0]))
        tile = cv2.resize(crop, (max(w, 170), height), interpolation=cv2.INTER_AREA)
        partner = tr["id"] == info.get("partner")
        tile = cv2.copyMakeBorder(tile, 4, 40, 4, 4, cv2.BORDER_CONSTANT,
                                  value=PARTNER_COLOUR if partner else OTHER_COLOUR)
        for k, text in enumerate((f"id {tr['id']}" + (" partner" if partner else ""),
                                  f"{tr['frames_seen']} frames, {tr['first_frame']}-{tr['last_frame']}")):
            cv2.putText(tile, text, (6, height + 22 + 16 * k), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
        tiles.append(tile)
    if not tiles:
        return
    h = max(t.shape[0] for t in tiles)
    row = np.hstack([cv2.copyMakeBorder(t, 0, h - t.shape[0], 0, 4, cv2.BORDER_CONSTANT, value=(255, 255, 255))
                     for t in tiles])
    with atomic_path(path) as tmp:
        cv2.imwrite(str(tmp), row)
