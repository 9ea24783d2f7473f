"""The pipeline declared once (flows.pipeline), and the plain path that runs it without Prefect."""

from __future__ import annotations

import inspect
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from flows import pipeline
from flows.settings import PipelineSettings

ROOT = Path(__file__).resolve().parents[2]
SPHERES = PipelineSettings(method="ptm")
PROFILE = PipelineSettings(method="ptm", lights="profile", profile="dome.json", profile_version=2)


def test_one_order_for_both_kinds_of_lights():
    assert [s.name for s in pipeline.steps_for(SPHERES)] == \
        ["develop", "lights", "encode", "evaluate", "publish", "record"]
    assert [s.task for s in pipeline.steps_for(SPHERES)][1] == "calibrate_task"
    assert [s.task for s in pipeline.steps_for(PROFILE)][1] == "profile_lights_task"
    assert [s.timing for s in pipeline.steps_for(SPHERES)] == \
        ["develop", "lights", "encode", "evaluate", "publish", "publish"]  # the record counts as publishing


@pytest.mark.parametrize("settings", [SPHERES, PROFILE], ids=["spheres", "profile"])
def test_each_step_fits_its_function_and_its_task(settings):
    from prefect import Task

    from flows import tasks

    values = pipeline.session_values("caps/s1", "site", settings, spheres=None, fingerprint="ab12")
    values.update(lights="caps/s1/lights.lp", bundle="caps/s1/encoded/ptm", quality="q.json",
                  published={"page": "site/s1/index.html"})
    for step in pipeline.steps_for(settings):
        args, kwargs = step.arguments(values)
        task = getattr(tasks, step.task)
        assert isinstance(task, Task) and task.__name__ == step.task
        inspect.signature(task.fn).bind(*args, **kwargs)  # raises TypeError when they do not fit
        plain = dict(kwargs, progress=None) if step.progress else kwargs
        inspect.signature(step.function).bind(*args, **plain)
    develop, lights = pipeline.steps_for(settings)[:2]
    assert develop.arguments(values) == (("caps/s1",), {"workers": settings.develop_workers})
    if settings.lights == "profile":
        assert lights.arguments(values) == (("caps/s1",), {"profile": "dome.json", "version": 2})
    else:
        assert lights.arguments(values) == (("caps/s1",), {"spheres": None})


PLAIN = textwrap.dedent(
    """
    import json, sys
    from flows.cli import main

    code = main(["demo", "--no-prefect", "--leds", "12", "--size", "160x120", "--method", "ptm",
                 "--captures", "caps", "--site", "site", "--session-id", "plain-1", "--json", "run.json"])
    bundle = "caps/plain-1/encoded/ptm"
    codes = [code, main(["relight", bundle, "--light", "0", "0", "1", "-o", "out/r.png"]),
             main(["evaluate", bundle, "caps/plain-1/developed", "--lp", "caps/plain-1/lights.lp", "-o", "report"]),
             main(["serve", "site", "--port", "70000"])]
    print(json.dumps({"codes": codes, "prefect": "prefect" in sys.modules}))
    """
)


def test_plain_path_and_library_commands_never_import_prefect(tmp_path):
    work, home = tmp_path / "work", tmp_path / "home"
    work.mkdir()
    home.mkdir()
    env = {k: v for k, v in os.environ.items() if not k.startswith("PREFECT_")}
    env.update(HOME=str(home), PYTHONPATH=str(ROOT))
    done = subprocess.run([sys.executable, "-c", PLAIN], cwd=work, env=env, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    report = json.loads(done.stdout.strip().splitlines()[-1])
    assert report == {"codes": [0, 0, 0, 2], "prefect": False}
    assert "rtiflow serve: error: --port: must be in 0..65535, got 70000" in done.stderr
    assert list(home.iterdir()) == []  # no ~/.prefect
    assert sorted(p.name for p in work.iterdir()) == ["caps", "out", "report", "run.json", "site"]  # no .rtiflow

    summary = json.loads((work / "run.json").read_text())["summary"]
    assert list(summary["timings"]) == ["capture", "develop", "lights", "encode", "evaluate", "publish"]
    session = work / "caps" / "plain-1"
    record = json.loads((session / "published.json").read_text())
    assert record["object_id"] == "plain-1" and (work / "site" / "plain-1" / "index.html").exists()
    # the evaluate command measures what the evaluate step measured: same quality.json rows
    step = json.loads((session / "quality.json").read_text())
    command = json.loads((work / "report" / "quality.json").read_text())
    assert command["lights"] == step["lights"] and command["held_out"] == step["held_out"]
    assert sum(row["held_out"] for row in step["lights"]) == 1  # --holdout 8 of 12 lights
