"""publish_bundle's inputs: only named regular files are published, one rule per text, no input lost."""

from __future__ import annotations

import json
import os
import shutil

import numpy as np
import pytest
from PIL import Image

import publish.site as site_module
from publish.bundle import check_bundle, read_dzi
from publish.errors import BundleCheckError, MetadataError, SiteError
from publish.manifest import verify_manifest
from publish.metadata import MAX_TITLE_CHARS, normalise_metadata
from publish.site import check_separate, publish_bundle
from publish.tiles import tile_image_file


@pytest.fixture
def flat(bundle_factory, tmp_path):
    target = tmp_path / "bundle"
    shutil.copytree(bundle_factory("ptm", "rgb", 9), target)
    return target


def test_legacy_materials_bin_that_is_a_link_is_refused(bundle_factory, tmp_path):
    source = tmp_path / "legacy"
    shutil.copytree(bundle_factory("bilinear", "mrgb", 9), source)
    info = json.loads((source / "info.json").read_text())
    (tmp_path / "basis.bin").write_bytes(bytes(info.pop("basis")))  # the right size, outside
    (source / "info.json").write_text(json.dumps(info))
    os.symlink(tmp_path / "basis.bin", source / "materials.bin")
    with pytest.raises(BundleCheckError, match=r"materials\.bin: is a symbolic link"):
        publish_bundle(source, tmp_path / "site", "legacy")
    assert not (tmp_path / "site").exists()


def test_read_dzi_follows_no_link(tmp_path):
    real = tmp_path / "real.dzi"
    real.write_text('<Image TileSize="16" Overlap="0" Format="jpg"><Size Width="4" Height="4"/></Image>')
    os.symlink(real, tmp_path / "plane_0.dzi")
    assert read_dzi(real)["tile_size"] == 16
    with pytest.raises(BundleCheckError, match="symbolic link"):
        read_dzi(tmp_path / "plane_0.dzi")


def test_pretiled_bundle_keeps_its_tile_size_and_png_tiles(flat, tmp_path):
    """A bundle tiled with 64 px PNG tiles is published as it is, and the manifest says 64."""
    tiled = tmp_path / "tiled"
    tiled.mkdir()
    shutil.copy(flat / "info.json", tiled)
    for j in range(3):
        dzi = tile_image_file(flat / f"plane_{j}.jpg", tiled, f"plane_{j}", tile_size=64)
        dzi.write_text(dzi.read_text().replace('Format="jpg"', 'Format="png"'))
        for tile in (tiled / f"plane_{j}_files").rglob("*.jpg"):
            Image.open(tile).save(tile.with_suffix(".png"))
            tile.unlink()
    summary = check_bundle(tiled)
    assert summary.dzi["format"] == "png" and summary.skipped == []
    result = publish_bundle(tiled, tmp_path / "site", "png", tile_size=256)
    assert result.manifest["tile_size"] == 64 and result.manifest["layout"] == "deepzoom"
    assert "plane_2_files/2/2_1.png" in result.manifest["files"]
    assert verify_manifest(result.version_dir) == []


def test_the_title_has_one_limit(flat, tmp_path):
    title = "t" * (MAX_TITLE_CHARS + 1)
    with pytest.raises(ValueError, match=f"title is longer than {MAX_TITLE_CHARS}"):
        publish_bundle(flat, tmp_path / "site", "a", title=title)
    with pytest.raises(MetadataError, match=f"field 'title' is longer than {MAX_TITLE_CHARS}"):
        publish_bundle(flat, tmp_path / "site", "a", metadata={"title": title})
    with pytest.raises(MetadataError, match="field 'name' is longer"):  # an alias of title
        normalise_metadata({"name": title})
    assert normalise_metadata({"description": title})["description"] == title  # other fields: 10 000
    ok = "t" * MAX_TITLE_CHARS
    assert publish_bundle(flat, tmp_path / "site", "a", title=ok).manifest["title"] == ok
    assert publish_bundle(flat, tmp_path / "site", "b", metadata={"title": ok}).manifest["title"] == ok
    with pytest.raises(ValueError, match="site_title"):
        publish_bundle(flat, tmp_path / "site", "c", site_title="x\x00")


