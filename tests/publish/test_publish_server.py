"""The preview server: 127.0.0.1 only, nothing outside the site, Range requests, content types."""

from __future__ import annotations

import http.client
import os
import socket

import pytest

from publish.errors import SiteError
from publish.server import make_server, serve_site

SECRET = b"top secret outside the site\n"


@pytest.fixture
def served(tmp_path):
    site = tmp_path / "site"
    (site / "obj" / "sub").mkdir(parents=True)
    (site / "obj" / "index.html").write_text("<!doctype html><p>object</p>")
    (site / "obj" / "info.json").write_text('{"type": "ptm"}')
    (site / "obj" / "viewer.js").write_text("export {};")
    (site / "obj" / "plane_0.dzi").write_text("<Image/>")
    (site / "obj" / "sub" / "data.bin").write_bytes(bytes(range(256)) * 4)
    (site / ".lock").write_text("")
    (tmp_path / "secret.txt").write_bytes(SECRET)
    (tmp_path / "outside").mkdir()
    (tmp_path / "outside" / "secret.txt").write_bytes(SECRET)
    os.symlink(tmp_path / "outside", site / "escape")  # points out of the site: refused
    os.symlink(tmp_path / "secret.txt", site / "obj" / "leak.txt")
    os.symlink("obj", site / "alias")  # points inside: served
    with serve_site(site) as (server, url):
        yield server, server.server_address[1]


def raw(port, target, *, method="GET", headers=""):
    """Send one raw request line (nothing normalised on the way) and return (status, headers, body)."""
    with socket.create_connection(("127.0.0.1", port), timeout=5) as sock:
        sock.sendall(f"{method} {target} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n{headers}\r\n".encode())
        data = b""
        while chunk := sock.recv(65536):
            data += chunk
    head, _, body = data.partition(b"\r\n\r\n")
    lines = head.decode("latin-1").split("\r\n")
    fields = dict(line.split(": ", 1) for line in lines[1:])
    return int(lines[0].split()[1]), fields, body


def test_listens_on_loopback_only(served):
    server, _ = served
    assert server.server_address[0] == "127.0.0.1"
    with pytest.raises(ValueError, match="port"):
        make_server(".", port=70000)
    with pytest.raises(SiteError, match="not a folder"):
        make_server("/nonexistent/site")


@pytest.mark.parametrize(
    "target",
    [
        "/../secret.txt",
        "/obj/../../secret.txt",
        "/%2e%2e/secret.txt",
        "/%2E%2E%2Fsecret.txt",
        "/obj/%2e%2e/%2e%2e/secret.txt",
        "/..%2fsecret.txt",
        "/obj/..%5c..%5csecret.txt",
        "/escape/secret.txt",
        "/obj/leak.txt",
        "http://127.0.0.1/../secret.txt",
        "/.lock",
        "/obj/%00.html",
        "secret.txt",
    ],
)
def test_paths_outside_the_site_are_refused(served, target):
    _, port = served
    status, _, body = raw(port, target)
    assert status in (400, 403, 404), (target, status)
    assert SECRET not in body


def test_absolute_paths_stay_inside_the_site(served, tmp_path):
    _, port = served
    status, _, body = raw(port, str(tmp_path / "secret.txt"))
    assert status == 404 and SECRET not in body
    assert raw(port, "//etc/passwd")[0] == 404


