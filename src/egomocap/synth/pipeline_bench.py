"""``egomocap bench`` (``--level pipeline``, the default): the whole pipeline on rendered sequences.

For each sequence of the suite (the four interactions at three distances; ``--motions DIR``
moves the partner by motion capture) it renders the frames (cached by the sequence's spec, so a
second run only re-runs the pipeline), runs detection and the camera stage on them as
``egomocap run`` does, fits the four methods on those keypoints and cameras, and scores each
against the truth in 2D and 3D. Beside each method's W-MPJPE it gives the W-MPJPE of the same
bodies placed at the true S, so the world terms are seen apart from the scale (E_M has none).

COLMAP runs on one thread here, so that a run of the suite gives the same numbers to the bit
(its multi-threaded mapper does not: the pexels clip registered 11 and 2 frames in two runs)
with ``--dense none``. With the dense scene (the default), Open3D's threads may give the same
surface with a few vertices otherwise, and the fit moves by about 0.5 mm of W-MPJPE
(tests/test_dense.py, tests/test_pipeline_bench.py).
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from ..atomic import write_json, write_text
from .bench import COLUMNS, HEAD, METHOD_ROWS, cell, mean_row
from .motion import INTERACTIONS
from .sequence import SynthSpec

DISTANCES = (1.5, 2.5, 3.5)  # m: close (partial frames), conversational, across a room
SFM_ONLY = ("W-MPJPE_true_S", "scale_error")  # given only where SfM posed the cameras (run_sequence)


def pipeline_suite(quick: bool = False, motions: str | Path | None = None, camera_effects: bool = False,
                   scene_photos: str | Path | None = None) -> list[SynthSpec]:
    """The rendered suite: 4 interactions x 3 distances, 30 frames at 10 fps (quick: two
    sequences of 20 frames); ``camera_effects``: rendered through a headset's camera
    (``camera_effects.py``); ``scene_photos``: the scene textured from that folder's photographs
    (``photo_textures.py``)."""
    pairs = [("touring", 2.5), ("greeting", 2.0)] if quick else [(i, d) for i in INTERACTIONS for d in DISTANCES]
    return [SynthSpec(interaction=i, distance=d, frames=20 if quick else 30, seed=500 + k,
                      motions=None if motions is None else str(motions), camera_effects=camera_effects,
                      scene_photos=None if scene_photos is None else str(scene_photos))
            for k, (i, d) in enumerate(pairs)]


def spec_key(spec: SynthSpec) -> str:
    """A folder name that changes with anything in the spec."""
    digest = hashlib.sha1(repr(asdict(spec)).encode()).hexdigest()[:8]
    return f"{spec.interaction}_{spec.distance:g}m_seed{spec.seed}_{digest}"


def rendered(spec: SynthSpec, cache: Path, body=None) -> Path:
    """The folder of ``spec``'s rendered sequence (``rgb/``, ``gt.npz``), rendered once."""
    from .run_folder import write_synthetic_run

    folder = Path(cache) / spec_key(spec)
    if (folder / "gt.npz").exists() and len(list((folder / "rgb").glob("*.png"))) == spec.frames:
        with np.load(folder / "gt.npz") as z:
            if str(z["spec"]) == repr(asdict(spec)):
                return folder
    write_synthetic_run(folder, spec, body, render=True)
    return folder


