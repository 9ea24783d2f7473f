"""Reading input images (8/16 bit, float, grey, alpha) and matching them to .lp names."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from PIL import Image

from formats.colour import srgb_encode
from encode.errors import InputError
from encode.images import check_images as check_stack
from encode.images import list_images, match_images, read_image, read_image_uint8
from encode.images import ImageHeader, check_images, probe_image
from formats.images import MAX_PIXELS_ENV


def save(path, rgb):
    array = np.asarray(rgb)
    if array.ndim == 3 and array.shape[2] in (3, 4):
        code = cv2.COLOR_RGB2BGR if array.shape[2] == 3 else cv2.COLOR_RGBA2BGRA
        array = cv2.cvtColor(array, code)
    assert cv2.imwrite(str(path), array)
    return path


@pytest.fixture()
def rgb8():
    rng = np.random.default_rng(0)
    return rng.integers(0, 256, size=(6, 7, 3), dtype=np.uint8)


def test_eight_bit_png_reads_as_stored(tmp_path, rgb8):
    path = save(tmp_path / "a.png", rgb8)
    image = read_image(path)
    assert image.dtype == np.float32 and image.shape == (6, 7, 3)
    np.testing.assert_array_equal(image, rgb8)
    np.testing.assert_array_equal(read_image_uint8(path), rgb8)
    assert probe_image(path) == ImageHeader(7, 6, 8)


def test_jpeg_and_tiff(tmp_path, rgb8):
    smooth = np.full((16, 16, 3), (200, 120, 40), np.uint8)
    jpeg = save(tmp_path / "a.jpg", smooth)
    assert np.abs(read_image(jpeg) - smooth).max() <= 2
    tiff = save(tmp_path / "a.tif", rgb8)
    np.testing.assert_array_equal(read_image(tiff), rgb8)
    assert probe_image(jpeg) == ImageHeader(16, 16, 8)
    assert probe_image(tiff) == ImageHeader(7, 6, 8)


@pytest.mark.parametrize("suffix", [".png", ".tif"])
def test_sixteen_bit_is_linear_and_converted_to_srgb(tmp_path, suffix):
    linear = np.linspace(0, 65535, 6 * 7 * 3).round().astype(np.uint16).reshape(6, 7, 3)
    path = save(tmp_path / f"a{suffix}", linear)
    expected = srgb_encode(linear / 65535.0) * 255
    np.testing.assert_allclose(read_image(path), expected, atol=1e-3)
    np.testing.assert_array_equal(read_image_uint8(path), np.round(expected).astype(np.uint8))
    np.testing.assert_allclose(read_image(path, space="srgb"), linear / 257.0, atol=1e-3)
    assert probe_image(path) == ImageHeader(7, 6, 16)


def test_linear_profile_keeps_linear_values(tmp_path):
    path = save(tmp_path / "a.png", np.full((2, 2, 3), 32768, np.uint16))
    assert read_image_uint8(path, profile="RGB")[0, 0].tolist() == [128, 128, 128]
    srgb = save(tmp_path / "b.png", np.full((2, 2, 3), 188, np.uint8))
    assert read_image_uint8(srgb, profile="RGB")[0, 0, 0] == round(255 * ((188 / 255 + 0.055) / 1.055) ** 2.4)


def test_float_tiff_is_linear(tmp_path):
    values = np.array([[[0.0, 0.18, 1.0]]], np.float32)
    path = tmp_path / "f.tif"
    assert cv2.imwrite(str(path), values[..., ::-1])
    np.testing.assert_allclose(read_image(path)[0, 0], srgb_encode(values[0, 0].astype(np.float64)) * 255, atol=1e-3)
    assert probe_image(path).bits == 32


def test_grey_and_alpha_images_become_rgb(tmp_path):
    grey = save(tmp_path / "g.png", np.array([[10, 20]], np.uint8))
    assert read_image(grey).tolist() == [[[10, 10, 10], [20, 20, 20]]]
    rgba = save(tmp_path / "a.png", np.array([[[1, 2, 3, 0]]], np.uint8))
    assert read_image(rgba).tolist() == [[[1, 2, 3]]]


def test_broken_files_name_the_file(tmp_path, rgb8):
    with pytest.raises(InputError, match="missing.png: image not found"):
        read_image(tmp_path / "missing.png")
    (tmp_path / "empty.jpg").write_bytes(b"")
    with pytest.raises(InputError, match="empty.jpg: empty"):
        probe_image(tmp_path / "empty.jpg")
    (tmp_path / "text.jpg").write_text("hello, this is not a picture")
    with pytest.raises(InputError, match="text.jpg: not a JPEG, PNG or TIFF"):
        probe_image(tmp_path / "text.jpg")
    good = save(tmp_path / "full.jpg", np.tile(rgb8, (10, 10, 1))).read_bytes()
    (tmp_path / "cut.jpg").write_bytes(good[: len(good) // 2])
    with pytest.raises(InputError, match="cut.jpg: truncated JPEG"):
        read_image(tmp_path / "cut.jpg")
    png = save(tmp_path / "full.png", rgb8).read_bytes()
    (tmp_path / "bad.png").write_bytes(png[:40] + b"\0" * 30)
    with pytest.raises(InputError, match="bad.png: (truncated or )?corrupt"):
        read_image(tmp_path / "bad.png")


def test_check_images_finds_the_odd_one(tmp_path, rgb8):
    a = save(tmp_path / "a.png", rgb8)
    b = save(tmp_path / "b.png", rgb8[:5])
    c = save(tmp_path / "c.png", rgb8.astype(np.uint16) * 257)
    assert check_images([a, a]) == ImageHeader(7, 6, 8)
    with pytest.raises(InputError, match=r"b.png: image is 7x5 but a.png is 7x6"):
        check_images([a, b])
    with pytest.raises(InputError, match="c.png: 16-bit image but a.png is 8-bit"):
        check_images([a, c])


def test_the_stack_check_takes_one_kind_and_the_pixel_limit(tmp_path, rgb8, monkeypatch):
    """encode.images.check_images: the encoder's check, from headers alone."""
    a = save(tmp_path / "a.png", rgb8)
    rgba = save(tmp_path / "rgba.png", np.dstack([rgb8, np.full(rgb8.shape[:2], 255, np.uint8)]))
    grey = save(tmp_path / "g.png", rgb8[..., 0])
    assert check_stack([a, rgba]) == ImageHeader(7, 6, 8)  # alpha is dropped: RGBA is colour
    assert check_stack([grey, grey]) == ImageHeader(7, 6, 8)  # an all-grey stack is fine
    with pytest.raises(InputError, match=r"g.png: grey image but a.png is colour; all images must be colour, or all grey"):
        check_stack([a, grey])
    with pytest.raises(InputError, match=r"a.png: colour image but g.png is grey"):
        check_stack([grey, a])
    small = save(tmp_path / "small.png", rgb8[:5, :, 0])
    with pytest.raises(InputError, match=r"small.png: image is 7x5 but a.png is 7x6"):
        check_stack([a, small])  # a size mismatch is named as such, not as a kind
    monkeypatch.setenv(MAX_PIXELS_ENV, "41")
    with pytest.raises(InputError, match=rf"a.png: image claims 7x6 pixels .* over the limit .*{MAX_PIXELS_ENV}"):
        check_stack([a])
    (tmp_path / "note.png").write_text("not an image, whatever its name")
    monkeypatch.delenv(MAX_PIXELS_ENV)
    with pytest.raises(InputError, match="note.png: not a JPEG, PNG or TIFF image"):
        check_stack([a, tmp_path / "note.png"])


