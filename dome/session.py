"""The capture session folder: session.json, the append-only journal, raw/ (docs/architecture.md, "Session folder").

``session.json`` holds the settings and the state and is always replaced atomically (temporary
file, fsync, rename). ``journal.jsonl`` is append-only, one JSON object per line, fsync'd after
every line: every command sent to the dome, every reply, every file seen, every frame kept
(with its sha256). What a session has captured is read back from the journal and the files in
``raw/`` together (:func:`session_progress`), so a crash at any point loses nothing and
``--resume`` shoots exactly the LEDs that are missing.

A crash mid-append tears the journal's last line; the next :class:`Journal` moves those bytes
to ``journal.jsonl.torn-N`` and cuts the journal back to its last whole record before it
appends (:func:`repair_journal`). Every other damage (a line that is not UTF-8 JSON, a frame
record naming a file outside ``raw/``, a captured frame whose bytes no longer match its
journaled sha256, a ``session.json`` field of the wrong type or a NaN) is refused with one
line naming the file and the line or field.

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
import math
import os
import re
import time
from pathlib import Path

from dome.errors import CaptureError, SessionError
from dome.frames import FRAME_SUFFIXES, sha256_bytes
from dome.settings import CaptureSettings
from formats.durable import fsync_path, write_json, write_new
from formats.jsonfile import read_json

__all__ = ["FORMAT", "MAX_LEDS", "MAX_SESSION_ID", "Journal", "SessionProgress",
           "check_session_data", "check_session_id", "frame_name", "journal_records",
           "journaled_frames", "load_session", "new_session", "read_journal", "repair_journal",
           "session_progress", "store_frame", "update_session", "write_json_atomic"]

FORMAT = "rtiflow-session/1"
SESSION_FILE, JOURNAL_FILE, RAW_DIR = "session.json", "journal.jsonl", "raw"
#: Torn bytes cut off the journal's end go to ``journal.jsonl.torn-1``, ``-2``... (never lost).
TORN_PREFIX = JOURNAL_FILE + ".torn-"
#: Longest session id: a folder name, and the name of the object on the site.
MAX_SESSION_ID = 100
#: Highest LED index a session may name (the firmware protocol's limit).
MAX_LEDS = 9999
_SESSION_ID_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")
_FRAME_RE = re.compile(r"led-(\d+)(\.[A-Za-z0-9]+)$")
_SHA256_RE = re.compile(r"[0-9a-f]{64}")


def frame_name(led: int, suffix: str = ".dng") -> str:
    """Return the file name of LED ``led``'s frame: ``led-017.dng``."""
    if not isinstance(led, int) or led < 1:
        raise ValueError(f"led must be a positive integer, got {led!r}")
    return f"led-{led:03d}{suffix.lower()}"


