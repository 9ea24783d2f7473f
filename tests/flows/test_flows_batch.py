"""process_pending: idempotent batches, change detection, failure isolation, Dask = local."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from dome.capture import simulate_capture
from dome.session import new_session
from flows.batch import BatchError, process_pending
from flows.dask import RunnerChoice, make_task_runner
from flows.fingerprint import read_record
from flows.settings import PipelineSettings

pytestmark = pytest.mark.usefixtures("prefect_server")

SETTINGS = PipelineSettings(method="rbf", planes=9, holdout=None)


@pytest.fixture(scope="module")
def pristine(tmp_path_factory) -> Path:
    """Three finished simulated captures (12 LEDs, 160x120), never modified by the tests."""
    root = tmp_path_factory.mktemp("pristine")
    for n in range(3):
        simulate_capture(root, leds=12, size=(160, 120), seed=10 + n, session_id=f"obj-{n}")
    return root


def copy_captures(pristine: Path, target: Path, names=None) -> Path:
    target.mkdir(parents=True)
    for folder in sorted(pristine.iterdir()):
        if names is None or folder.name in names:
            shutil.copytree(folder, target / folder.name, symlinks=True)
    return target


def test_second_pass_does_nothing(pristine, tmp_path):
    captures = copy_captures(pristine, tmp_path / "captures", ["obj-0", "obj-1"])
    new_session(captures, leds=[1, 2, 3], session_id="still-empty")  # not finished: skipped
    site = tmp_path / "site"

    first = process_pending(str(captures), str(site), SETTINGS)
    assert sorted(first["processed"]) == ["obj-0", "obj-1"]
    assert "still-empty" in first["skipped"]
    for name in ("obj-0", "obj-1"):
        assert (site / name / "index.html").exists()
    records = {n: (captures / n / "published.json").stat().st_mtime_ns for n in ("obj-0", "obj-1")}

    second = process_pending(str(captures), str(site), SETTINGS)
    assert second["processed"] == {} and sorted(second["up_to_date"]) == ["obj-0", "obj-1"]
    assert {n: (captures / n / "published.json").stat().st_mtime_ns for n in records} == records
    assert sorted(p.name for p in (site / "_versions" / "obj-0").iterdir()) == ["v0001"]

    # other settings: every capture is out of date, republished as a new version (old kept)
    third = process_pending(str(captures), str(site), SETTINGS.model_copy(update={"quality": 80}))
    assert sorted(third["processed"]) == ["obj-0", "obj-1"]
    assert sorted(p.name for p in (site / "_versions" / "obj-0").iterdir()) == ["v0001", "v0002"]


def test_a_broken_capture_does_not_stop_the_others(pristine, tmp_path):
    captures = copy_captures(pristine, tmp_path / "captures", ["obj-0", "obj-1"])
    frame = captures / "obj-1" / "raw" / "led-004.dng"
    frame.write_bytes(frame.read_bytes()[:4000])  # a truncated RAW: bad data
    site = tmp_path / "site"
    with pytest.raises(BatchError, match=r"1 of 2 captures failed: obj-1: develop"):
        process_pending(str(captures), str(site), SETTINGS)
    assert (site / "obj-0" / "index.html").exists()
    assert read_record(captures / "obj-1") is None and not (site / "obj-1").exists()


def test_dask_cluster_gives_the_bundles_of_a_local_run(pristine, tmp_path, monkeypatch):
    """Each capture is a task on the cluster and, above the size threshold (0 here), its encode
    spreads its own decode and projection over the same cluster: the bundles stay byte-identical."""
    from distributed import Client, LocalCluster

    local = copy_captures(pristine, tmp_path / "local")
    on_dask = copy_captures(pristine, tmp_path / "dask")
    process_pending(str(local), str(tmp_path / "site-local"), SETTINGS)
    monkeypatch.setenv("RTIFLOW_DISTRIBUTE_MP", "0")  # the workers, started next, inherit it
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=50) as cluster, Client(cluster) as client:
        runner = make_task_runner(RunnerChoice(dask_address=cluster.scheduler_address))
        report = process_pending.with_options(task_runner=runner)(
            str(on_dask), str(tmp_path / "site-dask"), SETTINGS
        )
        prefixes = client.run_on_scheduler(lambda dask_scheduler: sorted(dask_scheduler.task_prefixes))
    assert {"decode_image", "project_bands"} <= set(prefixes), prefixes
    assert sorted(report["processed"]) == ["obj-0", "obj-1", "obj-2"]
    for name in ("obj-0", "obj-1", "obj-2"):
        a, b = local / name / "encoded" / "rbf", on_dask / name / "encoded" / "rbf"
        files = sorted(p.name for p in a.iterdir())
        assert files == sorted(p.name for p in b.iterdir()) and "info.json" in files
        for file in files:
            assert (a / file).read_bytes() == (b / file).read_bytes(), f"{name}/{file} differs"
