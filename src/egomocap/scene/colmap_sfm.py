"""Structure-from-Motion with pycolmap (COLMAP): features, matching, mapping, on the kept frames.

Steps, each logged with its wall time:

1. SIFT features on every kept frame, the partner masked out (a moving body breaks the static
   scene's geometry). COLMAP reads a mask per image from ``masks/NAME.png``: black is ignored.
2. Matching: ``sequential`` (each frame against its neighbours, with loop detection off; right for
   video), ``exhaustive`` (every pair; right for a few photos) or ``vocabtree`` (sequential with
   vocabulary-tree loop closure, needs a vocabulary file).
3. Mapping: COLMAP's incremental mapper (default) or its global mapper (GLOMAP). One shared
   camera (``SIMPLE_RADIAL``) with intrinsics estimated, or fixed when the user gives them. A
   long clip is mapped in overlapping chunks (``sfm.chunk_frames``, :func:`map_chunks`).

The largest model is kept when COLMAP splits the video into several.
"""

from __future__ import annotations

import logging
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config import SfmConfig
from ..errors import EgomocapError, InputError
from ..progress import bar
from ..threads import colmap_threads

log = logging.getLogger(__name__)
CAMERA_MODEL = "SIMPLE_RADIAL"


@dataclass(frozen=True)
class Attempt:
    """One way of running COLMAP on the frames (``scene.stage.attempts`` orders them)."""

    name: str
    matcher: str = "sequential"
    masks: bool = True
    relaxed: bool = False  # smaller initial triangulation angle and fewer inliers (low parallax)
    overlap: int = 10  # sequential matching: neighbours per frame
    keyframes: bool = False  # map keyframes spaced for parallax first, then register the rest into them
    auto_keyframes: bool = False  # the same, where the verified pairs say neighbouring frames lack parallax
    database: str | None = None  # another attempt's matched database to start from: no features extracted again
    match_more: bool = False  # with ``database``: this attempt's own matching on top (COLMAP skips matched pairs)
    plain: bool = False  # COLMAP's own mapper settings: the lens refined while mapping
    budget: bool = True  # the mapper stops after ``mapping_budget_s`` (False: COLMAP as it ships, no limit)

    def covers(self, other: "Attempt") -> bool:
        """Whether this attempt's matching pairs every two frames that ``other``'s pairs (so the
        union of both is this one's own, and ``other``'s database can be its start)."""
        if self.matcher == "exhaustive":
            return other.matcher in ("exhaustive", "sequential")
        if self.matcher == other.matcher == "sequential":
            return self.overlap >= other.overlap  # quadratic overlap: o1 <= o2 pairs a subset
        return (self.matcher, self.overlap) == (other.matcher, other.overlap)


def verification_options():
    """COLMAP's two-view geometric verification, its RANSAC seeded: with COLMAP's own seed (-1)
    each thread's generator draws in whatever order the pairs reach it, and two runs on the same
    features kept different inliers (1,239,865 and 1,240,165 on the shared forward walk's 100
    frames); seeded, the matched database is the same in every run (docs/decisions.md)."""
    import pycolmap

    v = pycolmap.TwoViewGeometryOptions()
    v.ransac.random_seed = 0
    return v


RELAXED = {"init_min_tri_angle": 4.0, "init_min_num_inliers": 50, "abs_pose_min_num_inliers": 15,
           "abs_pose_min_inlier_ratio": 0.15}


@dataclass
class SfmOutput:
    reconstruction: object  # pycolmap.Reconstruction (the largest model)
    num_models: int
    model_sizes: list[int]
    timings: dict[str, float]


def write_masks(mask_dir: Path, names: list[str], boxes: list[list[np.ndarray]], size) -> None:
    """One mask PNG per image: white everywhere except that image's boxes (every person in view)."""
    import cv2

    mask_dir.mkdir(parents=True, exist_ok=True)
    for name, fb in zip(names, boxes):
        cv2.imwrite(str(mask_dir / f"{name}.png"), box_mask(fb, size))


def box_mask(boxes, size) -> np.ndarray:
    """uint8 [h, w]: 255 where features may be taken, 0 inside each box (x0, y0, x1, y1)."""
    w, h = size
    m = np.full((h, w), 255, np.uint8)
    for x0, y0, x1, y1 in boxes:
        m[max(0, int(y0)):max(0, int(np.ceil(y1))), max(0, int(x0)):max(0, int(np.ceil(x1)))] = 0
    return m