def test_files_folders_and_symlinks_inside(served):
    _, port = served
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
    for path, kind in [("/obj/index.html", "text/html; charset=utf-8"), ("/obj/info.json", "application/json"),
                       ("/obj/viewer.js", "text/javascript; charset=utf-8"), ("/obj/plane_0.dzi", "application/xml"),
                       ("/alias/info.json", "application/json"), ("/obj/?x=1", "text/html; charset=utf-8")]:
        conn.request("GET", path)
        reply = conn.getresponse()
        body = reply.read()
        assert reply.status == 200, path
        assert reply.getheader("Content-Type") == kind
        assert reply.getheader("Accept-Ranges") == "bytes"
        assert int(reply.getheader("Content-Length")) == len(body)
    conn.request("GET", "/obj")
    reply = conn.getresponse()
    reply.read()
    assert reply.status == 301 and reply.getheader("Location") == "/obj/"
    conn.request("GET", "/obj/sub/")  # a folder without index.html: no listing
    reply = conn.getresponse()
    assert reply.status == 404 and b"data.bin" not in reply.read()
    conn.request("HEAD", "/obj/sub/data.bin")
    reply = conn.getresponse()
    assert reply.status == 200 and reply.getheader("Content-Length") == "1024" and reply.read() == b""
    conn.close()


@pytest.mark.parametrize(
    ("header", "status", "span"),
    [("bytes=0-9", 206, (0, 9)), ("bytes=1000-", 206, (1000, 1023)), ("bytes=-24", 206, (1000, 1023)),
     ("bytes=1020-5000", 206, (1020, 1023)), ("bytes=0-0", 206, (0, 0))],
)
def test_range_requests(served, header, status, span):
    _, port = served
    got, fields, body = raw(port, "/obj/sub/data.bin", headers=f"Range: {header}\r\n")
    start, end = span
    assert got == status
    assert fields["Content-Range"] == f"bytes {start}-{end}/1024"
    assert body == (bytes(range(256)) * 4)[start : end + 1]
    assert fields["Content-Length"] == str(end - start + 1)


@pytest.mark.parametrize(
    "header",
    ["bytes=1024-", "bytes=5000-6000", "bytes=-0",
     # malformed bytes ranges (RFC 9110 lets a server reject them): 416, never a dropped connection
     "bytes=9-3", "bytes=", "bytes=-", "bytes=x-5", "bytes=0-5;x", "bytes=0-1,9-3", "bytes 0-5", "=0-5", "",
     # positions beyond any file offset, up to thousands of digits
     "bytes=" + "9" * 5000 + "-", "bytes=0-" + "9" * 5000, "bytes=-" + "9" * 5000, "bytes=9223372036854775808-"],
    ids=lambda h: h if len(h) < 30 else h[:20] + f"...({len(h)})",
)
def test_unsatisfiable_ranges(served, header):
    _, port = served
    for method in ("GET", "HEAD"):
        status, fields, body = raw(port, "/obj/sub/data.bin", method=method, headers=f"Range: {header}\r\n")
        assert status == 416 and fields["Content-Range"] == "bytes */1024", (method, status)
        assert bytes(range(256)) not in body


def test_ignored_ranges_send_the_whole_file(served):
    _, port = served
    # A well-formed multi-range request may get the whole file; another range unit must be ignored.
    for header in ("bytes=0-1,5-6", "items=0-5", "bytes=0-1, ,5-6"):
        status, fields, body = raw(port, "/obj/sub/data.bin", headers=f"Range: {header}\r\n")
        assert status == 200 and len(body) == 1024 and "Content-Range" not in fields


def test_the_connection_survives_a_huge_range(served):
    """Keep-alive: after a 416 for a range of thousands of digits, the same connection still serves."""
    _, port = served
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
    conn.request("GET", "/obj/sub/data.bin", headers={"Range": "bytes=" + "1" * 4000 + "-"})
    reply = conn.getresponse()
    reply.read()
    assert reply.status == 416 and reply.getheader("Content-Range") == "bytes */1024"
    conn.request("GET", "/obj/sub/data.bin", headers={"Range": "bytes=0-3"})
    reply = conn.getresponse()
    assert reply.status == 206 and reply.read() == bytes(range(4))
    conn.close()


def test_special_files_are_not_served(served, tmp_path):
    """A FIFO inside the site answers 404 at once instead of holding a thread forever."""
    _, port = served
    os.mkfifo(tmp_path / "site" / "obj" / "pipe.bin")
    status, _, _ = raw(port, "/obj/pipe.bin")
    assert status == 404
