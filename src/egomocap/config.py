"""Typed configuration for every stage, with all defaults in this one file.

A :class:`RunConfig` holds one dataclass per stage. It loads from and saves to YAML or JSON; an
unknown key is an error (a misspelt option must never vanish silently). The fitting schedule is
a list of *named* stages, each with its own weights, iterations and learning rate.
"""

from __future__ import annotations

import dataclasses
import json
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from .errors import InputError


@dataclass
class VideoConfig:
    fps: float | None = 10.0
    """Target frame rate of the kept frames; None keeps every frame."""
    max_size: int | None = 960
    """Cap on the long side of kept frames in pixels; None keeps the original size."""
    max_frames: int | None = None
    """Keep at most this many frames (after subsampling); None keeps all."""


@dataclass
class DetectConfig:
    mode: str = "video"
    """``video`` (tracking between frames) or ``image`` (each frame on its own)."""
    person: int | None = None
    """Track id to follow when several people are in view; None picks the partner automatically."""
    people: str = "partner"
    """Who is detected and fitted: ``partner`` (the one the wearer is with, or ``person``),
    ``all`` (every tracked person besides, all in one world with one scale), or track ids
    ``3,5`` (those besides the partner; ids as in ``keypoints_tracks.png``)."""
    min_confidence: float = 0.3
    """Joints below this confidence are set to 0 (not observed)."""
    max_people: int = 6
    """People the scan looks for per frame (1 turns the scan off: one person assumed). 6, not 3:
    on the crowd renders the partner was often the scan's fourth find (on the partner 205 -> 210
    of 226 frames, the scan's time the same; the shared clips unchanged; docs/decisions.md)."""
    scan_every: int = 3
    """Scan for people every this many frames (tracks are interpolated between scans); the scan
    costs about five times Holistic's time per scanned frame (benchmarks/detect_speed.py)."""
    openpose_skeleton: str = "auto"
    """Skeleton of an OpenPose folder: ``auto`` (from the point count and geometry), ``body25``,
    ``body25b`` or ``coco18``."""
    min_detected: float = 0.3
    """Stop after the detect stage when the partner is found in fewer than this fraction of the
    kept frames: a fit on a person who is not there invents a result (0 turns the check off)."""