def test_inputs_and_site_must_be_apart(flat, tmp_path):
    site = tmp_path / "site"
    check_separate(site, flat, None)
    for inside in (site, site / "_versions" / "coin" / "v0001", site / "coin"):
        with pytest.raises(SiteError, match="lies? inside the site"):
            check_separate(site, inside)
    with pytest.raises(SiteError, match="is the site folder .* itself"):
        check_separate(flat, flat)
    for outer in (flat / "sub", flat / "sub" / "site"):
        with pytest.raises(SiteError, match="the site folder lies inside the input"):
            check_separate(outer, flat)
    link = tmp_path / "link-to-site"
    site.mkdir()
    os.symlink(site, link)
    with pytest.raises(SiteError, match="inside the site"):
        check_separate(link, site / "x")  # compared after resolving links


def test_republishing_a_version_of_the_same_site_is_refused(flat, tmp_path):
    """SITE/_versions/obj/v0001 as the bundle with keep=1 would prune the folder being read."""
    site = tmp_path / "site"
    publish_bundle(flat, site, "obj")
    version = site / "_versions" / "obj" / "v0001"
    before = sorted(p.relative_to(site) for p in site.rglob("*"))
    with pytest.raises(SiteError, match="lies inside the site"):
        publish_bundle(version, site, "obj", keep=1)
    with pytest.raises(SiteError, match="lies inside the site"):
        publish_bundle(site / "obj", site, "obj", keep=1)
    assert sorted(p.relative_to(site) for p in site.rglob("*")) == before


def test_pruning_never_deletes_a_protected_folder(flat, tmp_path):
    site = tmp_path / "site"
    for _ in range(3):
        publish_bundle(flat, site, "obj", keep=3)
    root = site / "_versions" / "obj"
    removed = site_module._prune(root, 1, "v0003", [(root / "v0001").resolve()])
    assert removed == ["v0002"] and (root / "v0001").is_dir()
    os.symlink(flat, root / "v0009")  # a link among the versions is never followed nor removed
    assert site_module._prune(root, 1, "v0003", []) == ["v0001"]
    assert (root / "v0009").is_symlink() and (flat / "info.json").is_file()


@pytest.mark.parametrize("fresh", [True, False])
def test_a_failed_build_removes_what_it_made(flat, tmp_path, monkeypatch, fresh):
    site = tmp_path / "site"
    if not fresh:
        publish_bundle(flat, site, "first")
    before = sorted(p.relative_to(site) for p in site.rglob("*")) if not fresh else None

    def broken(folder):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(site_module, "copy_viewer", broken)
    with pytest.raises(SiteError, match="No space left"):
        publish_bundle(flat, site, "second")
    if fresh:
        assert not site.exists()
    else:
        assert sorted(p.relative_to(site) for p in site.rglob("*")) == before


def test_unnamed_files_are_noted_not_published(flat, tmp_path):
    (flat / "notes.txt").write_text("x")
    (flat / "sub").mkdir()
    os.symlink("/etc/hostname", flat / "sub" / "link")
    summary = check_bundle(flat)
    assert summary.skipped == ["notes.txt", "sub/link"]
    assert any(n.startswith("not published: 2 files") for n in summary.notes)
    result = publish_bundle(flat, tmp_path / "site", "obj")
    assert not {"notes.txt", "sub/link"} & set(result.manifest["files"])


def test_plane_renamed_from_png_is_refused(flat):
    Image.fromarray(np.zeros((120, 160, 3), np.uint8)).save(flat / "plane_1.jpg", format="PNG")
    with pytest.raises(BundleCheckError, match=r"plane_1\.jpg: plane image is not a JPEG"):
        check_bundle(flat)
