"""The camera stage on a long rendered clip, mapped in one piece and in chunks (issue 16, deliverable 7).

    python benchmarks/long_clip.py --out DIR [--frames 600 1200] [--chunks 0 300] [--dense none]

The wearer walks round a standing partner at 0.6 m/s, loop after loop (``synth/wearer.py``:
``orbiting``), rendered once for the largest ``--frames`` (640x360, 10 fps, seed 320); each row
keeps the first N frames, detects once per N, then runs the sfm stage in a process of its own
with ``sfm.chunk_frames`` set to each ``--chunks`` value (0: one piece) and prints the stage's
time and its steps, the chunks, the frames registered, the camera error against the truth after
a similarity (rotation, centre as a share of the path), the focal length, and the stage's peak
memory (the largest resident size of its processes). Nothing else should run beside it: COLMAP's
mapper has a time budget and both cores.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np


def run_config(frames: int, chunk: int | None = None, dense: str = "none"):
    """The rows' config: every rendered frame up to ``frames`` kept; the sfm stage's chunks."""
    from egomocap.config import RunConfig

    cfg = RunConfig()
    cfg.video.fps = None
    cfg.video.max_frames = frames
    if chunk is not None:
        cfg.sfm.chunk_frames = chunk
    cfg.sfm.dense = dense
    return cfg


def sfm_in_child(run: Path, frames_in: Path, frames: int, chunk: int, dense: str) -> tuple[float, float]:
    """The sfm stage of ``run`` in a child process: (wall s, peak resident memory GB)."""
    t = time.perf_counter()
    p = subprocess.Popen([sys.executable, __file__, "--child", str(run), str(frames_in), str(frames), str(chunk), dense],
                         stdout=subprocess.DEVNULL, stderr=open(run.parent / f"{run.name}.log", "w"))
    _, status, usage = os.wait4(p.pid, 0)
    if os.waitstatus_to_exitcode(status) != 0:
        raise RuntimeError(f"the sfm stage of {run} failed; see {run.parent / (run.name + '.log')}")
    return time.perf_counter() - t, usage.ru_maxrss / 2**20  # kB on Linux


def child(run: str, frames_in: str, frames: str, chunk: str, dense: str) -> None:
    import logging

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    from egomocap.stages import Inputs, run_stages
    from egomocap.workspace import Workspace

    run_stages(Workspace(Path(run)), run_config(int(frames), int(chunk), dense), Inputs(video=Path(frames_in),
               source_fps=10.0), until="sfm")


def main() -> None:
    from egomocap.eval.metrics import camera_errors
    from egomocap.stages import Inputs, run_stages
    from egomocap.synth.pipeline_bench import rendered
    from egomocap.synth.sequence import SynthSpec
    from egomocap.workspace import Workspace

    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--frames", type=int, nargs="+", default=[600, 1200])
    ap.add_argument("--chunks", type=int, nargs="+", default=[0, 300])
    ap.add_argument("--dense", default="none", help="sfm.dense for every row (default none: the mapping is measured)")
    args = ap.parse_args()
    spec = SynthSpec(interaction="greeting", distance=2.5, frames=max(args.frames), seed=320, wearer="orbiting")
    syn = rendered(spec, args.out / "render")
    truth = np.load(syn / "gt.npz")["world_from_cam"]
    rows = []
    for n in args.frames:
        det = Workspace(args.out / f"detect_{n}")
        run_stages(det, run_config(n), Inputs(video=syn / "rgb", source_fps=spec.fps), until="detect")
        for chunk in args.chunks:
            run = args.out / f"run_{n}_{chunk}"
            if not (run / "cameras.npz").exists():
                shutil.rmtree(run, ignore_errors=True)
                shutil.copytree(det.root, run, ignore=shutil.ignore_patterns("sfm"))
                wall, peak = sfm_in_child(run, syn / "rgb", n, chunk, args.dense)
                (run / "bench.json").write_text(json.dumps({"wall_s": wall, "peak_gb": peak}))
            b = json.loads((run / "bench.json").read_text())
            ws = Workspace(run)
            cams = ws.cameras()
            rep = json.loads((ws.sfm_dir / "report.json").read_text())
            first = rep["attempts"][0]
            err = camera_errors(cams.world_from_cam, truth[cams.frame_indices])
            rows.append({"frames": n, "chunk": chunk, **b, **err, "registered": rep["registered"],
                         "attempts": len(rep["attempts"]), "kept": rep.get("kept_attempt", "?"),
                         "chunks": int(first.get("chunks", 1)), "features_s": first.get("features_s", 0),
                         "matching_s": first.get("matching_s", 0), "mapping_s": first.get("mapping_s", 0),
                         "lens_s": first.get("lens_ba_s", 0), "focal": float(cams.K[0, 0])})
            print(rows[-1], flush=True)
    print(f"\nrendered orbiting wearer (seed 320, 10 fps, true focal {spec.focal:.0f} px), sfm.dense {args.dense}, "
          f"the first attempt's steps; {args.out}")
    print("| frames | chunk_frames | chunks | sfm stage s | SIFT s | matching s | mapping s | lens s | registered | "
          "kept attempt | rotation err deg | centre err cm | of path | focal px | peak memory GB |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['frames']} | {r['chunk'] or 'one piece'} | {r['chunks']} | {r['wall_s']:.0f} | {r['features_s']:.0f} | "
              f"{r['matching_s']:.0f} | {r['mapping_s']:.0f} | {r['lens_s']:.0f} | {r['registered']}/{r['frames']} | "
              f"{r['kept']} | {r['rot_deg']:.2f} | {r['centre_cm']:.1f} | {r['centre_of_path']:.2%} | {r['focal']:.0f} | "
              f"{r['peak_gb']:.1f} |")


if __name__ == "__main__":
    if sys.argv[1:2] == ["--child"]:
        child(*sys.argv[2:])
    else:
        main()
