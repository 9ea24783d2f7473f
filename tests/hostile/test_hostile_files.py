"""Hostile files: numbers that are not numbers, JSON that is not JSON, images that lie.

Each refusal is checked the same way (:func:`hostile_checks.assert_refused`): exit code 2, one
error line naming the file and the field (or the option), and nothing written or left behind
anywhere in the test's folder (inputs and outputs alike: :func:`hostile_checks.tree` before and
after). Tolerant inputs (a byte-order mark, an alpha channel, an all-grey stack, a huge but
finite light) assert the right result instead.

The crafted image files are real: a PNG whose IHDR (with a correct CRC) claims 100000x100000,
a JPEG whose SOF claims 60000x60000, a TIFF whose directory claims 100000x100000. Each is
refused from its header, in milliseconds and without allocating its claimed size.
"""

from __future__ import annotations

import json
import shutil
import struct
import tracemalloc
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest

from encode.bundle import read_bundle, write_bundle
from encode.render import render, to_uint8
from formats.images import MAX_PIXELS_ENV
from hostile_checks import assert_refused, assert_unchanged, leftovers, shaded_image, tree
import encode_bundle_builders as builders  # tests/encode, on sys.path via the root conftest.py

# --------------------------------------------------------------------------- crafted files


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)


def png_claiming(width: int, height: int) -> bytes:
    """A well-formed PNG (every CRC right) whose IHDR claims ``width`` x ``height`` RGB pixels."""
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    idat = zlib.compress(b"\0" + b"\0" * 12)  # one short row: the decoder would need far more
    return b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", ihdr) + _chunk(b"IDAT", idat) + _chunk(b"IEND", b"")


def jpeg_claiming(width: int, height: int) -> bytes:
    """A real 8x8 JPEG whose start-of-frame segment is patched to claim ``width`` x ``height``."""
    data = cv2.imencode(".jpg", np.full((8, 8, 3), 128, np.uint8))[1].tobytes()
    i = 2
    while data[i + 1] not in (0xC0, 0xC1, 0xC2):
        i += 2 + int.from_bytes(data[i + 2 : i + 4], "big")
    return data[: i + 5] + struct.pack(">HH", height, width) + data[i + 9 :]


def tiff_claiming(width: int, height: int) -> bytes:
    """A little-endian TIFF with one directory claiming ``width`` x ``height`` grey pixels."""
    tags = [(256, 4, width), (257, 4, height), (258, 3, 8), (259, 3, 1), (262, 3, 1), (273, 4, 8),
            (277, 3, 1), (278, 4, height), (279, 4, 1)]
    ifd = struct.pack("<H", len(tags)) + b"".join(struct.pack("<HHII", t, k, 1, v) for t, k, v in tags)
    return b"II*\0" + struct.pack("<I", 8) + ifd + b"\0\0\0\0\0"


def png_bytes(image: np.ndarray) -> bytes:
    array = image[..., ::-1] if image.ndim == 3 and image.shape[2] == 3 else image
    if image.ndim == 3 and image.shape[2] == 4:
        array = cv2.cvtColor(image, cv2.COLOR_RGBA2BGRA)
    return cv2.imencode(".png", np.ascontiguousarray(array))[1].tobytes()


def rename_in_lp(folder: Path, old: str, new: str) -> None:
    lp = folder / "lights.lp"
    lp.write_text(lp.read_text().replace(old, new))
    (folder / old).unlink()


# --------------------------------------------------------------------------- helpers


def edit_info(folder: Path, change) -> None:
    """Apply ``change`` to the parsed info.json of ``folder`` and write it back as JSON."""
    path = folder / "info.json"
    data = json.loads(path.read_text())
    change(data)
    path.write_text(json.dumps(data))


def replace_info_text(folder: Path, old: str, new: str) -> None:
    """Edit info.json as text (for what ``json.dumps`` cannot write: NaN literals, duplicates)."""
    path = folder / "info.json"
    text = path.read_text()
    assert old in text, old
    path.write_text(text.replace(old, new, 1))


def set_key(key, value):
    return lambda d: d.__setitem__(key, value)


