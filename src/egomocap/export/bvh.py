"""BVH motion from skeleton joint positions, and a small BVH reader with forward kinematics.

Writing: offsets are the rest skeleton's bones (the fitted shape, zero pose); each frame's
joint rotations are solved from the posed joint positions: at a joint with several children,
the rotation that best maps the rest child vectors onto the posed ones (Kabsch); at a joint
with one child, the smallest rotation turning the parent-carried rest bone onto the posed bone
(twist about a bone is not observable from positions and is inherited from the parent); a leaf
keeps its parent's rotation. Axes: BVH's +Y up, +Z forward (our world's +Z up is turned to +Y);
units: centimetres. Channels: the root's position, then ``Zrotation Xrotation Yrotation`` per
joint (intrinsic Z, X, Y: R = Rz Rx Ry).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from ..atomic import write_text
from ..errors import InputError
from ..rigid import kabsch

CM = 100.0
Z_UP_TO_Y_UP = np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]])  # (x, y, z) -> (x, z, -y)


def _swing(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking direction a to direction b (identity for a zero vector)."""
    if np.linalg.norm(a) < 1e-12 or np.linalg.norm(b) < 1e-12:
        return np.eye(3)
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    v, c = np.cross(a, b), float(a @ b)
    s = np.linalg.norm(v)
    if s < 1e-9:
        if c > 0:
            return np.eye(3)
        axis = np.cross(a, [1.0, 0, 0]) if abs(a[0]) < 0.9 else np.cross(a, [0, 1.0, 0])
        return Rotation.from_rotvec(np.pi * axis / np.linalg.norm(axis)).as_matrix()
    return Rotation.from_rotvec(v / s * np.arctan2(s, c)).as_matrix()


def solve_rotations(rest: np.ndarray, posed: np.ndarray, parents: list[int]) -> np.ndarray:
    """Global rotations [T, J, 3, 3] that carry the rest skeleton onto the posed joints."""
    T, J, _ = posed.shape
    children = [[c for c in range(J) if parents[c] == j] for j in range(J)]
    R = np.zeros((T, J, 3, 3))
    for t in range(T):
        for j in range(J):  # parents come before their children
            Rp = R[t, parents[j]] if parents[j] >= 0 else np.eye(3)
            ch = children[j]
            if len(ch) >= 2:
                R[t, j] = kabsch(rest[ch] - rest[j], posed[t, ch] - posed[t, j])
            elif len(ch) == 1:
                c = ch[0]
                R[t, j] = _swing(Rp @ (rest[c] - rest[j]), posed[t, c] - posed[t, j]) @ Rp
            else:
                R[t, j] = Rp
    return R


def write_bvh(path: Path, names: list[str], parents: list[int], rest: np.ndarray, posed: np.ndarray,
              fps: float) -> None:
    """``rest`` [J, 3] and ``posed`` [T, J, 3] in our world frame (+Z up, metres)."""
    rest_b = rest @ Z_UP_TO_Y_UP.T * CM
    posed_b = posed @ Z_UP_TO_Y_UP.T * CM
    R = solve_rotations(rest_b, posed_b, parents)
    J = len(names)
    children = [[c for c in range(J) if parents[c] == j] for j in range(J)]
    lines = ["HIERARCHY"]

    def emit(j: int, depth: int) -> None:
        ind = "  " * depth
        off = rest_b[j] - (rest_b[parents[j]] if parents[j] >= 0 else rest_b[j])
        if parents[j] < 0:
            lines.append(f"{ind}ROOT {names[j]}")
        else:
            lines.append(f"{ind}JOINT {names[j]}")
        lines.append(f"{ind}{{")
        lines.append(f"{ind}  OFFSET {off[0]:.6f} {off[1]:.6f} {off[2]:.6f}")
        if parents[j] < 0:
            lines.append(f"{ind}  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation")
        else:
            lines.append(f"{ind}  CHANNELS 3 Zrotation Xrotation Yrotation")
        for c in children[j]:
            emit(c, depth + 1)
        if not children[j]:
            lines.extend([f"{ind}  End Site", f"{ind}  {{", f"{ind}    OFFSET 0.000000 5.000000 0.000000", f"{ind}  }}"])
        lines.append(f"{ind}}}")

    for root in [j for j in range(J) if parents[j] < 0]:
        emit(root, 0)
    order = []

    def walk(j: int) -> None:
        order.append(j)
        for c in children[j]:
            walk(c)

    for root in [j for j in range(J) if parents[j] < 0]:
        walk(root)
    lines += ["MOTION", f"Frames: {len(posed)}", f"Frame Time: {1.0 / fps:.8f}"]
    for t in range(len(posed)):
        row = []
        for j in order:
            local = R[t, j] if parents[j] < 0 else R[t, parents[j]].T @ R[t, j]
            zxy = Rotation.from_matrix(local).as_euler("ZXY", degrees=True)
            if parents[j] < 0:
                row += list(posed_b[t, j])
            row += list(zxy)
        lines.append(" ".join(f"{v:.6f}" for v in row))
    write_text(path, "\n".join(lines) + "\n")


