"""Camera poses from the headset's own tracking: a trajectory file instead of SfM (``--trajectory``).

Egocentric devices know where they are (Aria's MPS, HoloLens, ARKit/ARCore logs). Two formats:

- **TUM** (``t tx ty tz qx qy qz qw`` per line, ``#`` comments): the camera's optical centre and
  orientation in the world, i.e. world_from_camera with OpenCV camera axes (x right, y down,
  z forward), t in seconds;
- **Aria MPS** ``closed_loop_trajectory.csv``: ``tracking_timestamp_us`` and
  ``tx/ty/tz/qx/qy/qz/qw_world_device`` (world_from_device), and the world's gravity
  (``gravity_x/y/z_world``) where the file has it. The device is not the camera: give the
  camera's pose on the device (``sfm.device_from_camera``, from the device calibration).

Frames are matched by time: a frame at ``t`` seconds into the video takes the pose at
``t + offset`` on the trajectory's clock (``sfm.trajectory_offset_s``; by default the trajectory's
first sample is the video's first frame), interpolated between the two nearest samples (position
linearly, orientation by slerp). Such poses are metric: S is 1, and the fit's two scale cues
become checks on it.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from ..errors import InputError

ARIA_COLUMNS = ("tracking_timestamp_us", "tx_world_device", "ty_world_device", "tz_world_device",
                "qx_world_device", "qy_world_device", "qz_world_device", "qw_world_device")
ARIA_GRAVITY = ("gravity_x_world", "gravity_y_world", "gravity_z_world")
# A frame farther than this from every sample is not posed by the trajectory (it is interpolated
# between posed frames, or refused when too few are posed).
MAX_GAP_S = 0.25


@dataclass
class Trajectory:
    times: np.ndarray  # [N] seconds, the file's clock, increasing
    world_from_device: np.ndarray  # [N, 4, 4] metres
    gravity: np.ndarray | None  # unit gravity direction in the world, when the file gives it
    format: str


def _pose(t: np.ndarray, q_xyzw: np.ndarray) -> np.ndarray:
    T = np.tile(np.eye(4), (len(t), 1, 1))
    T[:, :3, :3] = Rotation.from_quat(q_xyzw).as_matrix()
    T[:, :3, 3] = t
    return T


def read_trajectory(path: Path) -> Trajectory:
    """A TUM or Aria MPS trajectory, checked: finite, unit quaternions, increasing times."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: trajectory file not found")
    text = path.read_text(errors="replace")
    first = next((line for line in text.splitlines() if line.strip() and not line.startswith("#")), "")
    if "tracking_timestamp_us" in first:
        traj = _read_aria(path)
    else:
        traj = _read_tum(path, text)
    if len(traj.times) < 2:
        raise InputError(f"{path}: a trajectory needs at least two poses, found {len(traj.times)}")
    if not np.all(np.diff(traj.times) > 0):
        order = np.argsort(traj.times, kind="stable")
        traj.times, traj.world_from_device = traj.times[order], traj.world_from_device[order]
        if not np.all(np.diff(traj.times) > 0):
            raise InputError(f"{path}: two poses share a timestamp")
    return traj


