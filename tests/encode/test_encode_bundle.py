"""Writing and reading relight bundles: layout, JPEG form, atomicity, legacy forms, bad bundles."""

import json
import os
import sys
from pathlib import Path

import numpy as np
import pytest

import encode.bundle as bundle_module
from encode.bundle import Bundle, BundleInfo, format_info, read_bundle, read_info, write_bundle
from encode.errors import BundleError, EncodeError
import encode_bundle_builders as builders  # tests/encode, on sys.path via conftest.py


#: relight's key order (RtiBuilder::saveJSON), rtiflow's own block last.
KEY_ORDER = ["width", "height", "format", "pixelSizeInMM", "type", "resolution", "colorspace",
             "sigma", "lights", "yccplanes", "nplanes", "quality", "colorprofile", "basis",
             "materials", "rtiflow"]


def jpeg_segments(data: bytes) -> list[tuple[int, bytes]]:
    """Return the (marker, payload) segments of a JPEG up to the start of scan."""
    assert data[:2] == b"\xff\xd8", "not a JPEG"
    out, i = [], 2
    while i < len(data):
        assert data[i] == 0xFF
        marker = data[i + 1]
        length = int.from_bytes(data[i + 2 : i + 4], "big")
        out.append((marker, data[i + 4 : i + 2 + length]))
        if marker == 0xDA:
            break
        i += 2 + length
    return out


@pytest.fixture(params=builders.CASES, ids=builders.case_id)
def case(request):
    return builders.build(*request.param)


def test_round_trip_keeps_info_exactly_and_planes_within_jpeg_error(case, tmp_path):
    case.bundle.info.extra = {"method": "test", "holdout": [1, 4], "sigma_choice": {"value": 0.2}}
    out = write_bundle(tmp_path / "b", case.bundle)
    assert out == tmp_path / "b"
    back = read_bundle(out)
    a, b = case.bundle.info, back.info
    for name in ("type", "colorspace", "width", "height", "nplanes", "quality", "colorprofile",
                 "resolution", "yccplanes", "extra"):
        assert getattr(b, name) == getattr(a, name), name
    np.testing.assert_array_equal(b.scale, a.scale)  # floats written with enough digits
    np.testing.assert_array_equal(b.bias, a.bias)
    np.testing.assert_array_equal(b.lights, a.lights)
    if a.type in ("rbf", "bilinear"):
        np.testing.assert_array_equal(b.range, a.range)
        np.testing.assert_array_equal(b.basis, a.basis)
    assert b.sigma == a.sigma
    diff = np.abs(back.planes.astype(int) - case.bundle.planes)
    # rgb-term planes go through YCbCr; these test planes have independent random channels, the
    # worst case for that transform (real R, G, B of one term are strongly correlated).
    mean_bound = 1.5 if a.colorspace == "rgb" else 1.0
    assert diff[..., : a.nplanes].mean() < mean_bound and diff.max() <= 8
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_info_json_layout_follows_relight(case, tmp_path):
    info = case.bundle.info
    info.extra = {"method": "x"}
    text = (write_bundle(tmp_path / "b", case.bundle) / "info.json").read_text()
    data = json.loads(text)
    keys = list(data)
    assert keys == [k for k in KEY_ORDER if k in keys]
    assert text.startswith('{\n"width": 56, "height": 40,\n"format": "jpg",\n"type":"')
    assert len(data["materials"]) == 1
    material = data["materials"][0]
    assert len(material["scale"]) == len(material["bias"]) == info.nplanes
    pca = info.type in ("rbf", "bilinear")
    assert ("range" in material) == pca and ("basis" in data) == pca
    if pca:
        assert len(data["basis"]) == (info.nplanes + 1) * info.ndim * 3
        assert list(material) == ["range", "scale", "bias"]
    assert ("sigma" in data) == (info.type == "rbf")
    assert ("resolution" in data) == (info.type == "bilinear")
    if info.colorspace == "mycc":
        assert "nplanes" not in data and data["yccplanes"] == list(info.yccplanes)
    else:
        assert data["nplanes"] == info.nplanes
    assert data["quality"] == 95 and data["colorprofile"] == "sRGB"
    assert len(data["lights"]) == 3 * len(info.lights)
    assert data["rtiflow"] == {"method": "x"}


