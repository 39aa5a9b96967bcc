import json
import os
import signal
import subprocess
import sys
import time

import pytest

from egomocap import stages
from egomocap.config import RunConfig
from egomocap.errors import EgomocapError
from egomocap.stages import Inputs, run_stages
from egomocap.types import Frames
from egomocap.workspace import Workspace


def _fake_later_stages(monkeypatch, calls):
    def fake(name):
        def run(ws, cfg, inputs):
            calls.append(name)
            for out in ws.outputs(name):  # what later stages read
                out.parent.mkdir(parents=True, exist_ok=True)
                out.write_text("x")
            return {"ok": 1}
        return run
    for name in ("detect", "sfm", "fit"):
        monkeypatch.setitem(stages.STAGE_FUNCS, name, fake(name))


def test_resume_skips_done_stages_and_reruns_changed(tmp_path, video30, monkeypatch):
    calls = []
    _fake_later_stages(monkeypatch, calls)
    ws = Workspace(tmp_path / "run")
    cfg, inputs = RunConfig(), Inputs(video=video30)
    rep = run_stages(ws, cfg, inputs)
    assert [s for s, r in rep.items() if r["status"] == "done"] == ["frames", "detect", "sfm", "fit"]
    frames = Frames.load(ws.frames_npz)
    assert frames.frame_indices.tolist() == [0, 3, 6, 9, 12, 15, 18, 21, 24, 27]
    calls.clear()
    rep = run_stages(Workspace(ws.root), cfg, inputs)
    assert all(r["status"] == "skipped" for r in rep.values()) and calls == []
    # a fit option changed: only fit re-runs
    cfg.fit.method = "em"
    rep = run_stages(Workspace(ws.root), cfg, inputs)
    assert calls == ["fit"] and rep["sfm"]["status"] == "skipped"
    # --force detect re-runs detect and everything after it, not frames
    calls.clear()
    rep = run_stages(Workspace(ws.root), cfg, inputs, force=("detect",))
    assert calls == ["detect", "sfm", "fit"] and rep["frames"]["status"] == "skipped"
    # COLMAP's thread count changes its speed, not its task: nothing re-runs
    calls.clear()
    cfg.sfm.threads = 1
    rep = run_stages(Workspace(ws.root), cfg, inputs)
    assert calls == [] and rep["sfm"]["status"] == "skipped"
    # a stage whose output file is gone is not done: it and the stages after it run again
    ws.keypoints_npz.unlink()
    rep = run_stages(Workspace(ws.root), cfg, inputs)
    assert calls == ["detect", "sfm", "fit"] and rep["frames"]["status"] == "skipped"
    run = json.loads(ws.run_json.read_text())
    assert run["config"]["fit"]["method"] == "em"
    assert run["versions"]["torch"].startswith("2.13")
    assert run["stages"]["fit"]["status"] == "done" and "wall_s" in run["stages"]["fit"]


def test_failed_stage_is_recorded_and_rerun(tmp_path, video30, monkeypatch):
    calls = []
    _fake_later_stages(monkeypatch, calls)

    def broken(ws, cfg, inputs):
        raise EgomocapError("boom")
    monkeypatch.setitem(stages.STAGE_FUNCS, "sfm", broken)
    ws = Workspace(tmp_path / "run")
    with pytest.raises(EgomocapError, match="boom"):
        run_stages(ws, RunConfig(), Inputs(video=video30))
    assert json.loads(ws.run_json.read_text())["stages"]["sfm"] == {
        "status": "failed", "fingerprint": ws.stage_status("sfm")["fingerprint"], "error": "boom"}
    _fake_later_stages(monkeypatch, calls)
    calls.clear()
    rep = run_stages(Workspace(ws.root), RunConfig(), Inputs(video=video30))
    assert calls == ["sfm", "fit"] and rep["detect"]["status"] == "skipped"


KILL_SCRIPT = r"""
import sys, time
from pathlib import Path
from egomocap import stages
from egomocap.config import RunConfig
from egomocap.workspace import Workspace
def hang(ws, cfg, inputs):
    (ws.root / "detect.partial").write_text("half")
    time.sleep(600)
stages.STAGE_FUNCS["detect"] = hang
stages.run_stages(Workspace(sys.argv[2]), RunConfig(), stages.Inputs(video=Path(sys.argv[1])))
"""


def test_killed_run_resumes_from_last_finished_stage(tmp_path, video30, monkeypatch):
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-c", KILL_SCRIPT, str(video30), str(out)])
    try:
        deadline = time.time() + 120
        while not (out / "detect.partial").exists():
            assert proc.poll() is None and time.time() < deadline, "stage never started"
            time.sleep(0.1)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    finally:
        if proc.poll() is None:
            proc.kill()
    state = json.loads((out / "run.json").read_text())
    assert state["stages"]["frames"]["status"] == "done"
    assert state["stages"]["detect"]["status"] == "running"
    assert not list(out.rglob(".tmp-*")), "a killed run left a temporary file"
    calls = []
    _fake_later_stages(monkeypatch, calls)
    rep = run_stages(Workspace(out), RunConfig(), Inputs(video=video30))
    assert rep["frames"]["status"] == "skipped"
    assert calls == ["detect", "sfm", "fit"]


def test_unwritable_output_folder(tmp_path):
    if os.geteuid() == 0:
        target = tmp_path / "file"  # root can write anywhere: use a path under a regular file
        target.write_text("x")
        with pytest.raises(EgomocapError, match="cannot create the output folder"):
            Workspace(target / "run")
    else:
        ro = tmp_path / "ro"
        ro.mkdir(mode=0o500)
        with pytest.raises(EgomocapError, match="not writable|cannot create"):
            Workspace(ro / "run")
