"""Everyone in one world (``--people``): the fit stage writes a body file per person, and the
evaluation, renders and exports carry them all."""

import json

import numpy as np
import pytest

from conftest import short_fit_yaml


@pytest.fixture(scope="module")
def people_run(tmp_path_factory):
    """A synthetic run folder with a companion beside the partner (track 1), fitted."""
    from egomocap.config import RunConfig
    from egomocap.stages import run_stages
    from egomocap.synth.run_folder import write_synthetic_run
    from egomocap.synth.sequence import SynthSpec

    root = tmp_path_factory.mktemp("people")
    ws, seq = write_synthetic_run(root / "run", SynthSpec(interaction="greeting", frames=10, seed=4, companions=1,
                                                                     lost_run_chance=0.0))
    (root / "short.yaml").write_text(short_fit_yaml())
    cfg = RunConfig.load(root / "short.yaml")
    run_stages(ws, cfg, None, until="fit", given=("frames", "detect", "sfm"))
    return ws, seq, cfg


@pytest.mark.slow
def test_each_person_fitted_has_bodies_in_the_same_world_and_is_scored_against_their_own_truth(people_run):
    from egomocap.eval.evaluate import evaluate_run

    ws, seq, cfg = people_run
    partner, other = ws.bodies(), ws.people_bodies()
    assert list(other) == [1]
    assert other[1].scale == partner.scale and np.array_equal(other[1].world_from_cam, partner.world_from_cam)
    summary = json.loads(ws.fit_summary.read_text())
    assert summary["people"]["1"]["bodies"] == "bodies_1.npz"
    assert len(summary["scale_cues"]["contact_per_person"]) == 2
    m = evaluate_run(ws.root, ws.root / "gt.npz")
    # the companion scored against the companion's truth, not the partner's
    assert m["person_1_W-MPJPE"] < 400 and m["W-MPJPE"] < 400
    gap = np.linalg.norm(seq.gt["companion_keypoints_world"][0].mean(1) - seq.gt["keypoints_world"].mean(1), axis=-1)
    assert m["person_1_W-MPJPE"] < 1000 * gap.mean() / 2
    assert m["partner_matched_partner"] == 1.0 and m["person_partner_W-MPJPE"] == m["W-MPJPE"]
    assert m["everyone_W-MPJPE"] == pytest.approx((m["W-MPJPE"] + m["person_1_W-MPJPE"]) / 2)


@pytest.mark.slow
def test_render_and_export_draw_and_write_every_person(people_run):
    import trimesh

    from egomocap.export.run_export import export_run
    from egomocap.viz.run_render import render_run

    ws, seq, cfg = people_run
    info = export_run(ws.root)
    assert {"motion.bvh", "motion_1.bvh", "params.npz", "params_1.npz"} <= set(info["files"])
    with np.load(ws.export_dir / "params_1.npz") as z:
        np.testing.assert_allclose(z["joints_world"], ws.people_bodies()[1].joints_world)
    glb = trimesh.load(ws.export_dir / "motion.glb")
    # each frame's mesh holds both people (one primitive each), and the scene
    assert len(glb.geometry) == 2 * len(ws.bodies()) + 1, list(glb.geometry)[:6]
    render_run(ws.root)
    still = sorted(ws.render_dir.glob("world_top_*.png"))[0]
    import cv2

    img = cv2.imread(str(still))
    from egomocap.viz.run_render import PEOPLE_COLOURS

    # the companion's colour is in the top view (shaded: its hue, within a margin)
    rgb = np.array(PEOPLE_COLOURS[0][:3]) * 255
    hue = img[..., ::-1].astype(float)
    ratio = hue / np.maximum(hue.sum(-1, keepdims=True), 1)
    want = rgb / rgb.sum()
    assert (np.abs(ratio - want).max(-1) < 0.03).sum() > 50


def test_a_later_fit_of_the_partner_alone_leaves_no_other_person_behind(people_run, tmp_path):
    import shutil

    from egomocap.stages import run_stages
    from egomocap.workspace import Workspace

    ws0, _, cfg = people_run
    run = tmp_path / "run"
    shutil.copytree(ws0.root, run)
    ws = Workspace(run)
    (run / "keypoints_tracks.json").write_text(json.dumps({"partner": 0, "people_fitted": []}))
    (run / "keypoints_1.npz").unlink()
    for st in cfg.fit.stages:
        st.iterations = 2
    run_stages(ws, cfg, None, until="fit", given=("frames", "detect", "sfm"), force=("fit",))
    assert not (run / "fit" / "bodies_1.npz").exists() and ws.people_bodies() == {}


def test_a_person_is_shown_from_their_first_sighting_to_their_last():
    from egomocap.viz.run_render import shown_frames

    filled = np.array([1, 1, 0, 1, 0, 0, 1, 1], bool)
    bodies = type("Bodies", (), {"filled": filled, "__len__": lambda self: len(filled)})()
    np.testing.assert_array_equal(shown_frames(bodies), [0, 0, 1, 1, 1, 1, 0, 0])
