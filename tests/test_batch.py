"""egomocap batch: clips from inputs and manifests, the plan, and whole batches on local Ray."""

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from egomocap.batch.clips import collect
from egomocap.batch.runner import Plan
from egomocap.cli import main
from egomocap.errors import InputError

from conftest import make_video, short_fit_yaml


def test_folders_globs_and_files_become_clips_with_unique_names(tmp_path):
    for d in ("a", "b"):
        (tmp_path / d).mkdir()
        make_video(tmp_path / d / "clip.mp4", n=3)
    make_video(tmp_path / "a" / "other.mov", n=3)
    frames = tmp_path / "frames"
    frames.mkdir()
    (frames / "000000.jpg").write_bytes(b"")
    clips = collect([str(tmp_path / "a"), str(tmp_path / "*" / "clip.mp4"), str(frames)])
    names = {c.name: c.video for c in clips}
    # a/clip.mp4 named twice (folder and glob) is one clip; two clip.mp4 get their folders' names
    assert sorted(names) == ["a-clip", "b-clip", "frames", "other"]
    assert names["b-clip"] == (tmp_path / "b" / "clip.mp4").absolute()
    assert names["frames"] == frames.absolute()
    with pytest.raises(InputError, match="no file matches"):
        collect([str(tmp_path / "*.avi")])
    with pytest.raises(InputError, match="missing.mp4: no such file"):
        collect([str(tmp_path / "missing.mp4")])


def test_a_csv_manifest_gives_each_clip_its_typed_options(tmp_path):
    (tmp_path / "v").mkdir()
    m = tmp_path / "clips.csv"
    m.write_text("video,name,wearer_height,person,max_frames,intrinsics,config\n"
                 "v/one.mp4,first,1.72,2,40,\"500,500,320,240\",cfg.yaml\n"
                 "v/two.mp4,,,,,,\n")
    one, two = collect([str(m)])
    assert (one.name, one.video) == ("first", (tmp_path / "v" / "one.mp4").absolute())
    assert one.options == {"wearer_height": 1.72, "person": 2, "max_frames": 40, "intrinsics": "500,500,320,240",
                           "config": str((tmp_path / "cfg.yaml").absolute())}
    assert (two.name, two.options) == ("two", {})


def test_a_yaml_manifest_and_its_errors_name_the_file_row_and_column(tmp_path):
    m = tmp_path / "clips.yaml"
    m.write_text("clips:\n  - {video: a.mp4, partner_height: 1.8, method: em}\n")
    (clip,) = collect([str(m)])
    assert clip.options == {"partner_height": 1.8, "method": "em"}
    m.write_text("- {video: a.mp4, wearer_height: tall}\n")
    with pytest.raises(InputError, match=r"clips.yaml: row 1, wearer_height: expected a number, got 'tall'"):
        collect([str(m)])
    m.write_text("- {video: a.mp4, wearer_hieght: 1.7}\n")
    with pytest.raises(InputError, match=r"row 1: unknown column 'wearer_hieght'"):
        collect([str(m)])
    m.write_text("- {name: x}\n")
    with pytest.raises(InputError, match="row 1: no 'video' column"):
        collect([str(m)])


def test_the_plan_fills_the_cores_without_oversubscribing_them(monkeypatch):
    import egomocap.batch.runner as runner

    monkeypatch.setattr(runner, "local_cores", lambda: 8)
    assert (Plan().sized(20).jobs, Plan().sized(20).threads) == (8, 1)
    assert (Plan().sized(2).jobs, Plan().sized(2).threads) == (2, 4)  # fewer clips than cores: more threads each
    assert (Plan(jobs=2).sized(20).jobs, Plan(jobs=2).sized(20).threads) == (2, 4)
    assert (Plan(threads=3).sized(20).jobs, Plan(threads=3).sized(20).threads) == (2, 3)
    assert Plan(address="auto").sized(50).jobs == 50
    with pytest.raises(InputError, match="--jobs 0"):
        Plan(jobs=0)


def test_a_bad_manifest_option_fails_that_clip_alone_before_any_task(tmp_path, capsys):
    good = make_video(tmp_path / "good.mp4", n=3)
    m = tmp_path / "clips.csv"
    m.write_text(f"video,method\n{good},magic\n")
    assert main(["batch", str(m), "-o", str(tmp_path / "out")]) == 2
    rows = list(csv.DictReader(open(tmp_path / "out" / "batch.csv")))
    assert [(r["clip"], r["status"]) for r in rows] == [("good", "failed")]
    assert rows[0]["error"] == "%s: row 1, method magic: expected one of em, em+ec, em+et, full" % m
    assert not (tmp_path / "out" / "good").exists()  # nothing written for it


# -- whole batches on local Ray -------------------------------------------------------------

@pytest.fixture(scope="module")
def clips(tmp_path_factory):
    """Two short rendered clips (image folders at 10 fps) and a corrupt video, in a CSV manifest."""
    from egomocap.synth.run_folder import write_synthetic_run
    from egomocap.synth.sequence import SynthSpec

    root = tmp_path_factory.mktemp("batch")
    for i in (1, 2):
        write_synthetic_run(root / f"s{i}", SynthSpec(interaction="touring", distance=2.5, frames=12,
                                                      scene_scale=0.5, seed=6 + i), render=True)
    (root / "broken.mp4").write_text("not a video\n")
    # the dense scene is not what these tests check: the ground's height field keeps them fast
    # the fit's accuracy neither: a fifth of its iterations
    (root / "config.yaml").write_text(short_fit_yaml("sfm:\n  dense: none\n"))
    m = root / "clips.csv"
    m.write_text("video,name,source_fps,wearer_height\ns1/rgb,walk1,10,\ns2/rgb,walk2,10,1.75\nbroken.mp4,,,\n")
    return root


