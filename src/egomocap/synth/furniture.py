"""Furniture in the synthetic world and the interactions that use it (issue 19): the partner sits
down on a bench, leans back on a wall, walks up steps.

Every piece is an axis-aligned box standing on the ground (:class:`Box`): a bench's seat, a wall,
each step of a flight. The partner is placed by contact, not by rule of thumb: the seat is as
high as the seated body's buttocks over its soles, the wall is where the leaning back ends, the
body on the steps is raised until no sole vertex is inside a tread. The feet that stand stay
planted (the root moves so that the soles' centre does not), and every frame says which contact
region the scene holds it by (``contact_label``, :data:`egomocap.body.contact.REGIONS` index;
-1 where the body only stands or walks), so that a fit can be scored on whether it sat where the
truth sat (``eval/contact_metrics.py``).

The wearer walks slowly along an arc in front of the partner (sitting, leaning) or beside them
(steps), the gaze on them: a camera that translates, so that SfM and the dense scene see the
furniture with parallax.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import roma
import torch

from ..body.contact import REGIONS, region_mask
from ..rigid import yaw_matrices
from .motion import Motion, _gait, relaxed_pose
from .wearer import head_turns, min_jerk

FURNITURE_INTERACTIONS = ("sitting", "leaning", "steps")
STEP_RISE, STEP_TREAD, STEP_COUNT, STEP_WIDTH = 0.16, 0.32, 4, 1.4  # m: a common outdoor flight
LANDING = 2.0  # m of level top after the last step
BENCH_DEPTH, BENCH_LENGTH = 0.42, 1.6  # m
WALL_THICKNESS, WALL_LENGTH, WALL_HEIGHT = 0.2, 4.0, 2.4  # m
LEAN_DEG = 12.0  # the trunk's tilt back from upright against the wall
WEARER_SPEED = 0.5  # m/s along the arc


@dataclass
class Box:
    """An axis-aligned box from ``z0`` up: centre (x, y), size (sx, sy, sz)."""

    cx: float
    cy: float
    sx: float
    sy: float
    sz: float
    z0: float = 0.0

    def as_array(self) -> np.ndarray:
        return np.array([self.cx, self.cy, self.sx, self.sy, self.sz, self.z0])

    @classmethod
    def from_array(cls, a) -> "Box":
        return cls(*map(float, a))

    def mesh(self) -> tuple[np.ndarray, np.ndarray]:
        """8 vertices and 12 outward-facing triangles."""
        lo = np.array([self.cx - self.sx / 2, self.cy - self.sy / 2, self.z0])
        hi = lo + [self.sx, self.sy, self.sz]
        v = np.array([[(hi if i & 1 else lo)[0], (hi if i & 2 else lo)[1], (hi if i & 4 else lo)[2]] for i in range(8)])
        quads = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
        f = [(a, b, c) for a, b, c, d in quads] + [(a, c, d) for a, b, c, d in quads]
        return v, np.array(f)

    def signed_distance(self, p: np.ndarray) -> np.ndarray:
        """[...] signed distance (m) of points [..., 3] to the box's surface, negative inside."""
        c = np.array([self.cx, self.cy, self.z0 + self.sz / 2])
        h = np.array([self.sx, self.sy, self.sz]) / 2
        q = np.abs(p - c) - h
        return np.linalg.norm(np.maximum(q, 0), axis=-1) + np.minimum(q.max(-1), 0)


def scene_signed_distance(p: np.ndarray, boxes: list[Box]) -> np.ndarray:
    """Signed distance (m) to the solid of the ground (z <= 0) and every box: negative inside."""
    d = p[..., 2].copy()
    for b in boxes:
        d = np.minimum(d, b.signed_distance(p))
    return d


def furniture_mesh(boxes: list[Box]) -> tuple[np.ndarray, np.ndarray]:
    """One triangle mesh of every box."""
    vs, fs, n = [], [], 0
    for b in boxes:
        v, f = b.mesh()
        vs.append(v)
        fs.append(f + n)
        n += len(v)
    return np.concatenate(vs), np.concatenate(fs)


def _local_contact(body, pose: np.ndarray, shape: torch.Tensor, R: np.ndarray, vertices: bool = False) -> np.ndarray:
    """[T, C, 3] contact vertices (``vertices``: [T, V, 3] every vertex) of the posed body turned
    by R [T, 3, 3], root at the origin."""
    from ..body.base import BodyParams

    T = len(pose)
    zero = torch.zeros(T, 3, dtype=body.dtype)
    with torch.no_grad():
        out = body(BodyParams(zero, zero, torch.as_tensor(pose, dtype=body.dtype), shape), "body25", full_mesh=vertices)
    return np.einsum("tij,tnj->tni", R, (out.vertices if vertices else out.contact).double().numpy())


