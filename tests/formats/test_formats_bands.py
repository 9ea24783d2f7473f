"""Band-by-band decoding (libvips) gives the pixels of the whole-image reader, bit for bit."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from PIL import Image

from formats.bands import decodes_whole, read_bands
from formats.errors import ImageFileError
from formats.images import read_image


def _texture(h: int, w: int, seed: int = 0) -> np.ndarray:
    noise = np.random.default_rng(seed).random((h, w, 3)) * 255
    return cv2.GaussianBlur(noise.astype(np.uint8), (0, 0), 2)


def _write(path, kind: str) -> None:
    rgb = _texture(203, 150)
    if kind == "jpeg-420":
        Image.fromarray(rgb).save(path, quality=88)
    elif kind == "jpeg-444":
        Image.fromarray(rgb).save(path, quality=88, subsampling=0)
    elif kind == "png-8":
        cv2.imwrite(str(path), rgb[..., ::-1])
    elif kind in ("png-16", "tiff-16"):
        cv2.imwrite(str(path), (rgb.astype(np.uint16) * 257 + 3)[..., ::-1])
    elif kind == "png-grey":
        cv2.imwrite(str(path), rgb[..., 1])
    elif kind == "png-rgba":
        cv2.imwrite(str(path), np.dstack([rgb[..., ::-1], np.full(rgb.shape[:2], 200, np.uint8)]))
    elif kind == "tiff-float":
        cv2.imwrite(str(path), (rgb[..., ::-1] / 255.0).astype(np.float32))


KINDS = {"jpeg-420": ".jpg", "jpeg-444": ".jpg", "png-8": ".png", "png-16": ".png", "tiff-16": ".tif",
         "png-grey": ".png", "png-rgba": ".png", "tiff-float": ".tif"}


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("channels", ["rgb", "bgr"])
def test_bands_are_the_whole_images_pixels(tmp_path, kind, channels):
    path = tmp_path / f"a{KINDS[kind]}"
    _write(path, kind)
    bands = [(0, 1), (1, 64), (64, 65), (65, 203)]  # uneven, one row, the last one short
    got = np.concatenate(list(read_bands(path, bands, channels=channels)))
    whole = read_image(path, channels=channels)
    assert got.dtype == whole.dtype and got.shape == whole.shape == (203, 150, 3)
    np.testing.assert_array_equal(got, whole)


def test_an_open_file_reads_as_its_path(tmp_path):
    path = tmp_path / "a.jpg"
    _write(path, "jpeg-420")
    with open(path, "rb") as handle:
        handle.read(100)  # wherever the caller left it
        got = np.concatenate(list(read_bands(handle, [(0, 100), (100, 203)])))
    np.testing.assert_array_equal(got, read_image(path))


def test_bad_files_are_one_line_naming_them(tmp_path):
    path = tmp_path / "cut.jpg"
    data = cv2.imencode(".jpg", _texture(203, 150))[1].tobytes()
    path.write_bytes(data[: len(data) - 300])
    with pytest.raises(ImageFileError, match=r"cut\.jpg: truncated JPEG"):
        list(read_bands(path, [(0, 203)]))
    with pytest.raises(ImageFileError, match=r"none\.png: image not found"):
        list(read_bands(tmp_path / "none.png", [(0, 1)]))
    good = tmp_path / "good.png"
    _write(good, "png-8")
    with pytest.raises(ImageFileError, match=r"good\.png: decodes to 150x203, expected 150x200"):
        list(read_bands(good, [(0, 200)], size=(150, 200)))
    with pytest.raises(ValueError, match="bands must tile"):
        list(read_bands(good, [(0, 100), (101, 203)]))


def test_only_large_images_are_decoded_in_bands():
    assert decodes_whole(2048, 2048, 8) and not decodes_whole(4000, 3000, 8)  # 12.6 MB, 36 MB
    assert not decodes_whole(2048, 2048, 16)  # 25 MB at 16 bits


def test_a_reader_that_stops_early_ends_the_decoder(tmp_path):
    import threading

    path = tmp_path / "a.png"
    _write(path, "png-8")
    bands = read_bands(path, [(0, 1), (1, 203)])
    first = next(bands)
    bands.close()  # the caller gave up after one band: the decoding thread must end with it
    assert first.shape == (1, 150, 3)
    assert not [t for t in threading.enumerate() if t.name == "rtiflow-band-decoder"]