def test_jpeg_header_through_pillow(tmp_path):
    path = tmp_path / "p.jpg"
    Image.new("RGB", (9, 4), (10, 20, 30)).save(path, progressive=True)
    assert probe_image(path) == ImageHeader(9, 4, 8)


def touch(folder, *names):
    folder.mkdir(exist_ok=True)
    for name in names:
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_bytes(b"")


def test_list_images_sorts_ignoring_case(tmp_path):
    touch(tmp_path, "b.JPG", "A.tif", "c.jpeg", "d.PNG", "x.txt", "dirs.lp", ".hidden.jpg")
    assert [p.name for p in list_images(tmp_path)] == ["A.tif", "b.JPG", "c.jpeg", "d.PNG"]


def test_match_by_name_follows_the_lp_order(tmp_path):
    touch(tmp_path, "a.jpg", "b.jpg", "c.jpg")
    vectors = [[0, 0, 3], [1, 0, 1], [0, 1, 1]]
    matched = match_images(tmp_path, ["c.jpg", "A.JPG", "b.jpg"], vectors)
    assert [p.name for p in matched.paths] == ["c.jpg", "a.jpg", "b.jpg"]
    np.testing.assert_allclose(np.linalg.norm(matched.lights, axis=1), 1.0)
    assert matched.note is None


