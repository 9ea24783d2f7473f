"""Object metadata shown next to a published image (title, object, institution, licence, ...).

Metadata is a flat mapping of short texts. :func:`normalise_metadata` accepts a few common
spellings (``license``, ``date``), turns numbers into text, drops empty values and refuses
nested structures, so that what reaches the site is plain text. The viewer shows it with
``textContent`` and the site index escapes it: markup in metadata is displayed, never run.

Examples
--------
>>> normalise_metadata({"Title": "Coin", "license": "CC BY 4.0", "date": 2024, "notes": ""})
{'title': 'Coin', 'capture_date': '2024', 'licence': 'CC BY 4.0'}
"""

from __future__ import annotations

import math
import re
import unicodedata
from collections.abc import Mapping
from pathlib import Path

from formats.jsonfile import read_json
from publish.errors import MetadataError

__all__ = ["FIELDS", "MAX_TITLE_CHARS", "MAX_VALUE_CHARS", "normalise_metadata", "read_metadata", "text_problem"]

#: The fields the viewer labels, in display order (others are shown after them).
FIELDS = ("title", "object", "institution", "creator", "capture_date", "licence", "credit", "description")

ALIASES = {
    "license": "licence",
    "date": "capture_date",
    "captured": "capture_date",
    "capture_date": "capture_date",
    "name": "title",
    "owner": "institution",
    "rights": "licence",
}

#: The one limit of a title, wherever it comes from (``--title``, ``title=``, a metadata file).
MAX_TITLE_CHARS = 500
#: The limit of every other field's text.
MAX_VALUE_CHARS = 10_000
MAX_KEY_CHARS = 64
#: At most this many fields, and a metadata file of at most this many bytes.
MAX_FIELDS = 100
MAX_FILE_BYTES = 1 << 20
#: Numbers are exact integers of JSON (±2**53) or finite floats no larger.
MAX_NUMBER = 2**53
_KEY = re.compile(r"[a-z][a-z0-9_]*")
#: Control characters a multi-line field may hold (a title holds none).
_TEXT_CONTROLS = "\t\n\r"


def _shown(value, limit: int = 40) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 1] + "…"


def text_problem(text: str, *, field: str = "value") -> str | None:
    r"""Return what is wrong with ``text`` as the value of ``field``, or None when it can be published.

    The one rule for every text that reaches the site, the title from the command line included:
    valid Unicode (no undecodable bytes from the command line), no control characters (a field
    other than the title may hold tabs and line breaks), at most :data:`MAX_TITLE_CHARS`
    characters for the title and :data:`MAX_VALUE_CHARS` for the others (after stripping).

    Examples
    --------
    >>> text_problem("A coin", field="title") is None
    True
    >>> text_problem("x" * 501, field="title")
    'is longer than 500 characters (501)'
    >>> text_problem("bad\udcff", field="title")
    'is not valid UTF-8 text (it holds undecodable bytes)'
    >>> text_problem("a\x1b[31m", field="credit")
    "holds the control character '\\x1b'"
    """
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return "is not valid UTF-8 text (it holds undecodable bytes)"
    limit = MAX_TITLE_CHARS if field == "title" else MAX_VALUE_CHARS
    if len(text) > limit:
        return f"is longer than {limit} characters ({len(text)})"
    allowed = "" if field == "title" else _TEXT_CONTROLS
    for char in text:
        category = unicodedata.category(char)
        if (category == "Cc" and char not in allowed) or (field == "title" and category in ("Zl", "Zp")):
            return f"holds the control character {char!r}"
    return None


def _key(raw: str, source: str) -> str:
    problem = text_problem(raw, field="key")
    if problem:
        raise MetadataError(f"{source}: a field name {problem}")
    key = re.sub(r"[\s\-]+", "_", raw.strip().lower())
    key = ALIASES.get(key, key)
    if not _KEY.fullmatch(key) or len(key) > MAX_KEY_CHARS:
        raise MetadataError(
            f"{source}: field name {_shown(raw)} must be letters, digits and underscores "
            f"(at most {MAX_KEY_CHARS})")
    return key


