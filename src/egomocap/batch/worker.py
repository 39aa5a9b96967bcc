"""One clip of a batch, as a worker runs it: ``egomocap run`` into ``OUT/<name>/`` in this process.

:func:`run_clip` is what a Ray task executes (and what ``--jobs 1`` without Ray would). It never
raises for a clip's own failure: it returns a record with the one-line error, so one bad clip
cannot stop the others. A worker that dies (killed, out of memory) returns nothing; the driver
records that, and the stages the clip had finished stay done in its run folder for the next run.
"""

from __future__ import annotations

import logging
import os
import socket
import time
import traceback
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

THUMBNAIL = "thumbnail.jpg"  # RUN/thumbnail.jpg: one overlay frame, for batch.html


def prepare(clip: dict[str, Any]):
    """The clip's config and inputs, checked, exactly as ``egomocap run`` with its options builds
    them (:func:`egomocap.run_options.build_config`)."""
    from ..run_options import build_config, check_source_fps
    from ..stages import Inputs

    origin = clip.get("origin") or ""
    named = (lambda name: f"{origin}, {name}") if origin else None
    opts = dict(clip["options"])
    inputs = Inputs(video=Path(clip["video"]), keypoints=opts.pop("keypoints", None),
                    colmap_model=_path(opts.pop("colmap_model", None)),
                    scene_mesh=_path(opts.pop("scene_mesh", None)), source_fps=opts.pop("source_fps", None),
                    trajectory=_path(opts.pop("trajectory", None)))
    check_source_fps(inputs.source_fps, named("source_fps") if named else "source_fps")
    config = _path(opts.pop("config", None))
    cfg = build_config(config, named=named, **opts)
    return cfg, inputs


def _path(v):
    return None if v is None else Path(v)


def run_clip(clip: dict[str, Any], run_dir: str, threads: int | None, sentinel: str | None = None) -> dict[str, Any]:
    """Run (or resume) one clip; a record of how it ended: status ``done`` or ``failed``,
    the error line, the stage it failed in, wall time, host and pid."""
    from ..errors import EgomocapError
    from ..threads import use_threads

    t0 = time.perf_counter()
    record: dict[str, Any] = {"host": socket.gethostname(), "pid": os.getpid()}
    run = Path(run_dir)
    try:
        if sentinel is not None and not Path(sentinel).exists():
            raise EgomocapError(f"{run.parent}: not visible from worker {socket.gethostname()}; a batch on a "
                                "cluster needs its --out folder (and the videos) on storage every node mounts "
                                "at the same path (docs/batch.md)")
        use_threads(threads)
        from ..io.video import probe
        from ..stages import run_stages
        from ..workspace import Workspace

        cfg, inputs = prepare(clip)
        probe(inputs.video)  # a bad video fails here, before its run folder is written
        ws = Workspace(run)
        ws.log_to_file()
        with ws.locked():
            report = run_stages(ws, cfg, inputs)
        record.update(status="done", stages={k: v["status"] for k, v in report.items()})
        try:
            from ..viz.report import write_report

            write_thumbnail(run)
            write_report(run)
        except Exception as e:  # noqa: BLE001 - a picture is not worth failing a clip for
            log.warning("%s: no thumbnail or report (%s: %s)", run, type(e).__name__, e)
    except EgomocapError as e:
        record.update(status="failed", error=str(e), stage=_failed_stage(run))
    except Exception as e:  # noqa: BLE001 - a bug: one line in the batch, the traceback in run.log
        from ..workspace import write_crash_log

        where = write_crash_log(run, traceback.format_exc())
        record.update(status="failed", stage=_failed_stage(run),
                      error=f"internal error: {type(e).__name__}: {e} (a bug; the traceback is in {where})")
    record["wall_s"] = round(time.perf_counter() - t0, 2)
    return record


def _failed_stage(run: Path) -> str | None:
    from ..atomic import read_json

    stages = (read_json(run / "run.json") or {}).get("stages", {})
    return next((s for s, st in stages.items() if st.get("status") == "failed"), None)


def write_thumbnail(run: Path, width: int = 320) -> Path:
    """``RUN/thumbnail.jpg``: the fitted body over the middle detected frame, ``width`` pixels wide."""
    import cv2
    import numpy as np

    from ..projection import lens_maps
    from ..viz.render import Renderer
    from ..viz.run_render import body_vertices, overlay_frame
    from ..workspace import Workspace

    ws = Workspace(run)
    bodies, cams, frames = ws.bodies(), ws.cameras(), ws.frames()
    seen = np.flatnonzero(~bodies.filled) if bodies.filled is not None else np.arange(len(bodies))
    t = int(seen[len(seen) // 2]) if len(seen) else len(bodies) // 2
    verts, faces = body_vertices(bodies.select(slice(t, t + 1)))
    W, H = (int(v) for v in cams.image_size)
    r = Renderer(W, H)
    try:
        img = overlay_frame(ws, frames, t, verts[0], faces, cams.K, r, lens=lens_maps(cams.K, (W, H), cams.dist))
    finally:
        r.release()
    img = cv2.resize(img, (width, max(1, round(H * width / W))), interpolation=cv2.INTER_AREA)
    path = run / THUMBNAIL
    cv2.imwrite(str(path), img, [cv2.IMWRITE_JPEG_QUALITY, 85])
    return path
