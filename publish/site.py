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

What is published: only the files :func:`publish.bundle.check_bundle` named and checked (no
link inside the bundle is ever followed; anything else in the bundle folder is left out, with
one note), plus the files publish writes itself. What is refused before anything is written:
every bad argument (an id that is not a plain name, a title that breaks
:func:`publish.metadata.text_problem`, ``keep`` beyond :data:`MAX_KEEP`, ...), a bundle that
lies inside the site or a site that lies inside the bundle (:func:`check_separate`: a
publication replaces and prunes folders of the site, so it must never hold its own input), and
site folders that are links. A publication that fails after it started removes what it made.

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
from formats.info_json import bundle_folder
from publish.bundle import BundleSummary, check_bundle
from publish.bundlefiles import check_kind, copy_file, open_file
from publish.errors import BundleCheckError, SiteError
from publish.manifest import write_manifest
from publish.metadata import normalise_metadata, text_problem
from publish.preview import render_preview
from publish.siteindex import VERSIONS_DIR, current_version, write_site_index
from publish.tiles import tile_image_file

__all__ = ["PublishResult", "publish_bundle", "validate_object_id", "check_separate", "TILE_THRESHOLD", "MAX_KEEP"]

#: Images with a side longer than this are published as DeepZoom pyramids by default.
TILE_THRESHOLD = 4096

#: Names of the site's own files, which no object may take.
RESERVED_NAMES = frozenset({"index.html", "site.css", "favicon.ico", "robots.txt"})
_OBJECT_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}")
_VERSION = re.compile(r"v([0-9]+)")
#: The most versions of one object a site keeps.
MAX_KEEP = 1000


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
    r"""Return ``object_id`` if it is a safe folder name for the site, else raise ValueError.

    Examples
    --------
    >>> validate_object_id("coin_2024.a")
    'coin_2024.a'
    >>> validate_object_id("coin\n")
    Traceback (most recent call last):
    ...
    ValueError: object_id must start with a letter or digit and hold only letters, digits, '.', '_' and '-' (at most 100 characters), got 'coin\n'
    """
    if isinstance(object_id, str) and object_id.lower() in RESERVED_NAMES:
        raise ValueError(f"object_id {object_id!r} is reserved for the site's own files")
    if not isinstance(object_id, str) or not _OBJECT_ID.fullmatch(object_id):
        shown = repr(object_id)
        shown = shown if len(shown) <= 60 else shown[:59] + "…"
        raise ValueError(
            "object_id must start with a letter or digit and hold only letters, digits, '.', '_' and '-' "
            f"(at most 100 characters), got {shown}"
        )
    return object_id


def _check_text(name: str, value, field: str) -> None:
    if not isinstance(value, str):
        raise ValueError(f"{name} must be a string, got {type(value).__name__}")
    problem = text_problem(value.strip(), field=field)
    if problem:
        raise ValueError(f"{name} {problem}")
    if not value.strip():
        raise ValueError(f"{name} must not be empty")


def _check_arguments(object_id, keep, tiles, tile_size, thumbnail, title, metadata, site_title) -> None:
    validate_object_id(object_id)
    if isinstance(keep, bool) or not isinstance(keep, int) or not 1 <= keep <= MAX_KEEP:
        raise ValueError(f"keep must be an integer in 1..{MAX_KEEP}, got {keep!r}")
    if tiles not in (None, True, False):
        raise ValueError(f"tiles must be None (automatic), True or False, got {tiles!r}")
    if isinstance(tile_size, bool) or not isinstance(tile_size, int) or not 16 <= tile_size <= 4096:
        raise ValueError(f"tile_size must be an integer in 16..4096, got {tile_size!r}")
    if thumbnail is not None:
        array = np.asarray(thumbnail)
        if array.dtype != np.uint8 or array.ndim != 3 or array.shape[2] != 3 or min(array.shape[:2]) < 1:
            raise ValueError(f"thumbnail must be uint8 of shape (h, w, 3), got {array.dtype} {array.shape}")
    if title is not None:
        _check_text("title", title, "title")
    _check_text("site_title", site_title, "title")
    if metadata is not None and not isinstance(metadata, Mapping):
        raise ValueError(f"metadata must be a mapping of fields, got {type(metadata).__name__}")


def _real(path) -> Path:
    return Path(os.path.realpath(path))


def check_separate(site_dir, *inputs) -> None:
    """Refuse a site folder that holds, or lies inside, one of the publication's inputs.

    A publication replaces ``SITE/<id>``, prunes old versions and rewrites the index, so an
    input inside the site (a bundle in ``SITE/_versions/…``, a metadata file) could be deleted
    by the very publication that reads it, and a site inside the bundle would be written into
    the bundle. Paths are compared after resolving links (the site need not exist yet).

    Parameters
    ----------
    site_dir : str or Path
    *inputs : str or Path
        The bundle folder, the metadata file, ... (None entries are skipped).

    Raises
    ------
    SiteError
        Naming both paths, as given.

    Examples
    --------
    >>> check_separate("/srv/site", "/data/coin")
    >>> check_separate("/srv/site", "/srv/site/_versions/coin/v0001")
    Traceback (most recent call last):
    ...
    publish.errors.SiteError: /srv/site/_versions/coin/v0001: lies inside the site folder /srv/site; publish from a copy outside it
    """
    site = _real(site_dir)
    for given in inputs:
        if given is None:
            continue
        real = _real(given)
        if real == site:
            raise SiteError(f"{given}: is the site folder {site_dir} itself; an input may not lie inside the site")
        if real.is_relative_to(site):
            raise SiteError(f"{given}: lies inside the site folder {site_dir}; publish from a copy outside it")
        if site.is_relative_to(real):
            raise SiteError(f"{site_dir}: the site folder lies inside the input {given}; choose a site outside it")


