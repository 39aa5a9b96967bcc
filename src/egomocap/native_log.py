"""What native libraries write to the process's stderr (and stdout), into a file of the run folder.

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


def _writes_to_fd(stream, fd: int) -> bool:
    try:
        return stream.fileno() == fd
    except (AttributeError, OSError, ValueError, io.UnsupportedOperation):
        return False


def _flush_c_streams() -> None:
    with contextlib.suppress(Exception):
        import ctypes

        ctypes.CDLL(None).fflush(None)


@contextlib.contextmanager
def _descriptor_to(fd: int, target, name: str) -> Iterator[None]:
    """Descriptor ``fd`` onto the open file ``target`` inside the block; ``sys.<name>`` (and the
    logging handlers that write to it), where it writes to that descriptor itself, onto a copy of
    what the descriptor was (the terminal)."""
    saved = os.dup(fd)
    python_stream = getattr(sys, name)
    terminal = None
    handlers: list[logging.StreamHandler] = []
    try:
        if _writes_to_fd(python_stream, fd):
            terminal = os.fdopen(os.dup(saved), "w", buffering=1, errors="backslashreplace",
                                 encoding=getattr(python_stream, "encoding", None) or "utf-8")
            setattr(sys, name, terminal)
            loggers = [logging.getLogger()] + [lg for lg in logging.Logger.manager.loggerDict.values()
                                               if isinstance(lg, logging.Logger)]
            for h in (h for lg in loggers for h in lg.handlers):
                if isinstance(h, logging.StreamHandler) and h.stream is python_stream:
                    h.setStream(terminal)
                    handlers.append(h)
        os.dup2(target.fileno(), fd)
        yield
    finally:
        _flush_c_streams()  # printf's buffer, written inside the block, goes to the file
        if terminal is not None:
            terminal.flush()
            setattr(sys, name, python_stream)
            for h in handlers:
                h.setStream(python_stream)
        os.dup2(saved, fd)
        os.close(saved)
        if terminal is not None:
            terminal.close()


@contextlib.contextmanager
def native_stderr_to(path: Path, stdout: bool = False) -> Iterator[None]:
    """Descriptor 2 (and 1, with ``stdout``: LAPACK's error lines, which OpenCV's bundle adjusters
    print through ``printf``) into ``path`` (appended) inside the block; Python's own stderr and
    stdout unchanged."""
    path.parent.mkdir(parents=True, exist_ok=True)
    target = open(path, "ab")  # first: a file that cannot be opened changes nothing
    for s in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            s.flush()
    try:
        with contextlib.ExitStack() as stack:
            stack.enter_context(_descriptor_to(2, target, "stderr"))
            if stdout:
                stack.enter_context(_descriptor_to(1, target, "stdout"))
            yield
            for s in (sys.stdout, sys.stderr):  # what Python buffered for the terminal, before the swap back
                with contextlib.suppress(Exception):
                    s.flush()
    finally:
        target.close()
