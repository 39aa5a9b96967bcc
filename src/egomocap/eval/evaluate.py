"""Evaluate a fit against the truth of a synthetic sequence (``egomocap eval``)."""

from __future__ import annotations

import numpy as np

from ..body import joint_sets
from ..projection import project
from ..rigid import inverse, transform
from ..types import metric_cameras
from . import metrics


# the foot points whose world speed in stance is the foot skating
FOOT_PARTS = ("ankle", "heel", "bigtoe", "foot_index")
# PA-MPJPE by body part (issue 18, deliverable 6: where the remaining error is)
BODY_PARTS = {"head": ("nose", "eye", "ear", "neck"), "shoulders_hips": ("shoulder", "hip", "midhip"),
              "elbows": ("elbow",), "wrists": ("wrist",), "knees": ("knee",),
              "feet": ("ankle", "heel", "bigtoe", "smalltoe", "foot_index")}


def pa_breakdown(pred_cam: np.ndarray, gt_cam: np.ndarray, in_view: np.ndarray, joint_set: str) -> dict[str, float]:
    """PA-MPJPE (mm) of the joints whose true projection is in the image and of those outside it
    (or behind the camera), and per body part (``BODY_PARTS``); NaN where there are none."""
    err = metrics.pa_errors(pred_cam, gt_cam)
    mean = lambda m: float(err[m].mean()) if m.any() else float("nan")  # noqa: E731
    out = {"PA-MPJPE_in_view": mean(in_view), "PA-MPJPE_out_of_view": mean(~in_view)}
    for part, words in BODY_PARTS.items():
        idx = joint_sets.part_indices(joint_set, *words)
        out[f"PA-MPJPE_{part}"] = float(err[:, idx].mean()) if idx else float("nan")
    return out


def hand_metrics(fit: dict, gt: dict, joint_set: str) -> dict[str, float]:
    """Hand MPJPE (wrist-aligned) and PA-MPJPE (mm) of both hands' 21 points in the camera frame,
    and the 2D error of the hand points (px, where the truth is in the image); NaN without hands."""
    hands = list(joint_sets.hand_points(joint_set).values())  # each hand's 21 points, the wrist first
    if not hands:
        return {k: float("nan") for k in ("hand_MPJPE", "hand_PA-MPJPE", "hand_PA-MPJPE_seen", "hand_PJE")}
    per = [metrics.hand_errors(fit["keypoints_cam"][:, h], gt["keypoints_cam"][:, h]) for h in hands]
    # and over the frames where the hand is in the image (at least 5 of its points): what the
    # hand keypoints could show, apart from the frames it is out of view or behind the body
    seen = [(gt["keypoints_2d"][:, h, 2] > 0).sum(1) >= 5 for h in hands]
    per_seen = [metrics.hand_errors(fit["keypoints_cam"][m][:, h], gt["keypoints_cam"][m][:, h])["PA-MPJPE"] * m.sum()
                for h, m in zip(hands, seen) if m.any()]
    n_seen = sum(int(m.sum()) for m in seen)
    idx = [i for h in hands for i in h]
    pred_2d = project(fit["keypoints_cam"][:, idx], gt["K"])
    true = gt["keypoints_2d"][:, idx]
    T = len(true)
    return {"hand_MPJPE": float(np.mean([p["MPJPE"] for p in per])),
            "hand_PA-MPJPE": float(np.mean([p["PA-MPJPE"] for p in per])),
            "hand_PA-MPJPE_seen": float(sum(per_seen) / n_seen) if n_seen else float("nan"),
            "hand_PJE": metrics.pje(pred_2d, true[..., :2], true[..., 2] > 0, np.ones(T, bool))}


def face_metrics(fit: dict, gt: dict) -> dict[str, float]:
    """The head's direction error (deg, the angle between the fitted and the true face's forward
    direction, ``face_landmarks.face_forward``, camera frame): mean over all frames and over
    those where the face was found; NaN without face points in the fit or the truth."""
    from ..body.face_landmarks import face_forward

    if fit.get("face_cam") is None or "face_cam" not in gt:
        return {"head_deg": float("nan"), "head_deg_seen": float("nan")}
    cos = (face_forward(fit["face_cam"]) * face_forward(gt["face_cam"])).sum(-1)
    err = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    seen = np.asarray(gt.get("face_found", np.ones(len(err), bool)), bool)
    return {"head_deg": float(err.mean()), "head_deg_seen": float(err[seen].mean()) if seen.any() else float("nan")}


