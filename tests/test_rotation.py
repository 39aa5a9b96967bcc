"""Cameras of a head that turns without travelling: rotations and focal length from homographies,
the turning-versus-walking test, and gravity and the ground from the partner."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from egomocap.body import joint_sets
from egomocap.scene.partner_ground import partner_ground
from egomocap.scene.rotation import PIVOT_IN_CAMERA, ROTATION_DOMINANT, rotation_dominance, rotation_track
from egomocap.synth.textured_scene import default_scene, render, walk_cameras

K = np.array([[300.0, 0, 240], [0, 300.0, 135], [0, 0, 1]])
LEVEL = np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0.0]])  # an OpenCV camera looking along +y, image up +z


def turning_head(T=16, eye=1.6):
    """A standing wearer who turns the head 40 deg and nods, about the neck's pivot."""
    out = []
    for t in range(T):
        R = Rotation.from_euler("zx", [40 * np.sin(t / T * np.pi), 8 * np.sin(t / 5)], degrees=True).as_matrix() @ LEVEL
        M = np.eye(4)
        M[:3, :3] = R
        M[:3, 3] = np.array([0, 0, eye]) - R @ PIVOT_IN_CAMERA
        out.append(M)
    return np.stack(out)


@pytest.fixture(scope="module")
def turning_frames():
    truth = turning_head()
    scene = default_scene(0)
    return truth, [render(scene, M, K, (480, 270)) for M in truth]


@pytest.mark.slow
def test_rotations_and_focal_length_of_a_turning_head(turning_frames):
    truth, images = turning_frames
    r = rotation_track(images, [None] * len(images))
    assert r.posed.all() and not r.static and 35 < r.max_angle_deg < 45
    assert abs(r.focal / 300.0 - 1) < 0.03 and r.focal_source == "homographies"
    rel = np.einsum("ij,tjk->tik", truth[0, :3, :3].T, truth[:, :3, :3])
    err = [np.degrees(Rotation.from_matrix(a @ b.T).magnitude()) for a, b in zip(r.world_from_cam[:, :3, :3], rel)]
    assert np.median(err) < 1.0 and max(err) < 2.0
    # the eyes swing about the neck: the centres move like the truth's, relative to the first frame
    c_true = np.einsum("ij,tj->ti", truth[0, :3, :3].T, truth[:, :3, 3] - truth[0, :3, 3])
    c_est = r.world_from_cam[:, :3, 3] - r.world_from_cam[0, :3, 3]
    assert np.abs(c_est - c_true).max() < 0.01 and np.linalg.norm(c_true, axis=1).max() > 0.05
    # given intrinsics are kept
    assert rotation_track(images, [None] * len(images), K).focal == 300.0


@pytest.mark.slow
def test_left_out_frames_are_bridged_by_homographies_to_posed_neighbours(turning_frames):
    """Frames 0-3 and 9 left out (a chain of matches broken, an SfM gap): each is posed from a
    posed neighbour's rotation and the homography between them, within half a degree."""
    from egomocap.scene.bridge import bridge

    truth, images = turning_frames
    T = len(truth)
    posed = np.ones(T, bool)
    posed[[0, 1, 2, 3, 9]] = False
    start = truth.copy()
    start[~posed] = np.eye(4)  # whatever was there is not used
    out, bridged = bridge(images, [None] * T, K, start, posed)
    assert bridged.tolist() == (~posed).tolist()
    err = [np.degrees(Rotation.from_matrix(a[:3, :3] @ b[:3, :3].T).magnitude()) for a, b in zip(out, truth)]
    assert max(err) < 0.5
    assert np.linalg.norm(out[9, :3, 3] - truth[9, :3, 3]) < 0.02  # between its neighbours' centres
    np.testing.assert_array_equal(out[posed], truth[posed])  # posed frames untouched
    # a frame that overlaps nothing stays left out
    blank = [img.copy() for img in images]
    blank[0][:] = 0
    _, bridged = bridge(blank, [None] * T, K, start, posed)
    assert not bridged[0] and bridged[[1, 2, 3, 9]].all()


@pytest.mark.slow
def test_a_camera_that_does_not_move_is_static(turning_frames):
    _, images = turning_frames
    r = rotation_track([images[0]] * 5, [None] * 5)
    assert r.static and r.max_angle_deg < 1.0


