"""Hostile inputs for ``rtiflow publish`` and ``rtiflow serve`` (see ``conftest.py`` of this folder).

A refusal owes its user exit code 2, one error line naming the file or option at fault, and
nothing written, replaced or left behind in the site or the bundle. What publish must never do
whatever its input: put a byte of a file outside the bundle into the public site (through a
symbolic link anywhere in the bundle), publish a file that is not what its name says, or delete
one of its own inputs. The server answers every Range header (416 when it cannot serve it) and
never serves a byte from outside the site.
"""

from __future__ import annotations

import http.client
import io
import json
import os
import shutil
import socket
import stat
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from hostile_checks import assert_refused, assert_unchanged, leftovers, tree
from publish.manifest import verify_manifest
from publish.server import serve_site
from publish.tiles import tile_image_file, write_pyramid

SECRET_TEXT = b"root:x:0:0:secret outside the bundle:/root:/bin/bash\n"


# --------------------------------------------------------------------------------------- inputs

@pytest.fixture
def secret(tmp_path) -> dict[str, Path]:
    """Private files outside the bundle: a text file and a JPEG of a plane's size (32x24)."""
    folder = tmp_path / "private"
    folder.mkdir()
    (folder / "passwd").write_bytes(SECRET_TEXT)
    rng = np.random.default_rng(7)
    Image.fromarray(rng.integers(0, 256, (24, 32, 3), dtype=np.uint8)).save(folder / "photo.jpg", quality=95)
    Image.fromarray(rng.integers(0, 256, (12, 16, 3), dtype=np.uint8)).save(folder / "tile.jpg", quality=95)
    return {"text": folder / "passwd", "jpeg": folder / "photo.jpg", "tile": folder / "tile.jpg"}


@pytest.fixture
def site(tmp_path) -> Path:
    """The site folder (not created yet)."""
    return tmp_path / "site"


@pytest.fixture
def tiled(bundle, tmp_path) -> Path:
    """The bundle as DeepZoom pyramids of 16 px tiles: plane_N.dzi + plane_N_files/{0,1}/."""
    folder = tmp_path / "tiled"
    folder.mkdir()
    shutil.copy(bundle / "info.json", folder / "info.json")
    for plane in sorted(bundle.glob("plane_*.jpg")):
        tile_image_file(plane, folder, plane.stem, tile_size=16)
    return folder


def publish(cli, bundle, site, *options, object_id="coin"):
    return cli("publish", bundle, site, "--id", object_id, *options)


def refused(cli, argv, names, roots, *, command="publish"):
    """Run ``rtiflow ARGV``; assert the refusal and that nothing below ``roots`` changed."""
    roots = [Path(r) for r in roots]
    existed = {r: r.exists() or r.is_symlink() for r in roots}
    before = {r: tree(r) for r in roots}
    result = cli(*argv)
    line = assert_refused(result, *[str(n) for n in names], command=command)
    for root in roots:
        if not existed[root]:
            assert not os.path.lexists(root), f"{root} was created"
            continue
        if root.is_dir():
            assert_unchanged(before[root], root)
            assert leftovers(root) == []
    return line


def site_files(site: Path) -> dict[str, bytes]:
    """Every regular file the site serves, by path relative to the site (links followed inside)."""
    out = {}
    for path in site.rglob("*"):
        if path.is_file():
            out[path.relative_to(site).as_posix()] = path.read_bytes()
    return out


def assert_not_leaked(site: Path, *secrets: Path) -> None:
    """No byte sequence of a secret in any site file, no secret name in any manifest."""
    contents = [s.read_bytes() for s in secrets]
    for rel, data in site_files(site).items():
        for secret in contents:
            assert secret not in data, f"{rel} holds the bytes of a private file"
    for manifest in site.rglob("manifest.json"):
        listed = json.loads(manifest.read_text())["files"]
        for secret in secrets:
            assert not any(secret.name in name for name in listed), (manifest, secret.name)


