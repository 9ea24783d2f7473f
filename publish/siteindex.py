"""The site's front page: every published object with its thumbnail and title.

:func:`list_objects` finds the objects (``SITE/<id>`` symlinks into ``SITE/_versions/<id>/``
with a readable manifest); :func:`write_site_index` writes ``SITE/index.html`` and
``SITE/site.css`` atomically (temporary file, fsync, rename). Every text taken from metadata is
HTML-escaped, and links are percent-encoded, so metadata can never add markup to the page; the
page's Content-Security-Policy allows no script at all.

Examples
--------
>>> import tempfile
>>> site = Path(tempfile.mkdtemp())
>>> write_site_index(site).name, list_objects(site)
('index.html', [])
"""

from __future__ import annotations

import html
import json
import os
import re
import urllib.parse
from pathlib import Path

from formats.durable import write_bytes
from publish.assets import site_files
from publish.manifest import read_manifest

__all__ = ["VERSIONS_DIR", "list_objects", "write_site_index", "current_version"]

#: Folder of the site holding every object's versions (``_versions/<id>/v0001/`` …).
VERSIONS_DIR = "_versions"
_VERSION = re.compile(r"^v\d+$")


def current_version(site_dir, object_id: str) -> Path | None:
    """Return the version folder ``SITE/<id>`` points to, or None if it is not a publication."""
    site = Path(site_dir)
    link = site / object_id
    if not link.is_symlink():
        return None
    target = Path(os.readlink(link))
    parts = target.parts
    if target.is_absolute() or len(parts) != 3 or parts[:2] != (VERSIONS_DIR, object_id) or not _VERSION.match(parts[2]):
        return None
    folder = site / target
    return folder if folder.is_dir() else None


def list_objects(site_dir) -> list[dict]:
    """Return the published objects of a site, sorted by title.

    Returns
    -------
    list of dict
        ``id``, ``version``, ``title``, ``metadata`` (dict), ``thumbnail`` (file name or None),
        ``thumbnail_size`` ([w, h] or None).
    """
    site = Path(site_dir)
    out = []
    if not site.is_dir():
        return out
    for entry in sorted(site.iterdir()):
        folder = current_version(site, entry.name)
        if folder is None:
            continue
        try:
            manifest = read_manifest(folder)
        except ValueError:
            continue
        try:
            metadata = json.loads((folder / "metadata.json").read_text(encoding="utf-8"))
        except (OSError, ValueError):
            metadata = {}
        if not isinstance(metadata, dict):
            metadata = {}
        title = metadata.get("title") if isinstance(metadata.get("title"), str) else entry.name
        thumb = manifest.get("thumbnail") if isinstance(manifest.get("thumbnail"), str) else None
        out.append({
            "id": entry.name,
            "version": manifest.get("version"),
            "title": title,
            "metadata": metadata,
            "thumbnail": thumb if thumb and (folder / thumb).is_file() else None,
            "thumbnail_size": manifest.get("thumbnail_size"),
        })
    out.sort(key=lambda o: (o["title"].casefold(), o["id"]))
    return out


#: Cards whose thumbnail loads with the page, not lazily: what the first screen shows. A lazy
#: image loads after the page's load event, so a first load (or a screenshot) could show it blank.
EAGER_THUMBNAILS = 12


def _card(obj: dict, *, eager: bool = True) -> str:
    esc = html.escape
    href = urllib.parse.quote(obj["id"]) + "/"
    meta = obj["metadata"]
    detail = " · ".join(v for v in (meta.get("object"), meta.get("institution")) if isinstance(v, str) and v)
    if obj["thumbnail"]:
        size = obj.get("thumbnail_size")
        dims = ""
        if isinstance(size, list) and len(size) == 2 and all(isinstance(v, int) for v in size):
            dims = f' width="{size[0]}" height="{size[1]}"'
        src = href + urllib.parse.quote(obj["thumbnail"])
        loading = "eager" if eager else "lazy"
        image = f'<img src="{esc(src)}" alt=""{dims} loading="{loading}" decoding="async">'
    else:
        image = ""
    detail_html = f'<span class="meta">{esc(detail)}</span>' if detail else ""
    return (
        f'<li><a href="{esc(href)}"><span class="thumb">{image}</span>'
        f'<span class="label"><span class="title">{esc(obj["title"])}</span>{detail_html}</span></a></li>'
    )


def render_site_index(objects: list[dict], *, title: str = "Relightable images") -> str:
    """Return the HTML of the site index for ``objects`` (as :func:`list_objects` gives them).

    Examples
    --------
    >>> page = render_site_index([{"id": "a", "title": "<b>x</b>", "metadata": {}, "thumbnail": None}])
    >>> "&lt;b&gt;x&lt;/b&gt;" in page and "<b>" not in page
    True
    """
    esc = html.escape
    count = len(objects)
    cards = "\n".join(_card(o, eager=i < EAGER_THUMBNAILS) for i, o in enumerate(objects))
    body = f'<ul class="objects">\n{cards}\n</ul>' if objects else '<p class="empty">Nothing is published yet.</p>'
    return (
        "<!doctype html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        "<meta http-equiv=\"Content-Security-Policy\" content=\"default-src 'none'; style-src 'self'; "
        "img-src 'self' data:; base-uri 'none'; form-action 'none'\">\n"
        '<link rel="icon" href="data:,">\n'
        f"<title>{esc(title)}</title>\n<link rel=\"stylesheet\" href=\"site.css\">\n</head>\n<body>\n"
        f"<header><h1>{esc(title)}</h1><p>{count} object{'s' if count != 1 else ''}</p></header>\n"
        f"<main>\n{body}\n</main>\n</body>\n</html>\n"
    )


def write_site_index(site_dir, *, title: str = "Relightable images") -> Path:
    """Rebuild ``SITE/index.html`` (and ``SITE/site.css``) atomically; return the index path."""
    site = Path(site_dir)
    site.mkdir(parents=True, exist_ok=True)
    for source in site_files():
        write_bytes(site / source.name, source.read_bytes())
    page = render_site_index(list_objects(site), title=title)
    target = site / "index.html"
    write_bytes(target, page.encode("utf-8"))
    return target
