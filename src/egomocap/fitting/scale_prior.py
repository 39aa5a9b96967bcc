"""The camera wearer's eye height as a second cue to the scale S, fused with the partner's size.

S (SfM units per metre) has two independent cues:

- the partner's size. A body k times larger k times farther gives the same image, so where the
  fitted body stands on the SfM ground fixes S only given its stature, which rests on the
  shape prior's adult mean (or ``fit.partner_height``);
- the wearer's eye height. A head-mounted camera rides at the wearer's eyes, so its height above
  the SfM ground (SfM units) over that eye height (metres) is S. Unknown, it is the population's.

Both heights are adults', each spread over the population by 5.7% (log sd of adult statures), so
neither alone does better than that. Between the data and contact stages the fit takes the
body cue S_c (the median over frames of the S at which the data stage's lowest contact vertex
touches the ground, :meth:`Fitter.contact_scale`) and the eye cue S_e, and fuses them in log
space weighted by their variances (:func:`fuse`). The body is then rescaled about each camera
by ``k = S_c / S*`` (its image and its place in the SfM world unchanged) and held at that
stature, and S is held (``fit.hold_scale``) while the later stages place the body.

Why a fusion step and not a prior term on S in the energy: measured (bench suite, full), a
term ``((log S - log S_e) / sigma)^2`` weighted to match the shape prior took S almost all the
way to S_e, even with the partner's height given (touring 3 m: S +6.3%, where the eye cue alone
says +6.6% and the body cue +0.5%), because the image barely resists moving the body along the
viewing rays (at the reprojection kernel's 100 px a 1% depth change costs less than a 1% change
of S under the eye term), so the body's size never weighed in. Fusing the two numbers directly
weighs each as its spread says.

Measured (``python benchmarks/scale_cues.py``: the bench suite and 8 more sequences, whose
wearers and partners are drawn from the same adults; mean |S / S_true - 1|), knowing nothing /
the partner's height / the wearer's height: the body cue alone 5.3% / 1.6% / 5.3%, the eye cue
alone 4.1% / 4.1% / 0.2%, fused and held 2.4% / 1.4% / 0.4%. The fusion cannot beat the
population: two adults' heights, each 5.7%, average to ~4% sd (~3% mean error) at best, and a
16-sequence sample lands on either side of that.

A camera that is not at eye height (chest mount, hand-held, a tall helmet) disagrees with a
plausible body by more than the two spreads allow; :func:`fuse` weighs the chance of that
against the disagreement and falls back on the body cue as the disagreement grows.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from ..types import CameraTrack, SceneMesh

# Standing eye height over stature, after Pheasant's anthropometric tables (British adults, about
# 1630 of 1740 mm for men, 1505 of 1610 mm for women: 0.937, 0.935).
EYE_HEIGHT_RATIO = 0.936
# Adults (men 1.75 +- 0.07 m, women 1.62 +- 0.065 m, equal numbers): mean stature 1.685 m, log sd
# 0.057. So an unknown wearer's eye is at 0.936 * 1.685 = 1.577 m, spread by 5.7%.
POPULATION_STATURE_M = 1.685
POPULATION_LOG_SD = 0.057
# A wearer's stature the user gives: the eye still varies by posture, head pitch, the camera's
# place on the head and the step (2-3 cm), 1.5% of an eye height.
GIVEN_LOG_SD = 0.015
# A partner's stature the user gives: the Stature term's 1 cm.
GIVEN_PARTNER_LOG_SD = 0.006
# The body cue's own error beyond the partner's size (pose and depth errors of the data stage, a
# foot in the air), log sd: S_c's rms error with the partner's height given, on the bench suite
# and 8 more sequences (``python benchmarks/scale_cues.py``), 2.1% (3 m: 0.5%; 1 m, where the
# legs leave the frame: 3.6%).
CONTACT_LOG_SD = 0.02
# A head-mounted camera is the premise of the method, but a user's may ride on the chest, in a
# hand or on a pole: the chance of that, and how far (in log S) such a camera may sit from the eye
# (from a camera at knee height, -1.0, to one on a 2-m pole, +0.3: about +-0.7). With these and
# neither height given, the cues are fused (chance at eye > 0.9) up to 20% apart, half-trusted
# at 30% (3.2 sd of the difference of two adults' heights), and the eye cue is dropped (< 0.1)
# beyond 37%; with the partner's height given, half-trusted at 22%. Measured (``benchmarks/scale_cues.py``,
# bench suite and 8 more sequences, nothing given, mean |S error|): these 2.4%; 0.1 and +-0.5,
# which hedge from ~15% apart, 2.9% (with a foot-frame selection since dropped, see
# ``Fitter.contact_scale``); a hard cut at 20% and CONTACT_LOG_SD 0.03, 2.6%.
P_NOT_AT_EYE = 0.05
NOT_AT_EYE_LOG = 0.7


def median_height_above(cameras: CameraTrack, ground: np.ndarray) -> float:
    """The median signed height of the camera centres above the plane ``n . x + d = 0``."""
    n, d = np.asarray(ground[:3], float), float(ground[3])
    return float(np.median(cameras.world_from_cam[:, :3, 3] @ n + d))


def camera_height(cameras: CameraTrack, scene: SceneMesh | None) -> float | None:
    """The median height of the cameras above the scene's ground plane, SfM units; None without
    a ground plane (or with the cameras below it)."""
    if scene is None or scene.ground is None:
        return None
    h = median_height_above(cameras, scene.ground)
    return h if h > 0 else None


def eye_height(wearer_height: float | None) -> tuple[float, float]:
    """(eye height in metres, its log sd) for a given wearer's stature, or the population's."""
    if wearer_height is not None:
        return EYE_HEIGHT_RATIO * wearer_height, GIVEN_LOG_SD
    return EYE_HEIGHT_RATIO * POPULATION_STATURE_M, POPULATION_LOG_SD


def body_cue_log_sd(partner_height: float | None) -> float:
    """The log sd of S_c: the partner's size (the population's, or a given height's) and the
    contact estimate's own error."""
    size = GIVEN_PARTNER_LOG_SD if partner_height is not None else POPULATION_LOG_SD
    return math.hypot(size, CONTACT_LOG_SD)


