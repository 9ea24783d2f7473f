"""``rtiflow demo`` as a user runs it on a fresh machine: its own ephemeral Prefect API.

The README's quick-start line runs as written, in a copy of the repository, with a fresh virtual
environment and ``pip install -e .``; only the options of a small demo are appended to its last
command (``rtiflow demo``), so that it takes a minute rather than several.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SMALL_DEMO = "--leds 12 --size 160x120 --method ptm --holdout 4 --session-id first --json demo.json"


def readme_block(heading: str) -> list[str]:
    """The command lines of the first ``bash`` block after ``heading``."""
    text = (REPO / "README.md").read_text(encoding="utf-8")
    block = re.search(r"```bash\n(.*?)```", text[text.index(heading):], re.S).group(1)
    return [line for line in block.splitlines() if line.strip() and not line.lstrip().startswith("#")]


def copy_of_repository(target: Path) -> Path:
    """The sources of this checkout, without what a checkout does not carry (git, builds, outputs)."""
    skip = shutil.ignore_patterns(".git", ".venv", "rtiflow-demo", ".rtiflow", "__pycache__", "*.egg-info",
                                  ".pytest_cache", "build", "dist")
    shutil.copytree(REPO, target, ignore=skip, symlinks=True)
    return target


def clean_env(home: Path) -> dict:
    """The environment of a fresh shell: no Prefect settings, HOME elsewhere."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("PREFECT_")}
    env["HOME"] = str(home)
    return env


def rtiflow(*args, cwd, env, timeout=600) -> subprocess.CompletedProcess:
    # ``python -c`` runs the same entry point as the ``rtiflow`` script, wherever it is installed
    command = [sys.executable, "-c", "import sys; from flows.cli import main; sys.exit(main())", *args]
    return subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)


def servers_of(pid: int) -> list[str]:
    out = subprocess.run(["ps", "-eo", "args"], capture_output=True, text=True).stdout
    return [line for line in out.splitlines() if f"flows.localserver --parent {pid} " in line]


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    """The README's quick-start line, run in a shell in a fresh copy of the repository."""
    (line,) = readme_block("## Quick start")
    assert line.endswith("&& rtiflow demo"), line
    work = copy_of_repository(tmp_path_factory.mktemp("fresh") / "rtiflow")
    home = tmp_path_factory.mktemp("home")
    result = subprocess.run(["bash", "-c", f"{line} {SMALL_DEMO}"], cwd=work, env=clean_env(home),
                            capture_output=True, text=True, timeout=1200)
    return work, home, result


def test_demo_runs_the_whole_path(demo_run):
    work, home, result = demo_run
    assert result.returncode == 0, result.stderr[-3000:]
    assert (work / ".venv" / "bin" / "rtiflow").exists()  # the quick start's own environment
    out = result.stdout[result.stdout.index("rtiflow session "):]  # after pip's lines
    for label in ("frames", "calibration error", "quality (fit)", "quality (unseen)", "bundle",
                  "time per step", "published page", "view it"):
        assert label in out, f"{label!r} missing from the summary:\n{out}"
    assert "rtiflow serve rtiflow-demo/site" in out
    assert len(out.splitlines()) <= 24  # one screen
    page = work / "rtiflow-demo" / "site" / "first" / "index.html"
    assert page.exists()
    document = json.loads((work / "demo.json").read_text())
    summary = document["summary"]
    assert document["mode"] == "prefect" and document["prefect_startup_s"] > 0
    assert summary["frames"] == 12 and summary["published"]["page"].endswith("first/index.html")
    # the spheres' calibration recovers the simulator's LED directions: ~1.2 deg on these tiny
    # 160x120 frames (spheres of 18 px radius), ~0.03 deg at 640x480
    assert 0 <= summary["calibration_error"]["mean_deg"] < 2.5
    assert summary["bundle"]["bytes"] > 0


def test_demo_keeps_prefect_in_the_project_and_quiet(demo_run):
    work, home, result = demo_run
    assert (work / ".rtiflow" / "prefect" / "prefect.db").exists()
    assert not (home / ".prefect").exists()  # never the user's home
    demo_err = result.stderr[result.stderr.index("rtiflow demo: writing about"):]  # after pip's lines
    noisy = [line for line in demo_err.splitlines()
             if "Traceback" in line or " | INFO " in line or " | ERROR " in line or "WARNING" in line
             or "usage data" in line or "telemetry" in line.lower()]
    assert not noisy, "\n".join(noisy[:20])


def test_demo_says_what_it_writes_and_what_it_waits_for(demo_run):
    """Before the capture: where the output goes and how much, then the wait for Prefect's API."""
    work, home, result = demo_run
    lines = result.stderr[result.stderr.index("rtiflow demo: writing about"):].splitlines()
    assert re.fullmatch(r"rtiflow demo: writing about \d+ MB into rtiflow-demo/ \(captures/, site/\); "
                        r"--out DIR chooses the folder", lines[0]), lines[0]
    assert lines[1] == "rtiflow demo: starting Prefect's local API (first run here: creating its database)…"
    assert re.fullmatch(r"rtiflow demo: Prefect's local API answers \(\d+\.\d s\)", lines[2]), lines[2]
    written = sum(p.stat().st_size for p in (work / "rtiflow-demo").rglob("*") if p.is_file())
    said = int(re.search(r"about (\d+) MB", lines[0]).group(1))
    assert said / 2 <= written / 1e6 <= said * 2, (said, written)


def test_demo_leaves_no_server_behind(tmp_path):
    """Killed hard in the middle, the demo's local Prefect server stops by itself."""
    home = tmp_path / "home"
    home.mkdir()
    command = [sys.executable, "-c", "import sys; from flows.cli import main; sys.exit(main())",
               "demo", "--leds", "12", "--size", "160x120", "--method", "ptm"]
    child = subprocess.Popen(command, cwd=tmp_path, env=clean_env(home), stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while not servers_of(child.pid):
        assert time.monotonic() < deadline and child.poll() is None
        time.sleep(0.2)
    child.kill()
    child.wait(10)
    deadline = time.monotonic() + 30
    while servers_of(child.pid):
        assert time.monotonic() < deadline, "the local Prefect server outlived its rtiflow process"
        time.sleep(0.5)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--size", "10x10"], "--size: size must be even and at least 32x32"),
        (["--dask-workers", "0"], "--dask-workers: must be an integer >= 1, got 0"),
        (["--dask-address", "10.0.0.1"], "--dask-address: must look like tcp://HOST:PORT"),
        (["--holdout", "1"], "--holdout: must be 0 or at least 2"),
    ],
)
def test_bad_options_give_one_line_and_exit_2(tmp_path, args, message):
    result = rtiflow("demo", *args, cwd=tmp_path, env=clean_env(tmp_path))
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [result.stderr.strip()]
    assert result.stderr.startswith("rtiflow demo: error: ") and message in result.stderr
    assert not (tmp_path / "rtiflow-demo").exists() and not (tmp_path / ".rtiflow").exists()