@dataclass
class SfmConfig:
    matcher: str = "sequential"
    """``sequential`` (video), ``exhaustive`` (photos) or ``vocabtree``."""
    vocab_tree: str | None = None
    """COLMAP vocabulary-tree file for ``matcher: vocabtree`` (none ships; nothing is downloaded)."""
    mapper: str = "incremental"
    """``incremental`` or ``global``."""
    intrinsics: tuple[float, float, float, float] | None = None
    """Fixed (fx, fy, cx, cy) in pixels of the kept frames; None estimates them."""
    min_registered: float = 0.5
    """Stop before fitting when fewer than this fraction of frames register."""
    mask_person: bool = True
    """Mask every tracked person out of feature extraction (moving bodies break static geometry)."""
    max_features: int = 8192
    """SIFT features per frame (COLMAP's default 8192)."""
    rotation_fallback: bool = True
    """Where SfM cannot give the world (too few frames registered, no points, too little
    parallax), pose the frames as a camera that turns without travelling (``scene.rotation``),
    with gravity and the ground from the partner; False stops with an error instead."""
    trajectory_offset_s: float | None = None
    """With ``--trajectory``: the trajectory's time (its own clock, seconds) at the video's first
    frame; None takes its first sample."""
    trajectory_up: str = "z"
    """With a TUM ``--trajectory``: the world axis that points up (``z``: gravity-aligned SLAM and
    VIO, ``y``: ARKit and ARCore), or ``estimate`` (a visual-only SLAM whose world is its first
    camera's: up from vertical lines, else the partner's stance levelled with the direction of
    travel; on a rendered walk that tilted up by ~16 deg, docs/decisions.md). An Aria file's
    own gravity is used whatever this says."""
    device_from_camera: tuple[float, ...] | None = None
    """With ``--trajectory``: the camera's pose on the tracked device, (tx, ty, tz, qx, qy, qz, qw)
    or a flat 4x4; None when the trajectory is the camera's own (TUM)."""
    threads: int = -1
    """Threads for COLMAP's extraction, matching and mapping (-1: all cores). With 1 the same
    frames give bit-identical cameras; with several, the bundle adjustment's sums run in another
    order each time and may start from another pair (tests/test_scene.py: the same frames registered,
    the same cameras up to SfM's similarity within 1% of the path)."""
    dense: str = "cpu"
    """The scene mesh beyond the ground: ``cpu`` (plane-sweep depth maps of keyframes fused by
    Open3D's TSDF, :mod:`egomocap.scene.dense`), ``colmap`` (COLMAP's patch-match and Poisson;
    needs pycolmap with CUDA, else the CPU path with a warning) or ``none`` (the ground's height
    field only). Only where SfM gives the world: a camera that only turns sees no depth."""
    dense_keyframes: int = 30
    """Keyframes for the CPU dense step (its time grows linearly with them)."""
    mapping_budget_s_per_frame: float = 3.0
    """Seconds COLMAP's mapper may spend on one attempt, per frame (at least 90 s; twice that where
    the attempt matches every pair); where it runs out, the models made so far are kept. 0: no
    limit (COLMAP's own)."""
    retry: bool = True
    """When the first attempt leaves frames unregistered, try again: wider matching with a relaxed
    initialisation, then plain COLMAP's own settings (no masks), and keep the attempt that
    registered most (``scene.stage.attempts``; each is recorded in ``sfm/report.json``)."""
    chunk_frames: int = 300
    """A clip longer than 1.5 times this many frames is mapped in chunks of this many, merged
    through the frames they share (``scene/chunks.py``), so that no bundle adjustment spans the
    whole clip; 0 maps every clip in one piece."""
    chunk_overlap: int = 30
    """Frames that consecutive chunks share (under half a chunk)."""


@dataclass
class FitStage:
    """One named stage of the multi-stage optimisation (the paper's Sec. 3.5)."""

    name: str
    iterations: int
    lr: float
    w_contact: float = 0.0
    w_temporal: float = 0.0
    optimise_cameras: bool = False
    optimise_scale: bool = False


def _default_stages() -> list[FitStage]:
    # The paper's schedule: data terms only; then contact (0.1) with cameras frozen, solving S;
    # then temporal (0.1) with cameras free. ``optimise_scale`` takes effect only with
    # ``FitConfig.hold_scale`` false: by default S is solved in closed form before the contact
    # stage and held.
    return [
        FitStage("data", iterations=300, lr=0.03),
        FitStage("contact", iterations=150, lr=0.01, w_contact=0.1, optimise_scale=True),
        FitStage("temporal", iterations=150, lr=0.01, w_contact=0.1, w_temporal=0.1,
                 optimise_cameras=True, optimise_scale=True),
    ]


HEIGHT_RANGE_M = (0.5, 2.6)


def check_height(height: float | None, where: str) -> None:
    """Raise if ``height`` (metres) is not a person's standing height; ``where`` names the flag or key."""
    lo, hi = HEIGHT_RANGE_M
    if height is not None and not lo < height < hi:
        raise InputError(f"{where} {height}: expected a standing height in metres (e.g. 1.72)")


