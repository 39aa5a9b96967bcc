"""Write a synthetic sequence as a run folder, so ``egomocap fit`` and ``eval`` work on it."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

from ..workspace import Workspace
from .sequence import Sequence, SynthSpec, make_sequence


def write_synthetic_run(out: str | Path, spec: SynthSpec, body=None, render: bool = False
                        ) -> tuple[Workspace, Sequence]:
    """A run folder with the keypoint-level sequence and its truth; with ``render``, also the
    RGB frames in ``rgb/`` (for the whole pipeline: ``egomocap run DIR/rgb --source-fps FPS``)
    and every person's silhouette per frame in ``people.npz`` (``render_frames.render_sequence``)."""
    import torch

    from ..body.anny_body import AnnyBody

    ws = Workspace(out)
    body = body or AnnyBody(torch.float32)
    seq = make_sequence(spec, body)
    seq.keypoints.save(ws.keypoints_npz)
    seq.cameras.save(ws.cameras_npz)
    seq.scene.save(ws.scene_npz)
    seq.save_gt(ws.root / "gt.npz")
    if seq.companions:  # as the detect stage writes people besides the partner (--people): companion k is track k + 1
        from ..atomic import write_json

        for k, kp in enumerate(seq.companions):
            kp.save(ws.person_keypoints_npz(k + 1))
        write_json(ws.tracks_json, {"partner": 0, "people_fitted": list(range(1, len(seq.companions) + 1))})
    ws.set_config({}, {"synthetic": asdict(spec)})
    if render:
        from .camera_effects import HEADSET
        from .companions import looks
        from .render_frames import render_sequence

        # people.npz: the partner's silhouette, the crowd's, then the companions'
        render_sequence(seq.gt, body, spec.image_size, ws.root / "rgb", seed=spec.seed,
                        crowd=list(seq.crowd) + looks(len(seq.companions)),
                        crowd_vertices=list(seq.crowd_vertices) + list(seq.companion_vertices),
                        people=ws.root / "people.npz", effects=HEADSET if spec.camera_effects else None, fps=spec.fps,
                        photos=spec.scene_photos)
    return ws, seq