def check_session_id(session_id) -> str:
    """Return ``session_id`` if it can name one session folder; raise ValueError saying why.

    A session id is one plain folder name: letters, digits, ``.``, ``_`` and ``-``, starting
    with a letter or a digit (so never ``.``, ``..``, a hidden name or a path), at most
    :data:`MAX_SESSION_ID` characters.

    Examples
    --------
    >>> check_session_id("coin-17")
    'coin-17'
    >>> check_session_id("../x")
    Traceback (most recent call last):
    ...
    ValueError: session id must be one plain folder name (letters, digits, '.', '_' or '-', starting with a letter or digit, at most 100 characters), got '../x'
    """
    if not isinstance(session_id, str) or len(session_id) > MAX_SESSION_ID \
            or not _SESSION_ID_RE.fullmatch(session_id):
        shown = session_id if not isinstance(session_id, str) or len(session_id) <= 40 \
            else session_id[:40] + "..."
        raise ValueError(f"session id must be one plain folder name (letters, digits, '.', '_' or "
                         f"'-', starting with a letter or digit, at most {MAX_SESSION_ID} "
                         f"characters), got {shown!r}")
    return session_id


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
    if not leds or any(not isinstance(i, int) or isinstance(i, bool) or not 1 <= i <= MAX_LEDS
                       for i in leds):
        raise ValueError(f"leds must be a non-empty list of positive integers up to {MAX_LEDS}, "
                         f"got {leds[:8]}")
    if len(set(leds)) != len(leds):
        raise ValueError("leds must not repeat an index")
    if session_id is not None:
        check_session_id(session_id)
    captures = Path(captures_dir)
    for parent in (captures, *captures.parents):  # the first folder that exists must be one
        if parent.exists() or parent.is_symlink():
            if not parent.is_dir():
                raise SessionError(f"{parent} is not a folder: the session cannot go under it")
            break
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
    """Read and check ``session.json``; raise :class:`SessionError` naming the file and the field.

    Every number in the file must be finite, the keys :func:`new_session` writes must be there
    with their types, and the recorded capture settings must be valid
    (:class:`~dome.settings.CaptureSettings`).
    """
    path = Path(session_dir) / SESSION_FILE
    data = read_json(path, error=SessionError, missing="not a capture session folder",
                     what="session file")
    check_session_data(data, path)
    return data


def _not_finite(value, where: str = ""):
    """Return ``(field, value)`` of the first number in ``value`` that is NaN or infinite."""
    stack = [(where, value)]
    while stack:  # iterative: a deeply nested hostile file cannot overflow the stack
        where, value = stack.pop()
        if isinstance(value, float) and not math.isfinite(value):
            return where, value
        if isinstance(value, dict):
            stack.extend(reversed([(f"{where}.{k}" if where else str(k), v) for k, v in value.items()]))
        elif isinstance(value, list):
            stack.extend(reversed([(f"{where}[{n}]", v) for n, v in enumerate(value)]))
    return None


_TYPES = {dict: "an object", list: "a list", str: "a string", bool: "true or false",
          int: "an integer", type(None): "null"}


def _check_type(data: dict, key: str, kinds: tuple, path, *, required: bool = False,
                where: str = "") -> None:
    field = f"{where}{key}"
    if key not in data:
        if required:
            raise SessionError(f"{path}: '{field}' is missing")
        return
    value = data[key]
    ok = isinstance(value, kinds) and not (isinstance(value, bool) and bool not in kinds)
    if not ok:
        wanted = " or ".join(_TYPES[k] for k in kinds)
        raise SessionError(f"{path}: '{field}' must be {wanted}, got {json.dumps(value)[:40]}")


def check_session_data(data: dict, path) -> None:
    """Check a session document read from ``path``; raise :class:`SessionError` naming the field.

    Examples
    --------
    >>> check_session_data({"format": FORMAT, "leds": [1, 2], "dark": False,
    ...                     "settings": {"capture": {"frame_timeout_s": float("nan")}}},
    ...                    "s/session.json")
    Traceback (most recent call last):
    ...
    dome.errors.SessionError: s/session.json: settings.capture.frame_timeout_s is nan, not a finite number
    """
    if data.get("format") != FORMAT:
        raise SessionError(f"{path}: format is not {FORMAT}")
    bad = _not_finite(data, "")
    if bad:
        raise SessionError(f"{path}: {bad[0]} is {bad[1]}, not a finite number")
    leds = data.get("leds")
    if not isinstance(leds, list) or not leds or not all(
            isinstance(i, int) and not isinstance(i, bool) and 1 <= i <= MAX_LEDS for i in leds):
        raise SessionError(f"{path}: 'leds' must be a non-empty list of integers in 1..{MAX_LEDS}")
    if len(set(leds)) != len(leds):
        raise SessionError(f"{path}: 'leds' repeats an LED index")
    _check_type(data, "dark", (bool,), path, required=True)
    _check_type(data, "settings", (dict,), path, required=True)
    for key, kinds in (("id", (str,)), ("state", (str,)), ("object", (str,)),
                       ("operator", (str,)), ("runs", (int,)), ("frames", (list,)),
                       ("dead_leds", (list,)), ("dark_frame", (str, type(None))),
                       ("profile", (dict, type(None))), ("develop", (dict,))):
        _check_type(data, key, kinds, path)
    if data.get("runs", 0) < 0:
        raise SessionError(f"{path}: 'runs' must be >= 0, got {data['runs']}")
    settings = data["settings"]
    for key, kinds in (("port", (str,)), ("hot_folder", (str,)), ("capture", (dict, type(None))),
                       ("simulate", (dict, type(None)))):
        _check_type(settings, key, kinds, path, where="settings.")
    if settings.get("capture"):
        try:
            CaptureSettings.from_json(settings["capture"])
        except (ValueError, TypeError) as exc:
            raise SessionError(f"{path}: settings.capture: {exc}") from None


