"""Detection: pixel convention, OpenPose JSON in and out, tracking, cleaning, bad inputs."""

import json
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from conftest import shared
from egomocap.body import joint_sets
from egomocap.config import DetectConfig
from egomocap.errors import InputError
from egomocap.io import openpose
from egomocap.keypoints import tracking
from egomocap.keypoints.convert import to_body25
from egomocap.keypoints.mediapipe_detector import landmarks_to_pixels, merge_fragments, windows
from egomocap.keypoints.stage import clean, read_openpose_folder, run_detect, write_openpose_folder
from egomocap.types import Frames, Keypoints2D
from egomocap.workspace import Workspace


def _frames(n, size=(640, 360), source="none.mp4", scale=1.0):
    return Frames(frame_indices=np.arange(n), times=np.arange(n) / 10, paths=[f"{i:06d}.jpg" for i in range(n)],
                  image_size=size, fps=10.0, source_fps=10.0, scale=scale, source=source)


def test_mediapipe_normalised_coordinates_map_exactly_to_corner_origin_pixels():
    lms = SimpleNamespace(landmark=[SimpleNamespace(x=0.0, y=0.0, visibility=0.9),
                                    SimpleNamespace(x=1.0, y=1.0, visibility=1.2),
                                    SimpleNamespace(x=0.5, y=0.25, visibility=-0.1)])
    px = landmarks_to_pixels(lms, 640, 360)
    # the image's top-left corner is (0, 0), its bottom-right corner (W, H); the centre W/2, H/2
    np.testing.assert_array_equal(px[:, :2], [[0, 0], [640, 360], [320, 90]])
    np.testing.assert_array_equal(px[:, 2], [0.9, 1.0, 0.0])  # visibility clipped to [0, 1]


def test_openpose_pixel_origin_is_half_a_pixel_from_ours():
    xy = np.array([[0.0, 0.0], [10.0, 20.0]])
    np.testing.assert_array_equal(openpose.to_internal_pixels(xy), xy + 0.5)
    np.testing.assert_array_equal(openpose.to_openpose_pixels(openpose.to_internal_pixels(xy)), xy)


def test_openpose_round_trip_is_exact(tmp_path):
    rng = np.random.default_rng(0)
    T, J = 5, len(joint_sets.names("body25+hands"))
    xyc = np.concatenate([rng.uniform(1, 600, (T, J, 2)), rng.uniform(0.3, 1, (T, J, 1))], -1).astype(np.float32)
    xyc[1, 3] = 0.0  # an unobserved joint stays unobserved
    xyc[2, 30:40] = 0.0
    kps = Keypoints2D(xyc=xyc, joint_set="body25+hands", frame_indices=np.arange(T), image_size=(640, 360))
    frames = _frames(T)
    write_openpose_folder(kps, frames, tmp_path / "op")
    assert len(list((tmp_path / "op").glob("*_keypoints.json"))) == T
    back, info, _ = read_openpose_folder(tmp_path / "op", frames, DetectConfig(), skeleton="body25")
    assert back.joint_set == "body25+hands"
    np.testing.assert_allclose(back.xyc, xyc, atol=1e-6, rtol=0)


def test_mediapipe_to_body25_builds_neck_and_midhip_from_pairs():
    names = joint_sets.names("mediapipe33")
    mp = np.zeros((33, 3))
    for i in range(33):
        mp[i] = [10 * i, 5 * i, 0.9]
    mp[names.index("left_shoulder"), 2] = 0.4
    b = to_body25(mp, "mediapipe33")
    n25 = joint_sets.names("body25")
    ls, rs = mp[names.index("left_shoulder")], mp[names.index("right_shoulder")]
    np.testing.assert_allclose(b[n25.index("Neck"), :2], (ls[:2] + rs[:2]) / 2)
    assert b[n25.index("Neck"), 2] == pytest.approx(0.4)  # the lower confidence of the pair
    np.testing.assert_allclose(b[n25.index("LBigToe")], mp[names.index("left_foot_index")])
    assert b[n25.index("LSmallToe"), 2] == 0  # no MediaPipe counterpart


def test_openpose_skeleton_guess_on_pose2sim_body25b(tmp_path):
    folder = shared("openpose_json/pose2sim_cam01")
    files = openpose.list_files(folder)
    poses = [p["pose"] for f in files[:20] for p in openpose.read_file(f)]
    assert openpose.guess_skeleton(poses) == "body25b"
    # the same people as BODY_25 (neck between the shoulders) are recognised as BODY_25
    assert openpose.guess_skeleton([_as_body25(p) for p in poses]) == "body25"


def _as_body25(p25b):
    """A BODY_25B person rewritten in BODY_25 order, through the joint-set recipes."""
    base = dict(zip(joint_sets.COCO23[:17], p25b[:17]))
    names_b = joint_sets.names("body25b")
    for coco, name in (("left_big_toe", "LBigToe"), ("left_small_toe", "LSmallToe"), ("left_heel", "LHeel"),
                       ("right_big_toe", "RBigToe"), ("right_small_toe", "RSmallToe"), ("right_heel", "RHeel")):
        base[coco] = p25b[names_b.index(name)]
    out = np.zeros((25, 3))
    for j, (_, recipe) in enumerate(joint_sets.BODY25):
        out[j, :2] = sum(w * base[n][:2] for n, w in recipe.items())
        out[j, 2] = min(base[n][2] for n in recipe)
    return out


