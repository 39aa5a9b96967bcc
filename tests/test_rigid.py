"""The one implementation of Kabsch / Umeyama (through roma) against known transforms."""

import numpy as np
from scipy.spatial.transform import Rotation

from egomocap.rigid import kabsch, nearest_rotation, similarity


def test_similarity_recovers_a_known_scale_rotation_and_translation():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(20, 3))
    R = Rotation.from_rotvec([0.3, -1.1, 0.4]).as_matrix()
    y = 2.5 * x @ R.T + [1.0, -2.0, 0.5]
    s, R_, t = similarity(x, y)
    assert abs(s - 2.5) < 1e-9 and np.allclose(R_, R, atol=1e-9) and np.allclose(t, [1.0, -2.0, 0.5], atol=1e-9)
    s1, R1, _ = similarity(x, y, scale=False)
    assert s1 == 1.0 and np.allclose(R1, R, atol=1e-9)


def test_kabsch_gives_a_proper_rotation_even_for_mirrored_points():
    rng = np.random.default_rng(1)
    a = rng.normal(size=(10, 3))
    R = Rotation.from_rotvec([0.0, 0.5, 0.2]).as_matrix()
    assert np.allclose(kabsch(a, a @ R.T), R, atol=1e-9)
    mirrored = a * [1, 1, -1]  # no rotation maps a onto it: the best proper one, det +1
    assert abs(np.linalg.det(kabsch(a, mirrored)) - 1) < 1e-9
    noisy = R + rng.normal(scale=0.01, size=(4, 3, 3))
    Rs = nearest_rotation(noisy)
    assert Rs.shape == (4, 3, 3) and np.allclose(Rs @ Rs.transpose(0, 2, 1), np.eye(3), atol=1e-9)


def test_transform_and_inverse_against_4x4_products():
    from egomocap.rigid import inverse, transform

    rng = np.random.default_rng(2)
    T = np.tile(np.eye(4), (3, 1, 1))
    T[:, :3, :3] = Rotation.from_rotvec(rng.normal(size=(3, 3))).as_matrix()
    T[:, :3, 3] = rng.normal(size=(3, 3))
    X = rng.normal(size=(3, 5, 3))
    ref = np.einsum("fij,fnj->fni", T, np.concatenate([X, np.ones((3, 5, 1))], -1))[..., :3]
    np.testing.assert_allclose(transform(T, X), ref, atol=1e-12)
    np.testing.assert_allclose(transform(T[1], X[1]), ref[1], atol=1e-12)
    np.testing.assert_allclose(inverse(T) @ T, np.tile(np.eye(4), (3, 1, 1)), atol=1e-12)
    np.testing.assert_allclose(transform(inverse(T), transform(T, X)), X, atol=1e-12)
