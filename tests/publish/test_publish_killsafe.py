"""kill -9 during a publication leaves the previous version intact, valid and served."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
import textwrap
import time
import urllib.request
from pathlib import Path

import pytest

from publish.manifest import verify_manifest
from publish.server import serve_site
from publish.site import publish_bundle
from publish.siteindex import VERSIONS_DIR, current_version

ROOT = Path(__file__).resolve().parents[2]

DRIVER = textwrap.dedent(
    """
    import sys
    from publish.site import publish_bundle

    def progress(done, total):
        print("progress", done, total, flush=True)

    print("start", flush=True)
    publish_bundle(sys.argv[1], sys.argv[2], "obj", tiles=True, tile_size=128, keep=20, progress=progress)
    print("done", flush=True)
    """
)


def _start(bundle, site):
    return subprocess.Popen([sys.executable, "-c", DRIVER, str(bundle), str(site)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _check_served(site: Path, url: str) -> str:
    """The current version is complete on disk and over HTTP; return its name."""
    folder = current_version(site, "obj")
    assert folder is not None, "SITE/obj no longer points to a version"
    assert verify_manifest(folder) == []
    with urllib.request.urlopen(url + "obj/manifest.json") as reply:
        manifest = json.loads(reply.read())
    assert manifest["version"] == folder.name
    for name, entry in manifest["files"].items():
        with urllib.request.urlopen(url + "obj/" + name) as reply:
            assert hashlib.sha256(reply.read()).hexdigest() == entry["sha256"], name
    with urllib.request.urlopen(url + "index.html") as reply:
        assert b'href="obj/"' in reply.read()
    return folder.name


@pytest.mark.parametrize("trial", ["lines", "timer"])
def test_kill_during_publish_keeps_a_valid_site(trial, bundle_factory, tmp_path):
    site = tmp_path / "site"
    publish_bundle(bundle_factory("hsh", "rgb", 12), site, "obj")
    new = bundle_factory("ptm", "rgb", 18, width=512, height=512, texture=0.2)
    # Kill after the n-th line of progress, or after a delay: the moments spread over the build,
    # the rename, the symlink switch, the pruning and the index rebuild.
    moments = [1, 2, 4, 6, 7] if trial == "lines" else [0.3, 0.45, 0.6, 0.9, 1.15]
    interrupted, outcomes = 0, []
    with serve_site(site) as (_server, url):
        assert _check_served(site, url) == "v0001"
        for moment in moments:
            proc = _start(new, site)
            if trial == "lines":
                for _ in range(moment):
                    if not proc.stdout.readline():
                        break
            else:
                time.sleep(moment)
            finished = proc.poll() is not None
            proc.kill()  # SIGKILL, like kill -9
            proc.wait(timeout=30)
            proc.stdout.close()
            proc.stderr.close()
            leftovers = [p.name for p in (site / VERSIONS_DIR / "obj").iterdir() if p.name.startswith(".tmp-")]
            interrupted += bool(leftovers) and not finished
            outcomes.append(_check_served(site, url))
        assert interrupted >= 1, f"no kill landed during a build: {outcomes}"
        # A clean run afterwards removes the leftovers and switches to a new complete version.
        proc = _start(new, site)
        out, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, err
        assert out.strip().endswith("done")
        final = _check_served(site, url)
        assert final not in outcomes and current_version(site, "obj").name == final
        assert not [p for p in (site / VERSIONS_DIR / "obj").iterdir() if p.name.startswith((".tmp-", ".trash-"))]
        assert not [p for p in site.iterdir() if p.name.startswith(".obj.link-")]
