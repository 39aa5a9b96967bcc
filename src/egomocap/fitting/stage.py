"""The 'fitting' stage of the pipeline."""

from ..errors import NotBuiltError


def run_fit(ws, cfg, *args):
    raise NotBuiltError("this stage is not built yet (issue 6)")
