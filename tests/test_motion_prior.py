"""The learned motion prior: a second-order autoregression of the joint rotations, learned from mocap."""

import numpy as np
import pytest
import torch

from conftest import shared


def _ar2(rng, T, a1, a2, sd, mean):
    y = np.zeros((T, len(mean)))
    for t in range(2, T):
        y[t] = a1 * y[t - 1] + a2 * y[t - 2] + rng.normal(0, sd)
    return y + mean


def test_fit_recovers_the_coefficients_and_the_residual_spread():
    from egomocap.body.motion_prior import COV_FLOOR_OF_MEDIAN, fit_motion_prior

    rng = np.random.default_rng(0)
    a1, a2 = np.array([1.9, 1.5, 0.5]), np.array([-0.95, -0.6, 0.2])
    sd, mean = np.array([0.01, 0.05, 0.2]), np.array([0.3, -0.1, 0.0])
    m = fit_motion_prior([_ar2(rng, 2000, a1, a2, sd, mean) for _ in range(3)], fps=10.0, model="test")
    assert m.a1 == pytest.approx(a1, abs=0.03)
    assert m.a2 == pytest.approx(a2, abs=0.03)
    floor = COV_FLOOR_OF_MEDIAN * np.median(sd ** 2)  # what keeps a value the data never moves movable
    assert np.sqrt(np.diag(m.cov)) == pytest.approx(np.sqrt(sd ** 2 + floor), rel=0.05)
    corr = m.cov / np.sqrt(np.outer(np.diag(m.cov), np.diag(m.cov)))
    assert np.abs(corr[np.triu_indices(3, 1)]).max() < 0.1  # independent values: no learned coupling


def test_coupled_accelerations_are_cheap_and_uncoupled_ones_are_not():
    """Two values that always accelerate together: the same acceleration against opposite ones."""
    from egomocap.body.motion_prior import fit_motion_prior

    rng = np.random.default_rng(1)
    common = np.cumsum(np.cumsum(rng.normal(0, 0.02, 3000)))
    x = np.stack([common, common + rng.normal(0, 0.002, 3000)], 1)
    m = fit_motion_prior([x], fps=10.0)
    t = np.arange(5.0)[:, None]
    together = 0.5 * 0.02 * t ** 2 * np.array([1.0, 1.0]) + m.mean
    apart = 0.5 * 0.02 * t ** 2 * np.array([1.0, -1.0]) + m.mean
    assert m.nll(together).sum() * 20 < m.nll(apart).sum()