@pytest.mark.slow
def test_turning_is_told_from_walking(turning_frames):
    _, images = turning_frames
    turning, n = rotation_dominance(images, [None] * len(images))
    assert n >= 8 and turning >= ROTATION_DOMINANT
    scene = default_scene(0)
    walk = [render(scene, M, K, (480, 270)) for M in walk_cameras(16, step=0.3)]
    walking, n = rotation_dominance(walk, [None] * len(walk))
    assert n >= 8 and walking < ROTATION_DOMINANT


def test_gravity_and_ground_from_the_partner():
    """A 1.69 m partner standing 3 m in front of a camera 1.6 m up, seen through rotations that
    do not know where up is: up and the ground come back from the partner's image height."""
    T = 12
    names = joint_sets.names("mediapipe33")
    cams = turning_head(T)
    tilt = Rotation.from_euler("x", 25, degrees=True).as_matrix()  # the rotation track's unknown frame
    world = np.einsum("ij,tjk->tik", np.block([[tilt, np.zeros((3, 1))], [np.zeros((1, 3)), np.ones((1, 1))]]), cams)
    xyc = np.zeros((T, 33, 3))
    for t in range(T):
        # the partner, in front of this frame's camera, at 3 m, feet on z = 0
        fwd = cams[t, :3, 2] * [1, 1, 0]
        base = cams[t, :3, 3] * [1, 1, 0] + 3.0 * fwd / np.linalg.norm(fwd)
        for name, z in (("nose", 0.93 * 1.69), ("left_ankle", 0.06 * 1.69), ("right_ankle", 0.06 * 1.69)):
            p_cam = np.linalg.inv(cams[t])[:3] @ np.r_[base + [0, 0, z], 1.0]
            uv = K @ p_cam
            xyc[t, names.index(name)] = [uv[0] / uv[2], uv[1] / uv[2], 0.9]
    plane, how, n = partner_ground(xyc, "mediapipe33", K, world, np.ones(T, bool))
    assert how == "partner" and n == T
    up_true = tilt @ [0, 0, 1.0]
    assert np.degrees(np.arccos(min(1.0, plane[:3] @ up_true))) < 2
    height = np.median(world[:, :3, 3] @ plane[:3] + plane[3])  # the cameras above that ground
    assert abs(height - np.median(cams[:, 2, 3])) < 0.08  # the eyes ride 7 cm above the pivot at 1.6 m
    # nobody seen: the cameras' up, and the ground an eye height below them
    plane, how, n = partner_ground(np.zeros((T, 33, 3)), "mediapipe33", K, cams, np.ones(T, bool))
    assert how == "camera at eye height" and n == 0
    assert abs(np.median(cams[:, :3, 3] @ plane[:3] + plane[3]) - 1.58) < 0.05


def test_a_partner_ground_no_person_could_stand_on_falls_back_to_the_cameras_up():
    """A partner whose feet are cut by the frame, their ankles reported on the bottom border
    (MediaPipe does this): the ground they give puts the camera where no person holds one, so the
    ground is an eye height under the cameras, normal to the cameras' up, not to the up solved
    with those ankles."""
    from egomocap.scene.ground import camera_up

    T = 12
    names = joint_sets.names("mediapipe33")
    cams = turning_head(T)
    tilt = Rotation.from_euler("x", 25, degrees=True).as_matrix()
    world = np.einsum("ij,tjk->tik", np.block([[tilt, np.zeros((3, 1))], [np.zeros((1, 3)), np.ones((1, 1))]]), cams)
    xyc = np.zeros((T, 33, 3))
    for t in range(T):
        fwd = cams[t, :3, 2] * [1, 1, 0]
        base = cams[t, :3, 3] * [1, 1, 0] + 1.2 * fwd / np.linalg.norm(fwd)  # close: cut at the knees
        p_cam = np.linalg.inv(cams[t])[:3] @ np.r_[base + [0, 0, 0.93 * 1.69], 1.0]
        uv = K @ p_cam
        xyc[t, names.index("nose")] = [uv[0] / uv[2], uv[1] / uv[2], 0.9]
        for a in ("left_ankle", "right_ankle"):  # hallucinated on the bottom border
            xyc[t, names.index(a)] = [uv[0] / uv[2], 2 * K[1, 2] - 1, 0.9]
    plane, how, n = partner_ground(xyc, "mediapipe33", K, world, np.ones(T, bool))
    assert how.startswith("camera at eye height (the partner's feet put it") and n == T
    assert np.degrees(np.arccos(min(1.0, plane[:3] @ camera_up(world)))) < 0.5
    assert abs(np.median(world[:, :3, 3] @ plane[:3] + plane[3]) - 1.58) < 0.05