def test_planes_are_rgb_444_jpegs_without_icc_or_exif(tmp_path):
    case = builders.build("rbf", "mrgb", 9)
    out = write_bundle(tmp_path / "b", case.bundle)
    names = sorted(p.name for p in out.iterdir())
    assert names == ["info.json", "plane_0.jpg", "plane_1.jpg", "plane_2.jpg"]
    for j in range(3):
        segments = jpeg_segments((out / f"plane_{j}.jpg").read_bytes())
        markers = [m for m, _ in segments]
        adobe = [p for m, p in segments if m == 0xEE]
        assert adobe and adobe[0][:5] == b"Adobe" and adobe[0][11] == 0, "Adobe transform 0 (RGB)"
        assert 0xE1 not in markers, "no EXIF/XMP"
        assert 0xE2 not in markers, "no ICC profile"
        sof = [p for m, p in segments if m in (0xC0, 0xC1, 0xC2)][0]
        components = sof[5]
        assert components == 3
        ids_and_sampling = [(sof[6 + 3 * c], sof[7 + 3 * c]) for c in range(3)]
        assert ids_and_sampling == [(ord("R"), 0x11), (ord("G"), 0x11), (ord("B"), 0x11)]
        assert (0xC4 in markers), "Huffman tables present"


def test_rgb_term_planes_are_ycbcr_444_jpegs(tmp_path):
    """ptm/hsh planes hold R, G, B of one term: YCbCr 4:4:4 (smaller), still never subsampled."""
    case = builders.build("hsh", "rgb", 27)
    out = write_bundle(tmp_path / "b", case.bundle)
    for j in range(9):
        segments = jpeg_segments((out / f"plane_{j}.jpg").read_bytes())
        markers = [m for m, _ in segments]
        assert 0xEE not in markers, "no Adobe marker: JFIF YCbCr"
        assert 0xE1 not in markers and 0xE2 not in markers, "no EXIF, no ICC profile"
        sof = [p for m, p in segments if m in (0xC0, 0xC1, 0xC2)][0]
        assert [sof[7 + 3 * c] for c in range(3)] == [0x11, 0x11, 0x11], "4:4:4"


def test_quality_and_pixel_size_are_written(tmp_path):
    case = builders.build("ptm", "rgb", 18)
    case.bundle.info.quality = 80
    case.bundle.info.pixel_size_mm = 0.0125
    out = write_bundle(tmp_path / "b", case.bundle)
    data = json.loads((out / "info.json").read_text())
    assert data["quality"] == 80 and data["pixelSizeInMM"] == 0.0125
    assert read_info(out).pixel_size_mm == 0.0125
    small = (out / "plane_0.jpg").stat().st_size
    case.bundle.info.quality = 98
    out2 = write_bundle(tmp_path / "c", case.bundle)
    assert (out2 / "plane_0.jpg").stat().st_size > small


def test_write_refuses_to_overwrite_unless_told(tmp_path):
    first = builders.build("ptm", "rgb", 9)
    second = builders.build("ptm", "rgb", 18)
    target = write_bundle(tmp_path / "b", first.bundle)
    with pytest.raises(BundleError, match="already exists"):
        write_bundle(target, second.bundle)
    assert read_info(target).nplanes == 9
    write_bundle(target, second.bundle, overwrite=True)
    assert read_info(target).nplanes == 18
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b"]
    assert not (target / "plane_3.jpg").exists() or read_info(target).nplanes == 18


def test_failed_write_leaves_nothing_and_keeps_the_old_bundle(tmp_path, monkeypatch):
    old = builders.build("ptm", "rgb", 9)
    target = write_bundle(tmp_path / "b", old.bundle)
    before = {p.name: p.read_bytes() for p in target.iterdir()}
    calls = []

    def failing_save(path, pixels, fmt, quality, **options):  # the disk fills up on the second plane
        calls.append(path)
        if len(calls) == 2:
            raise OSError(28, "No space left on device")
        real_save(path, pixels, fmt, quality, **options)

    real_save = bundle_module.write_plane_image
    monkeypatch.setattr(bundle_module, "write_plane_image", failing_save)
    new = builders.build("ptm", "rgb", 18)
    with pytest.raises(BundleError, match="No space left"):
        write_bundle(target, new.bundle, overwrite=True)
    with pytest.raises(BundleError, match="No space left"):
        calls.clear()
        write_bundle(tmp_path / "fresh", new.bundle)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b"]
    assert {p.name: p.read_bytes() for p in target.iterdir()} == before


