"""The viewer's static files, shipped as package data under ``publish/viewer/``.

The viewer is plain HTML, CSS and JavaScript modules with WebGL 2: no build step, no CDN, no
network access beyond its own folder (its Content-Security-Policy allows only ``'self'``).
``publish/viewer/site/`` holds the stylesheet of the site index.

Examples
--------
>>> sorted(p.name for p in viewer_files())[:3]
['index.html', 'rti-input.js', 'rti-layout.js']
"""

from __future__ import annotations

import shutil
from importlib import resources
from pathlib import Path

__all__ = ["viewer_dir", "viewer_files", "site_files", "copy_viewer"]


def viewer_dir() -> Path:
    """Return the folder holding the viewer's files (inside the installed package)."""
    return Path(str(resources.files("publish") / "viewer"))


def viewer_files() -> list[Path]:
    """Return the files a published object folder needs to show the viewer."""
    folder = viewer_dir()
    return sorted(p for p in folder.iterdir() if p.is_file() and p.suffix in (".html", ".js", ".css"))


def site_files() -> list[Path]:
    """Return the files the site index needs (its stylesheet)."""
    return sorted(p for p in (viewer_dir() / "site").iterdir() if p.is_file())


def copy_viewer(dest) -> list[Path]:
    """Copy the viewer's files into the folder ``dest``; return the copies.

    Examples
    --------
    >>> import tempfile
    >>> out = copy_viewer(tempfile.mkdtemp())
    >>> "viewer.js" in [p.name for p in out]
    True
    """
    dest = Path(dest)
    out = []
    for source in viewer_files():
        target = dest / source.name
        shutil.copyfile(source, target)
        out.append(target)
    return out
