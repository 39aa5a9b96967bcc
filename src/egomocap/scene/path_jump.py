"""Does an SfM model's camera path jump? A head moves smoothly from frame to frame; a model that
puts the frames in two still clusters joined by one leap is a degenerate reconstruction, however
well it reprojects.

Seen on a rendered jog through a scene textured with photographs (``bench --scene-photos``,
jogging at 1.5 m): 30 of 30 frames registered at the true focal length, 0.32 px of reprojection
error, and the cameras in two clusters 0.03 apart per frame joined by two steps that held 45% of
the path: 9.4 deg and 1.3 m from the truth, and the fit's W-MPJPE 1.7 m, all reported as
plausible. Every other SfM path measured (the rendered suite's walks and jogs, 18 models, and the
shared pexels walk) spends at most 9% of its length in two consecutive steps, each step within
1.4 times the median.
"""

from __future__ import annotations

import numpy as np

MAX_JUMP_SHARE = 0.3  # of the path's length in two consecutive steps
JUMP_OVER_MEDIAN = 5.0  # ... the larger of which is this many median steps at least
# (a clip that stands still but for two strides also leaps: it is then posed as a turning camera,
# which for a clip that mostly stands is near the truth)
MIN_STEPS = 8  # fewer steps say nothing about smoothness


def path_jump(centres: np.ndarray) -> float:
    """The largest share of the path's length travelled in two consecutive steps whose larger
    one is over ``JUMP_OVER_MEDIAN`` median steps (0 where no step is; ``centres`` [N, 3] in
    frame order, registered frames only)."""
    steps = np.linalg.norm(np.diff(np.asarray(centres, float), axis=0), axis=1)
    if len(steps) < MIN_STEPS or steps.sum() <= 0:
        return 0.0
    pair = steps[:-1] + steps[1:]
    big = np.maximum(steps[:-1], steps[1:]) > JUMP_OVER_MEDIAN * np.median(steps)
    return float((pair * big).max() / steps.sum())


def model_path_jump(rec, names: list[str]) -> float:
    """``path_jump`` of a pycolmap model's registered cameras, in the order of ``names``."""
    by_name = {im.name: im for im in rec.images.values() if im.has_pose}
    centres = [by_name[n].projection_center() for n in names if n in by_name]
    return path_jump(np.array(centres).reshape(-1, 3))