@dataclass
class Bvh:
    names: list[str]
    parents: list[int]
    offsets: np.ndarray  # [J, 3]
    channels: list[list[str]]
    motion: np.ndarray  # [T, C]
    frame_time: float

    def positions(self) -> np.ndarray:
        """Forward kinematics: joint positions [T, J, 3] in the file's units and axes."""
        T, J = len(self.motion), len(self.names)
        out = np.zeros((T, J, 3))
        glob = np.zeros((T, J, 3, 3))
        col = 0
        for j in range(J):
            ch = self.channels[j]
            vals = self.motion[:, col:col + len(ch)]
            col += len(ch)
            pos = np.tile(self.offsets[j], (T, 1)).astype(float)
            rot = np.tile(np.eye(3), (T, 1, 1))
            rot_axes = "".join(c[0] for c in ch if c.endswith("rotation"))
            rot_vals = np.stack([vals[:, k] for k, c in enumerate(ch) if c.endswith("rotation")], 1) if rot_axes else None
            for k, c in enumerate(ch):
                # a position channel is the joint's local position, not added to the OFFSET (the
                # rest value), as Blender's importer reads it: the shared BNC clips give every
                # joint position channels equal to its offset, so adding doubled every bone and
                # the stance feet slid 100 mm per frame at 10 fps (hips at 1.84 m)
                if c.endswith("position"):
                    pos[:, "XYZ".index(c[0])] = vals[:, k]
            if rot_axes:
                rot = Rotation.from_euler(rot_axes.upper(), rot_vals, degrees=True).as_matrix()
            p = self.parents[j]
            if p < 0:
                glob[:, j] = rot
                out[:, j] = pos
            else:
                glob[:, j] = glob[:, p] @ rot
                out[:, j] = out[:, p] + np.einsum("tij,tj->ti", glob[:, p], pos)
        return out


def read_bvh(path: Path) -> Bvh:
    """Parse a BVH file (joints in file order, parents before children)."""
    path = Path(path)
    try:
        tokens = path.read_text().split()
    except OSError as e:
        raise InputError(f"{path}: cannot read ({e.strerror})") from e
    names, parents, offsets, channels = [], [], [], []
    stack: list[int] = []
    i = 0
    try:
        while tokens[i] != "MOTION":
            tok = tokens[i]
            if tok in ("ROOT", "JOINT"):
                names.append(tokens[i + 1])
                parents.append(stack[-1] if stack else -1)
                offsets.append(None)
                channels.append([])
                i += 2
            elif tok == "End":
                # skip the End Site block
                depth = 0
                i += 2
                while True:
                    if tokens[i] == "{":
                        depth += 1
                    elif tokens[i] == "}":
                        depth -= 1
                        if depth == 0:
                            i += 1
                            break
                    i += 1
            elif tok == "{":
                stack.append(len(names) - 1)
                i += 1
            elif tok == "}":
                stack.pop()
                i += 1
            elif tok == "OFFSET":
                offsets[-1] = np.array([float(v) for v in tokens[i + 1:i + 4]])
                i += 4
            elif tok == "CHANNELS":
                n = int(tokens[i + 1])
                channels[-1] = tokens[i + 2:i + 2 + n]
                i += 2 + n
            else:
                i += 1
        n_frames = int(tokens[i + 2])
        frame_time = float(tokens[i + 5])
        values = np.array([float(v) for v in tokens[i + 6:]])
    except (IndexError, ValueError) as e:
        raise InputError(f"{path}: not a readable BVH file ({e})") from e
    C = sum(len(c) for c in channels)
    if values.size != n_frames * C:
        raise InputError(f"{path}: {values.size} motion values, expected {n_frames} frames x {C} channels")
    return Bvh(names, parents, np.stack(offsets), channels, values.reshape(n_frames, C), frame_time)
