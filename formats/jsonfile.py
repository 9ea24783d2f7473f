"""Reading a JSON file with one error line that names the file and the problem.

Python's :mod:`json` accepts more than JSON (RFC 8259). These readers refuse what it lets
through and no other JSON reader agrees on, naming the field (``materials[0].scale[3]``):

- ``NaN``, ``Infinity`` and ``-Infinity``, which are not JSON numbers;
- numbers beyond the range of a double (``1e999`` would read as infinity, a 400-digit integer
  would not convert to a float);
- a key twice in one object (JavaScript keeps the last value, other readers the first: which
  one a viewer uses is a guess, so neither is);
- nesting deeper than :data:`MAX_DEPTH` (Python's parser would fail with a RecursionError).

A file that is not UTF-8 is refused; a UTF-8 byte-order mark at the start is skipped, as
browsers' ``fetch().json()`` does (RFC 8259 lets a reader ignore it; editors on Windows add it).

Examples
--------
>>> import tempfile
>>> from pathlib import Path
>>> path = Path(tempfile.mkdtemp()) / "bad.json"
>>> _ = path.write_text('{"a": 1,}')
>>> read_json(path)  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
formats.errors.JsonFileError: .../bad.json: not valid JSON (Expecting property name enclosed in double quotes at line 1 column 9)
>>> read_json(path.with_name("none.json"), missing="not a capture session folder")  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
formats.errors.JsonFileError: .../none.json: no such file (not a capture session folder)
>>> parse_json('{"m": [{"s": [1, NaN]}]}', source="info.json")
Traceback (most recent call last):
...
formats.errors.JsonFileError: info.json: not valid JSON (m[0].s[1] is NaN, which JSON has no number for)
"""

from __future__ import annotations

import json
import math
import os
import stat
from pathlib import Path

from formats.errors import JsonFileError

__all__ = ["read_json", "decode_json", "parse_json", "MAX_DEPTH", "MAX_JSON_BYTES"]

#: The deepest nesting of arrays and objects a JSON file may have. rtiflow's own files nest
#: five levels at most; relight's ``info.json`` three.
MAX_DEPTH = 64

#: Python refuses to convert longer integers (``sys.get_int_max_str_digits``); any integer
#: past about 309 digits is beyond a double anyway.
_MAX_INT_DIGITS = 400


class _Refused:
    """A value that is not JSON, kept in place so the error can name the field holding it."""

    __slots__ = ("problem",)

    def __init__(self, problem: str) -> None:
        self.problem = problem


def _constant(name: str) -> _Refused:
    return _Refused(f"is {name}, which JSON has no number for")


def _float(text: str):
    value = float(text)
    return value if math.isfinite(value) else _Refused(f"is the number {text}, beyond the range of a double")


def _int(text: str):
    digits = text.lstrip("-")
    if len(digits) > _MAX_INT_DIGITS:
        return _Refused(f"is an integer of {len(digits)} digits, beyond the range of a double")
    value = int(text)
    try:
        float(value)
    except OverflowError:
        return _Refused(f"is an integer of {len(digits)} digits, beyond the range of a double")
    return value


def _object(pairs):
    out = {}
    for key, value in pairs:
        if key in out:
            value = _Refused("appears twice in its object (JSON readers disagree on which value wins)")
            out.pop(key)
        out[key] = value
    return out


def _path(parent: str, key) -> str:
    if isinstance(key, int):
        return f"{parent}[{key}]"
    return f"{parent}.{key}" if parent else str(key)


def _first_problem(data) -> str | None:
    """Return ``"<field> <problem>"`` for the first refused value or too-deep nesting, in document order."""
    stack = [(data, "", 0)]
    while stack:
        value, where, depth = stack.pop()
        if isinstance(value, _Refused):
            return f"{where or 'the value'} {value.problem}"
        if isinstance(value, (dict, list)):
            if depth >= MAX_DEPTH:
                top = where.split(".")[0].split("[")[0]
                return f"{top or 'the value'} is nested deeper than {MAX_DEPTH} levels"
            items = value.items() if isinstance(value, dict) else enumerate(value)
            stack.extend((item, _path(where, key), depth + 1) for key, item in reversed(list(items)))
    return None


#: The largest JSON file :func:`read_json` reads (info.json with an inline basis is well under it).
MAX_JSON_BYTES = 64 << 20


