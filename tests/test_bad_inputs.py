"""Every bad input and fault of the reliability sweep (issue 15) ends in one line naming the file
or option, the documented exit code, and nothing half-written or invented.

Exit codes: 0 done, 2 bad input or usage, 130 interrupted, 1 a bug (traceback in run.log).
"""

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from conftest import make_video, short_fit_yaml
from egomocap import stages
from egomocap.cli import main
from egomocap.errors import EgomocapError, InputError
from egomocap.types import BodySequence, CameraTrack, Keypoints2D
from egomocap.workspace import Workspace


def _cli(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "egomocap.cli", *args], capture_output=True, text=True,
                          timeout=timeout)


def _one_error_line(stderr: str) -> str:
    lines = [ln for ln in stderr.strip().splitlines() if ln.startswith("egomocap:")]
    assert len(lines) == 1, stderr
    assert "Traceback" not in stderr, stderr
    return lines[0]


def _frames_only(tmp_path, n=6, size=(160, 120)):
    video = make_video(tmp_path / "v.mp4", n=n, size=size)
    from egomocap.config import RunConfig
    from egomocap.stages import Inputs, run_stages

    cfg = RunConfig()
    cfg.video.fps = None
    ws = Workspace(tmp_path / "run")
    run_stages(ws, cfg, Inputs(video=video), until="frames")
    return ws, video


# -- 1. invented results ----------------------------------------------------------------------

@pytest.mark.slow
def test_a_video_with_nobody_stops_after_detect_with_the_contact_sheet(tmp_path):
    video = make_video(tmp_path / "empty.mp4", n=12, size=(320, 240))
    r = _cli("run", str(video), "-o", str(tmp_path / "r"), "--fps", "30")
    assert r.returncode == 2
    line = _one_error_line(r.stderr)
    assert "empty.mp4" in line and "found in 0 of 12" in line and "keypoints.png" in line
    state = json.loads((tmp_path / "r" / "run.json").read_text())
    assert state["stages"]["detect"]["status"] == "failed" and "sfm" not in state["stages"]
    assert (tmp_path / "r" / "keypoints.png").exists()  # what was seen
    assert not (tmp_path / "r" / "fit").exists() and not (tmp_path / "r" / "cameras.npz").exists()


def test_all_zero_confidence_keypoints_are_refused_by_name(tmp_path):
    ws, video = _frames_only(tmp_path)
    kp = tmp_path / "zero.npz"
    Keypoints2D(xyc=np.zeros((6, 33, 3)), joint_set="mediapipe33", frame_indices=np.arange(6),
                image_size=(160, 120)).save(kp)
    r = _cli("detect", str(ws.root), "--keypoints", str(kp))
    assert r.returncode == 2
    line = _one_error_line(r.stderr)
    assert "zero.npz" in line and "nobody to fit" in line
    assert not ws.keypoints_npz.exists()


def test_detection_below_the_floor_stops_and_above_it_only_warns(tmp_path, caplog):
    from egomocap.keypoints.stage import check_detection_rate
    from egomocap.types import Frames

    ws, _ = _frames_only(tmp_path, n=10)
    frames = Frames.load(ws.frames_npz)
    found = np.zeros(10, bool)
    found[:2] = True
    with pytest.raises(EgomocapError, match=r"found in 2 of 10 kept frames \(20%, below detect.min_detected 30%\)"):
        check_detection_rate(found, 0.3, "mediapipe", frames, ws)
    found[:5] = True
    with caplog.at_level("WARNING"):
        check_detection_rate(found, 0.3, "mediapipe", frames, ws)
    assert "found in only 5 of 10" in caplog.text
    found[:] = True
    caplog.clear()
    check_detection_rate(found, 0.3, "mediapipe", frames, ws)
    assert caplog.text == ""


# -- 2. one process per run folder ------------------------------------------------------------

