"""The 'scene' stage of the pipeline."""

from ..errors import NotBuiltError


def run_sfm(ws, cfg, *args):
    raise NotBuiltError("this stage is not built yet (issue 5)")