@dataclass
class FitConfig:
    body: str = "anny"
    """Body model: ``anny`` (default, ships with the package) or ``smplx`` (needs model files)."""
    body_model_path: str | None = None
    """Folder or file of the SMPL-X model; falls back to $EGOMOCAP_SMPLX_PATH."""
    method: str = "full"
    """``em`` | ``em+ec`` | ``em+et`` | ``full``: the paper's four ablation rows."""
    sigma_joint_px: float = 100.0
    """Geman-McClure sigma of the reprojection term, pixels (SMPLify-X's)."""
    outlier_px: float | None = 15.0
    """At 30, 50 and 70% of the data stage, detections farther than this from the fit (and than
    ``outlier_ratio`` times the frame's median residual) are dropped; None keeps them all."""
    outlier_ratio: float = 3.0
    border_px: float = 0.0
    """A detection within this many pixels of the image edge only says the joint is there or
    beyond the edge: the reprojection residual toward the outside is not penalised. Off by
    default: it traded 2D and world error for MPJPE (docs/decisions.md)."""
    fill_undetected: bool = True
    """Methods with the temporal term (``em+et``, ``full``) place frames where the partner was not
    detected between their detected neighbours in the world before each stage; False leaves
    them where they fall. The per-frame methods never fill."""
    sigma_contact: float = 0.05
    """Geman-McClure sigma of the contact term, metres (body units); 0.05 keeps a basin wide enough
    for grounds noisy by centimetres (docs/decisions.md)."""
    contact: str = "nearest"
    """``nearest``: per frame, only the contact group (a sole, the buttocks, the back, a palm)
    nearest the scene is pulled onto it; ``all``: every contact vertex, as the paper sums."""
    sigma_temporal: float = 0.05
    """Geman-McClure sigma of the acceleration term, metres per frame^2."""
    pose_prior_file: str | None = None
    """A learned pose prior from ``egomocap train-prior`` (added to the body's own: for anny, joint limits
    and an L2 towards the rest pose); None: the body's own only."""
    motion_prior_file: str | None = None
    """A learned motion prior from ``egomocap train-prior --motion-out`` (``body.motion_prior``),
    charged beside the temporal term in the stages that have it, at ``w_motion``; None: none. Its
    frame rate must be the run's."""
    w_motion: float = 0.1
    """Its weight. 0.1: held-out mocap at the keypoint level, full's PA-MPJPE 114 -> 101 mm, PJE-P
    17.0 -> 20.6 px; 0.01: 106 mm, 17.7 px (docs/decisions.md, *The learned priors*)."""
    w_shape: float = 1.0
    w_pose: float = 1.0
    w_bones3d: float = 0.3
    """Weight of the detector's 3D bone directions (``fitting.terms.Bones3D``, where the keypoints
    carry BlazePose's 3D points: the MediaPipe detector's), per bone; 0 turns the term off. 0.3
    (with the 3D start): the rendered suite's full MPJPE 163 -> 117 mm, PA-MPJPE 99 -> 75 (without
    the start, 0.1: 127 / 81, 0.3: 118 / 76, 1: 118 / 78; docs/decisions.md, *BlazePose's 3D bones*)."""
    sigma_bones3d: float = 0.5
    """Its Geman-McClure sigma on the distance of two unit directions (0.5: about 29 degrees)."""
    pose3d_iterations: int = 200
    """Iterations of the detector's 3D start (``fitting.energy.pose3d_stage``) before the method's
    stages, where the keypoints carry BlazePose's 3D points and ``w_bones3d`` is on; 0: none."""
    partner_height: float | None = None
    """The partner's standing height in metres, when known: it fixes the body's size, and so the
    scale S, which otherwise rests on the shape prior's adult mean (1.69 m for anny)."""
    wearer_height: float | None = None
    """The camera wearer's standing height in metres, when known: the camera's height above the
    SfM ground over the wearer's eye height (0.936 of the stature) is a second cue to S, beside
    the partner's size (``fitting.scale_prior``); unknown, the population's eye height, 1.58 m."""
    w_eye_height: float = 1.0
    """Weight of that eye-height cue (1: weighed as the population's spread says); 0 turns it off."""
    hold_scale: bool = True
    """True: S is solved before the contact stage in closed form (where the data stage's bodies
    stand on the SfM ground, fused with the eye-height cue; ``fitting.scale_prior``) and held
    through the later stages; False: the stages marked ``optimise_scale`` move it from there with
    Adam, as the paper does (biased S up on the benchmark: docs/decisions.md). Without a ground
    plane the stages solve S either way."""
    fingers: bool = True
    """Fit the finger joints to the hand keypoints (when the keypoints have hands and the body
    has fingers); False leaves the fingers straight and the hand points only orient the wrists."""
    w_hand_shape: float = 0.03
    """Weight of the hands' 2D shape term (``fitting.terms.HandShape``) when the fingers are fitted."""
    sigma_hand_shape: float = 0.3
    """Its Geman-McClure sigma, in units of the detected hand's size (the median distance of its
    points from their median)."""
    w_finger_smoothness: float = 10.0
    """Weight of the fingers' frame-to-frame smoothness (``fitting.terms.Smoothness``)."""
    finger_iterations: int = 50
    """Iterations of the fingers' own stage (``fitting.energy.finger_stage``), after the method's:
    the fingers alone move, the body held; 0: no such stage."""
    finger_stage_w_hand_shape: float = 3.0
    """The hands' 2D shape term's weight in the fingers' stage."""
    finger_stage_w_smoothness: float = 3.0
    """The fingers' smoothness weight in the fingers' stage."""
    face: bool = True
    """Fit the face landmarks (when the keypoints have them and the body has face points): they
    turn the head, and move SMPL-X's jaw and expression; False leaves the head to the body's
    nose, eyes and ears, and the face neutral."""
    w_face: float = 0.3
    """Weight of the face's 2D shape term (``fitting.terms.FaceShape``), per landmark."""
    sigma_face: float = 0.3
    """Its Geman-McClure sigma, in units of the detected face's size (the median distance of its
    51 points from their median)."""
    w_face_smoothness: float = 10.0
    """Weight of the face parameters' frame-to-frame smoothness (SMPL-X's jaw and expression)."""
    face_iterations: int = 30
    """Iterations of the face's stage (``fitting.energy.face_stage``), after the method's."""
    shape_per_frame: bool = False
    """Data stage: True, one shape per frame, then their median (the paper); False (default), one
    shape shared by all frames from the start: equal accuracy, ~6x faster per iteration
    (docs/decisions.md)."""
    stages: list[FitStage] = field(default_factory=_default_stages)


