"""Scene textures cut from photographs (synth/photo_textures.py): the mosaic, its pieces, its errors."""

import subprocess
import sys

import cv2
import numpy as np
import pytest

from egomocap.look_at import look_at
from egomocap.synth.photo_textures import (FLAT_GRADIENT, PATCH_M, PX_PER_M, flatness, photo_texture, photographs,
                                           scene_texture, split)
from egomocap.synth.textured_scene import Plane, noise_texture, render


def _photos(folder, flat_too: bool = False):
    """Two red-and-green photographs with edges at every scale (no blue), and a flat sky."""
    folder.mkdir()
    rng = np.random.default_rng(0)
    for k in range(2):
        im = np.zeros((300, 400, 3), np.uint8)
        for _ in range(200):
            x, y, r = rng.integers(0, 400), rng.integers(0, 300), rng.integers(3, 40)
            cv2.circle(im, (int(x), int(y)), int(r), (0, int(rng.integers(60, 256)), int(rng.integers(60, 256))), -1)
        cv2.imwrite(str(folder / f"street{k}.png"), im)  # PNG: JPEG bleeds colour across edges
    if flat_too:
        cv2.imwrite(str(folder / "sky.png"), np.full((300, 400, 3), (230, 180, 120), np.uint8))
    return str(folder)


def test_split_tiles_the_texture_with_pieces_between_the_bounds():
    rng = np.random.default_rng(3)
    rects = split(900, 300, rng, 20, 120)
    cover = np.zeros((300, 900), int)
    for x0, y0, x1, y1 in rects:
        cover[y0:y1, x0:x1] += 1
        assert min(x1 - x0, y1 - y0) >= 20 and max(x1 - x0, y1 - y0) <= 120
    assert (cover == 1).all()
    assert len(set((x1 - x0, y1 - y0) for x0, y0, x1, y1 in rects)) > 10  # pieces of many sizes


def test_mosaic_is_seeded_and_made_of_the_photographs(tmp_path):
    folder = _photos(tmp_path / "photos")
    a = photo_texture(640, 256, 5, folder, 16, 96)
    assert a.shape == (256, 640, 3) and not a.flags.writeable
    assert np.array_equal(a, photo_texture.__wrapped__(640, 256, 5, folder, 16, 96))  # same seed, same mosaic
    assert not np.array_equal(a, photo_texture(640, 256, 6, folder, 16, 96))
    # the photographs have no blue; a colour gain cannot make any
    assert a[..., 0].max() < 10 and a[..., 1:].mean() > 40


def test_flat_crops_are_drawn_again(tmp_path):
    folder = _photos(tmp_path / "photos", flat_too=True)
    assert len(photographs(folder)) == 3
    tex = photo_texture(1024, 1024, 0, folder, 32, 128)
    pieces = split(1024, 1024, np.random.default_rng([0, 31]), 32, 128)
    flat = [flatness(tex[y0:y1, x0:x1]) < FLAT_GRADIENT for x0, y0, x1, y1 in pieces]
    # a third of the photographs is sky: drawn once, a third of the pieces would be flat
    assert np.mean(flat) < 0.05, np.mean(flat)


def test_scene_texture_keeps_the_surface_aspect_and_turns_walls_upright(tmp_path):
    folder = _photos(tmp_path / "photos")
    wall = scene_texture(1024, 3, folder, (14.0, 3.0), upright=True)
    assert wall.shape[:2] == (round(3.0 * PX_PER_M), round(14.0 * PX_PER_M))
    assert np.array_equal(wall[::-1], scene_texture(1024, 3, folder, (14.0, 3.0)))
    ground = scene_texture(2048, 3, folder, (40.0, 40.0))
    assert ground.shape[:2] == (4096, 4096)  # capped: 40 m at PX_PER_M would be 5120 px
    assert PATCH_M[0] < PATCH_M[1]
    # without photographs: the dead-leaves texture every earlier render had
    assert scene_texture(256, 3) is noise_texture(256, 3)


def test_a_rendered_scene_shows_the_photographs(tmp_path):
    folder = _photos(tmp_path / "photos")
    K = np.array([[300.0, 0, 160], [0, 300, 120], [0, 0, 1]])
    cam = look_at(np.array([0, -5, 1.5]), np.array([0, 0, 0.0]))  # looking down at the ground
    planes = lambda tex: [Plane(np.array([-10.0, -10, 0]), np.array([20.0, 0, 0]), np.array([0, 20.0, 0]), tex)]
    photo = render(planes(scene_texture(2048, 0, folder, (20.0, 20.0))), cam, K, (320, 240))
    noise = render(planes(scene_texture(2048, 0)), cam, K, (320, 240))
    ground = (photo != 200).any(-1)  # 200: the sky
    assert ground.mean() > 0.6
    assert photo[ground][:, 0].mean() < 10 < noise[ground][:, 0].mean()


def test_folders_without_photographs_are_named(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="empty: no photographs"):
        photographs(str(tmp_path / "empty"))
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "x.jpg").write_bytes(b"not a jpeg")
    with pytest.raises(ValueError, match=r"x\.jpg: not a readable image"):
        photographs(str(tmp_path / "bad"))


def _cli_error(*args) -> str:
    r = subprocess.run([sys.executable, "-m", "egomocap.cli", *args], capture_output=True, text=True, timeout=120)
    lines = [ln for ln in r.stderr.strip().splitlines() if ln.startswith("egomocap:")]
    assert r.returncode != 0 and len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    return lines[0]


def test_cli_refuses_photos_it_cannot_use(tmp_path):
    (tmp_path / "empty").mkdir()
    assert "empty: no photographs" in _cli_error("synth", "-o", str(tmp_path / "run"), "--render", "--scene-photos",
                                                 str(tmp_path / "empty"))
    assert not (tmp_path / "run").exists()  # refused before anything was written
    photos = _photos(tmp_path / "p")
    assert "only with --render" in _cli_error("synth", "-o", str(tmp_path / "run"), "--scene-photos", photos)
    assert "only at the pipeline level" in _cli_error("bench", "-o", str(tmp_path / "b"), "--level", "keypoints",
                                                      "--scene-photos", photos)
