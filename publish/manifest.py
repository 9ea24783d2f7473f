"""The manifest of a published version: every file with its size and sha256.

``manifest.json`` sits in each published version folder and lists every other file in it,
so a mirror, a backup or a test can tell a complete, untouched publication from a damaged one
(:func:`verify_manifest`). It also carries what the viewer needs before ``info.json``: the
object id and version (to keep one page on one version), the layout and the normals image.

Examples
--------
>>> import tempfile
>>> from pathlib import Path
>>> folder = Path(tempfile.mkdtemp())
>>> _ = (folder / "info.json").write_text("{}")
>>> manifest = write_manifest(folder, object="coin", version="v1")
>>> manifest["files"]["info.json"]["sha256"][:12], verify_manifest(folder)
('44136fa355b3', [])
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from formats.durable import write_json
from formats.jsonfile import read_json

__all__ = ["MANIFEST_NAME", "sha256_file", "build_manifest", "write_manifest", "read_manifest", "verify_manifest"]

MANIFEST_NAME = "manifest.json"
MANIFEST_FORMAT = "rtiflow-manifest/1"


def sha256_file(path) -> str:
    """Return the hex sha256 of a file, read in 1 MiB blocks.

    Examples
    --------
    >>> import tempfile
    >>> p = Path(tempfile.mkdtemp()) / "x"
    >>> _ = p.write_bytes(b"abc")
    >>> sha256_file(p)[:16]
    'ba7816bf8f01cfea'
    """
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _files(folder: Path) -> list[str]:
    out = []
    for dirpath, dirnames, filenames in os.walk(folder):
        dirnames.sort()
        for name in sorted(filenames):
            rel = Path(dirpath, name).relative_to(folder).as_posix()
            if rel != MANIFEST_NAME:
                out.append(rel)
    return out


def build_manifest(folder, **fields) -> dict:
    """Return the manifest of ``folder``: ``fields`` plus ``files`` {path: {bytes, sha256}}.

    Parameters
    ----------
    folder : str or Path
        The version folder; every file below it except ``manifest.json`` is listed, with
        ``/``-separated paths relative to it.
    **fields
        JSON-serialisable entries (object, version, layout, ...).

    Returns
    -------
    dict
    """
    folder = Path(folder)
    files = {}
    for rel in _files(folder):
        path = folder / rel
        files[rel] = {"bytes": path.stat().st_size, "sha256": sha256_file(path)}
    return {"format": MANIFEST_FORMAT, **fields, "files": files}


def write_manifest(folder, **fields) -> dict:
    """Write ``folder/manifest.json`` durably (:func:`formats.durable.write_json`); return it."""
    folder = Path(folder)
    manifest = build_manifest(folder, **fields)
    write_json(folder / MANIFEST_NAME, manifest, indent=1)
    return manifest


def read_manifest(folder) -> dict:
    """Read ``folder/manifest.json``; raise ``ValueError`` if it is missing or not a manifest."""
    path = Path(folder) / MANIFEST_NAME
    data = read_json(path, error=ValueError, what="manifest")
    if data.get("format") != MANIFEST_FORMAT or not isinstance(data.get("files"), dict):
        raise ValueError(f"{path}: not an rtiflow manifest")
    return data


def verify_manifest(folder) -> list[str]:
    """Compare ``folder`` with its manifest; return the problems found (empty when intact).

    Each problem names the file: ``missing``, ``changed`` (size or sha256 differs) or
    ``not in the manifest``.
    """
    folder = Path(folder)
    try:
        manifest = read_manifest(folder)
    except ValueError as exc:
        return [str(exc)]
    problems = []
    present = set(_files(folder))
    for rel, entry in manifest["files"].items():
        path = folder / rel
        if rel not in present:
            problems.append(f"{rel}: missing")
        elif path.stat().st_size != entry.get("bytes") or sha256_file(path) != entry.get("sha256"):
            problems.append(f"{rel}: changed")
    for rel in sorted(present - set(manifest["files"])):
        problems.append(f"{rel}: not in the manifest")
    return problems
