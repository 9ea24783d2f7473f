"""The capture session folder: session.json, the append-only journal, raw/ (docs/architecture.md, "Session folder").

``session.json`` holds the settings and the state and is always replaced atomically (temporary
file, fsync, rename). ``journal.jsonl`` is append-only, one JSON object per line, fsync'd after
every line: every command sent to the dome, every reply, every file seen, every frame kept
(with its sha256). What a session has captured is read back from the journal and the files in
``raw/`` together (:func:`session_progress`), so a crash at any point loses nothing and
``--resume`` shoots exactly the LEDs that are missing.

Examples
--------
>>> import tempfile
>>> with tempfile.TemporaryDirectory() as captures:
...     session = new_session(captures, leds=[1, 2, 3], dark=True, session_id="demo")
...     with Journal(session) as journal:
...         _ = journal.append("session-start")
...     progress = session_progress(session)
...     load_session(session)["state"], progress.missing, progress.dark_done
('new', [1, 2, 3], False)
>>> frame_name(17), frame_name(5, ".jpg")
('led-017.dng', 'led-005.jpg')
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import os
import re
import time
from pathlib import Path

from dome.errors import CaptureError, SessionError
from formats.durable import write_json, write_new
from formats.jsonfile import read_json
from dome.frames import FRAME_SUFFIXES, sha256_bytes

__all__ = ["FORMAT", "Journal", "SessionProgress", "frame_name", "load_session", "new_session",
           "read_journal", "session_progress", "store_frame", "update_session",
           "write_json_atomic"]

FORMAT = "rtiflow-session/1"
SESSION_FILE, JOURNAL_FILE, RAW_DIR = "session.json", "journal.jsonl", "raw"
_FRAME_RE = re.compile(r"led-(\d+)(\.[A-Za-z0-9]+)$")


def frame_name(led: int, suffix: str = ".dng") -> str:
    """Return the file name of LED ``led``'s frame: ``led-017.dng``."""
    if not isinstance(led, int) or led < 1:
        raise ValueError(f"led must be a positive integer, got {led!r}")
    return f"led-{led:03d}{suffix.lower()}"


def write_json_atomic(path, data) -> None:
    """Write ``data`` as JSON (indent 1) to ``path`` durably (:func:`formats.durable.write_json`)."""
    write_json(path, data, indent=1)


def store_frame(session_dir, name: str, data: bytes) -> Path:
    """Write a frame as ``raw/<name>``, durably; never replace an existing file.

    The bytes go to a hidden temporary file, are fsync'd and hard-linked to the final name
    (the link fails if the name exists: :func:`formats.durable.write_new`), so a crash leaves
    either nothing or the whole frame.

    Raises
    ------
    CaptureError
        ``raw/<name>`` already exists.
    """
    final = Path(session_dir) / RAW_DIR / name
    try:
        write_new(final, data)
    except FileExistsError:
        raise CaptureError(f"{final} already exists: a captured frame is never overwritten") from None
    return final


def _now_iso() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="milliseconds")


def new_session(captures_dir, *, leds, dark: bool = False, settings: dict | None = None,
                session_id: str | None = None, object_name: str = "", operator: str = "",
                profile: dict | None = None) -> Path:
    """Create a session folder under ``captures_dir`` and return its path.

    Parameters
    ----------
    captures_dir : path
        Parent folder of all sessions (created if missing).
    leds : sequence of int
        The LED indices to shoot, in order (from the dome profile).
    dark : bool
        Also shoot ``raw/dark.dng`` with every LED off.
    settings : dict, optional
        Capture settings to record (port, hot folder, timeouts, simulation...).
    session_id : str, optional
        Folder name; default ``YYYYMMDD-HHMMSS`` (plus ``-2``, ``-3``... if taken).
    object_name, operator : str
        Recorded as is.
    profile : dict, optional
        Which dome profile the LEDs came from (``{"id": ..., "path": ...}``).
    """
    leds = list(leds)
    if not leds or any(not isinstance(i, int) or isinstance(i, bool) or i < 1 for i in leds):
        raise ValueError(f"leds must be a non-empty list of positive integers, got {leds[:8]}")
    if len(set(leds)) != len(leds):
        raise ValueError("leds must not repeat an index")
    if session_id is not None and not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9._-]*", session_id):
        raise ValueError(f"session_id must be letters, digits, '.', '_' or '-', got {session_id!r}")
    captures = Path(captures_dir)
    captures.mkdir(parents=True, exist_ok=True)
    base = session_id or time.strftime("%Y%m%d-%H%M%S")
    for n in range(1, 1000):
        folder = captures / (base if n == 1 else f"{base}-{n}")
        try:
            folder.mkdir()
            break
        except FileExistsError:
            if session_id is not None:
                raise SessionError(f"session folder {folder} already exists") from None
    else:  # pragma: no cover
        raise SessionError(f"no free session name {base}-N under {captures}")
    (folder / RAW_DIR).mkdir()
    write_json_atomic(folder / SESSION_FILE, {
        "format": FORMAT, "id": folder.name, "created": _now_iso(), "state": "new",
        "object": object_name, "operator": operator, "profile": profile,
        "leds": leds, "dark": bool(dark), "settings": dict(settings or {}),
        "frames": [], "dark_frame": None, "dead_leds": [], "runs": 0,
    })
    (folder / JOURNAL_FILE).touch()
    return folder