def _stages(run: Path) -> dict:
    return json.loads((run / "run.json").read_text())["stages"]


@pytest.mark.slow
def test_batch_on_two_ray_workers_is_resumable_and_isolates_failures(clips, capsys):
    out = clips / "out"
    assert main(["batch", str(clips / "clips.csv"), "-o", str(out), "-c", str(clips / "config.yaml"), "--jobs", "2"]) == 2  # one clip failed
    rows = {r["clip"]: r for r in csv.DictReader(open(out / "batch.csv"))}
    assert set(rows) == {"walk1", "walk2", "broken"}
    for name in ("walk1", "walk2"):
        r = rows[name]
        assert (r["status"], r["action"], r["error"]) == ("done", "ran", "")
        assert int(r["frames"]) == 12 and float(r["detection_rate"]) == 1.0 and float(r["registration_rate"]) == 1.0
        assert float(r["scale"]) > 0 and float(r["fit_s"]) > 0 and r["thumbnail"] == f"{name}/thumbnail.jpg"
        assert (out / name / "fit" / "bodies.npz").exists() and (out / name / "thumbnail.jpg").stat().st_size > 1000
    assert rows["broken"]["status"] == "failed"
    assert "broken.mp4: no frame could be decoded" in rows["broken"]["error"]
    html = (out / "batch.html").read_text()
    assert "walk1/thumbnail.jpg" in html and "no frame could be decoded" in html
    assert "2 done, 1 failed" in capsys.readouterr().out

    # the same command again: nothing new
    before = {n: _stages(out / n) for n in ("walk1", "walk2")}
    mtimes = {n: (out / n / "fit" / "bodies.npz").stat().st_mtime_ns for n in ("walk1", "walk2")}
    assert main(["batch", str(clips / "clips.csv"), "-o", str(out), "-c", str(clips / "config.yaml"), "--jobs", "2"]) == 2
    assert "nothing to run" in capsys.readouterr().out
    assert {n: _stages(out / n) for n in before} == before
    assert {n: (out / n / "fit" / "bodies.npz").stat().st_mtime_ns for n in mtimes} == mtimes
    rows = {r["clip"]: r for r in csv.DictReader(open(out / "batch.csv"))}
    assert [rows[n]["action"] for n in ("walk1", "walk2", "broken")] == ["skipped", "skipped", "kept"]

    # one run's fit deleted: only that fit runs again
    import shutil

    shutil.rmtree(out / "walk1" / "fit")
    assert main(["batch", str(clips / "clips.csv"), "-o", str(out), "-c", str(clips / "config.yaml")]) == 2
    after = _stages(out / "walk1")
    for stage in ("frames", "detect", "sfm"):
        assert after[stage] == before["walk1"][stage]
    assert after["fit"]["status"] == "done" and (out / "walk1" / "fit" / "bodies.npz").exists()
    assert _stages(out / "walk2") == before["walk2"]
    assert (out / "walk2" / "fit" / "bodies.npz").stat().st_mtime_ns == mtimes["walk2"]


@pytest.mark.slow
def test_a_killed_worker_loses_nothing_finished_and_the_clip_completes_next_run(clips, tmp_path):
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "egomocap.cli", "batch", str(clips / "s1" / "rgb"), "-o", str(out), "-c", str(clips / "config.yaml")]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    driver = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    run = out / "rgb"
    deadline = time.time() + 240
    while time.time() < deadline:  # kill the worker once the cameras are done and the fit runs
        try:
            if _stages(run).get("fit", {}).get("status") == "running":
                break
        except (OSError, ValueError, KeyError):
            pass
        time.sleep(0.2)
    else:
        driver.kill()
        pytest.fail("the clip never reached the fit stage")
    worker = json.loads((run / ".lock").read_text())["pid"]
    assert worker != driver.pid
    os.kill(worker, signal.SIGKILL)
    text, _ = driver.communicate(timeout=120)
    assert driver.returncode == 2, text
    row = next(csv.DictReader(open(out / "batch.csv")))
    assert row["status"] == "interrupted" and "worker process died" in row["error"]
    st = _stages(run)
    assert st["detect"]["status"] == "done" and st["sfm"]["status"] == "done"
    assert st.get("fit", {}).get("status") != "done" and not (run / "fit" / "bodies.npz").exists()
    before = {k: st[k] for k in ("detect", "sfm")}
    cameras = (run / "cameras.npz").stat().st_mtime_ns

    rerun = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert rerun.returncode == 0, rerun.stdout + rerun.stderr
    st = _stages(run)
    assert {k: st[k] for k in ("detect", "sfm")} == before  # not redone
    assert (run / "cameras.npz").stat().st_mtime_ns == cameras
    assert st["fit"]["status"] == "done" and (run / "fit" / "bodies.npz").exists()
    assert next(csv.DictReader(open(out / "batch.csv")))["status"] == "done"