def _region(body, name: str) -> np.ndarray:
    """Mask over the body's contact vertices of one region (:data:`REGIONS`)."""
    return region_mask(body.contact_groups.cpu().numpy(), name)


def _planted(contact: np.ndarray, soles: np.ndarray, feet_xy: np.ndarray) -> np.ndarray:
    """[T, 2] root xy that keeps the soles' centre at ``feet_xy``."""
    return feet_xy - contact[:, soles, :2].mean(1)


def _arc_wearer(centre_xy: np.ndarray, facing: float, distance: float, t: np.ndarray, eye_height: float,
                rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eye path [T, 3] on an arc of ``distance`` round ``centre_xy`` on the side ``facing``
    (radians, the direction from the partner to the wearer), walked at ``WEARER_SPEED`` through
    the middle of the arc; head turns of +-15 deg."""
    sweep = WEARER_SPEED * (t - t.mean()) / distance
    a = facing + sweep
    eye = np.zeros((len(t), 3))
    eye[:, :2] = centre_xy + distance * np.stack([np.cos(a), np.sin(a)], 1)
    eye[:, 2] = eye_height + 0.015 * np.sin(2 * np.pi * 1.6 * t)
    yaw, pitch = head_turns(t, rng, 15.0, 5.0, start=0.3)
    return eye, yaw, pitch + np.radians(rng.uniform(-3, 3))


def sitting(body, shape, distance, T, fps, eye_height, rng):
    """Standing before a bench, facing the wearer; sits down (1.2 s) and stays seated, talking
    with the right hand."""
    t = np.arange(T) / fps
    pose, idx = relaxed_pose(body.pose_joint_names, T)
    seated = pose[0].copy()
    for side in ("L", "R"):
        seated[idx[f"upperleg01.{side}"], 0] = -1.5  # hip flexion is -x
        seated[idx[f"lowerleg01.{side}"], 0] = 1.5
        seated[idx[f"upperarm01.{side}"], 0] = -1.0  # the hands forward over the thighs (-x flexes
        seated[idx[f"lowerarm01.{side}"], 0] = 0.5  # the shoulder), not hanging into the seat
    t0 = min(0.6, 0.2 * t[-1])
    s = min_jerk(t, t0, 1.2)
    pose = pose * (1 - s)[:, None, None] + seated[None] * s[:, None, None]
    pose[:, idx["lowerarm01.R"], 0] += 0.4 * s * (1 + np.sin(2 * np.pi * 0.8 * t))  # a talking hand
    R = yaw_matrices(np.zeros(T))  # anny faces -Y: towards the wearer, who is at -Y
    c = _local_contact(body, pose, shape, R)
    cs = _local_contact(body, seated[None], shape, R[:1])[0]
    soles, butt = _region(body, "soles"), _region(body, "buttocks_thighs")
    seat_h = float(cs[butt, 2].min() - cs[soles, 2].min())  # the seat where seated feet stand on the floor
    feet = np.array([0.0, distance])
    xy = _planted(c, soles, feet)
    butt_mid = cs[butt, :2].mean(0) + feet - cs[soles, :2].mean(0)
    front = float(butt_mid[1]) - 0.15  # the seat's front edge under the thighs, the shins clear of it
    seat = Box(float(butt_mid[0]), front + BENCH_DEPTH / 2, BENCH_LENGTH, BENCH_DEPTH, seat_h)
    # the lower of the soles on the floor and the buttocks, once over the seat, on it touches
    z = -c[:, soles, 2].min(1)
    over = (c[:, butt, 1] + xy[:, None, 1]).mean(1) > front
    z = np.where(over, np.maximum(z, seat_h - c[:, butt, 2].min(1)), z)
    label = np.where(s > 0.99, REGIONS.index("buttocks_thighs"), -1)
    orient = np.zeros((T, 3))
    transl = np.concatenate([xy, z[:, None]], 1)
    eye, yaw, pitch = _arc_wearer(feet, -np.pi / 2, distance, t, eye_height, rng)
    return pose, orient, transl, [seat], label, eye, yaw, pitch


def leaning(body, shape, distance, T, fps, eye_height, rng):
    """Standing facing the wearer, in front of a wall; leans back onto it (1 s), the back on it,
    and stays, arms relaxed, the right hand gesturing."""
    t = np.arange(T) / fps
    pose, idx = relaxed_pose(body.pose_joint_names, T)
    pose[:, idx["lowerarm01.R"], 0] += 0.3 * (1 + np.sin(2 * np.pi * 0.6 * t))
    t0 = min(0.5, 0.15 * t[-1])
    s = min_jerk(t, t0, 1.0)
    tilt = -np.radians(LEAN_DEG) * s  # about +X: negative tips the head to +Y, backwards
    pose[:, idx["spine03"], 0] += 0.2 * s  # the upper trunk curled forward, the head off the wall
    R = np.stack([roma.rotvec_to_rotmat(torch.tensor([a, 0.0, 0.0], dtype=torch.float64)).numpy() for a in tilt])
    c = _local_contact(body, pose, shape, R)
    soles, back = _region(body, "soles"), _region(body, "back")
    feet = np.array([0.0, distance])
    xy = _planted(c, soles, feet)
    z = -c[:, soles, 2].min(1)
    wall_y = float((c[:, back, 1] + xy[:, None, 1]).max())  # where the back ends up, the lean's end
    wall = Box(0.0, wall_y + WALL_THICKNESS / 2, WALL_LENGTH, WALL_THICKNESS, WALL_HEIGHT)
    label = np.where(s > 0.99, REGIONS.index("back"), -1)
    orient = roma.rotmat_to_rotvec(torch.as_tensor(R)).numpy()
    transl = np.concatenate([xy, z[:, None]], 1)
    eye, yaw, pitch = _arc_wearer(feet, -np.pi / 2, distance, t, eye_height, rng)
    return pose, orient, transl, [wall], label, eye, yaw, pitch


def step_boxes(x0: float, y: float) -> list[Box]:
    """A flight of ``STEP_COUNT`` steps rising along +X from ``x0``, centred on ``y``, then a
    landing: each step a box from the ground up to its tread."""
    boxes = [Box(x0 + (k + 0.5) * STEP_TREAD, y, STEP_TREAD, STEP_WIDTH, (k + 1) * STEP_RISE)
             for k in range(STEP_COUNT - 1)]
    top = x0 + (STEP_COUNT - 1) * STEP_TREAD
    return boxes + [Box(top + LANDING / 2, y, LANDING, STEP_WIDTH, STEP_COUNT * STEP_RISE)]


def steps(body, shape, distance, T, fps, eye_height, rng):
    """Walks along +X at ``distance`` in front of the wearer and up a flight of steps; the
    wearer walks alongside on the ground."""
    t = np.arange(T) / fps
    speed = 0.9
    pose, idx = relaxed_pose(body.pose_joint_names, T)
    phase = 2 * np.pi * 1.7 / 2 * t + rng.uniform(0, 2 * np.pi)
    _gait(pose, idx, phase, 1.0)
    x = speed * (t - t[-1] / 2)
    heading = np.full(T, np.pi / 2)  # anny's -Y forward turned onto +X
    R = yaw_matrices(heading)
    c = _local_contact(body, pose, shape, R)
    soles = _region(body, "soles")
    x0 = -0.3 * speed * t[-1]  # the first riser a fifth of the way in
    boxes = step_boxes(x0, distance)
    xy = np.stack([x, np.full(T, distance)], 1)
    pts = c[:, soles] + np.concatenate([xy, np.zeros((T, 1))], 1)[:, None]
    under = np.zeros(pts.shape[:2])
    for b in boxes:
        inside = (np.abs(pts[..., 0] - b.cx) <= b.sx / 2) & (np.abs(pts[..., 1] - b.cy) <= b.sy / 2)
        under = np.where(inside, np.maximum(under, b.z0 + b.sz), under)
    z = (under - c[:, soles, 2]).max(1)  # raised until no sole vertex is inside a tread
    label = np.where(x > x0, REGIONS.index("soles"), -1)
    transl = np.concatenate([xy, z[:, None]], 1)
    orient = roma.rotmat_to_rotvec(torch.as_tensor(R)).numpy()
    eye = np.zeros((T, 3))
    eye[:, 0] = x - 0.3
    eye[:, 2] = eye_height + 0.02 * np.sin(2 * phase)
    yaw, pitch = head_turns(t, rng, 15.0, 5.0, start=0.3)
    return pose, orient, transl, boxes, label, eye, yaw, pitch + np.radians(rng.uniform(-3, 3))


def furniture_motion(interaction: str, body, shape: torch.Tensor, distance: float, T: int, fps: float,
                     eye_height: float, rng: np.random.Generator) -> tuple[Motion, list[Box], np.ndarray]:
    """The partner and wearer of a furniture interaction, the furniture, and each frame's contact
    label (:data:`REGIONS` index, -1: none but the feet on the ground)."""
    make = {"sitting": sitting, "leaning": leaning, "steps": steps}[interaction]
    pose, orient, transl, boxes, label, eye, yaw, pitch = make(body, shape, distance, T, fps, eye_height, rng)
    m = Motion(body_pose=pose, heading=np.zeros(T), root_xy=transl[:, :2], eye=eye, look_yaw_offset=yaw,
               look_pitch=pitch, global_orient=orient, transl=transl, source=f"procedural {interaction}")
    return m, boxes, label