def test_pose2sim_partner_is_one_consistent_track(tmp_path):
    folder = shared("openpose_json/pose2sim_cam01")
    frames = _frames(100, size=(540, 960), source=str(folder.parent / "pose2sim_cam01.mp4"), scale=0.5)
    kps, info, others = read_openpose_folder(folder, frames, DetectConfig())
    assert kps.joint_set == "body25b" and info["skeleton"] == "body25b" and others == {}
    assert len(info["tracks"]) == 2 and info["partner"] == 0
    body = kps.xyc
    assert (body[..., 2] > 0).any(1).all()
    centres = np.array([body[t][body[t, :, 2] > 0.1, :2].mean(0) for t in range(len(body))])
    # coordinates were scaled to the kept (half-size) frames
    assert body[..., 0].max() <= 540 and body[..., 1].max() <= 960
    # --person 1 gives the other person (standing at the left edge, x about 30 px at half size);
    # in no frame does either track take the other's keypoints
    other, _, _ = read_openpose_folder(folder, frames, DetectConfig(person=1))
    oc = np.array([other.xyc[t][other.xyc[t, :, 2] > 0.1, :2].mean(0) for t in range(100)])
    assert oc[:, 0].max() < 60 and centres[:, 0].min() > 150
    with pytest.raises(InputError, match="--person 7"):
        read_openpose_folder(folder, frames, DetectConfig(person=7))
    # --people all: the partner as before, and the other person's keypoints beside, by track id
    same, info, others = read_openpose_folder(folder, frames, DetectConfig(people="all"))
    np.testing.assert_array_equal(same.xyc, kps.xyc)
    assert list(others) == [1] and info["people_fitted"] == [1]
    # the same as --person 1's, but for the frames where the partner's box (an arm's point at the
    # image's left edge) takes theirs in (keypoints.stage.one_person): dropped, never changed
    differ = np.abs(others[1].xyc - other.xyc).max(axis=(1, 2)) > 0
    assert differ.sum() <= 5 and not others[1].xyc[differ].any()
    _, _, listed = read_openpose_folder(folder, frames, DetectConfig(people="1"))
    assert list(listed) == [1]
    with pytest.raises(InputError, match="no track 4; the tracks are 0, 1"):
        read_openpose_folder(folder, frames, DetectConfig(people="1,4"))


@pytest.mark.parametrize("bad", ["everyone", "1,x", "-2", ""])
def test_people_option_names_what_it_expects(bad):
    from egomocap.config import RunConfig, validate

    cfg = RunConfig()
    cfg.detect.people = bad
    with pytest.raises(InputError, match="expected partner, all, or track ids"):
        validate(cfg, flags={"detect.people": "--people"})


def test_tracks_link_over_gaps_drop_ghosts_and_pick_the_large_central_one():
    big = lambda t: np.array([300 + t, 100, 360 + t, 300.0])  # noqa: E731
    small = lambda t: np.array([20 + t, 150, 40 + t, 200.0])  # noqa: E731
    boxes = []
    for t in range(40):
        fb = []
        if not 10 <= t < 22:  # the detector loses the partner for 12 frames
            fb.append(big(t))
        fb.append(small(t))
        if t == 5:
            fb.append(np.array([500, 10, 510, 20.0]))  # a one-frame ghost
        boxes.append(fb)
    tracks = tracking.build_tracks(boxes)
    assert len(tracks) == 2
    partner = tracking.choose_partner(tracks, (640, 360))
    assert partner.frames[0] == 0 and partner.frames[-1] == 39 and len(partner.frames) == 28
    np.testing.assert_allclose(partner.box_at(15), big(15))  # interpolated through the gap
    assert tracking.choose_partner(tracks, (640, 360), person=1 - partner.id) is not partner


def test_scan_merges_fragments_and_windows_cover_the_long_side():
    person = np.array([[100, 100, 1], [160, 400, 1.0]])
    head = np.array([[120, 100, 1], [140, 130, 1.0]])
    elsewhere = np.array([[400, 100, 1], [450, 300, 1.0]])
    kept = merge_fragments([head, person, elsewhere])
    assert len(kept) == 2 and any(k is person for k in kept) and any(k is elsewhere for k in kept)
    w = windows(960, 410)
    assert w[0] == (0, 0, 410) and w[-1][0] + 410 == 960
    assert all(b[0] - a[0] <= 205 for a, b in zip(w[:-1], w[1:]))
    assert windows(640, 600) == []


def test_clean_zeroes_outside_and_low_confidence_joints_and_labels_partial():
    J = len(joint_sets.names("coco17"))
    xyc = np.full((2, J, 3), 0.9, np.float32)
    xyc[..., 0], xyc[..., 1] = 100, 100
    xyc[0, 3, 2] = 0.1                  # low confidence
    xyc[1, 11:, 1] = 500                # hips, knees, ankles below the image
    kps = clean(Keypoints2D(xyc=xyc, joint_set="coco17", frame_indices=[0, 1], image_size=(640, 360)), 0.3)
    assert kps.xyc[0, 3, 2] == 0 and kps.xyc[1, 11:, 2].max() == 0 and kps.xyc[1, 10, 2] > 0
    assert kps.partial.tolist() == [False, True]


def _run_with_frames(tmp_path, n):
    ws = Workspace(tmp_path / "run")
    ws.frames_dir.mkdir(parents=True)
    for i in range(n):
        cv2.imwrite(str(ws.frames_dir / f"{i:06d}.jpg"), np.zeros((360, 640, 3), np.uint8))
    _frames(n).save(ws.frames_npz)
    return ws


def _op_folder(tmp_path, n, points=25):
    d = tmp_path / "op"
    d.mkdir()
    for i in range(n):
        j = np.arange(points)
        pose = np.stack([100.0 + 5 * j, 100.0 + 10 * j, np.full(points, 0.9)], 1).reshape(-1)
        (d / f"{i:06d}_keypoints.json").write_text(json.dumps({"version": 1.3, "people": [
            {"pose_keypoints_2d": pose.tolist()}]}))
    return d