def set_material(key, index, value):
    return lambda d: d["materials"][0][key].__setitem__(index, value)


def set_light(index, value):
    return lambda d: d["lights"].__setitem__(index, value)


@pytest.fixture(scope="session")
def _pca(tmp_path_factory):
    """An RBF and a BILINEAR bundle (the PCA fields: sigma, range, basis, resolution), built once."""
    root = tmp_path_factory.mktemp("hostile-pca")
    write_bundle(root / "rbf", builders.build("rbf", "mrgb", 9).bundle)
    write_bundle(root / "bilinear", builders.build("bilinear", "mrgb", 12).bundle)
    return root


@pytest.fixture
def pca(_pca, tmp_path):
    return lambda kind: Path(shutil.copytree(_pca / kind, tmp_path / kind))


def assert_nothing_written(before: dict, root: Path) -> None:
    """No input changed, no output made, no temporary left: ``root`` holds the inputs and every output path."""
    assert_unchanged(before, root)
    assert leftovers(root) == []


def relight(cli, folder: Path, out: Path, *light):
    return cli("relight", folder, "--light", *(light or (0.3, 0.2, 0.9)), "-o", out)


# --------------------------------------------------------------------------- 1. numbers in info.json

INFO_NUMBERS = {
    "width-1e7": (set_key("width", 1e7), "width"),
    "width-negative": (set_key("width", -3), "width"),
    "width-fraction": (set_key("width", 31.5), "width"),
    "width-bool": (set_key("width", True), "width"),
    "width-text": (set_key("width", "32"), "width"),
    "height-1e308": (set_key("height", 1e308), "height"),
    "over-pixel-limit": (lambda d: d.update(width=40000, height=40000), "width x height is 40000x40000"),
    "nplanes-1e9": (set_key("nplanes", 10**9), "nplanes"),
    "quality-1000": (set_key("quality", 1000), "quality"),
    "quality-text": (set_key("quality", "95"), "quality"),
    "pixelsize-text": (set_key("pixelSizeInMM", "0.05"), "pixelSizeInMM"),
    "pixelsize-negative": (set_key("pixelSizeInMM", -0.05), "pixelSizeInMM"),
    "scale-1e308": (set_material("scale", 3, 1e308), "materials[0].scale[3]"),
    "scale-zero": (set_material("scale", 0, 0), "materials[0].scale[0]"),
    "scale-text": (set_material("scale", 1, "x"), "materials[0].scale[1]"),
    "bias-1e300": (set_material("bias", 2, 1e300), "bias[2]"),
    "bias-bool": (set_material("bias", 4, False), "materials[0].bias[4]"),
    "light-zero": (lambda d: d.update(lights=[0.0] * 3 + d["lights"][3:]), "lights[0..2]"),
    "light-1e300": (set_light(4, 1e300), "lights[4]"),
    "light-bool": (set_light(2, True), "lights[2]"),
    "colorprofile-number": (set_key("colorprofile", 5), "colorprofile"),
    "colorprofile-unknown": (set_key("colorprofile", "AdobeRGB"), "colorprofile"),
    "type-list": (set_key("type", ["ptm"]), "type"),
    "holdout-text": (set_key("rtiflow", {"holdout": {"every": 3, "indices": ["x"]}}), "rtiflow.holdout.indices[0]"),
    "fit-lights-negative": (set_key("rtiflow", {"fit_lights": -2}), "rtiflow.fit_lights"),
}


@pytest.mark.parametrize("command", ["relight", "evaluate"])
@pytest.mark.parametrize("change, field", INFO_NUMBERS.values(), ids=INFO_NUMBERS.keys())
def test_a_bad_number_in_info_json_is_refused(cli, bundle, images, tmp_path, change, field, command):
    edit_info(bundle, change)
    before = tree(tmp_path)
    if command == "relight":
        result = relight(cli, bundle, tmp_path / "out" / "r.png")
    else:
        result = cli("evaluate", bundle, images, "-o", tmp_path / "report")
    assert_refused(result, bundle / "info.json", field, command=command)
    assert_nothing_written(before, tmp_path)