def test_gravity_from_vertical_lines_fixes_a_pitch_the_partner_cannot():
    """Poles seen by a camera pitched 12 deg down that turns: up comes back within a degree."""
    import cv2

    from egomocap.scene.vertical import vertical_direction

    T = 8
    poles = [np.array([x, y]) for x, y in ((-2.0, 4), (-1, 6), (0.5, 5), (2, 7), (3, 4.5), (-3, 8), (1.5, 9))]
    images, cams = [], []
    for t in range(T):
        R = Rotation.from_euler("zx", [10 * t - 35, -12], degrees=True).as_matrix() @ LEVEL
        M = np.eye(4)
        M[:3, :3], M[:3, 3] = R, [0, 0, 1.6]
        img = np.zeros((270, 480, 3), np.uint8)
        for p in poles:
            ends = [np.linalg.inv(M)[:3] @ np.r_[p, z, 1.0] for z in (0.0, 3.0)]
            if min(e[2] for e in ends) <= 0.1:
                continue
            uv = [K @ e for e in ends]
            cv2.line(img, tuple(int(v) for v in uv[0][:2] / uv[0][2]), tuple(int(v) for v in uv[1][:2] / uv[1][2]),
                     (255, 255, 255), 3)
        images.append(img)
        cams.append(M)
    cams = np.stack(cams)
    tilt = Rotation.from_euler("y", 20, degrees=True).as_matrix()  # the rotation track's own frame
    world = np.einsum("ij,tjk->tik", np.block([[tilt, np.zeros((3, 1))], [np.zeros((1, 3)), np.ones((1, 1))]]), cams)
    from egomocap.scene.ground import camera_up

    up, n, frames = vertical_direction(images, [None] * T, K, world, camera_up(world))
    assert up is not None and frames >= 3 and n >= 20
    assert np.degrees(np.arccos(min(1.0, up @ (tilt @ [0, 0, 1.0])))) < 1.0
    # the cameras' mean up-vector is 12 deg off: the prior the partner alone would lean on
    assert np.degrees(np.arccos(camera_up(world) @ (tilt @ [0, 0, 1.0]))) > 10


def test_camera_tilt_says_how_far_from_upright_the_cameras_are():
    from egomocap.scene.stage import MAX_CAMERA_TILT_DEG, camera_tilt_deg

    upright = np.tile(np.eye(4), (3, 1, 1))
    upright[:, :3, :3] = [[1, 0, 0], [0, 0, 1], [0, -1, 0]]  # looking along +y, image up (-y) = +z
    assert camera_tilt_deg(upright) < 1e-6
    upside_down = upright.copy()
    upside_down[:, :3, 1] *= -1
    upside_down[:, :3, 2] *= -1
    assert camera_tilt_deg(upside_down) > 179 and camera_tilt_deg(upside_down) > MAX_CAMERA_TILT_DEG


def _turning_pairs(k1: float, K: np.ndarray, seed: int = 0, turn_deg: float = 6.0, noise_px: float = 0.3):
    """Matches of far points between views of a camera turning about its centre, through a lens
    with ``k1`` (SIMPLE_RADIAL), each pair ``turn_deg`` apart about a tilted axis."""
    from egomocap.projection import distort_pixels

    rng = np.random.default_rng(seed)
    pairs = []
    for p in range(8):
        axis = np.array([0.2, 1.0, 0.1 * p])
        R = Rotation.from_rotvec(np.radians(turn_deg) * axis / np.linalg.norm(axis)).as_matrix()
        uv = rng.uniform([10, 10], [630, 350], (300, 2))
        rays = np.c_[(uv - K[:2, 2]) / K[0, 0], np.ones(300)]
        seen = rays @ R.T
        uv2 = seen[:, :2] / seen[:, 2:] * K[0, 0] + K[:2, 2]
        ok = (uv2 > 0).all(1) & (uv2 < [640, 360]).all(1)
        a = distort_pixels(uv[ok], K, [k1]) + rng.normal(0, noise_px, (ok.sum(), 2))
        b = distort_pixels(uv2[ok], K, [k1]) + rng.normal(0, noise_px, (ok.sum(), 2))
        pairs.append((a, b))
    return pairs