@pytest.mark.parametrize("problem", ["malformed", "skeleton", "count"])
def test_bad_openpose_folder_names_the_file_and_touches_nothing(tmp_path, problem):
    ws = _run_with_frames(tmp_path, 4)
    before = sorted(p.name for p in ws.root.rglob("*"))
    if problem == "malformed":
        d = _op_folder(tmp_path, 4)
        (d / "000002_keypoints.json").write_text('{"version": 1.3, "people": [')
        match = "000002_keypoints.json: not valid JSON"
    elif problem == "skeleton":
        d = _op_folder(tmp_path, 4, points=19)
        match = "000000_keypoints.json: 19 pose points is not a known OpenPose skeleton"
    else:
        d = _op_folder(tmp_path, 7)
        match = "7 OpenPose files, but the video none.mp4 has .* frames \\(4 kept\\)"
    with pytest.raises(InputError, match=match):
        run_detect(ws, DetectConfig(), f"openpose:{d}")
    assert sorted(p.name for p in ws.root.rglob("*")) == before


def test_detect_from_openpose_writes_every_output(tmp_path):
    ws = _run_with_frames(tmp_path, 4)
    info = run_detect(ws, DetectConfig(openpose_skeleton="body25"), f"openpose:{_op_folder(tmp_path, 4)}")
    assert info["detection_rate"] == 1.0 and info["joint_set"] == "body25"
    kps = Keypoints2D.load(ws.keypoints_npz)
    np.testing.assert_allclose(kps.xyc[0, 0], [100.5, 100.5, 0.9], rtol=1e-6)
    assert ws.keypoints_png.stat().st_size > 0
    assert len(list((ws.root / "openpose").glob("*.json"))) == 4
    assert json.loads((ws.root / "keypoints_tracks.json").read_text())["partner"] == 0


# -- the real detector ------------------------------------------------------------------------

def _video_frames(path, n, size=None):
    cap = cv2.VideoCapture(str(path))
    out = []
    while len(out) < n:
        ok, f = cap.read()
        if not ok:
            break
        out.append(cv2.resize(f, size) if size else f)
    return out


def _write_video(path, frames, fps=10):
    h, w = frames[0].shape[:2]
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
    for f in frames:
        vw.write(f)
    vw.release()
    return path


def _detect(tmp_path, video, **cfg):
    from egomocap.config import RunConfig
    from egomocap.stages import Inputs, run_stages

    rc = RunConfig()
    rc.video.fps = None
    for k, v in cfg.items():
        setattr(rc.detect, k, v)
    ws = Workspace(tmp_path / f"run_{cfg.get('person')}")
    run_stages(ws, rc, Inputs(video=video), until="detect")
    return Keypoints2D.load(ws.keypoints_npz), json.loads((ws.root / "keypoints_tracks.json").read_text())


@pytest.mark.slow
def test_mediapipe_finds_the_walker_and_follows_image_shifts(tmp_path):
    frames = _video_frames(shared("video/pexels-walking-dynamic-5738706.mp4"), 8)
    # two empty frames: kept, with confidence 0, never dropped or filled. (They come last: after
    # losing this small walker seen from behind, BlazePose's detector does not find him again
    # for several frames, in video or in image mode; measured.)
    with_empty = frames + [np.full_like(frames[0], 90)] * 2
    kps, _ = _detect(tmp_path / "e", _write_video(tmp_path / "empty.mp4", with_empty))
    assert len(kps) == 10 and kps.frame_indices.tolist() == list(range(10))
    assert (kps.xyc[8:, :, 2] == 0).all() and (kps.xyc[:8, :33, 2] > 0).any(1).all()
    kps, _ = _detect(tmp_path, _write_video(tmp_path / "walk.mp4", frames))
    seen = kps.xyc[:, :33, 2] > 0.5
    assert seen.any(1).all()
    # the same frames shifted by (40, 24) pixels: the keypoints shift with them
    shifted = [cv2.copyMakeBorder(f, 24, 0, 40, 0, cv2.BORDER_REPLICATE)[:540, :960] for f in frames]
    moved, _ = _detect(tmp_path / "s", _write_video(tmp_path / "shift.mp4", shifted))
    both = seen & (moved.xyc[:, :33, 2] > 0.5)
    d = np.median((moved.xyc[:, :33, :2] - kps.xyc[:, :33, :2])[both], axis=0)
    np.testing.assert_allclose(d, [40, 24], atol=2.0)


@pytest.mark.slow
def test_on_pose2sim_the_product_is_on_the_hand_labelled_partner_in_every_kept_frame(tmp_path):
    """The shared two-person clip (a static camera): the man in the swim cap moving in the middle
    is the partner, a woman stands still at the left edge. Boxes labelled by hand on the kept
    frames (540 x 960, 10 fps): the woman within x 0-50, y 140-400 in all 17; the man within
    x 40-540, y 100-700 (his arms reach out to x 530 in the last frames)."""
    from egomocap.config import RunConfig
    from egomocap.keypoints.tracking import box_of, iou
    from egomocap.stages import Inputs, run_stages
    from egomocap.types import Keypoints2D
    from egomocap.workspace import Workspace

    clip = shared("openpose_json/pose2sim_cam01.mp4")
    ws = Workspace(tmp_path / "run")
    run_stages(ws, RunConfig(), Inputs(video=clip), until="detect")
    kps = Keypoints2D.load(ws.keypoints_npz)
    assert tuple(kps.image_size) == (540, 960) and len(kps) == 17
    woman, man = np.array([0.0, 140, 50, 400]), np.array([40.0, 100, 540, 700])
    for t in range(len(kps)):
        b = box_of(kps.xyc[t, :33])
        assert b is not None, f"frame {t}: nobody"
        inside = lambda p: man[0] <= p[0] <= man[2] and man[1] <= p[1] <= man[3]  # noqa: E731
        assert inside(b[:2]) and inside(b[2:]), f"frame {t}: {b.round()} not on the man"
        assert iou(b, woman) < 0.05, f"frame {t}: {b.round()} on the woman"
    # BlazePose's 3D points come with them, frame for frame: metres about the hips, the image's axes
    # (y down): the man stretches, leaning up to 45 deg, his shoulders above his hips
    p3 = kps.pose3d
    assert p3 is not None and ((p3[..., 3] > 0).any(1) == (kps.xyc[:, :33, 2] > 0).any(1)).all()
    hips, shoulders = p3[:, [23, 24], :3].mean(1), p3[:, [11, 12], :3].mean(1)
    assert np.abs(hips).max() < 0.02
    trunk = (shoulders - hips) / np.linalg.norm(shoulders - hips, axis=1, keepdims=True)
    assert (trunk[:, 1] < -0.5).all(), trunk.round(2)
    width = np.linalg.norm(p3[:, 11, :3] - p3[:, 12, :3], axis=1)
    assert ((width > 0.2) & (width < 0.5)).all(), width.round(2)


