"""Rendered RGB synthetic frames: the real detector finds the partner where the truth says."""

import json

import numpy as np

from egomocap.body import joint_sets


def test_detector_on_rendered_frames_finds_the_partner_at_the_true_keypoints(tmp_path):
    from egomocap.config import RunConfig
    from egomocap.keypoints.convert import to_body25
    from egomocap.stages import Inputs, run_stages
    from egomocap.synth.run_folder import write_synthetic_run
    from egomocap.synth.sequence import SynthSpec
    from egomocap.types import Keypoints2D
    from egomocap.workspace import Workspace

    spec = SynthSpec(interaction="greeting", distance=2.0, frames=10, seed=1)
    ws, seq = write_synthetic_run(tmp_path / "syn", spec, render=True)
    frames = sorted((ws.root / "rgb").glob("*.png"))
    assert len(frames) == 10
    cfg = RunConfig()
    cfg.video.fps = None
    det = Workspace(tmp_path / "run")
    info = run_stages(det, cfg, Inputs(video=ws.root / "rgb"), until="detect")["detect"]["info"]
    assert info["detection_rate"] >= 0.9, info
    # where both the truth and the detector see a joint, they agree to a few pixels
    kps = Keypoints2D.load(det.keypoints_npz)
    body = to_body25(kps.xyc[:, :33], "mediapipe33")
    truth = seq.gt["keypoints_2d"]  # body25, true projections with visibility
    names = joint_sets.names("body25")
    core = [names.index(n) for n in ("LShoulder", "RShoulder", "LElbow", "RElbow", "LHip", "RHip", "LKnee", "RKnee")]
    both = (body[:, core, 2] > 0.5) & (truth[:, core, 2] > 0)
    err = np.linalg.norm(body[:, core, :2] - truth[:, core, :2], axis=-1)[both]
    print(f"detection rate {info['detection_rate']:.0%}, median core-joint error {np.median(err):.1f} px")
    assert both.sum() > 40 and np.median(err) < 12.0, np.median(err)