def run_sequence(spec: SynthSpec, out_dir: Path, threads: int | None = None, dense: str | None = None,
                 cfg=None, methods: tuple[str, ...] | None = None) -> dict:
    """Render (or reuse), detect, pose the cameras, fit the four methods (or ``methods``) and score them.

    ``cfg``: the run config every stage uses (default settings when None); the bench's own
    conventions override it: every rendered frame is kept and COLMAP runs on one thread.
    ``dense``, when given, replaces the config's ``sfm.dense`` (the scene mesh)."""
    from ..config import RunConfig
    from ..errors import EgomocapError
    from ..eval.evaluate import evaluate_run
    from ..fitting.stage import run_fit
    from ..stages import Inputs, run_stages
    from ..threads import use_threads
    from ..workspace import Workspace

    if threads is not None:
        use_threads(threads)
    out_dir = Path(out_dir)
    t0 = time.perf_counter()
    syn = rendered(spec, out_dir / "render")
    render_s = time.perf_counter() - t0
    cfg = copy.deepcopy(cfg) if cfg is not None else RunConfig()
    cfg.video.fps = None
    cfg.sfm.threads = 1  # deterministic (module docstring)
    if dense is not None:
        cfg.sfm.dense = dense
    ws = Workspace(out_dir / "runs" / spec_key(spec))
    seq = {"sequence": f"{spec.interaction} {spec.distance:g} m", "interaction": spec.interaction,
           "distance": spec.distance, "render_s": render_s, "methods": {}}
    with np.load(syn / "gt.npz") as z:
        seq["motion_source"] = str(z["motion_source"]) if "motion_source" in z.files else "procedural"
    try:
        rep = run_stages(ws, cfg, Inputs(video=syn / "rgb", source_fps=spec.fps), until="sfm")
    except EgomocapError as e:
        seq["failed"] = str(e).splitlines()[0][:160]
        return seq
    det, sfm = rep["detect"].get("info", {}), rep["sfm"].get("info", {})
    cams = ws.cameras()
    seq.update(detected=float(det.get("detection_rate", np.nan)), posed=float((cams.pose_source != "interpolated").mean()),
               mode=str(sfm.get("mode", "sfm")), detect_s=float(rep["detect"].get("wall_s", np.nan)),
               sfm_s=float(rep["sfm"].get("wall_s", np.nan)))
    for method, _ in METHOD_ROWS:
        if methods is not None and method not in methods:
            continue
        name = f"fit_{method.replace('+', '_')}"
        t1 = time.perf_counter()
        try:
            info = run_fit(ws, dataclasses.replace(cfg.fit, method=method), out_dir=ws.root / name)
        except EgomocapError as e:
            seq["methods"][method] = {"failed": str(e).splitlines()[0][:160]}
            continue
        m = evaluate_run(ws.root, syn / "gt.npz", fit_dir=name, write=False)
        if seq["mode"] != "sfm":  # a rotation world's cameras hardly move: no similarity says the true S
            m.update({c: float("nan") for c in SFM_ONLY})
        m["fit_s"] = time.perf_counter() - t1
        m["world_ok"] = bool((info.get("plausibility") or {}).get("ok", True))
        seq["methods"][method] = m
    seq["wall_s"] = time.perf_counter() - t0
    return seq