@pytest.mark.slow
def test_a_collapsed_skeleton_is_redone_from_a_crop_and_a_missed_partner_searched_for(tmp_path):
    """glamr-basketball (a tripod, 960 x 540, 30 kept frames at 10 fps): the dribbler on the right
    bends over two balls; his head is at y 300-345 and his feet at y 435-480 in kept frames 2-4
    and 8-29 (read off the frames by eye, over a grid). Plain's video-mode Holistic collapses onto
    his legs in frames 10 and 11 (boxes y 370-455 and 375-428), and the crops' own video-mode
    graph onto his trunk in frames 1-4 (its legs end at the shorts, y 386-405); a crop round the box
    his neighbouring frames expect, by that graph and then per image, finds him whole. (Frames 1
    and 6 stay collapsed: both graphs give the same.) In frame 0 no crop on his box finds him, one
    moved a quarter of its side does (``searched_partner``)."""
    from egomocap.config import RunConfig
    from egomocap.keypoints.tracking import box_of
    from egomocap.stages import Inputs, run_stages
    from egomocap.types import Keypoints2D
    from egomocap.workspace import Workspace

    clip = shared("video/glamr-basketball.mp4")
    ws = Workspace(tmp_path / "run")
    cfg = RunConfig()
    cfg.video.max_frames = 30
    run_stages(ws, cfg, Inputs(video=clip), until="detect")
    kps = Keypoints2D.load(ws.keypoints_npz)
    assert len(kps) == 30
    for t in [0, 2, 3, 4, *range(8, 30)]:
        b = box_of(kps.xyc[t, :33])
        assert b is not None and b[0] > 480, f"frame {t}: not on the dribbler ({b})"
        assert b[1] < 350 and b[3] > 430, f"frame {t}: head to feet not covered, box y {b[1]:.0f}-{b[3]:.0f}"
    source = json.loads(ws.tracks_json.read_text())["source_per_frame"]
    assert source[10] == source[11] == "crop (plain shrunk)" and source[3] == "crop (per image, shrunk)"
    assert source[0] == "crop (searched)"


@pytest.mark.slow
def test_two_people_in_view_one_track_and_person_picks_the_other(tmp_path):
    """Two people side by side: full-frame MediaPipe finds neither; the scan finds both."""
    a = _video_frames(shared("video/pexels-walking-dynamic-5738706.mp4"), 6)
    b = _video_frames(shared("openpose_json/pose2sim_cam01.mp4"), 6, size=(304, 540))
    video = _write_video(tmp_path / "two.mp4", [np.hstack([x, y]) for x, y in zip(a, b)])
    xs = {}
    for person in (0, 1):
        kps, info = _detect(tmp_path, video, person=person, scan_every=1)
        assert len(info["tracks"]) == 2 and info["partner"] == person
        body = kps.xyc[:, :33]
        assert (body[..., 2] > 0).any(1).all(), "the partner is found in every frame"
        xs[person] = np.array([body[t][body[t, :, 2] > 0, 0].mean() for t in range(len(body))])
        assert np.ptp(xs[person]) < 30, "the track never jumps to the other person"
    # the two tracks are the two different people, on either side of the seam (x = 960 * 0.76)
    assert sorted([xs[0].mean() < 730, xs[1].mean() < 730]) == [False, True]


def test_cli_detect_with_openpose_folder_picks_the_kept_frames(tmp_path, video30):
    from egomocap.cli import main

    d = tmp_path / "op"
    d.mkdir()
    for i in range(30):  # one file per source frame; the x of every point encodes the frame
        j = np.arange(25)
        pose = np.stack([np.full(25, 10.0 + i), 10.0 + 3 * j, np.full(25, 0.9)], 1)
        pose[:, 0] += j % 2 * 20
        (d / f"clip_{i:012d}_keypoints.json").write_text(json.dumps({"people": [{"pose_keypoints_2d": pose.ravel().tolist()}]}))
    out = tmp_path / "run"
    assert main(["detect", str(video30), "-o", str(out), "--keypoints", f"openpose:{d}"]) == 0
    kps = Keypoints2D.load(out / "keypoints.npz")
    assert kps.frame_indices.tolist() == [0, 3, 6, 9, 12, 15, 18, 21, 24, 27]
    np.testing.assert_allclose(kps.xyc[:, 0, 0], 10.5 + kps.frame_indices)