def test_match_subfolder_and_foreign_paths(tmp_path):
    touch(tmp_path, "jpg/one.jpg", "jpg/two.jpg")
    matched = match_images(tmp_path, ["jpg/two.jpg", "jpg/one.jpg"], [[0, 0, 1], [0, 1, 1]])
    assert [p.relative_to(tmp_path).as_posix() for p in matched.paths] == ["jpg/two.jpg", "jpg/one.jpg"]
    touch(tmp_path / "flat", "one.jpg", "two.jpg")
    matched = match_images(tmp_path / "flat", ["C:\\shots\\one.jpg", "/mnt/x/two.jpg"], [[0, 0, 1], [0, 1, 1]])
    assert [p.name for p in matched.paths] == ["one.jpg", "two.jpg"]


def test_sorted_fallback_says_so(tmp_path):
    touch(tmp_path, "IMG_0002.JPG", "IMG_0001.JPG")
    matched = match_images(tmp_path, ["light1", "light2"], [[0, 0, 1], [0, 1, 1]], source="dome.lp")
    assert [p.name for p in matched.paths] == ["IMG_0001.JPG", "IMG_0002.JPG"]
    assert "sorted name order" in matched.note and "dome.lp" in matched.note


@pytest.mark.parametrize(
    ("files", "names", "vectors", "message"),
    [
        (["a.jpg", "b.jpg"], ["a.jpg", "b.jpg"], [[0, 0, 1], [0, 0, 0]], r"light 2 \(b.jpg\) is a zero"),
        (["a.jpg"], ["a.jpg", "b.jpg"], [[0, 0, 1], [0, 1, 1]], "b.jpg: image listed in dirs.lp not found"),
        (["x.jpg"], ["p.jpg", "q.jpg"], [[0, 0, 1], [0, 1, 1]], "lists 2 lights but .* holds 1 images"),
        ([], ["p.jpg"], [[0, 0, 1]], "no images"),
        (["a.jpg"], ["a.jpg", "A.JPG"], [[0, 0, 1], [0, 1, 1]], "name the same image"),
    ],
    ids=["zero-vector", "missing", "count", "empty", "duplicate"],
)
def test_match_errors(tmp_path, files, names, vectors, message):
    touch(tmp_path / "in", *files)
    with pytest.raises(InputError, match=message):
        match_images(tmp_path / "in", names, vectors, source="dirs.lp")


def test_images_the_light_file_does_not_name_are_left_out_with_a_note(tmp_path):
    touch(tmp_path / "in", "a.jpg", "b.jpg", "z.jpg")
    matched = match_images(tmp_path / "in", ["b.jpg", "a.jpg"], [[0, 0, 1], [0, 1, 1]], source="dirs.lp")
    assert [p.name for p in matched.paths] == ["b.jpg", "a.jpg"]
    assert "not in dirs.lp and are left out: z.jpg" in matched.note


def test_bgr_order_for_the_stack(tmp_path, rgb8):
    path = save(tmp_path / "a.png", rgb8)
    np.testing.assert_array_equal(read_image_uint8(path, bgr=True), rgb8[..., ::-1])
    rgba = save(tmp_path / "b.png", np.dstack([rgb8, np.full(rgb8.shape[:2], 7, np.uint8)]))
    np.testing.assert_array_equal(read_image_uint8(rgba, bgr=True), rgb8[..., ::-1])
    grey = save(tmp_path / "g.png", rgb8[..., 0])
    np.testing.assert_array_equal(read_image_uint8(grey, bgr=True), np.repeat(rgb8[..., :1], 3, axis=2))
