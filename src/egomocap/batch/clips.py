"""The clips of a batch: video files, folders of videos, globs and manifests, each with its options.

A manifest is a CSV (a header row, then one row per clip) or a YAML list of mappings. Its
``video`` column names the clip (relative to the manifest's folder); every other column is an
option of ``egomocap run`` under its flag's name with ``_`` for ``-`` (``wearer_height``,
``partner_height``, ``person``, ``intrinsics``, ``config``, ``max_frames``, ``method`` ...; see
:data:`OPTIONS`), and ``name`` sets the run folder's name. An empty cell leaves the option unset.
"""

from __future__ import annotations

import csv
import dataclasses
import glob
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..config import RunConfig
from ..errors import InputError
from ..run_options import FLAG_KEYS

VIDEO_SUFFIXES = (".mp4", ".mov", ".avi", ".mkv", ".webm", ".m4v", ".mpg", ".mpeg")
IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp")
MANIFEST_SUFFIXES = (".csv", ".yaml", ".yml")
# manifest columns besides the config flags of FLAG_KEYS: run inputs and the other run flags
PATH_OPTIONS = ("config", "keypoints", "colmap_model", "scene_mesh", "trajectory")
OTHER_OPTIONS = {"intrinsics": str, "all_frames": bool, "source_fps": float}
OPTIONS = (*FLAG_KEYS, *PATH_OPTIONS, *OTHER_OPTIONS)


@dataclass
class Clip:
    """One clip of a batch: its run folder's name, the video (or image folder), and its options."""

    name: str
    video: Path
    options: dict[str, Any] = field(default_factory=dict)
    origin: str = ""  # where its options were given, for messages ("clips.csv: row 3")

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "video": str(self.video), "options": dict(self.options), "origin": self.origin}


def collect(inputs: list[str]) -> list[Clip]:
    """Every clip the inputs name, in order, each once, with unique run-folder names."""
    clips: list[Clip] = []
    for text in inputs:
        path = Path(text)
        if any(c in text for c in "*?[") and not path.exists():
            matches = sorted(glob.glob(text, recursive=True))
            if not matches:
                raise InputError(f"{text}: no file matches this pattern")
            for m in matches:
                clips += _from_path(Path(m), text)
        elif not path.exists():
            raise InputError(f"{path}: no such file or folder")
        else:
            clips += _from_path(path, text)
    if not clips:
        raise InputError(f"{' '.join(inputs)}: no video or image folder found")
    seen: set[Path] = set()
    unique = []
    for c in clips:
        key = c.video.resolve()
        if key not in seen:
            seen.add(key)
            unique.append(c)
    return _unique_names(unique)


def _from_path(path: Path, given: str) -> list[Clip]:
    if path.is_file() and path.suffix.lower() in MANIFEST_SUFFIXES:
        return read_manifest(path)
    if path.is_file():
        return [Clip(path.stem, path.absolute())]  # any other file is taken as a video; a bad one fails its clip
    videos = sorted(p for p in path.iterdir() if p.is_file() and p.suffix.lower() in VIDEO_SUFFIXES)
    if videos:
        return [Clip(p.stem, p.absolute()) for p in videos]
    if any(p.suffix.lower() in IMAGE_SUFFIXES for p in path.iterdir()):
        return [Clip(path.absolute().name, path.absolute())]  # a folder of frames is one clip
    raise InputError(f"{given}: a folder with no videos ({', '.join(VIDEO_SUFFIXES)}) and no images")


def read_manifest(path: Path) -> list[Clip]:
    """The clips of a CSV or YAML manifest, their options typed and checked by column name."""
    if path.suffix.lower() == ".csv":
        try:
            with open(path, newline="") as f:
                rows = list(csv.DictReader(f))
        except (OSError, csv.Error, UnicodeDecodeError) as e:
            raise InputError(f"{path}: not a readable CSV manifest ({e})") from None
        rows = [{k.strip(): v.strip() for k, v in r.items() if k is not None and v is not None and v.strip() != ""}
                for r in rows]
    else:
        import yaml

        try:
            rows = yaml.safe_load(path.read_text())
        except (OSError, yaml.YAMLError, UnicodeDecodeError) as e:
            raise InputError(f"{path}: not a readable YAML manifest ({e})") from None
        if isinstance(rows, dict) and "clips" in rows:
            rows = rows["clips"]
        if not isinstance(rows, list) or not all(isinstance(r, dict) for r in rows):
            raise InputError(f"{path}: a YAML manifest is a list of mappings, one per clip (or 'clips:' holding one)")
    clips = []
    for i, row in enumerate(rows):
        where = f"{path}: row {i + 1}"
        if not row.get("video"):
            raise InputError(f"{where}: no 'video' column")
        unknown = sorted(set(row) - set(OPTIONS) - {"video", "name"})
        if unknown:
            raise InputError(f"{where}: unknown column {unknown[0]!r}; the columns are video, name and "
                             f"{', '.join(OPTIONS)}")
        video = _relative(path, row["video"])
        options = {k: _typed(k, v, f"{where}, {k}") for k, v in row.items() if k not in ("video", "name") and v is not None}
        for k in PATH_OPTIONS:
            if k in options:
                value = str(options[k])
                prefix = "openpose:" if k == "keypoints" and value.startswith("openpose:") else ""
                options[k] = prefix + str(_relative(path, value[len(prefix):]))
        clips.append(Clip(str(row.get("name") or video.stem), video, options, origin=where))
    return clips


def _relative(manifest: Path, value: str) -> Path:
    p = Path(str(value)).expanduser()
    return (p if p.is_absolute() else manifest.parent / p).absolute()


def _typed(key: str, value: Any, where: str) -> Any:
    """A manifest value as the type of the option it sets (a CSV holds only text)."""
    kind = _option_type(key)
    if kind is str:
        return str(value)
    if isinstance(value, kind):  # YAML gives numbers and booleans typed
        return value
    text = str(value).strip()
    try:
        if kind is bool:
            if text.lower() in ("1", "true", "yes", "y"):
                return True
            if text.lower() in ("0", "false", "no", "n"):
                return False
            raise ValueError(text)
        if kind is int:
            f = float(text)
            if f != int(f):
                raise ValueError(text)
            return int(f)
        return float(text)
    except ValueError:
        raise InputError(f"{where}: expected {'true or false' if kind is bool else 'a number'}, got {text!r}") from None


def _option_type(key: str) -> type:
    if key in PATH_OPTIONS:
        return str
    if key in OTHER_OPTIONS:
        return OTHER_OPTIONS[key]
    sec, name = FLAG_KEYS[key].split(".")
    section = type(getattr(RunConfig(), sec))
    hint = typing.get_type_hints(section)[name]
    args = [a for a in typing.get_args(hint) if a is not type(None)] or [hint]
    return next((a for a in (bool, int, float) if a in args), str)


def _unique_names(clips: list[Clip]) -> list[Clip]:
    """Run-folder names: the clip's own, with its parent folder's added where two clips share one,
    and a number after that."""
    count: dict[str, int] = {}
    for c in clips:
        count[c.name] = count.get(c.name, 0) + 1
    out, used = [], set()
    for c in clips:
        name = _safe(c.name if count[c.name] == 1 else f"{c.video.parent.name}-{c.name}")
        base, k = name, 2
        while name in used:
            name, k = f"{base}-{k}", k + 1
        used.add(name)
        out.append(dataclasses.replace(c, name=name))
    return out


def _safe(name: str) -> str:
    keep = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in name).strip(".")
    return keep or "clip"
