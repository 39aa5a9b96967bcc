"""Exports load back with the bodies where the fit put them; renders draw them where they project."""

import numpy as np
import pytest
import torch

from egomocap.types import BodySequence, CameraTrack, SceneMesh


@pytest.fixture(scope="module")
def fitted_run(tmp_path_factory):
    """A run folder with bodies (rest pose walking forward), cameras and a ground mesh."""
    from egomocap.body.anny_body import AnnyBody

    run = tmp_path_factory.mktemp("run")
    (run / "fit").mkdir()
    T = 5
    body = AnnyBody(torch.float32)
    p = body.zero_params(T)
    p.global_orient[:] = torch.tensor([np.pi / 2, 0, 0])
    p.transl[:, 2] = torch.linspace(3, 4, T)
    params = {k: getattr(p, k).numpy() for k in ("global_orient", "transl", "body_pose", "shape")}
    with torch.no_grad():
        out = body(p, "coco17")
    jc, kc = out.joints.double().numpy(), out.keypoints.double().numpy()
    w2c = np.tile(np.eye(4), (T, 1, 1))
    w2c[:, :3, :3] = [[1, 0, 0], [0, 0, 1], [0, -1, 0]]  # camera looking along +y, image up = +z
    w2c[:, 2, 3] = 1.6 * 0.5
    BodySequence(model="anny", params=params, joints_world=jc, joints_cam=jc, keypoints_world=kc, joint_set="coco17",
                 scale=0.5, frame_indices=np.arange(T), world_from_cam=w2c).save(run / "fit" / "bodies.npz")
    K = np.array([[200.0, 0, 160], [0, 200.0, 120], [0, 0, 1]])
    CameraTrack(world_from_cam=w2c, K=K, registered=np.ones(T, bool), frame_indices=np.arange(T),
                image_size=(320, 240)).save(run / "cameras.npz")
    g = np.array([[-5, -5, 0], [5, -5, 0], [5, 5, 0], [-5, 5, 0.0]])
    SceneMesh(vertices=g, faces=[[0, 1, 2], [0, 2, 3]], ground=[0, 0, 1, 0]).save(run / "scene.npz")
    return run, T, body.faces.shape[0], body.rest_vertices.shape[-2]


def test_glb_ply_npz_and_obj_load_back(fitted_run):
    import trimesh

    from egomocap.export.run_export import export_run

    run, T, F, V = fitted_run
    export_run(run, obj=True)
    glb = trimesh.load(run / "export" / "motion.glb")
    bodies = [g for k, g in glb.geometry.items() if k.startswith("body_")]
    assert len(bodies) == T and all(len(b.vertices) == V and len(b.faces) == F for b in bodies)
    # each frame's body where the fit put it: the camera looks along the world's +y, and the
    # body walks from 3 to 4 m in front of it, so frame t's centre is t / (T - 1) m farther (+y)
    by_frame = sorted((k, g) for k, g in glb.geometry.items() if k.startswith("body_"))
    centres = np.array([g.vertices.mean(0) for _, g in by_frame])
    np.testing.assert_allclose(centres[:, 1] - centres[0, 1], np.linspace(0, 1, T), atol=0.01)
    np.testing.assert_allclose(centres[:, [0, 2]], centres[[0]][:, [0, 2]].repeat(T, 0), atol=0.01)
    assert len(glb.geometry["scene"].vertices) == 4
    ply = trimesh.load(run / "export" / "scene.ply")
    np.testing.assert_allclose(np.sort(ply.vertices[:, 0]), np.sort([-10, 10, 10, -10.0]))  # metres: SfM / S
    with np.load(run / "export" / "params.npz") as z:
        assert z["param_transl"].shape == (T, 3) and float(z["scale"]) == 0.5
    assert len(list((run / "export" / "obj").glob("*.obj"))) == T


