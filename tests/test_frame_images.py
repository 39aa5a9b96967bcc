import cv2
import numpy as np
import pytest

from egomocap.errors import InputError
from egomocap.scene.frame_images import LazyImages, mapped, read_frames


def test_images_are_made_when_used_and_only_the_last_few_are_kept():
    made = []

    def make(i):
        made.append(i)
        return np.full((2, 2), i, np.uint8)

    imgs = LazyImages(make, 10, keep=3)
    assert len(imgs) == 10 and made == []  # nothing read up front
    assert imgs[4][0, 0] == 4 and imgs[-1][0, 0] == 9
    imgs[4]
    assert made == [4, 9]  # kept: not made again
    for i in (0, 1, 2):
        imgs[i]
    imgs[4]  # pushed out by three newer ones: made again
    assert made == [4, 9, 0, 1, 2, 4]
    assert [im[0, 0] for im in imgs[2:5]] == [2, 3, 4]
    assert [im[0, 0] for im in imgs] == list(range(10))  # iteration stops at the end
    with pytest.raises(IndexError):
        imgs[10]
    assert [im[0, 0] for im in mapped(imgs, lambda im: im + 1)][:3] == [1, 2, 3]


def test_a_frame_that_cannot_be_read_is_named(tmp_path):
    cv2.imwrite(str(tmp_path / "a.jpg"), np.zeros((4, 4, 3), np.uint8))
    frames = read_frames([tmp_path / "a.jpg", tmp_path / "missing.jpg"])
    assert frames[0].shape == (4, 4, 3)
    with pytest.raises(InputError, match="missing.jpg"):
        frames[1]
