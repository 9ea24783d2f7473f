"""A local preview server for a published site.

:func:`serve_site` runs an HTTP server on 127.0.0.1 (never another interface) in a background
thread and yields its base URL. It serves only files inside the site folder:

- ``..`` segments (raw or percent-encoded), backslashes, NUL bytes and hidden names (a segment
  starting with ``.``, such as publish's temporary folders) are refused;
- the path is resolved with symlinks followed and must stay inside the site folder, so the
  per-object symlinks publish maintains work while a symlink pointing outside is refused;
- a path longer than 4096 characters gets ``414``; a file-system error while resolving, ``404``;
- folders answer with their ``index.html`` (a folder URL without its trailing slash is
  redirected), never with a listing.

``GET`` and ``HEAD`` are answered with the right ``Content-Type``, ``Accept-Ranges: bytes`` and
single-range requests (``206`` with ``Content-Range``). A ``bytes`` range that cannot be served
— unsatisfiable, malformed (``bytes=9-3``, ``bytes=x``, ``bytes=``), or with a position beyond
any file offset (more than 2**63 − 1, such as thousands of digits) — gets ``416`` with
``Content-Range: bytes */size`` (RFC 9110 §14.2 and §15.5.17 let a server reject an invalid
ranges-specifier, a sign of a broken client or an attack). A well-formed multi-range request gets
the whole file, and a range unit other than ``bytes`` is ignored, as RFC 9110 requires. Files
are opened without following a last link and only when regular (a FIFO never blocks a thread).

Examples
--------
>>> import tempfile, urllib.request
>>> from pathlib import Path
>>> site = Path(tempfile.mkdtemp())
>>> _ = (site / "hello.txt").write_text("hello")
>>> with serve_site(site) as (server, url):
...     with urllib.request.urlopen(url + "hello.txt") as reply:
...         reply.status, reply.headers["Content-Type"], reply.read()
(200, 'text/plain; charset=utf-8', b'hello')
"""

from __future__ import annotations

import contextlib
import email.utils
import http.server
import logging
import os
import re
import threading
from stat import S_ISREG
import urllib.parse
from collections.abc import Iterator
from pathlib import Path

from publish.errors import SiteError

__all__ = ["serve_site", "make_server", "SiteRequestHandler", "content_type"]

LOG = logging.getLogger("publish.server")

#: Content types by file suffix; text types carry their charset.
CONTENT_TYPES = {
    ".html": "text/html; charset=utf-8",
    ".htm": "text/html; charset=utf-8",
    ".js": "text/javascript; charset=utf-8",
    ".mjs": "text/javascript; charset=utf-8",
    ".css": "text/css; charset=utf-8",
    ".json": "application/json",
    ".jpg": "image/jpeg",
    ".jpeg": "image/jpeg",
    ".png": "image/png",
    ".webp": "image/webp",
    ".avif": "image/avif",
    ".svg": "image/svg+xml",
    ".ico": "image/x-icon",
    ".dzi": "application/xml",
    ".xml": "application/xml",
    ".txt": "text/plain; charset=utf-8",
    ".md": "text/markdown; charset=utf-8",
    ".tzi": "application/json",
    ".tzb": "application/octet-stream",
    ".bin": "application/octet-stream",
}

_SPEC = re.compile(r"([0-9]*)[ \t]*-[ \t]*([0-9]*)")
_UNIT = re.compile(r"[!#$%&'*+.^_`|~0-9A-Za-z-]+")
#: The longest decoded URL path served (Linux's PATH_MAX): longer ones get 414.
MAX_PATH_CHARS = 4096
#: The largest byte position a range may name: the largest file offset (off_t) there is.
MAX_POSITION = 2**63 - 1
_CHUNK = 1 << 16


def content_type(path) -> str:
    """Return the ``Content-Type`` for a file name.

    Examples
    --------
    >>> content_type("viewer.js"), content_type("plane_0.DZI"), content_type("x.bin2")
    ('text/javascript; charset=utf-8', 'application/xml', 'application/octet-stream')
    """
    return CONTENT_TYPES.get(Path(str(path)).suffix.lower(), "application/octet-stream")


def _position(digits: str) -> int | None:
    """The number ``digits`` stands for, or None when it exceeds :data:`MAX_POSITION`."""
    digits = digits.lstrip("0") or "0"
    if len(digits) > len(str(MAX_POSITION)) or int(digits) > MAX_POSITION:
        return None
    return int(digits)