PCA_NUMBERS = {
    "sigma-zero": ("rbf", set_key("sigma", 0), "sigma"),
    "sigma-text": ("rbf", set_key("sigma", "wide"), "sigma"),
    "range-tiny": ("rbf", set_material("range", 2, 1e-300), "materials[0].range[2]"),
    "basis-bool": ("rbf", lambda d: d["basis"].__setitem__(0, True), "basis"),
    "resolution-1e6": ("bilinear", set_key("resolution", 10**6), "resolution"),
}


@pytest.mark.parametrize("kind, change, field", PCA_NUMBERS.values(), ids=PCA_NUMBERS.keys())
def test_relight_refuses_a_bad_pca_field(cli, pca, tmp_path, kind, change, field):
    folder = pca(kind)
    edit_info(folder, change)
    before = tree(tmp_path)
    assert_refused(relight(cli, folder, tmp_path / "r.png"), folder / "info.json", field, command="relight")
    assert_nothing_written(before, tmp_path)


# --------------------------------------------------------------------------- 1b. JSON that is not JSON

NOT_JSON = {
    "nan-literal": (lambda f: replace_info_text(f, '"width": 32', '"width": NaN'), "width"),
    "infinity-literal": (lambda f: replace_info_text(f, '"height": 24', '"height": -Infinity'), "height"),
    "beyond-double": (lambda f: replace_info_text(f, '"height": 24', '"height": 1e999'), "height"),
    "5000-digits": (lambda f: replace_info_text(f, '"width": 32', '"width": ' + "9" * 5000), "width"),
    "duplicate-key": (lambda f: replace_info_text(f, '"width": 32,', '"width": 32, "width": 64,'), "width"),
    "deep-nesting": (lambda f: replace_info_text(f, '"rtiflow": ', '"deep": ' + "[" * 100000 + "]" * 100000 + ', "rtiflow": '), "nested"),
    "nested-65": (lambda f: replace_info_text(f, '"rtiflow": ', '"deep": ' + "[" * 65 + "]" * 65 + ', "rtiflow": '), "deep"),
    "not-utf8": (lambda f: (f / "info.json").write_bytes((f / "info.json").read_bytes().replace(b'"jpg"', b'"jp\xe9g"')), "UTF-8"),
    "utf16": (lambda f: (f / "info.json").write_bytes((f / "info.json").read_text().encode("utf-16")), "UTF-8"),
}


@pytest.mark.parametrize("breakage, field", NOT_JSON.values(), ids=NOT_JSON.keys())
def test_relight_refuses_json_that_python_accepts(cli, bundle, tmp_path, breakage, field):
    breakage(bundle)
    before = tree(tmp_path)
    assert_refused(relight(cli, bundle, tmp_path / "r.png"), bundle / "info.json", field, command="relight")
    assert_nothing_written(before, tmp_path)


def test_a_byte_order_mark_is_read_as_browsers_read_it(cli, bundle, tmp_path):
    reference = to_uint8(render(read_bundle(bundle), [0.3, 0.2, 0.9]))
    (bundle / "info.json").write_bytes(b"\xef\xbb\xbf" + (bundle / "info.json").read_bytes())
    assert relight(cli, bundle, tmp_path / "r.png").code == 0
    np.testing.assert_array_equal(cv2.imread(str(tmp_path / "r.png"))[..., ::-1], reference)


# --------------------------------------------------------------------------- 2. the pixel limit

CLAIMS = {
    "png-100000": (png_claiming(100000, 100000), ".png", "100000x100000"),
    "jpeg-60000": (jpeg_claiming(60000, 60000), ".jpg", "60000x60000"),
    "tiff-100000": (tiff_claiming(100000, 100000), ".tif", "100000x100000"),
}


def plant(images: Path, name: str, data: bytes, suffix: str) -> str:
    """Put ``data`` in place of ``name`` in the image folder (renamed to ``suffix``); return its name."""
    new = Path(name).with_suffix(suffix).name
    if new != name:
        rename_in_lp(images, name, new)
    (images / new).write_bytes(data)
    return new


