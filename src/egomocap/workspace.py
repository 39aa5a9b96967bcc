"""The run folder: fixed output names, stage status, resume.

Layout of a run folder ``DIR``::

    DIR/run.json             effective config, package versions, per-stage status and wall time
    DIR/frames/              kept frames as JPEG, and frames.npz (original indices, times, size)
    DIR/keypoints.npz        2D keypoints of the tracked partner (Keypoints2D)
    DIR/keypoints.png        contact sheet of a few frames with keypoints drawn
    DIR/sfm/                 COLMAP database, model and log
    DIR/cameras.npz          per-frame world_from_cam, K, registered flags (CameraTrack)
    DIR/scene.npz, scene.ply scene mesh in the gravity-aligned SfM world (SceneMesh)
    DIR/fit/bodies.npz       fitted bodies (BodySequence), fit/summary.json, fit/loss.png

A stage is *done* when run.json says so **and** its fingerprint (a hash of its config and of its
inputs' fingerprints) is unchanged; otherwise it runs again, and so does everything after it.
Outputs are written atomically and the status is written after them, so a run killed mid-stage
re-runs exactly that stage.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import json
import os
import platform
import time
from pathlib import Path
from typing import Any

from .atomic import write_json
from .errors import EgomocapError

STAGES = ("frames", "detect", "sfm", "fit")
VERSIONED_PACKAGES = ("egomocap", "torch", "numpy", "mediapipe", "pycolmap", "anny", "trimesh",
                      "roma", "scipy", "opencv-python-headless", "smplx")


def fingerprint(*parts: Any) -> str:
    """Stable short hash of JSON-serialisable parts."""
    blob = json.dumps(parts, sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


def file_fingerprint(path: str | Path) -> str:
    """Fingerprint of an input file or folder by name, size and modification time."""
    path = Path(path)
    if path.is_dir():
        entries = sorted((p.name, p.stat().st_size, int(p.stat().st_mtime)) for p in path.iterdir()
                         if p.is_file())
        return fingerprint(str(path.resolve()), entries)
    st = path.stat()
    return fingerprint(str(path.resolve()), st.st_size, int(st.st_mtime))


def package_versions() -> dict[str, str | None]:
    out: dict[str, str | None] = {"python": platform.python_version()}
    for name in VERSIONED_PACKAGES:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = None
    return out


class Workspace:
    """A run folder. Creating one checks that the folder can be written to."""

    def __init__(self, root: str | Path):
        self.root = Path(root)
        try:
            self.root.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise EgomocapError(f"{self.root}: cannot create the output folder ({e.strerror})") from e
        if not os.access(self.root, os.W_OK | os.X_OK):
            raise EgomocapError(f"{self.root}: output folder is not writable")
        self._state = self._read_state()

    # -- fixed output names -------------------------------------------------------------------
    @property
    def run_json(self) -> Path:
        return self.root / "run.json"

    @property
    def frames_dir(self) -> Path:
        return self.root / "frames"

    @property
    def frames_npz(self) -> Path:
        return self.frames_dir / "frames.npz"

    @property
    def keypoints_npz(self) -> Path:
        return self.root / "keypoints.npz"

    @property
    def keypoints_png(self) -> Path:
        return self.root / "keypoints.png"

    @property
    def sfm_dir(self) -> Path:
        return self.root / "sfm"

    @property
    def cameras_npz(self) -> Path:
        return self.root / "cameras.npz"

    @property
    def scene_npz(self) -> Path:
        return self.root / "scene.npz"

    @property
    def scene_ply(self) -> Path:
        return self.root / "scene.ply"

    @property
    def fit_dir(self) -> Path:
        return self.root / "fit"

    @property
    def bodies_npz(self) -> Path:
        return self.fit_dir / "bodies.npz"

    @property
    def fit_summary(self) -> Path:
        return self.fit_dir / "summary.json"

    # -- stage status -------------------------------------------------------------------------
    def _read_state(self) -> dict[str, Any]:
        if not self.run_json.exists():
            return {"stages": {}}
        try:
            state = json.loads(self.run_json.read_text())
        except (OSError, json.JSONDecodeError) as e:
            raise EgomocapError(f"{self.run_json}: unreadable run status ({e}); "
                                "delete it to start the run again") from e
        state.setdefault("stages", {})
        return state

    def _write_state(self) -> None:
        self._state["versions"] = package_versions()
        self._state["updated"] = time.strftime("%Y-%m-%dT%H:%M:%S")
        write_json(self.run_json, self._state)

    def stage_status(self, stage: str) -> dict[str, Any]:
        return dict(self._state["stages"].get(stage, {}))

    def is_done(self, stage: str, fp: str) -> bool:
        s = self._state["stages"].get(stage, {})
        return s.get("status") == "done" and s.get("fingerprint") == fp

    def set_config(self, config: dict[str, Any], inputs: dict[str, Any]) -> None:
        self._state["config"] = config
        self._state["inputs"] = inputs
        self._write_state()

    @property
    def saved_config(self) -> dict[str, Any] | None:
        return self._state.get("config")

    @property
    def saved_inputs(self) -> dict[str, Any] | None:
        return self._state.get("inputs")

    def mark_running(self, stage: str, fp: str) -> None:
        self._state["stages"][stage] = {"status": "running", "fingerprint": fp,
                                        "started": time.strftime("%Y-%m-%dT%H:%M:%S")}
        self._write_state()

    def mark_done(self, stage: str, fp: str, wall_s: float, info: dict[str, Any] | None = None) -> None:
        self._state["stages"][stage] = {"status": "done", "fingerprint": fp,
                                        "wall_s": round(wall_s, 3), "info": info or {}}
        self._write_state()

    def mark_failed(self, stage: str, fp: str, message: str) -> None:
        self._state["stages"][stage] = {"status": "failed", "fingerprint": fp, "error": message}
        self._write_state()

    def invalidate(self, stage: str) -> None:
        """Forget a stage's status (``--force STAGE``), so it and its dependants run again."""
        self._state["stages"].pop(stage, None)
        self._write_state()

    def require(self, path: Path, stage: str) -> Path:
        """The output file of an earlier stage, or an error naming the stage to run first."""
        if not path.exists():
            raise EgomocapError(f"{self.root}: no {path.name} in the run folder; "
                                f"run the '{stage}' stage first (egomocap {stage} ...)")
        return path
