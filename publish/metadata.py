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

import re
from collections.abc import Mapping
from pathlib import Path

from formats.jsonfile import read_json
from publish.errors import MetadataError

__all__ = ["FIELDS", "normalise_metadata", "read_metadata"]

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

MAX_VALUE_CHARS = 10_000
MAX_KEY_CHARS = 64
_KEY = re.compile(r"^[a-z][a-z0-9_]*$")


def _key(raw: str, source: str) -> str:
    key = re.sub(r"[\s\-]+", "_", raw.strip().lower())
    key = ALIASES.get(key, key)
    if not _KEY.match(key) or len(key) > MAX_KEY_CHARS:
        raise MetadataError(f"{source}: field name {raw!r} must be letters, digits and underscores")
    return key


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
        For a nested value, a bad field name or an overlong text.

    Examples
    --------
    >>> normalise_metadata({"title": {"en": "x"}}, source="meta.json")
    Traceback (most recent call last):
    ...
    publish.errors.MetadataError: meta.json: field 'title' must be text or a number
    """
    if not isinstance(data, Mapping):
        raise MetadataError(f"{source}: metadata must be a JSON object of fields")
    out: dict[str, str] = {}
    for raw_key, value in data.items():
        if not isinstance(raw_key, str):
            raise MetadataError(f"{source}: field names must be text")
        key = _key(raw_key, source)
        if value is None:
            continue
        if isinstance(value, bool):
            text = "yes" if value else "no"
        elif isinstance(value, (int, float)):
            text = str(value)
        elif isinstance(value, str):
            text = value
        elif isinstance(value, list) and all(isinstance(v, str) for v in value):
            text = ", ".join(value)
        else:
            raise MetadataError(f"{source}: field {raw_key!r} must be text or a number")
        text = text.strip()
        if len(text) > MAX_VALUE_CHARS:
            raise MetadataError(f"{source}: field {raw_key!r} is longer than {MAX_VALUE_CHARS} characters")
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
        If the file is missing, not UTF-8 JSON, or not a flat object of texts.

    Examples
    --------
    >>> read_metadata("/nonexistent/meta.json")
    Traceback (most recent call last):
    ...
    publish.errors.MetadataError: /nonexistent/meta.json: no such file
    """
    path = Path(path)
    data = read_json(path, error=MetadataError, what="metadata file")
    return normalise_metadata(data, source=str(path))