def test_the_partner_is_the_person_plain_mediapipe_followed_unless_it_wandered():
    from egomocap.keypoints.stage import choose_partner_by_plain, frame_detections, plain_owners
    from egomocap.keypoints.tracking import build_tracks

    T = 9
    big = np.array([[280.0, 100, 0.9], [360, 400, 0.9]])  # a large person in the centre
    small = np.array([[20.0, 200, 0.9], [60, 300, 0.9]])  # a small one at the side
    plain = np.zeros((T, 75, 3))
    plain[:8, :2] = small  # plain MediaPipe sat on the small person in 8 frames
    scan = [[np.r_[big, np.zeros((31, 3))], np.r_[small + [1, 0, 0], np.zeros((31, 3))]] if t % 3 == 0 else []
            for t in range(T)]
    boxes, member, _ = map(list, zip(*(frame_detections(plain[t], scan[t]) for t in range(T))))
    assert [len(b) for b in boxes[:4]] == [2, 1, 1, 2]  # the scan's box on plain's person is plain's
    tracks = build_tracks(boxes)
    owner = plain_owners(tracks, member)
    assert len(tracks) == 2 and owner[8] is None and len({id(o) for o in owner[:8]}) == 1
    followed = [sum(o is tr for o in owner) for tr in tracks]
    partner, rule = choose_partner_by_plain(tracks, followed, (640, 480))
    assert partner is owner[0] and "plain MediaPipe followed" in rule
    centre = next(tr for tr in tracks if tr is not partner)
    # plain found nobody: size and centrality choose the large central person
    partner, rule = choose_partner_by_plain(tracks, [0, 0], (640, 480))
    assert partner is centre and "largest" in rule
    # --person wins over both
    assert choose_partner_by_plain(tracks, followed, (640, 480), person=centre.id)[0] is centre


def test_a_partner_who_jumps_half_a_box_in_one_frame_stays_one_track():
    """A head turn at 10 fps moved the demo's partner half a box height in one frame."""
    from egomocap.keypoints.tracking import build_tracks

    boxes = [[np.array([250.0 + 2 * t, 90, 380 + 2 * t, 330])] for t in range(10)]
    boxes += [[np.array([440.0 + 3 * t, 100, 545 + 3 * t, 350])] for t in range(5)]
    tracks = build_tracks(boxes)
    assert len(tracks) == 1 and len(tracks[0].frames) == 15
    # two people side by side in the same frames are never joined
    two = [[np.array([50.0, 90, 180, 330]), np.array([200.0, 90, 330, 330])] for _ in range(6)]
    assert len(build_tracks(two)) == 2


def test_a_short_track_in_the_partners_gap_joins_it_and_a_crop_away_from_the_partner_is_refused():
    """A jog's bob threw the partner 73 px for four frames (IoU 0.06 with the box before): those
    frames became their own track inside the partner's, whose interpolated box crossed them. The
    short track lies in the gap and is near both its ends: one person. A bystander in the same
    frames at the other side of the image is not (``fills_gap``); nor is a crop's detection that
    is far from the partner's box and of another size (``belongs_to_partner``)."""
    from egomocap.keypoints.stage import belongs_to_partner
    from egomocap.keypoints.tracking import build_tracks

    def box(x):
        return np.array([x, 107.0, x + 80, 281])

    boxes = [[box(201.0 + t)] for t in range(10)] + [[box(128.0 + 15 * k)] for k in range(4)] + \
        [[box(206.0 + t)] for t in range(16)]
    tracks = build_tracks(boxes)
    assert len(tracks) == 1 and tracks[0].frames == list(range(30))
    assert tracks[0].box_at(11)[0] == 143.0  # the box observed there, not one interpolated across
    # the same four frames far away (another person, or the detector elsewhere): kept apart
    away = [[b[0]] if 10 <= t < 14 else b for t, b in enumerate(boxes)]
    for t in range(10, 14):
        away[t] = [box(520.0 + t)]
    assert sorted(len(tr.frames) for tr in build_tracks(away)) == [4, 26]
    # a crop round the partner's box that found someone small in its corner is not the partner
    partner = tracks[0]
    kp = np.zeros((33, 3))
    kp[:, 2] = 1.0
    kp[:, 0], kp[:, 1] = np.linspace(86, 136, 33), np.linspace(37, 92, 33)
    assert not belongs_to_partner(kp, 11, partner, tracks)
    kp[:, 0], kp[:, 1] = np.linspace(150, 225, 33), np.linspace(110, 280, 33)
    assert belongs_to_partner(kp, 11, partner, tracks)


def test_a_person_alone_whom_a_head_turn_throws_across_the_image_stays_one_track():
    """A fast head turn moved a rendered walker 210 px in one frame (far more than LINK_DISTANCE):
    alone in view and looking the same, they stay one track; someone who looks different does
    not continue them, nor does a look-alike while a third person is tracked nearby."""
    from egomocap.keypoints.tracking import appearance, build_tracks

    def person(colour):
        img = np.zeros((360, 640, 3), np.uint8)
        img[:] = (90, 140, 60)  # the scene
        img[100:300, 200:300] = colour
        return appearance(img, np.array([200.0, 100, 300, 300]))

    blue, red = person((160, 60, 20)), person((30, 30, 200))
    first = [[np.array([270.0 + t, 140, 360 + t, 320])] for t in range(10)]
    after = [[np.array([490.0 + t, 140, 600 + t, 350])] for t in range(6)]
    tracks = build_tracks(first + after, [[blue]] * 16)
    assert len(tracks) == 1 and len(tracks[0].frames) == 16
    assert len(build_tracks(first + after)) == 2  # without looks: the jump alone does not link
    assert len(build_tracks(first + after, [[blue]] * 10 + [[red]] * 6)) == 2  # someone else came in
    # a third person in view around the gap: the turn rule stays out of crowds
    crowd = [fb + [np.array([20.0, 150, 90, 300])] for fb in first + after]
    looks = [[blue, person((200, 200, 200))]] * 16
    assert sorted(len(tr.frames) for tr in build_tracks(crowd, looks)) == [6, 10, 16]


