"""Reading a learned prior's file (the pose mixture, the motion prior): one line for a missing file
or one that is not what it should be."""

from __future__ import annotations

from pathlib import Path
from typing import Callable, TypeVar

import numpy as np

from ..errors import InputError

T = TypeVar("T")


def load_prior(path: Path, what: str, writer: str, build: Callable[[np.lib.npyio.NpzFile], T]) -> T:
    """``build(npz)`` of the file at ``path``; InputError naming the file where it is missing or
    ``build`` finds a key missing or a value wrong (``what``: "pose prior"; ``writer``: the command
    that writes such files)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: {what} file not found")
    try:
        with np.load(path) as z:
            return build(z)
    except (KeyError, ValueError, OSError) as e:
        raise InputError(f"{path}: not a {what} written by '{writer}' ({e})") from e