def quickly_and_small(run):
    """Run ``run()``; assert it allocated (Python and numpy) under 256 MB, not the claimed size.

    (No time is asserted: a loaded machine is slow. The memory bound is what shows that the
    size was refused from the header, before any decoding.)
    """
    tracemalloc.start()
    try:
        result = run()
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 256 << 20, peak  # each claim is 10 GB or more
    return result


@pytest.mark.parametrize("data, suffix, size", CLAIMS.values(), ids=CLAIMS.keys())
def test_encode_refuses_a_header_claiming_too_many_pixels(cli, images, tmp_path, data, suffix, size):
    name = plant(images, "im05.png", data, suffix)
    before = tree(tmp_path)
    result = quickly_and_small(lambda: cli("encode", images, "-o", tmp_path / "out", "--method", "ptm"))
    assert_refused(result, images / name, size, command="encode")
    assert_nothing_written(before, tmp_path)


@pytest.mark.parametrize("data, suffix, size", CLAIMS.values(), ids=CLAIMS.keys())
def test_calibrate_refuses_a_header_claiming_too_many_pixels(cli, images, tmp_path, data, suffix, size):
    name = plant(images, "im07.png", data, suffix)
    before = tree(tmp_path)
    result = quickly_and_small(lambda: cli("calibrate", images, "-o", tmp_path / "out" / "lights.lp"))
    assert_refused(result, name, size, command="calibrate")
    assert_nothing_written(before, tmp_path)


def test_calibrate_refuses_a_first_frame_claiming_too_many_pixels(cli, images, tmp_path):
    (images / "im00.png").write_bytes(png_claiming(100000, 100000))
    before = tree(tmp_path)
    result = quickly_and_small(lambda: cli("calibrate", images, "-o", tmp_path / "out" / "lights.lp"))
    assert_refused(result, images / "im00.png", "100000x100000", command="calibrate")
    assert_nothing_written(before, tmp_path)


def test_evaluate_refuses_a_header_claiming_too_many_pixels(cli, bundle, images, tmp_path):
    (images / "im04.png").write_bytes(png_claiming(100000, 100000))
    before = tree(tmp_path)
    result = quickly_and_small(lambda: cli("evaluate", bundle, images, "-o", tmp_path / "report"))
    assert_refused(result, images / "im04.png", "100000x100000", command="evaluate")
    assert_nothing_written(before, tmp_path)


def test_relight_refuses_a_plane_claiming_too_many_pixels(cli, bundle, tmp_path):
    (bundle / "plane_1.jpg").write_bytes(jpeg_claiming(60000, 60000))
    before = tree(tmp_path)
    result = quickly_and_small(lambda: relight(cli, bundle, tmp_path / "r.png"))
    assert_refused(result, bundle / "plane_1.jpg", "60000x60000", command="relight")
    assert_nothing_written(before, tmp_path)


def test_the_pixel_limit_is_configurable(cli, images, tmp_path, monkeypatch):
    before = tree(tmp_path)
    monkeypatch.setenv(MAX_PIXELS_ENV, "500")
    result = cli("encode", images, "-o", tmp_path / "out", "--method", "ptm")
    assert_refused(result, images / "im00.png", "32x24", MAX_PIXELS_ENV, command="encode")
    monkeypatch.setenv(MAX_PIXELS_ENV, "lots")
    assert_refused(cli("encode", images, "-o", tmp_path / "out", "--method", "ptm"), MAX_PIXELS_ENV, "'lots'",
                   command="encode")
    assert_nothing_written(before, tmp_path)
    monkeypatch.setenv(MAX_PIXELS_ENV, "768")  # exactly 32x24: allowed
    assert cli("encode", images, "-o", tmp_path / "out", "--method", "ptm").code == 0


# --------------------------------------------------------------------------- 3. corrupt and mismatched images


