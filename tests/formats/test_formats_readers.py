"""The JSON and image readers: every problem one line naming the file; bit depth kept; the pixel limit."""

import struct
import zlib

import cv2
import numpy as np
import pytest

from formats.errors import ImageFileError, JsonFileError
from formats.images import MAX_PIXELS, MAX_PIXELS_ENV, Header, check_pixels, max_pixels, read_header, read_image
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


# --------------------------------------------------------------------------- headers and the pixel limit


def _png_claiming(width, height):
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    ihdr = struct.pack(">IIBBBBB", width, height, 16, 6, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0" * 9)) + chunk(b"IEND", b"")


def test_headers_are_read_without_decoding(tmp_path):
    cv2.imwrite(str(tmp_path / "a.tif"), np.zeros((5, 7), np.float32))
    cv2.imwrite(str(tmp_path / "b.jpg"), np.zeros((5, 7, 3), np.uint8))
    (tmp_path / "c.png").write_bytes(_png_claiming(100000, 90000))
    from PIL import Image

    Image.new("L", (3, 2)).save(tmp_path / "d.tga")
    assert read_header(tmp_path / "a.tif") == Header(7, 5, 1, 32, "TIFF")
    assert read_header(tmp_path / "b.jpg") == Header(7, 5, 3, 8, "JPEG")
    assert read_header(tmp_path / "c.png") == Header(100000, 90000, 4, 16, "PNG")
    assert read_header(tmp_path / "d.tga") == Header(3, 2, 1, 8, "TGA")
    (tmp_path / "e.bin").write_bytes(b"neither image nor anything")
    assert read_header(tmp_path / "e.bin") is None


def test_a_header_over_the_limit_is_refused_before_decoding(tmp_path):
    path = tmp_path / "led-001.png"
    path.write_bytes(_png_claiming(100000, 100000))
    with pytest.raises(OwnError) as info:
        read_image(path, error=OwnError)
    assert str(info.value) == (f"{path}: image claims 100000x100000 pixels (10000 megapixels), over the limit "
                               f"of 268 megapixels ({MAX_PIXELS_ENV} raises it)")


def test_the_limit_comes_from_the_environment(monkeypatch):
    monkeypatch.delenv(MAX_PIXELS_ENV, raising=False)
    assert max_pixels() == MAX_PIXELS == 1 << 28
    monkeypatch.setenv(MAX_PIXELS_ENV, "1_000")
    assert max_pixels() == 1000
    check_pixels(40, 25, "a.png")
    with pytest.raises(ImageFileError, match=r"a.png: image claims 40x26 pixels \(0.00104 megapixels\)"):
        check_pixels(40, 26, "a.png")
    monkeypatch.setenv(MAX_PIXELS_ENV, "-5")
    with pytest.raises(OwnError, match=rf"a.png: cannot check the image size: {MAX_PIXELS_ENV}='-5': must be a positive integer"):
        check_pixels(1, 1, "a.png", error=OwnError)
    monkeypatch.delenv(MAX_PIXELS_ENV)
    with pytest.raises(ImageFileError, match="an empty image"):
        check_pixels(0, 5, "a.png")


@pytest.mark.parametrize(
    "damage, message",
    [
        (lambda data: data[: len(data) // 2], "truncated PNG"),
        (lambda data: data[:45] + bytes([data[45] ^ 1]) + data[46:], "fails its CRC check"),
        (lambda data: data[:-12], "truncated PNG"),
    ],
    ids=["half", "bit-flip", "no-iend"],
)
def test_damaged_pngs_are_refused_before_libpng_sees_them(tmp_path, damage, message):
    rng = np.random.default_rng(1)
    data = cv2.imencode(".png", rng.integers(0, 256, (16, 16, 3), dtype=np.uint8))[1].tobytes()
    path = tmp_path / "led-002.png"
    path.write_bytes(damage(data))
    with pytest.raises(ImageFileError, match=message):
        read_image(path)


def test_a_jpeg_without_image_data_is_truncated(tmp_path):
    data = cv2.imencode(".jpg", np.zeros((8, 8, 3), np.uint8))[1].tobytes()
    path = tmp_path / "led-003.jpg"
    path.write_bytes(data[: data.index(b"\xff\xda")])
    with pytest.raises(ImageFileError, match="truncated JPEG"):
        read_image(path)


@pytest.mark.parametrize(
    "content, message",
    [
        (b'{"a": "caf\xe9"}', r"not UTF-8 text: byte 0xe9 at offset 10"),
        (b'{"a": Infinity}', r"not valid JSON \(a is Infinity"),
        (b'{"a": [1e400]}', r"not valid JSON \(a\[0\] is the number 1e400, beyond the range of a double\)"),
        (b'{"a": {"b": 1, "b": 1}}', r"not valid JSON \(a\.b appears twice"),
    ],
)
def test_json_that_python_accepts_but_is_not_json(tmp_path, content, message):
    path = tmp_path / "session.json"
    path.write_bytes(content)
    with pytest.raises(JsonFileError, match=message):
        read_json(path)


def test_a_byte_order_mark_is_skipped(tmp_path):
    path = tmp_path / "session.json"
    path.write_bytes(b'\xef\xbb\xbf{"a": 1}')
    assert read_json(path) == {"a": 1}