def test_a_walker_crossing_in_front_of_the_partner_does_not_take_over_their_track():
    """Plain MediaPipe's one box a frame jumps to a nearer walker crossing in front of the
    partner and back (as in the rendered crowds): by box overlap alone the partner's track
    continues on the walker; their looks keep the two apart (``LOOK_GATE``)."""
    from egomocap.keypoints.tracking import build_tracks, look_distance

    def look(v):
        h = np.zeros((16, 8, 1), np.float32)
        h[v] = 1.0
        return h

    partner, walker = np.array([280.0, 100, 360, 320]), lambda t: np.array([100.0 + 25 * t, 80, 200 + 25 * t, 350])
    boxes, looks = [], []
    for t in range(16):
        on_walker = 6 <= t <= 9  # the walker overlaps the partner and plain follows them
        boxes.append([walker(t) if on_walker else partner.copy()])
        looks.append([look(12) if on_walker else look(3)])
    assert look_distance(look(3), look(12)) == 1.0
    blind = build_tracks(boxes)  # no looks: one track through both people
    assert len(blind) == 1 and len(blind[0].frames) == 16
    tracks = build_tracks(boxes, looks)
    assert sorted(len(tr.frames) for tr in tracks) == [4, 12]
    partner_track = max(tracks, key=lambda tr: len(tr.frames))
    assert all(np.allclose(b, partner) for b in partner_track.boxes)


def test_a_scan_detection_on_plains_joints_is_plains_person_whatever_its_box():
    """Plain's box of a person seen side-on can be half as wide as the scan's of the same person
    (one arm found, or not): the joints say they are one; someone overlapping is not."""
    from egomocap.keypoints.stage import frame_detections, same_person

    rng = np.random.default_rng(0)
    plain = np.zeros((75, 3))
    plain[:33, 0] = rng.uniform(300, 340, 33)
    plain[:33, 1] = rng.uniform(70, 250, 33)
    plain[:33, 2] = 0.9
    scan = plain[:33].copy()
    scan[:, :2] += rng.normal(0, 3, (33, 2))
    scan[15, 0], scan[16, 0] = 250.0, 395.0  # the wrists, reaching out: a box twice as wide
    other = plain[:33].copy()
    other[:, 0] += 25  # someone just beside them, their boxes overlapping
    assert same_person(plain[:33], scan) and not same_person(plain[:33], other)
    boxes, member, points = frame_detections(plain, [scan, other])
    assert member == 0 and len(boxes) == 2 and points[1] is other


def test_a_persons_look_is_read_from_their_torso_between_shoulders_and_hips():
    """Two boxes of one person, plain's and the scan's taller one (legs and a raised arm): by the
    box's fractions they read different parts of the image; from the shoulders and hips, the
    same torso. Without the four points seen, the box's fractions stand in."""
    from egomocap.keypoints.tracking import appearance, look_distance, torso_polygon

    img = np.zeros((400, 400, 3), np.uint8)
    img[:] = (90, 140, 60)  # the scene
    img[60:140, 160:240] = (30, 30, 200)  # the shirt (BGR red)
    img[140:300, 170:230] = (160, 60, 20)  # the trousers, blue
    kp = np.zeros((33, 3))
    kp[[11, 12, 23, 24]] = [[235, 62, 0.9], [165, 62, 0.9], [225, 138, 0.9], [175, 138, 0.9]]
    short, tall = np.array([150.0, 40, 250, 150]), np.array([150.0, 20, 250, 400])
    shirt = appearance(img, short)
    assert look_distance(appearance(img, tall), shirt) > 0.4  # the box's fractions: trousers, scene
    assert look_distance(appearance(img, tall, kp), appearance(img, short, kp)) < 0.05
    assert look_distance(appearance(img, tall, kp), shirt) < 0.3
    side_on = kp.copy()
    side_on[[11, 12, 23, 24], 0] = [201, 199, 201, 199]  # shoulders and hips one behind the other
    assert torso_polygon(side_on) is not None and look_distance(appearance(img, tall, side_on), shirt) < 0.3
    hidden = kp.copy()
    hidden[23, 2] = 0.1  # a hip not seen: the box stands in
    assert torso_polygon(hidden) is None
    assert look_distance(appearance(img, tall, hidden), appearance(img, tall)) == 0.0


def test_looks_like_compares_with_the_tracks_usual_look_not_an_occluders():
    from egomocap.keypoints.stage import looks_like, typical_look
    from egomocap.keypoints.tracking import Track

    def look(v, w=1.0):
        h = np.zeros((16, 8, 1), np.float32)
        h[v] = w
        h[v + 1] = 1.0 - w
        return h

    # the partner's look over 12 frames, two of them an occluder's torso
    tr = Track(id=0, looks=[look(3, 0.9)] * 5 + [look(12)] * 2 + [look(3, 0.8)] * 5)
    assert looks_like(look(3, 0.85), typical_look(tr))
    assert not looks_like(look(12), typical_look(tr))  # the occluder is not the partner, though the track held them
    assert not looks_like(None, typical_look(tr)) and not looks_like(look(3), typical_look(Track(id=1)))