def _truncated_png(images: Path) -> str:
    data = (images / "im03.png").read_bytes()
    (images / "im03.png").write_bytes(data[: len(data) // 2])
    return "im03.png"


def _truncated_jpeg(images: Path) -> str:
    """An interrupted copy: the JPEG stops in the middle of its scan."""
    noisy = shaded_image(3) ^ np.random.default_rng(3).integers(0, 64, (24, 32, 3), dtype=np.uint8)
    data = cv2.imencode(".jpg", noisy[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, 95])[1].tobytes()
    rename_in_lp(images, "im03.png", "im03.jpg")
    (images / "im03.jpg").write_bytes(data[: len(data) - 400])
    return "im03.jpg"


def _png_bit_flip(images: Path) -> str:
    data = bytearray((images / "im03.png").read_bytes())
    data[60] ^= 0x55  # inside IDAT: its CRC no longer matches
    (images / "im03.png").write_bytes(bytes(data))
    return "im03.png"


def _jpeg_cut_in_its_header(images: Path) -> str:
    data = cv2.imencode(".jpg", shaded_image(3)[..., ::-1])[1].tobytes()
    rename_in_lp(images, "im03.png", "im03.jpg")
    (images / "im03.jpg").write_bytes(data[: data.index(b"\xff\xda")])
    return "im03.jpg"


def _empty(images: Path) -> str:
    (images / "im03.png").write_bytes(b"")
    return "im03.png"


def _text(images: Path) -> str:
    (images / "im03.png").write_text("this is a note, not a picture\n")
    return "im03.png"


def _other_size(images: Path) -> str:
    (images / "im03.png").write_bytes(png_bytes(shaded_image(3, 20, 30)))
    return "im03.png"


def _sixteen_bit(images: Path) -> str:
    (images / "im03.png").write_bytes(png_bytes(shaded_image(3).astype(np.uint16) * 257))
    return "im03.png"


def _grey(images: Path) -> str:
    (images / "im03.png").write_bytes(png_bytes(shaded_image(3)[..., 1]))
    return "im03.png"


BAD_IMAGES = {
    "truncated-png": (_truncated_png, "truncated"),
    "truncated-jpeg": (_truncated_jpeg, "truncated JPEG"),
    "png-bit-flip": (_png_bit_flip, "CRC"),
    "jpeg-cut-in-header": (_jpeg_cut_in_its_header, "JPEG"),
    "zero-bytes": (_empty, "empty"),
    "text-named-png": (_text, "im03.png"),
    "other-size": (_other_size, "30x20"),
    "16-bit-among-8": (_sixteen_bit, "16-bit"),
    "grey-among-colour": (_grey, "grey"),
}


@pytest.mark.parametrize("make, word", BAD_IMAGES.values(), ids=BAD_IMAGES.keys())
def test_encode_refuses_a_bad_image(cli, images, tmp_path, make, word):
    name = make(images)
    before = tree(tmp_path)
    result = cli("encode", images, "-o", tmp_path / "out", "--method", "ptm")
    assert_refused(result, images / name, word, command="encode")
    assert_nothing_written(before, tmp_path)


@pytest.mark.parametrize("make, word", BAD_IMAGES.values(), ids=BAD_IMAGES.keys())
def test_calibrate_refuses_a_bad_image(cli, images, tmp_path, make, word):
    name = make(images)
    before = tree(tmp_path)
    result = cli("calibrate", images, "-o", tmp_path / "out" / "lights.lp")
    assert_refused(result, name, word, command="calibrate")
    assert_nothing_written(before, tmp_path)


@pytest.mark.parametrize("make", [_truncated_png, _truncated_jpeg, _empty, _text, _other_size],
                         ids=["truncated-png", "truncated-jpeg", "zero-bytes", "text-named-png", "other-size"])
def test_evaluate_refuses_a_bad_image(cli, bundle, images, tmp_path, make):
    name = make(images)
    before = tree(tmp_path)
    result = cli("evaluate", bundle, images, "-o", tmp_path / "report")
    assert_refused(result, name, command="evaluate")
    assert_nothing_written(before, tmp_path)


@pytest.mark.parametrize("plane, breakage", [
    ("plane_0.jpg", lambda p: p.write_bytes(b"")),
    ("plane_2.jpg", lambda p: p.write_bytes(p.read_bytes()[:300])),
    ("plane_1.jpg", lambda p: p.write_text("not a plane")),
    ("plane_3.jpg", lambda p: p.write_bytes(cv2.imencode(".jpg", np.zeros((12, 16, 3), np.uint8))[1].tobytes())),
], ids=["zero-bytes", "truncated", "text", "other-size"])
def test_relight_refuses_a_bad_plane(cli, bundle, tmp_path, plane, breakage):
    breakage(bundle / plane)
    before = tree(tmp_path)
    assert_refused(relight(cli, bundle, tmp_path / "r.png"), bundle / plane, command="relight")
    assert_nothing_written(before, tmp_path)


def test_an_alpha_channel_is_dropped(cli, images, bundle, tmp_path):
    """A 4-channel PNG (an opaque alpha, as exporters add) encodes exactly as its RGB does."""
    rgba = np.dstack([shaded_image(3), np.full(shaded_image(3).shape[:2], 255, np.uint8)])
    (images / "im03.png").write_bytes(png_bytes(rgba))
    assert cli("encode", images, "-o", tmp_path / "out", "--method", "ptm", "--quality", "90").code == 0
    np.testing.assert_array_equal(read_bundle(tmp_path / "out").planes, read_bundle(bundle).planes)


def test_an_all_grey_stack_is_promoted_to_rgb(cli, images, tmp_path):
    for path in images.glob("*.png"):
        grey = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        path.write_bytes(png_bytes(grey))
    assert cli("encode", images, "-o", tmp_path / "out", "--method", "ptm").code == 0
    image = render(read_bundle(tmp_path / "out"), [0.2, 0.1, 0.95])
    assert np.abs(image[..., 0] - image[..., 2]).max() < 3 and image.mean() > 50


# --------------------------------------------------------------------------- 4. relight's options

LIGHTS = {
    "below-horizon": (("0", "0", "-1"), "below the horizon"),
    "zero": (("0", "0", "0"), "non-zero"),
    "nan": (("nan", "0", "1"), "nan"),
    "inf": (("0", "inf", "1"), "inf"),
    "beyond-double": (("0", "0", "1e400"), "inf"),
    "steeply-below": (("1", "0", "-0.2"), "11.3° below the horizon"),
}


@pytest.mark.parametrize("light, words", LIGHTS.values(), ids=LIGHTS.keys())
def test_relight_refuses_a_light_no_dome_has(cli, bundle, tmp_path, light, words):
    before = tree(tmp_path)
    assert_refused(relight(cli, bundle, tmp_path / "r.png", *light), "--light", words, command="relight")
    assert_nothing_written(before, tmp_path)


def test_relight_takes_a_huge_but_finite_light_as_its_direction(cli, bundle, tmp_path):
    assert relight(cli, bundle, tmp_path / "r.png", "1e308", "1e308", "1e308").code == 0
    expected = to_uint8(render(read_bundle(bundle), [1.0, 1.0, 1.0]))
    np.testing.assert_array_equal(cv2.imread(str(tmp_path / "r.png"))[..., ::-1], expected)


def test_relight_warns_for_a_light_just_below_the_horizon(cli, bundle, tmp_path):
    result = relight(cli, bundle, tmp_path / "r.png", "1", "0", "-0.05")
    assert result.code == 0 and len(result.err) == 1
    assert result.err[0].startswith("rtiflow relight: warning: --light:") and "2.9° below the horizon" in result.err[0]
    expected = to_uint8(render(read_bundle(bundle), [1.0, 0.0, -0.05]))
    np.testing.assert_array_equal(cv2.imread(str(tmp_path / "r.png"))[..., ::-1], expected)


@pytest.mark.parametrize("target", ["plane_0.jpg", "info.json", "preview.png", "."],
                         ids=["a-plane", "info-json", "new-file-inside", "the-folder"])
def test_relight_never_writes_into_its_bundle(cli, bundle, tmp_path, target):
    before = tree(tmp_path)
    assert_refused(relight(cli, bundle, bundle / target), "-o", "bundle", command="relight")
    assert_nothing_written(before, tmp_path)


def test_relight_sees_through_a_link_into_its_bundle(cli, bundle, tmp_path):
    (tmp_path / "r.png").symlink_to(bundle / "plane_0.jpg")
    before = tree(tmp_path)
    assert_refused(relight(cli, bundle, tmp_path / "r.png"), "-o", "bundle's own files", command="relight")
    assert_nothing_written(before, tmp_path)