def run_pipeline_bench(out_dir: Path, quick: bool = False, motions: str | Path | None = None, jobs: int = 1,
                       log=print, dense: str | None = None, cfg=None, camera_effects: bool = False,
                       scene_photos: str | Path | None = None) -> dict:
    """The suite, ``jobs`` sequences at a time (each in its own process with an equal share of
    the cores); writes ``bench.json`` and ``bench.md``. ``cfg``: the run config of every
    sequence (defaults when None); ``dense``, when given, replaces its ``sfm.dense``;
    ``camera_effects``: the suite rendered through a headset's camera; ``scene_photos``: its
    scene textured from that folder's photographs."""
    import os
    from concurrent.futures import ProcessPoolExecutor

    from ..config import RunConfig

    out_dir = Path(out_dir)
    specs = pipeline_suite(quick, motions, camera_effects, scene_photos)
    t0 = time.perf_counter()
    seqs: list[dict] = []
    if jobs <= 1:
        for spec in specs:
            seqs.append(run_sequence(spec, out_dir, dense=dense, cfg=cfg))
            log(sequence_line(seqs[-1]))
    else:
        share = max(1, (os.cpu_count() or 1) // jobs)
        import multiprocessing

        # spawned, not forked: a forked child inherits torch's and OpenMP's thread pools mid-state
        with ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
            for s in pool.map(run_sequence, specs, [out_dir] * len(specs), [share] * len(specs),
                                        [dense] * len(specs), [cfg] * len(specs)):
                seqs.append(s)
                log(sequence_line(s))
    rows = method_rows(seqs)
    result = {"level": "pipeline", "suite": [asdict(s) for s in specs], "sequences": seqs, "rows": rows,
              "wall_s": time.perf_counter() - t0, "quick": quick, "jobs": jobs,
              "dense": dense if dense is not None else (cfg or RunConfig()).sfm.dense,
              "scene": f"photographs of {scene_photos}" if scene_photos is not None else "dead-leaves noise",
              "camera_effects": camera_effects}
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(out_dir / "bench.json", result)
    write_text(out_dir / "bench.md", markdown(result))
    return result


def method_rows(seqs: list[dict], interaction: str | None = None) -> list[dict]:
    """Each method's mean of each column over the sequences (of one interaction) that it fitted."""
    rows = []
    for method, label in METHOD_ROWS:
        ms = [s["methods"][method] for s in seqs if method in s.get("methods", {})
              and "failed" not in s["methods"][method] and (interaction is None or s["interaction"] == interaction)]
        rows.append({"method": method, "label": label, "sequences": len(ms), **mean_row(ms, COLUMNS + ["fit_s"])})
    return rows


def _f(v: float, digits: int = 1) -> str:
    return "–" if not np.isfinite(v) else f"{v:.{digits}f}"


def methods_table(rows: list[dict]) -> str:
    head = [HEAD[c] + (" (SfM worlds)" if c in SFM_ONLY else "") for c in COLUMNS]
    lines = ["| method | " + " | ".join(head) + " | fit s |", "|---|" + "---|" * (len(head) + 1)]
    for r in rows:
        lines.append(f"| {r['label']} | " + " | ".join(cell(r, c) for c in COLUMNS) + f" | {_f(r['fit_s'])} |")
    return "\n".join(lines) + "\n"


def sequences_table(seqs: list[dict]) -> str:
    lines = ["| sequence | partner's motion | detected | posed | cameras by | render s | detect s | sfm s | "
             "full W-MPJPE mm | full world check |", "|---|---|---|---|---|---|---|---|---|---|"]
    for s in seqs:
        if "failed" in s:
            lines.append(f"| {s['sequence']} | {s['motion_source']} | failed: {s['failed']} | | | | | | | |")
            continue
        full = s["methods"].get("full", {})
        check = "failed: " + full["failed"] if "failed" in full else ("plausible" if full.get("world_ok") else "flagged")
        lines.append(f"| {s['sequence']} | {s['motion_source']} | {s['detected']:.0%} | {s['posed']:.0%} | {s['mode']} | "
                     f"{s['render_s']:.0f} | {s['detect_s']:.0f} | {s['sfm_s']:.0f} | {_f(full.get('W-MPJPE', np.nan), 0)} | "
                     f"{check} |")
    return "\n".join(lines) + "\n"


def sequence_line(s: dict) -> str:
    if "failed" in s:
        return f"{s['sequence']:16s} failed: {s['failed']}"
    full = s["methods"].get("full", {})
    return (f"{s['sequence']:16s} detected {s['detected']:.0%} posed {s['posed']:.0%} ({s['mode']}) "
            f"full W-MPJPE {_f(full.get('W-MPJPE', np.nan), 0)} mm, PA-MPJPE {_f(full.get('PA-MPJPE', np.nan), 0)} mm "
            f"({s.get('wall_s', 0):.0f} s)")


def markdown(result: dict) -> str:
    seqs = result["sequences"]
    lens = ", through a headset's camera" if result.get("camera_effects") else ""
    parts = [f"Whole pipeline on {len(seqs)} rendered sequences ({result['wall_s']:.0f} s, {result['jobs']} job(s); "
             f"scene textured with {result.get('scene', 'dead-leaves noise')}{lens}); "
             "scale error and W-MPJPE at the true S only where SfM posed the cameras (a rotation world's "
             "cameras hardly move, so no similarity through them gives the true S), so those two columns "
             "average over fewer sequences than the others.\n",
             methods_table(result["rows"]), "Per sequence:\n", sequences_table(seqs)]
    for inter in dict.fromkeys(s["interaction"] for s in seqs):
        parts += [f"{inter}:\n", methods_table(method_rows(seqs, inter))]
    return "\n".join(parts)
