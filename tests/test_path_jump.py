"""A camera path that leaps (scene/path_jump.py): flagged, and such an SfM world refused."""

import numpy as np

from egomocap.config import SfmConfig
from egomocap.scene.path_jump import MAX_JUMP_SHARE, path_jump
from egomocap.scene.stage import _rank, why_not_sfm


def _line(x):
    x = np.asarray(x, float)
    return np.stack([x, 0.1 * np.sin(x), np.zeros_like(x)], 1)


def test_two_still_clusters_joined_by_a_leap_are_flagged_a_walk_is_not():
    # the rendered jog's model: 0.03 a frame, then two steps of 0.27 and 0.32, then 0.03 again
    x = np.concatenate([0.03 * np.arange(12), 0.33 + 0.27 + 0.32 + 0.03 * np.arange(18)])
    assert path_jump(_line(x)) > MAX_JUMP_SHARE
    assert path_jump(_line(np.linspace(0, 4, 30))) == 0.0  # a steady walk
    jitter = np.linspace(0, 4, 30) + np.random.default_rng(0).normal(0, 0.02, 30)
    assert path_jump(_line(jitter)) < MAX_JUMP_SHARE
    # a walk that stops and goes: ten strides between two stands
    stop_go = np.concatenate([np.zeros(10), np.linspace(0, 2, 10), np.full(10, 2.0)])
    assert path_jump(_line(stop_go)) < MAX_JUMP_SHARE
    assert path_jump(_line(x[:6])) == 0.0  # too few steps to say


def test_an_sfm_world_whose_path_leaps_is_refused_and_ranked_below_a_smooth_one():
    report = {"registration_rate": 1.0, "registered": 30, "frames": 30, "points3D": 5000,
              "K": [[420.0, 0, 320], [0, 420, 180], [0, 0, 1]], "parallax": 0.5, "path_jump": 0.45}
    why = why_not_sfm(report, SfmConfig(), (640, 360))
    assert why is not None and "leaps 45%" in why
    assert why_not_sfm({**report, "path_jump": 0.05}, SfmConfig(), (640, 360)) is None
    leap = {"index": 0, "registered": 30, "points3D": 5000, "focal_plausible": True, "path_jump": 0.45}
    smooth = {"index": 2, "registered": 27, "points3D": 3000, "focal_plausible": True, "path_jump": 0.02}
    assert _rank(smooth) > _rank(leap)


def test_the_attempts_go_on_past_a_complete_model_whose_path_leaps(tmp_path, monkeypatch):
    from types import SimpleNamespace

    from egomocap.scene import colmap_sfm, stage
    from egomocap.workspace import Workspace

    names = [f"{i:04d}.png" for i in range(20)]

    def model(xs):
        images = {k: SimpleNamespace(name=n, has_pose=True, projection_center=lambda x=x: np.array([x, 0.0, 0.0]))
                  for k, (n, x) in enumerate(zip(names, xs))}
        return SimpleNamespace(cameras={1: SimpleNamespace(mean_focal_length=lambda: 500.0, width=640, height=360)},
                               images=images, num_reg_images=lambda: 20, num_points3D=lambda: 500)

    leap = np.concatenate([0.03 * np.arange(10), 1.0 + 0.03 * np.arange(10)])
    models = iter([model(leap), model(0.1 * np.arange(20))])
    seen = []

    def colmap(image_dir, names, work, cfg, mask_dir=None, log_path=None, attempt=None):
        seen.append(attempt.name)
        return colmap_sfm.SfmOutput(next(models), 1, [20], {"mapping_s": 1.0})

    monkeypatch.setattr(colmap_sfm, "run_colmap_isolated", colmap)
    ws = Workspace(tmp_path / "run")
    ws.sfm_dir.mkdir(parents=True)
    _, best, _, records = stage.reconstruct(ws, None, names, SfmConfig(mask_person=False))
    assert len(seen) == 2 and best["index"] == 1
    assert records[0]["path_jump"] > MAX_JUMP_SHARE and records[1]["path_jump"] == 0.0
