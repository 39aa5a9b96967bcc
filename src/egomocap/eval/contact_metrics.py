"""Contact with furniture, scored against the true solids (issue 19): does the fitted body sit
on the seat, lean on the wall, stand on the tread, and how deep does it go into them.

The truth's scene is a ground half-space and boxes (``synth/furniture.py``); distances are
signed distances to their union (negative inside), in the truth's metric world, of the body's
contact vertices (``body/contact.py``) after the fit's world is aligned to the truth by its
cameras, as every world metric is.
"""

from __future__ import annotations

import numpy as np

from ..body.contact import REGIONS

HELD_M = 0.04  # a region is on its surface when its nearest tenth is within this of it


def penetration(contact_world: np.ndarray, boxes) -> float:
    """Mean over frames of the deepest contact vertex inside the ground or a box (mm; 0 where
    none is inside)."""
    from ..synth.furniture import scene_signed_distance

    d = scene_signed_distance(contact_world, boxes)  # [T, C]
    return float(1000 * np.clip(-d.min(1), 0, None).mean())


def contact_held(contact_world: np.ndarray, groups: np.ndarray, label: np.ndarray, boxes) -> float:
    """Fraction of the labelled frames (``label`` >= 0, a :data:`REGIONS` index) in which that
    region is on the scene: the 10th percentile of its vertices' signed distances within
    ``HELD_M``; NaN where no frame is labelled."""
    from ..synth.furniture import scene_signed_distance

    frames = np.nonzero(label >= 0)[0]
    if not len(frames):
        return float("nan")
    d = scene_signed_distance(contact_world[frames], boxes)
    held = []
    for k, t in enumerate(frames):
        mask = np.isin(groups, [i for i, r in enumerate(REGIONS) if r == REGIONS[label[t]]])
        held.append(abs(np.percentile(d[k, mask], 10)) < HELD_M)
    return float(np.mean(held))


def fitted_contact_in_truth(bodies, truth: dict) -> np.ndarray:
    """[T, C, 3] the contact vertices of a run's fitted bodies (``Workspace.bodies``) in the
    truth's world: posed again from the parameters, put in the fit's metric world, aligned to
    the truth by the cameras (as every world metric is, ``eval/evaluate.py``)."""
    import torch

    from ..body.base import BodyParams
    from ..config import FitConfig
    from ..eval import metrics
    from ..fitting.stage import make_body
    from ..types import metric_cameras

    body = make_body(FitConfig(body=bodies.model))
    with torch.no_grad():
        ccam = body(BodyParams.from_arrays({k: np.asarray(v) for k, v in bodies.params.items()}), "body25"
                    ).contact.double().numpy()
    world = bodies.cam_to_metric_world(ccam)
    R, t = metrics.align_through_cameras(metric_cameras(bodies.world_from_cam, bodies.scale), truth["world_from_cam"])
    return world @ R.T + t
