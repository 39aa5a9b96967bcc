"""What a rendered person wears: skin, hair, a top, trousers or shorts, shoes, each its own colour.

A detector trained on photographs of people looks for a person's parts: a face and hands in
skin, a top and trousers of different colours, shoes at the ends of the legs. A body drawn in
one colour (or two, split at the shoulders, as the renders were before this) is a silhouette.
Each vertex takes the part of the bone that moves it most (the body model's skinning weights,
in the rest pose), so the parts follow the body whatever it does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SKIN, HAIR, TOP, BOTTOM, SHOES = range(5)
PARTS = ("skin", "hair", "top", "bottom", "shoes")

# RGBA palettes (linear 0-1, as the renderer takes them)
SKINS = ((0.86, 0.68, 0.56), (0.96, 0.80, 0.69), (0.78, 0.57, 0.44), (0.55, 0.38, 0.26), (0.36, 0.23, 0.15))
HAIRS = ((0.10, 0.07, 0.05), (0.30, 0.19, 0.10), (0.55, 0.40, 0.22), (0.80, 0.68, 0.45), (0.45, 0.45, 0.45))
BOTTOMS = ((0.15, 0.20, 0.35), (0.10, 0.10, 0.12), (0.35, 0.33, 0.30), (0.55, 0.47, 0.35), (0.25, 0.30, 0.22))
SHOES_ = ((0.08, 0.08, 0.08), (0.9, 0.9, 0.88), (0.35, 0.22, 0.12), (0.5, 0.1, 0.1))


@dataclass(frozen=True)
class Outfit:
    colours: tuple  # RGBA per part, in ``PARTS`` order
    short_sleeves: bool = False
    shorts: bool = False


def outfit(top, skin, key) -> Outfit:
    """A person's outfit around a given top and skin colour (RGBA; the crowd's ``clothes`` and
    ``skin``): hair, trousers, shoes and sleeve and leg length drawn from ``key``'s own stream,
    so adding them changed no other draw of the sequence."""
    rng = np.random.default_rng(key)
    hair = (*HAIRS[rng.integers(len(HAIRS))], 1.0)
    bottom = (*BOTTOMS[rng.integers(len(BOTTOMS))], 1.0)
    shoes = (*SHOES_[rng.integers(len(SHOES_))], 1.0)
    return Outfit((tuple(skin), hair, tuple(top), bottom, shoes), short_sleeves=bool(rng.random() < 0.4),
                  shorts=bool(rng.random() < 0.2))


def bone_part(name: str, o: Outfit) -> int:
    """The part a bone's skin belongs to (anny's bone names)."""
    if name.startswith(("head", "neck", "eye", "wrist", "finger", "metacarpal")):
        return SKIN
    if name.startswith(("foot", "toe")):
        return SHOES
    if name.startswith("lowerarm"):
        return SKIN if o.short_sleeves else TOP
    if name.startswith(("upperarm", "shoulder", "clavicle", "spine")):
        return TOP
    if name.startswith("lowerleg"):
        return SKIN if o.shorts else BOTTOM
    return BOTTOM  # root, pelvis, upper legs


def vertex_parts(bone_names: list[str], vertex_bones: np.ndarray, vertex_weights: np.ndarray,
                 rest_vertices: np.ndarray, rest_heads: np.ndarray, o: Outfit) -> np.ndarray:
    """[V] part of each vertex: the part whose bones (``bone_part``) move it most, their skinning
    weights summed (the heaviest single bone made a sawtooth of the waist); hair where the
    head's skin is more than 6 cm above the eyes or 7 cm behind them (the rest pose looks along
    -y, z up)."""
    of_bone = np.array([bone_part(b, o) for b in bone_names])
    score = np.zeros((len(vertex_bones), len(PARTS)))
    np.add.at(score, (np.arange(len(vertex_bones))[:, None], of_bone[vertex_bones]), vertex_weights)
    parts = score.argmax(1)
    heaviest = vertex_bones[np.arange(len(vertex_bones)), vertex_weights.argmax(1)]
    eyes = (rest_heads[bone_names.index("eye.L")] + rest_heads[bone_names.index("eye.R")]) / 2
    head = heaviest == bone_names.index("head")
    rel = rest_vertices - eyes
    parts[head & ((rel[:, 2] > 0.06) | ((rel[:, 1] > 0.07) & (rel[:, 2] > -0.05)))] = HAIR
    return parts


def body_parts(body, o: Outfit) -> np.ndarray:
    """``vertex_parts`` of an ``AnnyBody``; of any other body model, skin on its top 18% (the
    head and neck) and the top below, from its rest vertices."""
    if not hasattr(body, "_labels"):
        z = body.rest_vertices.numpy()[:, 2]
        return np.where(z > np.percentile(z, 82), SKIN, TOP)
    m = body._model
    return vertex_parts(body._labels, m.vertex_bone_indices.long().numpy(), m.vertex_bone_weights.float().numpy(),
                        body._rest_vertices.numpy(), body._rest_bone_heads.numpy(), o)


def face_parts(faces: np.ndarray, parts: np.ndarray) -> np.ndarray:
    """[F] part of each triangle: most of its vertices' (the first's where all three differ), so
    that every triangle is in exactly one part and the parts' meshes tile the body."""
    a, b, c = parts[faces[:, 0]], parts[faces[:, 1]], parts[faces[:, 2]]
    return np.where((b == c) & (a != b), b, a)
