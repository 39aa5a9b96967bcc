"""A small SMPL-X model file in SMPL-X's own npz format, generated for tests (the real files
cannot ship). Geometry: one ellipsoid per joint on a human-proportioned skeleton, so that the
contact rules find soles, back and palms; the numbers, not the looks, are what is tested."""

from pathlib import Path

import numpy as np

PARENTS = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 15, 15, 15,
           20, 25, 26, 20, 28, 29, 20, 31, 32, 20, 34, 35, 20, 37, 38,
           21, 40, 41, 21, 43, 44, 21, 46, 47, 21, 49, 50, 21, 52, 53]
NUM_VERTS = 10475  # SMPL-X's count: smplx's vertex ids for the OpenPose extras go up to 9929


def _rest_joints() -> np.ndarray:
    J = np.zeros((55, 3))
    body = {0: (0, 1.0, 0), 1: (0.09, 0.92, 0), 2: (-0.09, 0.92, 0), 3: (0, 1.1, 0), 4: (0.1, 0.52, 0),
            5: (-0.1, 0.52, 0), 6: (0, 1.23, 0), 7: (0.1, 0.1, -0.02), 8: (-0.1, 0.1, -0.02), 9: (0, 1.36, 0),
            10: (0.1, 0.03, 0.12), 11: (-0.1, 0.03, 0.12), 12: (0, 1.52, 0), 13: (0.07, 1.45, 0),
            14: (-0.07, 1.45, 0), 15: (0, 1.62, 0.02), 16: (0.18, 1.45, 0), 17: (-0.18, 1.45, 0),
            18: (0.45, 1.45, 0), 19: (-0.45, 1.45, 0), 20: (0.7, 1.45, 0), 21: (-0.7, 1.45, 0),
            22: (0, 1.58, 0.06), 23: (0.03, 1.66, 0.08), 24: (-0.03, 1.66, 0.08)}
    for j, p in body.items():
        J[j] = p
    for side, wrist, start in ((1, 20, 25), (-1, 21, 40)):
        for f in range(5):  # index, middle, pinky, ring, thumb
            z = [0.02, 0.0, -0.04, -0.02, 0.05][f]
            for k in range(3):
                J[start + 3 * f + k] = J[wrist] + [side * (0.05 + 0.03 * k), 0, z]
    return J


def _face_layout() -> np.ndarray:
    """[51, 2] a face's 51 landmarks (brows, nose, eyes, mouth: ``face_landmarks.FITTED`` order)
    in units of the head's radius, +x the face's left, +y up."""
    brows = [(-0.55 + 0.1 * k, 0.45) for k in range(5)] + [(0.15 + 0.1 * k, 0.45) for k in range(5)]
    nose = [(0.0, 0.3 - 0.1 * k) for k in range(4)] + [(-0.2 + 0.1 * k, -0.1) for k in range(5)]
    ring = lambda c, r, n: [(c[0] - r[0] * np.cos(2 * np.pi * k / n), c[1] + r[1] * np.sin(2 * np.pi * k / n))  # noqa: E731
                            for k in range(n)]
    eyes = ring((-0.3, 0.25), (0.1, 0.05), 6) + ring((0.3, 0.25), (0.1, 0.05), 6)
    mouth = ring((0.0, -0.4), (0.3, 0.12), 12) + ring((0.0, -0.4), (0.2, 0.05), 8)
    return np.array(brows + nose + eyes + mouth)


def _landmark_faces(verts: np.ndarray, faces: np.ndarray, head: int, jaw: int) -> np.ndarray:
    """The triangle of each face landmark: on the head's sphere in front (SMPL-X looks along +Z),
    the mouth's on the jaw's sphere (so the jaw moves them)."""
    out = []
    for k, (x, y) in enumerate(_face_layout()):
        j = jaw if k >= 31 else head
        tri = faces[320 * j:320 * (j + 1)]
        c = verts[tri].mean(1) - verts[162 * j:162 * (j + 1)].mean(0)
        d = np.array([x, y, 1.0]) / np.linalg.norm([x, y, 1.0])
        out.append(320 * j + int(np.argmax(c @ d / np.linalg.norm(c, axis=1))))
    return np.array(out, dtype=np.int64)


def write_test_smplx(path: Path, seed: int = 0) -> Path:
    import trimesh

    rng = np.random.default_rng(seed)
    J = _rest_joints()
    verts, faces, owner = [], [], []
    radii = np.full((55, 3), 0.03)
    radii[[0, 3, 6, 9]] = (0.15, 0.08, 0.1)
    radii[[1, 2, 4, 5]] = (0.07, 0.2, 0.07)
    radii[[7, 8, 10, 11]] = (0.05, 0.03, 0.1)
    radii[[16, 17, 18, 19]] = (0.12, 0.05, 0.05)
    radii[15] = (0.09, 0.11, 0.1)
    for j in range(55):
        s = trimesh.creation.icosphere(subdivisions=2)
        faces.append(s.faces + sum(len(v) for v in verts))
        verts.append(s.vertices * radii[j] + J[j])
        owner += [j] * len(s.vertices)
    while sum(len(v) for v in verts) < NUM_VERTS:  # pad with small spheres inside the pelvis
        s = trimesh.creation.icosphere(subdivisions=2)
        faces.append(s.faces + sum(len(v) for v in verts))
        verts.append(s.vertices * 0.02 + J[0])
        owner += [0] * len(s.vertices)
    v = np.concatenate(verts)[:NUM_VERTS]
    f = np.concatenate(faces)
    f = f[(f < NUM_VERTS).all(1)]
    owner = np.array(owner[:NUM_VERTS])
    W = np.zeros((NUM_VERTS, 55))
    W[np.arange(NUM_VERTS), owner] = 1.0
    Jreg = np.zeros((55, NUM_VERTS))
    for j in range(55):
        ids = np.nonzero(owner == j)[0][:162]
        Jreg[j, ids] = 1.0 / len(ids)
    shapedirs = rng.normal(0, 0.002, (NUM_VERTS, 3, 20))
    # the 10 expression components (SMPL-X's layout for a 20-component file: 10 betas, then 10
    # expressions) move the head's and the jaw's vertices by ~5 mm per unit, and nothing else
    face_verts = np.isin(owner, [15, 22])
    shapedirs[:, :, 10:] = 0.0
    shapedirs[face_verts, :, 10:] = rng.normal(0, 0.005, (int(face_verts.sum()), 3, 10))
    np.savez(path, v_template=v, f=f.astype(np.int64), weights=W, J_regressor=Jreg,
             kintree_table=np.stack([np.array(PARENTS), np.arange(55)]).astype(np.int64),
             shapedirs=shapedirs, posedirs=np.zeros((NUM_VERTS, 3, 486)),
             hands_componentsl=np.eye(45), hands_componentsr=np.eye(45), hands_meanl=np.zeros(45),
             hands_meanr=np.zeros(45), lmk_faces_idx=_landmark_faces(v, f, head=15, jaw=22),
             lmk_bary_coords=np.full((51, 3), 1 / 3))
    return path
