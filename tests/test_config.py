import pytest

from egomocap.config import RunConfig
from egomocap.errors import InputError


@pytest.mark.parametrize("suffix", [".yaml", ".json"])
def test_config_roundtrip(tmp_path, suffix):
    cfg = RunConfig()
    cfg.video.fps = 5.0
    cfg.sfm.intrinsics = (500.0, 510.0, 320.0, 240.0)
    cfg.fit.stages[1].iterations = 7
    p = tmp_path / f"c{suffix}"
    cfg.save(p)
    cfg2 = RunConfig.load(p)
    assert cfg2 == cfg
    assert cfg2.fit.stages[1].name == "contact" and cfg2.fit.stages[1].iterations == 7


def test_unknown_key_is_an_error(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("video:\n  fsp: 3\n")
    with pytest.raises(InputError, match=r"unknown option\(s\) \['fsp'\]"):
        RunConfig.load(p)


def test_paper_schedule_defaults():
    st = {s.name: s for s in RunConfig().fit.stages}
    assert list(st) == ["data", "contact", "temporal"]
    assert st["data"].w_contact == 0 and st["data"].w_temporal == 0
    assert st["contact"].w_contact == 0.1 and st["contact"].w_temporal == 0
    assert not st["contact"].optimise_cameras and st["contact"].optimise_scale
    assert st["temporal"].w_temporal == 0.1 and st["temporal"].optimise_cameras


def test_a_config_file_given_on_a_run_folder_changes_only_its_own_keys(tmp_path):
    """``egomocap sfm RUN --config sfm_only.yaml``: the run's saved frame rate and fit stay, so the
    stages before sfm are not redone with the defaults."""
    from egomocap.run_options import build_config

    saved = RunConfig()
    saved.video.fps, saved.video.max_frames, saved.sfm.dense = 5.0, 20, "none"
    saved.fit.stages[1].iterations = 7
    p = tmp_path / "sfm.yaml"
    p.write_text("sfm:\n  matcher: exhaustive\n")
    cfg = build_config(p, base=saved.to_dict())
    assert cfg.sfm.matcher == "exhaustive" and cfg.sfm.dense == "none"  # the file's key, the run's other sfm keys
    assert (cfg.video.fps, cfg.video.max_frames, cfg.fit.stages[1].iterations) == (5.0, 20, 7)
    assert build_config(p).video.fps == RunConfig().video.fps  # no run folder: the file over the defaults
    assert build_config(p, base=saved.to_dict(), max_frames=9).video.max_frames == 9  # flags over both
    p.write_text("sfm:\n  matchr: exhaustive\n")
    with pytest.raises(InputError, match=r"sfm.yaml.*unknown option\(s\) \['matchr'\]"):
        build_config(p, base=saved.to_dict())
