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


@pytest.mark.parametrize("header", ["bytes=1024-", "bytes=5000-6000", "bytes=-0"])
def test_unsatisfiable_ranges(served, header):
    _, port = served
    status, fields, _ = raw(port, "/obj/sub/data.bin", headers=f"Range: {header}\r\n")
    assert status == 416 and fields["Content-Range"] == "bytes */1024"


def test_ignored_ranges_send_the_whole_file(served):
    _, port = served
    for header in ("bytes=0-1,5-6", "bytes=9-3", "items=0-5"):
        status, fields, body = raw(port, "/obj/sub/data.bin", headers=f"Range: {header}\r\n")
        assert status == 200 and len(body) == 1024 and "Content-Range" not in fields
