"""Stills of the synthetic partner's hand gestures (``synth/fingers.py``) on anny's mesh, seen
from the palm and from the thumb's side: a look at what the finger ranges and shapes make.

    python benchmarks/hand_stills.py [OUT.png]   (default docs/hand_gestures.png)
"""

import sys
from pathlib import Path

import cv2
import numpy as np
import torch


def main(out: Path) -> None:
    from egomocap.body.anny_body import AnnyBody
    from egomocap.body.anny_hands import anatomical_to_rotvec
    from egomocap.synth.fingers import for_limits, gesture
    from egomocap.viz.render import Renderer, Mesh
    from egomocap.look_at import look_at
    b = AnnyBody()
    faces = b.faces.numpy()
    tiles = []
    W = H = 320
    r = Renderer(W, H)
    for name in ("open", "relaxed", "point", "grasp", "fist", "count3"):
        p = b.zero_params(1)
        local = for_limits(b.hand_limits, gesture(name, "L"), gesture(name, "R"))
        p.hand_pose = anatomical_to_rotvec(b.hand_limits, torch.as_tensor(local[None], dtype=torch.float32))
        with torch.no_grad():
            v = b(p, "coco17", full_mesh=True).vertices[0].numpy().astype(np.float64)
        wrist = b._rest_bone_heads[b._labels.index("wrist.R")].numpy()
        tip = b._rest_bone_heads[b._labels.index("finger3-1.R")].numpy()
        centre = wrist + 0.6 * (tip - wrist)
        from egomocap.body.anny_hands import palm_direction
        heads = {n: b._rest_bone_heads[i] for i, n in enumerate(b._labels)}
        nrm = palm_direction(heads, "R").numpy()
        across = (heads["finger5-1.R"] - heads["finger2-1.R"]).numpy(); across /= np.linalg.norm(across)
        for view, eye_off in (("palm", 0.4 * nrm), ("thumb side", -0.4 * across)):
            c_from_w = np.linalg.inv(look_at(centre + eye_off, centre))
            vc = v @ c_from_w[:3, :3].T + c_from_w[:3, 3]
            K = np.array([[450.0, 0, W / 2], [0, 450.0, H / 2], [0, 0, 1]])
            img = r.draw([Mesh(vc, faces)], K)
            rgb = (img[..., :3] * 255).astype(np.uint8) if img.dtype != np.uint8 else img[..., :3].copy()
            rgb = np.ascontiguousarray(rgb)
            cv2.putText(rgb, f"{name} ({view})", (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (255, 255, 255), 1)
            tiles.append(rgb)
    rows = [np.concatenate(tiles[i:i + 4], 1) for i in range(0, len(tiles), 4)]
    cv2.imwrite(str(out), cv2.cvtColor(np.concatenate(rows, 0), cv2.COLOR_RGB2BGR))
    print(out)


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parents[1] / "docs" / "hand_gestures.png")