@pytest.mark.slow
def test_a_second_process_on_the_same_folder_is_refused_and_a_stale_lock_taken_over(tmp_path):
    ws, video = _frames_only(tmp_path)
    other = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        ws.lock_file.write_text(json.dumps({"pid": other.pid, "host": socket.gethostname(),
                                            "started": "2026-01-01T00:00:00", "command": "egomocap run"}))
        before = ws.run_json.read_text()
        r = _cli("run", str(ws.root))
        assert r.returncode == 2
        line = _one_error_line(r.stderr)
        assert f"pid {other.pid}" in line and "another egomocap process" in line and ".lock" in line
        assert ws.run_json.read_text() == before  # nothing written under the other run
    finally:
        other.kill()
        other.wait()
    # the holder is gone: its lock is stale, taken over and released at the end
    with Workspace(ws.root).locked() as w:
        assert json.loads(w.lock_file.read_text())["pid"] == os.getpid()
    assert not ws.lock_file.exists()


def test_the_lock_is_held_while_a_stage_runs(tmp_path, monkeypatch):
    ws, video = _frames_only(tmp_path)
    seen = {}

    def fake_detect(w, cfg, inputs):
        seen["lock"] = json.loads(w.lock_file.read_text())
        raise EgomocapError("stop here")

    monkeypatch.setitem(stages.STAGE_FUNCS, "detect", fake_detect)
    assert main(["detect", str(ws.root)]) == 2
    assert seen["lock"]["pid"] == os.getpid() and not ws.lock_file.exists()


# -- 3. mixed image sizes ---------------------------------------------------------------------

def test_an_image_folder_of_mixed_sizes_names_the_odd_image(tmp_path):
    folder = tmp_path / "imgs"
    folder.mkdir()
    for i in range(4):
        size = (120, 160) if i != 2 else (100, 200)
        cv2.imwrite(str(folder / f"{i:03d}.png"), np.full((*size, 3), 80, np.uint8))
    r = _cli("run", str(folder), "-o", str(tmp_path / "r"))
    assert r.returncode == 2
    line = _one_error_line(r.stderr)
    assert "002.png" in line and "200x100" in line and "160x120" in line and "one size" in line


# -- 4. a COLMAP model of other images --------------------------------------------------------

class _Cam:
    def __init__(self, w, h):
        self.width, self.height, self.model, self.params = w, h, "PINHOLE", np.array([300.0, 300, w / 2, h / 2])

    def calibration_matrix(self):
        return np.array([[300.0, 0, self.width / 2], [0, 300.0, self.height / 2], [0, 0, 1]])


class _Img:
    has_pose, camera_id = True, 1

    def __init__(self, name):
        self.name = name

    def cam_from_world(self):
        class _P:
            def matrix(self):
                return np.eye(4)[:3]
        return _P()


class _Rec:
    def __init__(self, w, h):
        self.cameras = {1: _Cam(w, h)}
        self.images = {i + 1: _Img(f"img{i:04d}.jpg") for i in range(3)}


def test_a_colmap_model_of_another_size_is_refused_and_the_source_size_is_rescaled():
    from egomocap.scene.cameras import poses_from_model

    names, idx = ["000000.jpg", "000001.jpg", "000002.jpg"], [0, 1, 2]
    with pytest.raises(EgomocapError, match=r"camera is 1280x960 pixels, but the frames are 960x540 or 1920x1080"):
        poses_from_model(_Rec(1280, 960), names, idx, (960, 540), (1920, 1080))
    p = poses_from_model(_Rec(1920, 1080), names, idx, (960, 540), (1920, 1080))  # the source video's size
    assert p.registered.all() and p.K[0, 0] == pytest.approx(150.0)


# -- 5. a truncated video ---------------------------------------------------------------------

@pytest.mark.slow
def test_a_truncated_video_is_an_error_not_a_short_success(tmp_path):
    path = tmp_path / "clip.avi"
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30, (160, 120))
    for i in range(60):
        vw.write(np.full((120, 160, 3), (i * 4) % 256, np.uint8))
    vw.release()
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    r = _cli("run", str(path), "-o", str(tmp_path / "r"), "--all-frames")
    assert r.returncode == 2
    line = _one_error_line(r.stderr)
    assert "clip.avi" in line and "of the 60 the file declares" in line and "--max-frames" in line
    state = json.loads((tmp_path / "r" / "run.json").read_text())
    assert state["stages"]["frames"]["status"] == "failed"


