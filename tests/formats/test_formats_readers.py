"""The JSON and image readers: every problem one line naming the file; bit depth kept."""

import cv2
import numpy as np
import pytest

from formats.errors import ImageFileError, JsonFileError
from formats.images import read_image
from formats.jsonfile import read_json


class OwnError(Exception):
    """A library's own error type, passed as ``error=``."""


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b'{"a": 1,', "not valid JSON"),
        (b"[1, 2]", "must hold a JSON object, not a list"),
        (b"\xff\xfe{}", "cannot read it"),
    ],
)
def test_read_json_names_the_file_and_the_problem(tmp_path, content, message):
    path = tmp_path / "session.json"
    path.write_bytes(content)
    with pytest.raises(JsonFileError, match=message) as info:
        read_json(path)
    assert str(info.value).startswith(str(path))
    with pytest.raises(OwnError, match=message):
        read_json(path, error=OwnError)


def test_read_json_missing_file_says_what_it_means(tmp_path):
    with pytest.raises(OwnError, match=r"no such file \(not a capture session folder\)"):
        read_json(tmp_path / "session.json", error=OwnError, missing="not a capture session folder")


def test_sixteen_bit_colour_png_keeps_its_depth_and_channel_order(tmp_path):
    rgb = np.zeros((2, 3, 3), np.uint16)
    rgb[..., 0], rgb[..., 1], rgb[..., 2] = 65535, 1000, 7
    path = tmp_path / "led-001.png"
    cv2.imwrite(str(path), rgb[..., ::-1])
    image = read_image(path)
    assert image.dtype == np.uint16 and image.shape == (2, 3, 3)
    assert image[0, 0].tolist() == [65535, 1000, 7]
    assert read_image(path, channels="bgr")[0, 0].tolist() == [7, 1000, 65535]


def test_grey_images_stay_grey_only_when_asked(tmp_path):
    path = tmp_path / "mask.png"
    cv2.imwrite(str(path), np.full((4, 5), 200, np.uint8))
    assert read_image(path, channels="stored").shape == (4, 5)
    assert read_image(path).shape == (4, 5, 3)


def test_tga_is_read_through_the_fallback(tmp_path):
    from PIL import Image

    path = tmp_path / "chrome.0.tga"
    Image.new("RGB", (3, 2), (10, 20, 30)).save(path)
    assert read_image(path)[1, 2].tolist() == [10, 20, 30]


def _noise_jpeg() -> bytes:
    noise = np.random.default_rng(7).integers(0, 256, (256, 256, 3), dtype=np.uint8)
    return cv2.imencode(".jpg", noise)[1].tobytes()


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda p: None, "image not found"),
        (lambda p: p.write_bytes(b""), "empty or truncated file"),
        (lambda p: p.write_bytes(b"this is not an image at all"), "corrupt or unreadable image"),
        (lambda p: p.write_bytes(_noise_jpeg()[:-2000]), "truncated JPEG"),
    ],
)
def test_bad_images_raise_one_line_naming_the_file(tmp_path, make, message):
    path = tmp_path / "led-007.jpg"
    make(path)
    with pytest.raises(ImageFileError, match=message) as info:
        read_image(path)
    assert str(info.value).startswith(str(path)) and "\n" not in str(info.value)
    with pytest.raises(OwnError, match=message):
        read_image(path, error=OwnError)
