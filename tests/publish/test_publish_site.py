"""publish_bundle: the site layout, manifests, versions, the index page, thumbnails, atomic swaps."""

from __future__ import annotations

import json
import os
import shutil
import threading

import numpy as np
import pytest
from PIL import Image

from encode.bundle import read_bundle
from encode.render import render, to_uint8
from publish.bundle import check_bundle
from publish.errors import BundleCheckError, SiteError
from publish.manifest import read_manifest, sha256_file, verify_manifest
from publish.preview import THUMBNAIL_LIGHT, relight, render_preview
from publish.site import publish_bundle
from publish.siteindex import list_objects


def test_publication_layout_and_manifest(bundle_factory, tmp_path):
    bundle = bundle_factory("rbf", "mycc", (6, 3, 3))
    site = tmp_path / "site"
    meta = {"object": "Bronze coin", "license": "CC0", "date": "2024-02-01"}
    result = publish_bundle(bundle, site, "coin", title="A coin", metadata=meta)
    assert result.version == "v0001" and not result.tiled
    assert os.readlink(site / "coin") == "_versions/coin/v0001"
    names = {p.name for p in (site / "coin").iterdir()}
    assert {"info.json", "plane_0.jpg", "plane_3.jpg", "index.html", "viewer.js", "viewer.css", "rti-weights.js",
            "rti-layout.js", "rti-renderer.js", "rti-input.js", "rti-panel.js", "metadata.json", "thumbnail.jpg", "manifest.json"} <= names
    manifest = read_manifest(site / "coin")
    assert manifest["object"] == "coin" and manifest["version"] == "v0001" and manifest["layout"] == "image"
    assert set(manifest["files"]) == names - {"manifest.json"}
    assert manifest["files"]["plane_2.jpg"]["sha256"] == sha256_file(bundle / "plane_2.jpg")
    assert (site / "coin" / "info.json").read_bytes() == (bundle / "info.json").read_bytes()
    assert verify_manifest(site / "coin") == []
    assert json.loads((site / "coin" / "metadata.json").read_text()) == {
        "title": "A coin", "object": "Bronze coin", "capture_date": "2024-02-01", "licence": "CC0"}
    (site / "coin" / "plane_1.jpg").write_bytes(b"tampered")
    assert verify_manifest(site / "coin") == ["plane_1.jpg: changed"]


def test_versions_are_kept_and_pruned(bundle_factory, tmp_path):
    site = tmp_path / "site"
    a, b = bundle_factory("ptm", "rgb", 9), bundle_factory("hsh", "rgb", 12)
    results = [publish_bundle(a if i % 2 else b, site, "obj", keep=2) for i in range(4)]
    assert [r.version for r in results] == ["v0001", "v0002", "v0003", "v0004"]
    assert results[2].removed == ["v0001"] and results[3].removed == ["v0002"]
    assert sorted(p.name for p in (site / "_versions" / "obj").iterdir() if not p.name.startswith(".")) == ["v0003", "v0004"]
    assert read_manifest(site / "obj")["type"] == "ptm"


def test_bad_input_changes_nothing(bundle_factory, tmp_path):
    site = tmp_path / "site"
    good = bundle_factory("ptm", "rgb", 9)
    with pytest.raises(ValueError, match="object_id"):
        publish_bundle(good, site, "../evil")
    with pytest.raises(ValueError, match="reserved"):
        publish_bundle(good, site, "index.html")
    with pytest.raises(ValueError, match="keep"):
        publish_bundle(good, site, "x", keep=0)
    broken = tmp_path / "broken"
    shutil.copytree(good, broken)
    (broken / "plane_1.jpg").unlink()
    with pytest.raises(BundleCheckError, match=r"plane_1\.jpg: missing plane image"):
        publish_bundle(broken, site, "x")
    assert not site.exists()
    site.mkdir()
    (site / "taken").mkdir()
    with pytest.raises(SiteError, match="is not an rtiflow publication"):
        publish_bundle(good, site, "taken")
    assert sorted(p.name for p in site.iterdir()) == ["taken"]


def test_legacy_basis_is_published_inline(bundle_factory, tmp_path):
    source = tmp_path / "legacy"
    shutil.copytree(bundle_factory("bilinear", "mrgb", 9), source)
    info = json.loads((source / "info.json").read_text())
    (source / "materials.bin").write_bytes(bytes(info.pop("basis")))
    (source / "info.json").write_text(json.dumps(info))
    result = publish_bundle(source, tmp_path / "site", "legacy")
    published = json.loads((result.version_dir / "info.json").read_text())
    assert len(published["basis"]) == 10 * 64 * 3
    np.testing.assert_array_equal(read_bundle(result.version_dir).info.basis, read_bundle(source).info.basis)