# -- 7. a negative frame rate -----------------------------------------------------------------

def test_a_negative_fps_in_a_config_is_refused_at_once(tmp_path, video30):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("video: {fps: -5}\n")
    r = _cli("run", str(video30), "-o", str(tmp_path / "r"), "--config", str(cfg), timeout=30)
    assert r.returncode == 2
    assert _one_error_line(r.stderr) == f"egomocap: error: {cfg}: video.fps = -5.0: must be positive"
    assert not (tmp_path / "r").exists()


def test_wrong_types_and_values_in_a_config_name_the_key(tmp_path):
    from egomocap.config import RunConfig

    for text, msg in [("fit: {sigma_joint_px: abc}", "config.fit.sigma_joint_px: expected a float, got 'abc'"),
                      ("fit: {method: magic}", "fit.method = 'magic': expected one of em, em+ec, em+et, full"),
                      ("detect: {min_confidence: 3}", "detect.min_confidence = 3.0: expected a fraction"),
                      ("video: {max_frames: 2.5}", "video.max_frames: expected an int"),
                      ("video: 5", "config.video: expected a section"),
                      ("sfm: {matcher: sequentail}", "sfm.matcher = 'sequentail': expected one of")]:
        with pytest.raises(InputError, match=msg.replace("(", r"\(").replace(")", r"\)").replace("+", r"\+")):
            import yaml

            RunConfig.from_dict(yaml.safe_load(text))


# -- 8. Ctrl-C --------------------------------------------------------------------------------

def test_ctrl_c_exits_130_and_says_how_to_resume(tmp_path, video30, monkeypatch, capsys):
    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setitem(stages.STAGE_FUNCS, "frames", interrupted)
    assert main(["run", str(video30), "-o", str(tmp_path / "r")]) == 130
    err = capsys.readouterr().err
    assert "interrupted" in err and "resume" in err
    state = json.loads((tmp_path / "r" / "run.json").read_text())
    assert state["stages"]["frames"]["status"] == "failed"  # not left "running"
    assert not (tmp_path / "r" / ".lock").exists()