def fuse(S_body: float, sd_body: float, S_eye: float, sd_eye: float,
         may_not_be_at_eye: bool = True) -> tuple[float, float]:
    """The fused S and the probability that the camera is at eye height.

    ``may_not_be_at_eye`` False (the user gave the wearer's height, saying the camera is at
    their eyes): the variance-weighted mean, with probability 1.

    Two models of the eye cue: the camera is at the wearer's eye (prior ``1 - P_NOT_AT_EYE``;
    the cues then differ by a normal of sd ``hypot(sd_body, sd_eye)``) or it is anywhere within
    ``NOT_AT_EYE_LOG`` of it (a uniform in log S, whose density also stands for farther). The
    answer is the posterior mean of log S: the variance-weighted mean of the two cues under the
    first model, the body cue under the second, mixed by their posterior probabilities."""
    a, b = math.log(S_body), math.log(S_eye)
    wa, wb = sd_body ** -2, sd_eye ** -2
    fused = (wa * a + wb * b) / (wa + wb)
    if not may_not_be_at_eye:
        return math.exp(fused), 1.0
    sd = math.hypot(sd_body, sd_eye)
    at_eye = (1 - P_NOT_AT_EYE) * math.exp(-0.5 * ((a - b) / sd) ** 2) / (sd * math.sqrt(2 * math.pi))
    elsewhere = P_NOT_AT_EYE / (2 * NOT_AT_EYE_LOG)  # farther still: "elsewhere" all the more
    p = at_eye / (at_eye + elsewhere)
    return math.exp(p * fused + (1 - p) * a), p


def shape_with_stature(body, shape: torch.Tensor, target_m: float, iterations: int = 6) -> torch.Tensor:
    """``shape`` [1, D] moved along the stature's gradient (the cheapest way under the shape
    prior's L2) until its stature is ``target_m``: Newton steps."""
    z = shape.detach().clone()
    for _ in range(iterations):
        with torch.enable_grad():
            z.requires_grad_(True)
            H = body.stature(z)[0]
            (g,) = torch.autograd.grad(H, z)
        with torch.no_grad():
            z = z + (target_m - H) * g / g.square().sum().clamp(min=1e-12)
    return z.detach()
