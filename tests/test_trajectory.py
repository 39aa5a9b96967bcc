"""Camera poses from a headset's trajectory (TUM, Aria MPS) instead of SfM."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from egomocap.errors import InputError
from egomocap.scene.trajectory import device_from_camera, gravity_rotation, poses_at, read_trajectory


def _tum(path, times, centres, rotvecs):
    q = Rotation.from_rotvec(rotvecs).as_quat()  # x y z w
    with open(path, "w") as f:
        f.write("# timestamp tx ty tz qx qy qz qw\n")
        for t, c, qq in zip(times, centres, q):
            f.write(" ".join(f"{v:.9f}" for v in (t, *c, *qq)) + "\n")
    return path


def test_tum_poses_are_interpolated_at_the_frames_times(tmp_path):
    times = 1000.0 + np.arange(5) * 0.1  # an absolute clock, as TUM files have
    centres = np.c_[np.arange(5) * 0.2, np.zeros(5), np.full(5, 1.6)]
    rotvecs = np.c_[np.zeros(5), np.zeros(5), np.arange(5) * 0.1]
    traj = read_trajectory(_tum(tmp_path / "t.txt", times, centres, rotvecs))
    assert traj.format == "tum" and traj.gravity is None
    frame_times = np.array([0.0, 0.05, 0.4, 0.9])  # the video's clock; the last is past the trajectory
    T, ok = poses_at(traj, frame_times, None, np.eye(4))  # default: first sample = first frame
    assert ok.tolist() == [True, True, True, False]
    np.testing.assert_allclose(T[1, :3, 3], [0.1, 0, 1.6], atol=1e-9)  # half-way between samples 0 and 1
    np.testing.assert_allclose(Rotation.from_matrix(T[1, :3, :3]).as_rotvec(), [0, 0, 0.05], atol=1e-9)
    np.testing.assert_allclose(T[2, :3, 3], centres[4], atol=1e-9)
    T2, ok2 = poses_at(traj, frame_times, 1000.1, np.eye(4))  # the video starts at the second sample
    assert ok2.tolist() == [True, True, False, False]
    np.testing.assert_allclose(T2[0, :3, 3], centres[1], atol=1e-9)


def test_aria_trajectory_with_gravity_and_the_cameras_pose_on_the_device(tmp_path):
    p = tmp_path / "closed_loop_trajectory.csv"
    rows = ["graph_uid,tracking_timestamp_us,utc_timestamp_ns,tx_world_device,ty_world_device,tz_world_device,"
            "qx_world_device,qy_world_device,qz_world_device,qw_world_device,gravity_x_world,gravity_y_world,"
            "gravity_z_world,quality_score"]
    for k in range(4):
        rows.append(f"g,{5_000_000 + k * 100_000},0,{k * 0.1},0,1.5,0,0,0,1,0,-9.81,0,1")
    p.write_text("\n".join(rows) + "\n")
    traj = read_trajectory(p)
    assert traj.format == "aria" and np.allclose(traj.times, 5.0 + np.arange(4) * 0.1)
    np.testing.assert_allclose(traj.gravity, [0, -1, 0])
    np.testing.assert_allclose(gravity_rotation(traj.gravity) @ traj.gravity, [0, 0, -1], atol=1e-12)
    cam_on_device = device_from_camera([0.0, 0.1, 0.0, 0, 0, 0, 1])  # the camera 10 cm along the device's y
    T, ok = poses_at(traj, np.array([0.0, 0.15]), None, cam_on_device)
    assert ok.all()
    np.testing.assert_allclose(T[1, :3, 3], [0.15, 0.1, 1.5], atol=1e-9)


def test_bad_trajectories_are_named(tmp_path):
    p = tmp_path / "bad.txt"
    p.write_text("0 0 0 0 0 0 0 1\n0.1 0 0 0 0 0 0\n")
    with pytest.raises(InputError, match=r"bad.txt: line 2: 7 numbers; a TUM line has 8"):
        read_trajectory(p)
    p.write_text("0 0 0 0 0 0 0 1\n0.1 0 0 0 0 0 0 2\n")
    with pytest.raises(InputError, match="pose 2's quaternion has norm 2"):
        read_trajectory(p)
    p.write_text("0 0 0 0 0 0 0 1\n")
    with pytest.raises(InputError, match="at least two poses"):
        read_trajectory(p)
    with pytest.raises(InputError, match="expected tx,ty,tz,qx,qy,qz,qw or 16 numbers"):
        device_from_camera([1, 2, 3])


@pytest.mark.slow
def test_a_trajectory_from_the_rendered_truth_gives_a_metric_world_with_s_one(tmp_path):
    """The whole pipeline on rendered frames with the truth's camera path as a TUM file, in a
    world turned and moved away from the truth's: the cameras keep the truth's metres, S is 1,
    and the fit lands on the truth."""
    import json

    from egomocap.cli import main
    from egomocap.synth.run_folder import write_synthetic_run
    from egomocap.synth.sequence import SynthSpec
    from egomocap.types import BodySequence, CameraTrack

    spec = SynthSpec(interaction="touring", distance=2.5, frames=12, scene_scale=0.5, seed=7)
    ws, seq = write_synthetic_run(tmp_path / "s", spec, render=True)
    gt = seq.gt
    M = np.eye(4)
    M[:3, :3] = Rotation.from_rotvec([0, 0, 0.7]).as_matrix()  # another origin and heading, same gravity
    M[:3, 3] = [3.0, -2.0, 0.4]
    w2c = M @ gt["world_from_cam"]
    traj = _tum(tmp_path / "traj.txt", 50.0 + np.arange(12) / spec.fps, w2c[:, :3, 3],
                Rotation.from_matrix(w2c[:, :3, :3]).as_rotvec())
    K = gt["K"]
    run = tmp_path / "run"
    assert main(["run", str(ws.root / "rgb"), "--source-fps", str(spec.fps), "-o", str(run), "--trajectory", str(traj),
                 "--dense", "none",
                 "--intrinsics", f"{K[0, 0]},{K[1, 1]},{K[0, 2]},{K[1, 2]}"]) == 0
    cams = CameraTrack.load(run / "cameras.npz")
    assert cams.metric and set(cams.pose_source.tolist()) == {"given"}
    c, c_true = cams.world_from_cam[:, :3, 3], gt["world_from_cam"][:, :3, 3]
    d = lambda x: np.linalg.norm(x[:, None] - x[None], axis=-1)  # noqa: E731
    np.testing.assert_allclose(d(c), d(c_true), atol=1e-6)  # the truth's metres, untouched
    assert abs(np.median(c[:, 2]) - np.median(c_true[:, 2])) < 0.15  # the ground found under the partner
    bodies = BodySequence.load(run / "fit" / "bodies.npz")
    assert bodies.scale == 1.0
    summary = json.loads((run / "fit" / "summary.json").read_text())
    assert summary["scale_cues"]["contact"] is not None  # the partner's size, now a check on S = 1
    assert main(["eval", str(run), "--gt", str(ws.root / "gt.npz")]) == 0
    m = json.loads((run / "eval.json").read_text())
    assert m["scale_error"] < 0.01 and m["W-MPJPE"] < 400, m  # measured: 0.0 and 295 mm (the ground from the partner, 9 cm low)