# -- value checks -----------------------------------------------------------------------------
# Each key's allowed values, checked whenever a config is built (file, run.json or flags), so a
# bad value is one line naming the key, never a hang or a traceback later.
CHOICES = {
    "detect.mode": ("video", "image"),
    "detect.openpose_skeleton": ("auto", "body25", "body25b", "coco18"),
    "sfm.matcher": ("sequential", "exhaustive", "vocabtree"),
    "sfm.mapper": ("incremental", "global"),
    "sfm.dense": ("cpu", "colmap", "none"),
    "sfm.trajectory_up": ("z", "y", "-y", "-z", "estimate"),
    "fit.body": ("anny", "smplx"),
    "fit.method": ("em", "em+ec", "em+et", "full"),
    "fit.contact": ("nearest", "all"),
}
POSITIVE = ("fit.face_iterations", "video.fps", "video.max_size", "video.max_frames", "detect.max_people", "detect.scan_every",
            "sfm.max_features", "sfm.dense_keyframes",
            "fit.sigma_joint_px", "fit.sigma_contact", "fit.sigma_temporal", "fit.sigma_hand_shape", "fit.sigma_face",
            "fit.sigma_bones3d", "fit.outlier_px", "fit.outlier_ratio")
FRACTION = ("detect.min_confidence", "detect.min_detected", "sfm.min_registered")
NON_NEGATIVE = ("fit.border_px", "fit.w_shape", "fit.w_pose", "fit.w_eye_height", "fit.w_hand_shape",
                "fit.w_finger_smoothness", "fit.finger_iterations", "fit.finger_stage_w_hand_shape",
                "fit.finger_stage_w_smoothness", "fit.w_face", "fit.w_face_smoothness", "fit.w_bones3d",
                "fit.pose3d_iterations", "fit.w_motion", "sfm.chunk_frames", "sfm.chunk_overlap")


