"""A rendered person's clothes (synth/outfit.py): every part where it belongs, in the frames too."""

import numpy as np
import pytest
import torch

from egomocap.synth.outfit import BOTTOM, HAIR, PARTS, SHOES, SKIN, TOP, body_parts, face_parts, outfit


@pytest.fixture(scope="module")
def body():
    from egomocap.body.anny_body import AnnyBody

    return AnnyBody(torch.float32)


def _heaviest(body, *prefixes):
    m = body._model
    bones = m.vertex_bone_indices.long().numpy()[np.arange(m.vertex_bone_indices.shape[0]),
                                                 m.vertex_bone_weights.float().numpy().argmax(1)]
    ids = [i for i, n in enumerate(body._labels) if n.startswith(prefixes)]
    return np.isin(bones, ids)


def test_each_part_where_it_belongs(body):
    o = outfit((0.2, 0.3, 0.55, 1.0), (0.86, 0.68, 0.56, 1.0), 0)
    parts = body_parts(body, o)
    v = body.rest_vertices.numpy()
    assert set(np.unique(parts)) == set(range(len(PARTS)))
    assert (parts[_heaviest(body, "finger", "metacarpal")] == SKIN).mean() > 0.9
    assert (parts[_heaviest(body, "toe", "foot")] == SHOES).mean() > 0.9
    assert (parts[_heaviest(body, "spine")] == TOP).mean() > 0.9
    assert (parts[_heaviest(body, "upperleg")] == BOTTOM).mean() > 0.9
    hair = v[parts == HAIR]
    face = v[_heaviest(body, "head") & (parts == SKIN)]
    assert len(hair) > 100 and np.median(hair[:, 2]) > np.median(face[:, 2])  # hair above the face
    assert np.median(hair[:, 1]) > np.median(face[:, 1])  # and behind it (the rest pose looks along -y)
    # sleeves and legs as the outfit has them
    fore = _heaviest(body, "lowerarm")
    sleeves = outfit(o.colours[TOP], o.colours[SKIN], next(k for k in range(50) if outfit((0,) * 4, (0,) * 4, k)
                                                              .short_sleeves))
    assert (body_parts(body, sleeves)[fore] == SKIN).mean() > 0.8
    longs = next(k for k in range(50) if not outfit((0,) * 4, (0,) * 4, k).short_sleeves)
    assert (body_parts(body, outfit(o.colours[TOP], o.colours[SKIN], longs))[fore] == TOP).mean() > 0.8


def test_outfit_keeps_its_top_and_skin_and_is_seeded():
    top, skin = (0.9, 0.1, 0.1, 1.0), (0.5, 0.4, 0.3, 1.0)
    o = outfit(top, skin, [3, 41, 2])
    assert o.colours[TOP] == top and o.colours[SKIN] == skin and o == outfit(top, skin, [3, 41, 2])
    assert len({outfit(top, skin, k) for k in range(20)}) > 5


def test_triangles_take_most_of_their_vertices_part():
    parts = np.array([SKIN, TOP, TOP, BOTTOM, SHOES])
    faces = np.array([[0, 1, 2], [1, 0, 0], [0, 3, 4], [3, 3, 3]])
    assert face_parts(faces, parts).tolist() == [TOP, SKIN, SKIN, BOTTOM]


def test_a_rendered_partner_wears_the_outfit(body, tmp_path):
    """In a rendered frame the partner's top and trousers are seen in their own colours: the top's
    pixels in the upper body, the trousers' in the lower."""
    import cv2

    from egomocap.synth.render_frames import CLOTHES, SKIN as SKIN_RGBA, render_sequence
    from egomocap.synth.sequence import SynthSpec, make_sequence

    spec = SynthSpec(interaction="greeting", distance=2.5, frames=1, seed=4)
    seq = make_sequence(spec, body)
    render_sequence(seq.gt, body, spec.image_size, tmp_path / "rgb", seed=4, people=tmp_path / "people.npz")
    img = cv2.imread(str(tmp_path / "rgb" / "000000.png"))[..., ::-1].astype(float) / 255
    box = np.load(tmp_path / "people.npz")["visible_box"][0, 0].astype(int)
    o = outfit(CLOTHES, SKIN_RGBA, [4, 41, 0])
    crop = img[box[1]:box[3], box[0]:box[2]]
    h = len(crop)

    def share(region, colour):  # pixels whose chromaticity is the colour's (shading changes brightness only)
        c = np.asarray(colour[:3])
        chroma = region / np.maximum(region.sum(-1, keepdims=True), 1e-3)
        return (np.linalg.norm(chroma - c / c.sum(), axis=-1) < 0.03).mean()

    assert share(crop[int(0.25 * h):int(0.45 * h)], o.colours[TOP]) > 0.2
    assert share(crop[int(0.65 * h):int(0.85 * h)], o.colours[BOTTOM]) > share(crop[int(0.65 * h):int(0.85 * h)],
                                                                               o.colours[TOP])