def run_colmap_isolated(image_dir: Path, names: list[str], work: Path, cfg: SfmConfig,
                        mask_dir: Path | None = None, per_image_cameras: bool = False,
                        log_path: Path | None = None, attempt: Attempt | None = None) -> SfmOutput:
    """:func:`run_colmap` in a child process (:mod:`egomocap.isolate`): a native crash of
    pycolmap becomes an error of the sfm stage. The child writes the kept model to
    ``work/best_model``, read back here."""
    import pycolmap

    from ..isolate import run_in_child

    num_models, sizes, timings = run_in_child(
        _colmap_child, image_dir, names, work, cfg, mask_dir, per_image_cameras, log_path, attempt,
        what=f"COLMAP on the {len(names)} frames in {image_dir}",
        hint=f"see {log_path or work / 'colmap.log'}; try --matcher exhaustive, sfm.mapper: global, or --colmap-model")
    return SfmOutput(pycolmap.Reconstruction(work / "best_model"), num_models, sizes, timings)


def _colmap_child(image_dir, names, work, cfg, mask_dir, per_image_cameras, log_path, attempt):
    import contextlib

    from .colmap_log import colmap_log_to

    with colmap_log_to(log_path) if log_path is not None else contextlib.nullcontext():
        out = run_colmap(image_dir, names, work, cfg, mask_dir, per_image_cameras, attempt)
    best = Path(work) / "best_model"
    if best.exists():
        shutil.rmtree(best)
    best.mkdir(parents=True)
    out.reconstruction.write(best)
    return out.num_models, out.model_sizes, out.timings


def run_colmap(image_dir: Path, names: list[str], work: Path, cfg: SfmConfig,
               mask_dir: Path | None = None, per_image_cameras: bool = False,
               attempt: Attempt | None = None) -> SfmOutput:
    """Features, matching and mapping into ``work``; the largest model and what it took.

    ``per_image_cameras``: one camera per image (photos of different sizes) instead of the one
    shared camera of a video.
    """
    import pycolmap

    attempt = attempt or Attempt("as configured", matcher=cfg.matcher)
    work.mkdir(parents=True, exist_ok=True)
    db = work / "database.db"
    for stale in (db, work / "matched"):  # a half-written database from a killed run is not reused
        stale.unlink(missing_ok=True)
    timings: dict[str, float] = {}
    pycolmap.set_random_seed(0)

    reader = pycolmap.ImageReaderOptions()
    reader.camera_model = CAMERA_MODEL
    if cfg.intrinsics is not None:
        fx, fy, cx, cy = cfg.intrinsics
        if abs(fx - fy) > 1e-6 * fx:
            reader.camera_model = "PINHOLE"
            reader.camera_params = f"{fx},{fy},{cx},{cy}"
        else:
            reader.camera_params = f"{fx},{cx},{cy},0"
    if mask_dir is not None:
        reader.mask_path = mask_dir
    extraction = pycolmap.FeatureExtractionOptions()
    extraction.use_gpu = False
    extraction.num_threads = colmap_threads(cfg.threads)
    extraction.sift.max_num_features = cfg.max_features

    steps = bar(total=3, desc="sfm", unit="step", leave=False, bar_format="{desc}: {n}/{total} steps{postfix} [{elapsed}]")
    matching = pycolmap.FeatureMatchingOptions()
    matching.use_gpu = False
    matching.num_threads = colmap_threads(cfg.threads)
    verification = verification_options()
    if attempt.database is not None:
        log.info("sfm: features and matches from %s", attempt.database)
        shutil.copyfile(attempt.database, db)
        steps.update()
        if attempt.match_more:
            match(db, cfg, attempt, matching, verification, steps, timings)
    else:
        extract_and_match(db, image_dir, names, cfg, attempt, reader, extraction, matching, verification,
                          per_image_cameras, steps, timings)
    t = time.perf_counter()
    keyframes = None
    if attempt.keyframes or attempt.auto_keyframes:
        stride = keyframe_stride(db, names)
        if stride > 1:
            keyframes = names[::stride]
            log.info("sfm: keyframes every %d frames (%d): matching them among themselves", stride, len(keyframes))
            match_keyframes(db, keyframes, attempt.overlap, work, matching, verification)
        elif attempt.keyframes:
            raise EgomocapError(f"{work}: neighbouring frames already have parallax, or no frame gap up to "
                                f"{max(1, (len(names) - 1) // (MIN_KEYFRAMES - 1))} has it: no keyframes to map first")
        timings["keyframe_stride"] = float(stride)
        timings["keyframe_matching_s"] = time.perf_counter() - t

    steps.update()
    steps.set_postfix_str(f"{cfg.mapper} mapping")
    t = time.perf_counter()
    log.info("sfm: %s mapping", cfg.mapper)
    models_dir = work / "models"
    if models_dir.exists():
        shutil.rmtree(models_dir)
    models_dir.mkdir()
    chunked = False
    if cfg.mapper == "incremental":
        from .chunks import chunk_ranges

        ranges = chunk_ranges(len(names), cfg.chunk_frames, cfg.chunk_overlap)
        chunked = len(ranges) > 1
        if chunked:
            recs = map_chunks(db, image_dir, work, names, keyframes, ranges, cfg, attempt, timings)
        else:
            recs = map_frames(db, image_dir, models_dir, names, keyframes, cfg, attempt, timings)
    elif cfg.mapper == "global":
        recs = pycolmap.global_mapping(db, image_dir, models_dir)
    else:
        raise InputError(f"--mapper {cfg.mapper}: expected incremental or global")
    timings["mapping_s"] = time.perf_counter() - t
    steps.update()
    steps.close()
    if not recs:
        raise EgomocapError(f"{work}: COLMAP could not reconstruct any model from {len(names)} frames "
                            "(too little texture or motion); see sfm/colmap.log, or give --colmap-model")
    sizes = sorted((r.num_reg_images() for r in recs.values()), reverse=True)
    best = max(recs.values(), key=lambda r: r.num_reg_images())
    if cfg.mapper == "incremental" and cfg.intrinsics is None and not attempt.plain and not chunked:
        t = time.perf_counter()
        best = refine_lens(best, cfg)
        timings["lens_ba_s"] = time.perf_counter() - t
    return SfmOutput(best, len(recs), sizes, timings)