def published_ok(result, site: Path, object_id="coin") -> dict:
    assert result.code == 0, result.err
    manifest = json.loads((site / object_id / "manifest.json").read_text())
    assert verify_manifest(site / object_id) == []
    return manifest


def png_bytes(size=(32, 24)) -> bytes:
    buffer = io.BytesIO()
    Image.new("RGB", size, (10, 20, 30)).save(buffer, format="PNG")
    return buffer.getvalue()


def edit_info(bundle: Path, change) -> None:
    info = json.loads((bundle / "info.json").read_text())
    change(info)
    (bundle / "info.json").write_text(json.dumps(info))


# ------------------------------------------------------------------- symlinks: nothing leaks

@pytest.mark.parametrize("secret_kind", ["jpeg", "text"])
def test_plane_that_is_a_symlink_is_refused(cli, bundle, site, secret, secret_kind):
    """plane_0.jpg -> a private file: refused by name, whatever the target (an image or not)."""
    link = bundle / "plane_0.jpg"
    link.unlink()
    os.symlink(secret[secret_kind], link)
    line = refused(cli, ["publish", bundle, site, "--id", "coin"], [link], [bundle, site])
    assert "symbolic link" in line


@pytest.mark.parametrize("relative", [False, True])
def test_symlink_inside_the_bundle_is_refused_too(cli, bundle, site, relative):
    """Even a link to a plane of the same bundle: a bundle is published from regular files only."""
    link = bundle / "plane_1.jpg"
    link.unlink()
    os.symlink("plane_2.jpg" if relative else bundle / "plane_2.jpg", link)
    refused(cli, ["publish", bundle, site, "--id", "coin"], [link], [bundle, site])


def test_info_json_that_is_a_symlink_is_refused(cli, bundle, site, tmp_path):
    outside = tmp_path / "elsewhere.json"
    shutil.move(bundle / "info.json", outside)
    os.symlink(outside, bundle / "info.json")
    refused(cli, ["publish", bundle, site, "--id", "coin"], [bundle / "info.json"], [bundle, site])


def test_normals_that_are_a_symlink_are_refused(cli, bundle, site, secret):
    os.symlink(secret["jpeg"], bundle / "normals.jpg")
    refused(cli, ["publish", bundle, site, "--id", "coin"], [bundle / "normals.jpg"], [bundle, site])


@pytest.mark.parametrize(
    "where",
    ["plane_0_files/1/0_0.jpg", "plane_1_files/0/0_0.jpg", "plane_0.dzi", "plane_2_files/1", "plane_2_files"],
)
def test_pyramid_part_that_is_a_symlink_is_refused(cli, tiled, site, secret, tmp_path, where):
    """A tile, a descriptor, a level folder or a whole _files folder replaced by a link."""
    target = tiled / where
    if target.is_dir():
        outside = tmp_path / "outside-copy"
        shutil.move(target, outside)  # the same tiles, but outside the bundle
        os.symlink(outside, target)
    else:
        saved = tmp_path / "saved"
        shutil.move(target, saved)
        os.symlink(secret["tile"] if where.endswith(".jpg") else saved, target)
    line = refused(cli, ["publish", tiled, site, "--id", "coin"], [target], [tiled, site])
    assert "symbolic link" in line


@pytest.mark.parametrize("where", ["plane_0_files/1/7_7.jpg", "plane_0_files/secret.txt", "plane_0_files/9",
                                   "notes.txt", "plane_9.jpg"])
def test_extra_symlinks_are_never_published(cli, tiled, site, secret, tmp_path, where):
    """A link the format does not name is left out, with one note: the site holds none of it."""
    target = tiled / where
    if where.endswith("/9"):
        os.symlink(secret["text"].parent, target)  # a whole private folder
    else:
        os.symlink(secret["tile"] if where.endswith(".jpg") else secret["text"], target)
    result = publish(cli, tiled, site)
    manifest = published_ok(result, site)
    assert not any(where in name for name in manifest["files"])
    assert_not_leaked(site, secret["text"], secret["tile"], secret["jpeg"])
    notes = [line for line in result.out.splitlines() if line.startswith("note: not published")]
    assert len(notes) == 1 and "1 file" in notes[0], result.out


