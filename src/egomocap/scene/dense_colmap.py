"""The paper's dense scene: COLMAP's patch-match stereo, fusion and Poisson meshing (CUDA only).

``sfm.dense: colmap`` runs this when the installed pycolmap was built with CUDA; otherwise the
stage says so in one line and uses the CPU path (:mod:`.dense`). The CPU machine this package is
built on has no CUDA, so this path is exercised only by its refusal there.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def available() -> bool:
    import pycolmap

    return bool(getattr(pycolmap, "has_cuda", False))


def colmap_dense_mesh(model_dir: Path, image_dir: Path, work: Path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and faces (the SfM model's frame and units) of COLMAP's dense reconstruction."""
    import pycolmap
    import trimesh

    work.mkdir(parents=True, exist_ok=True)
    pycolmap.undistort_images(str(work), str(model_dir), str(image_dir))
    pycolmap.patch_match_stereo(str(work))
    pycolmap.stereo_fusion(str(work / "fused.ply"), str(work))
    pycolmap.poisson_meshing(str(work / "fused.ply"), str(work / "meshed-poisson.ply"))
    m = trimesh.load(work / "meshed-poisson.ply", process=False, force="mesh")
    return np.asarray(m.vertices, float), np.asarray(m.faces, int)
