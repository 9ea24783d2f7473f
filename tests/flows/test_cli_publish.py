"""``rtiflow publish`` and ``rtiflow serve`` through the real dispatcher and a real process."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import urllib.error
import urllib.request
from pathlib import Path

import pytest

from encode.bundle import write_bundle
from flows.cli import main
from publish.manifest import verify_manifest
from publish.siteindex import current_version
import encode_bundle_builders as builders  # tests/encode, on sys.path via conftest.py

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def bundle_dir(tmp_path):
    return write_bundle(tmp_path / "bundle", builders.build("bilinear", "mrgb", 12).bundle)


def test_publish_makes_the_object_folder(bundle_dir, tmp_path, capsys):
    site = tmp_path / "site"
    meta = tmp_path / "meta.json"
    meta.write_text(json.dumps({"object": "Coin", "institution": "Museum", "license": "CC BY"}))
    code = main(["publish", str(bundle_dir), str(site), "--id", "coin-1", "--title", "Gold coin", "--metadata", str(meta)])
    assert code == 0
    out = capsys.readouterr().out
    assert "coin-1/: v0001 (bilinear/mrgb 56x40, flat planes" in out
    folder = current_version(site, "coin-1")
    assert folder is not None and verify_manifest(folder) == []
    assert json.loads((site / "coin-1" / "metadata.json").read_text()) == {
        "title": "Gold coin", "object": "Coin", "institution": "Museum", "licence": "CC BY"}
    assert (site / "coin-1" / "index.html").is_file() and (site / "index.html").is_file()
    assert "Gold coin" in (site / "index.html").read_text()

    assert main(["publish", str(bundle_dir), str(site), "--id", "coin-1", "--keep", "1", "--tiles"]) == 0
    out = capsys.readouterr().out
    assert "v0002" in out and "DeepZoom tiles" in out and "removed old versions: v0001" in out
    assert json.loads((site / "coin-1" / "manifest.json").read_text())["layout"] == "deepzoom"


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ("plane", "plane_1.jpg: missing plane image"),
        ("id", "--id: object_id must start with a letter or digit"),
        ("meta", "meta.json: not valid JSON"),
        ("keep", "--keep: must be at least 1, got 0"),
    ],
)
def test_publish_errors_are_one_line(change, message, bundle_dir, tmp_path, capsys):
    site = tmp_path / "site"
    args = ["publish", str(bundle_dir), str(site), "--id", "obj"]
    if change == "plane":
        os.remove(bundle_dir / "plane_1.jpg")
    elif change == "id":
        args[-1] = "../up"
    elif change == "meta":
        (tmp_path / "meta.json").write_text("{oops")
        args += ["--metadata", str(tmp_path / "meta.json")]
    else:
        args += ["--keep", "0"]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("rtiflow publish: error: ") and message in err and err.count("\n") == 1
    assert not site.exists()


def test_serve_runs_on_loopback_until_interrupted(bundle_dir, tmp_path):
    site = tmp_path / "site"
    assert main(["publish", str(bundle_dir), str(site), "--id", "obj"]) == 0
    (tmp_path / "private.txt").write_text("private")
    proc = subprocess.Popen([sys.executable, "-m", "flows", "serve", str(site), "--port", "0"], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert line.startswith(f"serving {site} at http://127.0.0.1:"), line + proc.stderr.read()
        url = line.split(" at ", 1)[1].split()[0]
        with urllib.request.urlopen(url + "obj/") as reply:
            assert reply.status == 200 and b"rti-canvas" in reply.read()
        with urllib.request.urlopen(url + "obj/info.json") as reply:
            assert reply.headers["Content-Type"] == "application/json"
        with pytest.raises(urllib.error.HTTPError) as refused:
            urllib.request.urlopen(url + "%2e%2e/private.txt")
        assert refused.value.code == 403
    finally:
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    shutil.rmtree(site)