def people_ids(people: str, where: str = "detect.people") -> str | list[int]:
    """``partner``, ``all``, or the track ids of ``detect.people`` ("3,5" -> [3, 5]); raises
    :class:`InputError` naming ``where`` for anything else."""
    if people in ("partner", "all"):
        return people
    try:
        ids = [int(x) for x in str(people).split(",") if x.strip()]
    except ValueError:
        ids = []
    if not ids or any(i < 0 for i in ids):
        raise InputError(f"{where} {people!r}: expected partner, all, or track ids such as 3,5 "
                         "(see keypoints_tracks.png)")
    return ids


def validate(cfg: "RunConfig", where: str = "config", flags: dict[str, str] | None = None) -> None:
    """Raise :class:`InputError` naming the key if any value is out of its range.

    ``flags`` maps a key (``video.fps``) to the command-line flag that set it (``--fps``), so the
    message names what the user typed.
    """
    import math

    flags = flags or {}

    def get(key):
        sec, name = key.split(".")
        return getattr(getattr(cfg, sec), name)

    def at(key):
        return f"{flags[key]} {get(key)}" if key in flags else f"{where}: {key} = {get(key)!r}"

    for key, allowed in CHOICES.items():
        if get(key) not in allowed:
            raise InputError(f"{at(key)}: expected one of {', '.join(allowed)}")
    for key in POSITIVE:
        v = get(key)
        if v is not None and not (math.isfinite(v) and v > 0):
            raise InputError(f"{at(key)}: must be positive" + (" (at least 1)" if key == "video.max_frames" else ""))
    for key in FRACTION:
        v = get(key)
        if not (math.isfinite(v) and 0 <= v <= 1):
            raise InputError(f"{at(key)}: expected a fraction between 0 and 1")
    for key in NON_NEGATIVE:
        v = get(key)
        if not (math.isfinite(v) and v >= 0):
            raise InputError(f"{at(key)}: must be zero or positive")
    people_ids(cfg.detect.people, flags.get("detect.people", f"{where}: detect.people"))
    check_height(cfg.fit.partner_height, flags.get("fit.partner_height", f"{where}: fit.partner_height"))
    check_height(cfg.fit.wearer_height, flags.get("fit.wearer_height", f"{where}: fit.wearer_height"))
    for i, st in enumerate(cfg.fit.stages):
        if st.iterations < 0 or not (math.isfinite(st.lr) and st.lr > 0):
            raise InputError(f"{where}: fit.stages[{i}] ({st.name}): iterations must be >= 0 and lr positive")
    if cfg.sfm.chunk_frames and not cfg.sfm.chunk_overlap < cfg.sfm.chunk_frames // 2:
        raise InputError(f"{where}: sfm.chunk_overlap = {cfg.sfm.chunk_overlap}: must be under half of "
                         f"sfm.chunk_frames ({cfg.sfm.chunk_frames})")
    if cfg.sfm.intrinsics is not None:
        k = cfg.sfm.intrinsics
        if len(k) != 4 or not all(math.isfinite(v) for v in k) or k[0] <= 0 or k[1] <= 0:
            raise InputError(f"{where}: sfm.intrinsics = {list(k)}; expected positive fx, fy and cx, cy in pixels")


