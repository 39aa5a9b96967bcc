"""A sun for the rendered scene: the people's shadows on the ground, and the light they are lit by.

Outdoors, a person walks over their own shadow: a dark shape joined to the feet that moves with
the body, which neither SfM's people masks nor a detector's box covers. Each sequence has one
sun, its height and bearing drawn from the seed; every person's mesh is flattened along the
sun's rays onto the ground, drawn, and where the ground is what the camera sees there, the
ground is darkened. The people are lit from the same sun (``Renderer.draw``'s ``light``).

Not modelled: the walls', crates' and furniture's own shadows, shadows that fall on anything
but the ground, soft edges (the sun is a point).
"""

from __future__ import annotations

import numpy as np

SUN_ELEVATION_DEG = (35.0, 65.0)  # a day's sun, from the seed
SHADE = 0.55  # the ground's brightness in shadow: the sky's light without the sun's


def sun_towards(rng: np.random.Generator) -> np.ndarray:
    """[3] unit world direction from the ground towards the sun (z up)."""
    el = np.radians(rng.uniform(*SUN_ELEVATION_DEG))
    az = rng.uniform(0, 2 * np.pi)
    return np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])


def on_ground(v_world: np.ndarray, sun: np.ndarray) -> np.ndarray:
    """[V, 3] the vertices moved along the sun's rays onto the ground z = 0 (those below it stay)."""
    t = np.maximum(v_world[:, 2], 0.0) / sun[2]
    return v_world - t[:, None] * sun


def shadow_mask(shadow_z: np.ndarray, scene_z: np.ndarray) -> np.ndarray:
    """[H, W] pixels where a shadow on the ground is seen: the flattened bodies (which lie on the
    ground) were drawn there at the depth of what the camera sees, to 1% and 1 cm (not behind a
    crate, a wall or a bench)."""
    seen = np.isfinite(shadow_z) & np.isfinite(scene_z)
    with np.errstate(invalid="ignore"):
        return seen & (np.abs(scene_z - shadow_z) <= 0.01 * shadow_z + 0.01)