def map_frames(db: Path, image_dir: Path, out: Path, names: list[str], keyframes: list[str] | None, cfg: SfmConfig,
               attempt: Attempt, timings: dict, fixed_camera: bool = False, seed: Path | None = None) -> dict:
    """COLMAP's incremental mapper on ``names`` into ``out``: ``keyframes`` (a subset, or None)
    mapped first and the other frames registered into their largest model; every frame mapped
    where the keyframes give none and the attempt only guessed them (``auto_keyframes``).
    ``seed``: a model of some of ``names`` to register the others into, its frames held."""
    first = list(names if keyframes is None else keyframes)
    opts = incremental_options(cfg, attempt, frames=len(first), fixed_camera=fixed_camera)
    kw = {}
    if seed is not None:
        import pycolmap

        held = {im.name for im in pycolmap.Reconstruction(seed).images.values()}
        first = list(dict.fromkeys(first + [n for n in names if n in held]))
        opts.fix_existing_frames = True
        kw["input_path"] = seed
    opts.image_names = first
    if keyframes is None:
        return incremental_mapping(db, image_dir, out, opts, timings, **kw)
    key_dir = out.parent / f"keyframe_{out.name}"
    shutil.rmtree(key_dir, ignore_errors=True)
    key_dir.mkdir()
    recs = incremental_mapping(db, image_dir, key_dir, opts, timings, **kw)
    into = incremental_options(cfg, attempt, into_keyframes=True, frames=len(names), fixed_camera=fixed_camera)
    into.image_names = list(names)
    into.fix_existing_frames = seed is not None
    if recs:  # every other frame registered into the keyframes' largest model
        k = max(recs, key=lambda i: recs[i].num_reg_images())
        log.info("sfm: %d of %d keyframes registered; registering the other frames",
                 recs[k].num_reg_images(), len(keyframes))
        kept = key_dir / "kept"  # COLMAP writes a continued model to the output folder itself, not into 0/
        kept.mkdir(exist_ok=True)
        recs[k].write(kept)
        return incremental_mapping(db, image_dir, out, into, timings, input_path=kept)
    if attempt.auto_keyframes:  # the pairs' hint was wrong: every frame, as COLMAP maps them
        log.info("sfm: no model from the keyframes; mapping every frame")
        timings["keyframes_failed"] = 1.0
        return map_frames(db, image_dir, out, names, None, cfg, attempt, timings, fixed_camera, seed)
    return recs


