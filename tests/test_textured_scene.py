"""The ray-cast scene of the rendered benchmarks: each plane cast only inside its projection's
bounding box (fast) gives the image of every pixel cast at every plane (slow)."""

import numpy as np

from egomocap.look_at import look_at
from egomocap.synth.textured_scene import default_scene, image_box, render, walk_cameras


def test_windowed_ray_casting_is_the_full_cast():
    planes = default_scene(seed=4)
    K = np.array([[300.0, 0, 160], [0, 300.0, 90], [0, 0, 1]])
    cams = list(walk_cameras(3, seed=4)) + [look_at(np.array([0.0, 0, 1.6]), np.array([0.0, -4, 1.0])),  # at a wall
                                           look_at(np.array([0.0, 0, 0.3]), np.array([3.0, 0, 0.2]))]  # crates, low
    for w2c in cams:
        fast, fast_z = render(planes, w2c, K, (320, 180), return_depth=True)
        slow, slow_z = render(planes, w2c, K, (320, 180), return_depth=True, windows=False)
        assert (fast != slow).any(axis=-1).mean() < 1e-3  # rounding in the ray products may flip a texel
        seen = np.isfinite(slow_z)
        assert np.array_equal(np.isfinite(fast_z), seen)
        np.testing.assert_allclose(fast_z[seen], slow_z[seen], rtol=1e-9)


def test_a_plane_behind_the_camera_has_no_box_and_every_hit_is_inside_its_box():
    K = np.array([[300.0, 0, 160], [0, 300.0, 90], [0, 0, 1]])
    planes = default_scene(seed=0)
    far = look_at(np.array([30.0, 0, 1.6]), np.array([40.0, 0, 1.6]))  # the whole scene behind
    assert all(image_box(p, far, K, (320, 180)) is None for p in planes)
    w2c = look_at(np.array([0.0, 0, 1.6]), np.array([4.0, 1, 1.2]))  # the ground runs behind the camera
    for p in planes:
        _, z = render([p], w2c, K, (320, 180), return_depth=True, windows=False)
        hit = np.argwhere(np.isfinite(z))
        box = image_box(p, w2c, K, (320, 180))
        if box is None:
            assert len(hit) == 0
            continue
        x0, y0, x1, y1 = box
        assert len(hit) == 0 or (hit[:, 1].min() >= x0 and hit[:, 1].max() < x1
                                 and hit[:, 0].min() >= y0 and hit[:, 0].max() < y1)
    assert image_box(planes[0], w2c, K, (320, 180))[3] == 180  # the ground reaches the image's bottom