@dataclass
class RunConfig:
    video: VideoConfig = field(default_factory=VideoConfig)
    detect: DetectConfig = field(default_factory=DetectConfig)
    sfm: SfmConfig = field(default_factory=SfmConfig)
    fit: FitConfig = field(default_factory=FitConfig)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any], source: str = "config") -> "RunConfig":
        cfg = _build(cls, d, source)
        validate(cfg, source)
        return cfg

    def save(self, path: str | Path) -> None:
        from .atomic import write_json, write_text

        path = Path(path)
        if path.suffix in (".yaml", ".yml"):
            write_text(path, yaml.safe_dump(self.to_dict(), sort_keys=False))
        else:
            write_json(path, self.to_dict())

    @classmethod
    def load(cls, path: str | Path, base: dict[str, Any] | None = None) -> "RunConfig":
        """The config in a YAML or JSON file; with ``base`` (a run folder's saved config), the
        file's keys over it, so a file that sets only ``sfm:`` keeps the run's other settings."""
        path = Path(path)
        if not path.is_file():
            raise InputError(f"{path}: config file not found")
        try:
            text = path.read_text()
            d = json.loads(text) if path.suffix == ".json" else yaml.safe_load(text)
        except (json.JSONDecodeError, yaml.YAMLError) as e:
            raise InputError(f"{path}: not valid {'JSON' if path.suffix == '.json' else 'YAML'} ({e})") from e
        if not isinstance(d, dict):
            raise InputError(f"{path}: expected a mapping of stage sections at the top level")
        return cls.from_dict(_over(base, d) if base is not None else d, source=str(path))


def _over(base: dict[str, Any], d: dict[str, Any]) -> dict[str, Any]:
    """``d`` laid over ``base``: mappings merged key by key, any other value replaced."""
    out = dict(base)
    for k, v in d.items():
        out[k] = _over(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _build(cls: type, d: dict[str, Any], where: str) -> Any:
    """Construct a (nested) dataclass from a dict, rejecting unknown keys by name."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = set(d) - set(fields)
    if unknown:
        raise InputError(f"{where}: unknown option(s) {sorted(unknown)} for {cls.__name__}; "
                         f"known: {sorted(fields)}")
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for name, value in d.items():
        default = getattr(cls(), name) if _has_defaults(cls) else None
        if dataclasses.is_dataclass(default):
            if not isinstance(value, dict):
                raise InputError(f"{where}.{name}: expected a section (a mapping), got {value!r}")
            kwargs[name] = _build(type(default), value, f"{where}.{name}")
        elif name == "stages":
            if not isinstance(value, list) or not all(isinstance(s, dict) for s in value):
                raise InputError(f"{where}.stages: expected a list of stage mappings")
            kwargs[name] = [_build(FitStage, s, f"{where}.stages[{i}]") for i, s in enumerate(value)]
        elif name == "intrinsics" and isinstance(value, list | tuple):
            try:
                kwargs[name] = tuple(float(v) for v in value)
            except (TypeError, ValueError):
                raise InputError(f"{where}.intrinsics: expected four numbers fx, fy, cx, cy") from None
        else:
            kwargs[name] = _typed(value, hints.get(name), f"{where}.{name}")
    missing = [f.name for f in dataclasses.fields(cls) if f.name not in kwargs
               and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]
    if missing:
        raise InputError(f"{where}: missing required option(s) {missing}")
    return cls(**kwargs)


def _typed(value: Any, hint: Any, where: str) -> Any:
    """``value`` checked against the field's type (int, float, str, bool, optional of these)."""
    args = typing.get_args(hint)
    optional = type(None) in args
    base = next((a for a in args if a is not type(None)), hint) if args else hint
    if value is None:
        if optional:
            return None
        raise InputError(f"{where}: a value is required (got null)")
    if base is bool:
        if isinstance(value, bool):
            return value
    elif base is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif base is float:
        if isinstance(value, int | float) and not isinstance(value, bool):
            return float(value)
    elif base is str:
        if isinstance(value, str):
            return value
    else:
        return value
    raise InputError(f"{where}: expected {'an' if base is int else 'a'} {base.__name__}"
                     f"{' or null' if optional else ''}, got {value!r}")


def _has_defaults(cls: type) -> bool:
    return all(f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING
               for f in dataclasses.fields(cls))