def test_large_images_are_tiled_automatically(bundle_factory, tmp_path):
    wide = bundle_factory("ptm", "rgb", 9, width=4100, height=40)
    result = publish_bundle(wide, tmp_path / "site", "wide")
    assert result.tiled and (result.version_dir / "plane_2.dzi").is_file()
    assert not (result.version_dir / "plane_2.jpg").exists()
    assert check_bundle(result.version_dir).layout == "deepzoom"
    assert result.manifest["layout"] == "deepzoom" and result.manifest["tile_size"] == 256
    assert verify_manifest(result.version_dir) == []
    assert not publish_bundle(bundle_factory("ptm", "rgb", 9), tmp_path / "site", "small").tiled


def test_leftovers_of_killed_publications_are_removed(bundle_factory, tmp_path):
    site = tmp_path / "site"
    publish_bundle(bundle_factory("ptm", "rgb", 9), site, "obj")
    (site / "_versions" / "obj" / ".tmp-dead").mkdir()
    (site / "_versions" / "obj" / ".tmp-dead" / "info.json").write_text("{")
    os.symlink("_versions/obj/v0001", site / ".obj.link-dead")
    publish_bundle(bundle_factory("ptm", "rgb", 9), site, "obj")
    assert not (site / "_versions" / "obj" / ".tmp-dead").exists()
    assert not os.path.lexists(site / ".obj.link-dead")


def test_site_index_lists_objects_with_escaped_text(bundle_factory, tmp_path):
    site = tmp_path / "site"
    publish_bundle(bundle_factory("ptm", "rgb", 9), site, "b-obj", title='Zed <i>"quoted"</i> & co')
    publish_bundle(bundle_factory("hsh", "rgb", 12), site, "a-obj", metadata={"title": "Alpha", "institution": "Museum <x>"})
    objects = list_objects(site)
    assert [o["id"] for o in objects] == ["a-obj", "b-obj"]
    page = (site / "index.html").read_text()
    assert "Zed &lt;i&gt;&quot;quoted&quot;&lt;/i&gt; &amp; co" in page and "<i>" not in page
    assert "Museum &lt;x&gt;" in page
    assert 'href="a-obj/"' in page and 'src="a-obj/thumbnail.jpg"' in page and "2 objects" in page
    assert (site / "site.css").is_file()


def test_thumbnail_is_a_small_render_under_a_raking_light(bundle_factory, tmp_path):
    bundle = bundle_factory("bilinear", "mycc", (10, 4, 4))
    result = publish_bundle(bundle, tmp_path / "site", "thumb")
    with Image.open(result.version_dir / "thumbnail.jpg") as image:
        assert image.size == (160, 120) and image.mode == "RGB"
        thumb = np.asarray(image).astype(float)
    ref = to_uint8(render(read_bundle(bundle), THUMBNAIL_LIGHT)).astype(float)
    assert np.abs(thumb - ref).mean() < 3  # JPEG of the render
    given = np.zeros((30, 40, 3), np.uint8)
    result = publish_bundle(bundle, tmp_path / "site", "thumb", thumbnail=given)
    assert result.manifest["thumbnail_size"] == [40, 30]


def test_preview_matches_the_reference_renderer(bundle_case, bundle_factory):
    kind, space, planes = bundle_case
    folder = bundle_factory(kind, space, planes)
    summary, bundle = check_bundle(folder), read_bundle(folder)
    for light in [(0, 0, 1), (0.5, 0.3, 0.8), (-0.7, -0.1, 0.5)]:
        ours = relight(summary.info, bundle.planes, light).astype(int)
        ref = to_uint8(render(bundle, light)).astype(int)
        assert np.abs(ours - ref).max() <= 1, (kind, space, light)
    assert render_preview(summary, max_side=40).shape == (30, 40, 3)


def test_readers_see_only_complete_versions_while_publishing(bundle_factory, tmp_path):
    site = tmp_path / "site"
    bundles = [bundle_factory("ptm", "rgb", 9), bundle_factory("ptm", "rgb", 18)]
    publish_bundle(bundles[0], site, "live", keep=50)
    seen, problems, stop = set(), [], threading.Event()

    def reader():
        while not stop.is_set():
            try:
                manifest = json.loads((site / "live" / "manifest.json").read_text())
                folder = site / "_versions" / "live" / manifest["version"]
                bad = verify_manifest(folder)
                if bad:
                    problems.append((manifest["version"], bad))
                seen.add(manifest["version"])
            except (OSError, ValueError) as exc:
                problems.append(repr(exc))

    thread = threading.Thread(target=reader)
    thread.start()
    try:
        for i in range(12):
            publish_bundle(bundles[i % 2], site, "live", keep=50)
    finally:
        stop.set()
        thread.join()
    assert problems == []
    assert len(seen) >= 3