def test_a_person_alone_who_leaves_the_view_and_comes_back_stays_one_track():
    """A standing wearer turned away for 18 frames (a rendered +-60 deg head turn): the partner
    comes back larger and elsewhere, a two-frame ghost on the wall in between. One track, so the
    product keeps every frame plain MediaPipe found them in."""
    from egomocap.keypoints.tracking import build_tracks

    def look(v):
        h = np.zeros((16, 8, 1), np.float32)
        h[v] = 1.0
        return h

    boxes = [[np.array([190.0, 106, 281, 290])] for _ in range(5)] + [[] for _ in range(18)]
    looks = [[look(3)] for _ in range(5)] + [[] for _ in range(18)]
    boxes[9], looks[9] = [np.array([20.0, 50, 60, 200])], [look(12)]  # a ghost, too short to be anyone
    boxes[10], looks[10] = [np.array([22.0, 52, 61, 201])], [look(12)]
    boxes += [[np.array([330.0 + 3 * t, 60, 500 + 3 * t, 420])] for t in range(17)]  # no overlap: IoU 0
    looks += [[look(3)] for _ in range(17)]
    tracks = build_tracks(boxes, looks)
    assert len(tracks) == 1 and len(tracks[0].frames) == 22
    looks[-17:] = [[look(7)] for _ in range(17)]  # someone else comes into view
    assert len(build_tracks(boxes, looks)) == 2