def _number(raw_key: str, value, source: str) -> str:
    if isinstance(value, float) and not math.isfinite(value):
        raise MetadataError(f"{source}: field {_shown(raw_key)} is not a finite number")
    if abs(value) > MAX_NUMBER:
        raise MetadataError(f"{source}: field {_shown(raw_key)} is a number larger than 2**53")
    return str(value)


def normalise_metadata(data: Mapping, *, source: str = "metadata") -> dict[str, str]:
    """Return ``data`` as a flat ``{field: text}`` mapping, known fields first.

    Parameters
    ----------
    data : mapping
        Field names to strings or numbers (lists of strings are joined with ", ").
    source : str, optional
        Name used in error messages (the metadata file).

    Returns
    -------
    dict of str to str

    Raises
    ------
    MetadataError
        For a nested value, a bad field name, a field given twice (``license`` and ``licence``),
        a number that is not finite or larger than 2**53, a text that breaks :func:`text_problem`,
        or more than :data:`MAX_FIELDS` fields. The message names ``source`` and the field.

    Examples
    --------
    >>> normalise_metadata({"title": {"en": "x"}}, source="meta.json")
    Traceback (most recent call last):
    ...
    publish.errors.MetadataError: meta.json: field 'title' must be text or a number
    >>> normalise_metadata({"license": "CC0", "licence": "CC BY"}, source="meta.json")
    Traceback (most recent call last):
    ...
    publish.errors.MetadataError: meta.json: fields 'license' and 'licence' are the same field
    """
    if not isinstance(data, Mapping):
        raise MetadataError(f"{source}: metadata must be a JSON object of fields")
    if len(data) > MAX_FIELDS:
        raise MetadataError(f"{source}: has {len(data)} fields, at most {MAX_FIELDS}")
    out: dict[str, str] = {}
    raw_of: dict[str, str] = {}
    for raw_key, value in data.items():
        if not isinstance(raw_key, str):
            raise MetadataError(f"{source}: field names must be text")
        key = _key(raw_key, source)
        if key in raw_of:
            raise MetadataError(f"{source}: fields {_shown(raw_of[key])} and {_shown(raw_key)} are the same field")
        raw_of[key] = raw_key
        if value is None:
            continue
        if isinstance(value, bool):
            text = "yes" if value else "no"
        elif isinstance(value, (int, float)):
            text = _number(raw_key, value, source)
        elif isinstance(value, str):
            text = value
        elif isinstance(value, list) and all(isinstance(v, str) for v in value):
            text = ", ".join(value)
        else:
            raise MetadataError(f"{source}: field {_shown(raw_key)} must be text or a number")
        text = text.strip()
        problem = text_problem(text, field=key)
        if problem:
            raise MetadataError(f"{source}: field {_shown(raw_key)} {problem}")
        if text:
            out[key] = text
    ordered = {k: out[k] for k in FIELDS if k in out}
    ordered.update({k: v for k, v in out.items() if k not in ordered})
    return ordered


def read_metadata(path) -> dict[str, str]:
    """Read a metadata JSON file and normalise it.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    dict of str to str

    Raises
    ------
    MetadataError
        If the file is missing, not a regular file, larger than :data:`MAX_FILE_BYTES`, not
        UTF-8 JSON (a key twice, ``NaN``, an integer of thousands of digits included), or not a
        flat object of texts.

    Examples
    --------
    >>> read_metadata("/nonexistent/meta.json")
    Traceback (most recent call last):
    ...
    publish.errors.MetadataError: /nonexistent/meta.json: no such file
    """
    path = Path(path)
    data = read_json(path, error=MetadataError, what="metadata file", limit=MAX_FILE_BYTES)
    return normalise_metadata(data, source=str(path))
