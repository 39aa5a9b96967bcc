"""Gravity and the ground from the partner, where the scene gives no ground points.

A camera that only turns (``scene.rotation``) sees no structure, so no ground plane comes out of
it. The partner stands on that ground: in each frame where their nose and an ankle are seen, the
person's image height says how far away they are (a body twice as far looks half as tall), which
places the ankle and the nose in the camera, then in the world through the rotation track. Over
the frames:

* **up** (minus gravity) is the direction in which the nose stands above the ankles in every
  frame at once: people stand and walk upright (the interactions of the paper). Each frame's
  ankle lies on its pixel's ray at an unknown depth, the nose ``NOSE_ABOVE_ANKLE`` statures
  above it along up; the depths and up are solved together by robust least squares on the
  nose's pixel (taking the nose-to-ankle image direction alone would tilt up by the camera's
  pitch: it lies in the image plane);
* **the ground** is the plane with that normal through the ankles, ``ANKLE_ABOVE_SOLE_M`` below
  their median height.

Distances come from the population's stature (``STATURE_M``), so this world is metric only as far
as the partner is an average adult: the fit's two scale cues then measure S around 1 (its
``scale_cues`` in ``fit/summary.json``), and ``--partner-height`` / ``--wearer-height`` sharpen it.
Without such frames, up is the cameras' mean up-vector and the ground lies ``EYE_HEIGHT_M``
below the camera (a head-mounted camera at an adult's eye height).
"""

from __future__ import annotations

import numpy as np

from ..body import joint_sets
from ..fitting.plausibility import ANKLE_ABOVE_SOLE_M, CAMERA_HEIGHT_M
from .ground import camera_up

STATURE_M = 1.69  # the adult population's mean stature (the shape prior's, anny)
NOSE_ABOVE_ANKLE = 0.87  # of stature: nose at 0.93, ankle joint at 0.06 (Pheasant's tables)
EYE_HEIGHT_M = 1.58  # the population's eye height (fitting.scale_prior)
# frames with the nose and an ankle seen: at 3, two with hallucinated ankles decided a rendered
# turning wearer's ground (the camera 0.5 m up for a true 1.4); the shared real clips that give
# a ground give it from 5-20 frames (docs/decisions.md)
MIN_FRAMES = 5
MIN_DEPTH_M, MAX_DEPTH_M = 0.3, 100.0
# The nose's depth behind the ankle (what tells a tilt of up towards the camera's axis) changes
# the nose's pixel by little at a few metres, so up is held near the cameras' mean up-vector: a
# tilt of PITCH_PRIOR_DEG costs as much as PITCH_PRIOR_PX on every frame (the camera's pitch).
# On davis-lucia, unregularised, up tilted 26 deg forward and put the ground above the camera.
PITCH_PRIOR_DEG = 10.0
PITCH_PRIOR_PX = 5.0
MIN_CONF = 0.5


def partner_ground(xyc: np.ndarray, joint_set: str, K: np.ndarray, world_from_cam: np.ndarray,
                   posed: np.ndarray, up: np.ndarray | None = None) -> tuple[np.ndarray, str, int]:
    """The ground plane (n, d) in the world of ``world_from_cam`` (metres), how it was found
    (``partner`` or ``camera at eye height``), and the number of frames it rests on. ``up``,
    when known (the scene's vertical lines, ``scene.vertical``), is kept, and only the partner's
    depths are solved."""
    names = joint_sets.names(joint_sets.body_set(joint_set))
    nose = names.index("nose") if "nose" in names else None
    ankles = joint_sets.part_indices(joint_sets.body_set(joint_set), "ankle")
    Kinv = np.linalg.inv(K)
    ups, obs, depths = [], [], []
    if nose is not None and ankles:
        for t in np.flatnonzero(posed):
            kp = xyc[t]
            seen = [a for a in ankles if kp[a, 2] >= MIN_CONF]
            if kp[nose, 2] < MIN_CONF or not seen:
                continue
            ankle = kp[seen, :2].mean(0)
            h_px = np.linalg.norm(kp[nose, :2] - ankle)
            if h_px < 20:
                continue
            z = K[1, 1] * NOSE_ABOVE_ANKLE * STATURE_M / h_px
            R, c = world_from_cam[t, :3, :3], world_from_cam[t, :3, 3]
            a_w = R @ (z * Kinv @ np.r_[ankle, 1.0]) + c
            n_w = R @ (z * Kinv @ np.r_[kp[nose, :2], 1.0]) + c
            ups.append((n_w - a_w) / np.linalg.norm(n_w - a_w))
            obs.append((t, ankle, kp[nose, :2]))
            depths.append(z)
    if len(obs) < MIN_FRAMES:
        up = camera_up(world_from_cam[posed]) if up is None else up
        return _eye_height_ground(up, world_from_cam[posed]), "camera at eye height", 0
    given = up
    up0 = np.median(np.asarray(ups), axis=0) if up is None else up
    up, feet_w = _solve_up(obs, up0 / np.linalg.norm(up0), np.asarray(depths), K, world_from_cam,
                           fixed=up is not None)
    d = -float(np.median(feet_w @ up)) + ANKLE_ABOVE_SOLE_M
    height = float(np.median(world_from_cam[posed, :3, 3] @ up)) + d
    if CAMERA_HEIGHT_M[0] <= height <= CAMERA_HEIGHT_M[1]:
        return np.r_[up, d], "partner", len(obs)
    # a partner cut by the frame (hallucinated ankles) or far from an average adult: the ground
    # it gives puts the camera where no person holds one, and the up solved with it is no better
    # (a rendered wearer turning +-60 deg: up 71 deg from the cameras', the fit's S then 4.4)
    up = camera_up(world_from_cam[posed]) if given is None else given
    return (_eye_height_ground(up, world_from_cam[posed]),
            f"camera at eye height (the partner's feet put it {height:.2f} m up)", len(obs))