def test_extra_files_are_left_out_with_one_note(cli, bundle, site):
    """Notes, a stray plane and hidden files are not part of the bundle format: not published."""
    (bundle / "notes.txt").write_text("internal notes")
    (bundle / ".DS_Store").write_bytes(b"\0\1")
    shutil.copy(bundle / "plane_0.jpg", bundle / "plane_9.jpg")
    (bundle / "raw").mkdir()
    (bundle / "raw" / "led-001.dng").write_bytes(b"II*\0")
    result = publish(cli, bundle, site)
    manifest = published_ok(result, site)
    for name in ("notes.txt", ".DS_Store", "plane_9.jpg", "raw/led-001.dng"):
        assert name not in manifest["files"]
    notes = [line for line in result.out.splitlines() if line.startswith("note: not published")]
    assert len(notes) == 1 and "4 files" in notes[0], result.out


def test_a_bundle_folder_given_as_a_link_is_followed(cli, bundle, site, tmp_path):
    """The operator's own argument may be a link (encoded/latest -> ptm): that is no leak."""
    link = tmp_path / "latest"
    os.symlink(bundle, link)
    manifest = published_ok(publish(cli, link, site), site)
    assert manifest["files"]["plane_0.jpg"]["bytes"] == (bundle / "plane_0.jpg").stat().st_size


def test_tiled_bundle_is_published_with_exactly_its_tiles(cli, tiled, site):
    manifest = published_ok(publish(cli, tiled, site), site)
    ours = {p.relative_to(tiled).as_posix() for p in tiled.rglob("*") if p.is_file() and p.name != "info.json"}
    published = {n for n in manifest["files"] if n.startswith("plane_")}
    assert published == ours
    assert manifest["layout"] == "deepzoom" and manifest["tile_size"] == 16


# -------------------------------------------------------------- files that are not what they say