def _check_site(site: Path, object_id: str) -> None:
    if site.exists() and not site.is_dir():
        raise SiteError(f"{site}: exists and is not a folder")
    for folder in (site / VERSIONS_DIR, site / VERSIONS_DIR / object_id):
        if folder.is_symlink() or (os.path.lexists(folder) and not folder.is_dir()):
            raise SiteError(f"{folder}: is a link or not a folder; the site's own folders must be real folders")
    link = site / object_id
    if os.path.lexists(link) and current_version(site, object_id) is None:
        raise SiteError(f"{link}: exists and is not an rtiflow publication; move it away first")


def _mkdir_parents(path: Path) -> list[Path]:
    """Create ``path`` and its missing parents; return the folders created, outermost first."""
    missing = []
    probe = path
    while not os.path.lexists(probe) and probe != probe.parent:
        missing.append(probe)
        probe = probe.parent
    path.mkdir(parents=True, exist_ok=True)
    return missing[::-1]


def _copy_rasters(summary: BundleSummary, tmp: Path, tile: bool, tile_size: int, quality: int, progress) -> str | None:
    """Copy or tile the planes (and normals) into ``tmp``; return the published normals name.

    Only the files :func:`check_bundle` named are copied, each opened again without following
    a link and checked for its kind (:func:`publish.bundlefiles.copy_file`).
    """
    names = list(summary.planes) + ([summary.normals] if summary.normals else [])
    normals = None
    for done, name in enumerate(names, start=1):
        what = "plane image" if name.startswith("plane_") else "normals image"
        if name.endswith(".dzi"):  # already a pyramid: copy its descriptor and its tiles
            for rel in summary.files[name]:
                target = tmp.joinpath(*rel.split("/"))
                target.parent.mkdir(parents=True, exist_ok=True)
                copy_file(summary.folder, rel, target, what=what)
            published = name
        elif tile:
            with open_file(summary.folder, name, what=what) as handle:
                check_kind(summary.folder / name, handle.read(16), what=what)
                handle.seek(0)
                published = tile_image_file(handle, tmp, Path(name).stem, tile_size=tile_size, quality=quality).name
        else:
            copy_file(summary.folder, name, tmp / name, what=what)
            published = name
        if name == summary.normals:
            normals = published
        if progress is not None:
            progress(done, len(names))
    return normals


def _write_info(summary: BundleSummary, tmp: Path) -> None:
    if summary.basis_inlined:
        # Legacy bundle: OpenLIME and this viewer read the basis from info.json only.
        text = json.dumps(summary.info).encode("utf-8")
    else:
        text = summary.info_bytes  # exactly the bytes check_bundle read and checked
    with open(tmp / "info.json", "xb") as handle:
        handle.write(text)


def _write_thumbnail(summary: BundleSummary, tmp: Path, thumbnail) -> list[int]:
    image = np.asarray(thumbnail) if thumbnail is not None else render_preview(summary)
    picture = Image.fromarray(np.ascontiguousarray(image))
    picture.thumbnail((480, 480), Image.Resampling.LANCZOS)
    picture.save(tmp / "thumbnail.jpg", format="JPEG", quality=88, optimize=True)
    return list(picture.size)


def _versions(root: Path) -> list[tuple[int, str]]:
    """Every ``vNNNN`` name in ``root`` (a link or a file so named too: its number is taken)."""
    out = []
    if root.is_dir():
        for entry in root.iterdir():
            match = _VERSION.fullmatch(entry.name)
            if match and len(match.group(1)) <= 9:
                out.append((int(match.group(1)), entry.name))
    return sorted(out)


def _remove(entry: Path) -> None:
    """Delete a leftover of ours: a link is unlinked (never followed), a folder removed whole."""
    if entry.is_symlink() or not entry.is_dir():
        with contextlib.suppress(OSError):
            entry.unlink()
    else:
        shutil.rmtree(entry, ignore_errors=True)


def _remove_leftovers(site: Path, root: Path, object_id: str) -> None:
    """Delete what killed publications left behind (only hidden names we create)."""
    for entry in root.iterdir():
        if entry.name.startswith((".tmp-", ".trash-")):
            _remove(entry)
    for entry in site.iterdir():
        stale_link = entry.name.startswith(f".{object_id}.link-") and entry.is_symlink()
        stale_page = entry.name.startswith((".index.html.", ".site.css.")) and entry.name.endswith(".tmp") \
            and entry.is_file() and not entry.is_symlink()
        if stale_link or stale_page:
            with contextlib.suppress(OSError):
                entry.unlink()


