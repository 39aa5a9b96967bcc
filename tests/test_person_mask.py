"""The dense step's person masks (scene/person_mask.py, scene/stage.py: dense_masks): the partner
by their silhouette, everyone else by their box."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from conftest import shared
from egomocap.scene.person_mask import Segmenter, skeleton_mask, trunk_length
from egomocap.scene.stage import dense_masks, grown
from egomocap.types import Keypoints2D
from egomocap.workspace import Workspace

W, H = 640, 480


def standing(x: float = 320.0) -> np.ndarray:
    """MediaPipe's 33 body points of a person standing 300 px tall, facing the camera, at x."""
    kp = np.zeros((33, 3))
    pts = {0: (0, 95), 2: (-8, 100), 5: (8, 100), 7: (-16, 98), 8: (16, 98), 11: (-40, 145), 12: (40, 145),
           13: (-50, 205), 14: (50, 205), 15: (-55, 260), 16: (55, 260), 23: (-25, 265), 24: (25, 265),
           25: (-28, 330), 26: (28, 330), 27: (-30, 390), 28: (30, 390), 29: (-32, 398), 30: (32, 398),
           31: (-30, 400), 32: (30, 400)}
    for k, (dx, y) in pts.items():
        kp[k] = (x + dx, y, 0.9)
    return kp


def test_the_skeleton_covers_every_body_point_and_much_less_than_the_box():
    kp = standing()
    m = skeleton_mask(kp, (W, H))
    seen = kp[:, 2] > 0
    assert (m[kp[seen, 1].astype(int), kp[seen, 0].astype(int)] == 255).all()
    x0, y0, x1, y1 = grown(kp[seen, :2].min(0), kp[seen, :2].max(0), (W, H))  # the box the features mask
    assert (m > 0).sum() < 0.85 * (x1 - x0) * (y1 - y0)  # arms at the sides: 0.78 of it
    assert x0 < 245 and m[380, 245] == 0 and x1 > 395 and m[380, 395] == 0  # beside the shins, inside the box
    assert m[200, 320] == 255 and m[390, 290] == 255  # the chest, an ankle
    no_hips = kp.copy()
    no_hips[23:25, 2] = 0
    assert skeleton_mask(no_hips, (W, H)) is None and trunk_length(no_hips) is None


class FakeFrames:
    image_size = (W, H)

    def __len__(self) -> int:
        return 2


def test_dense_masks_mask_the_partner_by_silhouette_and_the_others_by_their_boxes(tmp_path):
    ws = Workspace(tmp_path / "run")
    xyc = np.zeros((2, 75, 3))
    xyc[0, :33] = standing(200)  # frame 1: the partner not found
    Keypoints2D(xyc=xyc, joint_set="mediapipe33+hands", frame_indices=np.arange(2), image_size=(W, H)
                ).save(ws.keypoints_npz)
    partner_track = [150.0, 90, 250, 405]  # the partner's own track box, and a bystander's
    bystander = [450.0, 100, 550, 400]
    ws.tracks_json.write_text(json.dumps({"people_boxes": [[partner_track, bystander], [partner_track, bystander]]}))
    images = [np.zeros((H, W, 3), np.uint8)] * 2
    masks = dense_masks(ws, FakeFrames(), images, lambda im: np.zeros(im.shape[:2], bool))
    m0, m1 = masks[0], masks[1]
    assert m0[300, 500] == 0 and m1[300, 500] == 0  # the bystander's box, both frames
    assert m0[145, 160] == 0 and m0[145, 200] == 0  # the partner's shoulder and chest
    assert m0[380, 125] == 255  # beside the partner's shin: scene, though inside their grown box
    assert m1[380, 160] == 0  # frame 1 has no keypoints: the partner's track box is masked whole
    assert m0[50, 600] == 255 and m1[50, 600] == 255  # nobody there


@pytest.mark.slow
def test_selfie_segmentation_finds_the_walker_of_the_shared_clip():
    cap = cv2.VideoCapture(str(shared("video/pexels-walking-dynamic-5738706.mp4")))
    ok, frame = cap.read()
    cap.release()
    assert ok
    frame = cv2.resize(frame, (960, int(round(960 * frame.shape[0] / frame.shape[1]))))
    with Segmenter() as seg:
        person = seg(frame)
    assert person.shape == frame.shape[:2] and 0.01 < person.mean() < 0.5


def test_keypoints_of_another_skeleton_mask_the_partners_box(tmp_path):
    """OpenPose's BODY_25 numbers its points otherwise: no silhouette is drawn from them."""
    ws = Workspace(tmp_path / "run")
    xyc = np.zeros((2, 25, 3))
    xyc[:, :25] = standing(200)[:25]
    Keypoints2D(xyc=xyc, joint_set="body25", frame_indices=np.arange(2), image_size=(W, H)).save(ws.keypoints_npz)
    ws.tracks_json.write_text(json.dumps({"people_boxes": [[], []]}))
    masks = dense_masks(ws, FakeFrames(), [np.zeros((H, W, 3), np.uint8)] * 2, lambda im: np.zeros(im.shape[:2], bool))
    assert masks[0][300, 140] == 0 and masks[0][50, 600] == 255  # inside the partner's grown box; away from it


def test_masks_are_undistorted_as_their_frames_are():
    """The masks are drawn in the recorded frame (where the keypoints are), the depth maps in the
    undistorted one: a barrel lens moves a person's edge by pixels at the image's side."""
    from egomocap.scene.dense import undistorted, undistorted_masks

    K = np.array([[500.0, 0, W / 2], [0, 500.0, H / 2], [0, 0, 1]])
    dist = np.array([-0.25, 0.05])
    m = np.full((H, W), 255, np.uint8)
    m[100:400, 40:120] = 0  # a person near the left edge
    frame = np.repeat(m[:, :, None], 3, axis=2)
    um = undistorted_masks([m], K, dist)[0]
    ui = undistorted([frame], K, dist)[0][:, :, 0]
    assert set(np.unique(um)) <= {0, 255}
    assert (um != m).mean() > 0.01  # the edge moved
    assert ((um > 127) != (ui > 127)).mean() < 0.005  # as the frame's did
    assert undistorted_masks([m], K, np.zeros(2))[0] is m  # no lens: the masks as they are
