"""Progress bars on a terminal only: in a log file or a CI job they are escape-code noise, and the
stages' log lines (``run.log``, ``--verbose``) say the same thing.

And Ctrl-C that comes back: the command line installs :func:`catch_interrupts`, whose SIGINT
handler remembers the interrupt as well as raising it, and every loop over frames that runs
through :func:`bar` raises it again at its next item. A SIGINT sent about a second after
``egomocap run`` started was lost (the run went on to its end; measured in session 15): a
KeyboardInterrupt raised inside a C extension's import comes out as that import's ImportError,
which an optional import on the way catches. The command line also reports any error after a
SIGINT as the interrupt (exit 130).
"""

from __future__ import annotations

import signal
import sys
from typing import Any

_interrupted = False


def catch_interrupts() -> None:
    """SIGINT raises KeyboardInterrupt, as Python's own handler does, and is remembered."""
    def handler(signum, frame):
        global _interrupted
        _interrupted = True
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, handler)


def interrupted() -> bool:
    """Whether a SIGINT came since :func:`catch_interrupts`."""
    return _interrupted


def check_interrupted() -> None:
    """Raise KeyboardInterrupt if a SIGINT came (and was swallowed on its way)."""
    if _interrupted:
        raise KeyboardInterrupt


def _checked(items):
    for x in items:
        check_interrupted()
        yield x


def bar(iterable: Any = None, **kwargs: Any):
    from tqdm import tqdm

    t = tqdm(iterable, disable=not sys.stderr.isatty(), **kwargs)
    return t if iterable is None else _checked(t)
