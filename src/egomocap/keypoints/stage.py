"""The 'keypoints' stage of the pipeline."""

from ..errors import NotBuiltError


def run_detect(ws, cfg, *args):
    raise NotBuiltError("this stage is not built yet (issue 4)")