def test_invalid_bundle_is_refused_before_any_side_effect(tmp_path):
    case = builders.build("rbf", "mrgb", 9)
    case.bundle.info.basis = case.bundle.info.basis[:, :-1]
    with pytest.raises(ValueError, match="basis must be uint8 of shape"):
        write_bundle(tmp_path / "b", case.bundle)
    bad_planes = builders.build("ptm", "rgb", 9).bundle
    bad_planes.planes = bad_planes.planes[:, :, :6]
    with pytest.raises(ValueError, match="planes must be uint8"):
        write_bundle(tmp_path / "c", bad_planes)
    odd = builders.build("ptm", "rgb", 9).bundle
    odd.info.nplanes = 12
    with pytest.raises(ValueError, match="ptm/rgb needs 9 or 18 planes"):
        write_bundle(tmp_path / "d", odd)
    assert list(tmp_path.iterdir()) == []


def test_materials_bin_fallback_and_legacy_fields(tmp_path):
    case = builders.build("bilinear", "mrgb", 12)
    out = write_bundle(tmp_path / "b", case.bundle)
    data = json.loads((out / "info.json").read_text())
    basis = np.asarray(data.pop("basis"), np.uint8)
    data.pop("quality")
    data.pop("colorprofile")
    data["sigma"] = 0.125  # legacy writers put sigma on every type
    data["materials"][0]["scale"] = [7.29822] * 12  # and one shared scale
    (out / "info.json").write_text(json.dumps(data))
    basis.tofile(out / "materials.bin")
    info = read_info(out)
    np.testing.assert_array_equal(info.basis, case.bundle.info.basis)
    assert info.quality == 95 and info.colorprofile == "sRGB" and info.sigma == 0.125
    assert info.scale.tolist() == [7.29822] * 12
    (out / "materials.bin").write_bytes(b"\x00" * 10)
    with pytest.raises(BundleError, match=r"materials\.bin: has 10 bytes, expected 1404"):
        read_info(out)
    (out / "materials.bin").unlink()
    with pytest.raises(BundleError, match="no 'basis' and no materials.bin"):
        read_info(out)


def test_read_accepts_the_info_json_path_and_is_an_encode_error(tmp_path):
    out = write_bundle(tmp_path / "b", builders.build("hsh", "rgb", 12).bundle)
    assert read_bundle(out / "info.json").info.type == "hsh"
    assert issubclass(BundleError, EncodeError)


def _edit_info(folder: Path, change) -> None:
    data = json.loads((folder / "info.json").read_text())
    change(data)
    (folder / "info.json").write_text(json.dumps(data))


@pytest.mark.parametrize(
    "breakage, names_file, message",
    [
        (lambda f: (f / "info.json").unlink(), "info.json", "no such file"),
        (lambda f: (f / "info.json").write_text("{nope"), "info.json", "not valid JSON"),
        (lambda f: (f / "info.json").write_text("[1, 2]"), "info.json", "JSON object"),
        (lambda f: (f / "plane_1.jpg").unlink(), "plane_1.jpg", "missing plane image"),
        (lambda f: (f / "plane_2.jpg").write_bytes(b"garbage bytes, not a JPEG"), "plane_2.jpg", "cannot decode"),
        (lambda f: _small_plane(f), "plane_0.jpg", "plane is 8x4, info.json says 56x40"),
        (lambda f: _edit_info(f, lambda d: d.update(type="neural")), "info.json", "unknown type 'neural'"),
        (lambda f: _edit_info(f, lambda d: d["basis"].pop()), "info.json", "'basis' has"),
        (lambda f: _edit_info(f, lambda d: d.update(basis=[300] * 3)), "info.json", "integers 0..255"),
        (lambda f: _edit_info(f, lambda d: d.update(colorspace="rgb")), "info.json", "not valid for type 'rbf'"),
        (lambda f: _edit_info(f, lambda d: d.pop("width")), "info.json", "missing 'width'"),
        (lambda f: _edit_info(f, lambda d: d["materials"][0]["bias"].pop()), "info.json", "bias must have 9"),
        (lambda f: _edit_info(f, lambda d: d["materials"][0].pop("range")), "info.json", "range must have 9"),
        (lambda f: _edit_info(f, lambda d: d.update(materials=[])), "info.json", "'materials'"),
        (lambda f: _edit_info(f, lambda d: d["lights"].pop()), "info.json", "not a multiple of 3"),
        (lambda f: _edit_info(f, lambda d: d.update(sigma=-1)), "info.json", "sigma must be a positive"),
        (lambda f: _plane_claiming(f, 60000, 60000), "plane_1.jpg", "plane is 60000x60000, info.json says 56x40"),
        (lambda f: _edit_info(f, lambda d: d.update(width=10**6)), "info.json", "width must be an integer from 1 to 65535"),
        (lambda f: _edit_info(f, lambda d: d.update(sigma="wide")), "info.json", "sigma must be a positive number, got 'wide'"),
        (lambda f: _edit_info(f, lambda d: d["materials"][0]["range"].__setitem__(0, 0.5)), "info.json",
         "materials[0].range[0] must be a number from 1"),
        (lambda f: (f / "info.json").write_text((f / "info.json").read_text().replace('"width": 56', '"width": NaN')),
         "info.json", "width is NaN"),
    ],
    ids=["no-info", "bad-json", "not-object", "missing-plane", "corrupt-plane", "plane-size",
         "unknown-type", "basis-length", "basis-values", "colorspace", "no-width", "bias-length",
         "no-range", "no-materials", "lights-length", "bad-sigma", "plane-claims-more", "width-1e6",
         "sigma-text", "range-below-1", "nan-literal"],
)
def test_malformed_bundles_raise_bundle_error_naming_the_file(tmp_path, breakage, names_file, message):
    folder = write_bundle(tmp_path / "b", builders.build("rbf", "mrgb", 9).bundle)
    breakage(folder)
    with pytest.raises(BundleError) as info:
        read_bundle(folder)
    text = str(info.value)
    assert str(folder / names_file) in text
    assert message in text