def test_render_writes_overlay_and_world_videos(fitted_run):
    import cv2

    from egomocap.viz.run_render import render_run

    run, T, _, _ = fitted_run
    info = render_run(run)
    for name in ("overlay.mp4", "world_chase.mp4", "world_top.mp4"):
        cap = cv2.VideoCapture(str(run / "render" / name))
        n = 0
        while cap.read()[0]:
            n += 1
        assert n == T, name
    still = cv2.imread(str(run / "render" / "overlay_000000.png"))
    assert still.shape == (240, 320, 3)
    # the body is drawn over the grey frame where its vertices project
    from egomocap.types import BodySequence
    from egomocap.viz.run_render import body_vertices

    verts, faces = body_vertices(BodySequence.load(run / "fit" / "bodies.npz").select(slice(0, 1)))
    K = CameraTrack.load(run / "cameras.npz").K
    uv = verts[0][:, :2] / verts[0][:, 2:] * [K[0, 0], K[1, 1]] + K[:2, 2]
    expected = np.zeros((240, 320), np.uint8)  # the projected triangles, filled by OpenCV
    cv2.fillPoly(expected, list(np.round(uv[faces] - 0.5).astype(np.int32)), 1)
    drawn = np.abs(still.astype(int) - 40).sum(-1) > 30
    ys, xs = np.nonzero(drawn)
    ey, ex = np.nonzero(expected)
    assert len(xs) > 500 and abs(len(xs) / len(ex) - 1) < 0.2  # OpenCV fills edge pixels on both sides
    assert abs(xs.mean() - ex.mean()) < 1.5 and abs(ys.mean() - ey.mean()) < 1.5
    assert (drawn & expected.astype(bool)).sum() > 0.9 * len(xs)
    assert "world_top_000000.png" in info["files"]
    # the rerun recording holds the body and the camera on a frame timeline of T steps
    import rerun.dataframe as rd

    rec = rd.load_recording(str(run / "render" / "motion.rrd"))
    table = rec.view(index="frame", contents="/**").select().read_all()
    assert table.num_rows == T
    cols = " ".join(table.column_names)
    assert "/world/body" in cols and "/world/camera" in cols


def test_bvh_parses_back_with_the_joints_and_frames_and_reproduces_the_motion(fitted_run, tmp_path):
    from scipy.spatial.transform import Rotation

    from egomocap.export.bvh import CM, Z_UP_TO_Y_UP, read_bvh, write_bvh

    run, T, _, _ = fitted_run
    b = read_bvh(run / "export" / "motion.bvh")
    assert len(b.names) == 50 and len(b.motion) == T  # anny's skeleton: the root, 19 posed bones, 30 finger bones
    # a chain moved rigidly and bent: FK of the written file gives the joints back
    rest = np.array([[0, 0, 1.0], [0, 0, 1.5], [0, 0, 2.0], [0.3, 0, 1.0], [0.3, 0, 0.5]])
    parents = [-1, 0, 1, 0, 3]
    posed = []
    for t in range(4):
        R = Rotation.from_euler("z", 20 * t, degrees=True).as_matrix()
        p = rest @ R.T + [0.1 * t, 0, 0]
        p[4] = p[3] + Rotation.from_euler("x", 30 * t, degrees=True).apply(p[4] - p[3])  # bend the knee
        posed.append(p)
    posed = np.array(posed)
    write_bvh(tmp_path / "chain.bvh", ["root", "spine", "head", "hip", "knee"], parents, rest, posed, 30.0)
    back = read_bvh(tmp_path / "chain.bvh")
    assert back.parents == parents and back.frame_time == pytest.approx(1 / 30, rel=1e-6)
    np.testing.assert_allclose(back.positions(), posed @ Z_UP_TO_Y_UP.T * CM, atol=1e-3)


def test_bvh_reader_on_mocap_clips():
    from conftest import shared
    from egomocap.export.bvh import read_bvh

    folder = shared("mocap/bandai1")
    clip = sorted(folder.glob("*.bvh"))[0]
    b = read_bvh(clip)
    assert len(b.names) > 10 and len(b.motion) > 10 and b.frame_time == pytest.approx(1 / 30, rel=1e-3)
    p = b.positions()
    assert np.isfinite(p).all() and np.ptp(p, axis=0).max() > 1.0  # the body moves


