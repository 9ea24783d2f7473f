"""Atomic publication of a bundle into a site folder.

Layout of a site::

    SITE/index.html, SITE/site.css       the object list (rebuilt atomically)
    SITE/<id>  ->  _versions/<id>/v0003  a relative symlink: the current version
    SITE/_versions/<id>/v0001 … v0003    complete versions (the newest ``keep`` are kept)
    SITE/_versions/<id>/.tmp-…           a version being built (hidden, never served)

A version folder holds the bundle (``info.json``, planes or DeepZoom pyramids, normals), the
viewer (``index.html``, scripts, styles), ``metadata.json``, ``thumbnail.jpg`` and
``manifest.json`` (sha256 of every other file).

Why a reader never sees half a publication: the new version is built in a hidden temporary
folder, flushed to disk, and renamed to its final name; only then is the ``SITE/<id>`` symlink
switched, by creating a temporary symlink and ``os.replace``-ing it over the old one. That
rename is atomic (rename(2)): every lookup of ``SITE/<id>/…`` resolves either through the old
link to the old, complete folder or through the new link to the new, complete folder. A process
killed at any moment leaves the old link (and so the old version) in place, or the new one;
leftovers (hidden temporary folders and links) are removed by the next publication. Old
versions are kept (``keep``), so a page that started loading one version can finish: the viewer
loads every file from the version folder named in the manifest it read first.

Examples
--------
>>> import json, tempfile
>>> tmp = Path(tempfile.mkdtemp())
>>> bundle = tmp / "bundle"
>>> bundle.mkdir()
>>> info = {"width": 8, "height": 6, "type": "ptm", "colorspace": "rgb", "nplanes": 9,
...         "materials": [{"scale": [1] * 9, "bias": [0] * 9}]}
>>> _ = (bundle / "info.json").write_text(json.dumps(info))
>>> for j in range(3):
...     Image.new("RGB", (8, 6), (120, 90, 60)).save(bundle / f"plane_{j}.jpg")
>>> result = publish_bundle(bundle, tmp / "site", "coin", title="A coin")
>>> result.version, os.readlink(tmp / "site" / "coin"), (tmp / "site" / "coin" / "index.html").is_file()
('v0001', '_versions/coin/v0001', True)
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import os
import re
import secrets
import shutil
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from PIL import Image

from formats.durable import fsync_path, fsync_tree
from publish._fs import locked
from publish.assets import copy_viewer
from publish.bundle import BundleSummary, check_bundle
from publish.errors import PublishError, SiteError
from publish.manifest import write_manifest
from publish.metadata import normalise_metadata
from publish.preview import render_preview
from publish.siteindex import VERSIONS_DIR, current_version, write_site_index
from publish.tiles import tile_image_file

__all__ = ["PublishResult", "publish_bundle", "validate_object_id", "TILE_THRESHOLD"]

#: Images with a side longer than this are published as DeepZoom pyramids by default.
TILE_THRESHOLD = 4096

#: Names of the site's own files, which no object may take.
RESERVED_NAMES = frozenset({"index.html", "site.css", "favicon.ico", "robots.txt"})
_OBJECT_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,99}$")
_VERSION = re.compile(r"^v(\d+)$")


@dataclass
class PublishResult:
    """What :func:`publish_bundle` did.

    Attributes
    ----------
    object_id : str
    object_dir : Path
        ``SITE/<id>``, the symlink readers use.
    version : str
        ``v0001``, ``v0002``, …
    version_dir : Path
        The folder the symlink now points to.
    manifest : dict
        The manifest written into it.
    tiled : bool
        The planes were published as DeepZoom pyramids.
    removed : list of str
        Old versions deleted to honour ``keep``.
    notes : list of str
        Remarks from the bundle check.
    """

    object_id: str
    object_dir: Path
    version: str
    version_dir: Path
    manifest: dict
    tiled: bool
    removed: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def validate_object_id(object_id) -> str:
    """Return ``object_id`` if it is a safe folder name for the site, else raise ValueError.

    Examples
    --------
    >>> validate_object_id("coin_2024.a")
    'coin_2024.a'
    """
    if isinstance(object_id, str) and object_id.lower() in RESERVED_NAMES:
        raise ValueError(f"object_id {object_id!r} is reserved for the site's own files")
    if not isinstance(object_id, str) or not _OBJECT_ID.match(object_id):
        raise ValueError(
            "object_id must start with a letter or digit and hold only letters, digits, '.', '_' and '-' "
            f"(at most 100 characters), got {object_id!r}"
        )
    return object_id


def _check_arguments(object_id, keep, tiles, tile_size, thumbnail, title, metadata) -> None:
    validate_object_id(object_id)
    if isinstance(keep, bool) or not isinstance(keep, int) or keep < 1:
        raise ValueError(f"keep must be an integer >= 1, got {keep!r}")
    if tiles not in (None, True, False):
        raise ValueError(f"tiles must be None (automatic), True or False, got {tiles!r}")
    if isinstance(tile_size, bool) or not isinstance(tile_size, int) or not 16 <= tile_size <= 4096:
        raise ValueError(f"tile_size must be an integer in 16..4096, got {tile_size!r}")
    if thumbnail is not None:
        array = np.asarray(thumbnail)
        if array.dtype != np.uint8 or array.ndim != 3 or array.shape[2] != 3 or min(array.shape[:2]) < 1:
            raise ValueError(f"thumbnail must be uint8 of shape (h, w, 3), got {array.dtype} {array.shape}")
    if title is not None and not isinstance(title, str):
        raise ValueError(f"title must be a string, got {title!r}")
    if metadata is not None and not isinstance(metadata, Mapping):
        raise ValueError(f"metadata must be a mapping of fields, got {type(metadata).__name__}")


def _check_site(site: Path, object_id: str) -> None:
    if site.exists() and not site.is_dir():
        raise SiteError(f"{site}: exists and is not a folder")
    link = site / object_id
    if os.path.lexists(link) and current_version(site, object_id) is None:
        raise SiteError(f"{link}: exists and is not an rtiflow publication; move it away first")


def _copy(source: Path, target: Path) -> None:
    shutil.copyfile(source, target)


def _copy_rasters(summary: BundleSummary, tmp: Path, tile: bool, tile_size: int, quality: int, progress) -> str | None:
    """Copy or tile the planes (and normals) into ``tmp``; return the published normals name."""
    names = list(summary.planes) + ([summary.normals] if summary.normals else [])
    normals = None
    for done, name in enumerate(names, start=1):
        source = summary.folder / name
        if name.endswith(".dzi"):  # already a pyramid: copy it as it is
            _copy(source, tmp / name)
            shutil.copytree(summary.folder / f"{name[:-4]}_files", tmp / f"{name[:-4]}_files")
            published = name
        elif tile:
            published = tile_image_file(source, tmp, Path(name).stem, tile_size=tile_size, quality=quality).name
        else:
            _copy(source, tmp / name)
            published = name
        if name == summary.normals:
            normals = published
        if progress is not None:
            progress(done, len(names))
    return normals


def _write_info(summary: BundleSummary, tmp: Path) -> None:
    if summary.basis_inlined:
        # Legacy bundle: OpenLIME and this viewer read the basis from info.json only.
        (tmp / "info.json").write_text(json.dumps(summary.info), encoding="utf-8")
    else:
        _copy(summary.folder / "info.json", tmp / "info.json")


def _write_thumbnail(summary: BundleSummary, tmp: Path, thumbnail) -> list[int]:
    image = np.asarray(thumbnail) if thumbnail is not None else render_preview(summary)
    picture = Image.fromarray(np.ascontiguousarray(image))
    picture.thumbnail((480, 480), Image.Resampling.LANCZOS)
    picture.save(tmp / "thumbnail.jpg", format="JPEG", quality=88, optimize=True)
    return list(picture.size)


def _versions(root: Path) -> list[tuple[int, str]]:
    out = []
    if root.is_dir():
        for entry in root.iterdir():
            match = _VERSION.match(entry.name)
            if match and entry.is_dir():
                out.append((int(match.group(1)), entry.name))
    return sorted(out)


def _remove_leftovers(site: Path, root: Path, object_id: str) -> None:
    """Delete what killed publications left behind (only hidden names we create)."""
    for entry in root.iterdir():
        if entry.name.startswith((".tmp-", ".trash-")):
            shutil.rmtree(entry, ignore_errors=True)
    for entry in site.iterdir():
        stale_link = entry.name.startswith(f".{object_id}.link-") and entry.is_symlink()
        stale_page = entry.name.startswith((".index.html.tmp-", ".site.css.tmp-")) and entry.is_file()
        if stale_link or stale_page:
            with contextlib.suppress(OSError):
                entry.unlink()


def _prune(root: Path, keep: int, current: str) -> list[str]:
    versions = [name for _, name in _versions(root)]
    kept = set(versions[-keep:]) | {current}
    removed = []
    for name in versions:
        if name in kept:
            continue
        trash = root / f".trash-{secrets.token_hex(4)}"
        os.rename(root / name, trash)  # atomic: the version disappears whole
        shutil.rmtree(trash, ignore_errors=True)
        removed.append(name)
    return removed


def publish_bundle(
    bundle_dir,
    site_dir,
    object_id: str,
    *,
    title: str | None = None,
    metadata: Mapping | None = None,
    keep: int = 3,
    tiles: bool | None = None,
    tile_size: int = 256,
    thumbnail=None,
    site_title: str = "Relightable images",
    progress: Callable[[int, int], None] | None = None,
) -> PublishResult:
    """Publish the bundle ``bundle_dir`` as ``SITE/<object_id>/``, atomically.

    Parameters
    ----------
    bundle_dir : str or Path
        A relight-format bundle (checked first with :func:`publish.bundle.check_bundle`).
    site_dir : str or Path
        The site folder (created if needed).
    object_id : str
        Folder name of the object in the site (letters, digits, ``._-``).
    title : str, optional
        Title shown by the viewer and the index (overrides ``metadata["title"]``; the id by
        default).
    metadata : mapping, optional
        Object, institution, licence, capture_date, … (see :mod:`publish.metadata`).
    keep : int, optional
        How many versions of the object to keep, the new one included.
    tiles : bool, optional
        DeepZoom pyramids for the planes: True, False, or automatic (None: when a side is
        longer than :data:`TILE_THRESHOLD`).
    tile_size : int, optional
        Tile side of the pyramids.
    thumbnail : ndarray of shape (h, w, 3), uint8, optional
        The picture for the index; rendered from the bundle under a raking light by default.
    site_title : str, optional
        Heading of the site index.
    progress : callable, optional
        ``progress(done, total)`` over the plane images copied or tiled.

    Returns
    -------
    PublishResult

    Raises
    ------
    ValueError
        For a bad argument, before anything is written.
    BundleCheckError
        If the bundle is incomplete or inconsistent (the message names the file).
    SiteError
        If the site cannot take the publication (a foreign folder in the way, a write fails).
    """
    _check_arguments(object_id, keep, tiles, tile_size, thumbnail, title, metadata)
    site = Path(site_dir)
    _check_site(site, object_id)
    summary = check_bundle(bundle_dir)
    meta = normalise_metadata(metadata or {}, source="metadata")
    if title:
        meta = {"title": title.strip(), **{k: v for k, v in meta.items() if k != "title"}}
    meta.setdefault("title", object_id)
    tile = summary.layout == "deepzoom" or (tiles if tiles is not None else max(summary.width, summary.height) > TILE_THRESHOLD)
    notes = list(summary.notes)
    if not tile and max(summary.width, summary.height) > 8192:
        notes.append("planes wider than 8192 px exceed many GPUs' texture limit; publish with tiles")
    quality = summary.info.get("quality", 95)
    quality = quality if isinstance(quality, int) and 1 <= quality <= 100 else 95

    try:
        root = site / VERSIONS_DIR / object_id
        root.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SiteError(f"{site}: cannot create the site folders: {exc}") from exc
    with locked(site / VERSIONS_DIR / ".lock"):
        _check_site(site, object_id)  # again, now that no other publication runs
        _remove_leftovers(site, root, object_id)
        existing = _versions(root)
        version = f"v{(existing[-1][0] + 1) if existing else 1:04d}"
        tmp = root / f".tmp-{secrets.token_hex(6)}"
        try:
            tmp.mkdir()
            _write_info(summary, tmp)
            normals = _copy_rasters(summary, tmp, tile, tile_size, quality, progress)
            copy_viewer(tmp)
            (tmp / "metadata.json").write_text(json.dumps(meta, ensure_ascii=False, indent=1) + "\n", encoding="utf-8")
            thumb_size = _write_thumbnail(summary, tmp, thumbnail)
            manifest_fields = {
                "object": object_id,
                "version": version,
                "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
                "title": meta["title"],
                "type": summary.type,
                "colorspace": summary.colorspace,
                "width": summary.width,
                "height": summary.height,
                "nplanes": summary.nplanes,
                "layout": "deepzoom" if tile else "image",
                "normals": normals,
                "thumbnail": "thumbnail.jpg",
                "thumbnail_size": thumb_size,
                "generator": "rtiflow publish",
            }
            if tile:
                manifest_fields["tile_size"] = tile_size
            manifest = write_manifest(tmp, **manifest_fields)
            fsync_tree(tmp)
            final = root / version
            os.rename(tmp, final)
            fsync_path(root)
        except PublishError:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        except OSError as exc:
            shutil.rmtree(tmp, ignore_errors=True)
            raise SiteError(f"{root}: cannot write the new version: {exc}") from exc
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        try:
            link = site / object_id
            temp_link = site / f".{object_id}.link-{secrets.token_hex(4)}"
            os.symlink(f"{VERSIONS_DIR}/{object_id}/{version}", temp_link)
            os.replace(temp_link, link)  # the atomic switch
            fsync_path(site)
            removed = _prune(root, keep, version)
            write_site_index(site, title=site_title)
        except OSError as exc:
            raise SiteError(f"{site}: cannot switch {object_id} to {version}: {exc}") from exc
    return PublishResult(
        object_id=object_id,
        object_dir=site / object_id,
        version=version,
        version_dir=final,
        manifest=manifest,
        tiled=tile,
        removed=removed,
        notes=notes,
    )
