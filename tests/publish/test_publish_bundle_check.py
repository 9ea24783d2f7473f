"""check_bundle: a bundle is complete and consistent before it is published, or the error names the file."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from PIL import Image

from publish.bundle import check_bundle
from publish.errors import BundleCheckError
from publish.tiles import tile_image_file


@pytest.fixture
def copy_of(bundle_factory, tmp_path):
    def make(kind="rbf", space="mrgb", planes=9):
        target = tmp_path / f"{kind}-{space}"
        shutil.copytree(bundle_factory(kind, space, planes), target)
        return target

    return make


def _edit_info(folder, change):
    info = json.loads((folder / "info.json").read_text())
    change(info)
    (folder / "info.json").write_text(json.dumps(info))


def test_every_encoder_type_passes(bundle_case, bundle_factory):
    kind, space, planes = bundle_case
    summary = check_bundle(bundle_factory(kind, space, planes))
    assert (summary.type, summary.colorspace, summary.layout) == (kind, space, "image")
    assert summary.planes == [f"plane_{j}.jpg" for j in range(summary.njpegs)]
    assert (summary.width, summary.height) == (160, 120)


def test_missing_info_and_bad_json_name_the_file(tmp_path):
    with pytest.raises(BundleCheckError, match=r"info\.json: no such file"):
        check_bundle(tmp_path)
    (tmp_path / "info.json").write_text("{not json")
    with pytest.raises(BundleCheckError, match=r"info\.json: not valid JSON"):
        check_bundle(tmp_path)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda i: i.update(type="dmd"), "unknown type 'dmd'"),
        (lambda i: i.update(colorspace="ycc"), "colorspace 'ycc' is not valid for type 'rbf'"),
        (lambda i: i.update(width=0), "width must be a positive integer, got 0"),
        (lambda i: i["materials"][0]["scale"].pop(), "materials scale must have 9 entries, got 8"),
        (lambda i: i["materials"][0].pop("range"), "materials range must have 9 entries, got none"),
        (lambda i: i["basis"].pop(), "'basis' has .* values, expected"),
        (lambda i: i.update(sigma=-1), "sigma must be a positive number"),
        (lambda i: i.update(lights=[0.1, 0.2]), "'lights' has 2 numbers, not a multiple of 3"),
        (lambda i: i["materials"][0]["scale"].__setitem__(0, "x"), "'scale' must be a list of numbers"),
        (lambda i: i.update(format="gif"), "format must be one of jpg, webp, avif .*got 'gif'"),
    ],
)
def test_inconsistent_info_is_refused(copy_of, change, message):
    folder = copy_of()
    _edit_info(folder, change)
    with pytest.raises(BundleCheckError, match=message) as err:
        check_bundle(folder)
    assert str(folder / "info.json") in str(err.value)


def test_plane_problems_name_the_plane(copy_of):
    folder = copy_of("ptm", "rgb", 18)
    (folder / "plane_3.jpg").unlink()
    with pytest.raises(BundleCheckError, match=r"plane_3\.jpg: missing plane image"):
        check_bundle(folder)
    Image.new("RGB", (100, 120)).save(folder / "plane_3.jpg")
    with pytest.raises(BundleCheckError, match=r"plane_3\.jpg: plane image is 100x120, info.json says 160x120"):
        check_bundle(folder)
    data = (folder / "plane_2.jpg").read_bytes()
    (folder / "plane_3.jpg").write_bytes(data[: len(data) // 3])
    with pytest.raises(BundleCheckError, match=r"plane_3\.jpg: cannot decode the plane image"):
        check_bundle(folder)


def test_legacy_materials_bin_is_put_inline(copy_of):
    folder = copy_of("bilinear", "mycc", (10, 4, 4))
    info = json.loads((folder / "info.json").read_text())
    basis = info.pop("basis")
    (folder / "info.json").write_text(json.dumps(info))
    with pytest.raises(BundleCheckError, match="no 'basis' and no materials.bin"):
        check_bundle(folder)
    (folder / "materials.bin").write_bytes(bytes(basis[:-1]))
    with pytest.raises(BundleCheckError, match=r"materials\.bin: has \d+ bytes, expected \d+"):
        check_bundle(folder)
    (folder / "materials.bin").write_bytes(bytes(basis))
    summary = check_bundle(folder)
    assert summary.basis_inlined and summary.info["basis"] == basis
    assert any("materials.bin" in note for note in summary.notes)


def test_normals_and_pyramids_are_found(copy_of, tmp_path):
    folder = copy_of("ptm", "lrgb", 9)
    Image.fromarray(np.zeros((120, 160, 3), np.uint8)).save(folder / "normals.png")
    assert check_bundle(folder).normals == "normals.png"
    tiled = tmp_path / "tiled"
    tiled.mkdir()
    shutil.copy(folder / "info.json", tiled)
    for name in ("plane_0", "plane_1", "plane_2", "normals"):
        source = folder / (f"{name}.jpg" if name != "normals" else "normals.png")
        tile_image_file(source, tiled, name, tile_size=64)
    summary = check_bundle(tiled)
    assert summary.layout == "deepzoom" and summary.planes[0] == "plane_0.dzi" and summary.normals == "normals.dzi"
    (tiled / "plane_1_files" / "2" / "1_1.jpg").unlink()
    with pytest.raises(BundleCheckError, match=r"plane_1_files/2/1_1\.jpg: missing tile"):
        check_bundle(tiled)


def _greyscale_copy(bundle_factory, tmp_path, fmt):
    import dataclasses

    from encode.bundle import read_bundle, write_bundle

    bundle = read_bundle(bundle_factory("bilinear", "mrgb", 9))
    return write_bundle(tmp_path / fmt, dataclasses.replace(bundle, info=dataclasses.replace(bundle.info, format=fmt)))


@pytest.mark.parametrize("fmt", ["webp", "avif"])
def test_greyscale_plane_bundles_are_checked_image_by_image(bundle_factory, tmp_path, fmt):
    folder = _greyscale_copy(bundle_factory, tmp_path, fmt)
    summary = check_bundle(folder)
    assert summary.format == fmt and summary.layout == "image"
    assert summary.planes == [f"plane_{p // 3}_{p % 3}.{fmt}" for p in range(9)]
    jpeg = folder / f"plane_2_1.{fmt}"
    Image.new("L", (160, 120)).save(jpeg, format="JPEG")
    kind = "a WebP" if fmt == "webp" else "an AVIF"
    with pytest.raises(BundleCheckError, match=rf"plane_2_1\.{fmt}: plane image is not {kind} image \(wrong first bytes\)"):
        check_bundle(folder)
    jpeg.unlink()
    with pytest.raises(BundleCheckError, match=rf"plane_2_1\.{fmt}"):
        check_bundle(folder)


def test_greyscale_plane_bundles_are_published_flat_only(bundle_factory, tmp_path):
    from publish.site import publish_bundle

    folder = _greyscale_copy(bundle_factory, tmp_path, "avif")
    with pytest.raises(BundleCheckError, match="published flat only .*--codec jpeg"):
        publish_bundle(folder, tmp_path / "site", "coin", tiles=True)
    assert not (tmp_path / "site" / "coin").exists()
    result = publish_bundle(folder, tmp_path / "site", "coin")
    assert not result.tiled and (tmp_path / "site" / "coin" / "plane_2_2.avif").is_file()
