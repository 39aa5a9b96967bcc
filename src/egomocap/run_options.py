"""The options of one run: a config file (or a run folder's saved config), then flags, checked.

``egomocap run``'s flags and ``egomocap batch``'s manifest columns go through the same
:func:`build_config`, so a clip in a batch runs exactly as ``egomocap run`` with those flags would.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

from .cli_options import FLAG_KEYS  # option -> config key, from the one table of options
from .config import RunConfig
from .errors import InputError


def build_config(config: Optional[Path], *, all_frames=False, intrinsics=None, base: dict | None = None,
                 named=None, **overrides) -> RunConfig:
    """The run's config: a file (its keys over a run folder's saved config where ``base`` is one),
    or that saved config, or the defaults; then the flags
    given on the command line, checked together (``config.validate``). ``named(option)`` is how
    messages name an option (default: its flag, ``--max-frames``; a batch manifest names its
    file, row and column)."""
    named = named or (lambda name: "--" + name.replace("_", "-"))
    from .config import validate

    if config is not None:
        cfg = RunConfig.load(config, base=base)
    elif base is not None:
        cfg = RunConfig.from_dict(base, source="run.json")
    else:
        cfg = RunConfig()
    flags = {}
    for name, value in overrides.items():
        if value is None:
            continue
        key = FLAG_KEYS[name]
        sec, field = key.split(".")
        setattr(getattr(cfg, sec), field, str(value) if isinstance(value, Path) else value)
        flags[key] = named(name)
    if all_frames:
        cfg.video.fps = None
    if intrinsics is not None:
        cfg.sfm.intrinsics = parse_intrinsics(intrinsics, named("intrinsics"))
    validate(cfg, str(config) if config is not None else "run.json" if base is not None else "config", flags)
    return cfg


def check_source_fps(value: float | None, flag: str = "--source-fps") -> None:
    """A frame rate given for an image folder (or over a video's) must be positive."""
    if value is not None and not value > 0:
        raise InputError(f"{flag} {value}: must be positive")


def parse_intrinsics(value: str, flag: str = "--intrinsics") -> tuple[float, float, float, float]:
    """``fx,fy,cx,cy``, or a JSON/YAML calibration file with fx, fy, cx, cy or a 3x3 ``K``."""
    import yaml

    path = Path(value)
    if path.is_file():
        try:
            d = yaml.safe_load(path.read_text())  # YAML is a superset of JSON
            if "K" in d:
                K = [[float(v) for v in row] for row in d["K"]]
                return K[0][0], K[1][1], K[0][2], K[1][2]
            return tuple(float(d[k]) for k in ("fx", "fy", "cx", "cy"))  # type: ignore[return-value]
        except (yaml.YAMLError, TypeError, KeyError, IndexError, ValueError) as e:
            raise InputError(f"{path}: calibration file needs fx, fy, cx, cy or a 3x3 K ({e})") from None
    try:
        vals = tuple(float(v) for v in value.split(","))
    except ValueError:
        vals = ()
    if len(vals) != 4:
        raise InputError(f"{flag} {value}: expected four numbers fx,fy,cx,cy or a calibration file")
    return vals  # type: ignore[return-value]