def map_chunks(db: Path, image_dir: Path, work: Path, names: list[str], keyframes: list[str] | None,
               ranges: list[tuple[int, int]], cfg: SfmConfig, attempt: Attempt, timings: dict) -> dict:
    """A long clip mapped chunk by chunk into ``work/models`` (``scene/chunks.py``): each chunk
    registered into the model so far cut to the frames it shares with it (held fixed), or mapped
    on its own and aligned where that model has too few of them; the first chunk that gives a
    model has its lens refined, which the later chunks then hold. ``{index: model}`` as COLMAP's
    mapper returns."""
    from .chunks import ChunkMerger

    merger = ChunkMerger()
    fixed = cfg.intrinsics is not None
    ids = image_ids(db)
    for k, (a, b) in enumerate(ranges):
        out = work / "chunks" / str(k)
        shutil.rmtree(out, ignore_errors=True)
        out.mkdir(parents=True)
        chunk = names[a:b]
        in_chunk = set(chunk)
        keys = None if keyframes is None else [n for n in keyframes if n in in_chunk]
        seed = merger.seed([ids[n] for n in chunk])
        seed_dir = None
        if seed is not None:
            seed_dir = work / "chunks" / f"seed_{k}"
            shutil.rmtree(seed_dir, ignore_errors=True)
            seed_dir.mkdir(parents=True)
            seed.write(seed_dir)
        log.info("sfm: chunk %d of %d, frames %d-%d%s", k + 1, len(ranges), a, b - 1,
                 f", from {seed.num_reg_images()} shared frames" if seed is not None else "")
        t = time.perf_counter()
        recs = map_frames(db, image_dir, out, chunk, keys if keys and len(keys) >= 2 else None, cfg, attempt,
                          timings, fixed_camera=fixed, seed=seed_dir)
        best = max(recs.values(), key=lambda r: r.num_reg_images()) if recs else None
        if best is not None and not fixed:
            if not attempt.plain and cfg.intrinsics is None:
                best = refine_lens(best, cfg)
            hold_camera(db, best)
            fixed = True
        t_merge = time.perf_counter()
        how = merger.add(best, seeded=seed is not None)
        log.info("sfm: chunk %d: %s", k + 1, how)
        timings[f"chunk{k}_s"] = time.perf_counter() - t
        timings[f"chunk{k}_merge_s"] = time.perf_counter() - t_merge
        timings[f"chunk{k}_registered"] = float(best.num_reg_images() if best is not None else 0)
    timings["chunks"] = float(len(ranges))
    out = work / "models"
    recs = {}
    for i, rec in enumerate(merger.models()):
        (out / str(i)).mkdir(parents=True, exist_ok=True)
        rec.write(out / str(i))
        recs[i] = rec
    shutil.rmtree(work / "chunks", ignore_errors=True)  # each chunk's model and seed: 60 MB per 300 frames
    return recs


def image_ids(db: Path) -> dict[str, int]:
    """The database's image id of each image name."""
    import pycolmap

    d = pycolmap.Database.open(db)
    try:
        return {im.name: im.image_id for im in d.read_all_images()}
    finally:
        d.close()


def hold_camera(db: Path, rec) -> None:
    """Write the model's camera into the database, for the next chunks' mapper to start from and
    hold (``incremental_options(fixed_camera=True)``)."""
    import pycolmap

    d = pycolmap.Database.open(db)
    try:
        for cam in d.read_all_cameras():
            if rec.exists_camera(cam.camera_id):
                cam.params = np.array(rec.camera(cam.camera_id).params, dtype=float)
                d.update_camera(cam)
    finally:
        d.close()


# Registering the other frames into the keyframes' model: a global adjustment when the model has
# grown by this factor (COLMAP's own: 1.1), at most this many refinement rounds (COLMAP's: 5).
# On the shared forward walk (100 frames, 13 keyframes) the default's 19 global adjustments took
# 103 of 127 s; with these, 3 took 38 s and every camera stayed within 0.02% of the path
# (docs/decisions.md, *The sfm stage's time*).
INTO_KEYFRAMES_BA_RATIO = 3.0
INTO_KEYFRAMES_BA_REFINEMENTS = 2