def test_a_turning_cameras_lens_is_measured_from_its_homographies_and_none_is_invented():
    """Through a barrel lens the homographies fit best once the points are undistorted with it;
    through a pinhole no k1 is taken."""
    from egomocap.scene.rotation_lens import k1_from_pairs, transfer_error

    K = np.array([[420.0, 0, 320], [0, 420.0, 180], [0, 0, 1]])
    pairs = _turning_pairs(-0.15, K)
    assert transfer_error(pairs, K, -0.15) < 0.7 * transfer_error(pairs, K, 0.0)  # 0.6 px: the noise alone
    k1, info = k1_from_pairs(pairs, K)
    assert abs(k1 + 0.15) < 0.01 and info["gain"] > 0.3
    k1, info = k1_from_pairs(_turning_pairs(0.0, K, seed=1), K)
    assert k1 == 0.0 and info["gain"] < 0.05
    assert k1_from_pairs(pairs[:2], K)[0] == 0.0  # too few pairs to say


@pytest.mark.slow
def test_the_turning_head_through_a_barrel_lens_is_undistorted_before_its_rotations():
    """The turning head rendered through ``k1 = -0.15``: the lens is measured from the frames
    (within the estimator's pull towards 0), and the rotations and focal length from the
    undistorted frames are as good as a pinhole's."""
    import cv2

    from egomocap.scene.rotation_lens import radial_k1, undistort_frames
    from egomocap.synth.camera_effects import canvas_margin, distortion_maps

    truth, k1 = turning_head(), -0.15
    margin = canvas_margin(K, (480, 270), k1)
    Kc = K.copy()
    Kc[:2, 2] += margin
    maps = distortion_maps(K, (480, 270), k1, margin)
    scene = default_scene(0)
    size = (480 + 2 * margin[0], 270 + 2 * margin[1])
    images = [cv2.remap(render(scene, M, Kc, size), *maps, cv2.INTER_LINEAR) for M in truth]
    K0 = np.array([[0.8 * 480, 0, 240], [0, 0.8 * 480, 135], [0, 0, 1]])
    est, info = radial_k1(images, [None] * len(images), K0)
    k_true_at_guess = k1 * (K0[0, 0] / K[0, 0]) ** 2
    assert info["gain"] > 0.1 and 1.4 * k_true_at_guess < est < 0.6 * k_true_at_guess
    flat, masks = undistort_frames(images, [None] * len(images), K0, est)
    r = rotation_track(flat, masks)
    assert r.posed.all() and abs(r.focal / 300.0 - 1) < 0.05
    rel = np.einsum("ij,tjk->tik", truth[0, :3, :3].T, truth[:, :3, :3])
    err = [np.degrees(Rotation.from_matrix(a @ b.T).magnitude()) for a, b in zip(r.world_from_cam[:, :3, :3], rel)]
    assert np.median(err) < 1.0
    # without the lens taken out, the same frames give a longer focal length
    assert rotation_track(images, [None] * len(images)).focal > r.focal


def test_a_turn_the_homography_chain_missed_is_read_from_the_adjusted_rotations(monkeypatch):
    """Where the chain puts every frame at the first one's rotation but the rotations adjusted at
    the guess turn 45 deg, the focal length is the homographies' (adjusted); where the adjusted
    rotations hardly turn either, it stays the guess, held."""
    from types import SimpleNamespace

    from egomocap.scene import rotation

    def cams(angles, focal):
        return [SimpleNamespace(R=Rotation.from_euler("y", a, degrees=True).as_matrix(), focal=focal) for a in angles]

    calls = []

    def adjust(features, pairs, cameras, focal, refine_focal, K):
        calls.append(refine_focal)
        return cams(ADJUSTED, 451.0 if refine_focal else focal)

    monkeypatch.setattr(rotation, "_adjust", adjust)
    still_chain = cams([0.0, 0.2, 0.4], 514.0)
    ADJUSTED = [0.0, 20.0, 45.0]
    out, f, source = rotation._focal_and_rotations(None, None, still_chain, 514.0, (640, 360))
    assert (f, source, calls) == (451.0, "homographies", [False, True])
    ADJUSTED = [0.0, 2.0, 4.0]
    calls.clear()
    out, f, source = rotation._focal_and_rotations(None, None, still_chain, 514.0, (640, 360))
    assert f == rotation.FOCAL_GUESS * 640 and source.startswith("guess (turns of 4 deg") and calls == [False]
    calls.clear()  # an implausible field of view from the homographies: the guess, one adjustment
    out, f, source = rotation._focal_and_rotations(None, None, cams([0.0, 30.0], 100.0), 100.0, (640, 360))
    assert f == rotation.FOCAL_GUESS * 640 and "implausible" in source and calls == [False]
