import cv2
import numpy as np
import pytest

from egomocap.errors import InputError
from egomocap.io.video import iter_frames, probe, resize_to_max, select_indices


def test_select_indices_known_values():
    assert select_indices(10, 30.0, 10.0).tolist() == [0, 3, 6, 9]
    # 24 -> 10 fps: sample times 0, .1, .2 ... s fall on frames ceil(k * 2.4)
    assert select_indices(12, 24.0, 10.0).tolist() == [0, 3, 5, 8, 10]
    assert select_indices(5, 30.0, None).tolist() == [0, 1, 2, 3, 4]
    assert select_indices(5, 30.0, 60.0).tolist() == [0, 1, 2, 3, 4]


def test_video_subsampling_keeps_original_indices(video30):
    got = list(iter_frames(video30, target_fps=10.0))
    assert [g[0] for g in got] == [0, 3, 6, 9, 12, 15, 18, 21, 24, 27]
    assert [g[0] for g in got] == select_indices(30, 30.0, 10.0).tolist()
    for idx, t, img, _ in got:
        assert t == pytest.approx(idx / 30.0)
        # the frame content encodes its index: decoding returned the right frame
        assert abs(float(img.mean()) - (idx * 8) % 256) < 4


def test_video_max_frames_and_max_size(video30):
    got = list(iter_frames(video30, target_fps=None, max_size=80, max_frames=4))
    assert [g[0] for g in got] == [0, 1, 2, 3]
    assert got[0][2].shape[:2] == (60, 80)
    assert got[0][3] == pytest.approx(0.5)


def test_resize_to_max_keeps_small_images():
    img = np.zeros((50, 40, 3), np.uint8)
    out, s = resize_to_max(img, 100)
    assert out is img and s == 1.0


def test_image_folder(tmp_path):
    for i in range(6):
        cv2.imwrite(str(tmp_path / f"img_{i:03d}.png"), np.full((20, 30, 3), i * 40, np.uint8))
    got = list(iter_frames(tmp_path, target_fps=5.0, source_fps=10.0))
    assert [g[0] for g in got] == [0, 2, 4]
    assert probe(tmp_path).size == (30, 20)


def _write(p, data):
    p.write_bytes(data)
    return p


def _mkdir(p):
    p.mkdir()
    return p


@pytest.mark.parametrize("make,msg", [
    (lambda p: p / "missing.mp4", "file not found"),
    (lambda p: _write(p / "empty.mp4", b""), "empty file"),
    (lambda p: _write(p / "bad.mp4", b"not a video at all" * 50), "no frame could be decoded"),
    (lambda p: _mkdir(p / "noimg"), "no images"),
])
def test_bad_inputs_name_the_file(tmp_path, make, msg):
    path = make(tmp_path)
    with pytest.raises(InputError, match=msg) as e:
        probe(path)
    assert str(path) in str(e.value)
