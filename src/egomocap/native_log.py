"""What native libraries write to the process's stderr, into a file of the run folder.

MediaPipe's graphs (TensorFlow Lite, absl logging) print a dozen lines of their own on every
run ("Created TensorFlow Lite XNNPACK delegate", "Feedback manager requires a model with a
single signature inference", ...), from C++ threads, straight to file descriptor 2. No
environment variable or Python setting quiets them (``GLOG_minloglevel`` and
``TF_CPP_MIN_LOG_LEVEL`` change nothing in mediapipe 0.10.21; measured), so
:func:`native_stderr_to` points descriptor 2 at a file for the duration, and gives Python's own
stderr (logging, progress bars, our warnings) a copy of the terminal, so that only the native
lines move. COLMAP's log has its own switch (``scene/colmap_log.py``).
"""

from __future__ import annotations

import contextlib
import io
import logging
import os
import sys
from pathlib import Path
from typing import Iterator


def _writes_to_fd2(stream) -> bool:
    try:
        return stream.fileno() == 2
    except (AttributeError, OSError, ValueError, io.UnsupportedOperation):
        return False


@contextlib.contextmanager
def native_stderr_to(path: Path) -> Iterator[None]:
    """Descriptor 2 into ``path`` (appended) inside the block; Python's stderr unchanged."""
    path.parent.mkdir(parents=True, exist_ok=True)
    target = open(path, "ab")  # first: a file that cannot be opened changes nothing
    for s in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            s.flush()
    saved = os.dup(2)
    python_stderr = sys.stderr
    terminal = None
    handlers: list[logging.StreamHandler] = []
    try:
        if _writes_to_fd2(python_stderr):  # sys.stderr writes to descriptor 2 itself: give it the terminal's copy
            terminal = os.fdopen(os.dup(saved), "w", buffering=1, errors="backslashreplace",
                                 encoding=getattr(python_stderr, "encoding", None) or "utf-8")
            sys.stderr = terminal
            loggers = [logging.getLogger()] + [lg for lg in logging.Logger.manager.loggerDict.values()
                                               if isinstance(lg, logging.Logger)]
            for h in (h for lg in loggers for h in lg.handlers):
                if isinstance(h, logging.StreamHandler) and h.stream is python_stderr:
                    h.setStream(terminal)
                    handlers.append(h)
        os.dup2(target.fileno(), 2)
        yield
    finally:
        target.close()
        if terminal is not None:
            terminal.flush()
            sys.stderr = python_stderr
            for h in handlers:
                h.setStream(python_stderr)
        os.dup2(saved, 2)
        os.close(saved)
        if terminal is not None:
            terminal.close()
