"""Thread caps: torch, OpenCV, the OpenMP/BLAS runtimes of child processes, and COLMAP."""

import os
import subprocess
import sys

import pytest

from egomocap.errors import InputError
from egomocap.threads import budget, colmap_threads


def test_threads_flag_caps_torch_opencv_children_and_colmap():
    code = ("import sys, torch, cv2; from egomocap.cli import main; from egomocap import threads; "
            "rc = main(['--threads', '1', 'run', '/nonexistent.mp4', '-o', '/tmp/x']); "
            "import os; print(rc, torch.get_num_threads(), cv2.getNumThreads(), os.environ['OMP_NUM_THREADS'], "
            "threads.colmap_threads(-1), threads.colmap_threads(4))")
    env = {k: v for k, v in os.environ.items() if k not in ("EGOMOCAP_THREADS", "OMP_NUM_THREADS")}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert out.stdout.split() == ["2", "1", "1", "1", "1", "4"], out.stdout + out.stderr


def test_the_command_line_shortens_openmp_spinning_unless_the_user_chose_a_wait_policy():
    code = "import egomocap.cli, os; print(os.environ.get('GOMP_SPINCOUNT'))"
    env = {k: v for k, v in os.environ.items() if k not in ("OMP_WAIT_POLICY", "GOMP_SPINCOUNT")}
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                          timeout=60).stdout.strip() == "3000"
    env["OMP_WAIT_POLICY"] = "ACTIVE"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                          timeout=60).stdout.strip() == "None"


def test_colmap_takes_all_cores_without_a_cap_and_a_bad_cap_is_named(monkeypatch):
    monkeypatch.delenv("EGOMOCAP_THREADS", raising=False)
    assert budget() is None and colmap_threads(-1) == -1
    monkeypatch.setenv("EGOMOCAP_THREADS", "two")
    with pytest.raises(InputError, match="EGOMOCAP_THREADS=two: expected a whole number"):
        budget()