@pytest.mark.parametrize(
    ("where", "data", "problem"),
    [
        ("plane_1.jpg", "png", "not a JPEG"),  # a decodable PNG named .jpg
        ("plane_1.jpg", b"GIF89a" + b"\0" * 64, "not a JPEG"),
        ("plane_1.jpg", "truncated", "cannot decode"),
        ("plane_1.jpg", b"", "not a JPEG"),
        ("info.json", b"\xff\xfe{\0}\0", "not UTF-8"),
        ("info.json", b'{"width": 1' + b"0" * 5000 + b"}", "digits"),
        ("info.json", b"[" * 50000 + b"]" * 50000, "nested"),
        ("info.json", b"[1, 2]", "JSON object"),
        ("info.json", "duplicate", "appears twice"),
        ("info.json", "nan", "NaN"),
    ],
    ids=["png-as-jpg", "gif-as-jpg", "truncated", "empty", "info-utf16", "info-huge-int", "info-deep",
         "info-list", "info-duplicate-key", "info-nan"],
)
def test_file_that_is_not_what_its_name_says(cli, bundle, site, where, data, problem):
    target = bundle / where
    if data == "png":
        data = png_bytes()
    elif data == "truncated":
        data = target.read_bytes()[: target.stat().st_size // 2]
    elif data == "duplicate":
        data = target.read_bytes().replace(b'"type":"ptm"', b'"type":"ptm", "type":"hsh"', 1)
        assert data.count(b'"type"') == 2
    elif data == "nan":
        data = target.read_bytes().replace(b'"width": 32', b'"width": NaN', 1)
    target.write_bytes(data)
    line = refused(cli, ["publish", bundle, site, "--id", "coin"], [target], [bundle, site])
    assert problem in line


@pytest.mark.parametrize("what", ["png-tile", "dzi-not-xml", "dzi-entities", "dzi-format", "dzi-geometry"])
def test_pyramid_that_is_not_what_it_says(cli, tiled, site, what):
    if what == "png-tile":
        target = tiled / "plane_1_files" / "1" / "1_0.jpg"
        target.write_bytes(png_bytes((16, 12)))
    elif what == "dzi-not-xml":
        target = tiled / "plane_0.dzi"
        target.write_text('{"Image": {"TileSize": 16}}')
    elif what == "dzi-entities":
        target = tiled / "plane_0.dzi"
        laughs = '<!DOCTYPE Image [<!ENTITY a "aaaaaaaaaa"><!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;">]>'
        target.write_text(laughs + target.read_text().split("?>", 1)[1].replace('Format="jpg"', 'Format="&b;"'))
    elif what == "dzi-format":  # tiles renamed to a format nothing checks
        target = tiled / "plane_2.dzi"
        target.write_text(target.read_text().replace('Format="jpg"', 'Format="svg"'))
        for tile in (tiled / "plane_2_files").rglob("*.jpg"):
            tile.rename(tile.with_suffix(".svg"))
    else:  # plane_1 tiled with another tile size: the viewer reads every plane with plane_0's
        target = tiled / "plane_1.dzi"
        shutil.rmtree(tiled / "plane_1_files")
        target.unlink()
        write_pyramid(Image.new("RGB", (32, 24)), tiled, "plane_1", tile_size=8)
    refused(cli, ["publish", tiled, site, "--id", "coin"], [target], [tiled, site])


@pytest.mark.parametrize("kind", ["missing", "folder", "fifo"])
def test_plane_that_is_missing_or_not_a_file(cli, bundle, site, kind):
    target = bundle / "plane_2.jpg"
    target.unlink()
    before = tree(bundle)
    if kind == "folder":
        target.mkdir()
    elif kind == "fifo":
        os.mkfifo(target)  # opening it for reading would wait for a writer: it must not be opened
    refused(cli, ["publish", bundle, site, "--id", "coin"], [target], [site])
    if kind == "fifo":
        assert stat.S_ISFIFO(os.lstat(target).st_mode)
        target.unlink()  # tree() itself would block reading it
    elif kind == "folder":
        target.rmdir()
    assert_unchanged(before, bundle)


def test_info_json_claiming_more_planes_than_there_are(cli, bundle, site):
    (bundle / "plane_5.jpg").unlink()
    refused(cli, ["publish", bundle, site, "--id", "coin"], [bundle / "plane_5.jpg"], [bundle, site])


def test_info_json_claiming_another_size(cli, bundle, site):
    edit_info(bundle, lambda info: info.update(width=64))
    line = refused(cli, ["publish", bundle, site, "--id", "coin"], [bundle / "plane_0.jpg"], [bundle, site])
    assert "32x24" in line and "64x24" in line


def test_info_json_claiming_fewer_planes_publishes_only_those(cli, bundle, site):
    """nplanes 9 (3 JPEGs) in a folder of 6: the 3 it names are published, the rest noted."""
    def nine(info):
        info["nplanes"] = 9
        for key in ("scale", "bias"):
            info["materials"][0][key] = info["materials"][0][key][:9]

    edit_info(bundle, nine)
    result = publish(cli, bundle, site)
    manifest = published_ok(result, site)
    assert sorted(n for n in manifest["files"] if n.startswith("plane_")) == ["plane_0.jpg", "plane_1.jpg", "plane_2.jpg"]
    assert manifest["nplanes"] == 9
    assert any(line.startswith("note: not published: 3 files") for line in result.out.splitlines()), result.out


def test_bundle_that_is_a_file_or_missing(cli, bundle, site, tmp_path):
    afile = tmp_path / "bundle.zip"
    afile.write_bytes(b"PK\3\4")
    refused(cli, ["publish", afile, site, "--id", "coin"], [afile], [site, afile.parent / "site"])
    refused(cli, ["publish", tmp_path / "nope", site, "--id", "coin"], [tmp_path / "nope"], [site])


# ------------------------------------------------------------------------------ options: --id

@pytest.mark.parametrize(
    "object_id",
    ["../x", "", ".", "..", "a/b", "a\\b", "x" * 101, "x" * 20000, "coin\udcff", "coin\n", "co\x00in",
     "-coin", "index.html", "_versions", ".hidden", "coin ", " coin"],
    ids=["dotdot", "empty", "dot", "dotdot-alone", "slash", "backslash", "101-chars", "20000-chars",
         "non-utf8", "newline", "nul", "dash", "reserved", "versions", "hidden", "trailing-space", "leading-space"],
)
def test_bad_object_ids_are_refused(cli, bundle, site, object_id):
    argv = ["publish", bundle, site, f"--id={object_id}"]
    line = refused(cli, argv, ["--id"], [bundle, site])
    assert len(line) < 400  # an overlong id is not echoed whole


# --------------------------------------------------------------------------- options: --title

@pytest.mark.parametrize(
    ("title", "problem"),
    [("x" * 20000, "longer than"), ("Coin\udcff", "UTF-8"), ("Coin\x1b[2J", "control character"),
     ("Coin\nSecond line", "control character"), ("Coin\x00", "control character"), ("", "empty"),
     ("   ", "empty")],
    ids=["20000-chars", "non-utf8", "escape", "newline", "nul", "empty", "blank"],
)
def test_bad_titles_are_refused(cli, bundle, site, title, problem):
    line = refused(cli, ["publish", bundle, site, "--id", "coin", f"--title={title}"], ["--title"], [bundle, site])
    assert problem in line and len(line) < 400


def test_the_title_follows_one_rule_from_the_option_and_the_file(cli, bundle, site, tmp_path):
    """The same long title is refused from --title and from the metadata file, and a title at
    the limit is accepted from both."""
    meta = tmp_path / "meta.json"
    for length, accepted in ((500, True), (501, False)):
        title = "t" * length
        meta.write_text(json.dumps({"title": title}))
        by_option = publish(cli, bundle, site, f"--title={title}")
        by_file = publish(cli, bundle, site, "--metadata", meta)
        assert (by_option.code == 0) == accepted == (by_file.code == 0), (length, by_option.err, by_file.err)
        if not accepted:
            assert_refused(by_option, "--title", command="publish")
            assert_refused(by_file, str(meta), "'title'", command="publish")


def test_non_utf8_title_leaves_no_empty_folder_behind(cli, bundle, site):
    """The title as sys.argv holds undecodable bytes (surrogateescape): one line, no _versions/coin."""
    title = os.fsdecode(b"Caf\xe9 coin")
    assert "\udce9" in title
    refused(cli, ["publish", bundle, site, "--id", "coin", "--title", title], ["--title"], [bundle, site])
    assert not site.exists()


# ------------------------------------------------------------------------------ --metadata

@pytest.mark.parametrize(
    ("content", "problem"),
    [
        (b"{oops", "not valid JSON"),
        (b"[1, 2, 3]", "JSON object"),
        (b'"just text"', "JSON object"),
        (b'{"title": "Caf\xe9"}', "UTF-8"),
        (b'{"title": {"en": "Coin"}}', "'title'"),
        (b'{"title": "' + b"t" * 20000 + b'"}', "'title'"),
        (b'{"object": 1' + b"0" * 5000 + b"}", "digits"),
        (b'{"object": 1e999}', "1e999"),
        (b'{"object": NaN}', "NaN"),
        (b'{"object": 12345678901234567890}', "'object'"),
        (b'{"title": "a", "title": "b"}', "appears twice"),
        (b'{"license": "CC0", "licence": "CC BY"}', "same field"),
        (b'{"title": "bad \\udcff escape"}', "'title'"),
        (b'{"credit": "\\u001b[31mred"}', "'credit'"),
        (b'{"title": "two\\nlines"}', "'title'"),
        (b'{"bad key!": "x"}', "field name"),
        (b"[" * 50000 + b"]" * 50000, "nested"),
    ],
    ids=["malformed", "list", "string", "non-utf8", "nested-value", "long-title", "huge-int", "overflow", "nan",
         "int-beyond-2**53", "duplicate-key", "alias-twice", "lone-surrogate", "control-char", "newline-in-title",
         "bad-key", "deep"],
)
def test_bad_metadata_files_are_refused(cli, bundle, site, tmp_path, content, problem):
    meta = tmp_path / "meta.json"
    meta.write_bytes(content)
    line = refused(cli, ["publish", bundle, site, "--id", "coin", "--metadata", meta], [meta], [bundle, site])
    assert problem in line and len(line) < 600


def test_huge_metadata_file_is_refused(cli, bundle, site, tmp_path):
    """2 MiB of short fields: refused for its size before it is parsed."""
    meta = tmp_path / "meta.json"
    meta.write_text(json.dumps({f"field_{i}": "x" * 10 for i in range(100_000)}))
    assert meta.stat().st_size > 1 << 21
    refused(cli, ["publish", bundle, site, "--id", "coin", "--metadata", meta], [meta], [bundle, site])


@pytest.mark.parametrize("kind", ["folder", "fifo", "missing"])
def test_metadata_that_is_not_a_file(cli, bundle, site, tmp_path, kind):
    meta = tmp_path / "meta.json"
    if kind == "folder":
        meta.mkdir()
    elif kind == "fifo":
        os.mkfifo(meta)  # reading it would wait forever for a writer
    refused(cli, ["publish", bundle, site, "--id", "coin", "--metadata", meta], [meta], [bundle, site])


def test_good_metadata_is_published_as_text(cli, bundle, site, tmp_path):
    meta = tmp_path / "meta.json"
    meta.write_text(json.dumps({"title": "Stater", "license": "CC0", "date": 2024, "description": "two\nlines"}))
    published_ok(publish(cli, bundle, site, "--metadata", meta), site)
    assert json.loads((site / "coin" / "metadata.json").read_text()) == {
        "title": "Stater", "capture_date": "2024", "licence": "CC0", "description": "two\nlines"}


# ---------------------------------------------------------------------------- numbers

@pytest.mark.parametrize(
    ("option", "value"),
    [("--keep", "0"), ("--keep", "-1"), ("--keep", "1" + "0" * 30), ("--keep", "1" + "0" * 5000), ("--keep", "two"),
     ("--tile-size", "8"), ("--tile-size", "1" + "0" * 30), ("--tile-size", "1e3")],
    ids=["keep-0", "keep-negative", "keep-huge", "keep-5000-digits", "keep-word", "tile-small", "tile-huge", "tile-float"],
)
def test_bad_numbers_are_refused(cli, bundle, site, option, value):
    line = refused(cli, ["publish", bundle, site, "--id", "coin", f"{option}={value}"], [option], [bundle, site])
    assert len(line) < 400


# ------------------------------------------------------------------------- the site folder

def test_site_that_is_a_file(cli, bundle, tmp_path):
    afile = tmp_path / "site.txt"
    afile.write_text("not a site")
    refused(cli, ["publish", bundle, afile, "--id", "coin"], [afile], [bundle, tmp_path / "site.txt"])
    assert afile.read_text() == "not a site"
    inside = afile / "site"
    refused(cli, ["publish", bundle, inside, "--id", "coin"], [afile], [bundle])


def test_site_whose_versions_folder_is_a_link(cli, bundle, site, tmp_path):
    """SITE/_versions -> elsewhere would make publish write (and prune) outside the site."""
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    site.mkdir()
    os.symlink(elsewhere, site / "_versions")
    refused(cli, ["publish", bundle, site, "--id", "coin"], [site / "_versions"], [bundle, site, elsewhere])


def test_foreign_folder_in_the_way(cli, bundle, site):
    (site / "coin").mkdir(parents=True)
    (site / "coin" / "keep-me.txt").write_text("mine")
    refused(cli, ["publish", bundle, site, "--id", "coin"], [site / "coin"], [bundle, site])


# ----------------------------------------------------------- inputs inside the site: no loss

@pytest.fixture
def live_site(cli, bundle, site) -> Path:
    """A site where ``coin`` has been published once (v0001)."""
    assert publish(cli, bundle, site).code == 0
    return site


@pytest.mark.parametrize("which", ["version", "link", "versions-folder", "site-itself", "other-object"])
def test_bundle_inside_the_site_is_refused(cli, live_site, bundle, which):
    """Republishing SITE/_versions/coin/v0001 with --keep 1 used to prune the bundle it read."""
    site = live_site
    if which == "other-object":
        shutil.copytree(bundle, site / "_versions" / "spare")
    source = {"version": site / "_versions" / "coin" / "v0001", "link": site / "coin",
              "versions-folder": site / "_versions", "site-itself": site,
              "other-object": site / "_versions" / "spare"}[which]
    line = refused(cli, ["publish", source, site, "--id", "coin", "--keep", "1"], [source, site], [site, bundle])
    assert "inside" in line


@pytest.mark.parametrize("which", ["inside", "same"])
def test_site_inside_the_bundle_is_refused(cli, bundle, which):
    target = bundle / "site" if which == "inside" else bundle
    refused(cli, ["publish", bundle, target, "--id", "coin"], [bundle], [bundle])


def test_metadata_inside_the_site_is_refused(cli, live_site, bundle, tmp_path):
    meta = live_site / "_versions" / "coin" / "v0001" / "metadata.json"
    refused(cli, ["publish", bundle, live_site, "--id", "coin", "--keep", "1", "--metadata", meta],
            [meta], [live_site, bundle])


def test_pruning_keeps_only_site_versions(cli, live_site, bundle):
    """Tolerant: publishing from outside with --keep 1 prunes v0001 and leaves the bundle whole."""
    before = tree(bundle)
    result = publish(cli, bundle, live_site, "--keep", "1")
    published_ok(result, live_site)
    assert "removed old versions: v0001" in result.out
    assert sorted(p.name for p in (live_site / "_versions" / "coin").iterdir() if not p.name.startswith(".")) == ["v0002"]
    assert_unchanged(before, bundle)
    assert leftovers(live_site) == []


# -------------------------------------------------------------------------------- serve

@pytest.fixture
def served(cli, bundle, site, secret):
    """The published site on 127.0.0.1: ``(port, size of coin/info.json, its bytes)``."""
    assert publish(cli, bundle, site).code == 0
    (site / "_versions" / "coin" / ".tmp-dead").mkdir()
    (site / "_versions" / "coin" / ".tmp-dead" / "x.txt").write_bytes(SECRET_TEXT)
    os.symlink(secret["text"], site / "coin" / "leak.txt")  # planted in a version: outside, refused
    data = (site / "coin" / "info.json").read_bytes()
    with serve_site(site) as (server, _url):
        yield server.server_address[1], len(data), data


def raw(port, target, headers=""):
    """One raw request (nothing normalised on the way); (status, headers, body)."""
    with socket.create_connection(("127.0.0.1", port), timeout=10) as sock:
        sock.sendall(f"GET {target} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n{headers}\r\n".encode("latin-1"))
        data = b""
        while chunk := sock.recv(65536):
            data += chunk
    assert data, f"the server dropped the connection for {target!r} {headers[:80]!r}"
    head, _, body = data.partition(b"\r\n\r\n")
    lines = head.decode("latin-1").split("\r\n")
    fields = dict(line.split(": ", 1) for line in lines[1:])
    return int(lines[0].split()[1]), fields, body


@pytest.mark.parametrize(
    "header",
    ["bytes=" + "9" * 5000 + "-", "bytes=0-" + "9" * 5000, "bytes=-" + "9" * 5000, "bytes=" + "0" * 3000 + "1-" + "9" * 3000,
     "bytes=99999999999999999999-", "bytes=5-2", "bytes=abc", "bytes=", "bytes=--5", "bytes=1-2-3",
     "bytes=0-1,x", "bytes=100000-", "bytes=-0", "bytes 0-5"],
    ids=["first-5000", "last-5000", "suffix-5000", "zeros-3000", "beyond-off_t", "reversed", "letters", "empty",
         "double-dash", "three-parts", "multi-bad", "beyond-size", "suffix-0", "no-equals"],
)
def test_range_that_cannot_be_served_gets_416(served, header):
    port, size, data = served
    status, fields, body = raw(port, "/coin/info.json", f"Range: {header}\r\n")
    assert status == 416, (header[:40], status)
    assert fields["Content-Range"] == f"bytes */{size}"
    assert data not in body


@pytest.mark.parametrize(("header", "status", "span"),
                         [("bytes=0-9", 206, (0, 9)), ("bytes=-5", 206, None), ("items=0-5", 200, None),
                          ("bytes=0-1,4-5", 200, None), ("bytes=3-999999", 206, None)])
def test_range_that_can_be_served(served, header, status, span):
    port, size, data = served
    got, fields, body = raw(port, "/coin/info.json", f"Range: {header}\r\n")
    assert got == status
    if header == "bytes=-5":
        assert body == data[-5:] and fields["Content-Range"] == f"bytes {size - 5}-{size - 1}/{size}"
    elif header == "bytes=3-999999":
        assert body == data[3:]
    elif span:
        assert body == data[span[0]: span[1] + 1]
    else:
        assert body == data


def test_keep_alive_survives_a_huge_range(served):
    port, size, data = served
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    conn.request("GET", "/coin/info.json", headers={"Range": "bytes=" + "7" * 4000 + "-"})
    reply = conn.getresponse()
    reply.read()
    assert reply.status == 416
    conn.request("GET", "/coin/info.json")
    reply = conn.getresponse()
    assert reply.status == 200 and reply.read() == data
    conn.close()


@pytest.mark.parametrize(
    "target",
    ["/../private/passwd", "/coin/../../private/passwd", "/%2e%2e/private/passwd", "/coin/%2e%2e%2f%2e%2e%2fprivate/passwd",
     "/coin/..%5c..%5cprivate%5cpasswd", "//etc/passwd", "/coin/leak.txt", "/_versions/.lock",
     "/_versions/coin/.tmp-dead/x.txt", "/coin/%00", "/coin/%ff", "private/passwd", "/" + "a/" * 5000, "/" + "b" * 3000 + "/x"],
    ids=["dotdot", "dotdot-inside", "encoded", "encoded-slashes", "backslashes", "double-slash", "planted-link",
         "lock", "temporary-folder", "nul", "bad-utf8", "no-slash", "very-long", "long-name"],
)
def test_paths_outside_the_site_are_refused(served, target):
    port, _, _ = served
    status, _, body = raw(port, target)
    assert 400 <= status < 500, (target[:60], status)
    assert SECRET_TEXT not in body


def test_serve_refusals_are_one_line(cli, tmp_path):
    afile = tmp_path / "site.txt"
    afile.write_text("x")
    refused(cli, ["serve", afile], [afile], [tmp_path], command="serve")
    refused(cli, ["serve", tmp_path / "nope"], [tmp_path / "nope"], [tmp_path], command="serve")
    refused(cli, ["serve", tmp_path, "--port", "70000"], ["--port"], [tmp_path], command="serve")
    line = refused(cli, ["serve", tmp_path, "--port", "9" * 5000], ["--port"], [tmp_path], command="serve")
    assert len(line) < 400