def body_points(fit: dict, gt: dict, joint_set: str) -> tuple[dict, dict, str]:
    """The fit and truth restricted to the body points of a joint set with hands (``NAME+hands``),
    so the body's metrics do not average in 42 hand points; unchanged without hands."""
    body = joint_sets.body_set(joint_set)
    if body == joint_set:
        return fit, gt, joint_set
    n = len(joint_sets.get(body))
    keys = ("keypoints_cam", "keypoints_world", "keypoints_2d")
    return ({k: (v[:, :n] if k in keys else v) for k, v in fit.items()},
            {k: (v[:, :n] if k in keys else v) for k, v in gt.items()}, body)


def evaluate(fit: dict, gt: dict, image_size) -> dict[str, float]:
    """All metrics for one sequence (the body's over its body points, the hands' apart).

    fit: ``keypoints_cam`` [T, K, 3] (metric), ``keypoints_world`` [T, K, 3] (metric world),
    ``world_from_cam`` [T, 4, 4] (SfM units), ``scale``; gt: a ``gt.npz`` dict.
    """
    hands = hand_metrics(fit, gt, str(gt["joint_set"]))
    face = face_metrics(fit, gt)
    fit, gt, js = body_points(fit, gt, str(gt["joint_set"]))
    K = gt["K"]
    pred_2d = project(fit["keypoints_cam"], K)
    gt_2d = gt["keypoints_2d"][..., :2]
    visible = gt["keypoints_2d"][..., 2] > 0
    partial = gt["partial"].astype(bool)
    hips = joint_sets.part_indices(js, "hip") or None
    # the method's metric world is its SfM world divided by S; align it to the truth by cameras
    cams_pred = metric_cameras(fit["world_from_cam"], fit["scale"])
    R, t = metrics.align_through_cameras(cams_pred, gt["world_from_cam"])
    aligned = fit["keypoints_world"] @ R.T + t
    feet = joint_sets.part_indices(js, *FOOT_PARTS)
    out = {
        "PJE-P": metrics.pje(pred_2d, gt_2d, visible, partial),
        "PJE-U": metrics.pje(pred_2d, gt_2d, visible, ~partial),
        "smoothness": metrics.smoothness(fit["keypoints_world"]),
        "MPJPE": metrics.mpjpe(fit["keypoints_cam"], gt["keypoints_cam"], hips),
        "PA-MPJPE": metrics.pa_mpjpe(fit["keypoints_cam"], gt["keypoints_cam"]),
        "W-MPJPE": metrics.w_mpjpe(fit["keypoints_world"], gt["keypoints_world"], R, t),
        "scale_error": metrics.scale_error(fit["scale"], float(gt["scene_scale"])),
        # the same bodies placed in the world at the true S: what the method's placement and
        # world terms are worth apart from its scale (E_M has none: S = 1)
        "W-MPJPE_true_S": w_mpjpe_at_scale(fit, gt, float(gt["scene_scale"])),
        "foot_skating": metrics.foot_skating(aligned[:, feet]) if feet else float("nan"),
        "ground_penetration": metrics.ground_penetration(aligned[:, feet]) if feet else float("nan"),
        "gt_smoothness": metrics.smoothness(gt["keypoints_world"]),
        # the truth's own skating: the procedural gait is sinusoidal with no foot locking, so its
        # feet slide too (bench suite: touring ~130, jogging ~200 mm/frame)
        "gt_foot_skating": metrics.foot_skating(gt["keypoints_world"][:, feet]) if feet else float("nan"),
        "stance_slide": metrics.stance_slide(aligned[:, feet]) if feet else float("nan"),
        "gt_stance_slide": metrics.stance_slide(gt["keypoints_world"][:, feet]) if feet else float("nan"),
        "partial_frames": float(partial.mean()),
        **pa_breakdown(fit["keypoints_cam"], gt["keypoints_cam"], visible, js),
        **hands,
        **face,
    }
    return out



def evaluate_result(r, gt: dict, image_size) -> dict[str, float]:
    """:func:`evaluate` of a fit's result (``fitting.optimise.FitResult``: its keypoints, cameras and S)."""
    return evaluate({"keypoints_cam": r.keypoints_cam, "keypoints_world": r.keypoints_world,
                     "world_from_cam": r.world_from_cam, "scale": r.scale}, gt, image_size)

def w_mpjpe_at_scale(fit: dict, gt: dict, S: float) -> float:
    """W-MPJPE (mm) of the fitted camera-frame bodies put into the world at scale ``S``."""
    cams = metric_cameras(fit["world_from_cam"], S)
    R, t = metrics.align_through_cameras(cams, gt["world_from_cam"])
    return metrics.w_mpjpe(transform(cams, fit["keypoints_cam"]), gt["keypoints_world"], R, t)


def truth_joint_set(truth: dict) -> str:
    """The joint set of a gt.npz (from the SynthSpec it stores)."""
    import ast

    spec = ast.literal_eval(str(truth["spec"])) if "spec" in truth else {}
    return spec.get("joint_set", "body25")


