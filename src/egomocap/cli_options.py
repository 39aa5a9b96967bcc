"""The command line's options, each declared once, typed and defaulted by the config dataclasses.

:data:`OPTIONS` lists every option the pipeline commands share. One that sets a config value
names its key (``video.fps``): its type comes from that field of :class:`~egomocap.config.RunConfig`
and its help ends with the field's default, so the CLI cannot drift from the config that
``config.validate`` checks. :func:`with_options` adds the named options to a command, so
``run``, ``detect``, ``sfm`` and ``fit`` list names instead of repeating parameters, and
:data:`FLAG_KEYS` (option -> config key) is derived from the same table.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Optional

import typer

from .config import RunConfig


@dataclass(frozen=True)
class Option:
    help: str
    key: str | None = None  # the config key it sets; None for a run input or a command's own
    type: Any = None  # for options that set no config key
    flags: tuple[str, ...] = ()  # default: --name-with-dashes
    default: Any = None


OPTIONS: dict[str, Option] = {
    "out": Option("Run folder to write (created if missing).", type=Optional[Path], flags=("--out", "-o")),
    "config": Option("YAML or JSON config file (on a run folder: its keys over the run's saved config); "
                     "flags override it.", type=Optional[Path], flags=("--config", "-c")),
    "fps": Option("Subsample the video to this frame rate.", key="video.fps"),
    "all_frames": Option("Keep every frame (no temporal subsampling).", type=bool, default=False),
    "max_size": Option("Cap the long side of frames, pixels.", key="video.max_size"),
    "max_frames": Option("Keep at most this many frames.", key="video.max_frames"),
    "source_fps": Option("Frame rate of an image folder (or override a video's).", type=Optional[float]),
    "force": Option("Redo this stage (frames, detect, sfm, fit) and those after it; repeatable.",
                    type=list[str], default=[]),
    "keypoints": Option("Use these keypoints instead of the detector: openpose:DIR (OpenPose JSON folder) or a "
                        "keypoints .npz.", type=Optional[str]),
    "person": Option("Track id of the person to follow when several are in view.", key="detect.person"),
    "people": Option("Who to fit: partner, all (everyone tracked, in one world with one scale), or track ids "
                     "3,5 besides the partner.", key="detect.people"),
    "detect_mode": Option("MediaPipe mode: video (tracking) or image (per frame).", key="detect.mode"),
    "colmap_model": Option("Use this COLMAP sparse model folder instead of running SfM.", type=Optional[Path]),
    "scene_mesh": Option("Use this scene mesh (PLY/OBJ) instead of building one.", type=Optional[Path]),
    "intrinsics": Option("Fixed intrinsics fx,fy,cx,cy in pixels of the kept frames, or a JSON/YAML file with them "
                         "(or K).", type=Optional[str]),
    "matcher": Option("COLMAP matcher: sequential, exhaustive or vocabtree.", key="sfm.matcher"),
    "dense": Option("Scene mesh beyond the ground: cpu (depth maps fused on the CPU), colmap (COLMAP's patch-match, "
                    "needs CUDA) or none (the ground only).", key="sfm.dense"),
    "trajectory": Option("The headset's camera trajectory instead of SfM: TUM (t tx ty tz qx qy qz qw) or Aria MPS "
                         "closed_loop_trajectory.csv; metric, so S is 1.", type=Optional[Path]),
    "trajectory_offset": Option("The trajectory's time (its clock, seconds) at the video's first frame (default: "
                                "its first sample).", key="sfm.trajectory_offset_s"),
    "body": Option("Body model: anny or smplx.", key="fit.body"),
    "body_model_path": Option("SMPL-X model file or folder (else $EGOMOCAP_SMPLX_PATH).", key="fit.body_model_path"),
    "method": Option("Fitting method: em, em+ec, em+et or full.", key="fit.method"),
    "partner_height": Option("The partner's standing height in metres, when known: fixes the body size and so the "
                             "scene scale.", key="fit.partner_height"),
    "wearer_height": Option("The camera wearer's standing height in metres, when known: the camera's height above "
                            "the ground then measures the scene scale.", key="fit.wearer_height"),
    "verbose": Option("Log each step.", type=bool, flags=("--verbose", "-v"), default=False),
}

# option -> the config key it sets (validation messages name the flag the user typed)
FLAG_KEYS = {name: o.key for name, o in OPTIONS.items() if o.key is not None}


def _config_field(key: str) -> tuple[Any, Any]:
    """(type hint, default) of a config key such as ``video.fps``."""
    sec, name = key.split(".")
    section = type(getattr(RunConfig(), sec))
    hint = typing.get_type_hints(section)[name]
    default = next(f for f in dataclasses.fields(section) if f.name == name).default
    return hint, default


def _cli_type(name: str, hint: Any) -> Any:
    """The config's type as the CLI takes it: optional (unset = the config's value), with paths
    for ``*_path`` strings."""
    if name.endswith("_path"):
        return Optional[Path]
    args = [a for a in typing.get_args(hint) if a is not type(None)] or [hint]
    return Optional[args[0]]


def parameter(name: str) -> inspect.Parameter:
    o = OPTIONS[name]
    flags = o.flags or ("--" + name.replace("_", "-"),)
    if o.key is not None:
        hint, default = _config_field(o.key)
        kind = _cli_type(name, hint)
        help_ = o.help + ("" if default is None else f" (default {default})")
        return inspect.Parameter(name, inspect.Parameter.KEYWORD_ONLY, annotation=kind,
                                 default=typer.Option(None, *flags, help=help_))
    return inspect.Parameter(name, inspect.Parameter.KEYWORD_ONLY, annotation=o.type,
                             default=typer.Option(o.default, *flags, help=o.help))


def with_options(*names: str) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Add the named :data:`OPTIONS` to a command whose function takes ``**options`` after its own
    parameters; the command receives them as keyword arguments."""
    def decorate(fn: Callable[..., Any]) -> Callable[..., Any]:
        hints = typing.get_type_hints(fn)
        own = [p.replace(annotation=hints.get(p.name, p.annotation))
               for p in inspect.signature(fn).parameters.values() if p.kind is not inspect.Parameter.VAR_KEYWORD]
        params = own + [parameter(n) for n in names]

        @functools.wraps(fn)
        def command(**kwargs: Any) -> Any:
            return fn(**kwargs)

        command.__signature__ = inspect.Signature(params)  # type: ignore[attr-defined]
        command.__annotations__ = {p.name: p.annotation for p in params}
        del command.__wrapped__  # typer reads the signature above, not the wrapped function's
        return command
    return decorate