def update_session(session_dir, **changes) -> dict:
    """Replace top-level keys of ``session.json`` (atomically) and return the new content."""
    data = load_session(session_dir)
    data.update(changes)
    data["updated"] = _now_iso()
    write_json_atomic(Path(session_dir) / SESSION_FILE, data)
    return data


def _record(line: bytes) -> dict | None:
    """Return the JSON object a journal line holds, or None when it holds none."""
    try:
        value = json.loads(line.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError):
        return None
    return value if isinstance(value, dict) else None


def _lines(data: bytes) -> list[tuple[int, int, bytes]]:
    """Return ``(line number, offset, bytes)`` of every non-blank line of a journal."""
    out, offset = [], 0
    for number, line in enumerate(data.split(b"\n"), 1):
        if line.strip():
            out.append((number, offset, line))
        offset += len(line) + 1
    return out


def journal_records(session_dir) -> list[tuple[int, dict]]:
    """Return ``(line number, event)`` of every record of a session's journal.

    The last non-blank line may be torn (a crash mid-write: cut short, not JSON): it is
    skipped, as :class:`Journal` moves it aside before the next append. Any other line that is
    not a UTF-8 JSON object is damage, and raises.

    Raises
    ------
    SessionError
        A line before the last is not UTF-8, not JSON or not an object; the journal cannot be read.
    """
    path = Path(session_dir) / JOURNAL_FILE
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return []
    except OSError as exc:
        raise SessionError(f"{path}: cannot read the journal ({exc.strerror or exc})") from None
    lines = _lines(data)
    events = []
    for k, (number, _, line) in enumerate(lines):
        record = _record(line)
        if record is None:
            if k == len(lines) - 1:
                break  # torn by a crash mid-write
            try:
                line.decode("utf-8")
            except UnicodeDecodeError:
                raise SessionError(f"{path}: line {number} is not UTF-8 text: the journal is "
                                   f"damaged") from None
            raise SessionError(f"{path}: line {number} is not a JSON object: the journal is "
                               f"damaged") from None
        events.append((number, record))
    return events


def read_journal(session_dir) -> list[dict]:
    """Return the journal's events; a torn last line (a crash mid-write) is skipped.

    Raises
    ------
    SessionError
        Another line is damaged (:func:`journal_records`).
    """
    return [event for _, event in journal_records(session_dir)]