# The mapper's time on one attempt: at most ``sfm.mapping_budget_s_per_frame`` seconds a frame,
# and never less than this floor. Mapping that succeeded took 0.4-1.2 s a frame here (the shared
# forward walk: 36 s for 30 frames, 67 s for 74; the rendered walks 8-30 s for 30); on a rendered
# standing wearer (parallax too small for SfM, posed by rotation in the end) the mappings of five
# attempts took 97-203 s each, 9 of the stage's 16 minutes, for models without a 3D point
# (docs/decisions.md, *The mapper's time budget*).
MAPPING_MIN_S = 90.0
# Exhaustive matching's attempts get this many times the budget: every pair matched, each point
# is seen in more frames and each global adjustment is heavier. The shared forward walk's first
# 30 frames, exhaustive with a relaxed initialisation, mapped 30 of 30 in 91.5 and 108.6 s
# (3.0-3.6 s a frame; sequential attempts 0.4-1.2 s) and 14 of 30 where 90 s cut it
# (docs/decisions.md, *The exhaustive attempt's budget*).
EXHAUSTIVE_BUDGET_FACTOR = 2.0
# COLMAP checks its clock between steps: cut mappings returned 0.2-1.6 s after the limit, so one
# that ends within this of it is taken for cut
BUDGET_SLACK_S = 0.5


def incremental_mapping(db: Path, image_dir: Path, out: Path, opts, timings: dict, **kw) -> dict:
    """COLMAP's incremental mapper into ``out``; where it ran to its time budget
    (``opts.max_runtime_seconds``), ``timings["mapping_budget_cut_s"]`` says which budget, so the
    attempt's record shows that its time, not its frames, ended it."""
    import pycolmap

    t = time.perf_counter()
    recs = pycolmap.incremental_mapping(db, image_dir, out, options=opts, **kw)
    budget = opts.max_runtime_seconds
    if budget > 0 and time.perf_counter() - t >= budget - BUDGET_SLACK_S:
        timings["mapping_budget_cut_s"] = float(budget)
    return recs


def mapping_budget_s(cfg: SfmConfig, attempt: Attempt, frames: int) -> int:
    """Seconds COLMAP's incremental mapper may run (``max_runtime_seconds``; -1: no limit). Where
    it runs out, the models it has made so far are kept, as any attempt's."""
    if not attempt.budget or cfg.mapping_budget_s_per_frame <= 0:
        return -1
    factor = EXHAUSTIVE_BUDGET_FACTOR if attempt.matcher == "exhaustive" else 1.0
    return int(np.ceil(factor * max(MAPPING_MIN_S, cfg.mapping_budget_s_per_frame * frames)))


def incremental_options(cfg: SfmConfig, attempt: Attempt, into_keyframes: bool = False, *, frames: int,
                        fixed_camera: bool = False):
    """COLMAP's incremental mapper's options for ``attempt``. The lens distortion stays fixed
    while mapping, except in plain COLMAP's attempts (:func:`refine_lens` adjusts it at the end):
    refined from the first two frames of the shared forward walk it reached k = 1.33, over
    COLMAP's own limit for a plausible camera (``max_extra_param`` 1), and COLMAP then ignores
    every 3D point seen through that camera, so no third frame registers (2 of 13 keyframes; 13
    of 13 with it fixed)."""
    import pycolmap

    opts = pycolmap.IncrementalPipelineOptions()
    opts.ba_refine_extra_params = attempt.plain
    if into_keyframes:
        opts.ba_global_frames_ratio = opts.ba_global_points_ratio = INTO_KEYFRAMES_BA_RATIO
        opts.ba_global_max_refinements = INTO_KEYFRAMES_BA_REFINEMENTS
    opts.random_seed = 0
    opts.max_runtime_seconds = mapping_budget_s(cfg, attempt, frames)
    opts.num_threads = colmap_threads(cfg.threads)
    opts.mapper.random_seed = 0  # COLMAP's own default is -1: a random seed every run
    opts.triangulation.random_seed = 0
    if attempt.relaxed:
        for k, v in RELAXED.items():
            setattr(opts.mapper, k, v)
    if cfg.intrinsics is not None or fixed_camera:  # given, or a long clip's first chunk's (map_chunks)
        opts.ba_refine_focal_length = False
        opts.ba_refine_principal_point = False
        opts.ba_refine_extra_params = False
    return opts


LENS_BA_ITERATIONS = 20
LENS_MAX_FOCAL_CHANGE = 0.25  # a larger change of the focal length is the adjustment running away


