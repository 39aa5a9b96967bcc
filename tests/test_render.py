"""Rendering: the projection convention, and a rendered body lands on its projected keypoints."""

import cv2
import numpy as np
import pytest

from egomocap.viz.render import Mesh, Renderer, composite


@pytest.fixture(scope="module")
def renderer():
    try:
        r = Renderer(320, 240)
    except Exception as e:  # no EGL on this machine: say so rather than pass silently
        pytest.fail(f"headless EGL rendering unavailable: {e}")
    yield r
    r.release()


K = np.array([[250.0, 0, 160], [0, 250.0, 120], [0, 0, 1]])


def _project(v):
    p = v @ K.T
    return p[:, :2] / p[:, 2:]


def test_a_square_covers_exactly_its_projected_pixels(renderer):
    # a square at depth 4 whose corners project to pixel corners (100, 60) and (220, 180)
    z = 4.0
    corners_px = np.array([[100, 60], [220, 60], [220, 180], [100, 180.0]])
    v = np.c_[(corners_px - K[:2, 2]) / 250.0 * z, np.full(4, z)]
    rgba = renderer.draw([Mesh(v, np.array([[0, 1, 2], [0, 2, 3]]), (1, 1, 1, 1))], K)
    mask = rgba[..., 3] > 127
    ys, xs = np.nonzero(mask)
    # pixel (x, y) covers [x, x+1): the square covers columns 100..219 and rows 60..179 exactly
    assert (xs.min(), xs.max(), ys.min(), ys.max()) == (100, 219, 60, 179)
    assert mask.sum() == 120 * 120


def test_rendered_body_mask_centroid_sits_on_its_projection(renderer):
    from egomocap.body.anny_body import AnnyBody
    import torch

    body = AnnyBody(torch.float32)
    p = body.zero_params(1)
    p.global_orient[0] = torch.tensor([np.pi / 2, 0, 0])  # anny +Z up -> camera -y (up), facing us
    p.transl[0] = torch.tensor([0.2, 0.1, 3.0])
    out = body(p, "coco17", full_mesh=True)
    v = out.vertices[0].detach().numpy()
    f = body.faces.numpy()
    mask = renderer.draw([Mesh(v, f)], K)[..., 3] > 127
    # the same triangles filled independently with OpenCV (centres at integer coordinates)
    ref = np.zeros((240, 320), np.uint8)
    tri = np.round((_project(v)[f] - 0.5) * 16).astype(np.int32)
    cv2.fillPoly(ref, list(tri), 1, lineType=cv2.LINE_8, shift=4)
    ys, xs = np.nonzero(mask)
    ry, rx = np.nonzero(ref)
    # within 1.5 px: OpenCV's both-sided edge pixels shift its centroid by up to ~1 px on this
    # 140 px body (a half-pixel convention error would also show in the exact square test above)
    assert abs(xs.mean() - rx.mean()) < 1.5 and abs(ys.mean() - ry.mean()) < 1.5
    assert abs(mask.sum() / ref.sum() - 1) < 0.1  # OpenCV fills edge pixels on both sides
    # and the keypoints fall inside the rendered silhouette
    kp = _project(out.keypoints[0].detach().numpy())
    inside = mask[kp[:, 1].astype(int), kp[:, 0].astype(int)]
    assert inside.mean() > 0.8


def test_composite_keeps_the_frame_where_nothing_was_drawn():
    frame = np.full((4, 4, 3), 50, np.uint8)
    rgba = np.zeros((4, 4, 4), np.uint8)
    rgba[0, 0] = (255, 0, 0, 255)
    out = composite(frame, rgba, opacity=1.0)
    assert (out[1:, :] == 50).all() and tuple(out[0, 0]) == (0, 0, 255)  # red in BGR