def test_the_tracks_sheet_shows_each_tracked_person_with_the_partner_framed_green(tmp_path):
    import cv2

    from egomocap.viz.contact_sheet import PARTNER_COLOUR, tracks_sheet

    paths = []
    for t, colour in enumerate(((0, 0, 255), (255, 0, 0))):  # frame 0 red person, frame 1 blue person
        img = np.full((240, 320, 3), 128, np.uint8)
        cv2.rectangle(img, (100, 40), (160, 200), colour, -1)
        paths.append(tmp_path / f"{t:06d}.jpg")
        cv2.imwrite(str(paths[-1]), img)
    info = {"partner": 7, "tracks": [
        {"id": 3, "first_frame": 0, "last_frame": 0, "frames_seen": 1, "view_frame": 0, "view_box": [100, 40, 160, 200]},
        {"id": 7, "first_frame": 1, "last_frame": 1, "frames_seen": 1, "view_frame": 1, "view_box": [100, 40, 160, 200]}]}
    tracks_sheet(info, paths, tmp_path / "tracks.png")
    sheet = cv2.imread(str(tmp_path / "tracks.png")).astype(int)
    left, right = sheet[:, : sheet.shape[1] // 2], sheet[:, sheet.shape[1] // 2:]
    red, blue = np.array([0, 0, 255]), np.array([255, 0, 0])
    assert (np.abs(left - red).sum(-1) < 60).mean() > 0.2 and (np.abs(left - blue).sum(-1) < 60).mean() < 0.01
    assert (np.abs(right - blue).sum(-1) < 60).mean() > 0.2
    assert (np.abs(right[2, 2:-8] - PARTNER_COLOUR).sum(-1) < 40).all()  # the partner's tile is framed green
    assert not (np.abs(left[2, 2:-2] - PARTNER_COLOUR).sum(-1) < 40).any()


def test_a_second_track_of_the_partner_is_not_fitted_as_another_person():
    from egomocap.keypoints.stage import distinct_people

    rng = np.random.default_rng(0)
    T = 10
    person = lambda x: np.concatenate([rng.uniform([x, 100], [x + 60, 300], (T, 33, 2)),  # noqa: E731
                                       np.full((T, 33, 1), 0.9)], -1)
    partner, other, echo = person(400), person(100), person(700)
    echo[:6] = partner[:6] + rng.normal(0, 2, (6, 33, 3)) * [1, 1, 0]  # on the partner for 6 frames
    face = np.ones((T, 468, 3))
    kept, skipped = distinct_people({1: (other, face), 2: (echo, face)}, partner, 33, 0.3)
    assert list(kept) == [1, 2] and skipped == {}
    assert not (kept[2][0][:6, :, 2] > 0).any() and (kept[2][0][6:, :, 2] > 0).all()
    assert not kept[2][1][:6].any() and kept[2][1][6:].all()  # its face dropped alike
    np.testing.assert_array_equal(kept[1][0], other)
    # on the partner in 8 of 10 frames: seen on its own in 20%, below the floor: not fitted
    echo[:8] = partner[:8]
    kept, skipped = distinct_people({2: (echo, face)}, partner, 33, 0.3)
    assert kept == {} and "seen in 20%" in skipped["2"] and "8 frames" in skipped["2"]


def test_a_part_of_a_person_inside_their_box_is_that_person():
    from egomocap.keypoints.stage import one_person

    body = np.array([[500, 300, 0.9], [650, 300, 0.9], [500, 450, 0.9], [650, 450, 0.9], [575, 380, 0.9]])
    upper = np.array([[580, 320, 0.9], [640, 320, 0.9], [580, 410, 0.9], [640, 410, 0.9], [600, 350, 0.9]])
    beside = upper + [200, 0, 0]
    assert one_person(upper, body) and one_person(body, upper)
    assert not one_person(beside, body)


def test_a_body_facing_away_has_no_face_and_one_facing_the_camera_keeps_it():
    from egomocap.keypoints.mediapipe_detector import faces_away

    world = np.zeros((33, 3))
    world[7, 2] = world[8, 2] = 0.0  # the ears; z away from the camera
    for nose_z, away in ((-0.11, False), (-0.02, False), (0.0, False), (0.05, True), (0.15, True)):
        world[0, 2] = nose_z
        assert faces_away(world) is away, nose_z


@pytest.mark.slow
def test_holistic_gives_no_face_on_the_back_of_a_head_and_keeps_the_faces_turned_to_the_camera():
    """The shared follow-shot's walker is seen from behind all along: Holistic's face mesh lands on
    the back of his head in some frames (2 of the first 60 kept ones), and the detector drops it;
    the egocentric partner faces the wearer and keeps her face."""
    from egomocap.keypoints.mediapipe_detector import MediaPipeDetector

    def faces(name, n, step):
        frames = _video_frames(shared(f"video/{name}"), n * step)[::step]
        with MediaPipeDetector("video") as det:
            out = [det.holistic(cv2.cvtColor(cv2.resize(f, (960, 960 * f.shape[0] // f.shape[1])), cv2.COLOR_BGR2RGB))
                   for f in frames]
        return sum((k[:33, 2] > 0).any() for k, _, _ in out), sum((f[:, 2] > 0).any() for _, f, _ in out), len(out)

    bodies, found, n = faces("pexels-walking-dynamic-5738706.mp4", 60, 3)
    assert bodies == n and found == 0
    bodies, found, n = faces("egobody-S21_S30_02.mp4", 34, 3)
    assert found >= 20, (found, n)


def test_the_image_motion_is_the_shift_of_the_whole_frame_and_a_drift_is_none():
    from egomocap.keypoints.image_motion import MIN_STEP, ImageMotion

    rng = np.random.default_rng(3)
    scene = cv2.GaussianBlur(rng.integers(0, 255, (400, 1200, 3), np.uint8), (0, 0), 3)
    mo = ImageMotion()
    for x in (300, 300, 180, 183):  # still, a head turn of 120 px, then 3 px (under MIN_STEP)
        mo.add(np.ascontiguousarray(scene[:, x:x + 640]))
    steps = np.diff(mo.offsets, axis=0)
    assert np.allclose(steps[0], 0) and np.allclose(steps[2], 0) and 3 < MIN_STEP * 640
    # the view moved left over the scene: the image's content moved right by 120 px
    assert abs(steps[1][0] - 120) < 4 and abs(steps[1][1]) < 4


def test_a_head_turn_that_throws_everyone_across_the_image_keeps_their_tracks():
    """Three people 250 px apart; in frame 5 the head turns and all move 170 px with the image.
    By the boxes alone each one's new box is near the next one's old box and the tracks are
    linked wrong; with the image's motion each continues. Where the camera follows the people
    (their boxes all but still, the background streaming past) the moved boxes land on a
    neighbour, and the boxes where they were win."""
    from egomocap.keypoints.tracking import build_tracks

    def frame(shift):
        return [np.array([60.0 + 250 * k + shift, 100, 130 + 250 * k + shift, 260]) for k in range(3)]

    boxes = [frame(0)] * 5 + [frame(170)] * 5
    motion = np.array([[0.0, 0]] * 5 + [[170.0, 0]] * 5)

    def each_moved_170(tracks):
        return len(tracks) == 3 and all(len(tr.frames) == 10 and abs(tr.boxes[-1][0] - tr.boxes[0][0] - 170) < 1e-9
                                        for tr in tracks)

    assert not each_moved_170(build_tracks(boxes))
    assert each_moved_170(build_tracks(boxes, motion=motion))
    # people 100 px apart drifting 2 px a frame, the image streaming 102 px a frame: each track's
    # box moved by the image lands exactly on the next person's
    drift = [[np.array([60.0 + 100 * k + 2 * t, 100, 130 + 100 * k + 2 * t, 260]) for k in range(3)]
             for t in range(10)]
    follow = build_tracks(drift, motion=np.array([[102.0 * t, 0] for t in range(10)]))
    assert len(follow) == 3
    assert all(np.ptp([b[0] - 2 * f for f, b in zip(tr.frames, tr.boxes)]) == 0 for tr in follow)


def test_a_track_whose_looks_run_from_one_person_to_another_is_split_and_stays_split():
    """A walker crossing close in front of the partner: the boxes overlap all the way and the
    looks pass from the partner's to the walker's through two frames of both (each step within
    ``LOOK_GATE``), so the association alone runs one track through both people. Its looks fall
    in two runs a whole distance apart: two tracks, and their ends (the mixed frames) do not join
    them again."""
    from egomocap.keypoints.tracking import (LOOK_GATE, associate, build_tracks, look_distance, look_distances,
                                             split_by_look)

    def look(v, w=0.0, other=12):
        h = np.zeros((16, 8, 1), np.float32)
        h[v] = 1.0 - w
        h[other] += w
        return h

    looks = [look(3)] * 8 + [look(3, 0.5)] * 2 + [look(12)] * 6
    assert max(look_distance(a, b) for a, b in zip(looks[:-1], looks[1:])) < LOOK_GATE
    np.testing.assert_allclose(look_distances(looks[6:12]),
                               [[look_distance(a, b) for b in looks[6:12]] for a in looks[6:12]], atol=1e-6)
    boxes = [[np.array([280.0 + 3 * t, 100, 360 + 3 * t, 320])] for t in range(16)]
    assert len(associate(boxes, [[x] for x in looks])) == 1
    tracks = build_tracks(boxes, [[x] for x in looks])
    assert len(tracks) == 2, [tr.frames for tr in tracks]
    first, second = sorted(tracks, key=lambda tr: tr.frames[0])
    assert first.frames[:8] == list(range(8)) and second.frames[-6:] == list(range(10, 16))
    one = [look(3, 0.1 * (t % 2)) for t in range(16)]  # one person, the look flickering a little
    assert len(split_by_look(build_tracks(boxes, [[x] for x in one])[0])) == 1


def test_a_track_is_seen_between_two_frames_only_where_it_has_a_box_there():
    from egomocap.keypoints.tracking import Track, seen_between

    tr = Track(id=0, frames=[2, 5, 9])
    assert seen_between(tr, 5, 5) and seen_between(tr, 3, 6) and seen_between(tr, 0, 2)
    assert not seen_between(tr, 6, 8) and not seen_between(tr, 10, 20) and not seen_between(tr, 0, 1)
