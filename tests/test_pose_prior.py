"""The learned pose prior: retargeted mocap is more likely than random poses within the limits."""

import numpy as np
import pytest
import torch

from conftest import shared


@pytest.fixture(scope="module")
def body():
    from egomocap.body.anny_body import AnnyBody

    return AnnyBody(torch.float32)


def test_gmm_recovers_two_clusters():
    from egomocap.body.gmm_prior import fit_gmm

    rng = np.random.default_rng(0)
    x = np.concatenate([rng.normal(-1, 0.1, (300, 2)), rng.normal(2, 0.2, (100, 2))])
    g = fit_gmm(x, components=2)
    assert sorted(np.round(g.weights, 2).tolist()) == pytest.approx([0.25, 0.75], abs=0.02)
    assert g.nll(np.array([[-1.0, -1.0]])) < g.nll(np.array([[0.5, 0.5]]))
    t = g.torch_nll(torch.tensor([[[-1.0, -1.0, 0.0]]])[..., :2].reshape(1, 1, 2).double())
    assert float(t) == pytest.approx(float(g.nll(np.array([[-1.0, -1.0]]))[0]), rel=1e-6)


@pytest.mark.slow
def test_prior_prefers_held_out_mocap_over_random_poses_within_limits(body, tmp_path):
    from egomocap.body.gmm_prior import GmmPrior, fit_gmm
    from egomocap.body.retarget import retarget

    folder = shared("mocap/bandai1")
    train = [folder / f"dataset-1_{m}_normal_001.bvh" for m in ("walk", "run", "bow", "bye")]
    held = [folder / f"dataset-1_{m}_proud_001.bvh" for m in ("walk", "bye")]
    fit = lambda f: retarget(body, f, fps=5.0, iterations=80)  # noqa: E731
    tr = [fit(f) for f in train]
    assert all(r.residual_mm < 60 for r in tr), [r.residual_mm for r in tr]
    x = np.concatenate([r.body_pose.reshape(r.frames, -1) for r in tr])
    prior = fit_gmm(x, components=4)
    prior.save(tmp_path / "prior.npz")
    prior = GmmPrior.load(tmp_path / "prior.npz")
    test = np.concatenate([fit(f).body_pose for f in held])
    # random poses inside anny's joint ranges (uniform in each joint's flex/twist/side box)
    rng = np.random.default_rng(0)
    lims = body.limits
    frames = np.stack([lim.frame.numpy() for lim in lims])
    lo = np.array([[lim.flex[0], lim.twist[0], lim.side[0]] for lim in lims])
    hi = np.array([[lim.flex[1], lim.twist[1], lim.side[1]] for lim in lims])
    local = rng.uniform(lo, hi, (len(test),) + lo.shape)
    random = np.einsum("pji,npj->npi", frames, local)  # r = F^T local
    assert np.median(prior.nll(test)) < np.median(prior.nll(random))


def test_fit_pose_term_uses_the_prior_file(body, tmp_path):
    from egomocap.body.gmm_prior import GmmPrior
    from egomocap.fitting.terms import FitState, PosePrior

    D = 3 * body.num_pose_joints
    bent = np.zeros(D)
    bent[3 * body.pose_joint_names.index("lowerleg01.L")] = 1.0
    g = GmmPrior(np.ones(1), bent[None], np.eye(D)[None] * 0.01)
    g.save(tmp_path / "p.npz")
    g = GmmPrior.load(tmp_path / "p.npz")
    poses = torch.zeros(2, body.num_pose_joints, 3)
    poses[0] = torch.as_tensor(bent.reshape(-1, 3))
    state = lambda p: FitState(keypoints_cam=None, keypoints_world=None, contact_world=None, shape=None,  # noqa: E731
                               body_pose=p, scale=None)
    _, with_gmm = PosePrior(body, g, gmm_weight=1.0)(state(poses))
    assert with_gmm[0] < with_gmm[1]  # the prior's mode is cheap, the rest pose far from it is not
    with pytest.raises(Exception, match="not a pose prior"):
        (tmp_path / "bad.npz").write_bytes(b"nope")
        GmmPrior.load(tmp_path / "bad.npz")