def repair_journal(session_dir) -> Path | None:
    """Make the journal end with a complete record before anything is appended to it.

    A crash mid-append leaves a torn last line. Appending after it would glue the next record
    to it and make that line, and the journal, unreadable. So: a last line that is a whole
    record missing only its newline gets the newline; a last line that is not a record (cut
    short, not JSON) is copied, durably, to ``journal.jsonl.torn-N`` (the first free N; an
    earlier copy of the same bytes is reused) and only then cut off the journal, which is
    fsync'd. Nothing is lost: the torn bytes stay in that file.

    Returns
    -------
    Path or None
        The file holding the torn bytes, or None when there were none.

    Examples
    --------
    >>> import tempfile
    >>> folder = Path(tempfile.mkdtemp())
    >>> _ = (folder / JOURNAL_FILE).write_bytes(b'{"event":"a"}\\n{"event":"b')
    >>> repair_journal(folder).name, (folder / JOURNAL_FILE).read_bytes()
    ('journal.jsonl.torn-1', b'{"event":"a"}\\n')
    >>> (folder / "journal.jsonl.torn-1").read_bytes()
    b'{"event":"b'
    """
    folder = Path(session_dir)
    path = folder / JOURNAL_FILE
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return None
    lines = _lines(data)
    if not lines:
        return None
    _, start, last = lines[-1]
    if _record(last) is not None:
        if not data.endswith(b"\n"):  # a whole record, cut just before its newline
            with open(path, "ab") as handle:
                handle.write(b"\n")
                handle.flush()
                os.fsync(handle.fileno())
        return None
    torn = data[start:]
    kept = None
    numbers = []
    for other in folder.glob(TORN_PREFIX + "*"):
        suffix = other.name[len(TORN_PREFIX):]
        if suffix.isdigit():
            numbers.append(int(suffix))
            if kept is None and other.is_file() and other.read_bytes() == torn:
                kept = other  # saved by a run that died before it could cut the journal
    if kept is None:
        kept = folder / f"{TORN_PREFIX}{max(numbers, default=0) + 1}"
        write_new(kept, torn)
    with open(path, "r+b") as handle:
        handle.truncate(start)
        handle.flush()
        os.fsync(handle.fileno())
    fsync_path(folder)
    return kept


class Journal:
    """The append-only, fsync'd ``journal.jsonl`` of a session (a context manager).

    Opening it repairs a torn last line first (:func:`repair_journal`) and journals the repair
    (``journal-repaired``, with the file that keeps the torn bytes).

    Attributes
    ----------
    repaired : Path or None
        Where the torn bytes of a crash went, if there were any.
    """

    def __init__(self, session_dir) -> None:
        self.path = Path(session_dir) / JOURNAL_FILE
        self.repaired = repair_journal(session_dir)
        self._file = open(self.path, "a", encoding="utf-8")
        if self.repaired is not None:
            torn = self.repaired.read_bytes()
            self.append("journal-repaired", torn_file=self.repaired.name, bytes=len(torn),
                        sha256=sha256_bytes(torn))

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
    changed : dict of str to Path
        Journaled frames (``"LED 3"``, ``"dark frame"``) whose file no longer has the journaled
        sha256: damaged or replaced after the capture (:meth:`check_unchanged` refuses them).
    """

    leds: list[int]
    done: dict[int, dict]
    unjournaled: dict[int, Path]
    dead: list[int]
    missing: list[int]
    dark_needed: bool
    dark_done: bool
    dark_record: dict | None
    changed: dict[str, Path] = dataclasses.field(default_factory=dict)

    @property
    def complete(self) -> bool:
        """Get whether nothing is left to shoot."""
        return not self.missing and not self.unjournaled and (self.dark_done or not self.dark_needed)

    def check_unchanged(self) -> None:
        """Raise :class:`SessionError` naming the first captured frame whose bytes changed.

        A kept frame is complete before its journal record is written, so a mismatch is never
        a crash's doing: the file was damaged or replaced, and is neither adopted nor shot over.
        """
        for what, path in self.changed.items():
            raise SessionError(f"{path}: its sha256 no longer matches the journal: the captured "
                               f"frame ({what}) was damaged or replaced after the capture; restore "
                               f"it from a backup, or move it out of raw/ to shoot it again")


def _frame_record(number: int, event: dict, journal: Path, *, dark: bool = False) -> dict:
    """Check a ``frame`` / ``dark-frame`` record's fields; raise SessionError naming the line."""
    led, file, sha = event.get("led"), event.get("file"), event.get("sha256")
    where = f"{journal}: line {number}"
    if not dark and (not isinstance(led, int) or isinstance(led, bool) or led < 1):
        raise SessionError(f"{where}: a frame record needs a positive integer 'led'")
    name = file[len(RAW_DIR) + 1:] if isinstance(file, str) and file.startswith(RAW_DIR + "/") else ""
    match = _FRAME_RE.fullmatch(name)
    ok = (Path(name).stem == "dark") if dark else bool(match and int(match.group(1)) == led)
    if not ok or "/" in name or Path(name).suffix.lower() not in FRAME_SUFFIXES:
        raise SessionError(f"{where}: 'file' must be raw/{'dark' if dark else f'led-{led:03d}'}.<ext>, "
                           f"got {json.dumps(file)[:60]}")
    if not isinstance(sha, str) or not _SHA256_RE.fullmatch(sha):
        raise SessionError(f"{where}: 'sha256' must be 64 hex digits")
    size = event.get("size")
    if size is not None and not (isinstance(size, list) and len(size) == 2 and all(
            isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in size)):
        raise SessionError(f"{where}: 'size' must be [width, height], got {json.dumps(size)[:40]}")
    signal = event.get("signal")
    if signal is not None and not (isinstance(signal, (int, float)) and not isinstance(signal, bool)
                                   and math.isfinite(signal)):
        raise SessionError(f"{where}: 'signal' must be a finite number, got {json.dumps(signal)[:40]}")
    return event