def _eye_height_ground(up: np.ndarray, world_from_cam: np.ndarray) -> np.ndarray:
    """The plane normal to ``up`` an adult's eye height below the cameras' median height."""
    return np.r_[up, -float(np.median(world_from_cam[:, :3, 3] @ up)) + EYE_HEIGHT_M]


def _solve_up(obs, up0: np.ndarray, depth0: np.ndarray, K: np.ndarray, world_from_cam: np.ndarray,
              fixed: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Up and the ankles' world points: each frame's ankle at depth d_t on its pixel's ray, the
    nose ``H`` along up from it, fitted to the nose pixels (robust, 5 px)."""
    from scipy.optimize import least_squares

    H = NOSE_ABOVE_ANKLE * STATURE_M
    Kinv = np.linalg.inv(K)
    ts = [o[0] for o in obs]
    R, c = world_from_cam[ts, :3, :3], world_from_cam[ts, :3, 3]
    rays = np.einsum("tij,tj->ti", R, np.c_[np.array([o[1] for o in obs]), np.ones(len(obs))] @ Kinv.T)
    nose_px = np.array([o[2] for o in obs])
    # up as a rotation of up0 by two small angles about axes perpendicular to it
    e1 = np.cross(up0, [1.0, 0, 0] if abs(up0[0]) < 0.9 else [0, 1.0, 0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(up0, e1)

    def up_of(a, b):
        u = up0 + a * e1 + b * e2
        return u / np.linalg.norm(u)

    def residual(x):
        u = up_of(x[0], x[1])
        ankles = c + x[2:, None] * rays
        p = np.einsum("tji,tj->ti", R, ankles + H * u - c) @ K.T  # R^T (N - c), projected
        return ((p[:, :2] / p[:, 2:3]) - nose_px).ravel()

    cam_up = camera_up(world_from_cam[ts])
    w_prior = PITCH_PRIOR_PX * np.sqrt(len(ts)) / np.radians(PITCH_PRIOR_DEG)

    def with_prior(x):
        tilt = np.arccos(np.clip(up_of(x[0], x[1]) @ cam_up, -1, 1))
        return np.r_[residual(x), w_prior * tilt]

    lo, hi = MIN_DEPTH_M, MAX_DEPTH_M  # the partner is in front of the camera
    d0 = np.clip(depth0, lo * 1.01, hi * 0.99)
    if fixed:
        sol = least_squares(lambda d: residual(np.r_[0.0, 0.0, d]), d0, loss="soft_l1", f_scale=5.0,
                            bounds=(np.full(len(d0), lo), np.full(len(d0), hi)))
        return up0, c + sol.x[:, None] * rays
    sol = least_squares(with_prior, np.r_[0.0, 0.0, d0], loss="soft_l1", f_scale=5.0,
                        bounds=(np.r_[-np.inf, -np.inf, np.full(len(d0), lo)], np.r_[np.inf, np.inf, np.full(len(d0), hi)]))
    return up_of(sol.x[0], sol.x[1]), c + sol.x[2:, None] * rays


def flat_ground_mesh(half_size: float = 25.0, cells: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """A square grid on z = 0 (the aligned ground), ``2 * half_size`` metres across."""
    g = np.linspace(-half_size, half_size, cells + 1)
    xx, yy = np.meshgrid(g, g)
    verts = np.c_[xx.ravel(), yy.ravel(), np.zeros(xx.size)]
    faces = []
    n = cells + 1
    for i in range(cells):
        for j in range(cells):
            a, b, c, d = i * n + j, i * n + j + 1, (i + 1) * n + j, (i + 1) * n + j + 1
            faces += [[a, b, d], [a, d, c]]
    return verts, np.asarray(faces)