@pytest.mark.slow
def test_a_real_sigint_exits_130(tmp_path):
    import signal
    import time

    folder = tmp_path / "imgs"
    folder.mkdir()
    for i in range(400):
        cv2.imwrite(str(folder / f"{i:04d}.png"), np.random.default_rng(i).integers(0, 255, (540, 960, 3), np.uint8))
    p = subprocess.Popen([sys.executable, "-m", "egomocap.cli", "run", str(folder), "-o", str(tmp_path / "r")],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # wait until the frames stage is writing frames: in a loaded suite (session 15) a SIGINT sent
    # after 20 s of waiting for the folder alone was lost (the run went on and exited 2); where
    # it landed is not known (the process may still have been importing)
    for _ in range(1200):
        time.sleep(0.1)
        if (tmp_path / "r" / "frames").exists() and any((tmp_path / "r" / "frames").glob("*.jpg")):
            break
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert "interrupted" in err


# -- 9. NaN keypoints, a diverged fit ---------------------------------------------------------

def test_nan_keypoints_are_refused_by_name(tmp_path):
    ws, _ = _frames_only(tmp_path)
    xyc = np.ones((6, 33, 3)) * 50
    xyc[3, 5, 0] = np.nan
    kp = tmp_path / "nan.npz"
    Keypoints2D(xyc=xyc, joint_set="mediapipe33", frame_indices=np.arange(6), image_size=(160, 120)).save(kp)
    r = _cli("detect", str(ws.root), "--keypoints", str(kp))
    assert r.returncode == 2
    line = _one_error_line(r.stderr)
    assert "nan.npz" in line and "NaN" in line and "frames [3]" in line


def test_bodies_of_a_failed_or_diverged_fit_are_never_read(tmp_path):
    ws = Workspace(tmp_path / "run")
    T = 3
    b = BodySequence(model="anny", params={"transl": np.zeros((T, 3))}, joints_world=np.full((T, 2, 3), np.nan),
                     joints_cam=np.zeros((T, 2, 3)), keypoints_world=np.zeros((T, 2, 3)), joint_set="coco17",
                     scale=1.0, frame_indices=np.arange(T), world_from_cam=np.tile(np.eye(4), (T, 1, 1)))
    b.save(ws.bodies_npz)
    with pytest.raises(EgomocapError, match="non-finite values"):
        ws.bodies()
    ws.mark_failed("fit", "x", "fit diverged")
    with pytest.raises(EgomocapError, match="the last fit is failed: fit diverged"):
        ws.bodies()
    assert main(["export", str(ws.root)]) == 2


# -- 10. usage errors and bugs ----------------------------------------------------------------

def test_a_usage_error_is_one_line_without_a_traceback(tmp_path, video30):
    r = _cli("run", str(video30), "-o", str(tmp_path / "r"), "--fps", "abc")
    assert r.returncode == 2
    line = _one_error_line(r.stderr)
    assert "--fps" in line and "run --help" in line
    assert not (tmp_path / "r").exists()


def test_a_bug_is_one_line_pointing_at_the_traceback_in_run_log(tmp_path, video30, monkeypatch, capsys):
    def bug(*a, **k):
        raise ValueError("something internal")

    monkeypatch.setitem(stages.STAGE_FUNCS, "frames", bug)
    assert main(["run", str(video30), "-o", str(tmp_path / "r")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "internal error: ValueError: something internal" in err[0]
    assert str(tmp_path / "r" / "run.log") in err[0]
    log = (tmp_path / "r" / "run.log").read_text()
    assert "Traceback" in log and "something internal" in log


# -- 11, 12. smaller ones ---------------------------------------------------------------------

def test_max_frames_zero_is_an_option_error_not_a_corrupt_video(tmp_path, video30):
    r = _cli("run", str(video30), "-o", str(tmp_path / "r"), "--max-frames", "0")
    assert r.returncode == 2
    assert _one_error_line(r.stderr) == "egomocap: error: --max-frames 0: must be positive (at least 1)"
    assert not (tmp_path / "r").exists()  # no folder for a rejected flag


def test_a_fit_only_run_that_fails_is_recorded_as_failed(tmp_path):
    ws = Workspace(tmp_path / "run")
    ws.set_config({}, {})
    T = 4
    Keypoints2D(xyc=np.full((T, 33, 3), 50.0), joint_set="mediapipe33", frame_indices=np.arange(T),
                image_size=(160, 120)).save(ws.keypoints_npz)
    CameraTrack(world_from_cam=np.tile(np.eye(4), (T + 1, 1, 1)), K=np.eye(3), registered=np.ones(T + 1, bool),
                frame_indices=np.arange(T + 1), image_size=(160, 120)).save(ws.cameras_npz)
    assert main(["fit", str(ws.root)]) == 2  # 4 keypoint frames, 5 cameras
    state = json.loads(ws.run_json.read_text())
    assert state["stages"]["fit"]["status"] == "failed" and "5" in state["stages"]["fit"]["error"]


def test_run_json_stays_valid_json_with_nan(tmp_path):
    ws = Workspace(tmp_path / "run")
    ws.mark_done("fit", "x", 1.0, {"scale": float("nan"), "cues": [1.0, float("inf")]})
    state = json.loads(ws.run_json.read_text(), parse_constant=lambda c: pytest.fail(f"{c} in run.json"))
    assert state["stages"]["fit"]["info"] == {"scale": None, "cues": [1.0, None]}


def _abort():
    os.abort()


def _raise_input():
    raise InputError("bad.mp4: no frames")


def test_a_native_crash_in_a_child_is_a_clear_error():
    from egomocap.isolate import run_in_child

    with pytest.raises(EgomocapError, match=r"COLMAP crashed \(signal SIGABRT\); see sfm/colmap.log"):
        run_in_child(_abort, what="COLMAP", hint="see sfm/colmap.log")
    with pytest.raises(InputError, match="bad.mp4: no frames"):
        run_in_child(_raise_input)
    assert run_in_child(sum, [1, 2, 3]) == 6


CHILD_SCRIPT = """
import os, sys, time
from egomocap.isolate import run_in_child

def sleeper(path):
    open(path + ".tmp", "w").write(str(os.getpid()))
    os.replace(path + ".tmp", path)
    time.sleep(120)

if __name__ == "__main__":
    run_in_child(sleeper, sys.argv[1])
"""


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] not in ("Z", "X")
    except OSError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_a_child_dies_with_its_parent_killed_by_sigterm(tmp_path):
    """A batch scheduler's SIGTERM to egomocap runs no exit handler: COLMAP's child must not run on."""
    script, pid_file = tmp_path / "parent.py", tmp_path / "child.pid"
    script.write_text(CHILD_SCRIPT)
    parent = subprocess.Popen([sys.executable, str(script), str(pid_file)])
    deadline = time.time() + 60
    while not pid_file.exists() and time.time() < deadline:
        time.sleep(0.1)
    assert pid_file.exists(), "the child never started"
    child = int(pid_file.read_text())
    assert _alive(child)
    parent.send_signal(signal.SIGTERM)
    parent.wait(timeout=30)
    deadline = time.time() + 10
    while _alive(child) and time.time() < deadline:
        time.sleep(0.1)
    if _alive(child):
        os.kill(child, signal.SIGKILL)
        pytest.fail(f"child {child} outlived its parent")


@pytest.mark.slow
def test_blank_black_still_and_half_unmatchable_clips_end_in_a_world_or_one_line(tmp_path, capsys):
    """The camera stage on clips that give it nothing, or little: black frames and a blank wall
    stop with one line; a camera that never moves is a still world, fitted; a pan whose middle
    is noise stops with one line saying how many frames could be related."""
    import torch

    from conftest import shared
    from egomocap.body.anny_body import AnnyBody
    from egomocap.synth.sequence import SynthSpec, make_sequence

    photo = cv2.imread(str(shared("sfm/sacre_coeur") / "02928139_3448003521.jpg"))
    T, W, H = 20, 640, 360
    make_sequence(SynthSpec(interaction="touring", distance=2.5, frames=T, seed=3),
                  AnnyBody(torch.float32)).keypoints.save(tmp_path / "keypoints.npz")
    tex = cv2.resize(photo, (2 * W, 2 * H))
    noise = np.random.default_rng(0).integers(0, 255, (H, W, 3), dtype=np.uint8)
    clips = {"black": [np.zeros((H, W, 3), np.uint8)] * T, "blank_wall": [np.full((H, W, 3), 180, np.uint8)] * T,
             "still": [tex[:H, :W].copy()] * T,
             "pan_noisy_middle": [noise if 7 <= t < 13 else tex[:H, 4 * t:4 * t + W].copy() for t in range(T)]}
    for name, frames in clips.items():
        vw = cv2.VideoWriter(str(tmp_path / f"{name}.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), 10, (W, H))
        for f in frames:
            vw.write(f)
        vw.release()
    (tmp_path / "short_fit.yaml").write_text(short_fit_yaml())  # the still world is fitted, not scored
    rc = {name: main(["run", str(tmp_path / f"{name}.mp4"), "-o", str(tmp_path / f"run_{name}"),
                      "--keypoints", str(tmp_path / "keypoints.npz"), "--dense", "none",
                      "--config", str(tmp_path / "short_fit.yaml")]) for name in clips}
    err = capsys.readouterr().err
    assert rc == {"black": 2, "blank_wall": 2, "still": 0, "pan_noisy_middle": 2}
    lines = [line for line in err.splitlines() if line.startswith("egomocap: error:")]
    assert len(lines) == 3 and "Traceback" not in err
    assert "could not reconstruct any model" in lines[0] and "run_black" in lines[0]
    assert "only 7 of 20 frames could be related by rotations" in lines[2]
    still = CameraTrack.load(tmp_path / "run_still" / "cameras.npz")
    assert set(still.pose_source.tolist()) == {"static"}
    assert (tmp_path / "run_still" / "fit" / "bodies.npz").exists()
