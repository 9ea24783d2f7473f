"""The local API's start-up: the migration marker, the preloaded flow modules, a real restart."""

from __future__ import annotations

import os
import subprocess
import sys
from importlib.metadata import version
from pathlib import Path


from flows import launch, runtime

ROOT = Path(__file__).resolve().parents[2]


def test_marker_needs_the_database_and_this_prefect(tmp_path):
    assert not runtime.is_migrated(tmp_path, {})
    assert not runtime.mark_migrated(tmp_path)  # no database: nothing to record
    (tmp_path / "prefect.db").write_bytes(b"")
    assert runtime.mark_migrated(tmp_path)
    assert (tmp_path / runtime.MIGRATED_MARKER).read_text().strip() == version("prefect")
    assert runtime.is_migrated(tmp_path, {})
    # another database named by a setting, another Prefect, a removed database: migrate
    assert not runtime.is_migrated(tmp_path, {"PREFECT_SERVER_DATABASE_CONNECTION_URL": "sqlite:///elsewhere.db"})
    (tmp_path / runtime.MIGRATED_MARKER).write_text("2.0.0\n")
    assert not runtime.is_migrated(tmp_path, {})
    runtime.mark_migrated(tmp_path)
    (tmp_path / "prefect.db").unlink()
    assert not runtime.is_migrated(tmp_path, {})


def test_preload_names_what_the_commands_use():
    """Every entry imports and names a real object (a renamed flow would fail here)."""
    assert set(launch.PRELOAD) == {"demo", "batch", "recalibrate"}
    for command, items in launch.PRELOAD.items():
        assert launch.preload(command) == list(items)
    from flows.capture_flow import capture_session

    assert capture_session.name  # the Prefect flow object preload made
    assert launch.preload("evaluate") == []


START = """
import sys
from flows import runtime
home = sys.argv[1]
rt = runtime.configure(home=home, start_server=True)
runtime.start_api(prepare=lambda: print("prepared", flush=True))
print("local", rt.local, "migrated", runtime.is_migrated(home), "migrating", runtime._MIGRATING)
runtime.shutdown()
"""


def test_a_second_start_skips_the_migrations_and_answers(tmp_path):
    """A real local server, twice in one home: the second starts without the migration check."""
    home = tmp_path / "prefect"
    env = {k: v for k, v in os.environ.items() if not k.startswith("PREFECT_")}
    env["PYTHONPATH"] = str(ROOT)
    outputs = []
    for _ in range(2):
        result = subprocess.run([sys.executable, "-c", START, str(home)], cwd=tmp_path, env=env,
                                capture_output=True, text=True, timeout=400)
        assert result.returncode == 0, result.stderr[-2000:]
        outputs.append(result.stdout.split("\n", 1))
    assert outputs[0][0] == outputs[1][0] == "prepared"
    assert outputs[0][1].strip() == "local True migrated True migrating True"
    assert outputs[1][1].strip() == "local True migrated True migrating False"