def parse_range(header: str | None, size: int):
    """Interpret a ``Range`` header for a file of ``size`` bytes (RFC 9110 §14.1–14.2).

    Returns
    -------
    None
        Serve the whole file: no header, a range unit other than ``bytes`` (which RFC 9110 says
        to ignore), or a well-formed multi-range request (serving all of it is allowed).
    (start, end)
        Inclusive byte range to send with ``206``.
    "unsatisfiable"
        Answer ``416`` with ``Content-Range: bytes */size``: no byte of the file in the range, a
        malformed ``bytes`` ranges-specifier, or a position beyond any file offset.

    Examples
    --------
    >>> parse_range("bytes=0-9", 100), parse_range("bytes=90-", 100), parse_range("bytes=-5", 100)
    ((0, 9), (90, 99), (95, 99))
    >>> parse_range("bytes=100-", 100), parse_range("bytes=0-1,5-6", 100), parse_range(None, 100)
    ('unsatisfiable', None, None)
    >>> parse_range("bytes=9-3", 100), parse_range("bytes=" + "9" * 5000 + "-", 100), parse_range("items=0-5", 100)
    ('unsatisfiable', 'unsatisfiable', None)
    """
    if header is None:
        return None
    unit, sep, range_set = header.strip().partition("=")
    unit = unit.strip()
    if sep and _UNIT.fullmatch(unit) and unit.lower() != "bytes":
        return None  # another range unit: a server MUST ignore it
    if not sep or not unit:
        return "unsatisfiable"  # not a ranges-specifier at all
    specs = [part.strip() for part in range_set.split(",") if part.strip()]  # empty list elements are ignored
    if not specs:
        return "unsatisfiable"
    parsed = []
    for spec in specs:
        match = _SPEC.fullmatch(spec)
        if match is None or not any(match.groups()):
            return "unsatisfiable"
        first, last = match.groups()
        first_pos = _position(first) if first else -1
        last_pos = _position(last) if last else -1
        if first_pos is None or last_pos is None:
            return "unsatisfiable"  # beyond any file offset: thousands of digits, say
        if first and last and last_pos < first_pos:
            return "unsatisfiable"  # an invalid range-spec
        parsed.append((first_pos, last_pos))
    if len(parsed) > 1:
        return None  # well-formed multi-range: the whole file is a valid answer
    first_pos, last_pos = parsed[0]
    if first_pos < 0:  # suffix range: the last N bytes
        if last_pos == 0 or size == 0:
            return "unsatisfiable"
        return (max(0, size - last_pos), size - 1)
    if first_pos >= size:
        return "unsatisfiable"
    end = last_pos if last_pos >= 0 else size - 1
    return (first_pos, min(end, size - 1))


