"""Reading a JSON file with one error line that names the file and the problem.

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
"""

from __future__ import annotations

import json
from pathlib import Path

from formats.errors import JsonFileError

__all__ = ["read_json", "parse_json"]


def read_json(path, *, error: type[Exception] = JsonFileError, missing: str | None = None,
              what: str = "file") -> dict:
    """Read a UTF-8 JSON file that holds one object, and return it.

    Parameters
    ----------
    path : str or Path
    error : exception class, optional
        What to raise (a library passes its own error type); the message is the same.
    missing : str, optional
        Added to the message when the file does not exist (what that means to the user).
    what : str, optional
        What the file is, for the message when it does not hold a JSON object.

    Returns
    -------
    dict

    Raises
    ------
    error
        ``"<path>: <problem>"`` — missing, unreadable, not UTF-8, not JSON, or not an object.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(f"{path}: no such file" + (f" ({missing})" if missing else "")) from None
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else exc
        raise error(f"{path}: cannot read it ({reason})") from None
    return parse_json(text, source=path, error=error, what=what)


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
    """
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise error(f"{source}: not valid JSON ({exc.msg} at line {exc.lineno} column {exc.colno})") from None
    if not isinstance(data, dict):
        raise error(f"{source}: the {what} must hold a JSON object, not a {type(data).__name__}")
    return data