def fit_points(bodies, js: str) -> tuple[np.ndarray, np.ndarray]:
    """A fit's keypoints in the camera frames and the metric world [T, K, 3], in joint set ``js``
    (the truth's; posed again from the parameters where the fit's keypoints are another set)."""
    if js == bodies.joint_set:
        kworld = bodies.keypoints_world
        return transform(inverse(bodies.metric_world_from_cam()), kworld), kworld
    import torch

    from ..body.base import BodyParams
    from ..fitting.stage import body_named

    body = body_named(bodies.model)
    with torch.no_grad():
        kcam = body(BodyParams.from_arrays({k: np.asarray(v) for k, v in bodies.params.items()}), js
                    ).keypoints.double().numpy()
    return kcam, bodies.cam_to_metric_world(kcam)


def people_metrics(partner, people: dict, truth: dict, scored) -> dict[str, float]:
    """Everyone fitted (the partner's ``bodies`` and ``people``, by track id) against everyone in
    the truth (the partner and the companions of ``synth.companions``), matched one to one,
    greedily by W-MPJPE, so that a companion chosen as the partner (two people side by side are
    alike to the detect stage) is scored against the companion's truth. Each is scored as the
    partner is (``scored(bodies, gt)``): per fitted person ``person_<id>_W-MPJPE`` and
    ``_PA-MPJPE`` (id ``partner`` for the partner's), ``partner_matched_partner`` (1 where the
    partner's fit matched the partner's truth), and ``everyone_W-MPJPE``, the mean over the
    matched. Empty without companions in the truth or people besides the partner."""
    from ..synth.companions import companion_truth

    n = len(truth.get("companion_keypoints_world", ()))
    if not people or not n:
        return {}
    fitted = {"partner": partner, **{str(t): b for t, b in people.items()}}
    truths = {"partner": truth, **{f"companion_{k}": companion_truth(truth, k) for k in range(n)}}
    scores = {(f, g): scored(b, gt) for f, b in fitted.items() for g, gt in truths.items()}
    out, used_f, used_g = {}, set(), set()
    for (f, g), m in sorted(scores.items(), key=lambda kv: kv[1]["W-MPJPE"]):
        if f in used_f or g in used_g:
            continue
        used_f.add(f)
        used_g.add(g)
        out[f"person_{f}_W-MPJPE"], out[f"person_{f}_PA-MPJPE"] = m["W-MPJPE"], m["PA-MPJPE"]
        if f == "partner":
            out["partner_matched_partner"] = float(g == "partner")
    out["everyone_W-MPJPE"] = float(np.mean([v for key, v in out.items() if key.endswith("_W-MPJPE")]))
    return out


def evaluate_run(run_dir, gt_path, fit_dir: str = "fit", write: bool = True) -> dict[str, float]:
    """``egomocap eval``: a run folder's fit against a gt.npz, written to RUN/eval.json.

    When the run's keypoints are in another joint set than the truth's (a run of the whole
    pipeline on rendered frames has MediaPipe's), the fitted bodies are evaluated again in the
    truth's joint set.
    """
    from pathlib import Path

    from ..atomic import write_json
    from ..errors import InputError

    run_dir, gt_path = Path(run_dir), Path(gt_path)
    from ..workspace import Workspace

    bodies = Workspace(run_dir).bodies(fit_dir)
    if not gt_path.is_file():
        raise InputError(f"{gt_path}: ground truth file not found")
    with np.load(gt_path) as z:
        truth = {k: z[k] for k in z.files}
    if len(truth["keypoints_world"]) != len(bodies):
        raise InputError(f"{gt_path}: {len(truth['keypoints_world'])} frames, but the run has {len(bodies)}")
    ws = Workspace(run_dir)
    if ws.sfm_report.exists():
        # the run made its own SfM world, whose scale is not the sequence's: the true S is the
        # similarity between the run's cameras and the true ones (SfM units per metre)
        cams = Workspace(run_dir).cameras()
        s, _, _ = metrics.similarity_through_cameras(cams.world_from_cam[cams.registered],
                                                     truth["world_from_cam"][cams.registered])
        truth["scene_scale"] = np.array(1.0 / s)
    js = truth_joint_set(truth)
    kp = ws.keypoints()

    def scored(b, gt) -> dict[str, float]:
        kcam, kworld = fit_points(b, js)
        return evaluate({"keypoints_cam": kcam, "keypoints_world": kworld, "world_from_cam": b.world_from_cam,
                         "scale": b.scale}, gt, kp.image_size)

    m = scored(bodies, truth)
    m.update(people_metrics(bodies, ws.people_bodies(fit_dir), truth, scored))
    if write:
        write_json(ws.eval_json, m)
    return m
