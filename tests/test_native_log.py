"""Native libraries' stderr lines into a file; Python's own stderr stays on the terminal."""

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"


def test_native_lines_go_to_the_file_and_python_lines_stay(tmp_path):
    log = tmp_path / "run" / "detect.log"
    script = textwrap.dedent(f"""
        import logging, os, sys
        sys.path.insert(0, {str(SRC)!r})
        from pathlib import Path
        from egomocap.native_log import native_stderr_to
        logging.basicConfig(level=logging.INFO, format="%(message)s")
        logging.info("python before")
        with native_stderr_to(Path({str(log)!r})):
            os.write(2, b"native line\\n")      # what C++ code does
            logging.warning("python inside")   # our warnings stay on the terminal
            print("print inside", file=sys.stderr)
            os.system("echo child native >&2")  # a child process inherits descriptor 2
        os.write(2, b"native after\\n")
        logging.info("python after")
    """)
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stderr.splitlines() == ["python before", "python inside", "print inside", "native after", "python after"]
    assert log.read_text().splitlines() == ["native line", "child native"]


@pytest.mark.slow
def test_mediapipes_own_lines_leave_the_terminal(tmp_path):
    """MediaPipe's graphs print TensorFlow Lite and absl lines that no setting quiets."""
    log = tmp_path / "detect.log"
    script = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(SRC)!r})
        from pathlib import Path
        import numpy as np
        from egomocap.native_log import native_stderr_to
        with native_stderr_to(Path({str(log)!r})):
            from egomocap.keypoints.mediapipe_detector import MediaPipeDetector
            with MediaPipeDetector() as det:
                det.holistic(np.zeros((128, 128, 3), np.uint8))
        print("done", file=sys.stderr)
    """)
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stderr.strip() == "done"
    assert "TensorFlow Lite" in log.read_text()


def test_native_stdout_lines_go_to_the_file_too_when_asked(tmp_path):
    """LAPACK's error lines ("On entry to DLASCLS parameter number 4 had an illegal value", from
    OpenCV's ray bundle adjuster on a degenerate clip) come through C's printf, on descriptor 1."""
    log = tmp_path / "sfm" / "rotation.log"
    script = textwrap.dedent(f"""
        import ctypes, os, sys
        sys.path.insert(0, {str(SRC)!r})
        from pathlib import Path
        from egomocap.native_log import native_stderr_to
        libc = ctypes.CDLL(None)
        print("python before", flush=True)
        with native_stderr_to(Path({str(log)!r}), stdout=True):
            libc.printf(b"native printf\\n")    # buffered by C, flushed before the swap back
            os.write(1, b"native write\\n")
            print("python inside")
            os.write(2, b"native stderr\\n")
        print("python after")
    """)
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines() == ["python before", "python inside", "python after"]
    assert sorted(log.read_text().splitlines()) == ["native printf", "native stderr", "native write"]
