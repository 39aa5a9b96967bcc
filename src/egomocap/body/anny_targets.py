"""A fast reader for anny's blendshape files, used on anny's first model build.

anny builds its model once from ~1,100 gzipped text targets (MakeHuman's ``.target.gz``: one
``vertex dx dy dz`` row per moved vertex, decimetres) and caches the result. Its own reader
(``anny.models.full_model.load_blend_shape``) converts row by row through Python lists and
took 120 of the build's 131 s here, paid on every fresh machine by the first run (``make demo``)
and by the first test. :func:`load_blend_shape` parses the same file with numpy into the same
tensor (``tests/test_body_anny.py`` checks equality on anny's own files), and :func:`install`
puts it in anny's place before the build.
"""

from __future__ import annotations

import gzip
import warnings

import numpy as np
import torch


def load_blend_shape(filename, vertices_count: int, world_transformation, dtype: torch.dtype) -> torch.Tensor:
    """The per-vertex offsets [vertices_count, 3] of one target file, in anny's world frame
    (``world_transformation``, as anny's reader applies it)."""
    with gzip.open(filename, "rb") as f, warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # an empty target is a blendshape of zeros
        rows = np.loadtxt(f, dtype=np.float64, ndmin=2)
    blend = torch.zeros((vertices_count, 3), dtype=dtype)
    if rows.size:
        if rows.shape[1] != 4:
            raise ValueError(f"{filename}: expected 'vertex dx dy dz' rows, got {rows.shape[1]} columns")
        ids = rows[:, 0].astype(np.int64)
        if (ids != rows[:, 0]).any() or ids.min() < 0 or ids.max() >= vertices_count:
            raise ValueError(f"{filename}: vertex ids outside 0..{vertices_count - 1}")
        # a vertex listed twice keeps its last row, as anny's row-by-row reader leaves it
        last = len(ids) - 1 - np.unique(ids[::-1], return_index=True)[1]
        blend[torch.as_tensor(ids[last])] = torch.as_tensor(rows[last, 1:], dtype=dtype)
    return world_transformation.apply(blend)


_ANNYS_OWN: dict[str, object] = {}


def install() -> None:
    """Use :func:`load_blend_shape` for anny's model build (its module's global, which every
    target-loading function of anny's looks up when called)."""
    from anny.models import full_model

    if full_model.load_blend_shape is not load_blend_shape:
        _ANNYS_OWN.setdefault("load_blend_shape", full_model.load_blend_shape)
        full_model.load_blend_shape = load_blend_shape


def annys_own_reader():
    """anny's own reader (to check :func:`load_blend_shape` against)."""
    from anny.models import full_model

    return _ANNYS_OWN.get("load_blend_shape", full_model.load_blend_shape)
