"""The run folder: fixed output names, stage status, resume.

Layout of a run folder ``DIR``::

    DIR/run.json             effective config, package versions, per-stage status and wall time
    DIR/frames/              kept frames as JPEG, and frames.npz (original indices, times, size)
    DIR/keypoints.npz        2D keypoints of the tracked partner (Keypoints2D)
    DIR/keypoints.png        contact sheet of a few frames with keypoints drawn
    DIR/keypoints_tracks.json, keypoints_tracks.png   the people tracked, one picture each
    DIR/sfm/                 COLMAP database, model and log
    DIR/cameras.npz          per-frame world_from_cam, K, registered flags (CameraTrack)
    DIR/scene.npz, scene.ply scene mesh in the gravity-aligned SfM world (SceneMesh)
    DIR/fit/bodies.npz       fitted bodies (BodySequence), fit/summary.json, fit/loss.png
    DIR/render/, DIR/export/ renders and exports; DIR/eval.json, DIR/report.html, report.md

A stage is *done* when run.json says so **and** its fingerprint (a hash of its config and of its
inputs' fingerprints) is unchanged; otherwise it runs again, and so does everything after it.
Outputs are written atomically and the status is written after them, so a run killed mid-stage
re-runs exactly that stage.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.metadata
import json
import os
import platform
import socket
import sys
import time
from pathlib import Path
from typing import Any, Iterator

from .atomic import read_json, write_json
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

    def person_keypoints_npz(self, track_id: int) -> Path:
        """The keypoints of a person fitted besides the partner (``--people``), by track id."""
        return self.root / f"keypoints_{track_id}.npz"

    def person_bodies_npz(self, track_id: int, fit_dir: str = "fit") -> Path:
        """The fitted bodies of a person besides the partner (``--people``), by track id."""
        return self.root / fit_dir / f"bodies_{track_id}.npz"

    def people(self) -> dict[int, "Keypoints2D"]:
        """The keypoints of the people fitted besides the partner (``--people``; the detect stage's
        ``keypoints_tracks.json: people_fitted``), by track id; empty for the partner alone."""
        from .types import Keypoints2D

        ids = (read_json(self.tracks_json) or {}).get("people_fitted", [])
        return {int(t): Keypoints2D.load(self.require(self.person_keypoints_npz(t), "detect")) for t in ids}

    @property
    def detect_log(self) -> Path:
        """What MediaPipe's native code printed during the detect stage (``native_log``)."""
        return self.root / "detect.log"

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

    @property
    def tracks_json(self) -> Path:
        return self.root / "keypoints_tracks.json"

    @property
    def tracks_png(self) -> Path:
        return self.root / "keypoints_tracks.png"

    @property
    def openpose_dir(self) -> Path:
        return self.root / "openpose"

    @property
    def sfm_report(self) -> Path:
        return self.sfm_dir / "report.json"

    @property
    def render_dir(self) -> Path:
        return self.root / "render"

    @property
    def export_dir(self) -> Path:
        return self.root / "export"

    @property
    def eval_json(self) -> Path:
        return self.root / "eval.json"

    @property
    def report_html(self) -> Path:
        return self.root / "report.html"

    @property
    def report_md(self) -> Path:
        return self.root / "report.md"

    @property
    def lock_file(self) -> Path:
        return self.root / ".lock"

    @property
    def log_file(self) -> Path:
        return self.root / "run.log"

    def log_to_file(self) -> None:
        """Send the ``egomocap`` loggers' lines (every step, INFO and up) to ``run.log`` too,
        replacing the run log of an earlier run folder in this process."""
        import logging

        logger = logging.getLogger("egomocap")
        for h in [h for h in logger.handlers if getattr(h, "egomocap_run_log", False)]:
            logger.removeHandler(h)
            h.close()
        handler = logging.FileHandler(self.log_file)
        handler.egomocap_run_log = True  # type: ignore[attr-defined]
        handler.setLevel(logging.INFO)
        handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
        logger.addHandler(handler)
        logger.setLevel(logging.INFO)

    # -- one process at a time ----------------------------------------------------------------
    @contextlib.contextmanager
    def locked(self) -> Iterator["Workspace"]:
        """Hold the run folder's lock (``.lock``: pid, host, start time, command) while writing.

        A second process on the same folder is refused with a message; a lock whose process is
        gone (same host, pid not alive) is stale and taken over. Re-entrant within one process.
        """
        if getattr(self, "_lock_depth", 0):
            self._lock_depth += 1
            try:
                yield self
            finally:
                self._lock_depth -= 1
            return
        me = {"pid": os.getpid(), "host": socket.gethostname(),
              "started": time.strftime("%Y-%m-%dT%H:%M:%S"), "command": " ".join(sys.argv)}
        for _ in range(3):
            try:
                fd = os.open(self.lock_file, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                holder = _read_lock(self.lock_file)
                if holder is not None and not _stale(holder):
                    raise EgomocapError(
                        f"{self.root}: another egomocap process is using this run folder (pid "
                        f"{holder.get('pid')} on {holder.get('host')}, since {holder.get('started')}); "
                        f"wait for it to finish, or delete {self.lock_file} if it is dead") from None
                with contextlib.suppress(FileNotFoundError):
                    self.lock_file.unlink()  # stale: its process is gone
                continue
            except OSError as e:
                raise EgomocapError(f"{self.lock_file}: cannot create the lock ({e.strerror})") from e
            with os.fdopen(fd, "w") as f:
                json.dump(me, f)
            break
        else:
            raise EgomocapError(f"{self.lock_file}: could not take the run folder's lock")
        self._lock_depth = 1
        self._state = self._read_state()  # what the previous holder wrote
        try:
            yield self
        finally:
            self._lock_depth = 0
            holder = _read_lock(self.lock_file)
            if holder is not None and holder.get("pid") == me["pid"] and holder.get("host") == me["host"]:
                with contextlib.suppress(FileNotFoundError):
                    self.lock_file.unlink()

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

    def outputs(self, stage: str) -> tuple[Path, ...]:
        """The files a stage writes that later stages read."""
        return {"frames": (self.frames_npz,), "detect": (self.keypoints_npz,),
                "sfm": (self.cameras_npz, self.scene_npz), "fit": (self.bodies_npz,)}[stage]

    def is_done(self, stage: str, fp: str) -> bool:
        """run.json says done with this fingerprint, and the stage's outputs are still there."""
        s = self._state["stages"].get(stage, {})
        return (s.get("status") == "done" and s.get("fingerprint") == fp
                and all(p.exists() for p in self.outputs(stage)))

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

    def mark_given(self, stage: str, fp: str) -> None:
        """Record a stage whose files were brought, not made (a synthetic sequence's keypoints)."""
        self._state["stages"][stage] = {"status": "given", "fingerprint": fp}
        self._write_state()

    def mark_failed(self, stage: str, fp: str, message: str) -> None:
        """Record a failed stage (never left 'running'); its outputs are not trusted again."""
        self._state["stages"][stage] = {"status": "failed", "fingerprint": fp, "error": message}
        self._write_state()

    def invalidate(self, stage: str) -> None:
        """Forget a stage's status (``--force STAGE``), so it and its dependants run again."""
        self._state["stages"].pop(stage, None)
        self._write_state()

    def bodies(self, fit_dir: str = "fit"):
        """The fitted bodies of ``fit_dir`` (a BodySequence), refused when the fit did not finish.

        The pipeline's ``fit/`` is only read when run.json does not say its last fit failed or is
        still running; every array must be finite.
        """
        path = self.root / fit_dir / "bodies.npz"
        if not path.exists():
            raise EgomocapError(f"{self.root}: no {fit_dir}/bodies.npz; run the fit first (egomocap fit {self.root})")
        st = self.stage_status("fit") if fit_dir == "fit" else {}
        if st.get("status") in ("failed", "running"):
            why = f": {st['error']}" if st.get("error") else ""
            raise EgomocapError(f"{self.run_json}: the last fit is {st['status']}{why}; "
                                f"re-run 'egomocap fit {self.root}' before using {path.name}")
        return self._finite_bodies(path)

    def people_bodies(self, fit_dir: str = "fit") -> dict[int, Any]:
        """The fitted bodies (BodySequence) of the people fitted besides the partner (``--people``;
        ``FIT_DIR/summary.json: people``), by track id; empty for the partner alone. Read after
        :meth:`bodies`, which refuses an unfinished fit."""
        people = self.fit_summary_of(fit_dir).get("people") or {}
        return {int(t): self._finite_bodies(self.root / fit_dir / v["bodies"]) for t, v in people.items()}

    @staticmethod
    def _finite_bodies(path: Path):
        import numpy as np

        from .types import BodySequence

        if not path.exists():
            raise EgomocapError(f"{path}: not found; re-run the fit")
        b = BodySequence.load(path)
        if not (np.isfinite(b.joints_world).all() and np.isfinite(b.scale)):
            raise EgomocapError(f"{path}: holds non-finite values (a diverged fit); re-run the fit")
        return b

    # -- the stages' outputs, read ------------------------------------------------------------
    def cameras(self):
        """The cameras (CameraTrack); an error naming the stage to run when there are none."""
        from .types import CameraTrack

        return CameraTrack.load(self.require(self.cameras_npz, "sfm"))

    def keypoints(self, required: bool = True):
        """The partner's keypoints (Keypoints2D), or None when not ``required`` and absent."""
        from .types import Keypoints2D

        if not required and not self.keypoints_npz.exists():
            return None
        return Keypoints2D.load(self.require(self.keypoints_npz, "detect"))

    def scene(self):
        """The scene mesh (SceneMesh), or None."""
        from .types import SceneMesh

        return SceneMesh.load(self.scene_npz) if self.scene_npz.exists() else None

    def frames(self):
        """The kept frames' record (Frames), or None (a folder without a video behind it)."""
        from .types import Frames

        return Frames.load(self.frames_npz) if self.frames_npz.exists() else None

    def frame_image(self, frames, t: int) -> Path:
        """The JPEG of kept frame ``t``."""
        return self.frames_dir / str(frames.paths[t])

    def fit_summary_of(self, fit_dir: str = "fit") -> dict[str, Any]:
        """``FIT_DIR/summary.json``, or {} when there is none."""
        return read_json(self.root / fit_dir / "summary.json") or {}

    def require(self, path: Path, stage: str) -> Path:
        """The output file of an earlier stage, or an error naming the stage to run first."""
        if not path.exists():
            raise EgomocapError(f"{self.root}: no {path.name} in the run folder; "
                                f"run the '{stage}' stage first (egomocap {stage} ...)")
        return path


def write_crash_log(run_dir: Path | None, text: str) -> Path:
    """A bug's traceback, appended to ``RUN/run.log`` (or, without a writable run folder, to a
    file in the temporary folder); the path written, for the one line that points at it."""
    import tempfile

    if run_dir is not None:
        try:
            Path(run_dir).mkdir(parents=True, exist_ok=True)
            with open(Path(run_dir) / "run.log", "a") as f:
                f.write(f"{time.strftime('%Y-%m-%dT%H:%M:%S')} internal error\n{text}")
            return Path(run_dir) / "run.log"
        except OSError:
            pass
    fd, path = tempfile.mkstemp(prefix="egomocap-crash-", suffix=".log")
    with open(fd, "w") as f:
        f.write(text)
    return Path(path)


def _read_lock(path: Path) -> dict[str, Any] | None:
    try:
        d = json.loads(path.read_text())
        return d if isinstance(d, dict) else {}
    except FileNotFoundError:
        return None
    except (OSError, json.JSONDecodeError):
        return {}  # being written, or garbage: treated as held by an unknown process


def _stale(holder: dict[str, Any]) -> bool:
    """A lock whose process is known to be gone: same host and no such pid."""
    if holder.get("host") != socket.gethostname() or not isinstance(holder.get("pid"), int):
        return False
    try:
        os.kill(holder["pid"], 0)
    except ProcessLookupError:
        return True
    except PermissionError:
        return False
    return False
