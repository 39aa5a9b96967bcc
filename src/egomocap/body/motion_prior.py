"""A learned motion prior: how the body's joint rotations move from frame to frame in motion capture.

The paper's temporal term is zero acceleration where the keypoints are unreliable; its conclusion
names a learned motion prior as the next step. This one is the smallest learned model that
contains zero acceleration as a special case: a second-order autoregression of each joint-rotation
value about the mocap's mean pose,

    x_t - mu = a1 (x_{t-1} - mu) + a2 (x_{t-2} - mu) + e_t,    e_t ~ N(0, Sigma),

with a1, a2 per value and Sigma the full covariance of the residuals, learned from BVH clips
retargeted onto the body at the fit's frame rate (``egomocap train-prior DIR --motion-out FILE``).
a1 = 2, a2 = -1 and Sigma = sigma^2 I is the zero-acceleration prior on the joint angles; the learned
model differs in what mocap shows: a knee's acceleration comes with the hip's (Sigma's off-diagonal),
a wrist's is large and the spine's small (its diagonal), a bent pose drifts back (a1 + a2 < 1). The
fitting uses it through ``fit.motion_prior_file`` as the term ``motion`` (``fitting.terms.Motion``):
the residuals' squared Mahalanobis norm over 2 per frame, at ``fit.w_motion``, in the stages that
have the temporal term.

Its frame rate is part of it (an acceleration per frame^2 at 10 fps is 3.4 times that at 18.5): a run
at another rate is refused with a line that says so.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from ..atomic import write_npz
from ..errors import InputError
from .prior_files import load_prior

# added to the residuals' covariance diagonal, as a fraction of its median: values the mocap never
# moves (a retarget holds them) must stay movable by the fit.
COV_FLOOR_OF_MEDIAN = 0.05
RIDGE = 1e-6  # on the per-value 2x2 normal equations


@dataclass
class MotionPrior:
    mean: np.ndarray   # [D] the mocap's mean pose (axis-angle, flattened)
    a1: np.ndarray     # [D]
    a2: np.ndarray     # [D]
    cov: np.ndarray    # [D, D] the residuals' covariance
    fps: float
    model: str = "anny"

    def __post_init__(self) -> None:
        self.prec = np.linalg.inv(self.cov)

    @property
    def dim(self) -> int:
        return len(self.mean)

    def residuals(self, x: np.ndarray) -> np.ndarray:
        """e_t for t >= 2 of a pose sequence [T, P, 3] or [T, D] -> [T - 2, D]."""
        y = x.reshape(len(x), -1) - self.mean
        return y[2:] - self.a1 * y[1:-1] - self.a2 * y[:-2]

    def nll(self, x: np.ndarray) -> np.ndarray:
        """0.5 e_t' Sigma^-1 e_t for t >= 2 -> [T - 2] (the normalising constant left out)."""
        e = self.residuals(x)
        return 0.5 * np.einsum("td,de,te->t", e, self.prec, e)

    def torch_nll(self, body_pose: torch.Tensor) -> torch.Tensor:
        """The same, differentiable, for the fitting: [T, P, 3] -> [T - 2]."""
        dt = body_pose.dtype
        y = body_pose.reshape(body_pose.shape[0], -1) - torch.as_tensor(self.mean, dtype=dt)
        a1, a2 = torch.as_tensor(self.a1, dtype=dt), torch.as_tensor(self.a2, dtype=dt)
        e = y[2:] - a1 * y[1:-1] - a2 * y[:-2]
        return 0.5 * ((e @ torch.as_tensor(self.prec, dtype=dt)) * e).sum(-1)

    def save(self, path: Path) -> None:
        write_npz(path, mean=self.mean, a1=self.a1, a2=self.a2, cov=self.cov, fps=np.array(self.fps),
                  model=np.array(self.model), kind=np.array("motion_prior"))

    @classmethod
    def load(cls, path: Path) -> "MotionPrior":
        def build(z):
            if str(z["kind"]) != "motion_prior":
                raise KeyError("kind")
            return cls(z["mean"], z["a1"], z["a2"], z["cov"], float(z["fps"]), str(z["model"]))

        return load_prior(path, "motion prior", "egomocap train-prior --motion-out", build)

    def check_rate(self, fps: float, where: str) -> None:
        """One line when a run's frame rate is not the prior's (beyond 10%)."""
        if not np.isfinite(fps):
            raise InputError(f"{where}: a motion prior weighs motion per frame, and this run's frame rate is "
                             "unknown (an image folder: give its rate with --source-fps)")
        if abs(fps - self.fps) > 0.1 * self.fps:
            raise InputError(f"{where}: a motion prior learned at {self.fps:g} fps cannot weigh a run at "
                             f"{fps:g} fps (train it again: egomocap train-prior DIR --fps {fps:g} --motion-out FILE)")


def fit_motion_prior(sequences: list[np.ndarray], fps: float, model: str = "anny") -> MotionPrior:
    """Least squares for (a1, a2) per value over every sequence's consecutive triples [T_i, D],
    then the residuals' covariance, floored."""
    seqs = [s.reshape(len(s), -1).astype(np.float64) for s in sequences if len(s) >= 3]
    if not seqs:
        raise InputError("a motion prior needs at least one sequence of 3 frames or more")
    mean = np.concatenate(seqs).mean(0)
    ys = [s - mean for s in seqs]
    cur = np.concatenate([y[2:] for y in ys])
    p1 = np.concatenate([y[1:-1] for y in ys])
    p2 = np.concatenate([y[:-2] for y in ys])
    # per value d: [[p1.p1, p1.p2], [p1.p2, p2.p2]] [a1, a2] = [p1.cur, p2.cur]
    s11, s12, s22 = (p1 * p1).sum(0) + RIDGE, (p1 * p2).sum(0), (p2 * p2).sum(0) + RIDGE
    b1, b2 = (p1 * cur).sum(0), (p2 * cur).sum(0)
    det = s11 * s22 - s12 * s12
    a1 = (s22 * b1 - s12 * b2) / det
    a2 = (s11 * b2 - s12 * b1) / det
    e = cur - a1 * p1 - a2 * p2
    cov = e.T @ e / len(e)
    floor = max(COV_FLOOR_OF_MEDIAN * float(np.median(np.diag(cov))), 1e-9)
    cov = cov + floor * np.eye(len(mean))
    return MotionPrior(mean, a1, a2, cov, float(fps), model)
