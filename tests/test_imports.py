"""Importing any module of rtiflow has no side effect: no file written, no environment changed.

Every module of every package is imported in one fresh interpreter, started in an empty working
folder with an empty home; the test then compares the files below both folders and the process
environment with what they were before the imports. (Prefect is configured by the command line
when a command needs it, never by an import.)

The third-party libraries the packages import at load time are imported before the first
snapshot: two of them change the environment themselves (OpenCV sets ``LD_LIBRARY_PATH``,
threadpoolctl ``KMP_DUPLICATE_LIB_OK``), which is theirs to do and no change of ours. Prefect is
not among them: importing it creates ``~/.prefect``, so no module of ours may import it at load
time.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("formats", "dome", "calib", "encode", "publish", "flows")

PROBE = r"""
import importlib, json, os, sys
from pathlib import Path

root, names = Path(sys.argv[1]), json.loads(sys.argv[2])
for library in ("numpy", "scipy", "cv2", "PIL.Image", "threadpoolctl", "serial", "rawpy"):
    importlib.import_module(library)
assert "prefect" not in sys.modules
before_env = dict(os.environ)

def snapshot():
    return sorted(str(p) for base in (Path.cwd(), Path.home()) for p in base.rglob("*"))

before_files = snapshot()
failed = []
for name in names:
    try:
        importlib.import_module(name)
    except Exception as exc:
        failed.append(f"{name}: {type(exc).__name__}: {exc}")
after_env = dict(os.environ)
changed = sorted(k for k in set(before_env) | set(after_env) if before_env.get(k) != after_env.get(k))
created = sorted(set(snapshot()) - set(before_files))
print(json.dumps({"failed": failed, "changed_env": changed, "created": created, "count": len(names),
                  "prefect_imported": "prefect" in sys.modules}))
"""


def module_names() -> list[str]:
    """Return the dotted name of every module of the packages (``__main__`` left out)."""
    names = []
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__main__":
                continue
            if parts[-1] == "__init__":
                parts = parts[:-1]
            names.append(".".join(parts))
    return names


def test_module_list_covers_every_package():
    names = module_names()
    assert {n.split(".")[0] for n in names} == set(PACKAGES)
    assert "flows.capture_flow" in names and "formats.durable" in names


def test_importing_every_module_writes_nothing_and_changes_no_environment(tmp_path):
    work, home = tmp_path / "work", tmp_path / "home"
    work.mkdir()
    home.mkdir()
    env = {k: v for k, v in os.environ.items() if not k.startswith("PREFECT_")}
    env.update(HOME=str(home), PYTHONPATH=str(ROOT), PYTHONDONTWRITEBYTECODE="1")
    names = module_names()
    done = subprocess.run(
        [sys.executable, "-c", PROBE, str(ROOT), json.dumps(names)],
        cwd=work, env=env, capture_output=True, text=True, check=True,
    )
    report = json.loads(done.stdout.strip().splitlines()[-1])
    assert report["failed"] == [], report["failed"]
    assert report["count"] == len(names)
    assert report["created"] == [], f"importing created files: {report['created'][:10]}"
    assert report["changed_env"] == [], f"importing changed the environment: {report['changed_env']}"
    assert not report["prefect_imported"], "a module imports prefect at load time"
