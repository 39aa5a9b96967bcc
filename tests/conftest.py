import os
from pathlib import Path

import cv2
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = ROOT.parent / "shared" / "data"
# anny fills a cache on its first model build (about 25 s); keep it in one stable place.
os.environ.setdefault("ANNY_CACHE_DIR", str(ROOT / ".cache" / "anny"))
# the suite runs on two workers (the Makefile's ``-n 2``) beside each other's torch and COLMAP:
# OpenMP threads that wait sleep soon rather than spin (egomocap.threads), set before torch loads
from egomocap.threads import RUNTIME_ENV, short_spins  # noqa: E402

short_spins()
# and each worker's torch, OpenMP, BLAS and OpenCV get its share of the cores, in this process and
# those it starts (COLMAP keeps its own pool: its threads do not spin): two workers at two torch
# threads each on 2 cores ran two fits 22% slower than at one each (docs/decisions.md, *The
# test suite's time*)
_WORKERS = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "0"))
if _WORKERS > 1 and "OMP_NUM_THREADS" not in os.environ:
    _SHARE = str(max(1, (os.cpu_count() or 1) // _WORKERS))
    for _key in RUNTIME_ENV:
        os.environ[_key] = _SHARE
    cv2.setNumThreads(int(_SHARE))


def shared(rel: str) -> Path:
    """Path under ../shared/data, or skip the test when that material is absent."""
    p = SHARED_DATA / rel
    if not p.exists():
        pytest.skip(f"needs ../shared/data/{rel} (absent in this checkout)")
    return p


def make_video(path: Path, n: int = 30, fps: float = 30.0, size=(160, 120)) -> Path:
    """A video whose frame i shows the number i as a grey level, so decoding can be checked."""
    w, h = size
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
    assert vw.isOpened()
    for i in range(n):
        img = np.full((h, w, 3), (i * 8) % 256, np.uint8)
        vw.write(img)
    vw.release()
    return path


@pytest.fixture
def video30(tmp_path) -> Path:
    return make_video(tmp_path / "clip.mp4")


SHORT_FIT_DIVISOR = 5


def short_fit_stages() -> list:
    """The default schedule (the paper's three stages, same weights and rates) with a fifth of
    the iterations: for tests of what runs around the fit (batch, the bench's cache, bad
    inputs), not of its accuracy, which the fitting tests measure at the full schedule."""
    import dataclasses

    from egomocap.config import FitConfig

    return [dataclasses.replace(s, iterations=s.iterations // SHORT_FIT_DIVISOR) for s in FitConfig().stages]


def short_fit():
    """The default fit config with :func:`short_fit_stages`, and a fifth of the fingers', the
    face's and the 3D bones' iterations too."""
    from egomocap.config import FitConfig

    cfg = FitConfig(stages=short_fit_stages())
    for k in ("finger_iterations", "face_iterations", "pose3d_iterations"):
        setattr(cfg, k, getattr(cfg, k) // SHORT_FIT_DIVISOR)
    return cfg


def short_fit_yaml(extra: str = "") -> str:
    """A run config (YAML) with :func:`short_fit`'s iterations, and ``extra`` sections appended."""
    import dataclasses

    import yaml

    return yaml.safe_dump({"fit": dataclasses.asdict(short_fit())}) + extra
