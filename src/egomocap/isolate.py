"""Run a function in a child process, so that a native crash in it is an error, not the end.

pycolmap's incremental mapper was seen to abort the whole Python process on a panning clip. A
function run through :func:`run_in_child` returns its (picklable) result; an
:class:`~egomocap.errors.EgomocapError` it raises is raised again here with the same message; any
other exception becomes an ``EgomocapError`` naming it; and a child killed by a signal (abort,
segfault, out of memory) becomes an ``EgomocapError`` that says so. On Linux the child is
killed when the process that started it dies by any signal (``SIGTERM`` from a batch's
scheduler included), so no COLMAP process is left running for nobody.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import sys
from typing import Any, Callable

from . import errors
from .errors import EgomocapError


def run_in_child(fn: Callable[..., Any], *args: Any, what: str = "the child process", hint: str = "") -> Any:
    ctx = mp.get_context("spawn")  # never fork a process that holds torch's and MediaPipe's threads
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(child, fn, args, os.getpid()), daemon=True)
    proc.start()
    child.close()
    try:
        msg = parent.recv()
    except EOFError:
        msg = None
    except KeyboardInterrupt:
        proc.terminate()
        proc.join()
        raise
    finally:
        parent.close()
    proc.join()
    if msg is None:
        code = proc.exitcode
        how = f"signal {signal.Signals(-code).name}" if code is not None and code < 0 else f"exit code {code}"
        raise EgomocapError(f"{what} crashed ({how}){'; ' + hint if hint else ''}")
    kind, payload = msg
    if kind == "ok":
        return payload
    cls, text = payload
    raise getattr(errors, cls, EgomocapError)(text)


def die_with_parent(parent_pid: int) -> None:
    """Ask Linux to SIGKILL this process when its parent dies (``prctl(PR_SET_PDEATHSIG)``): a
    parent killed by a signal runs no exit handler, and ``daemon=True`` alone would leave the child
    running. Where the parent died before the request took effect, exit at once."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    PR_SET_PDEATHSIG = 1
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    except (OSError, AttributeError):
        return
    if os.getppid() != parent_pid:
        os._exit(1)


def _child(conn, fn, args, parent_pid: int) -> None:
    die_with_parent(parent_pid)
    try:
        out = ("ok", fn(*args))
    except EgomocapError as e:
        out = ("error", (type(e).__name__, str(e)))
    except Exception as e:  # noqa: BLE001 - a library's own error, named
        out = ("error", ("EgomocapError", f"{type(e).__name__}: {e}"))
    conn.send(out)
    conn.close()
