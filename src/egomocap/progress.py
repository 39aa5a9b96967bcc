"""Progress bars on a terminal only: in a log file or a CI job they are escape-code noise, and the
stages' log lines (``run.log``, ``--verbose``) say the same thing."""

from __future__ import annotations

import sys
from typing import Any


def bar(iterable: Any = None, **kwargs: Any):
    from tqdm import tqdm

    return tqdm(iterable, disable=not sys.stderr.isatty(), **kwargs)