def journaled_frames(session_dir) -> tuple[dict[int, dict], dict | None, set[int]]:
    """Return the journal's latest frame record per LED, its dark-frame record, its dead LEDs.

    Raises
    ------
    SessionError
        The journal is damaged, or a record names a file outside ``raw/`` or has bad fields.
    """
    folder = Path(session_dir)
    journal = folder / JOURNAL_FILE
    records: dict[int, dict] = {}
    dark_record = None
    dead = set()
    for number, e in journal_records(folder):
        kind = e.get("event")
        if kind == "frame":
            records[e.get("led")] = _frame_record(number, e, journal)
        elif kind == "dark-frame":
            dark_record = _frame_record(number, e, journal, dark=True)
        elif kind == "dead-led" and isinstance(e.get("led"), int):
            dead.add(e["led"])
    return records, dark_record, dead


def _matches(path: Path, sha256: str) -> bool | None:
    """True/False: the file has/has not that sha256; None: there is no such file."""
    if not path.is_file():
        return None
    return sha256_bytes(path.read_bytes()) == sha256


def session_progress(session_dir, *, retry_dead: bool = False) -> SessionProgress:
    """Work out from the journal and raw/ which frames a session has and which are missing."""
    folder = Path(session_dir)
    data = load_session(folder)
    records, dark_record, dead = journaled_frames(folder)
    raw = folder / RAW_DIR
    done, changed = {}, {}
    for led, rec in records.items():
        path = folder / rec["file"]
        same = _matches(path, rec["sha256"])
        if same:
            done[led] = rec
        elif same is False:
            changed[f"LED {led}"] = path
    unjournaled = {}
    if raw.is_dir():
        for path in sorted(raw.iterdir()):
            m = _FRAME_RE.match(path.name)
            led = int(m.group(1)) if m else None
            if (m and m.group(2).lower() in FRAME_SUFFIXES and led not in done
                    and path not in changed.values()):
                unjournaled[led] = path
    if dark_record is not None:
        path = folder / dark_record["file"]
        same = _matches(path, dark_record["sha256"])
        if same is False:
            changed["dark frame"] = path
        if not same:
            dark_record = None
    if retry_dead:
        dead.clear()
    leds = list(data["leds"])
    missing = [i for i in leds if i not in done and i not in unjournaled and i not in dead]
    return SessionProgress(leds, done, unjournaled, sorted(dead & set(leds)), missing,
                           bool(data.get("dark")), dark_record is not None, dark_record, changed)