def test_zero_acceleration_is_a_special_case_and_torch_matches_numpy():
    from egomocap.body.motion_prior import MotionPrior

    D, sigma = 6, 0.1
    m = MotionPrior(np.zeros(D), np.full(D, 2.0), np.full(D, -1.0), sigma ** 2 * np.eye(D), fps=10.0)
    x = np.random.default_rng(2).normal(size=(9, D // 3, 3))
    acc = x[2:] - 2 * x[1:-1] + x[:-2]
    expected = 0.5 * (acc.reshape(7, -1) ** 2).sum(1) / sigma ** 2
    assert m.nll(x) == pytest.approx(expected, rel=1e-9)
    assert m.torch_nll(torch.as_tensor(x)).numpy() == pytest.approx(expected, rel=1e-9)
    straight = np.linspace(0, 1, 9)[:, None, None] * np.ones((1, D // 3, 3))
    assert m.nll(straight) == pytest.approx(np.zeros(7), abs=1e-12)  # constant velocity is free


def test_save_load_and_refusals(tmp_path):
    from egomocap.body.motion_prior import MotionPrior, fit_motion_prior
    from egomocap.errors import InputError

    m = fit_motion_prior([np.random.default_rng(3).normal(size=(50, 6))], fps=12.5, model="anny")
    m.save(tmp_path / "m.npz")
    back = MotionPrior.load(tmp_path / "m.npz")
    assert back.fps == 12.5 and back.model == "anny"
    assert back.cov == pytest.approx(m.cov) and back.a1 == pytest.approx(m.a1)
    back.check_rate(12.0, "x")  # within 10%
    with pytest.raises(InputError, match="learned at 12.5 fps cannot weigh a run at 25 fps"):
        back.check_rate(25.0, "x")
    np.savez(tmp_path / "gmm.npz", weights=np.ones(1), means=np.zeros((1, 6)), covs=np.eye(6)[None])
    with pytest.raises(InputError, match="x: a motion prior weighs motion per frame.*--source-fps"):
        back.check_rate(float("nan"), "x")
    with pytest.raises(InputError, match="gmm.npz: not a motion prior"):
        MotionPrior.load(tmp_path / "gmm.npz")
    with pytest.raises(InputError, match="motion prior file not found"):
        MotionPrior.load(tmp_path / "none.npz")
    with pytest.raises(InputError, match="at least one sequence"):
        fit_motion_prior([np.zeros((2, 6))], fps=10.0)


def test_the_motion_term_is_in_the_temporal_stages_only(tmp_path):
    from egomocap.config import FitConfig
    from egomocap.fitting import energy

    cfg = FitConfig(method="full", motion_prior_file=str(tmp_path / "m.npz"), w_motion=0.02)
    got = {st.name: energy.stage_weights(cfg, st, True, False).get("motion") for st in energy.stages(cfg)}
    assert got == {"data": None, "contact": None, "temporal": 0.02}
    for method in ("em", "em+ec"):
        c = FitConfig(method=method, motion_prior_file=str(tmp_path / "m.npz"))
        assert all("motion" not in energy.stage_weights(c, st, True, False) for st in energy.stages(c))
    plain = FitConfig(method="full")
    assert all("motion" not in energy.stage_weights(plain, st, True, False) for st in energy.stages(plain))


def test_motion_term_lowers_with_a_smoother_pose_sequence():
    from egomocap.body.motion_prior import fit_motion_prior
    from egomocap.fitting.terms import FitState, Motion

    rng = np.random.default_rng(4)
    smooth = np.cumsum(np.cumsum(rng.normal(0, 0.01, (400, 2, 3)), 0), 0) * 0.1
    m = Motion(fit_motion_prior([smooth], fps=10.0))
    pose = torch.tensor(smooth[:20], requires_grad=True)

    def state(p):
        return FitState(keypoints_cam=None, keypoints_world=None, contact_world=None, shape=None, body_pose=p,
                        scale=None, hand_pose=None, face_cam=None, face=None)

    jitter = pose.detach() + torch.as_tensor(rng.normal(0, 0.05, pose.shape))
    e_smooth, per = m(state(pose))
    e_jitter, _ = m(state(jitter))
    assert float(e_smooth.detach()) * 10 < float(e_jitter)
    assert per.shape == (20,) and float(per[0].detach()) == 0 and float(per[-1].detach()) == 0
    e_smooth.backward()
    assert torch.isfinite(pose.grad).all()


@pytest.mark.slow
def test_prior_learned_from_mocap_prefers_held_out_mocap_over_its_frames_reordered(tmp_path):
    """train-prior's motion prior from two normal-style clips: a proud-style walk costs less in its
    own order than with its frames reversed in blocks of three (the same poses, another motion)."""
    from egomocap.body.anny_body import AnnyBody
    from egomocap.body.gmm_prior import train_prior
    from egomocap.body.motion_prior import MotionPrior
    from egomocap.body.retarget import retarget

    body = AnnyBody(torch.float32)
    folder = shared("mocap/bandai1")
    (tmp_path / "mocap").mkdir()
    for n in ("walk_normal", "bye_normal"):
        (tmp_path / "mocap" / f"{n}.bvh").symlink_to(folder / f"dataset-1_{n}_001.bvh")
    info = train_prior(body, tmp_path / "mocap", None, fps=10.0, iterations=60, log=lambda *_: None,
                       motion_out=tmp_path / "motion.npz")
    m = MotionPrior.load(tmp_path / "motion.npz")
    assert m.fps == 10.0 and m.dim == 3 * body.num_pose_joints and info["motion_triples"] > 50
    held = retarget(body, folder / "dataset-1_walk_proud_001.bvh", fps=10.0, iterations=60).body_pose
    blocks = np.concatenate([b[::-1] for b in np.array_split(held, max(len(held) // 3, 1))])
    assert np.median(m.nll(held)) * 2 < np.median(m.nll(blocks))


def test_a_fit_charges_the_motion_prior_in_its_temporal_stage_and_refuses_another_rate(tmp_path):
    import dataclasses

    from egomocap.body.anny_body import AnnyBody
    from egomocap.body.motion_prior import fit_motion_prior
    from egomocap.config import FitConfig
    from egomocap.errors import EgomocapError, InputError
    from egomocap.fitting.optimise import Fitter
    from egomocap.synth.sequence import SynthSpec, make_sequence

    body = AnnyBody(torch.float32)
    seq = make_sequence(SynthSpec(interaction="touring", distance=2.0, frames=8, seed=3), body)
    P = body.num_pose_joints
    rng = np.random.default_rng(5)
    walk = np.cumsum(np.cumsum(rng.normal(0, 0.005, (300, P, 3)), 0), 0) * 0.05
    fit_motion_prior([walk], fps=10.0, model=body.name).save(tmp_path / "m.npz")
    cfg = FitConfig(motion_prior_file=str(tmp_path / "m.npz"))
    for s in cfg.stages:
        s.iterations = 3
    with pytest.raises(EgomocapError, match="m.npz: a motion prior needs the frames' rate"):
        Fitter(body, seq.keypoints, seq.cameras, seq.scene, cfg)
    f = Fitter(body, seq.keypoints, seq.cameras, seq.scene, cfg, fps=10.0)
    f.run()
    logged = {stage: set(rows[-1]) for stage, rows in f.history.items()}
    assert "motion" in logged["temporal"] and "motion" not in logged["data"], logged
    fit_motion_prior([walk], fps=20.0, model=body.name).save(tmp_path / "m20.npz")
    with pytest.raises(InputError, match=r"m20.npz: a motion prior learned at 20 fps cannot weigh a run at 10 fps"):
        Fitter(body, seq.keypoints, seq.cameras, seq.scene,
               dataclasses.replace(cfg, motion_prior_file=str(tmp_path / "m20.npz")), fps=10.0)
    fit_motion_prior([walk[:, :3]], fps=10.0, model=body.name).save(tmp_path / "small.npz")
    with pytest.raises(EgomocapError, match="small.npz: a motion prior for the 'anny' body .9 values"):
        Fitter(body, seq.keypoints, seq.cameras, seq.scene,
               dataclasses.replace(cfg, motion_prior_file=str(tmp_path / "small.npz")), fps=10.0)


def test_a_run_is_fitted_with_a_motion_prior_at_its_rate_and_refused_at_another(tmp_path, capsys):
    from egomocap.body.anny_body import AnnyBody
    from egomocap.body.motion_prior import fit_motion_prior
    from egomocap.cli import main

    run = tmp_path / "s"
    assert main(["synth", "-o", str(run), "--frames", "5", "--seed", "2"]) == 0  # 10 fps
    P = AnnyBody(torch.float32).num_pose_joints
    walk = np.cumsum(np.cumsum(np.random.default_rng(6).normal(0, 0.005, (200, P, 3)), 0), 0) * 0.05
    fit_motion_prior([walk], fps=25.0).save(tmp_path / "m25.npz")
    (tmp_path / "c.yaml").write_text(f"fit: {{motion_prior_file: {tmp_path / 'm25.npz'}}}\n")
    assert main(["fit", str(run), "--fit-dir", "fit_m", "--config", str(tmp_path / "c.yaml")]) == 2
    assert "m25.npz: a motion prior learned at 25 fps cannot weigh a run at 10 fps" in capsys.readouterr().err
    fit_motion_prior([walk], fps=10.0).save(tmp_path / "m10.npz")
    (tmp_path / "c.yaml").write_text(f"fit: {{motion_prior_file: {tmp_path / 'm10.npz'},"
                                     " stages: [{name: data, iterations: 5, lr: 0.03},"
                                     " {name: temporal, iterations: 5, lr: 0.01, w_temporal: 0.1}]}\n")
    assert main(["fit", str(run), "--fit-dir", "fit_m", "--config", str(tmp_path / "c.yaml")]) == 0
    import json

    history = json.loads((run / "fit_m" / "summary.json").read_text())["history"]
    assert "motion" in history["temporal"][-1] and "motion" not in history["data"][-1]