def refine_lens(rec, cfg: SfmConfig):
    """The finished model after one bundle adjustment with the lens distortion (and the focal
    length) free: the mapper held the distortion at 0 (:func:`incremental_options`). The model
    as it was where the adjustment ran away: on a wrong 17-frame model of the shared rugby clip
    it took the focal length to 0.1 px."""
    import pycolmap

    before = pycolmap.Reconstruction(rec)
    focal = {i: c.mean_focal_length() for i, c in rec.cameras.items()}
    opts = pycolmap.BundleAdjustmentOptions()
    opts.refine_extra_params = True
    opts.refine_focal_length = True
    opts.print_summary = False
    opts.ceres.solver_options.num_threads = colmap_threads(cfg.threads)
    opts.ceres.solver_options.max_num_iterations = LENS_BA_ITERATIONS
    pycolmap.bundle_adjustment(rec, opts)
    limits = pycolmap.IncrementalPipelineOptions()  # the mapper's own test of a plausible camera
    for i, c in rec.cameras.items():
        bogus = c.has_bogus_params(limits.min_focal_length_ratio, limits.max_focal_length_ratio, limits.max_extra_param)
        if bogus or abs(c.mean_focal_length() / focal[i] - 1) > LENS_MAX_FOCAL_CHANGE:
            log.warning("sfm: the lens adjustment moved the focal length from %.0f to %.0f px; kept the model "
                        "as mapped", focal[i], c.mean_focal_length())
            return before
    return rec


# COLMAP's two-view configurations that a homography explains (no parallax to triangulate from):
# pycolmap.TwoViewGeometryConfiguration's PLANAR, PANORAMIC, PLANAR_OR_PANORAMIC (tests/test_scene.py
# checks these numbers against pycolmap's; kept as numbers so that this module loads without it)
HOMOGRAPHY_CONFIGS = (4, 5, 6)
MIN_KEYFRAMES = 8


def keyframe_stride(db: Path, names: list[str], min_inliers: int = 15) -> int:
    """The smallest frame gap at which most verified pairs have parallax (COLMAP did not label
    them planar or panoramic), capped so that at least ``MIN_KEYFRAMES`` keyframes remain; 1
    when the nearest pairs have it already or no gap has any.

    A camera walking towards distant scenery moves too little between frames for the pair to
    differ from a homography: the shared forward walk (pexels, 10 fps) had 90 of 119 pairs
    labelled so, and the mapper registered 2 of its frames; every fourth frame alone, 19 of 19
    (docs/decisions.md)."""
    return stride_from_pairs(pair_configs(db, names, min_inliers), len(names))


