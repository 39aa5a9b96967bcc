"""How many threads this process's libraries use: torch, OpenCV, OpenMP/BLAS, COLMAP.

Each library starts as many threads as the machine has cores. Two such processes side by side
on the same cores fight: torch's OpenMP threads spin while they wait for each other, and a fit
ran 8x slower beside one other fit on 2 cores (38x beside three). Two settings stop it
(docs/batch.md has the measurements):

- :func:`short_spins`: OpenMP threads spin 3,000 times before they sleep while they wait
  (``GOMP_SPINCOUNT=3000``; libgomp's own is 300,000), set by the command line before torch
  loads unless the user set the OpenMP wait variables;
- :func:`use_threads`: ``egomocap --threads N``, ``EGOMOCAP_THREADS=N`` and ``egomocap batch``
  (N = the CPUs of each clip's task) cap every library at N, in this process and the COLMAP child
  it spawns.
"""

from __future__ import annotations

import os

from .errors import InputError

ENV = "EGOMOCAP_THREADS"
# read at start-up by the OpenMP and BLAS runtimes of child processes (and of this one, if set
# before torch is imported)
RUNTIME_ENV = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")


# 3,000: alone, a 300-frame fit within 12% of libgomp's default spinning (sleeping at once,
# OMP_WAIT_POLICY=PASSIVE, cost 43%); beside a second fit 1.2x its time alone (30,000: 4x; the
# default: 8x); docs/batch.md
SPIN_COUNT = 3000


def short_spins() -> None:
    """OpenMP threads wait by spinning briefly, then sleeping, unless the user chose a policy.

    Read once, when the OpenMP runtime loads (with torch): call before torch is imported."""
    if "OMP_WAIT_POLICY" not in os.environ and "GOMP_SPINCOUNT" not in os.environ:
        os.environ["GOMP_SPINCOUNT"] = str(SPIN_COUNT)


def budget() -> int | None:
    """The cap set for this process (``EGOMOCAP_THREADS``), or None for all cores."""
    value = os.environ.get(ENV)
    if not value:
        return None
    try:
        n = int(value)
    except ValueError:
        raise InputError(f"{ENV}={value}: expected a whole number of threads") from None
    if n < 1:
        raise InputError(f"{ENV}={value}: must be at least 1")
    return n


def use_threads(n: int | None) -> None:
    """Cap this process (torch, OpenCV) and the processes it starts (OpenMP, BLAS, COLMAP) at
    ``n`` threads; None leaves every library at its default (all cores)."""
    if n is None:
        return
    n = int(n)
    os.environ[ENV] = str(n)
    for key in RUNTIME_ENV:
        os.environ[key] = str(n)
    import cv2
    import torch

    cv2.setNumThreads(n)
    torch.set_num_threads(n)


def colmap_threads(configured: int) -> int:
    """COLMAP's ``num_threads``: the configured count, or the process's cap where it is -1 (all)."""
    if configured != -1:
        return configured
    cap = budget()
    return -1 if cap is None else cap
