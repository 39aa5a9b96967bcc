"""The partner's head direction from the face landmarks (keypoints/head_pose.py)."""

import numpy as np
import pytest
import roma
import torch

from egomocap.keypoints.head_pose import FACE_LANDMARKS, FACE_MODEL_MM, FORWARD, head_directions

K = np.array([[500.0, 0, 320], [0, 500.0, 180], [0, 0, 1]])
# a face looking straight at the camera: the model's +Y up is the camera's -Y, its +Z out of the
# face is the camera's -Z
FACING = np.diag([1.0, -1.0, -1.0])


def face_of(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The 468 landmarks [468, 3] of a face at camera-from-head R, t (mm): the six used, projected."""
    p = FACE_MODEL_MM @ R.T + t
    uv = p[:, :2] / p[:, 2:] * K[0, 0] + K[:2, 2]
    face = np.zeros((468, 3))
    face[list(FACE_LANDMARKS), :2] = uv
    face[list(FACE_LANDMARKS), 2] = 0.9
    return face


def rot(axis, deg) -> np.ndarray:
    return roma.rotvec_to_rotmat(torch.tensor(np.radians(deg) * np.asarray(axis, float))).numpy()


def test_a_face_turned_by_a_known_angle_reads_that_angle():
    frames, truth, Rs = [], [], []
    for yaw, pitch, pos in ((0, 0, (0, 0, 2000)), (40, 0, (0, 0, 2000)), (-25, 15, (300, -100, 1500)),
                            (70, -10, (-400, 50, 3000))):
        R = FACING @ rot([0, 1, 0], yaw) @ rot([1, 0, 0], pitch)
        t = np.array(pos, float)
        frames.append(face_of(R, t))
        f = R @ FORWARD
        truth.append(np.degrees(np.arccos(f @ (-t / np.linalg.norm(t)))))
        Rs.append(R)
    w2c = np.tile(np.eye(4), (4, 1, 1))
    w2c[:, :3, :3] = rot([0, 0, 1], 30)
    out = head_directions(np.stack(frames), K, w2c)
    np.testing.assert_allclose(out["looks_at_wearer_deg"], truth, atol=0.5)
    assert out["looks_at_wearer_deg"][0] < 0.5 and abs(out["looks_at_wearer_deg"][1] - 40) < 0.5
    for k, R in enumerate(Rs):
        np.testing.assert_allclose(out["head_forward_cam"][k], R @ FORWARD, atol=1e-2)
        np.testing.assert_allclose(out["head_forward_world"][k], w2c[k, :3, :3] @ R @ FORWARD, atol=1e-2)


def test_no_face_or_a_face_that_does_not_fit_gives_nan():
    good = face_of(FACING, np.array([0.0, 0, 2000]))
    missing = good.copy()
    missing[FACE_LANDMARKS[1]] = 0.0  # the chin not found
    scrambled = good.copy()
    scrambled[list(FACE_LANDMARKS), :2] = scrambled[list(FACE_LANDMARKS[::-1]), :2]  # no head looks like this
    out = head_directions(np.stack([good, missing, scrambled]), K)
    assert np.isfinite(out["looks_at_wearer_deg"][0])
    assert np.isnan(out["looks_at_wearer_deg"][1:]).all() and np.isnan(out["head_forward_cam"][1:]).all()
    none = head_directions(None, K, frames=5)
    assert none["looks_at_wearer_deg"].shape == (5,) and np.isnan(none["looks_at_wearer_deg"]).all()


@pytest.mark.slow
def test_the_egobody_partner_faces_the_wearer(tmp_path):
    """The shared real egocentric clip: a woman talking to the headset's wearer (measured: a head
    direction in 25 of 34 kept frames, 13-29 deg from the wearer, median 19)."""
    from conftest import shared
    from egomocap.config import RunConfig
    from egomocap.stages import Inputs, run_stages
    from egomocap.types import Keypoints2D
    from egomocap.workspace import Workspace

    clip = shared("video/egobody-S21_S30_02.mp4")
    ws = Workspace(tmp_path / "run")
    run_stages(ws, RunConfig(), Inputs(video=clip), until="detect")
    kps = Keypoints2D.load(ws.keypoints_npz)
    W, H = kps.image_size
    guess = np.array([[0.9 * W, 0, W / 2], [0, 0.9 * W, H / 2], [0, 0, 1.0]])  # a 58 deg field of view
    a = head_directions(kps.face, guess)["looks_at_wearer_deg"]
    print(f"head direction in {np.isfinite(a).sum()} of {len(a)} frames; deg from the wearer "
          f"{np.nanpercentile(a, [10, 50, 90]).round(1)}")
    assert np.isfinite(a).mean() > 0.6
    assert np.nanmedian(a) < 30 and np.nanpercentile(a, 90) < 45
