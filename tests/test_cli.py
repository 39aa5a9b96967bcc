import subprocess
import sys

import pytest

from egomocap.cli import main


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "egomocap.cli", *args], capture_output=True, text=True)


def test_missing_video_is_one_line(tmp_path):
    r = _cli("run", "missing.mp4", "--out", str(tmp_path / "x"))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert lines == ["egomocap: error: missing.mp4: file not found"]
    assert not (tmp_path / "x").exists()


def test_corrupt_video_leaves_nothing(tmp_path):
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(b"\x00" * 1000)
    assert main(["run", str(bad), "--out", str(tmp_path / "x")]) == 2
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("cmd", ["run", "demo", "detect", "sfm", "fit", "synth", "bench", "eval",
                                 "render", "export", "report", "batch", "train-prior"])
def test_every_subcommand_has_help(cmd):
    r = _cli(cmd, "--help")
    assert r.returncode == 0, r.stderr
    assert "--help" in r.stdout and len(r.stdout) > 200


def test_fit_on_non_run_folder(tmp_path, capsys):
    assert main(["fit", str(tmp_path)]) == 2
    assert "not a run folder" in capsys.readouterr().err


def test_bad_option_values(tmp_path, video30, capsys):
    assert main(["run", str(video30), "--out", str(tmp_path / "r"), "--method", "magic"]) == 2
    assert "--method magic" in capsys.readouterr().err
    assert main(["run", str(video30), "--out", str(tmp_path / "r"), "--intrinsics", "1,2"]) == 2
    assert "fx,fy,cx,cy" in capsys.readouterr().err


def test_synth_takes_the_wearers_eye_height_or_draws_it(tmp_path, capsys):
    import numpy as np

    assert main(["synth", "-o", str(tmp_path / "a"), "--frames", "4", "--eye-height", "1.7"]) == 0
    assert float(np.load(tmp_path / "a" / "gt.npz")["wearer_eye_height"]) == 1.7
    assert "wearer's eye at 1.70 m" in capsys.readouterr().out
    assert main(["synth", "-o", str(tmp_path / "b"), "--frames", "4", "--eye-height", "170"]) == 2
    assert "--eye-height 170" in capsys.readouterr().err and not (tmp_path / "b").exists()
    assert main(["synth", "-o", str(tmp_path / "c"), "--frames", "4", "--seed", "3"]) == 0
    assert 1.2 < float(np.load(tmp_path / "c" / "gt.npz")["wearer_eye_height"]) < 2.0
    # moving fingers: their truth, and hand points in the keypoints for the fit
    assert main(["synth", "-o", str(tmp_path / "d"), "--frames", "4", "--fingers", "--interaction", "jogging"]) == 0
    assert np.load(tmp_path / "d" / "gt.npz")["hand_pose"].shape == (4, 30, 3)
    assert str(np.load(tmp_path / "d" / "keypoints.npz")["joint_set"]) == "mediapipe33+hands"
    # face landmarks: their truth, and the face in the keypoints where it is turned towards the camera
    assert main(["synth", "-o", str(tmp_path / "e"), "--frames", "4", "--face", "--interaction", "greeting",
                 "--distance", "2.5"]) == 0
    gt, kp = np.load(tmp_path / "e" / "gt.npz"), np.load(tmp_path / "e" / "keypoints.npz")
    assert gt["face_cam"].shape == (4, 51, 3) and kp["face"].shape == (4, 468, 3)
    from egomocap.body.face_landmarks import MEDIAPIPE_68, FITTED

    found = gt["face_found"].astype(bool)
    seen = (kp["face"][..., 2] > 0).sum(1)
    assert found.any() and (seen[found] == len({i for k in FITTED for i in MEDIAPIPE_68[k]})).all() and (seen[~found] == 0).all()


@pytest.mark.slow
def test_fit_dir_writes_a_second_fit_beside_the_pipelines(tmp_path, capsys):
    import numpy as np

    from egomocap.types import BodySequence

    run = tmp_path / "s"
    assert main(["synth", "-o", str(run), "--frames", "4", "--seed", "2"]) == 0
    assert main(["fit", str(run), "--fit-dir", "fit_em", "--method", "em"]) == 0
    assert f"wrote {run / 'fit_em'}: method em" in capsys.readouterr().out
    bodies = BodySequence.load(run / "fit_em" / "bodies.npz")
    assert len(bodies) == 4 and not (run / "fit").exists()
    # the synthetic keypoints carry no face landmarks: no head direction, one NaN per frame
    assert bodies.looks_at_wearer_deg.shape == (4,) and np.isnan(bodies.looks_at_wearer_deg).all()
    assert bodies.head_forward_world.shape == (4, 3)
    assert main(["fit", str(run), "--fit-dir", "fit"]) == 2
    assert "--fit-dir fit: give a new folder name" in capsys.readouterr().err


@pytest.mark.slow
def test_fit_on_a_folder_without_a_video_runs_the_pipelines_fit_stage_on_given_files(tmp_path, capsys):
    import json

    run = tmp_path / "s"
    assert main(["synth", "-o", str(run), "--frames", "4", "--seed", "2"]) == 0
    assert main(["fit", str(run), "--method", "em"]) == 0
    stages = json.loads((run / "run.json").read_text())["stages"]
    assert [stages[s]["status"] for s in ("frames", "detect", "sfm", "fit")] == ["given", "given", "given", "done"]
    mtime = (run / "fit" / "bodies.npz").stat().st_mtime_ns
    assert main(["fit", str(run), "--method", "em"]) == 0  # the same fit again: resumed, not redone
    assert "fit      skipped" in capsys.readouterr().out
    assert (run / "fit" / "bodies.npz").stat().st_mtime_ns == mtime
    (run / "keypoints.npz").touch()  # a given file changed: the fit runs again
    import os
    import time

    os.utime(run / "keypoints.npz", (time.time() + 5, time.time() + 5))
    assert main(["fit", str(run), "--method", "em"]) == 0
    assert (run / "fit" / "bodies.npz").stat().st_mtime_ns != mtime


def test_bench_reads_a_run_config_at_the_pipeline_level_and_dense_overrides_it(tmp_path, capsys):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("sfm: {dense: magic}\n")
    assert main(["bench", "--out", str(tmp_path / "b"), "--config", str(cfg)]) == 2
    assert "sfm.dense = 'magic'" in capsys.readouterr().err  # the file's value was read and checked
    cfg.write_text("fit: {stages: [{name: data, iterations: -1, lr: 0.03}]}\n")
    assert main(["bench", "--out", str(tmp_path / "b"), "--config", str(cfg), "--dense", "none"]) == 2
    assert "iterations must be >= 0" in capsys.readouterr().err
    assert main(["bench", "--out", str(tmp_path / "b"), "--dense", "magic"]) == 2
    assert "--dense" in capsys.readouterr().err
    assert not (tmp_path / "b").exists()
    assert main(["bench", "--out", str(tmp_path / "b"), "--starts", "3"]) == 2  # the pipeline level fits once
    assert "--starts 3: only with --level keypoints" in capsys.readouterr().err
    assert main(["bench", "--out", str(tmp_path / "b"), "--level", "keypoints", "--camera-effects"]) == 2
    assert "--camera-effects: only at the pipeline level" in capsys.readouterr().err
    assert not (tmp_path / "b").exists()
