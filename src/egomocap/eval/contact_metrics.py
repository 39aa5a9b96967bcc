"""Contact with furniture, scored against the true solids (issue 19): does the fitted body sit
on the seat, lean on the wall, stand on the tread, and how deep does it go into them.

The truth's scene is a ground half-space and boxes (``synth/furniture.py``); distances are
signed distances to their union (negative inside), in the truth's metric world, of the body's
contact vertices (``body/contact.py``) as the fit placed them in its *SfM* world, taken to the
truth's by the similarity of the two camera paths (:func:`scene_frame`). So the scores say how
the body touches the scene it was fitted in, apart from the scale error: aligned at the fit's
own S instead (as W-MPJPE is), a 6.8% error in S alone moved a body with its feet on its own
floor 11 cm through the true one (docs/decisions.md, *Sitting, leaning, steps*).
"""

from __future__ import annotations

import numpy as np

from ..body.contact import REGIONS, region_mask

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
    masks = {g: region_mask(groups, REGIONS[g]) for g in set(label[frames].tolist())}
    held = [abs(np.percentile(d[k, masks[label[t]]], 10)) < HELD_M for k, t in enumerate(frames)]
    return float(np.mean(held))


def scene_frame(metric_world: np.ndarray, scale: float, world_from_cam: np.ndarray,
                truth_world_from_cam: np.ndarray) -> np.ndarray:
    """Points of a fit's metric world (SfM units / ``scale``) in the truth's world, through the
    fit's SfM world: the similarity that takes its cameras (``world_from_cam``, SfM units) onto
    the true ones."""
    from . import metrics

    s, R, t = metrics.similarity_through_cameras(world_from_cam, truth_world_from_cam)
    return s * (metric_world * scale) @ R.T + t


def fitted_contact_in_truth(bodies, truth: dict, body) -> np.ndarray:
    """[T, C, 3] the contact vertices of a run's fitted bodies (``Workspace.bodies``) in the
    truth's world (:func:`scene_frame`), posed again from the parameters by ``body`` (the run's
    model: ``fitting.stage.make_body``)."""
    import torch

    from ..body.base import BodyParams

    with torch.no_grad():
        ccam = body(BodyParams.from_arrays({k: np.asarray(v) for k, v in bodies.params.items()}), "body25"
                    ).contact.double().numpy()
    return scene_frame(bodies.cam_to_metric_world(ccam), bodies.scale, bodies.world_from_cam, truth["world_from_cam"])
