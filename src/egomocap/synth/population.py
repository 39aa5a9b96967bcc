"""The partners of the synthetic suite: adults with statures drawn as in a population survey.

Adult men stand about 1.75 m and women about 1.62 m, each with a standard deviation of about
7 cm (round figures of national height surveys). A partner is a man or a woman with equal
chance, of an adult age (anny's age phenotype 0.70-0.85, between its 'young' and 'old' anchors), with muscle, weight and proportions spread about anny's middle, and
the stature drawn from their sex's distribution (the height phenotype is solved for it).
The camera wearers are drawn from the same adults, so their eye height, one of the method's
cues to the scale, varies as it does among real wearers. Children are left out: the method's
shape prior is an adult's, and a child's size would be read as a distant adult's (the scale S
cannot tell them apart).
"""

from __future__ import annotations

import numpy as np
import torch

STATURE_M = {"male": (1.75, 0.07), "female": (1.62, 0.065)}

# Standing eye height over stature (the truth's own copy of the anthropometric ratio the method
# assumes in fitting.scale_prior, so that changing the method's does not change the truth).
EYE_HEIGHT_RATIO = 0.936


def sample_stature(rng: np.random.Generator) -> tuple[str, float]:
    """A sex (equal chance) and a stature in metres drawn from that sex's distribution."""
    sex = "male" if rng.random() < 0.5 else "female"
    return sex, float(rng.normal(*STATURE_M[sex]))


def sample_eye_height(rng: np.random.Generator) -> float:
    """A camera wearer's standing eye height in metres: an adult's stature times EYE_HEIGHT_RATIO."""
    return EYE_HEIGHT_RATIO * sample_stature(rng)[1]


def sample_adult_shape(body, rng: np.random.Generator) -> tuple[torch.Tensor, float]:
    """A shape code [1, D] for ``body`` and its stature in metres.

    anny: as the module says. Other bodies (SMPL-X: unit-variance betas): N(0, 0.5) betas.
    """
    if not hasattr(body, "shape_code"):
        shape = torch.as_tensor(rng.normal(0, 0.5, (1, body.shape_dim)), dtype=body.dtype)
        return shape, float(body.stature(shape)[0])
    sex, target = sample_stature(rng)
    gender = rng.uniform(0.0, 0.15) if sex == "male" else rng.uniform(0.85, 1.0)
    age = rng.uniform(0.70, 0.85)  # between anny's 'young' (2/3) and 'old' (1) anchors
    muscle, weight, proportions = 1 / (1 + np.exp(-rng.normal(0, 0.5, 3)))
    lo, hi = 0.02, 0.98
    with torch.no_grad():
        for _ in range(30):  # bisection on the height phenotype (stature grows with it)
            mid = 0.5 * (lo + hi)
            code = body.shape_code([[gender, age, muscle, weight, mid, proportions]])
            if float(body.stature(code)[0]) < target:
                lo = mid
            else:
                hi = mid
        code = body.shape_code([[gender, age, muscle, weight, 0.5 * (lo + hi), proportions]])
        return code, float(body.stature(code)[0])