def _prune(root: Path, keep: int, current: str, protect: list[Path]) -> list[str]:
    """Delete the versions beyond the newest ``keep`` (never ``current``, a link, or an input)."""
    versions = [name for _, name in _versions(root) if (root / name).is_dir() and not (root / name).is_symlink()]
    kept = set(versions[-keep:]) | {current}
    removed = []
    for name in versions:
        folder = root / name
        if name in kept:
            continue
        real = _real(folder)
        if any(p == real or p.is_relative_to(real) or real.is_relative_to(p) for p in protect):
            continue  # check_separate refuses this before; never delete an input all the same
        trash = root / f".trash-{secrets.token_hex(4)}"
        os.rename(folder, trash)  # atomic: the version disappears whole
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
    _check_arguments(object_id, keep, tiles, tile_size, thumbnail, title, metadata, site_title)
    site = Path(site_dir)
    check_separate(site, bundle_folder(bundle_dir))
    _check_site(site, object_id)
    summary = check_bundle(bundle_dir)
    meta = normalise_metadata(metadata or {}, source="metadata")
    if title is not None:
        meta = {"title": title.strip(), **{k: v for k, v in meta.items() if k != "title"}}
    meta.setdefault("title", object_id)
    if summary.format != "jpg" and tiles:
        raise BundleCheckError(f"{summary.folder}: its planes are {summary.format} images, which are published flat "
                               "only (encode with --codec jpeg for DeepZoom tiles)")
    automatic = summary.format == "jpg" and max(summary.width, summary.height) > TILE_THRESHOLD
    tile = summary.layout == "deepzoom" or (tiles if tiles is not None else automatic)
    notes = list(summary.notes)
    if not tile and max(summary.width, summary.height) > 8192:
        notes.append("planes wider than 8192 px exceed many GPUs' texture limit; publish with tiles")
    quality = summary.info.get("quality", 95)
    quality = quality if isinstance(quality, int) and 1 <= quality <= 100 else 95
    published_tile_size = summary.dzi["tile_size"] if summary.dzi else tile_size
    metadata_text = (json.dumps(meta, ensure_ascii=False, indent=1) + "\n").encode("utf-8")

    versions_dir = site / VERSIONS_DIR
    try:
        created = _mkdir_parents(versions_dir)
    except OSError as exc:
        raise SiteError(f"{site}: cannot create the site folders: {exc}") from exc
    switched = False
    try:
        with locked(versions_dir / ".lock"):
            _check_site(site, object_id)  # again, now that no other publication runs
            root = versions_dir / object_id
            made_root = not os.path.lexists(root)
            try:
                root.mkdir(exist_ok=True)
            except OSError as exc:
                raise SiteError(f"{root}: cannot create the object's folder: {exc}") from exc
            _remove_leftovers(site, root, object_id)
            existing = _versions(root)
            version = f"v{(existing[-1][0] + 1) if existing else 1:04d}"
            tmp = root / f".tmp-{secrets.token_hex(6)}"
            try:
                tmp.mkdir()
                _write_info(summary, tmp)
                normals = _copy_rasters(summary, tmp, tile, tile_size, quality, progress)
                copy_viewer(tmp)
                (tmp / "metadata.json").write_bytes(metadata_text)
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
                    manifest_fields["tile_size"] = published_tile_size
                manifest = write_manifest(tmp, **manifest_fields)
                fsync_tree(tmp)
                final = root / version
                os.rename(tmp, final)
                fsync_path(root)
            except BaseException as exc:
                shutil.rmtree(tmp, ignore_errors=True)
                if made_root:
                    with contextlib.suppress(OSError):
                        root.rmdir()  # only when empty: the first version of this object failed
                if isinstance(exc, OSError):
                    raise SiteError(f"{root}: cannot write the new version: {exc}") from exc
                raise
            try:
                link = site / object_id
                temp_link = site / f".{object_id}.link-{secrets.token_hex(4)}"
                os.symlink(f"{VERSIONS_DIR}/{object_id}/{version}", temp_link)
                os.replace(temp_link, link)  # the atomic switch
                switched = True
                fsync_path(site)
                removed = _prune(root, keep, version, [_real(bundle_folder(bundle_dir))])
                write_site_index(site, title=site_title)
            except OSError as exc:
                if not switched:
                    with contextlib.suppress(OSError):
                        os.unlink(temp_link)
                    raise SiteError(f"{site}: cannot switch {object_id} to {version}: {exc}") from exc
                raise SiteError(f"{site}: {object_id} is now {version}, but the site could not be "
                                f"tidied: {exc}") from exc
    except BaseException:
        if not switched and created:
            # Nothing was published into a site this call created: take its skeleton away.
            with contextlib.suppress(OSError):
                (versions_dir / ".lock").unlink()
            for folder in reversed(created):
                with contextlib.suppress(OSError):
                    folder.rmdir()
        raise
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
