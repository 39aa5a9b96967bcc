"""COLMAP's own log (glog) into a file of the run folder instead of the terminal."""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Iterator


@contextlib.contextmanager
def colmap_log_to(path: Path) -> Iterator[None]:
    """COLMAP's log lines into ``path`` inside the block, none on the terminal.

    glog's switches alone do not do it: ``pycolmap.bundle_adjustment`` turns ``alsologtostderr``
    back on (measured: its heading and timer lines, and every line after them, reached the
    terminal from the lens adjustment at the end of mapping), so descriptor 2 goes into the same
    file as well (``native_log``)."""
    import pycolmap

    from ..native_log import native_stderr_to

    lg = pycolmap.logging
    saved = (lg.logtostderr, lg.alsologtostderr, lg.stderrthreshold, lg.minloglevel)
    path.parent.mkdir(parents=True, exist_ok=True)
    lg.logtostderr = False
    lg.alsologtostderr = False
    lg.stderrthreshold = int(lg.ERROR)
    lg.minloglevel = int(lg.INFO)
    lg.set_log_destination(lg.INFO, str(path) + ".")
    try:
        with native_stderr_to(path):
            yield
    finally:
        lg.logtostderr, lg.alsologtostderr, lg.stderrthreshold, lg.minloglevel = saved
        _collect(path)


def _collect(path: Path) -> None:
    """glog writes ``PATH.<date>.<pid>`` files; append them to PATH and remove them."""
    parts = sorted(path.parent.glob(path.name + ".*"))
    with open(path, "a") as out:
        for p in parts:
            if p.is_file() and not p.is_symlink():
                out.write(p.read_text(errors="replace"))
            p.unlink()