def _plane_claiming(folder: Path, width: int, height: int) -> None:
    """Patch plane_1.jpg's start-of-frame segment to claim ``width`` x ``height``: refused before decoding."""
    data = (folder / "plane_1.jpg").read_bytes()
    i = 2
    while data[i + 1] not in (0xC0, 0xC1, 0xC2):
        i += 2 + int.from_bytes(data[i + 2 : i + 4], "big")
    patched = data[: i + 5] + height.to_bytes(2, "big") + width.to_bytes(2, "big") + data[i + 9 :]
    (folder / "plane_1.jpg").write_bytes(patched)


def _small_plane(folder: Path) -> None:
    from PIL import Image

    Image.fromarray(np.zeros((4, 8, 3), np.uint8)).save(folder / "plane_0.jpg")


def test_format_info_rejects_non_finite_numbers():
    info = BundleInfo(type="ptm", colorspace="rgb", width=1, height=1, nplanes=9,
                      scale=np.full(9, np.nan), bias=np.zeros(9), lights=np.zeros((0, 3)))
    with pytest.raises(ValueError, match=r"materials\[0\]\.scale\[0\] must be a finite number, got nan"):
        format_info(info)


def test_reference_bundle_reads_when_datasets_are_present():
    datasets = os.environ.get("RTIFLOW_DATASETS")
    datasets = Path(datasets) if datasets else Path(__file__).resolve().parents[2] / ".." / "shared" / "datasets"
    root = datasets / "relight-bundles"
    if not root.is_dir():
        pytest.skip(f"relight reference bundles not found at {root}")
    info = read_info(root / "ycc1044")
    assert info.colorspace == "mycc" and info.yccplanes == (10, 4, 4) and info.nplanes == 18
    assert info.basis.shape == (19, 116, 3)
    scratch = read_info(root / "lptm")
    assert scratch.colorspace == "lrgb" and scratch.scale[0] != 1.0


def test_detailed_planes_are_written(tmp_path):
    """Noise-like planes need a larger JPEG buffer than Pillow's default gives with optimize=True."""
    case = builders.build("rbf", "mrgb", 9)
    info = case.bundle.info
    rng = np.random.default_rng(7)
    info.width, info.height = 512, 512
    planes = rng.integers(0, 256, (512, 512, 9), dtype=np.uint8)
    out = write_bundle(tmp_path / "noisy", Bundle(info, planes))
    back = read_bundle(out)
    assert back.planes.shape == planes.shape
    assert np.abs(back.planes.astype(int) - planes).mean() < 3.0


def test_write_under_a_file_names_the_file_and_writes_nothing(tmp_path):
    blocker = tmp_path / "afile"
    blocker.write_text("not a folder")
    bundle = Bundle(BundleInfo(type="ptm", colorspace="rgb", width=1, height=1, nplanes=9,
                               scale=np.ones(9), bias=np.zeros(9), lights=np.zeros((0, 3))),
                    np.zeros((1, 1, 9), np.uint8))
    with pytest.raises(BundleError, match=r"afile is a file, not a folder"):
        write_bundle(blocker / "coin", bundle)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"] and blocker.read_text() == "not a folder"
