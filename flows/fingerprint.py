"""Which captures need processing: fingerprints of inputs and settings, kept in the session.

A session's *fingerprint* is the sha256 of its inputs — every file under ``raw/`` (name and
content), the dome profile file when the lights come from one — and of the settings that shape
the published page (:meth:`flows.settings.PipelineSettings.fingerprint_fields`, the site folder,
the object id). After a successful publication the flows write it to ``published.json`` in the
session folder. :func:`pending` lists the finished captures (``session.json`` state
``complete``) whose record is missing or holds another fingerprint: a second pass over the same
folder finds nothing to do.

Examples
--------
>>> import tempfile, pathlib
>>> from flows.settings import PipelineSettings
>>> folder = pathlib.Path(tempfile.mkdtemp())
>>> (folder / "raw").mkdir()
>>> _ = (folder / "raw" / "led-001.dng").write_bytes(b"frame")
>>> a = fingerprint(folder, PipelineSettings(), site_dir="site")
>>> b = fingerprint(folder, PipelineSettings(method="hsh"), site_dir="site")
>>> len(a), a == b
(64, False)
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

from dome.errors import DomeError
from dome.session import load_session
from flows.errors import InputFolderError
from flows.settings import PipelineSettings
from formats.durable import write_json

__all__ = [
    "RECORD_FILE",
    "Candidate",
    "fingerprint",
    "make_record",
    "pending",
    "read_record",
    "write_record",
]

RECORD_FILE = "published.json"
_CHUNK = 1 << 20


def _file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        while chunk := handle.read(_CHUNK):
            digest.update(chunk)
    return digest.hexdigest()


def fingerprint(session_dir, settings: PipelineSettings, *, site_dir) -> str:
    """Return the sha256 (hex) of the session's inputs and of the settings that matter."""
    folder = Path(session_dir)
    digest = hashlib.sha256()
    inputs = sorted(p for p in (folder / "raw").glob("*") if p.is_file() and not p.name.startswith("."))
    if settings.lights == "profile" and settings.profile:
        inputs.append(Path(settings.profile))
    for path in inputs:
        name = path.relative_to(folder).as_posix() if path.is_relative_to(folder) else path.name
        digest.update(f"{name}\0{_file_sha256(path)}\n".encode())
    described = {
        "settings": settings.fingerprint_fields(),
        "site": str(Path(site_dir).resolve()),
        "object_id": folder.name,
    }
    digest.update(json.dumps(described, sort_keys=True, default=str).encode())
    return digest.hexdigest()


def read_record(session_dir) -> dict | None:
    """Return the session's ``published.json``, or None when missing or unreadable."""
    try:
        data = json.loads((Path(session_dir) / RECORD_FILE).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def make_record(session_dir, settings: PipelineSettings, *, site_dir, published: dict,
                fingerprint_hex: str | None = None) -> dict:
    """The ``published.json`` document: what was published, with the fingerprint it matches.

    ``fingerprint_hex`` is the one computed before the work (``process_pending``); by default
    it is computed now.
    """
    return {
        **published,
        "fingerprint": fingerprint_hex or fingerprint(session_dir, settings, site_dir=site_dir),
        "site": str(Path(site_dir).resolve()),
        "settings": settings.fingerprint_fields(),
    }


def write_record(session_dir, record: dict) -> Path:
    """Write ``published.json`` atomically; return its path."""
    path = Path(session_dir) / RECORD_FILE
    write_json(path, record, indent=1)
    return path


@dataclass(frozen=True)
class Candidate:
    """A session folder seen by :func:`pending`.

    Attributes
    ----------
    session_dir : Path
    fingerprint : str or None
        None when the session was not looked at (not finished, unreadable).
    reason : str
        ``new``, ``changed``, ``up to date``, or why it is skipped.
    """

    session_dir: Path
    fingerprint: str | None
    reason: str

    @property
    def todo(self) -> bool:
        """True when the session must be (re)processed."""
        return self.reason in ("new", "changed")


def pending(captures_dir, settings: PipelineSettings, *, site_dir) -> list[Candidate]:
    """Look at every session folder under ``captures_dir``; say which need processing.

    Raises
    ------
    InputFolderError
        ``captures_dir`` is not a folder.
    """
    captures = Path(captures_dir)
    if not captures.is_dir():
        raise InputFolderError(f"captures folder {captures} does not exist")
    out = []
    for folder in sorted(p for p in captures.iterdir() if (p / "session.json").is_file()):
        try:
            state = load_session(folder).get("state")
        except DomeError as exc:
            out.append(Candidate(folder, None, f"skipped: {exc}"))
            continue
        if state != "complete":
            out.append(Candidate(folder, None, f"skipped: capture {state}"))
            continue
        current = fingerprint(folder, settings, site_dir=site_dir)
        record = read_record(folder)
        if record is None:
            reason = "new"
        elif record.get("fingerprint") != current:
            reason = "changed"
        else:
            reason = "up to date"
        out.append(Candidate(folder, current, reason))
    return out