def test_report_html_opens_in_headless_chromium(fitted_run, tmp_path):
    import shutil
    import subprocess

    import cv2

    from egomocap.viz.report import write_report

    import json

    run = tmp_path / "run"  # a copy: this test writes a summary and a still of its own
    shutil.copytree(fitted_run[0], run)
    (run / "fit" / "summary.json").write_text(json.dumps(
        {"method": "full", "scale": 0.5, "wall_s": {"data": 1.0},
         "scale_cues": {"contact": 0.48, "eye": 0.55, "p_at_eye": 0.93},
         "stages": {"data": {"iterations": 3, "final": {"iteration": 2, "total": 1.5, "reprojection": 1.2}}}}))
    (run / "render").mkdir(exist_ok=True)
    cv2.imwrite(str(run / "render" / "overlay_000000.png"), np.full((24, 32, 3), 200, np.uint8))
    (run / "keypoints_tracks.json").write_text(json.dumps(
        {"partner": 4, "rule": "the person plain MediaPipe followed most", "plain_detected": 5,
         "tracks": [{"id": 2, "frames_seen": 3}, {"id": 4, "frames_seen": 5}]}))
    from egomocap.types import Keypoints2D

    T = fitted_run[1]
    Keypoints2D(xyc=np.ones((T, 17, 3)), joint_set="coco17", frame_indices=np.arange(T),
                image_size=(320, 240)).save(run / "keypoints.npz")
    info = write_report(run, extra_markdown="## Methods\n\n| method | W-MPJPE |\n|---|---|\n| `full` | 167 |\n")
    html = (run / "report.html").read_text()
    assert "<h2>Fit</h2>" in html and "<td>0.5</td>" in html and (run / "report.md").exists()
    # the people tracked and the one followed, and why
    assert "id 2 (3 frames), id 4 (5 frames)" in html and "id 4: the person plain MediaPipe followed most" in html
    # Markdown handed in is a real table, not text
    assert "<th>method</th><th>W-MPJPE</th>" in html and "<td><code>full</code></td><td>167</td>" in html
    assert "|---|" not in html
    assert "render/overlay_000000.png" in info["images"] and "<img src='render/overlay_000000.png'" in html
    # the scale's cues drawn on one axis, in their order: the partner's size, S, the camera's height
    assert "from the partner&#x27;s size 0.48" in html and "from the camera&#x27;s height 0.55" in html
    svg = html[html.index("<svg class='scale'"):html.index("</svg>")]
    xs = [float(c.split("cx='")[1].split("'")[0]) for c in svg.split("<circle")[1:]]
    assert xs[0] < xs[2] < xs[1]  # 0.48 < S 0.5 < 0.55
    chromium = shutil.which("chromium")
    if not chromium:
        pytest.skip("needs Debian's chromium (make test installs it: apt-get install chromium)")
    shot = tmp_path / "report.png"
    r = subprocess.run([chromium, "--headless", "--no-sandbox", "--disable-gpu", f"--screenshot={shot}",
                        "--window-size=1000,1400", (run / "report.html").as_uri()],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    img = cv2.imread(str(shot))
    assert img is not None and img.shape[:2] == (1400, 1000)
    assert img.std() > 10  # a page with tables and pictures, not a blank one


def test_side_by_side_render_has_one_panel_per_fit(fitted_run):
    import shutil

    import cv2

    from egomocap.viz.run_render import WORLD_SIZE, render_side_by_side
    from egomocap.types import CameraTrack

    run, T, _, _ = fitted_run
    shutil.copytree(run / "fit", run / "fit_b", dirs_exist_ok=True)
    cams = CameraTrack.load(run / "cameras.npz")
    out = run / "render" / "compare.mp4"
    render_side_by_side(run, ["fit", "fit_b"], out, 10.0, cams.K, (320, 240))
    cap = cv2.VideoCapture(str(out))
    ok, frame = cap.read()
    assert ok and frame.shape[1] == 2 * WORLD_SIZE[0]
    left, right = frame[:, :WORLD_SIZE[0]].astype(int), frame[:, WORLD_SIZE[0]:].astype(int)
    assert np.abs(left - right).mean() < 3  # the same fit twice: the same picture (codec noise aside)
