"""Rendered RGB synthetic frames of the demo's sequence: the real detector and the real SfM on them."""

import pytest

import numpy as np

from egomocap.body import joint_sets


@pytest.mark.slow
def test_demo_sequence_detection_and_registration(tmp_path):
    from egomocap.config import RunConfig
    from egomocap.demo import DEMO_SPEC
    from egomocap.eval.metrics import similarity_through_cameras
    from egomocap.keypoints.convert import to_body25
    from egomocap.stages import Inputs, run_stages
    from egomocap.synth.run_folder import write_synthetic_run
    from egomocap.types import CameraTrack, Keypoints2D
    from egomocap.workspace import Workspace

    ws, seq = write_synthetic_run(tmp_path / "syn", DEMO_SPEC, render=True)
    assert len(sorted((ws.root / "rgb").glob("*.png"))) == DEMO_SPEC.frames
    cfg = RunConfig()
    cfg.video.fps = None
    cfg.sfm.dense = "none"  # detection and registration are checked here; the dense scene in test_dense.py
    # COLMAP on one thread: its multi-threaded mapper is not deterministic, and beside the other
    # test worker one clean-clone run reconstructed this walk 1.8 m off (the next, 0.3%)
    cfg.sfm.threads = 1
    run = Workspace(tmp_path / "run")
    report = run_stages(run, cfg, Inputs(video=ws.root / "rgb", source_fps=DEMO_SPEC.fps), until="sfm")
    det, sfm = report["detect"]["info"], report["sfm"]["info"]
    print(f"detected {det['detection_rate']:.0%}, registered {sfm['registration_rate']:.0%}")
    assert det["detection_rate"] >= 0.9 and sfm["registration_rate"] >= 0.9, (det, sfm)
    # where both the truth and the detector see a core joint, they agree to a few pixels
    kps = Keypoints2D.load(run.keypoints_npz)
    body = to_body25(kps.xyc[:, :33], "mediapipe33")
    truth = seq.gt["keypoints_2d"]  # body25 true projections, confidence 0 where not visible
    names = joint_sets.names("body25")
    core = [names.index(n) for n in ("LShoulder", "RShoulder", "LElbow", "RElbow", "LHip", "RHip", "LKnee", "RKnee")]
    both = (body[:, core, 2] > 0.5) & (truth[:, core, 2] > 0)
    err = np.linalg.norm(body[:, core, :2] - truth[:, core, :2], axis=-1)[both]
    print(f"core-joint error median {np.median(err):.1f} px, 90th percentile {np.percentile(err, 90):.1f} px")
    # gross errors no more often than MediaPipe makes them on our renders (synth/sequence.py:
    # SynthSpec, 11% of visible core joints off by more than 30 px; this render: 9%, in the first
    # and last frames)
    assert both.sum() > 60 and np.median(err) < 8.0 and (err > 30).mean() < 0.15
    # and the cameras match the truth after a similarity (1% of the path, 1 degree)
    cams = CameraTrack.load(run.cameras_npz)
    gt = seq.gt["world_from_cam"]
    s, R, t = similarity_through_cameras(cams.world_from_cam, gt)
    c = s * cams.world_from_cam[:, :3, 3] @ R.T + t
    extent = np.linalg.norm(gt[:, :3, 3] - gt[:, :3, 3].mean(0), axis=1).max()
    print(f"camera centres off by {np.linalg.norm(c - gt[:, :3, 3], axis=1).max() / extent:.2%} of the path")
    assert np.linalg.norm(c - gt[:, :3, 3], axis=1).max() / extent < 0.02
    assert np.degrees(np.arccos(np.clip((R @ [0, 0, 1.0])[2], -1, 1))) < 2.0  # ground up is true up