def load_session(session_dir) -> dict:
    """Read and check ``session.json``; raise :class:`SessionError` naming the problem."""
    path = Path(session_dir) / SESSION_FILE
    data = read_json(path, error=SessionError, missing="not a capture session folder",
                     what="session file")
    if data.get("format") != FORMAT:
        raise SessionError(f"{path}: format is not {FORMAT}")
    leds = data.get("leds")
    if not isinstance(leds, list) or not leds or not all(isinstance(i, int) and i > 0 for i in leds):
        raise SessionError(f"{path}: 'leds' must be a non-empty list of positive integers")
    return data


def update_session(session_dir, **changes) -> dict:
    """Replace top-level keys of ``session.json`` (atomically) and return the new content."""
    data = load_session(session_dir)
    data.update(changes)
    data["updated"] = _now_iso()
    write_json_atomic(Path(session_dir) / SESSION_FILE, data)
    return data


class Journal:
    """The append-only, fsync'd ``journal.jsonl`` of a session (a context manager)."""

    def __init__(self, session_dir) -> None:
        self.path = Path(session_dir) / JOURNAL_FILE
        self._file = open(self.path, "a", encoding="utf-8")

    def append(self, event: str, **fields) -> dict:
        """Append one event (with a UTC timestamp) and make it durable before returning."""
        entry = {"t": _now_iso(), "event": event, **fields}
        self._file.write(json.dumps(entry, separators=(",", ":")) + "\n")
        self._file.flush()
        os.fsync(self._file.fileno())
        return entry

    def close(self) -> None:
        """Close the journal file."""
        self._file.close()

    def __enter__(self) -> Journal:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()


def read_journal(session_dir) -> list[dict]:
    """Return the journal's events; a torn last line (a crash mid-write) is skipped."""
    path = Path(session_dir) / JOURNAL_FILE
    if not path.exists():
        return []
    events = []
    lines = path.read_text(encoding="utf-8", errors="replace").splitlines()
    for number, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            events.append(json.loads(line))
        except ValueError:
            if number == len(lines):
                break
            raise SessionError(f"{path}: line {number} is not JSON") from None
    return events


@dataclasses.dataclass
class SessionProgress:
    """What a session folder already holds.

    Attributes
    ----------
    leds : list of int
        All LEDs of the session, in shooting order.
    done : dict of int to dict
        LED → its journaled frame record, for frames present in raw/ with the journaled sha256.
    unjournaled : dict of int to Path
        ``raw/led-NNN.*`` files the journal does not know (a crash right after the rename).
    dead : list of int
        LEDs found dead (no light), not to be shot again.
    missing : list of int
        LEDs still to shoot, in order.
    dark_needed, dark_done : bool
    dark_record : dict or None
    """

    leds: list[int]
    done: dict[int, dict]
    unjournaled: dict[int, Path]
    dead: list[int]
    missing: list[int]
    dark_needed: bool
    dark_done: bool
    dark_record: dict | None

    @property
    def complete(self) -> bool:
        """Get whether nothing is left to shoot."""
        return not self.missing and not self.unjournaled and (self.dark_done or not self.dark_needed)


def session_progress(session_dir, *, retry_dead: bool = False) -> SessionProgress:
    """Work out from the journal and raw/ which frames a session has and which are missing."""
    folder = Path(session_dir)
    data = load_session(folder)
    events = read_journal(folder)
    raw = folder / RAW_DIR
    records: dict[int, dict] = {}
    dark_record = None
    dead = set()
    for e in events:
        if e.get("event") == "frame" and isinstance(e.get("led"), int):
            records[e["led"]] = e
        elif e.get("event") == "dark-frame":
            dark_record = e
        elif e.get("event") == "dead-led" and isinstance(e.get("led"), int):
            dead.add(e["led"])
    done = {}
    for led, rec in records.items():
        path = folder / rec.get("file", "")
        if path.is_file() and sha256_bytes(path.read_bytes()) == rec.get("sha256"):
            done[led] = rec
    unjournaled = {}
    if raw.is_dir():
        for path in sorted(raw.iterdir()):
            m = _FRAME_RE.match(path.name)
            if m and m.group(2).lower() in FRAME_SUFFIXES and int(m.group(1)) not in done:
                unjournaled[int(m.group(1))] = path
    if dark_record is not None:
        path = folder / dark_record.get("file", "")
        if not (path.is_file() and sha256_bytes(path.read_bytes()) == dark_record.get("sha256")):
            dark_record = None
    if retry_dead:
        dead.clear()
    leds = list(data["leds"])
    missing = [i for i in leds if i not in done and i not in unjournaled and i not in dead]
    return SessionProgress(leds, done, unjournaled, sorted(dead & set(leds)), missing,
                           bool(data.get("dark")), dark_record is not None, dark_record)
