"""A learned pose prior: a Gaussian mixture over body poses retargeted from motion capture.

``egomocap train-prior MOCAP_DIR --out prior.npz`` retargets every BVH clip of a folder onto the
body (:mod:`.retarget`), fits a mixture of ``components`` full-covariance Gaussians to the
flattened axis-angle poses by EM, and saves weights, means and covariances. The fitting uses it
through ``fit.pose_prior_file``: its pose term is then the body's own prior (anny: joint limits
and an L2 towards the rest pose) plus the mixture's negative log-likelihood (as SMPLify's GMM
prior); with no file the body's own prior alone is used.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from ..atomic import write_npz
from ..errors import InputError
from .prior_files import load_prior

COV_FLOOR = 1e-3  # rad^2 added to every covariance's diagonal: keeps rare joints from collapsing


@dataclass
class GmmPrior:
    weights: np.ndarray  # [K]
    means: np.ndarray    # [K, D]
    covs: np.ndarray     # [K, D, D]
    model: str = "anny"

    def __post_init__(self) -> None:
        self._prec = np.linalg.inv(self.covs)
        _, logdet = np.linalg.slogdet(self.covs)
        D = self.means.shape[1]
        self._log_norm = np.log(self.weights) - 0.5 * (logdet + D * math.log(2 * math.pi))

    def nll(self, poses: np.ndarray) -> np.ndarray:
        """Negative log-likelihood of poses [N, P, 3] or [N, D]."""
        x = poses.reshape(len(poses), -1)
        d = x[:, None] - self.means[None]
        m = np.einsum("nkd,kde,nke->nk", d, self._prec, d)
        a = self._log_norm[None] - 0.5 * m
        top = a.max(1, keepdims=True)
        return -(top[:, 0] + np.log(np.exp(a - top).sum(1)))

    def torch_nll(self, body_pose: torch.Tensor) -> torch.Tensor:
        """The same, differentiable, for the fitting: [B, P, 3] -> [B]."""
        x = body_pose.reshape(body_pose.shape[0], -1)
        mu = torch.as_tensor(self.means, dtype=x.dtype)
        prec = torch.as_tensor(self._prec, dtype=x.dtype)
        lnorm = torch.as_tensor(self._log_norm, dtype=x.dtype)
        d = x[:, None] - mu[None]
        m = torch.einsum("nkd,kde,nke->nk", d, prec, d)
        return -torch.logsumexp(lnorm[None] - 0.5 * m, dim=1)

    def save(self, path: Path) -> None:
        write_npz(path, weights=self.weights, means=self.means, covs=self.covs, model=np.array(self.model))

    @classmethod
    def load(cls, path: Path) -> "GmmPrior":
        return load_prior(path, "pose prior", "egomocap train-prior",
                          lambda z: cls(z["weights"], z["means"], z["covs"], str(z["model"])))


def fit_gmm(x: np.ndarray, components: int = 8, iterations: int = 100, seed: int = 0) -> GmmPrior:
    """EM for a full-covariance Gaussian mixture on rows of x [N, D]."""
    rng = np.random.default_rng(seed)
    N, D = x.shape
    K = min(components, N)
    means = x[rng.choice(N, K, replace=False)].copy()
    covs = np.tile(np.cov(x.T) + COV_FLOOR * np.eye(D), (K, 1, 1))
    weights = np.full(K, 1.0 / K)
    for _ in range(iterations):
        g = GmmPrior(weights, means, covs)
        d = x[:, None] - means[None]
        a = g._log_norm[None] - 0.5 * np.einsum("nkd,kde,nke->nk", d, g._prec, d)
        a -= a.max(1, keepdims=True)
        r = np.exp(a)
        r /= r.sum(1, keepdims=True)
        nk = r.sum(0) + 1e-9
        weights = nk / N
        means = (r.T @ x) / nk[:, None]
        d = x[:, None] - means[None]
        covs = np.einsum("nk,nkd,nke->kde", r, d, d) / nk[:, None, None] + COV_FLOOR * np.eye(D)
    return GmmPrior(weights, means, covs)


def train_prior(body, mocap_dir: Path, out: Path | None, components: int = 8, fps: float = 10.0,
                iterations: int = 150, log=print, motion_out: Path | None = None) -> dict:
    """Retarget every BVH clip of ``mocap_dir`` onto ``body`` at ``fps`` and write the pose mixture
    to ``out`` and, with ``motion_out``, the motion prior (:mod:`.motion_prior`) learned from the
    same clips; either may be None."""
    from .motion_prior import fit_motion_prior
    from .retarget import retarget

    files = sorted(Path(mocap_dir).glob("*.bvh"))
    if not files:
        raise InputError(f"{mocap_dir}: no .bvh files")
    poses, report = [], []
    for f in files:
        r = retarget(body, f, fps=fps, iterations=iterations)
        poses.append(r.body_pose.reshape(r.frames, -1))
        report.append({"clip": f.name, "frames": r.frames, "residual_mm": r.residual_mm})
        log(f"{f.name}: {r.frames} frames, retarget residual {r.residual_mm:.1f} mm")
    x = np.concatenate(poses)
    info = {"clips": report, "poses": len(x)}
    if out is not None:
        prior = fit_gmm(x, components)
        prior.model = body.name
        prior.save(out)
        info["components"] = len(prior.weights)
    if motion_out is not None:
        motion = fit_motion_prior(poses, fps, body.name)
        motion.save(motion_out)
        info["motion_triples"] = int(sum(max(len(p) - 2, 0) for p in poses))
    return info
