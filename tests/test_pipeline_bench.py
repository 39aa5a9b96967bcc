"""The benchmark of the whole pipeline (``egomocap bench``): rendering cached by spec, every
method scored, and the same numbers to the bit from a second, separate run."""

import pytest

from conftest import short_fit
from egomocap.config import RunConfig
from egomocap.synth.pipeline_bench import pipeline_suite, rendered, run_sequence, spec_key
from egomocap.synth.sequence import SynthSpec


def test_suite_covers_four_interactions_at_three_distances():
    suite = pipeline_suite()
    assert len(suite) == 12 and {s.interaction for s in suite} == {"greeting", "touring", "jogging", "throw_catch"}
    assert len({spec_key(s) for s in suite}) == 12  # one render folder each
    assert spec_key(SynthSpec(seed=1)) != spec_key(SynthSpec(seed=1, motions="bvh"))  # the motion is in the key
    through = pipeline_suite(camera_effects=True)  # the same sequences through a headset's camera, rendered apart
    assert all(s.camera_effects for s in through) and not any(s.camera_effects for s in suite)
    assert not {spec_key(s) for s in through} & {spec_key(s) for s in suite}


@pytest.mark.slow
def test_pipeline_sequence_is_cached_and_deterministic(tmp_path):
    spec = SynthSpec(interaction="touring", distance=2.5, frames=12, seed=11)
    cfg = RunConfig(fit=short_fit())  # caching and determinism, not accuracy
    methods = ("em", "full")  # the per-frame row and the whole method: the other two fit as these do
    a = run_sequence(spec, tmp_path / "a", dense="none", cfg=cfg, methods=methods)
    assert "failed" not in a, a.get("failed")
    assert a["detected"] >= 0.9 and a["posed"] >= 0.9
    assert set(a["methods"]) == set(methods)
    for m in a["methods"].values():
        assert "failed" not in m and m["W-MPJPE"] > 0 and m["MPJPE"] > 0
    frames = sorted((tmp_path / "a" / "render" / spec_key(spec) / "rgb").glob("*.png"))
    stamp = [p.stat().st_mtime_ns for p in frames]
    assert rendered(spec, tmp_path / "a" / "render") == frames[0].parent.parent
    assert [p.stat().st_mtime_ns for p in frames] == stamp  # not rendered again
    b = run_sequence(spec, tmp_path / "b", dense="none", cfg=cfg, methods=methods)  # everything again, elsewhere
    for method, m in a["methods"].items():
        for k in ("W-MPJPE", "MPJPE", "PA-MPJPE", "PJE-U", "scale_error"):
            assert b["methods"][method][k] == m[k], (method, k)