def stride_from_pairs(rows: list[tuple[int, int]], T: int) -> int:
    """:func:`keyframe_stride` from (frame gap, two-view configuration) rows of ``T`` frames."""
    cap = max(1, (T - 1) // (MIN_KEYFRAMES - 1))  # frames 0, cap, 2 cap, ...: MIN_KEYFRAMES of them
    by_gap: dict[int, list[int]] = {}
    for g, c in rows:
        by_gap.setdefault(g, []).append(c)
    best, best_frac = 1, 0.0
    for gap in sorted(by_gap):
        if gap > cap:
            break
        labels = by_gap[gap]
        frac = sum(c not in HOMOGRAPHY_CONFIGS for c in labels) / len(labels)
        if frac >= 0.5:
            return gap
        if frac > best_frac:
            best, best_frac = gap, frac
    return best


def pair_configs(db: Path, names: list[str], min_inliers: int = 15) -> list[tuple[int, int]]:
    """(frame gap, COLMAP two-view configuration) of every verified pair with enough inliers."""
    import pycolmap

    d = pycolmap.Database.open(db)
    try:
        ids, geoms = d.read_two_view_geometries()
        order = {n: i for i, n in enumerate(names)}
        index = {im.image_id: order[im.name] for im in d.read_all_images() if im.name in order}
    finally:
        d.close()
    rows = []
    for pid, g in zip(ids, geoms):
        a, b = pycolmap.pair_id_to_image_pair(pid)
        if a in index and b in index and len(g.inlier_matches) >= min_inliers:
            rows.append((abs(index[a] - index[b]), int(g.config)))
    return rows


def match_keyframes(db: Path, keyframes: list[str], overlap: int, work: Path, matching, verification) -> None:
    """Match each keyframe with its next ``overlap`` keyframes (COLMAP skips pairs it matched)."""
    import pycolmap

    pairs = work / "keyframe_pairs.txt"
    pairs.write_text("".join(f"{a} {b}\n" for i, a in enumerate(keyframes) for b in keyframes[i + 1:i + 1 + overlap]))
    opts = pycolmap.ImportedPairingOptions()
    opts.match_list_path = pairs
    pycolmap.match_image_pairs(db, matching_options=matching, pairing_options=opts,
                               verification_options=verification, device=pycolmap.Device.cpu)


def extract_and_match(db: Path, image_dir: Path, names: list[str], cfg: SfmConfig, attempt: Attempt, reader,
                      extraction, matching, verification, per_image_cameras: bool, steps, timings: dict) -> None:
    """SIFT features on every frame, then the attempt's matching, into ``db``."""
    import pycolmap

    steps.set_postfix_str(f"features on {len(names)} frames")
    t = time.perf_counter()
    log.info("sfm: features on %d frames", len(names))
    pycolmap.extract_features(db, image_dir, image_names=names, camera_mode=(pycolmap.CameraMode.PER_IMAGE if per_image_cameras
                                           else pycolmap.CameraMode.SINGLE),
                              reader_options=reader, extraction_options=extraction,
                              device=pycolmap.Device.cpu)
    timings["features_s"] = time.perf_counter() - t
    if cfg.intrinsics is None and not attempt.plain:
        start_focal_at_guess(db)
    steps.update()
    match(db, cfg, attempt, matching, verification, steps, timings)


def start_focal_at_guess(db: Path) -> None:
    """The mapper's first focal length, for every camera that has no prior (EXIF) one:
    ``rotation.FOCAL_GUESS`` of the long side (a 64 deg field of view), not COLMAP's 1.2 of it
    (45 deg). The mapper refines it, but a forward walk measures it weakly, and the refinement
    stays in the minimum nearest its start: the rendered walk (true 420 px at 640 px, 75 deg)
    mapped to 850 px from COLMAP's 768, 11 deg of rotation error; from 512, to 419 px. The focal
    lengths SfM measured on the shared clips lie at 0.66-1.0 of the long side
    (docs/decisions.md, *The mapper's first focal length*)."""
    import pycolmap

    from .rotation import FOCAL_GUESS

    d = pycolmap.Database.open(db)
    try:
        for cam in d.read_all_cameras():
            if cam.has_prior_focal_length:
                continue
            params = np.array(cam.params, dtype=float)
            params[list(cam.focal_length_idxs())] = FOCAL_GUESS * max(cam.width, cam.height)
            cam.params = params
            d.update_camera(cam)
    finally:
        d.close()


def match(db: Path, cfg: SfmConfig, attempt: Attempt, matching, verification, steps, timings: dict) -> None:
    """The attempt's matching and geometric verification into ``db``; marks it complete."""
    import pycolmap

    matcher = attempt.matcher
    steps.set_postfix_str(f"{matcher} matching")
    t = time.perf_counter()
    log.info("sfm: %s matching", matcher)
    if matcher == "sequential":
        pairing = pycolmap.SequentialPairingOptions()
        pairing.overlap = attempt.overlap
        pairing.quadratic_overlap = True
        pycolmap.match_sequential(db, matching_options=matching, pairing_options=pairing,
                                  verification_options=verification, device=pycolmap.Device.cpu)
    elif matcher == "exhaustive":
        pycolmap.match_exhaustive(db, matching_options=matching, verification_options=verification,
                                  device=pycolmap.Device.cpu)
    elif matcher == "vocabtree":
        if not cfg.vocab_tree:
            raise InputError("--matcher vocabtree needs a vocabulary tree file (sfm.vocab_tree); "
                             "none ships with pycolmap and nothing is downloaded")
        pairing = pycolmap.SequentialPairingOptions()
        pairing.overlap = attempt.overlap
        pairing.loop_detection = True
        pairing.vocab_tree_path = str(cfg.vocab_tree)
        pycolmap.match_sequential(db, matching_options=matching, pairing_options=pairing,
                                  verification_options=verification, device=pycolmap.Device.cpu)
    else:
        raise InputError(f"--matcher {cfg.matcher}: expected sequential, exhaustive or vocabtree")
    timings["matching_s"] = time.perf_counter() - t
    (Path(db).parent / "matched").touch()  # complete: another attempt may start from this database