class SiteRequestHandler(http.server.BaseHTTPRequestHandler):
    """Answers ``GET``/``HEAD`` for files inside ``server.site_root``."""

    server_version = "rtiflow-serve"
    protocol_version = "HTTP/1.1"
    # TCP_NODELAY: without it the last short segment of each reply waits for the client's
    # delayed ACK (about 40 ms on Linux), which made every tile of a pyramid take ~40 ms.
    disable_nagle_algorithm = True

    def log_message(self, format, *args):  # noqa: A002 - the base class's signature
        LOG.debug("%s %s", self.address_string(), format % args)

    # ------------------------------------------------------------------ resolving paths
    def _resolve(self) -> tuple[Path | None, int, str]:
        """Return (file, status, message); file is None when status is an error or redirect."""
        raw = self.path
        if raw.startswith(("http://", "https://")):
            raw = urllib.parse.urlsplit(raw).path or "/"
        if not raw.startswith("/"):
            return None, 400, "request target must be a path"
        path_part = raw.split("?", 1)[0].split("#", 1)[0]
        try:
            decoded = urllib.parse.unquote(path_part, errors="strict")
        except UnicodeDecodeError:
            return None, 400, "path is not valid UTF-8"
        if "\x00" in decoded or "\\" in decoded:
            return None, 400, "bad character in path"
        segments = [s for s in decoded.split("/") if s]
        for segment in segments + [s for s in path_part.split("/") if s]:
            if segment in (".", ".."):
                return None, 403, "path traversal refused"
            if segment.startswith("."):
                return None, 404, "not found"
        if len(decoded) > MAX_PATH_CHARS:
            return None, 414, "path too long"
        root = self.server.site_root
        candidate = root.joinpath(*segments)
        try:  # any error of the file system (a name too long, a loop) is a plain 404
            resolved = candidate.resolve(strict=False)
            if resolved != root and not resolved.is_relative_to(root):
                return None, 403, "outside the site"
            if resolved.is_dir():
                if not decoded.endswith("/"):
                    return None, 301, raw.split("?", 1)[0] + "/"
                resolved = resolved / "index.html"
                if not resolved.resolve().is_relative_to(root):
                    return None, 403, "outside the site"
            if not resolved.is_file():
                return None, 404, "not found"
        except (OSError, RuntimeError, ValueError):
            return None, 404, "not found"
        return resolved, 200, ""

    def _error(self, status: int, message: str, *, head: bool, extra: dict | None = None) -> None:
        body = f"{status} {message}\n".encode()
        self.send_response(status)
        self.send_header("Content-Type", "text/plain; charset=utf-8")
        self.send_header("Content-Length", str(len(body)))
        self.send_header("X-Content-Type-Options", "nosniff")
        for key, value in (extra or {}).items():
            self.send_header(key, value)
        self.end_headers()
        if not head:
            self.wfile.write(body)

    def _serve(self, *, head: bool) -> None:
        file, status, message = self._resolve()
        if status == 301:
            self.send_response(301)
            self.send_header("Location", message)
            self.send_header("Content-Length", "0")
            self.end_headers()
            return
        if file is None:
            self._error(status, message, head=head)
            return
        try:
            # No link followed at the last step (resolved paths hold none: one swapped in since
            # is refused), and O_NONBLOCK so a FIFO cannot hang the thread; regular files only.
            fd = os.open(file, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
        except OSError:
            self._error(404, "not found", head=head)
            return
        handle = os.fdopen(fd, "rb")
        with handle:
            stat = os.fstat(handle.fileno())
            if not S_ISREG(stat.st_mode):
                self._error(404, "not found", head=head)
                return
            size = stat.st_size
            wanted = parse_range(self.headers.get("Range"), size)
            if wanted == "unsatisfiable":
                self._error(416, "range not satisfiable", head=head, extra={"Content-Range": f"bytes */{size}"})
                return
            start, end = (0, size - 1) if wanted is None else wanted
            length = max(0, end - start + 1)
            self.send_response(200 if wanted is None else 206)
            self.send_header("Content-Type", content_type(file))
            self.send_header("Content-Length", str(length))
            self.send_header("Accept-Ranges", "bytes")
            self.send_header("Last-Modified", email.utils.formatdate(stat.st_mtime, usegmt=True))
            self.send_header("Cache-Control", "no-cache")
            self.send_header("X-Content-Type-Options", "nosniff")
            if wanted is not None:
                self.send_header("Content-Range", f"bytes {start}-{end}/{size}")
            self.end_headers()
            if head:
                return
            handle.seek(start)
            left = length
            while left > 0:
                chunk = handle.read(min(_CHUNK, left))
                if not chunk:
                    break
                self.wfile.write(chunk)
                left -= len(chunk)

    def do_GET(self):  # noqa: N802 - http.server's naming
        self._serve(head=False)

    def do_HEAD(self):  # noqa: N802
        self._serve(head=True)


class _SiteServer(http.server.ThreadingHTTPServer):
    daemon_threads = True
    allow_reuse_address = True

    def __init__(self, site_root: Path, port: int):
        self.site_root = site_root
        super().__init__(("127.0.0.1", port), SiteRequestHandler)

    def handle_error(self, request, client_address):  # a client hanging up is not an error
        LOG.debug("request from %s failed", client_address, exc_info=True)


def make_server(site_dir, *, port: int = 0) -> http.server.ThreadingHTTPServer:
    """Return a server for ``site_dir`` bound to ``127.0.0.1:port`` (0: any free port), not started.

    Raises
    ------
    ValueError
        If ``port`` is not an integer in 0..65535.
    SiteError
        If ``site_dir`` is not a folder, or the port cannot be bound.

    Examples
    --------
    >>> import tempfile
    >>> server = make_server(tempfile.mkdtemp())
    >>> server.server_address[0]
    '127.0.0.1'
    >>> server.server_close()
    """
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise ValueError(f"port must be an integer in 0..65535, got {port!r}")
    root = Path(site_dir)
    if not root.is_dir():
        raise SiteError(f"{root}: not a folder")
    try:
        return _SiteServer(root.resolve(), port)
    except OSError as exc:
        raise SiteError(f"cannot listen on 127.0.0.1:{port}: {exc}") from exc


@contextlib.contextmanager
def serve_site(site_dir, *, port: int = 0) -> Iterator[tuple[http.server.ThreadingHTTPServer, str]]:
    """Serve ``site_dir`` on 127.0.0.1 in a background thread while the block runs.

    Parameters
    ----------
    site_dir : str or Path
        The site folder (or any folder of static files).
    port : int, optional
        TCP port; 0 picks a free one.

    Yields
    ------
    (server, url)
        The running server and its base URL, ``http://127.0.0.1:<port>/``.
    """
    server = make_server(site_dir, port=port)
    thread = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.05}, name="rtiflow-serve", daemon=True)
    thread.start()
    try:
        yield server, f"http://127.0.0.1:{server.server_address[1]}/"
    finally:
        server.shutdown()
        server.server_close()
        thread.join(timeout=5)
