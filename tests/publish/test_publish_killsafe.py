"""kill -9 during a publication leaves the previous version intact, valid and served.

The child process stops itself at a named point of the publication (it prints ``at POINT`` and
waits) and the test kills it there with SIGKILL: every point is reached on every run, whatever
the machine's speed or load, so nothing here waits for time. The points cover the leftover
cleanup, the build of the new version, the rename that completes it, the symlink switch, the
pruning of old versions and the rebuild of the index.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
import textwrap
import urllib.request
from pathlib import Path

from publish.manifest import verify_manifest
from publish.server import serve_site
from publish.site import publish_bundle
from publish.siteindex import VERSIONS_DIR, current_version

ROOT = Path(__file__).resolve().parents[2]

#: The child: a publication that stops at ``sys.argv[3]`` (or runs through with ``none``).
DRIVER = textwrap.dedent(
    """
    import os, shutil, sys, time
    import publish.site as site

    POINT = sys.argv[3]

    def stop(name):
        if name == POINT:
            print("at", name, flush=True)
            time.sleep(600)  # the parent kills us here
            sys.exit(3)

    class Os:
        def __getattr__(self, name):
            return getattr(os, name)

        def rename(self, src, dst):
            if os.path.basename(src).startswith(".tmp-"):
                stop("rename")  # the new version is built and flushed, not yet renamed
            return os.rename(src, dst)

        def replace(self, src, dst):
            if os.path.basename(src).startswith(".obj.link-"):
                stop("switch")  # the new version is complete, the link not yet switched
            return os.replace(src, dst)

    class Shutil:
        def __getattr__(self, name):
            return getattr(shutil, name)

        def rmtree(self, path, *args, **kwargs):
            if os.path.basename(path).startswith(".trash-"):
                stop("prune")  # an old version is renamed to the trash, not yet deleted
            return shutil.rmtree(path, *args, **kwargs)

    remove, write_index = site._remove, site.write_site_index

    def cleanup(entry):
        stop("cleanup")  # removing what an earlier killed run left
        return remove(entry)

    def index(*args, **kwargs):
        stop("index")  # switched and pruned, the index not yet rebuilt
        return write_index(*args, **kwargs)

    def progress(done, total):
        if done == 1:
            stop("build")  # one plane tiled into the hidden temporary folder

    site.os, site.shutil, site._remove, site.write_site_index = Os(), Shutil(), cleanup, index
    site.publish_bundle(sys.argv[1], sys.argv[2], "obj", tiles=True, tile_size=128, keep=2, progress=progress)
    print("done", flush=True)
    """
)

#: The points, in an order where each finds what it needs: "cleanup" the leftover of "build",
#: "prune" more than ``keep`` versions (the one "switch" left complete but unlinked among them).
POINTS = ["build", "cleanup", "rename", "switch", "prune", "index"]


def _kill_at(point: str, bundle: Path, site: Path) -> None:
    """Run the child until it stops at ``point``, then SIGKILL it."""
    proc = subprocess.Popen([sys.executable, "-c", DRIVER, str(bundle), str(site), point], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()  # blocks until the child reaches the point (or ends)
        if line.strip() != f"at {point}":
            proc.kill()
            _, err = proc.communicate(timeout=60)
            raise AssertionError(f"the child did not stop at {point!r}: {line!r} {err[-2000:]}")
    finally:
        proc.kill()  # SIGKILL, like kill -9
        proc.wait(timeout=60)
        proc.stdout.close()
        proc.stderr.close()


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


def _hidden(folder: Path, *prefixes: str) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith(prefixes))


def test_kill_during_publish_keeps_a_valid_site(bundle_factory, tmp_path):
    site = tmp_path / "site"
    root = site / VERSIONS_DIR / "obj"
    publish_bundle(bundle_factory("hsh", "rgb", 12), site, "obj")
    new = bundle_factory("ptm", "rgb", 18, width=512, height=512, texture=0.2)
    with serve_site(site) as (_server, url):
        current = _check_served(site, url)
        assert current == "v0001"
        for point in POINTS:
            versions_before = {p.name for p in root.iterdir() if not p.name.startswith(".")}
            _kill_at(point, new, site)
            served = _check_served(site, url)
            versions = {p.name for p in root.iterdir() if not p.name.startswith(".")}
            if point in ("build", "cleanup", "rename"):
                # Killed before the new version was complete: the old one is served, the
                # temporary folder is left for the next run to remove, no version was added.
                assert served == current and versions == versions_before, point
                assert _hidden(root, ".tmp-"), point
            elif point == "switch":
                # The new version is complete on disk but not linked: the old one is served.
                assert served == current, point
                (added,) = versions - versions_before
                assert verify_manifest(root / added) == []
                assert _hidden(site, ".obj.link-"), "the temporary link is left for the next run"
            else:
                # Killed after the switch: the new version is served, whole.
                assert served != current and served not in versions_before, point
                if point == "prune":
                    assert _hidden(root, ".trash-"), "the trashed version is left for the next run"
            current = served
        # A clean run afterwards removes the leftovers and switches to a new complete version.
        proc = subprocess.run([sys.executable, "-c", DRIVER, str(new), str(site), "none"], cwd=ROOT,
                              capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr
        assert proc.stdout.strip().endswith("done")
        final = _check_served(site, url)
        assert final != current and current_version(site, "obj").name == final
        assert not _hidden(root, ".tmp-", ".trash-")
        assert not _hidden(site, ".obj.link-")
        assert len([p for p in root.iterdir() if not p.name.startswith(".")]) == 2  # keep=2