def decode_json(data: bytes, *, source, error: type[Exception] = JsonFileError, what: str = "file") -> dict:
    """Parse the bytes of a JSON file that must hold one object (UTF-8; a BOM is skipped).

    Examples
    --------
    >>> decode_json(b'{"title": "Coin"}', source="meta.json")
    {'title': 'Coin'}
    >>> decode_json(b'{"title": "Caf\\xe9"}', source="meta.json")
    Traceback (most recent call last):
    ...
    formats.errors.JsonFileError: meta.json: cannot read it (not UTF-8 text: byte 0xe9 at offset 14)
    """
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{source}: cannot read it (not UTF-8 text: byte 0x{data[exc.start]:02x} at offset "
                    f"{exc.start})") from None
    return parse_json(text, source=source, error=error, what=what)


def read_json(path, *, error: type[Exception] = JsonFileError, missing: str | None = None,
              what: str = "file", limit: int = MAX_JSON_BYTES) -> dict:
    """Read a UTF-8 JSON file that holds one object, and return it.

    Only a regular file is read (a FIFO or a device such as ``/dev/zero`` would hang the command
    or fill its memory), and at most ``limit`` bytes of it. A link given as ``path`` is followed.

    Parameters
    ----------
    path : str or Path
    error : exception class, optional
        What to raise (a library passes its own error type); the message is the same.
    missing : str, optional
        Added to the message when the file does not exist (what that means to the user).
    what : str, optional
        What the file is, for the messages.
    limit : int, optional
        The largest file read, in bytes.

    Returns
    -------
    dict

    Raises
    ------
    error
        ``"<path>: <problem>"`` — missing, not a regular file, unreadable, larger than
        ``limit``, not UTF-8, not JSON (see the module notes), or not an object.

    Examples
    --------
    >>> read_json("/dev/zero", what="metadata file")
    Traceback (most recent call last):
    ...
    formats.errors.JsonFileError: /dev/zero: the metadata file is not a regular file
    """
    path = Path(path)
    try:
        # O_NONBLOCK: opening a FIFO must not wait for a writer (no effect on regular files).
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise error(f"{path}: no such file" + (f" ({missing})" if missing else "")) from None
    except OSError as exc:
        raise error(f"{path}: cannot read it ({exc.strerror or exc})") from None
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise error(f"{path}: the {what} is not a regular file")
    with os.fdopen(fd, "rb") as handle:
        try:
            data = handle.read(limit + 1)
        except OSError as exc:
            raise error(f"{path}: cannot read it ({exc.strerror or exc})") from None
    if len(data) > limit:
        raise error(f"{path}: the {what} is larger than {limit} bytes")
    return decode_json(data, source=path, error=error, what=what)


def parse_json(text: str, *, source, error: type[Exception] = JsonFileError, what: str = "file") -> dict:
    """Parse JSON text that must hold one object; errors name ``source``, as :func:`read_json`'s.

    Examples
    --------
    >>> parse_json('{"x": 1}', source="a.dome")
    {'x': 1}
    >>> parse_json("[]", source="a.dome", what=".dome file")
    Traceback (most recent call last):
    ...
    formats.errors.JsonFileError: a.dome: the .dome file must hold a JSON object, not a list
    >>> parse_json('{"x": 1, "x": 2}', source="a.dome")
    Traceback (most recent call last):
    ...
    formats.errors.JsonFileError: a.dome: not valid JSON (x appears twice in its object (JSON readers disagree on which value wins))
    """
    if text.startswith("\ufeff"):
        text = text[1:]
    try:
        data = json.loads(text, parse_constant=_constant, parse_float=_float, parse_int=_int,
                          object_pairs_hook=_object)
    except json.JSONDecodeError as exc:
        raise error(f"{source}: not valid JSON ({exc.msg} at line {exc.lineno} column {exc.colno})") from None
    except RecursionError:
        raise error(f"{source}: not valid JSON (nested deeper than {MAX_DEPTH} levels)") from None
    problem = _first_problem(data)
    if problem is not None:
        raise error(f"{source}: not valid JSON ({problem})")
    if not isinstance(data, dict):
        raise error(f"{source}: the {what} must hold a JSON object, not a {type(data).__name__}")
    return data