def _read_tum(path: Path, text: str) -> Trajectory:
    rows = []
    for n, line in enumerate(text.splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.replace(",", " ").split()
        try:
            vals = [float(v) for v in parts]
        except ValueError:
            raise InputError(f"{path}: line {n}: expected 't tx ty tz qx qy qz qw' (TUM) numbers, got {line[:60]!r}") from None
        if len(vals) != 8:
            raise InputError(f"{path}: line {n}: {len(vals)} numbers; a TUM line has 8 (t tx ty tz qx qy qz qw)")
        rows.append(vals)
    a = np.asarray(rows, float).reshape(-1, 8)
    _check(path, a[:, 1:4], a[:, 4:8])
    return Trajectory(times=a[:, 0], world_from_device=_pose(a[:, 1:4], a[:, 4:8]), gravity=None, format="tum")


def _read_aria(path: Path) -> Trajectory:
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        missing = [c for c in ARIA_COLUMNS if c not in (reader.fieldnames or [])]
        if missing:
            raise InputError(f"{path}: an Aria MPS trajectory needs the columns {', '.join(missing)}")
        has_g = all(c in reader.fieldnames for c in ARIA_GRAVITY)
        rows, grav = [], []
        for n, r in enumerate(reader, 2):
            try:
                rows.append([float(r[c]) for c in ARIA_COLUMNS])
                if has_g:
                    grav.append([float(r[c]) for c in ARIA_GRAVITY])
            except (TypeError, ValueError):
                raise InputError(f"{path}: line {n}: a value of {', '.join(ARIA_COLUMNS)} is not a number") from None
    a = np.asarray(rows, float).reshape(-1, 8)
    _check(path, a[:, 1:4], a[:, 4:8])
    gravity = None
    if grav:
        g = np.median(np.asarray(grav), axis=0)
        if np.linalg.norm(g) > 0:
            gravity = g / np.linalg.norm(g)
    return Trajectory(times=a[:, 0] * 1e-6, world_from_device=_pose(a[:, 1:4], a[:, 4:8]), gravity=gravity,
                      format="aria")


def _check(path: Path, t: np.ndarray, q: np.ndarray) -> None:
    if not (np.isfinite(t).all() and np.isfinite(q).all()):
        raise InputError(f"{path}: holds non-finite positions or orientations")
    norms = np.linalg.norm(q, axis=1)
    if np.any(np.abs(norms - 1) > 1e-3):
        bad = int(np.argmax(np.abs(norms - 1)))
        raise InputError(f"{path}: pose {bad + 1}'s quaternion has norm {norms[bad]:.4f}, not 1")


def device_from_camera(values) -> np.ndarray:
    """The camera's pose on the device, 4x4, from ``(tx, ty, tz, qx, qy, qz, qw)``, a flat 4x4 (16
    numbers), or None (identity: the trajectory is the camera's)."""
    if values is None:
        return np.eye(4)
    v = np.asarray(values, float).reshape(-1)
    if v.size == 7:
        return _pose(v[None, :3], v[None, 3:])[0]
    if v.size == 16:
        return v.reshape(4, 4)
    raise InputError(f"sfm.device_from_camera: expected tx,ty,tz,qx,qy,qz,qw or 16 numbers, got {v.size}")


def poses_at(traj: Trajectory, frame_times: np.ndarray, offset_s: float | None,
             cam_on_device: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """world_from_cam [T, 4, 4] at the frames' times, and which frames the trajectory covers
    (within ``MAX_GAP_S`` of a sample, inside its span)."""
    offset = traj.times[0] - frame_times[0] if offset_s is None else offset_s
    t = np.asarray(frame_times, float) + offset
    inside = (t >= traj.times[0]) & (t <= traj.times[-1])
    after = np.clip(np.searchsorted(traj.times, t), 1, len(traj.times) - 1)  # the samples either side
    near = np.minimum(np.abs(traj.times[after] - t), np.abs(traj.times[after - 1] - t))
    ok = inside & (near <= MAX_GAP_S)
    out = np.tile(np.eye(4), (len(t), 1, 1))
    if ok.any():
        tc = t[ok]
        rot = Slerp(traj.times, Rotation.from_matrix(traj.world_from_device[:, :3, :3]))(tc).as_matrix()
        pos = np.stack([np.interp(tc, traj.times, traj.world_from_device[:, k, 3]) for k in range(3)], 1)
        out[ok, :3, :3], out[ok, :3, 3] = rot, pos
        out[ok] = out[ok] @ cam_on_device
    return out, ok


def gravity_rotation(gravity: np.ndarray) -> np.ndarray:
    """The rotation taking the world's ``gravity`` direction to -Z (the smallest such turn)."""
    g = np.asarray(gravity, float) / np.linalg.norm(gravity)
    target = np.array([0.0, 0.0, -1.0])
    axis = np.cross(g, target)
    s, c = np.linalg.norm(axis), float(g @ target)
    if s < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    return Rotation.from_rotvec(axis / s * np.arctan2(s, c)).as_matrix()


# A path shorter than this (metres, the longest axis of the camera centres' spread) says nothing
# about gravity; a longer one is walked on level ground, so up is perpendicular to it.
MIN_TRAVEL_M = 0.5


def travel_direction(centres: np.ndarray) -> np.ndarray | None:
    """The main direction the camera travelled in (unit), or None for a head that stays put.

    A walking wearer's head travels level: gravity is perpendicular to this direction."""
    c = np.asarray(centres, float) - np.mean(centres, axis=0)
    if len(c) < 2:
        return None
    Vt = np.linalg.svd(c, full_matrices=False)[2]
    extent = np.ptp(c @ Vt[0])
    return Vt[0] if extent >= MIN_TRAVEL_M else None


def level_up(up: np.ndarray, travel: np.ndarray | None) -> np.ndarray:
    """``up`` turned to be perpendicular to the direction of travel (the nearest such direction)."""
    if travel is None:
        return up / np.linalg.norm(up)
    u = up - (up @ travel) * travel
    return u / np.linalg.norm(u)
